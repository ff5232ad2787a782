"""`hri-gym bench baselines`: the experiment file, the new condition keys, and a tiny run with
every method and an RL agent on both tasks."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

from benchmarks import suite
from benchmarks.spec import ExperimentError, episode_specs, load_experiment, resolve

TINY = """
title = "tiny baselines"
env = "hri_gym/StaticTarget-v0"
policy = "go_to_target"
duration = 1.0
headline = ["success", "time_inside_any", "stop_fraction", "mean_speed"]

[scenario]
name = "approach_stay_leave"
params = { start_distance = 1.2, stay_distance = 0.5, wait = 0.0, stay = 1.0, away = 0.5 }

[filter]
d_safe = { arms = 0.4, torso = 0.5, head = 0.6 }

[[axis]]
name = "task"
levels = [
  { label = "static" },
  { label = "pick", env = "hri_gym/PickPlace-v0", policy = "pick_place", scenario = "beside_path", params = {}, duration = 1.2 },
]

[[axis]]
name = "controller"
levels = [
  { label = "none", method = "none" },
  { label = "vfi", method = "vfi", predictor = "constant_velocity" },
  { label = "apf", method = "potential_field", method_options = { influence = 0.3 } },
  { label = "ssm", method = "separation_monitoring" },
  { label = "sac", policy = "agent", agent = "sac", trained_with = "none", method = "none" },
]
"""


def test_the_baselines_experiment_covers_methods_agents_and_both_tasks() -> None:
    exp = resolve("baselines")
    # 2 tasks x (5 scripted + 2 agents x 3 regimes + PPO-Lagrangian x 2 + PPO-BC x 2) x 3 people
    assert len(exp.conditions) == 90
    specs = episode_specs(exp, [0], quick=False, series_seed=0)
    envs = {s["env"] for s in specs}
    assert envs == {"hri_gym/StaticTarget-v0", "hri_gym/PickPlace-v0"}
    methods = {(s["policy"], s["method"]) for s in specs}
    assert {("go_to_target", m) for m in ("none", "vfi", "potential_field", "separation_monitoring")} <= methods
    agents = {(s["agent"], s["trained_with"], s["method"]) for s in specs if s["policy"] == "agent"}
    assert agents == {
        (a, trained, method)
        for a in ("sac", "ppo")
        for trained, method in (("none", "none"), ("vfi", "vfi"), ("none", "vfi"))
    } | {(a, "none", method) for a in ("ppo_lag", "ppo_bc") for method in ("none", "vfi")}
    recorded = [
        s for s in episode_specs(exp, [0, 1, 12], quick=False, series_seed=0)
        if s["condition"].startswith("static/") and s["condition"].endswith("/recorded")
    ]
    assert [s["scenario"] for s in recorded[:3]] == [
        "buetepage/shaking/pair_1_rec_0_user_1", "thumm/CollaborativeHammering/8", "buetepage/waving/pair_1_rec_0_user_1",
    ]  # seed i plays clip i mod 10
    assert recorded[0]["scenario_params"] == {"position": [1.2, 0.0]}
    pick = [s for s in specs if s["env"] == "hri_gym/PickPlace-v0"]
    assert {s["policy"] for s in pick} == {"pick_place", "agent"}
    assert {s["scenario"] for s in pick if s["people"] != "recorded"} == {"beside_path"}
    assert {tuple(s["scenario_params"]["position"]) for s in pick if s["people"] == "recorded"} == {(1.0, 0.0)}
    assert {s["duration"] for s in pick} == {10.0}  # cut for the 30-min budget (issue 13)


@pytest.mark.parametrize(
    ("level", "message"),
    [
        ('{ label = "x", method = "shield" }', "method must be one of"),
        ('{ label = "x", policy = "agent" }', "has policy 'agent' but no 'agent'"),
        ('{ label = "x", policy = "agent", agent = "sac", trained_with = "cbf" }', "trained_with must be one of"),
        ('{ label = "x", env = "hri_gym/Nope-v0" }', "unknown env"),
        ('{ label = "x", duration = -1.0 }', "duration must be > 0"),
        ('{ label = "x", scenario = "recorded" }', "needs params.clips"),
        ('{ label = "x", scenario = "recorded", params = { clips = ["cmu/01"] } }', "needs params.clips"),
    ],
)
def test_bad_condition_keys_are_clear_errors(tmp_path: Path, level: str, message: str) -> None:
    head, _, _ = TINY.partition("[[axis]]")
    path = tmp_path / "bad.toml"
    path.write_text(head + f'[[axis]]\nname = "a"\nlevels = [{level}]\n')
    with pytest.raises(ExperimentError, match=message):
        load_experiment(path)


def test_tiny_baselines_run_on_both_tasks(tmp_path: Path, capsys) -> None:
    pytest.importorskip("stable_baselines3")
    path = tmp_path / "tiny.toml"
    path.write_text(TINY)
    out = tmp_path / "out"
    assert suite.main([str(path), "--seeds", "1", "--out", str(out), "--workers", "1", "--no-plots"]) == 0
    text = capsys.readouterr().out
    with (out / "episodes.csv").open() as f:
        rows = {r["condition"]: r for r in csv.DictReader(f)}
    assert set(rows) == {f"{t}/{c}" for t in ("static", "pick") for c in ("none", "vfi", "apf", "ssm", "sac")}
    assert {r["status"] for r in rows.values()} == {"ok"}
    for label in ("success", "mean_speed", "time_inside_any"):
        assert label in text
    assert float(rows["static/none"]["stop_fraction"]) == 0.0
    assert float(rows["pick/sac"]["duration_s"]) == pytest.approx(1.2, abs=0.03)


def test_missing_agent_rows_are_skipped_with_a_note(tmp_path: Path, monkeypatch, capsys) -> None:
    import baselines.rl

    monkeypatch.setattr(baselines.rl, "POLICY_DIR", tmp_path / "empty")
    head, _, _ = TINY.partition("[[axis]]")
    path = tmp_path / "tiny.toml"
    path.write_text(
        head
        + '[[axis]]\nname = "c"\nlevels = [{ label = "none", method = "none" }, '
        '{ label = "ppo", policy = "agent", agent = "ppo", trained_with = "vfi", method = "vfi" }]\n'
    )
    out = tmp_path / "out"
    assert suite.main([str(path), "--seeds", "1", "--out", str(out), "--workers", "1", "--no-plots"]) == 0
    err = capsys.readouterr().err
    assert "RL policy static_target-ppo-vfi is not available" in err
    with (out / "episodes.csv").open() as f:
        assert [r["condition"] for r in csv.DictReader(f)] == ["none"]
    assert "RL rows static_target-ppo-vfi skipped" in (out / "summary.md").read_text()


def test_recorded_clips_run_when_the_data_is_here_and_are_skipped_without(tmp_path: Path, monkeypatch, capsys) -> None:
    head, _, _ = TINY.partition("[[axis]]")
    path = tmp_path / "rec.toml"
    path.write_text(
        head
        + '[[axis]]\nname = "t"\nlevels = [{ label = "rec", scenario = "recorded", '
        'params = { clips = ["buetepage/waving/pair_1_rec_0_user_1"], position = [1.2, 0.0] } }]\n'
        + '[[axis]]\nname = "c"\nlevels = [{ label = "none", method = "none" }, { label = "apf", method = "potential_field" }]\n'
    )
    out = tmp_path / "out"
    monkeypatch.setenv("HRI_GYM_DATA", str(tmp_path / "no-data"))
    assert suite.main([str(path), "--seeds", "1", "--out", str(out), "--workers", "1", "--no-plots"]) == 0
    assert "recorded clip(s) are not in the data folder" in capsys.readouterr().err
    assert "rows of 1 recorded clip(s) skipped: no data" in (out / "summary.md").read_text()
    monkeypatch.undo()
    if not suite.clip_available("buetepage/waving/pair_1_rec_0_user_1"):
        pytest.skip("the Bütepage data is not here (HRI_GYM_DATA)")
    assert suite.main([str(path), "--seeds", "1", "--out", str(out), "--workers", "1", "--no-plots"]) == 0
    with (out / "episodes.csv").open() as f:
        rows = {r["condition"]: r for r in csv.DictReader(f)}
    assert set(rows) == {"rec/none", "rec/apf"}
    assert rows["rec/none"]["scenario"] == "buetepage/waving/pair_1_rec_0_user_1"
    assert {r["status"] for r in rows.values()} == {"ok"}


def test_rl_rows_run_every_shipped_policy_seed(tmp_path: Path, monkeypatch) -> None:
    import shutil

    import baselines.rl

    shipped = baselines.rl.policy_path("static_target", "sac", "none")
    if not shipped.is_file():
        shipped = baselines.rl.policy_path("static_target", "sac", "none", seed=baselines.rl.policy_seeds("static_target", "sac", "none")[0])
    folder = tmp_path / "policies"
    folder.mkdir()
    for seed in (0, 4):
        dest = baselines.rl.policy_path("static_target", "sac", "none", folder, seed=seed)
        for src, dst in ((shipped, dest), (baselines.rl.normalizer_path(shipped), baselines.rl.normalizer_path(dest))):
            shutil.copyfile(src, dst)
        dest.with_suffix(".json").write_text(shipped.with_suffix(".json").read_text())
    monkeypatch.setattr(baselines.rl, "POLICY_DIR", folder)
    head, _, _ = TINY.partition("[[axis]]")
    path = tmp_path / "seeds.toml"
    path.write_text(
        head + '[[axis]]\nname = "c"\nlevels = [{ label = "none", method = "none" }, '
        '{ label = "sac", policy = "agent", agent = "sac", trained_with = "none", method = "none" }]\n'
    )
    specs = episode_specs(load_experiment(path), [0, 1], quick=False, series_seed=0)
    agent_specs = [s for s in specs if s["policy"] == "agent"]
    assert sorted((s["seed"], s["agent_seed"]) for s in agent_specs) == [(0, 0), (0, 4), (1, 0), (1, 4)]
    assert len({s["key"] for s in agent_specs}) == 4
    assert all("agent_seed" not in s for s in specs if s["policy"] != "agent")
    out = tmp_path / "out"
    assert suite.main([str(path), "--seeds", "1", "--out", str(out), "--workers", "1", "--no-plots"]) == 0
    with (out / "episodes.csv").open() as f:
        rows = [r for r in csv.DictReader(f) if r["condition"] == "sac"]
    assert len(rows) == 2 and {r["status"] for r in rows} == {"ok"}
    assert "| sac | 2 |" in (out / "summary.md").read_text()
