"""Compare two benchmark runs' ``episodes.csv``, timing columns aside: is every result the same?

Run: ``python -m benchmarks.compare_episodes BEFORE/episodes.csv AFTER/episodes.csv``. Rows are
matched by ``key`` (or experiment, condition, seed); for every other column it prints the
largest absolute difference over the matched rows (numbers), or how many rows differ (text),
and the rows only one side has. The timing columns (wall time, per-tick times, real-time
factor) move between runs and are left out.
"""

from __future__ import annotations

import argparse
import csv
import math
from pathlib import Path

#: Columns that measure the run's speed, not its result.
TIMING_COLUMNS = frozenset(
    {"wall_s", "solve_us_per_tick", "step_us_per_tick", "predictor_ms_per_call", "predictor_us_per_tick",
     "realtime_factor"}
)


def _rows(path: Path) -> dict[str, dict[str, str]]:
    with path.open(newline="") as f:
        rows = list(csv.DictReader(f))
    out = {}
    for r in rows:
        key = r.get("key") or f"{r.get('experiment')}|{r.get('condition')}|{r.get('seed')}"
        out[key] = r
    return out


def _number(text: str) -> float | None:
    try:
        return float(text)
    except ValueError:
        return None


def _difference(va: str, vb: str) -> tuple[bool, float]:
    """Whether two cells are both numbers, and how far apart they are: ``|a - b|`` (0 for two
    NaN, inf for one), or for text 0 when equal and inf when not."""
    na, nb = _number(va), _number(vb)
    if na is None or nb is None:
        return False, 0.0 if va == vb else math.inf
    if math.isnan(na) or math.isnan(nb):
        return True, 0.0 if math.isnan(na) and math.isnan(nb) else math.inf
    return True, abs(na - nb)


def compare(before: Path, after: Path) -> tuple[dict[str, tuple[float, int]], list[str], list[str], int]:
    """Per column: (largest absolute difference of numbers, rows whose text differs); the keys
    only before and only after; the number of matched rows."""
    a, b = _rows(before), _rows(after)
    common = sorted(set(a) & set(b))
    columns: dict[str, tuple[float, int]] = {}
    for key in common:
        ra, rb = a[key], b[key]
        for col in sorted(set(ra) | set(rb)):
            if col in TIMING_COLUMNS:
                continue
            diff, texts = columns.get(col, (0.0, 0))
            numbers, d = _difference(ra.get(col, ""), rb.get(col, ""))
            columns[col] = (max(diff, d), texts) if numbers else (diff, texts + (d > 0))
    return columns, sorted(set(a) - set(b)), sorted(set(b) - set(a)), len(common)


def moved(before: Path, after: Path, tol: float) -> dict[str, list[str]]:
    """The matched episodes where a result column differs by more than ``tol`` (numbers,
    absolute) or at all (text), by experiment."""
    a, b = _rows(before), _rows(after)
    out: dict[str, list[str]] = {}
    for key in sorted(set(a) & set(b)):
        ra, rb = a[key], b[key]
        for col in set(ra) | set(rb):
            if col in TIMING_COLUMNS:
                continue
            if _difference(ra.get(col, ""), rb.get(col, ""))[1] > tol:
                out.setdefault(ra.get("experiment", "?"), []).append(key)
                break
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("before", type=Path)
    parser.add_argument("after", type=Path)
    parser.add_argument("--all", action="store_true", help="print the columns that agree exactly too")
    parser.add_argument("--tol", type=float, default=None,
                        help="also count, per experiment, the episodes with a result beyond this absolute difference")
    args = parser.parse_args(argv)
    columns, only_a, only_b, n = compare(args.before, args.after)
    print(f"{n} episodes in both; {len(only_a)} only before, {len(only_b)} only after")
    print(f"{'column':>32} {'max |diff|':>12} {'text rows differ':>17}")
    same = 0
    for col, (diff, texts) in columns.items():
        if diff == 0 and texts == 0 and not args.all:
            same += 1
            continue
        print(f"{col:>32} {diff:12.3g} {texts:17d}")
    print(f"{same} more columns identical")
    for key in only_a[:10] + only_b[:10]:
        print("unmatched:", key)
    if args.tol is not None:
        changed = moved(args.before, args.after, args.tol)
        print(f"episodes with a result beyond {args.tol:g}: {sum(map(len, changed.values()))} of {n}")
        for experiment, keys in sorted(changed.items()):
            print(f"{experiment:>32} {len(keys):5d}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
