"""Time the exact geometry on the safety filter's hot path: :class:`SkeletonObstacle`.

Run ``python -m benchmarks.bench_geometry``. Prints the mean microseconds per call for 1 and 3
robot points against 1 and 51 poses (the current pose plus 50 predicted ones):

* ``prepare``: ``SkeletonObstacle(poses)``, the pose-only work (once per 30 Hz camera frame);
* ``prepare+d_safe``: the same with per-region and per-(pose, joint) safe distances;
* ``query``: ``obstacle.query(points)`` per control tick, the per-region most critical place;
* ``query+d_safe``: the same on the obstacle with safe distances.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from functools import partial

import numpy as np

from hri_gym.geometry import SkeletonObstacle

# An upright person 0.6 m in front of the robot base, facing it (metres).
_PERSON = np.array(
    [
        [0.60, 0.00, 1.15],
        [0.60, 0.00, 1.40],
        [0.60, 0.00, 1.62],
        [0.60, 0.16, 1.40],
        [0.60, -0.16, 1.40],
        [0.62, 0.20, 1.14],
        [0.62, -0.20, 1.14],
        [0.75, 0.22, 0.95],
        [0.70, -0.21, 0.88],
    ]
)


def _mean_us(fn: Callable[[], object], repeats: int) -> float:
    for _ in range(min(200, repeats)):
        fn()
    start = time.perf_counter()
    for _ in range(repeats):
        fn()
    return (time.perf_counter() - start) / repeats * 1e6


def run(repeats: int = 2000, seed: int = 0) -> list[dict[str, float]]:
    """Return one row per (robot points, poses) case with the mean microseconds per call."""
    rng = np.random.default_rng(seed)
    d_region = np.array([0.10, 0.15, 0.20])  # arms, torso, head
    rows = []
    for n_points in (1, 3):
        for n_poses in (1, 51):
            points = rng.normal(scale=0.2, size=(n_points, 3)) + np.array([0.3, 0.0, 1.1])
            poses = _PERSON[None] + rng.normal(scale=0.02, size=(n_poses, 9, 3))
            d_safe = rng.uniform(0.0, 0.05, size=(n_poses, 9))
            plain = SkeletonObstacle(poses)
            safe = SkeletonObstacle(poses, d_safe_region=d_region, d_safe_joint=d_safe)
            rows.append(
                {
                    "points": n_points,
                    "poses": n_poses,
                    "prepare": _mean_us(partial(SkeletonObstacle, poses), repeats),
                    "prepare+d_safe": _mean_us(
                        partial(SkeletonObstacle, poses, d_safe_region=d_region, d_safe_joint=d_safe),
                        repeats,
                    ),
                    "query": _mean_us(partial(plain.query, points), repeats),
                    "query+d_safe": _mean_us(partial(safe.query, points), repeats),
                }
            )
    return rows


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=2000, help="calls per measurement")
    args = parser.parse_args(argv)
    rows = run(args.repeats)
    cols = ["prepare", "prepare+d_safe", "query", "query+d_safe"]
    print("mean microseconds per call (SkeletonObstacle)")
    header = f"{'points':>6} {'poses':>5} " + " ".join(f"{c:>16}" for c in cols)
    print(header)
    print("-" * len(header))
    for row in rows:
        cells = " ".join(f"{row[c]:16.1f}" for c in cols)
        print(f"{row['points']:>6} {row['poses']:>5} {cells}")


if __name__ == "__main__":
    main()
