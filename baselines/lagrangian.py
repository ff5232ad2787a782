"""PPO-Lagrangian: a cost-aware learner built on stable-baselines3's PPO.

The constrained problem ``max J_r(pi)  s.t.  J_c(pi) <= d`` (``J_c``: the expected summed
``info["cost"]`` of an episode, i.e. steps with the person inside a safe distance or touching;
``d``: the cost limit) is solved through its Lagrangian ``J_r - lambda (J_c - d)``: PPO
maximises the penalised reward ``r - lambda c`` (:class:`CostPenalty`) while ``lambda >= 0``
follows dual (projected gradient) ascent on the episodes' costs,
``lambda <- max(0, lambda + lr (mean J_c - d))``, once per rollout
(:class:`LagrangianCallback`), as in Ray, Achiam & Amodei (2019) and OmniSafe's PPOLag.

Why not a library: OmniSafe 0.5 needs safety-gymnasium, which pins gymnasium 0.28.1 and
mujoco 2.3.3 (hri-gym runs on gymnasium 1.x and mujoco 3+), so it does not install beside
hri-gym; the method is a few lines around SB3, which the other baselines already use.
Why PPO and not SAC: on-policy, each rollout is penalised with the current ``lambda``; a
replay buffer would hold rewards penalised with old multipliers (SAC-Lagrangian needs a
separate cost critic).
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

#: Defaults: cost limit in cost steps per episode (25 steps = 0.5 s at 50 Hz inside a safe
#: distance), dual learning rate per cost step.
DEFAULT_COST_LIMIT = 25.0
DEFAULT_LAMBDA_LR = 0.002


@dataclass
class LagrangeMultiplier:
    """The multiplier ``lambda >= 0`` of the cost constraint, updated by dual ascent.

    Attributes:
        cost_limit: ``d``, the episode cost allowed (summed ``info["cost"]``).
        lr: dual learning rate (lambda per unit of excess episode cost).
        value: the current ``lambda``.
        max_value: upper bound on ``lambda`` (keeps the penalised reward bounded).
        history: ``(mean episode cost, lambda after)`` of each update.
    """

    cost_limit: float = DEFAULT_COST_LIMIT
    lr: float = DEFAULT_LAMBDA_LR
    value: float = 0.0
    max_value: float = 100.0
    history: list[tuple[float, float]] = field(default_factory=list)

    def __post_init__(self) -> None:
        if not (np.isfinite(self.cost_limit) and self.cost_limit >= 0):
            raise ValueError(f"cost_limit must be finite and >= 0; got {self.cost_limit!r}")
        if not (np.isfinite(self.lr) and self.lr > 0):
            raise ValueError(f"lr must be positive; got {self.lr!r}")
        if not (0 <= self.value <= self.max_value):
            raise ValueError(f"value must lie in [0, max_value={self.max_value}]; got {self.value!r}")

    def update(self, episode_costs: list[float] | np.ndarray) -> float:
        """One ascent step on the mean of ``episode_costs``; returns the new ``lambda``."""
        costs = np.asarray(episode_costs, dtype=float)
        if costs.size == 0:
            return self.value
        mean = float(costs.mean())
        self.value = float(np.clip(self.value + self.lr * (mean - self.cost_limit), 0.0, self.max_value))
        self.history.append((mean, self.value))
        return self.value

    def save(self, path: Path) -> None:
        path.write_text(json.dumps(asdict(self)))

    @classmethod
    def load(cls, path: Path) -> LagrangeMultiplier:
        data = json.loads(path.read_text())
        data["history"] = [tuple(h) for h in data.get("history", [])]
        return cls(**data)


def _vec_env_wrapper() -> Any:
    from stable_baselines3.common.vec_env import VecEnvWrapper

    return VecEnvWrapper


class CostPenalty(_vec_env_wrapper()):  # type: ignore[misc]
    """A vectorised env whose reward is ``r - lambda * info["cost"]``.

    The task reward stays in ``info["task_reward"]`` (and in the Monitor's ``episode`` record
    below this wrapper); the summed cost of each finished episode is collected in
    :attr:`finished_costs` for the multiplier's next update.
    """

    def __init__(self, venv: Any, multiplier: LagrangeMultiplier) -> None:
        super().__init__(venv)
        self.multiplier = multiplier
        self.episode_cost = np.zeros(self.num_envs)
        self.finished_costs: list[float] = []

    def reset(self) -> Any:
        self.episode_cost[:] = 0.0
        return self.venv.reset()

    def step_wait(self) -> Any:
        obs, rewards, dones, infos = self.venv.step_wait()
        cost = np.array([float(info.get("cost", 0.0)) for info in infos])
        self.episode_cost += cost
        penalised = np.asarray(rewards, dtype=np.float32) - np.float32(self.multiplier.value) * cost.astype(np.float32)
        for i, info in enumerate(infos):
            info["task_reward"] = float(rewards[i])
            if dones[i]:
                self.finished_costs.append(float(self.episode_cost[i]))
                self.episode_cost[i] = 0.0
        return obs, penalised, dones, infos


def lagrangian_callback(penalty: CostPenalty, save_to: Path | None = None) -> Any:
    """An SB3 callback that updates ``penalty.multiplier`` from the episodes finished in each
    rollout (rollouts without a finished episode keep ``lambda``), logging ``lagrangian/*``."""
    from stable_baselines3.common.callbacks import BaseCallback

    class LagrangianCallback(BaseCallback):
        def _on_step(self) -> bool:
            return True

        def _on_rollout_end(self) -> None:
            if not penalty.finished_costs:
                return
            mean = float(np.mean(penalty.finished_costs))
            penalty.multiplier.update(penalty.finished_costs)
            penalty.finished_costs.clear()
            self.logger.record("lagrangian/episode_cost", mean)
            self.logger.record("lagrangian/lambda", penalty.multiplier.value)
            if save_to is not None:
                penalty.multiplier.save(save_to)

    return LagrangianCallback()
