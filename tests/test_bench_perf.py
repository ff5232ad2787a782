"""`bench perf`'s own measurement loop runs and returns sane numbers (a short run)."""

from __future__ import annotations

import math

from benchmarks.perf import filter_ticks


def test_filter_ticks_short_run() -> None:
    for horizon, entities in ((0, ("ee",)), (10, ("ee", "joint6"))):
        median, p99, stopped = filter_ticks(horizon, entities, ticks=150)
        assert math.isfinite(median) and 0 < median <= p99
        assert 0.0 <= stopped <= 1.0


def test_perf_table_measures_every_row_in_one_run(tmp_path) -> None:
    """A quick run (no RL) fills every key of perf.json with a finite number and the table
    has its rows; nothing about the times themselves is asserted."""
    from benchmarks.perf import measure, table
    from hri_gym.safety.qp import BACKENDS

    r = measure(quick=True, rl=False)
    for key in (
        "mj_step_us", "env_tick_us", "env_tick_filter_cv_us", "env_tick_filter_learned_us",
        "env_tick_filter_cv_python_us", "env_tick_filter_learned_python_us",
        "geometry_query_us", "qp_solve_piqp_us", "qp_solve_daqp_us", "qp_solve_goldfarb_idnani_us",
        "qp_backends_max_diff",
        "filter_tick_us", "predictor_update_learned_us", "rtf_no_filter", "rtf_filter_cv",
        "rtf_filter_learned",
    ):
        assert math.isfinite(r[key]) and r[key] >= 0, key
    assert r["machine"] and r["default_solver"] in BACKENDS
    assert r["qp_backends_unequal_reports"] == 0
    lines = table(r)
    assert len(lines) >= 14 and all(line.startswith("|") for line in lines)
