"""The person as an obstacle for the control loop: prepared once per camera frame, queried at
every control tick. The metrics use it too, so the env's distances and the filter's rows are the
same computation."""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from hri_gym.geometry.kernels import (
    FLOAT_FIELDS,
    INT_FIELDS,
    _pose_distance_kernel,
    _slots_kernel,
    _triangle_kernel,
    _valid_joints,
    critical_into,
)
from hri_gym.geometry.primitives import (
    _SLOT_A,
    _SLOT_B,
    _SLOT_C,
    _SLOT_USED,
    _TORSO_REGION,
    _TRI_A,
    _TRI_B,
    _TRI_C,
    _TRI_TOL,
)
from hri_gym.humans.skeleton import N_JOINTS, REGIONS, TORSO_TRIANGLE
from hri_gym.validation import all_finite

_REGION_ROW = np.arange(len(REGIONS))[None, :]
_ALL_VALID = np.ones((1, N_JOINTS), dtype=np.bool_)  # no mask given: every joint (broadcast over poses)


@functools.cache
def _slot_poses(n_poses: int, width: int) -> np.ndarray:
    """The pose index of each of ``n_poses * width`` slots (``width`` per pose), shared by every
    obstacle of that size and never written. Left writable: numba compiles a kernel apart for a
    read-only argument, and a copied obstacle's array would be writable."""
    return np.repeat(np.arange(n_poses), width)

_ZERO_VELOCITY: dict[tuple[int, int], np.ndarray] = {}


def _zero_velocity(n_e: int, n_r: int) -> np.ndarray:
    """A read-only ``(E, R, 3)`` zero velocity, shared (the same every query without velocities)."""
    zero = _ZERO_VELOCITY.get((n_e, n_r))
    if zero is None:
        zero = _ZERO_VELOCITY[(n_e, n_r)] = np.zeros((n_e, n_r, 3))
        zero.setflags(write=False)
    return zero


@dataclass(frozen=True, eq=False)
class CriticalPoints:
    """Per robot point and region, the most critical place of the person over all poses.

    "Most critical" is the smallest margin ``distance - d_safe`` over the region's primitives.
    Shapes ``(E, 3)`` (regions in ``REGIONS`` order) unless noted; a region with no valid
    primitive has ``missing`` True, NaN floats and case :data:`MISSING`.

    Attributes:
        distance: exact distance (m) from the robot point to the closest place.
        d_safe: safe distance there (m): the region's value plus the per-joint extra,
            interpolated along a segment / over the triangle.
        margin: ``distance - d_safe`` (m).
        closest: ``(E, 3, 3)`` the closest place on the person (m).
        direction: ``(E, 3, 3)`` unit vector from the closest place to the robot point: the
            gradient of the distance w.r.t. the robot point (for :data:`PLANE`, the triangle's
            normal on the robot's side).
        velocity: ``(E, 3, 3)`` velocity of the closest place (m/s), 0 without velocities.
        case: :data:`POINT`, :data:`SEGMENT`, :data:`PLANE` or :data:`MISSING`.
        pose: index of the pose the closest place belongs to.
        missing: ``(3,)`` regions with no valid primitive in any pose.
    """

    distance: np.ndarray
    d_safe: np.ndarray
    margin: np.ndarray
    closest: np.ndarray
    direction: np.ndarray
    velocity: np.ndarray
    case: np.ndarray
    pose: np.ndarray
    missing: np.ndarray


def critical_points(floats: np.ndarray, ints: np.ndarray, velocity: np.ndarray, missing: np.ndarray) -> CriticalPoints:
    """:class:`CriticalPoints` as views of :func:`~hri_gym.geometry.kernels.critical_into`'s
    outputs ``floats`` ``(E, 3, FLOAT_FIELDS)`` and ``ints`` ``(E, 3, INT_FIELDS)``."""
    return CriticalPoints(
        distance=floats[..., 1], d_safe=floats[..., 2], margin=floats[..., 0], closest=floats[..., 4:7],
        direction=floats[..., 7:10], velocity=velocity, case=ints[..., 0], pose=ints[..., 1], missing=missing,
    )


class SkeletonObstacle:
    """The person (``P`` poses: the current one and any predicted ones) as an obstacle.

    The constructor does the pose-only work (once per camera frame); :meth:`query` answers for
    robot points at every control tick. Each region is handled as its bounded segments (the
    skeleton segments, the torso triangle's edges, its points as zero-length segments) plus,
    for the torso, the triangle's interior: the exact distance to the region's primitives.

    Args:
        poses: ``(P, 9, 3)`` or ``(9, 3)`` joint positions (m, world frame).
        valid: ``(P, 9)`` or ``(9,)`` joint mask; primitives touching an invalid (or
            non-finite) joint are left out, and a region left with none is ``missing``.
        d_safe_region: ``(3,)`` safe distance per region (m), default 0.
        d_safe_joint: ``(P, 9)`` extra safe distance per pose and joint (m), e.g.
            ``K_sigma * sigma`` of a prediction; interpolated at the closest place.
        velocities: ``(P, 9, 3)`` joint velocities (m/s), to report the closest place's.
    """

    def __init__(
        self,
        poses: npt.ArrayLike,
        valid: npt.ArrayLike | None = None,
        d_safe_region: npt.ArrayLike | None = None,
        d_safe_joint: npt.ArrayLike | None = None,
        velocities: npt.ArrayLike | None = None,
    ) -> None:
        pos = np.asarray(poses, dtype=float)
        if pos.ndim == 2:
            pos = pos[None]
        if pos.ndim != 3 or pos.shape[1:] != (N_JOINTS, 3):
            raise ValueError(f"poses must have shape (P, 9, 3) or (9, 3); got {pos.shape}")
        n = pos.shape[0]
        region_ds = np.zeros(len(REGIONS)) if d_safe_region is None else np.asarray(d_safe_region, float)
        joint_ds = np.zeros((n, N_JOINTS)) if d_safe_joint is None else np.asarray(d_safe_joint, dtype=float)
        if joint_ds.shape != (n, N_JOINTS):  # broadcast_to costs more than the rest on the common shape
            joint_ds = np.broadcast_to(joint_ds, (n, N_JOINTS))
        if region_ds.shape != (len(REGIONS),) or not all_finite(region_ds):
            raise ValueError(f"d_safe_region must be 3 finite distances (m); got {region_ds!r}")
        ok = np.empty((n, N_JOINTS), dtype=np.bool_)
        mask = _ALL_VALID if valid is None else np.broadcast_to(np.asarray(valid, dtype=bool), ok.shape)
        all_ok, ds_finite = _valid_joints(pos, mask, joint_ds, ok)
        if not ds_finite:
            raise ValueError("d_safe_joint must be finite where the joints are valid")
        self.n_poses = n
        clean = pos if all_ok else np.where(ok[..., None], pos, 0.0)  # keeps NaN out of the kernel
        n_r, width = _SLOT_A.shape
        # Slots of a region from all poses side by side: (R, P * W), in one compiled pass
        # (_slots_reference is the numpy version); same-shaped outputs share an allocation.
        self._a, self._u = np.empty((2, n_r, 3, n * width))  # coordinate-major: (R, 3, P * W)
        self._inv_uu, self._ds_a, self._ds_slope = np.empty((3, n_r, n * width))
        self._zero_len = np.empty((n_r, n * width), dtype=np.bool_)
        self.missing = np.empty(n_r, dtype=np.bool_)
        _slots_kernel(
            np.ascontiguousarray(clean), ok, region_ds, np.ascontiguousarray(joint_ds),
            _SLOT_A, _SLOT_B, _SLOT_C, _SLOT_USED, self._a, self._u, self._inv_uu, self._zero_len,
            self._ds_a, self._ds_slope, self.missing,
        )
        self._pose = _slot_poses(n, width)
        self.missing.setflags(write=False)
        if velocities is None:
            self._v_a = self._v_b = None
        else:
            vel = np.broadcast_to(np.asarray(velocities, dtype=float), pos.shape)
            vel = vel if all_ok else np.where(ok[..., None], vel, 0.0)
            self._v_a = np.moveaxis(vel[:, _SLOT_A], 1, 0).reshape(n_r, n * width, 3)
            self._v_b = np.moveaxis(vel[:, _SLOT_B], 1, 0).reshape(n_r, n * width, 3)
        self._prepare_triangle(clean, ok, region_ds[_TORSO_REGION], joint_ds, velocities)
        #: The pose-only arrays :func:`~hri_gym.geometry.kernels.critical_into` reads after the
        #: robot points (one tuple: compiled callers take them as they are).
        self.kernel_arrays = (
            self._a, self._u, self._inv_uu, self._zero_len, self._ds_a, self._ds_slope, self._pose,
            self._tri_p0, self._tri_n, self._tri_m1, self._tri_m2, self._tri_ds, self._tri_pose,
        )

    @property
    def has_velocities(self) -> bool:
        """The obstacle was given velocities (its closest places have one)."""
        return self._v_a is not None

    def _prepare_triangle(
        self, pos: np.ndarray, ok: np.ndarray, base_ds: float, joint_ds: np.ndarray, velocities: npt.ArrayLike | None
    ) -> None:
        """The torso triangle of every pose where it has a plane, in one compiled pass
        (:meth:`_prepare_triangle_reference` is the numpy version)."""
        n = pos.shape[0]
        floats = np.empty((5, n, 3))
        pose = np.empty(n, dtype=np.int64)
        count = _triangle_kernel(
            np.ascontiguousarray(pos), np.ascontiguousarray(ok), float(base_ds), np.ascontiguousarray(joint_ds),
            _TRI_A, _TRI_B, _TRI_C, _TRI_TOL, floats[0], floats[1], floats[2], floats[3], floats[4], pose,
        )
        self._tri_p0, self._tri_n, self._tri_m1, self._tri_m2, self._tri_ds = (f[:count] for f in floats)
        self._tri_pose = pose[:count]
        ta, tb, tc = TORSO_TRIANGLE
        self._tri_v = (
            None
            if velocities is None
            else np.broadcast_to(np.asarray(velocities, float), pos.shape)[self._tri_pose][:, [ta, tb, tc]]
        )

    def _prepare_triangle_reference(
        self, pos: np.ndarray, ok: np.ndarray, base_ds: float, joint_ds: np.ndarray, velocities: npt.ArrayLike | None
    ) -> None:
        ta, tb, tc = TORSO_TRIANGLE
        p0, p1, p2 = pos[:, ta], pos[:, tb], pos[:, tc]
        e1, e2 = p1 - p0, p2 - p0
        # np.cross costs more than the rest of this method on arrays this small.
        normal = e1[:, [1, 2, 0]] * e2[:, [2, 0, 1]] - e1[:, [2, 0, 1]] * e2[:, [1, 2, 0]]
        area2 = np.sqrt((normal * normal).sum(axis=1))
        g11, g12, g22 = (e1 * e1).sum(1), (e1 * e2).sum(1), (e2 * e2).sum(1)
        tri_ok = ok[:, ta] & ok[:, tb] & ok[:, tc] & (area2 > _TRI_TOL * (g11 + g22))
        idx = np.nonzero(tri_ok)[0]
        self._tri_pose = idx
        e1, e2, g11, g12, g22 = e1[idx], e2[idx], g11[idx], g12[idx], g22[idx]
        det = g11 * g22 - g12 * g12
        # Dual basis of the edges: (q - p0) . m1 and . m2 are the barycentric weights of p1 and
        # p2 for any q (the normal component drops out).
        self._tri_m1 = np.ascontiguousarray((g22[:, None] * e1 - g12[:, None] * e2) / det[:, None])
        self._tri_m2 = np.ascontiguousarray((g11[:, None] * e2 - g12[:, None] * e1) / det[:, None])
        self._tri_p0 = np.ascontiguousarray(p0[idx])
        self._tri_n = np.ascontiguousarray(normal[idx] / area2[idx, None])
        self._tri_ds = np.ascontiguousarray(base_ds + joint_ds[idx][:, [ta, tb, tc]])  # (T, 3)
        self._tri_v = (
            None
            if velocities is None
            else np.broadcast_to(np.asarray(velocities, float), pos.shape)[idx][:, [ta, tb, tc]]
        )

    def query(self, points: npt.ArrayLike) -> CriticalPoints:
        """The most critical place per robot point ``(E, 3)`` (or ``(3,)``) and region."""
        p = np.ascontiguousarray(np.asarray(points, dtype=float).reshape(-1, 3))
        n_e, n_r = p.shape[0], len(REGIONS)
        # Two allocations, viewed as the kernel's outputs (fewer small arrays per tick).
        floats, ints = np.empty((n_e, n_r, FLOAT_FIELDS)), np.empty((n_e, n_r, INT_FIELDS), dtype=np.int64)
        critical_into(p, *self.kernel_arrays, floats, ints)
        if self._v_a is None or self._v_b is None:
            velocity = _zero_velocity(n_e, n_r)
        else:
            velocity = self._closest_velocity(ints[..., 2], floats[..., 3], ints[..., 3], floats[..., 10:13])
        return critical_points(floats, ints, velocity, self.missing)

    def _closest_velocity(self, slot: np.ndarray, t: np.ndarray, tri: np.ndarray, w: np.ndarray) -> np.ndarray:
        assert self._v_a is not None and self._v_b is not None
        k = np.maximum(slot, 0)
        va, vb = self._v_a[_REGION_ROW, k], self._v_b[_REGION_ROW, k]
        velocity = va + np.nan_to_num(t)[..., None] * (vb - va)
        for e, r in zip(*np.nonzero(tri >= 0), strict=True):
            if self._tri_v is not None:
                velocity[e, r] = w[e, r] @ self._tri_v[tri[e, r]]
        velocity[(slot < 0) & (tri < 0)] = np.nan
        return velocity

    def region_distances(self, points: npt.ArrayLike) -> np.ndarray:
        """``(E, 3)`` exact distance (m) per robot point and region; NaN for a missing region."""
        return self.query(points).distance


# -- one complete pose, distances only (the env's per-step metrics) ---------------------------


def pose_region_distances(points: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """``(E, 3)`` exact distance (m) from robot points ``(E, 3)`` to each region of one pose
    ``(9, 3)``: :meth:`SkeletonObstacle.region_distances` of that pose, in one compiled pass
    (the env measures this every step). A pose with a non-finite joint goes to
    :class:`SkeletonObstacle` (its regions may be missing)."""
    p = np.ascontiguousarray(points, dtype=float).reshape(-1, 3)
    h = np.ascontiguousarray(pose, dtype=float)
    if h.shape != (N_JOINTS, 3):
        raise ValueError(f"pose must have shape (9, 3); got {h.shape}")
    if not np.isfinite(h).all():
        return SkeletonObstacle(h).region_distances(p)
    out = np.empty((p.shape[0], len(REGIONS)))
    _pose_distance_kernel(p, h, _SLOT_A, _SLOT_B, _SLOT_USED, _TRI_A, _TRI_B, _TRI_C, _TORSO_REGION, out)
    return out
