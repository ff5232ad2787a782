"""PPO-Lagrangian: the multiplier's dual ascent, the cost penalty, and the SB3 training loop."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from baselines.lagrangian import CostPenalty, LagrangeMultiplier, lagrangian_callback


def test_multiplier_rises_above_the_limit_and_falls_to_zero_below() -> None:
    m = LagrangeMultiplier(cost_limit=10.0, lr=0.1)
    assert m.update([30.0, 10.0]) == pytest.approx(1.0)  # mean 20: +0.1 * 10
    assert m.update([20.0]) == pytest.approx(2.0)
    assert m.update([10.0]) == pytest.approx(2.0)  # at the limit: unchanged
    assert m.update([5.0]) == pytest.approx(1.5)
    for _ in range(10):
        m.update([0.0])
    assert m.value == 0.0  # projected: never negative
    assert m.update([]) == 0.0 and len(m.history) == 14  # no episode: no update
    assert LagrangeMultiplier(cost_limit=0.0, lr=1.0, max_value=3.0).update([100.0]) == 3.0


def test_multiplier_rejects_bad_settings_and_round_trips(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="cost_limit"):
        LagrangeMultiplier(cost_limit=-1.0)
    with pytest.raises(ValueError, match="lr"):
        LagrangeMultiplier(lr=0.0)
    m = LagrangeMultiplier(cost_limit=5.0, lr=0.5)
    m.update([7.0])
    m.save(tmp_path / "m.json")
    back = LagrangeMultiplier.load(tmp_path / "m.json")
    assert back.value == m.value == 1.0 and back.history == m.history


class _Costly(gym.Env[np.ndarray, np.ndarray]):
    """Episodes of ``length`` steps; reward 1 per step, cost 1 when the action's first entry is
    positive."""

    observation_space = gym.spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)
    action_space = gym.spaces.Box(-1.0, 1.0, (1,), dtype=np.float32)

    def __init__(self, length: int = 10) -> None:
        self.length, self.t = length, 0

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        self.t = 0
        return np.zeros(2, dtype=np.float32), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        self.t += 1
        cost = float(np.asarray(action)[0] > 0)
        return np.zeros(2, dtype=np.float32), 1.0, False, self.t >= self.length, {"cost": cost}


def test_penalty_subtracts_lambda_times_cost_and_collects_episode_costs() -> None:
    from stable_baselines3.common.vec_env import DummyVecEnv

    m = LagrangeMultiplier(cost_limit=0.0, lr=1.0, value=0.5)
    venv = CostPenalty(DummyVecEnv([lambda: _Costly(3), lambda: _Costly(3)]), m)
    venv.reset()
    for _ in range(3):
        _, rewards, _, infos = venv.step(np.array([[1.0], [-1.0]]))
        assert rewards.tolist() == [0.5, 1.0]  # 1 - 0.5 * cost
        assert [i["task_reward"] for i in infos] == [1.0, 1.0]
    assert venv.finished_costs == [3.0, 0.0]


def test_ppo_lagrangian_trains_a_few_hundred_steps_and_raises_lambda() -> None:
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv

    m = LagrangeMultiplier(cost_limit=0.0, lr=0.05)
    venv = CostPenalty(DummyVecEnv([lambda: _Costly(10)]), m)
    model = PPO("MlpPolicy", venv, n_steps=64, batch_size=32, n_epochs=1, seed=0, device="cpu")
    model.learn(total_timesteps=320, callback=lagrangian_callback(venv))
    assert model.num_timesteps == 320
    assert len(m.history) == 5  # one update per rollout of 64 steps (6 episodes each)
    assert m.value > 0.0  # a random policy's cost (about half its steps) is above the limit 0
    assert all(cost > 0 for cost, _ in m.history)
