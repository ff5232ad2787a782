"""Training aids of the RL baselines: task features from the raw observation, random starts,
the person curriculum, and policies trained on features acting on the registered envs."""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import hri_gym  # noqa: F401
from baselines.rl import TASKS, make_env
from baselines.wrappers import (
    FEATURE_SIZE,
    NEAR_SCALE,
    RAW_SIZE,
    PersonCurriculum,
    RandomStart,
    TaskFeatures,
    feature_size,
    task_features,
    wrap_for_training,
)


def test_pick_place_features_are_the_cube_and_destination_relative_to_the_end_effector() -> None:
    env = TaskFeatures(make_env("pick_place", "none", control_hz=250.0), "pick_place")
    obs, info = env.reset(seed=1)
    for _ in range(5):
        obs, _, _, _, info = env.step(np.array([0.2, -0.1, 0.1, -1.0]))
    assert obs.shape == (RAW_SIZE["pick_place"] + FEATURE_SIZE["pick_place"],)
    assert env.observation_space.contains(obs)
    ee, cube, dest = info["ee_position"], info["cube_position"], info["destination"]
    np.testing.assert_allclose(obs[-7:-4], cube - ee, atol=1e-9)
    np.testing.assert_allclose(obs[-4:-1], dest - ee, atol=1e-9)
    assert obs[-1] == pytest.approx(info["target_error"], abs=1e-9)
    np.testing.assert_array_equal(obs[:65], env.unwrapped._observation())


def test_near_features_resolve_the_last_centimetres() -> None:
    env = TaskFeatures(make_env("pick_place", "none", control_hz=250.0), "pick_place", near=True)
    obs, info = env.reset(seed=1)
    assert obs.shape == (RAW_SIZE["pick_place"] + feature_size("pick_place", "features_near"),) == (74,)
    assert env.observation_space.contains(obs)
    np.testing.assert_array_equal(obs[:72], task_features("pick_place", obs[:65]))
    assert obs[72] == pytest.approx(np.exp(-info["target_error"] / NEAR_SCALE), rel=1e-9)
    assert obs[73] == pytest.approx(np.exp(-np.linalg.norm(info["destination"] - info["cube_position"]) / NEAR_SCALE))
    # 6 mm and 2 cm from the target: a difference of a third of the feature's range.
    d = np.array([0.006, 0.02])
    assert np.exp(-d[0] / NEAR_SCALE) - np.exp(-d[1] / NEAR_SCALE) > 0.4
    assert feature_size("static_target", "raw") == 0 and feature_size("static_target", "features_near") == 2


def test_static_target_feature_is_the_distance_and_batches_work() -> None:
    env = make_env("static_target", "none", control_hz=250.0)
    obs, info = env.reset(seed=0)
    for _ in range(10):
        obs, _, _, _, info = env.step(np.array([0.3, 0.0, 0.0]))
    feats = task_features("static_target", obs)
    assert feats[-1] == pytest.approx(info["target_error"], abs=1e-9) and feats[-1] > 0.01
    batch = task_features("static_target", np.stack([obs, obs]))
    assert batch.shape == (2, 58)
    with pytest.raises(ValueError, match="57 values"):
        task_features("static_target", np.zeros(65))


def test_random_start_begins_away_from_the_target_and_is_seeded() -> None:
    env = RandomStart(make_env("static_target", "none", control_hz=250.0, human="out_of_reach"), max_steps=25)
    errors = []
    for seed in range(6):
        _, info = env.reset(seed=seed)
        errors.append(info["target_error"])
    assert max(errors) > 0.05  # some starts are well off the target (it starts on it)
    _, again = env.reset(seed=max(range(6), key=lambda i: errors[i]))
    assert again["target_error"] == pytest.approx(max(errors))
    assert RandomStart(gym.make(TASKS["static_target"]), max_steps=0).reset(seed=0)[1]["target_error"] < 1e-3


def test_person_curriculum_starts_without_the_person_and_ends_with_them() -> None:
    env = PersonCurriculum(make_env("static_target", "none", control_hz=250.0), episodes=3)
    present, closest = [], []
    for i in range(5):
        _, info = env.reset(seed=i) if i == 0 else env.reset()
        present.append(info["person_present"])
        d = np.inf
        for _ in range(150):  # 3 s: the default person walks up to the robot
            _, _, _, _, step_info = env.step(np.zeros(3))
            d = min(d, *step_info["distance"].values())
        closest.append(d)
    assert present[0] is False and present[3:] == [True, True]
    for p, d in zip(present, closest, strict=True):
        assert (d < 1.4) if p else (d > 1.5), (present, closest)
    assert PersonCurriculum(make_env("static_target", "none"), episodes=0).absent_probability() == 0.0


def test_person_curriculum_with_a_floor_keeps_that_share_without_the_person() -> None:
    env = PersonCurriculum(make_env("static_target", "none", control_hz=250.0), episodes=0, floor=0.5)
    present = []
    for i in range(40):
        _, info = env.reset(seed=i) if i == 0 else env.reset()
        present.append(info["person_present"])
    assert env.absent_probability() == 0.5 and 10 <= sum(present) <= 30
    env.episodes, env.resets = 4, 1
    assert env.absent_probability() == 0.75  # the falling share until it meets the floor
    with pytest.raises(ValueError, match="floor"):
        PersonCurriculum(make_env("static_target", "none"), episodes=0, floor=1.5)


def test_wrap_for_training_rejects_an_unknown_observation() -> None:
    with pytest.raises(ValueError, match="observation must be one of"):
        wrap_for_training(make_env("static_target", "none"), "static_target", observation="pixels")


def test_a_policy_trained_on_features_acts_on_the_registered_env(tmp_path: Path) -> None:
    pytest.importorskip("stable_baselines3")
    from baselines import train
    from baselines.rl import load_agent

    out = tmp_path / "run"
    argv = ["--algo", "sac", "--task", "pick_place", "--steps", "120", "--out", str(out), "--n-envs", "1",
            "--no-progress", "--control-hz", "250", "--observation", "features", "--random-start", "5"]
    assert train.main(argv) == 0
    record = json.loads((out / "model.json").read_text())
    assert record["observation"] == "features" and record["observation_space"] == [72]
    assert record["random_start"] == 5 and record["train_wall_s_this_run"] > 0
    env = gym.make(TASKS["pick_place"])
    agent = load_agent(out / "model.zip", env=env)
    obs, info = env.reset(seed=0)
    assert env.action_space.contains(agent(obs, info).astype(np.float32))


def test_training_episodes_can_be_truncated_early() -> None:
    env = wrap_for_training(make_env("static_target", "none", control_hz=250.0, human="out_of_reach"),
                            "static_target", episode_steps=4)
    env.reset(seed=0)
    ends = [env.step(np.zeros(3))[2:4] for _ in range(4)]
    assert ends == [(False, False)] * 3 + [(False, True)]  # truncated, not terminated
