"""`bench perf`'s own measurement loop runs and returns sane numbers (a short run)."""

from __future__ import annotations

import math

from benchmarks.perf import filter_ticks


def test_filter_ticks_short_run() -> None:
    for horizon, entities in ((0, ("ee",)), (10, ("ee", "joint6"))):
        median, p99, stopped = filter_ticks(horizon, entities, ticks=150)
        assert math.isfinite(median) and 0 < median <= p99
        assert 0.0 <= stopped <= 1.0
