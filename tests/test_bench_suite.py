"""The benchmark suite end to end through `benchmarks.suite.main`: a tiny experiment, resume,
determinism, failures, bad input, and the process pool / Ray backends agreeing."""

from __future__ import annotations

import csv
import importlib.util
import os
from pathlib import Path

import numpy as np
import pytest

from benchmarks import episode, suite
from benchmarks.episode_metrics import COMPUTE_COLUMNS
from benchmarks.spec import ExperimentError, experiment_names, load_experiment, resolve

TINY = """
title = "tiny"
env = "hri_gym/StaticTarget-v0"
policy = "go_to_target"
duration = 2.0
quick_duration = 1.0
headline = ["time_inside_any", "min_distance_head"]

[scenario]
name = "approach_stay_leave"
params = { start_distance = 1.4, stay_distance = 0.8, wait = 0.0, stay = 1.0, away = 0.5 }

[filter]
d_safe = { arms = 0.0, torso = 0.0, head = 1.0 }

[[axis]]
name = "method"
levels = [
  { label = "none", predictor = "none" },
  { label = "cv", predictor = "constant_velocity", k_sigma = 0.2 },
]
"""


@pytest.fixture()
def tiny(tmp_path: Path) -> Path:
    path = tmp_path / "tiny.toml"
    path.write_text(TINY)
    return path


def _rows(out: Path) -> list[dict[str, str]]:
    with (out / "episodes.csv").open() as f:
        return list(csv.DictReader(f))


def _table(out: Path) -> list[tuple[str, ...]]:
    """The deterministic part of episodes.csv (no wall-clock columns), sorted."""
    rows = _rows(out)
    keep = [k for k in rows[0] if k not in COMPUTE_COLUMNS]
    return sorted(tuple(r[k] for k in keep) for r in rows)


def test_shipped_experiments_validate() -> None:
    names = experiment_names()
    assert names[:4] == ["prediction", "jacobians", "entities", "pick-place"]
    for n in names:
        exp = resolve(n)
        assert exp.conditions and exp.headline
    pred = resolve("prediction")
    assert len(pred.conditions) == 96  # 4 safe-distance settings x 8 methods x 3 people
    ents = resolve("entities")
    assert {tuple(c.settings["entities"]) for c in ents.conditions} == {
        ("ee",),
        ("ee", "joint6"),
        ("ee", "joint6", "panda_link4"),
    }


def test_tiny_experiment_end_to_end_and_resume(tiny: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "out"
    argv = [str(tiny), "--seeds", "2", "--out", str(out), "--workers", "1"]
    assert suite.main(argv) == 0
    captured = capsys.readouterr()
    assert "== tiny: tiny (2 seed(s)) ==" in captured.out
    assert "cv" in captured.out
    rows = _rows(out)
    assert len(rows) == 4  # 2 conditions x 2 seeds
    assert {r["status"] for r in rows} == {"ok"}
    assert float(rows[0]["duration_s"]) == pytest.approx(2.0)
    assert (out / "summary.md").read_text().startswith("# hri-gym benchmark")
    assert (out / "summary.csv").is_file()
    assert (out / "plots" / "tiny_distance.png").is_file()
    assert (out / "plots" / "tiny_bars.png").is_file()
    assert len(list((out / "episodes").glob("*.json"))) == 4
    first = _table(out)
    # A rerun loads everything stored and runs nothing.
    assert suite.main([*argv, "--no-plots"]) == 0
    assert "(4 stored, 0 to run)" in capsys.readouterr().err
    assert _table(out) == first
    # Same seeds from scratch: the same numbers.
    assert suite.main([*argv, "--restart", "--no-plots"]) == 0
    assert _table(out) == first
    # The run as a DataFrame: one row per episode, and the summary a groupby of it.
    import pandas as pd

    from benchmarks import load_results
    from benchmarks.report import summarize

    frame = load_results(out)
    assert isinstance(frame, pd.DataFrame) and len(frame) == 4
    assert list(frame.columns) == list(_rows(out)[0])
    means = frame.groupby("condition", sort=False)["min_distance_head"].mean()
    table = summarize(load_results(out), ["min_distance_head"]).set_index("condition")
    np.testing.assert_allclose(table["min_distance_head_mean"].astype(float), means, rtol=1e-9)
    assert list(table["n"]) == [2, 2]
    # Without episodes.csv (interrupted before the tables), from the episode files: same rows.
    (out / "episodes.csv").unlink()
    again = load_results(out)
    assert sorted(again["key"]) == sorted(frame["key"])
    with pytest.raises(FileNotFoundError, match="no benchmark results"):
        load_results(tmp_path / "nothing-here")


def test_interrupted_run_resumes_cleanly(tiny: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "out"
    argv = [str(tiny), "--seeds", "1", "--out", str(out), "--workers", "1", "--no-plots"]
    assert suite.main(argv) == 0
    files = sorted((out / "episodes").glob("*.json"))
    # Simulate an interruption: one result lost, a half-written temporary file, a corrupt file.
    files[0].unlink()
    (out / "episodes" / f"{files[0].stem}.json.tmp999").write_text('{"half')
    files[1].write_text('{"status": "ok", "trunc')
    capsys.readouterr()
    assert suite.main(argv) == 0
    assert "(0 stored, 2 to run)" in capsys.readouterr().err
    assert not list((out / "episodes").glob("*.tmp*"))
    assert len(_rows(out)) == 2


def test_crashing_episode_is_reported_and_the_rest_finish(
    tiny: Path, tmp_path: Path, monkeypatch, capsys
) -> None:
    real = episode._run_spec

    def flaky(spec):
        if spec["condition"] == "cv" and spec["seed"] == 1:
            raise RuntimeError("boom in the physics")
        return real(spec)

    monkeypatch.setattr(episode, "_run_spec", flaky)
    out = tmp_path / "out"
    argv = [str(tiny), "--seeds", "2", "--out", str(out), "--workers", "1", "--no-plots"]
    assert suite.main(argv) == 1
    err = capsys.readouterr().err
    assert "FAILED tiny cv seed 1: RuntimeError: boom in the physics" in err
    rows = _rows(out)
    assert len(rows) == 4
    failed = [r for r in rows if r["status"] == "failed"]
    assert len(failed) == 1 and "boom" in failed[0]["error"]
    assert "1 failed" in (out / "summary.md").read_text()
    # A rerun retries only the failed episode.
    monkeypatch.setattr(episode, "_run_spec", real)
    assert suite.main(argv) == 0
    assert "(3 stored, 1 to run)" in capsys.readouterr().err


def test_bad_experiment_field_is_a_clear_error(tmp_path: Path, capsys) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text(TINY.replace("[filter]", "[filter]\netad = 1.0"))
    with pytest.raises(ExperimentError, match=r"unknown field 'etad' \(did you mean 'eta_d'\?\)"):
        load_experiment(bad)
    assert suite.main([str(bad), "--out", str(tmp_path / "o")]) == 2
    assert "unknown field 'etad'" in capsys.readouterr().err
    wrong_type = tmp_path / "wrong.toml"
    wrong_type.write_text(TINY.replace("duration = 2.0", 'duration = "long"'))
    with pytest.raises(ExperimentError, match="'duration' must be"):
        load_experiment(wrong_type)
    bad_pred = tmp_path / "pred.toml"
    bad_pred.write_text(TINY.replace('predictor = "none"', 'predictor = "crystal_ball"'))
    with pytest.raises(ExperimentError, match="predictor must be one of"):
        load_experiment(bad_pred)


def test_unknown_experiment_and_options(tmp_path: Path, capsys) -> None:
    assert suite.main(["predicton", "--out", str(tmp_path)]) == 2
    assert "did you mean 'prediction'" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        suite.main(["all", "--frobnicate"])
    with pytest.raises(SystemExit):
        suite.main(["all", "--seeds", "many"])
    assert suite.parse_seeds("3") == [0, 1, 2]
    assert suite.parse_seeds("2-4") == [2, 3, 4]
    assert suite.parse_seeds("5,1") == [5, 1]


@pytest.mark.skipif(os.geteuid() == 0, reason="root can write anywhere")
def test_unwritable_output_folder(tiny: Path, tmp_path: Path, capsys) -> None:
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        assert suite.main([str(tiny), "--out", str(ro / "x")]) == 2
        assert "not writable" in capsys.readouterr().err
    finally:
        ro.chmod(0o700)


def test_output_path_that_is_a_file(tiny: Path, tmp_path: Path, capsys) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    assert suite.main([str(tiny), "--out", str(blocker / "sub")]) == 2
    assert "not writable" in capsys.readouterr().err


def test_process_pool_matches_inline(tiny: Path, tmp_path: Path) -> None:
    a, b = tmp_path / "inline", tmp_path / "pool"
    assert (
        suite.main([str(tiny), "--seeds", "1", "--out", str(a), "--workers", "1", "--no-plots"])
        == 0
    )
    assert (
        suite.main([str(tiny), "--seeds", "1", "--out", str(b), "--workers", "2", "--no-plots"])
        == 0
    )
    assert _table(a) == _table(b)


@pytest.mark.skipif(
    importlib.util.find_spec("ray") is None, reason="ray is not installed (pip install 'ray>=2.9')"
)
def test_ray_backend_matches_process_pool(tiny: Path, tmp_path: Path) -> None:
    import ray

    try:  # a container may not let Ray start (shared memory, process limits): that is not ours
        ray.init(num_cpus=1, include_dashboard=False)
    except Exception as err:
        pytest.skip(f"Ray does not start on this machine: {type(err).__name__}: {err}")
    ray.shutdown()
    a, b = tmp_path / "pool", tmp_path / "ray"
    assert (
        suite.main([str(tiny), "--seeds", "1", "--out", str(a), "--workers", "2", "--no-plots"])
        == 0
    )
    assert (
        suite.main(
            [
                str(tiny),
                "--seeds",
                "1",
                "--out",
                str(b),
                "--workers",
                "2",
                "--no-plots",
                "--backend",
                "ray",
            ]
        )
        == 0
    )
    assert _table(a) == _table(b)
