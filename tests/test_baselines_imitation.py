"""DAgger pre-training (baselines/imitation.py): the teachers act from the observation alone and
do the tasks; the fit imitates; a DAgger round labels the learner's states and fixes the
observation normaliser once."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from baselines.imitation import LIFT, DaggerConfig, PickPlaceTeacher, TargetTeacher, dagger, fit
from baselines.rl import make_env
from baselines.wrappers import CUBE, EE, TARGET_REL
from hri_gym.envs.pick_place_v0 import approach_direction

HOLD = 24


def _obs(ee, target, cube, holding: bool) -> np.ndarray:
    obs = np.zeros(65)
    obs[EE], obs[TARGET_REL], obs[CUBE], obs[HOLD] = ee, np.subtract(target, ee), cube, float(holding)
    return obs


def test_the_pick_place_teacher_reads_the_cycle_off_the_state() -> None:
    teacher = PickPlaceTeacher()
    cube = np.array([0.6, 0.5, 0.4])
    a = approach_direction(cube)
    off_line = cube - 0.08 * a + np.array([0.0, 0.0, 0.05])
    act = teacher(_obs(off_line, cube, cube, False))  # away from the line: to the point before the cube
    assert act[3] == -1.0 and np.dot(act[:3], cube - 0.08 * a - off_line) > 0
    on_line = cube - 0.04 * a
    act = teacher(_obs(on_line, cube, cube, False))  # on it: in, open
    assert act[3] == -1.0 and np.dot(act[:3], a) > 0
    assert teacher(_obs(cube + 0.003 * a, cube, cube, False))[3] == 1.0  # at the cube: close
    act = teacher(_obs(cube, cube, cube, True))  # held, not yet carried: lift
    assert act[3] == 1.0 and act[2] > 0 and np.allclose(act[:3], teacher.law.velocity(cube, cube + LIFT))
    dest = np.array([0.4, -0.5, 0.4])
    assert teacher(_obs(cube, dest, cube, True))[3] == 1.0  # carried (target is not the cube): keep closed
    assert teacher(_obs(dest, dest, dest + 0.001, True))[3] == -1.0  # at the destination: open
    # Carried, it is the cube that must arrive: a hand 2 cm off the cube's centre opens when
    # the cube is there, and a cube 2 cm short is moved on although the hand is there.
    assert teacher(_obs(dest + 0.02 * a, dest, dest + 0.001, True))[3] == -1.0
    act = teacher(_obs(dest, dest, dest - 0.02 * approach_direction(dest), True))
    assert act[3] == 1.0 and np.dot(act[:3], approach_direction(dest)) > 0
    # Off the line but near the cube (just after a place): back out along the line first.
    beside = cube - 0.03 * a + np.array([0.0, 0.0, 0.03])
    act = teacher(_obs(beside, cube, cube, False))
    assert act[3] == -1.0 and np.dot(act[:3], a) < 0
    # No creeping where the grasp is decided: 4 mm from the cube it still moves at 3 cm/s.
    assert np.linalg.norm(teacher(_obs(cube - 0.004 * a, cube, cube, False))[:3]) == pytest.approx(teacher.min_speed)
    # The field is continuous in the state (Lipschitz: the gain 3/s times 1 + the funnel's 4):
    # no switch between two goals that an imitation would average into a stall.
    dx = np.full(3, 1e-3)
    for ee in (off_line, on_line, beside):
        step = teacher(_obs(ee + dx, cube, cube, False))[:3] - teacher(_obs(ee, cube, cube, False))[:3]
        assert np.linalg.norm(step) <= 3.0 * (1.0 + teacher.funnel) * np.linalg.norm(dx)


def _places(teacher, seconds: float) -> int:
    env = make_env("pick_place", "none", human="out_of_reach", control_hz=500.0)  # training's rate
    obs, info = env.reset(seed=0)
    for _ in range(round(seconds / env.unwrapped.dt)):
        obs, _, terminated, _, info = env.step(teacher(obs))
        assert not terminated
    env.close()
    return int(info["places"])


def test_the_pick_place_teacher_places_cubes() -> None:
    assert _places(PickPlaceTeacher(), 8.0) >= 1


def test_the_target_teacher_is_the_go_to_target_law_on_the_observation() -> None:
    obs = np.zeros(57)
    obs[EE], obs[TARGET_REL] = (0.3, 0.0, 0.5), (0.1, 0.0, 0.0)
    assert np.allclose(TargetTeacher()(obs), (0.2, 0.0, 0.0))


def _model(task: str = "static_target"):
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    venv = VecNormalize(DummyVecEnv([lambda: make_env(task, "none", control_hz=250.0)]))
    return PPO("MlpPolicy", venv, seed=0, device="cpu", policy_kwargs={"net_arch": [32, 32]}), venv


def test_fit_imitates_the_labels() -> None:
    import torch

    model, _ = _model()
    rng = np.random.default_rng(0)
    x = rng.normal(size=(512, 57))
    y = np.tanh(x[:, :3] @ rng.normal(size=(3, 3)))
    cfg = DaggerConfig(epochs=1)
    first = fit(model.policy, x, y, cfg, seed=0)
    last = fit(model.policy, x, y, DaggerConfig(epochs=40), seed=0)
    assert last < 0.2 * first
    with torch.no_grad():
        mean = model.policy.get_distribution(torch.as_tensor(x, dtype=torch.float32)).distribution.mean.numpy()
    # The policy's own mean action is what was fitted: far closer to the labels than zero is.
    assert np.mean((mean - y) ** 2) == pytest.approx(last, rel=0.5)
    assert np.mean((mean - y) ** 2) < 0.25 * np.mean(y**2)


def test_a_dagger_round_labels_the_learners_states_and_freezes_the_normaliser() -> None:
    from gymnasium.wrappers import TimeLimit

    model, venv = _model()
    env = TimeLimit(make_env("static_target", "none", control_hz=250.0), max_episode_steps=25)
    log = dagger(model, venv, env, "static_target", DaggerConfig(rounds=1, episodes=2, epochs=2), seed=3)
    assert [r["steps_added"] for r in log.rounds] == [50, 50] and log.rounds[1]["data_set"] == 100
    assert [r["beta"] for r in log.rounds] == [1.0, 0.0]
    assert venv.obs_rms.count == 50.0  # fitted on round 0's states only
    assert log.wall_s > 0


def test_the_critic_warmup_holds_the_actor_and_then_lets_it_learn() -> None:
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv

    from baselines.imitation import actor_parameters, critic_warmup

    venv = DummyVecEnv([lambda: make_env("static_target", "none", control_hz=250.0)])
    model = PPO("MlpPolicy", venv, seed=0, device="cpu", n_steps=32, batch_size=32, n_epochs=2,
                policy_kwargs={"net_arch": [16, 16]})
    # Imitated first, as in ppo_bc (the fit leaves its last gradients on the actor).
    rng = np.random.default_rng(0)
    fit(model.policy, rng.normal(size=(64, 57)), rng.normal(size=(64, 3)), DaggerConfig(epochs=1), seed=0)
    actor = [p.detach().clone() for p in actor_parameters(model.policy)]
    critic = [p.detach().clone() for p in model.policy.value_net.parameters()]
    model.learn(64, callback=critic_warmup(64))
    assert all(np.array_equal(a, p.detach()) for a, p in zip(actor, actor_parameters(model.policy), strict=True))
    assert not all(np.array_equal(c, p.detach()) for c, p in zip(critic, model.policy.value_net.parameters(), strict=True))
    model.learn(32, callback=critic_warmup(64), reset_num_timesteps=False)  # past the warm-up
    assert not all(np.array_equal(a, p.detach()) for a, p in zip(actor, actor_parameters(model.policy), strict=True))


def test_just_off_the_line_the_teacher_aims_at_the_cube_itself() -> None:
    # A back-off for any distance off the line had a rest point 7 mm before the cube, outside
    # the grasp tolerance (the hand stays ~2 mm off the line there), and imitations stopped at it.
    teacher = PickPlaceTeacher()
    cube = np.array([0.6, 0.5, 0.4])
    a = approach_direction(cube)
    side = np.cross(a, (0.0, 0.0, 1.0))
    ee = cube - 0.008 * a + 0.002 * side / np.linalg.norm(side)
    v = teacher(_obs(ee, cube, cube, False))[:3]
    np.testing.assert_allclose(v / np.linalg.norm(v), (cube - ee) / np.linalg.norm(cube - ee), atol=1e-9)
