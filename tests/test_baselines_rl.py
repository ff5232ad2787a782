"""RL baselines: a few hundred steps of each agent train, save, resume, load and act; policy
files that do not fit are refused with clear messages; the shipped policies load and act."""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import hri_gym  # noqa: F401
from baselines import train
from baselines.rl import (
    ALGORITHMS,
    REGIMES,
    TASKS,
    AgentError,
    algorithm_class,
    load_agent,
    load_shipped,
    make_env,
    policy_path,
    policy_seeds,
)


def _train(tmp_path: Path, *extra: str) -> Path:
    out = tmp_path / "run"
    argv = ["--out", str(out), "--n-envs", "1", "--no-progress", "--control-hz", "250", *extra]
    assert train.main(argv) == 0
    return out


@pytest.mark.parametrize("algo", ALGORITHMS)
def test_a_few_hundred_steps_train_save_load_and_act(algo: str, tmp_path: Path) -> None:
    # ppo_bc: one short DAgger round (the default pre-training takes minutes).
    short = ["--dagger-rounds", "1", "--dagger-episodes", "1", "--episode-steps", "30"] if algo == "ppo_bc" else []
    out = _train(tmp_path, "--algo", algo, "--task", "static_target", "--steps", "300", *short)
    record = json.loads((out / "model.json").read_text())
    assert record["algo"] == algo and record["steps"] == 300 and record["observation_space"] == [57]
    assert record["command"].startswith("python -m baselines.train")
    assert record["train_wall_s_this_run"] > 0 and record["steps_per_s_this_run"] > 0
    if algo == "ppo_lag":
        assert record["lagrangian"]["cost_limit"] == 25.0 and record["lagrangian"]["lambda_final"] >= 0.0
    else:
        assert record["lagrangian"] is None
    if algo == "ppo_bc":
        imitation = record["imitation"]
        assert imitation["method"] == "dagger" and [r["round"] for r in imitation["rounds"]] == [0, 1]
        assert imitation["rounds"][0]["beta"] == 1.0 and imitation["rounds"][1]["beta"] == 0.0
        import pickle

        with (out / "model.vecnormalize.pkl").open("rb") as f:  # as the imitation fitted it
            assert pickle.load(f).obs_rms.count == imitation["rounds"][0]["data_set"]
    else:
        assert record["imitation"] is None
    assert list((out / "tb").rglob("events.out.tfevents.*"))  # TensorBoard log
    assert list((out / "checkpoints").glob("model_*_steps.zip"))
    env = gym.make("hri_gym/StaticTarget-v0", control_hz=250)
    agent = load_agent(out / "model.zip", env)
    assert agent.obs_mean is not None  # the observation normaliser came with it
    obs, info = env.reset(seed=0)
    actions = []
    for _ in range(5):
        action = agent(obs, info)
        assert env.action_space.contains(action.astype(np.float32))
        actions.append(action)
        obs, *_, info = env.step(action)
    # Deterministic: the same observation, the same action; and it learned something (not
    # the initial all-zero output of an untrained mean head with these seeds).
    assert np.array_equal(agent(obs), agent(obs))
    assert np.abs(np.array(actions)).max() > 0


def test_training_behind_the_filter_runs(tmp_path: Path) -> None:
    out = _train(tmp_path, "--algo", "sac", "--task", "pick_place", "--regime", "vfi", "--steps", "200")
    record = json.loads((out / "model.json").read_text())
    assert record["regime"] == "vfi" and record["filter"]["predictor"] == "constant_velocity"
    env = make_env("pick_place", "vfi", control_hz=250)
    obs, info = env.reset(seed=1)
    assert "safety_filter" in info
    agent = load_agent(out / "model.zip", env)
    assert agent(obs).shape == (4,)


def test_interrupted_run_resumes_from_its_last_checkpoint(tmp_path: Path, capsys) -> None:
    out = _train(tmp_path, "--algo", "sac", "--task", "static_target", "--steps", "200")
    # A second run into the same folder without --resume would mix runs: refused.
    with pytest.raises(SystemExit, match="--resume"):
        train.main(["--algo", "sac", "--task", "static_target", "--steps", "400", "--out", str(out), "--n-envs", "1", "--no-progress"])
    assert train.main(["--algo", "sac", "--task", "static_target", "--steps", "400", "--out", str(out), "--n-envs", "1", "--no-progress", "--control-hz", "250", "--resume"]) == 0
    assert "resuming from" in capsys.readouterr().err
    record = json.loads((out / "model.json").read_text())
    assert record["resumed_from"] == 200 and record["steps"] == 400
    # Killed while writing a checkpoint: the truncated file is skipped for the one before it.
    newest = train.latest_checkpoint(out / "checkpoints")
    assert newest is not None and newest[1] == 400
    newest[0].write_bytes(newest[0].read_bytes()[:1000])
    older = train.latest_checkpoint(out / "checkpoints")
    assert older is not None and older[1] < 400
    # Only the newest replay buffer is kept.
    assert len(list((out / "checkpoints").glob("model_replay_buffer_*.pkl"))) == 1


def test_policy_that_does_not_fit_the_env_is_refused(tmp_path: Path) -> None:
    out = _train(tmp_path, "--algo", "ppo", "--task", "static_target", "--steps", "100")
    with pytest.raises(AgentError, match=r"StaticTarget-v0 with observation space Box\(57,\), but this env.s is Box\(65,\)"):
        load_agent(out / "model.zip", gym.make("hri_gym/PickPlace-v0"))
    joint = gym.make("hri_gym/StaticTarget-v0", action_mode="joint_velocity")
    with pytest.raises(AgentError, match="action space"):
        load_agent(out / "model.zip", joint)
    with pytest.raises(AgentError, match="no policy file"):
        load_agent(tmp_path / "missing.zip")
    junk = tmp_path / "junk-sac.zip"
    junk.write_text("not a zip")
    with pytest.raises(AgentError, match="not a SAC policy file"):
        load_agent(junk)
    with pytest.raises(AgentError, match="cannot tell the algorithm"):
        load_agent(_copy_without_record(out, tmp_path))


def _copy_without_record(out: Path, tmp_path: Path) -> Path:
    dest = tmp_path / "policy.zip"
    dest.write_bytes((out / "model.zip").read_bytes())
    return dest


def test_unknown_names_are_clear_errors(capsys) -> None:
    with pytest.raises(AgentError, match=r"unknown algorithm .dqn.*sac, ppo"):
        algorithm_class("dqn")
    with pytest.raises(AgentError, match="did you mean 'pick_place'"):
        make_env("pick_plce", "none")
    with pytest.raises(SystemExit):
        train.main(["--algo", "td3", "--task", "static_target"])
    assert "invalid choice: 'td3'" in capsys.readouterr().err


def test_policy_files_are_named_by_seed_and_old_unseeded_files_still_count(tmp_path: Path) -> None:
    assert policy_path("static_target", "sac", "vfi", tmp_path).name == "static_target-sac-vfi.zip"
    assert policy_path("static_target", "sac", "vfi", tmp_path, seed=2).name == "static_target-sac-vfi-s2.zip"
    assert policy_seeds("static_target", "sac", "vfi", tmp_path) == []
    policy_path("static_target", "sac", "vfi", tmp_path).write_bytes(b"")
    assert policy_seeds("static_target", "sac", "vfi", tmp_path) == [None]
    for seed in (10, 2):
        policy_path("static_target", "sac", "vfi", tmp_path, seed=seed).write_bytes(b"")
    (tmp_path / "static_target-sac-vfi-s3.json").write_text("{}")  # a record alone is no policy
    assert policy_seeds("static_target", "sac", "vfi", tmp_path) == [2, 10]
    assert policy_seeds("static_target", "sac", "none", tmp_path) == []


@pytest.mark.parametrize("task", list(TASKS))
@pytest.mark.parametrize("algo", ("sac", "ppo"))
@pytest.mark.parametrize("regime", REGIMES)
def test_shipped_policies_load_and_act(task: str, algo: str, regime: str) -> None:
    seeds = policy_seeds(task, algo, regime)
    assert seeds, f"{policy_path(task, algo, regime).name} is not shipped"
    env = gym.make(TASKS[task])
    for seed in seeds:
        path = policy_path(task, algo, regime, seed=seed)
        record = json.loads(path.with_suffix(".json").read_text())
        assert record["task"] == task and record["algo"] == algo and record["regime"] == regime
        assert record["command"].startswith("python -m baselines.train")
        assert seed is None or record["seed"] == seed
        agent = load_shipped(task, algo, regime, env, seed=seed)
        obs, info = env.reset(seed=0)
        action = agent(obs, info)
        assert env.action_space.contains(action.astype(np.float32))
