"""`benchmarks.compare_episodes`: per-column differences, timing columns aside, and the
episodes that moved beyond a tolerance."""

from __future__ import annotations

import csv
from pathlib import Path

from benchmarks.compare_episodes import compare, moved


def _write(path: Path, rows: list[dict[str, str]]) -> Path:
    with path.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    return path


def test_differences_and_moved_episodes(tmp_path: Path) -> None:
    base = {"experiment": "prediction", "condition": "vae", "wall_s": "1.0", "min_margin": "0.25", "status": "ok"}
    before = _write(tmp_path / "a.csv", [base | {"seed": "0"}, base | {"seed": "1"}, base | {"seed": "2"}])
    after = _write(tmp_path / "b.csv", [
        base | {"seed": "0", "wall_s": "9.0"},  # a timing column: not a result
        base | {"seed": "1", "min_margin": "0.2500001"},
        base | {"seed": "3", "status": "failed"},
    ])
    columns, only_before, only_after, n = compare(before, after)
    assert n == 2 and len(only_before) == 1 and len(only_after) == 1
    assert "wall_s" not in columns
    assert abs(columns["min_margin"][0] - 1e-7) < 1e-12 and columns["status"] == (0.0, 0)
    assert moved(before, after, 1e-6) == {}
    assert moved(before, after, 1e-8) == {"prediction": ["prediction|vae|1"]}
