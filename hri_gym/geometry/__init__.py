"""Exact distances and closest places from robot points to the person: points, segments, the
bounded torso triangle.

- :mod:`~hri_gym.geometry.primitives`: the case codes and the tables of the 17 skeleton
  primitives (9 points, 7 segments, 1 torso triangle) and their regions;
- :mod:`~hri_gym.geometry.obstacle`: :class:`SkeletonObstacle` (the person as the control loop's
  obstacle: prepared per camera frame, queried per control tick), :class:`CriticalPoints` (its
  answer) and :func:`pose_region_distances` (one pose, distances only: the env's metrics);
- :mod:`~hri_gym.geometry.kernels`: their compiled passes, with the numpy references beside them.

The exhaustive primitive-level reference the tests hold the obstacle to lives in
``tests/geometry_reference.py``.
"""

from hri_gym.geometry.obstacle import CriticalPoints, SkeletonObstacle, pose_region_distances
from hri_gym.geometry.primitives import (
    EDGES,
    MISSING,
    N_PRIMITIVES,
    PLANE,
    POINT,
    PRIMITIVE_JOINTS,
    PRIMITIVE_KIND,
    PRIMITIVE_NAMES,
    PRIMITIVE_REGION,
    REGION_MASK,
    SEGMENT,
    TRIANGLE_EDGES,
    TRIANGLE_INDEX,
)

__all__ = [
    "EDGES",
    "MISSING",
    "N_PRIMITIVES",
    "PLANE",
    "POINT",
    "PRIMITIVE_JOINTS",
    "PRIMITIVE_KIND",
    "PRIMITIVE_NAMES",
    "PRIMITIVE_REGION",
    "REGION_MASK",
    "SEGMENT",
    "TRIANGLE_EDGES",
    "TRIANGLE_INDEX",
    "CriticalPoints",
    "SkeletonObstacle",
    "pose_region_distances",
]
