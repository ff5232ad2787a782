"""Time the exact geometry on the safety filter's hot path: skeleton distances + per-region minimum.

Run ``python -m benchmarks.bench_geometry``. Prints the mean microseconds per call for 1 and 3
robot points against 1 and 51 poses (the current pose plus 50 predicted ones):

* ``raw``: ``skeleton_distances(points, poses)`` from arrays, then ``region_min()``;
* ``prepared``: the poses prepared once with ``human_primitives`` (as at 30 Hz camera frames),
  then ``skeleton_distances`` + ``region_min()`` per control tick;
* ``prepared+d_safe``: the same with per-(pose, joint) and per-region safe distances;
* ``overall``: prepared, then ``overall_min()`` (the thesis's one-Jacobian variant).
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from functools import partial

import numpy as np

from hri_gym.geometry import (
    ClosestPrimitive,
    HumanPrimitives,
    human_primitives,
    skeleton_distances,
)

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


def _regions(
    points: np.ndarray,
    poses: np.ndarray | HumanPrimitives,
    d_safe: np.ndarray | None = None,
    d_region: np.ndarray | None = None,
) -> ClosestPrimitive:
    return skeleton_distances(points, poses).region_min(d_safe, d_region)


def _overall(points: np.ndarray, poses: HumanPrimitives) -> ClosestPrimitive:
    return skeleton_distances(points, poses).overall_min()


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
            prepared = human_primitives(poses)
            rows.append(
                {
                    "points": n_points,
                    "poses": n_poses,
                    "raw": _mean_us(partial(_regions, points, poses), repeats),
                    "prepared": _mean_us(partial(_regions, points, prepared), repeats),
                    "prepared+d_safe": _mean_us(
                        partial(_regions, points, prepared, d_safe, d_region), repeats
                    ),
                    "overall": _mean_us(partial(_overall, points, prepared), repeats),
                    "human_primitives": _mean_us(partial(human_primitives, poses), repeats),
                }
            )
    return rows


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=2000, help="calls per measurement")
    args = parser.parse_args(argv)
    rows = run(args.repeats)
    cols = ["raw", "prepared", "prepared+d_safe", "overall", "human_primitives"]
    print("mean microseconds per call (skeleton_distances + region min unless noted)")
    header = f"{'points':>6} {'poses':>5} " + " ".join(f"{c:>16}" for c in cols)
    print(header)
    print("-" * len(header))
    for row in rows:
        cells = " ".join(f"{row[c]:16.1f}" for c in cols)
        print(f"{row['points']:>6} {row['poses']:>5} {cells}")


if __name__ == "__main__":
    main()
