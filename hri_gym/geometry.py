"""Exact distances and closest points from robot points to human points, segments, triangle."""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numba
import numpy as np
import numpy.typing as npt

from hri_gym.humans.skeleton import (
    JOINT_NAMES,
    N_JOINTS,
    REGION_HAS_TRIANGLE,
    REGION_POINTS,
    REGION_SEGMENTS,
    REGIONS,
    SEGMENT_NAMES,
    SEGMENTS,
    TORSO_TRIANGLE,
    check_positions,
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
    "ClosestPrimitive",
    "HumanPrimitives",
    "PointPointResult",
    "PointSegmentResult",
    "PointTriangleResult",
    "SkeletonDistances",
    "human_primitives",
    "overall_min",
    "point_point",
    "point_segment",
    "point_triangle",
    "region_distances",
    "region_min",
    "skeleton_distances",
]

# Case codes (thesis 5.2.3): where the closest point of a primitive to a robot point lies, and so
# which VFI row it gives.
#: Case 3: a joint, a triangle vertex or a segment endpoint -> squared point-point distance row
#: (thesis eq. 5.22/5.23).
POINT = 0
#: Case 2: inside a segment or a triangle edge -> squared point-line distance row (eq. 5.24/5.27).
SEGMENT = 1
#: Case 1: inside the torso triangle -> signed point-plane distance row (eq. 5.28/5.30).
PLANE = 2
#: No valid primitive (a joint it needs was lost).
MISSING = -1

# Segments shorter than this (m) are treated as their first endpoint.
_SEG_EPS = 1e-12
_SEG_EPS2 = _SEG_EPS * _SEG_EPS
# A triangle is degenerate (numerically a segment or a point) when
# |(b - a) x (c - a)| <= _TRI_TOL * (|b - a|^2 + |c - a|^2) (twice its area against its size); it
# then has no plane and its distance comes from its edges.
_TRI_TOL = 1e-9

# ---------------------------------------------------------------------------------------------
# The 17 skeleton primitives: 9 points, 7 segments, 1 torso triangle, in this order.
# ---------------------------------------------------------------------------------------------
#: Edges of the torso triangle ``(a, b, c) = TORSO_TRIANGLE``: a->b, b->c, c->a.
TRIANGLE_EDGES: tuple[tuple[int, int], ...] = (
    (TORSO_TRIANGLE[0], TORSO_TRIANGLE[1]),
    (TORSO_TRIANGLE[1], TORSO_TRIANGLE[2]),
    (TORSO_TRIANGLE[2], TORSO_TRIANGLE[0]),
)
#: Every bounded edge a SEGMENT case can lie on: the 7 ``SEGMENTS`` (indices 0-6), then the 3
#: ``TRIANGLE_EDGES`` (7-9). The ``edge`` fields index this table.
EDGES: tuple[tuple[int, int], ...] = (*SEGMENTS, *TRIANGLE_EDGES)

N_PRIMITIVES = N_JOINTS + len(SEGMENTS) + 1
#: Index of the torso triangle among the primitives (the last one).
TRIANGLE_INDEX = N_PRIMITIVES - 1
#: Primitive names: the joints, the segments, ``"torso_triangle"``.
PRIMITIVE_NAMES: tuple[str, ...] = (*JOINT_NAMES, *SEGMENT_NAMES, "torso_triangle")
#: ``(17,)`` kind of each primitive: POINT (a joint), SEGMENT (a bounded segment), PLANE (the
#: bounded triangle).
PRIMITIVE_KIND: np.ndarray = np.array(
    [POINT] * N_JOINTS + [SEGMENT] * len(SEGMENTS) + [PLANE], dtype=np.int64
)
#: ``(17, 3)`` skeleton joints of each primitive, padded with -1 (points use column 0, segments
#: columns 0-1, the triangle all three). The ``weights`` fields refer to these columns.
PRIMITIVE_JOINTS: np.ndarray = np.array(
    [[j, -1, -1] for j in range(N_JOINTS)]
    + [[a, b, -1] for a, b in SEGMENTS]
    + [list(TORSO_TRIANGLE)],
    dtype=np.int64,
)
# The same, padded by repeating the primitive's first joint (for validity gathers).
_PRIM_JOINTS_REP = np.where(PRIMITIVE_JOINTS < 0, PRIMITIVE_JOINTS[:, :1], PRIMITIVE_JOINTS)


def _region_tables() -> tuple[np.ndarray, np.ndarray]:
    mask = np.zeros((len(REGIONS), N_PRIMITIVES), dtype=bool)
    for r, name in enumerate(REGIONS):
        mask[r, list(REGION_POINTS[name])] = True
        mask[r, [N_JOINTS + s for s in REGION_SEGMENTS[name]]] = True
        mask[r, TRIANGLE_INDEX] = REGION_HAS_TRIANGLE[name]
    if not (mask.sum(axis=0) == 1).all():  # pragma: no cover - guards the skeleton tables
        raise RuntimeError("every primitive must belong to exactly one region")
    return mask, mask.argmax(axis=0)


#: ``(3, 17)`` boolean: the primitives of each region (rows in ``skeleton.REGIONS`` order).
#: ``PRIMITIVE_REGION``: ``(17,)`` the region index of each primitive.
REGION_MASK, PRIMITIVE_REGION = _region_tables()
for _table in (REGION_MASK, PRIMITIVE_REGION, PRIMITIVE_JOINTS, PRIMITIVE_KIND):
    _table.setflags(write=False)

# Internal 19-row "edge" table: rows 0-8 the joints (zero length), 9-15 the segments, 16-18 the
# triangle edges. The ``row`` of a primitive's closest point indexes it.
_ROW_A = np.array([*range(N_JOINTS), *(a for a, _ in EDGES)], dtype=np.int64)
_ROW_B = np.array([*range(N_JOINTS), *(b for _, b in EDGES)], dtype=np.int64)
# Weights of a row's start and end on the primitive's PRIMITIVE_JOINTS columns: (1, 0, 0) and
# (0, 1, 0) for the joints and segments, vertex k and k + 1 for triangle edge k.
_W_START = np.array(
    [[1.0, 0.0, 0.0]] * (N_JOINTS + len(SEGMENTS)) + [[1, 0, 0], [0, 1, 0], [0, 0, 1]]
)
_W_END = np.array(
    [[0.0, 1.0, 0.0]] * (N_JOINTS + len(SEGMENTS)) + [[0, 1, 0], [0, 0, 1], [1, 0, 0]]
)
_N_SEG = len(SEGMENTS)
_TRI_ROW0 = N_JOINTS + _N_SEG  # row of triangle edge 0
_TRI = np.asarray(TORSO_TRIANGLE, dtype=np.int64)
_EYE3 = np.eye(3)


# ---------------------------------------------------------------------------------------------
# Kernels, shared by the primitive functions and the skeleton pass. Arrays are coordinate-first
# ((3, ...)): on small arrays this is several times faster than reducing a trailing axis of 3.
# ---------------------------------------------------------------------------------------------
def _dot0(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    return np.einsum("i...,i...->...", u, v)


_ROLL1 = np.array([1, 2, 0])
_ROLL2 = np.array([2, 0, 1])


def _cross0(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    return u[_ROLL1] * v[_ROLL2] - u[_ROLL2] * v[_ROLL1]


def _inv_len2(ab: np.ndarray) -> np.ndarray:
    """``1 / |ab|^2``, 0 for degenerate (shorter than ``_SEG_EPS``) or non-finite segments."""
    ll = _dot0(ab, ab)
    return np.where(ll > _SEG_EPS2, 1.0 / np.maximum(ll, _SEG_EPS2), 0.0)


def _segment_kernel(
    ap: np.ndarray, ab: np.ndarray, inv_ll: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Closest point of segments ``a + t (b - a)`` to points: ``(t in [0, 1], p - closest)``.

    ``ap = p - a`` and ``ab = b - a`` are coordinate-first; ``inv_ll`` from :func:`_inv_len2`.
    """
    t = np.minimum(np.maximum(_dot0(ap, ab) * inv_ll, 0.0), 1.0)
    return t, ap - t * ab


def _triangle_frame(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(m, degenerate)``: ``m = (normal, u_b, u_c)`` stacked, shape ``(3, 3, ...)``.

    For ``ap = p - a``, ``m . ap = (signed plane distance, w_b, w_c)`` with ``w_b``, ``w_c`` the
    barycentric weights of the projection of ``p`` on ``b`` and ``c`` (from the Gram matrix of
    the edges, with ``|ab x ac|^2`` as its determinant). The unit normal follows the right-hand
    rule a -> b -> c. Degenerate triangles get NaN rows.
    """
    ab = b - a
    ac = c - a
    n = _cross0(ab, ac)
    nn = _dot0(n, n)
    d00 = _dot0(ab, ab)
    d11 = _dot0(ac, ac)
    d01 = _dot0(ab, ac)
    degenerate = ~(nn > (_TRI_TOL * (d00 + d11)) ** 2)  # also True for NaN input
    inv = np.where(degenerate, np.nan, 1.0 / np.where(degenerate, 1.0, nn))
    m = np.empty((3, *n.shape))
    m[0] = n * np.sqrt(inv)
    m[1] = (d11 * ab - d01 * ac) * inv
    m[2] = (d00 * ac - d01 * ab) * inv
    return m, degenerate


def _triangle_project(ap: np.ndarray, m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(q, inside)``: ``q = (signed distance, w_b, w_c)`` (``(3, ...)``) and whether the
    projection lies in the closed triangle (False for degenerate triangles)."""
    q = np.einsum("i...,ki...->k...", ap, m)
    w_b, w_c = q[1], q[2]
    inside = (w_b >= 0.0) & (w_c >= 0.0) & (w_b + w_c <= 1.0)
    return q, inside


def _coords_last(x: np.ndarray) -> np.ndarray:
    """View of a coordinate-first ``(3, ...)`` array as ``(..., 3)`` (cheaper than moveaxis)."""
    return x.transpose((*range(1, x.ndim), 0))


def _coords_first(x: np.ndarray) -> np.ndarray:
    """View of a ``(..., 3)`` array as ``(3, ...)``."""
    return x.transpose((x.ndim - 1, *range(x.ndim - 1)))


def _bary(q: np.ndarray) -> np.ndarray:
    """``(..., 3)`` barycentric weights ``(w_a, w_b, w_c)`` from a :func:`_triangle_project` q."""
    w = q.copy()
    w[0] = 1.0 - q[1] - q[2]
    return _coords_last(w)


def _edge_weights(k: np.ndarray, t: np.ndarray) -> np.ndarray:
    """``(..., 3)`` weights on the triangle's vertices of the point ``t`` along edge ``k``."""
    return _EYE3[k] * (1.0 - t)[..., None] + _EYE3[(k + 1) % 3] * t[..., None]


def _first_min(d2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(argmin, min)`` over the last axis."""
    k = np.argmin(d2, axis=-1)
    return k, np.take_along_axis(d2, k[..., None], axis=-1)[..., 0]


def _vec3(x: npt.ArrayLike, name: str) -> np.ndarray:
    arr = np.asarray(x, dtype=float)
    if arr.ndim < 1 or arr.shape[-1] != 3:
        raise ValueError(f"{name} must have shape (..., 3); got {arr.shape}")
    return arr


# ---------------------------------------------------------------------------------------------
# Primitive functions.
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class PointPointResult:
    """Distance from points ``p`` to points ``a``.

    Attributes:
        distance: ``(...)`` Euclidean distance ``|p - a|``, metres.
        closest: ``(..., 3)`` the closest point of the primitive (= ``a``), metres.
        direction: ``(..., 3)`` unit vector ``(p - a) / |p - a|`` (from the primitive towards
            ``p``); zeros where ``p == a``.
    """

    distance: np.ndarray
    closest: np.ndarray
    direction: np.ndarray


def point_point(p: npt.ArrayLike, a: npt.ArrayLike) -> PointPointResult:
    """Distance from ``p`` to the point ``a``; ``(..., 3)`` inputs in metres, broadcast together."""
    pp, aa = np.broadcast_arrays(_vec3(p, "p"), _vec3(a, "a"))
    diff = pp - aa
    dist = np.sqrt(np.einsum("...i,...i->...", diff, diff))
    direction = np.zeros(diff.shape)
    np.divide(diff, dist[..., None], out=direction, where=dist[..., None] > 0.0)
    return PointPointResult(np.asarray(dist), aa.copy(), direction)


@dataclass(frozen=True, eq=False)
class PointSegmentResult:
    """Distance from points ``p`` to the bounded segments ``[a, b]``.

    Attributes:
        distance: ``(...)`` distance, metres.
        closest: ``(..., 3)`` the closest point ``a + t (b - a)`` of the segment, metres.
        t: ``(...)`` segment parameter of the closest point, in ``[0, 1]``.
        case: ``(...)`` ``SEGMENT`` when the closest point is interior (``0 < t < 1``, thesis 5.2.3
            case 2); ``POINT`` when it is an endpoint (case 3), also for degenerate segments.
        vertex: ``(...)`` for the ``POINT`` case which endpoint: 0 = ``a``, 1 = ``b``; -1 when
            interior.
        degenerate: ``(...)`` True where ``|b - a| <= 1e-12`` m: the segment is taken as the
            point ``a`` (``t = 0``).
    """

    distance: np.ndarray
    closest: np.ndarray
    t: np.ndarray
    case: np.ndarray
    vertex: np.ndarray
    degenerate: np.ndarray


def point_segment(p: npt.ArrayLike, a: npt.ArrayLike, b: npt.ArrayLike) -> PointSegmentResult:
    """Distance from ``p`` to the bounded segment ``[a, b]``; ``(..., 3)`` inputs (m), broadcast."""
    pp, aa, bb = np.broadcast_arrays(_vec3(p, "p"), _vec3(a, "a"), _vec3(b, "b"))
    p0, a0, b0 = (_coords_first(x) for x in (pp, aa, bb))
    ab = b0 - a0
    inv_ll = _inv_len2(ab)
    t, r = _segment_kernel(p0 - a0, ab, inv_ll)
    interior = (t > 0.0) & (t < 1.0)
    return PointSegmentResult(
        distance=np.asarray(np.sqrt(_dot0(r, r))),
        closest=_coords_last(a0 + t * ab),
        t=np.asarray(t),
        case=np.where(interior, SEGMENT, POINT),
        vertex=np.where(interior, -1, np.where(t >= 1.0, 1, 0)),
        degenerate=np.asarray(inv_ll == 0.0),
    )


@dataclass(frozen=True, eq=False)
class PointTriangleResult:
    """Distance from points ``p`` to the bounded (filled) triangles ``(a, b, c)``.

    Attributes:
        distance: ``(...)`` exact distance to the bounded triangle, metres.
        closest: ``(..., 3)`` the closest point of the triangle, metres.
        case: ``(...)`` ``PLANE`` when the closest point is interior (thesis 5.2.3 case 1; then
            ``distance == |signed_distance|``), ``SEGMENT`` when it is inside an edge (case 2),
            ``POINT`` when it is a vertex (case 3).
        edge: ``(...)`` for the ``SEGMENT`` case which edge: 0 = a->b, 1 = b->c, 2 = c->a; else -1.
        vertex: ``(...)`` for the ``POINT`` case which vertex: 0 = a, 1 = b, 2 = c; else -1.
        weights: ``(..., 3)`` barycentric weights of ``closest`` on ``(a, b, c)`` (non-negative,
            summing to 1).
        signed_distance: ``(...)`` signed distance (m) of ``p`` to the triangle's plane,
            ``(p - a) . normal``, whatever the case; NaN for degenerate triangles.
        normal: ``(..., 3)`` the plane's unit normal, right-hand rule a -> b -> c:
            ``(b - a) x (c - a) / |(b - a) x (c - a)|``; NaN for degenerate triangles. (For the
            skeleton's torso triangle (left shoulder, right shoulder, torso) of an upright person
            it points out of the chest, the way the person faces.)
        degenerate: ``(...)`` True where the triangle is numerically a segment or a point
            (``|(b - a) x (c - a)| <= 1e-9 (|b - a|^2 + |c - a|^2)``): its distance then comes
            from its edges, and the case is never ``PLANE``.
    """

    distance: np.ndarray
    closest: np.ndarray
    case: np.ndarray
    edge: np.ndarray
    vertex: np.ndarray
    weights: np.ndarray
    signed_distance: np.ndarray
    normal: np.ndarray
    degenerate: np.ndarray


def point_triangle(
    p: npt.ArrayLike, a: npt.ArrayLike, b: npt.ArrayLike, c: npt.ArrayLike
) -> PointTriangleResult:
    """Exact distance from ``p`` to the bounded triangle ``(a, b, c)``; ``(..., 3)`` inputs (m).

    The inputs broadcast together. The closest point is the projection of ``p`` on the plane
    when that lies in the triangle, otherwise the closest point of the nearest edge.
    """
    arrs = np.broadcast_arrays(_vec3(p, "p"), _vec3(a, "a"), _vec3(b, "b"), _vec3(c, "c"))
    p0, a0, b0, c0 = (_coords_first(x) for x in arrs)
    m, degenerate = _triangle_frame(a0, b0, c0)
    q, inside = _triangle_project(p0 - a0, m)
    starts = np.stack((a0, b0, c0), axis=-1)  # (3, ..., 3 edges)
    ab = np.stack((b0, c0, a0), axis=-1) - starts
    t_e, r_e = _segment_kernel(p0[..., None] - starts, ab, _inv_len2(ab))
    k, d2_edge = _first_min(_dot0(r_e, r_e))
    t = np.take_along_axis(t_e, k[..., None], axis=-1)[..., 0]
    signed = q[0]
    distance = np.sqrt(np.where(inside, signed * signed, d2_edge))
    k0 = k[None, ..., None]
    c_edge = (
        np.take_along_axis(starts, k0, axis=-1)[..., 0]
        + t * np.take_along_axis(ab, k0, axis=-1)[..., 0]
    )
    closest = np.where(inside, p0 - signed * m[0], c_edge)
    interior = (t > 0.0) & (t < 1.0)
    case = np.where(inside, PLANE, np.where(interior, SEGMENT, POINT))
    return PointTriangleResult(
        distance=np.asarray(distance),
        closest=_coords_last(closest),
        case=case,
        edge=np.where(case == SEGMENT, k, -1),
        vertex=np.where(case == POINT, np.where(t >= 1.0, (k + 1) % 3, k), -1),
        weights=np.where(inside[..., None], _bary(q), _edge_weights(k, t)),
        signed_distance=np.asarray(signed),
        normal=_coords_last(m[0]),
        degenerate=np.asarray(degenerate),
    )


# ---------------------------------------------------------------------------------------------
# Skeleton level.
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class HumanPrimitives:
    """The pose-only part of the geometry of ``P`` skeletons (see :func:`human_primitives`).

    Compute it once per new human frame (30 Hz) and pass it to :func:`skeleton_distances` at
    every control tick (1 kHz) instead of the raw poses.

    Attributes:
        poses: ``(P, 9, 3)`` joint positions (m), ``JOINT_NAMES`` order; invalid joints NaN.
        valid: ``(P, 9)`` joint validity (mask and finiteness).
        primitive_valid: ``(P, 17)`` True where all the joints of a primitive are valid.
        region_missing: ``(P, 3)`` True where a region (``REGIONS`` order) has no valid primitive.
        triangle_normal: ``(P, 3)`` unit normal of the torso triangle, right-hand rule over
            ``TORSO_TRIANGLE`` (out of the chest of an upright person); NaN where the triangle is
            invalid or degenerate.
    """

    poses: np.ndarray
    valid: np.ndarray
    primitive_valid: np.ndarray
    region_missing: np.ndarray
    triangle_normal: np.ndarray
    # Coordinate-first kernel inputs (invalid joints replaced by 0).
    _row_a: np.ndarray = field(repr=False)  # (3, P, 19) row starts (joints, segments, tri edges)
    _row_ab: np.ndarray = field(repr=False)  # (3, P, 19) row vectors (0 for the joints)
    _row_inv_ll: np.ndarray = field(repr=False)  # (P, 19) 1 / |row|^2 (0 for the joints)
    _tri_m: np.ndarray = field(repr=False)  # (3, 3, P)
    # 0 where a primitive of the group is valid, inf elsewhere: regions (3, P, 17), all (1, P, 17).
    _region_excluded: np.ndarray = field(repr=False)
    _all_excluded: np.ndarray = field(repr=False)

    @property
    def n_poses(self) -> int:
        """Number of poses ``P``."""
        return int(self.poses.shape[0])

    @property
    def missing_regions(self) -> np.ndarray:
        """``(3,)`` True where a region has no valid primitive in any pose."""
        return np.asarray(self.region_missing.all(axis=0))


def human_primitives(poses: npt.ArrayLike, valid: npt.ArrayLike | None = None) -> HumanPrimitives:
    """Prepare the primitives of ``P`` poses for :func:`skeleton_distances`.

    Args:
        poses: ``(P, 9, 3)`` or ``(9, 3)`` (taken as ``P = 1``) joint positions, metres, world
            frame, ``JOINT_NAMES`` order (e.g. the current pose, then the predicted ones).
        valid: optional boolean joint mask, ``(P, 9)`` or ``(9,)`` (broadcast over the poses).
            A joint is invalid where the mask is False or its position is not finite; every
            primitive touching an invalid joint is excluded (never taken as far away).
    """
    pos = check_positions(poses, "poses")
    if pos.ndim == 2:
        pos = pos[None]
    if pos.ndim != 3:
        raise ValueError(f"poses must have shape (P, 9, 3) or (9, 3); got {pos.shape}")
    n_poses = pos.shape[0]
    ok = np.isfinite(pos).all(axis=-1)
    if valid is not None:
        v = np.asarray(valid)
        if v.dtype != bool:
            raise ValueError(f"valid must be boolean (True = joint valid); got dtype {v.dtype}")
        try:
            ok = ok & np.broadcast_to(v, (n_poses, N_JOINTS))
        except ValueError:
            raise ValueError(
                f"valid must have shape ({n_poses}, 9) or (9,); got {v.shape}"
            ) from None
    joints = np.transpose(pos, (2, 0, 1)).copy()  # (3, P, 9)
    if ok.all():
        pos = pos.copy()  # never alias the caller's array
        prim_ok = np.ones((n_poses, N_PRIMITIVES), dtype=bool)
        region_missing = np.zeros((n_poses, len(REGIONS)), dtype=bool)
    else:
        pos = np.where(ok[..., None], pos, np.nan)
        joints[:, ~ok] = 0.0  # keeps NaN out of the kernels
        prim_ok = ok[:, _PRIM_JOINTS_REP].all(axis=-1)
        region_missing = ~(prim_ok[:, None, :] & REGION_MASK[None]).any(axis=-1)
    row_a = joints[:, :, _ROW_A]
    row_ab = joints[:, :, _ROW_B] - row_a
    tri_m, _ = _triangle_frame(joints[:, :, _TRI[0]], joints[:, :, _TRI[1]], joints[:, :, _TRI[2]])
    normal = tri_m[0].T.copy()
    normal[~prim_ok[:, TRIANGLE_INDEX]] = np.nan
    return HumanPrimitives(
        poses=pos,
        valid=ok,
        primitive_valid=prim_ok,
        region_missing=region_missing,
        triangle_normal=normal,
        _row_a=row_a,
        _row_ab=row_ab,
        _row_inv_ll=_inv_len2(row_ab),
        _tri_m=tri_m,
        _region_excluded=np.where(REGION_MASK[:, None, :] & prim_ok[None], 0.0, np.inf),
        _all_excluded=np.where(prim_ok, 0.0, np.inf)[None],
    )


@dataclass(frozen=True, eq=False)
class ClosestPrimitive:
    """The most critical primitive per robot point and group (a region, or the whole body).

    "Most critical" is the smallest margin ``distance - d_safe`` over the group's valid primitives
    in all poses. Fields have shape ``(E, G)`` (``(E,)`` from :func:`overall_min`) for ``E``
    robot points and ``G`` groups; where a group has no valid primitive (``missing``) floats are
    NaN and indices -1.

    Attributes:
        groups: the group names: ``skeleton.REGIONS`` from :func:`region_min`, ``("all",)``.
        distance: exact distance (m) from the robot point to the primitive.
        d_safe: the primitive's safe distance (m) at the closest point (0 when none was given).
        margin: ``distance - d_safe`` (m), the quantity minimised.
        primitive: index into ``PRIMITIVE_NAMES`` (0-8 points, 9-15 segments, 16 triangle).
        pose: index of the pose (0 = the first pose given, e.g. the current one).
        case: ``POINT``, ``SEGMENT`` or ``PLANE`` (thesis 5.2.3 cases 3, 2, 1) or ``MISSING``.
        closest: ``(..., 3)`` the closest point on the human (m). For the POINT and SEGMENT cases
            the gradient of the squared distance w.r.t. the robot point is ``2 (p - closest)``
            (for SEGMENT this is also the gradient of the squared distance to the line).
        joints: ``(..., 3)`` the primitive's joints (its ``PRIMITIVE_JOINTS`` row, -1 padded).
        weights: ``(..., 3)`` weights of ``closest`` on ``joints``: ``closest = sum_i w_i x_i``,
            so its velocity is ``sum_i w_i v_i`` for joint velocities ``v_i``.
        joint: for the POINT case the skeleton joint at the closest point, else -1.
        edge: for the SEGMENT case the index into ``EDGES``, else -1.
        signed_distance: for the PLANE case the signed distance (m) to the torso plane (its
            gradient w.r.t. the robot point is ``normal``), else NaN.
        normal: ``(..., 3)`` for the PLANE case the torso triangle's unit normal (right-hand rule
            over ``TORSO_TRIANGLE``), else NaN; ``sign(signed_distance) * normal`` points from
            the torso towards the robot point.
        missing: ``(G,)`` (0-d from :func:`overall_min`) True where the group has no valid
            primitive in any pose: the caller must stop the robot, not take it as far away.
    """

    groups: tuple[str, ...]
    distance: np.ndarray
    d_safe: np.ndarray
    margin: np.ndarray
    primitive: np.ndarray
    pose: np.ndarray
    case: np.ndarray
    closest: np.ndarray
    joints: np.ndarray
    weights: np.ndarray
    joint: np.ndarray
    edge: np.ndarray
    signed_distance: np.ndarray
    normal: np.ndarray
    missing: np.ndarray


@dataclass(frozen=True, eq=False)
class SkeletonDistances:
    """Exact distances from ``E`` robot points to the 17 primitives of ``P`` poses.

    Primitive order (``PRIMITIVE_NAMES``): the 9 joints, the 7 ``SEGMENTS``, the torso triangle.
    Entries of primitives touching an invalid joint are excluded: NaN floats, ``MISSING`` case,
    -1 indices. ``distance`` is computed eagerly; ``closest``, ``case``, ``weights``, ``joint``
    and ``edge`` on first access (:func:`region_min` does not need them for all entries).

    Attributes:
        points: ``(E, 3)`` robot points (m, world frame).
        human: the :class:`HumanPrimitives` of the poses.
        distance: ``(E, P, 17)`` exact distance (m).
    """

    points: np.ndarray
    human: HumanPrimitives
    distance: np.ndarray
    _t: np.ndarray = field(repr=False)  # (E, P, 19) parameter on each row (0 for the joints)
    _tri_k: np.ndarray = field(repr=False)  # (E, P) nearest triangle edge
    _tri_inside: np.ndarray = field(repr=False)  # (E, P) plane case
    _tri_q: np.ndarray = field(repr=False)  # (3, E, P) signed distance, w_b, w_c

    # -- pose-level views ---------------------------------------------------------------------
    @property
    def poses(self) -> np.ndarray:
        """``(P, 9, 3)`` the poses (m); invalid joints NaN."""
        return self.human.poses

    @property
    def valid(self) -> np.ndarray:
        """``(P, 9)`` joint validity."""
        return self.human.valid

    @property
    def primitive_valid(self) -> np.ndarray:
        """``(P, 17)`` primitive validity."""
        return self.human.primitive_valid

    @property
    def region_missing(self) -> np.ndarray:
        """``(P, 3)`` True where a region has no valid primitive in that pose."""
        return self.human.region_missing

    @property
    def missing_regions(self) -> np.ndarray:
        """``(3,)`` True where a region has no valid primitive in any pose."""
        return self.human.missing_regions

    @property
    def triangle_normal(self) -> np.ndarray:
        """``(P, 3)`` the torso plane's unit normal (see :class:`HumanPrimitives`)."""
        return self.human.triangle_normal

    @cached_property
    def triangle_signed_distance(self) -> np.ndarray:
        """``(E, P)`` signed distance (m) to the torso triangle's plane, along ``triangle_normal``
        (NaN where the triangle is invalid or degenerate)."""
        return np.where(self.human.primitive_valid[:, TRIANGLE_INDEX], self._tri_q[0], np.nan)

    # -- per-entry details (lazy) -------------------------------------------------------------
    def _describe(self, e: np.ndarray, pose: np.ndarray, prim: np.ndarray) -> dict[str, np.ndarray]:
        """Case, closest point, weights, joint, edge of the entries ``(e, pose, prim)``.

        The index arrays broadcast to a common shape ``S``; results have shape ``S`` (+ ``(3,)``).
        Validity is not applied here.
        """
        h = self.human
        tri = prim == TRIANGLE_INDEX
        k_tri = self._tri_k[e, pose]
        row = np.where(tri, _TRI_ROW0 + k_tri, prim)
        t = self._t[e, pose, row]
        closest = h._row_a[:, pose, row] + t * h._row_ab[:, pose, row]  # (3, S)
        weights = _W_START[row] * (1.0 - t)[..., None] + _W_END[row] * t[..., None]
        case = np.where((t > 0.0) & (t < 1.0), SEGMENT, POINT)
        inside = tri & self._tri_inside[e, pose]
        if inside.any():
            q = self._tri_q[:, e, pose]
            closest = np.where(inside, self.points.T[:, e] - q[0] * h._tri_m[0][:, pose], closest)
            case[inside] = PLANE
            weights = np.where(inside[..., None], _bary(q), weights)
        joint = np.where(case == POINT, np.where(t >= 1.0, _ROW_B[row], _ROW_A[row]), -1)
        edge = np.where(case == SEGMENT, row - N_JOINTS, -1)
        return {
            "case": case,
            "closest": _coords_last(closest),
            "weights": weights,
            "joint": joint,
            "edge": edge,
        }

    @cached_property
    def _full(self) -> dict[str, np.ndarray]:
        n_e, n_p, n_k = self.distance.shape
        out = self._describe(
            np.arange(n_e)[:, None, None], np.arange(n_p)[None, :, None], np.arange(n_k)
        )
        bad = ~self.human.primitive_valid[None]
        if bad.any():
            fills = {"case": MISSING, "closest": np.nan, "weights": np.nan, "joint": -1, "edge": -1}
            for name, fill in fills.items():
                m = bad[..., None] if out[name].ndim == 4 else bad
                out[name] = np.where(m, fill, out[name])
        return out

    @property
    def closest(self) -> np.ndarray:
        """``(E, P, 17, 3)`` closest point on each primitive (m)."""
        return self._full["closest"]

    @property
    def case(self) -> np.ndarray:
        """``(E, P, 17)`` ``POINT`` / ``SEGMENT`` / ``PLANE`` (thesis 5.2.3 cases 3 / 2 / 1) or
        ``MISSING``. A segment whose closest point is an endpoint reports ``POINT``."""
        return self._full["case"]

    @property
    def weights(self) -> np.ndarray:
        """``(E, P, 17, 3)`` weights of ``closest`` on the primitive's ``PRIMITIVE_JOINTS``
        columns: ``(1, 0, 0)`` for points, ``(1 - t, t, 0)`` for segments, barycentric for the
        triangle."""
        return self._full["weights"]

    @property
    def joint(self) -> np.ndarray:
        """``(E, P, 17)`` the skeleton joint at the closest point for the POINT case, else -1."""
        return self._full["joint"]

    @property
    def edge(self) -> np.ndarray:
        """``(E, P, 17)`` index into ``EDGES`` for the SEGMENT case, else -1."""
        return self._full["edge"]

    def region_min(
        self, d_safe: npt.ArrayLike | None = None, d_safe_region: npt.ArrayLike | None = None
    ) -> ClosestPrimitive:
        """Shorthand for :func:`region_min` on these distances."""
        return region_min(self, d_safe, d_safe_region)

    def overall_min(
        self, d_safe: npt.ArrayLike | None = None, d_safe_region: npt.ArrayLike | None = None
    ) -> ClosestPrimitive:
        """Shorthand for :func:`overall_min` on these distances."""
        return overall_min(self, d_safe, d_safe_region)


def skeleton_distances(
    points: npt.ArrayLike,
    poses: npt.ArrayLike | HumanPrimitives,
    valid: npt.ArrayLike | None = None,
) -> SkeletonDistances:
    """Exact distances from every robot point to every primitive of every pose, vectorised.

    Args:
        points: ``(E, 3)`` (or ``(3,)``, taken as ``E = 1``) robot points, metres, world frame;
            must be finite.
        poses: ``(P, 9, 3)`` or ``(9, 3)`` (``P = 1``) joint positions (m), ``JOINT_NAMES`` order,
            e.g. the current pose then the predicted ones; or a :class:`HumanPrimitives` from
            :func:`human_primitives` (then ``valid`` must be None), to reuse the pose-only work
            across control ticks.
        valid: optional boolean joint mask, ``(P, 9)`` or ``(9,)``; see :func:`human_primitives`.

    Returns:
        A :class:`SkeletonDistances` with ``distance`` of shape ``(E, P, 17)``.
    """
    if isinstance(poses, HumanPrimitives):
        if valid is not None:
            raise ValueError("pass valid to human_primitives, not with prepared primitives")
        h = poses
    else:
        h = human_primitives(poses, valid)
    pts = np.array(points, dtype=float)  # a copy: the lazy fields read it later
    if pts.ndim == 1:
        pts = pts[None]
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"points must have shape (E, 3); got {pts.shape}")
    if not np.isfinite(pts).all():
        raise ValueError("robot points must be finite")

    p0 = pts.T[:, :, None, None]  # (3, E, 1, 1)
    # One point-segment pass over the 19 rows (joints as zero-length rows: t = 0).
    ap = p0 - h._row_a[:, None]  # (3, E, P, 19)
    t, r = _segment_kernel(ap, h._row_ab[:, None], h._row_inv_ll)
    d2_rows = _dot0(r, r)  # (E, P, 19)
    q, inside = _triangle_project(ap[:, :, :, _TRI[0]], h._tri_m[:, :, None])
    d2_tri_edges = d2_rows[..., _TRI_ROW0:]
    k = d2_tri_edges.argmin(axis=-1)
    d2 = d2_rows[..., :N_PRIMITIVES].copy()
    d2[..., TRIANGLE_INDEX] = np.where(inside, q[0] * q[0], d2_tri_edges.min(axis=-1))
    distance = np.sqrt(d2, out=d2)
    if not h.primitive_valid.all():
        distance = np.where(h.primitive_valid[None], distance, np.nan)
    return SkeletonDistances(pts, h, distance, t, k, inside, q)


def _safe_distances(
    sd: SkeletonDistances, d_safe: npt.ArrayLike | None, d_safe_region: npt.ArrayLike | None
) -> np.ndarray | None:
    """``(E, P, 17)`` safe distance (m) at every closest point, or None when none is given."""
    if d_safe is None and d_safe_region is None:
        return None
    h = sd.human
    total = np.zeros(sd.distance.shape)
    if d_safe is not None:
        ds = np.asarray(d_safe, dtype=float)
        try:
            ds = np.broadcast_to(ds, (h.n_poses, N_JOINTS))
        except ValueError:
            raise ValueError(
                f"d_safe must broadcast to (P, 9) = ({h.n_poses}, 9); got {ds.shape}"
            ) from None
        if not np.isfinite(ds[h.valid]).all():
            raise ValueError("d_safe must be finite at every valid joint")
        ds = np.where(h.valid, ds, 0.0)  # invalid joints: their primitives are excluded anyway
        ds_a = ds[:, _ROW_A]
        on_rows = ds_a + sd._t * (ds[:, _ROW_B] - ds_a)  # (E, P, 19) linear along each row
        total[..., :TRIANGLE_INDEX] = on_rows[..., :TRIANGLE_INDEX]
        on_edge = np.take_along_axis(on_rows[..., _TRI_ROW0:], sd._tri_k[..., None], axis=-1)
        q = sd._tri_q
        ds_tri = ds[:, _TRI]  # (P, 3)
        in_plane = (
            ds_tri[:, 0]
            + q[1] * (ds_tri[:, 1] - ds_tri[:, 0])
            + q[2] * (ds_tri[:, 2] - ds_tri[:, 0])
        )
        total[..., TRIANGLE_INDEX] = np.where(sd._tri_inside, in_plane, on_edge[..., 0])
    if d_safe_region is not None:
        dr = np.asarray(d_safe_region, dtype=float)
        if dr.shape != (len(REGIONS),) or not np.isfinite(dr).all():
            raise ValueError(f"d_safe_region must be 3 finite values in {REGIONS} order; got {dr}")
        total += dr[PRIMITIVE_REGION]
    return total


def _group_min(
    sd: SkeletonDistances,
    excluded: np.ndarray,
    groups: tuple[str, ...],
    d_safe: npt.ArrayLike | None,
    d_safe_region: npt.ArrayLike | None,
    squeeze: bool = False,
) -> ClosestPrimitive:
    """Vectorised argmin of the margin over the poses and each group's primitives.

    ``squeeze`` drops the group axis of a single group."""
    h = sd.human
    ds = _safe_distances(sd, d_safe, d_safe_region)
    margin = sd.distance if ds is None else sd.distance - ds
    if not h.primitive_valid.all():
        margin = np.where(h.primitive_valid, margin, 0.0)  # NaN -> 0 (+ inf below: excluded)
    n_e, n_p, n_k = margin.shape
    n_g = len(groups)
    flat = (margin[:, None] + excluded).reshape(n_e, n_g, n_p * n_k)  # excluded: (G, P, 17)
    idx = flat.argmin(axis=-1)  # (E, G)
    missing = np.isinf(excluded.min(axis=(1, 2)))  # (G,)
    pose, prim = np.divmod(idx, n_k)
    e = np.arange(n_e)[:, None]
    info = sd._describe(e, pose, prim)
    distance = sd.distance[e, pose, prim]
    safe = np.zeros(distance.shape) if ds is None else ds[e, pose, prim]
    case = info["case"]
    is_plane = case == PLANE
    res = {
        "distance": distance,
        "d_safe": safe,
        "margin": distance - safe,
        "primitive": prim,
        "pose": pose,
        "case": case,
        "closest": info["closest"],
        "joints": PRIMITIVE_JOINTS[prim],
        "weights": info["weights"],
        "joint": info["joint"],
        "edge": info["edge"],
        "signed_distance": np.where(is_plane, sd._tri_q[0][e, pose], np.nan),
        "normal": np.where(is_plane[..., None], h.triangle_normal[pose], np.nan),
    }
    if missing.any():
        for name, arr in res.items():
            fill = np.nan if arr.dtype.kind == "f" else (MISSING if name == "case" else -1)
            m = missing[:, None] if arr.ndim == 3 else missing
            res[name] = np.where(m, fill, arr)
    if squeeze:
        res = {name: arr[:, 0] for name, arr in res.items()}
        return ClosestPrimitive(groups=groups, missing=np.asarray(missing[0]), **res)
    return ClosestPrimitive(groups=groups, missing=missing, **res)


def region_min(
    sd: SkeletonDistances,
    d_safe: npt.ArrayLike | None = None,
    d_safe_region: npt.ArrayLike | None = None,
) -> ClosestPrimitive:
    """Per robot point and region (``REGIONS`` order: arms, torso, head) the most critical primitive.

    What a VFI row needs (thesis 5.2.3-5.2.4): one row per (robot point, region), from the
    primitive and pose with the smallest margin ``d - d_safe`` over all poses.

    Args:
        sd: the output of :func:`skeleton_distances`.
        d_safe: optional per-(pose, joint) safe distance (m), broadcastable to ``(P, 9)``, e.g.
            ``K_sigma * sigma_point`` (thesis eq. 5.31). A primitive's safe distance at its
            closest point is the same combination of its joints' values as the closest point is
            of its joints: the joint's own value for a point, ``(1 - t) d_a + t d_b`` on a
            segment, the barycentric combination on the triangle. It is evaluated at the
            Euclidean closest point, so the minimum is over the primitives' closest points (exact
            when the safe distance is constant along each primitive). Must be finite at valid
            joints.
        d_safe_region: optional ``(3,)`` per-region safe distance (m, ``REGIONS`` order), added for
            every primitive of the region (the region term of eq. 5.31). Region, not joint: the
            upper-arm segment takes the arms' value although its shoulder end is a torso joint.

    Returns:
        A :class:`ClosestPrimitive` of shape ``(E, 3)``. A region with no valid primitive in any
        pose has NaN distance and ``missing`` True.
    """
    return _group_min(sd, sd.human._region_excluded, REGIONS, d_safe, d_safe_region)


def overall_min(
    sd: SkeletonDistances,
    d_safe: npt.ArrayLike | None = None,
    d_safe_region: npt.ArrayLike | None = None,
) -> ClosestPrimitive:
    """Per robot point the single most critical primitive of the whole body ("one Jacobian").

    Same arguments as :func:`region_min`; fields have shape ``(E,)`` and ``missing`` is 0-d,
    True only when no primitive is valid at all. A body with a region missing still gives a
    minimum over the rest: check ``sd.missing_regions`` before trusting it.
    """
    return _group_min(sd, sd.human._all_excluded, ("all",), d_safe, d_safe_region, squeeze=True)


def region_distances(
    points: npt.ArrayLike, pose: npt.ArrayLike, valid: npt.ArrayLike | None = None
) -> np.ndarray:
    """``(E, 3)`` minimum distance (m) from each robot point to each region (``REGIONS`` order).

    The exhaustive reference over all 17 primitives; the environments' metrics and the safety
    filter use :class:`SkeletonObstacle`, which the tests hold to it.

    ``pose`` is ``(9, 3)`` (or ``(P, 9, 3)``: the minimum over the poses); ``valid`` as in
    :func:`human_primitives`. A region with no valid primitive gives NaN.
    """
    sd = skeleton_distances(points, pose, valid)
    d = np.where(sd.primitive_valid, sd.distance, 0.0)  # excluded entries: 0 + inf
    per_region = (d[:, None] + sd.human._region_excluded).min(axis=(2, 3))
    return np.where(np.isfinite(per_region), per_region, np.nan)


# ---------------------------------------------------------------------------------------------
# The person as an obstacle for the control loop: prepared once per camera frame, queried at
# every control tick. The metrics use it too, so the env's distances and the filter's rows are
# the same computation.
# ---------------------------------------------------------------------------------------------


def _obstacle_slots() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    # Every region as bounded segments: its skeleton segments, the torso triangle's edges, and
    # its points as zero-length segments (they still count when a segment through them is lost).
    # Regions are padded to the same number of slots so one argmin serves all three. A slot
    # needs joints a, b and c valid: c is a triangle edge's third vertex (an edge belongs to the
    # triangle, which is lost with any of its vertices), else a again.
    per_region = []
    for name in REGIONS:
        triples = [(*SEGMENTS[s], SEGMENTS[s][0]) for s in REGION_SEGMENTS[name]]
        if REGION_HAS_TRIANGLE[name]:
            triples += [(ja, jb, TORSO_TRIANGLE[(k + 2) % 3]) for k, (ja, jb) in enumerate(TRIANGLE_EDGES)]
        triples += [(j, j, j) for j in REGION_POINTS[name]]
        per_region.append(triples)
    width = max(len(p) for p in per_region)
    slot_a = np.zeros((len(REGIONS), width), dtype=np.int64)
    slot_b = np.zeros((len(REGIONS), width), dtype=np.int64)
    slot_c = np.zeros((len(REGIONS), width), dtype=np.int64)
    used = np.zeros((len(REGIONS), width), dtype=bool)
    for r, triples in enumerate(per_region):
        for k, (ja, jb, jc) in enumerate(triples):
            slot_a[r, k], slot_b[r, k], slot_c[r, k], used[r, k] = ja, jb, jc, True
    return slot_a, slot_b, slot_c, used


_SLOT_A, _SLOT_B, _SLOT_C, _SLOT_USED = _obstacle_slots()
_TORSO_REGION = REGIONS.index("torso")
_REGION_ROW = np.arange(len(REGIONS))[None, :]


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


@numba.njit(cache=True, nogil=True)
def _critical_kernel(  # pragma: no cover - compiled; its results are tested through the class
    p, a, u, inv_uu, zero_len, ds_a, ds_slope, slot_pose, tri_p0, tri_n, tri_m1, tri_m2, tri_ds,
    tri_pose, tri_region, out_margin, out_d, out_ds, out_closest, out_dir, out_case, out_pose,
    out_slot, out_t, out_tri, out_w,
):
    """For each robot point and region, the slot (segment) or triangle of smallest margin."""
    n_e, n_r, n_k = p.shape[0], a.shape[0], a.shape[1]
    for e in range(n_e):
        px, py, pz = p[e, 0], p[e, 1], p[e, 2]
        for r in range(n_r):
            best = np.inf
            bd = bds = bt = np.nan
            bvx = bvy = bvz = np.nan
            bslot = btri = -1
            bw0 = bw1 = bw2 = 0.0
            for k in range(n_k):
                dsa = ds_a[r, k]
                if dsa == -np.inf:
                    continue  # unused slot, or one touching a lost joint
                ax, ay, az = px - a[r, k, 0], py - a[r, k, 1], pz - a[r, k, 2]
                ux, uy, uz = u[r, k, 0], u[r, k, 1], u[r, k, 2]
                t = (ax * ux + ay * uy + az * uz) * inv_uu[r, k]
                t = 0.0 if t < 0.0 else (1.0 if t > 1.0 else t)
                vx, vy, vz = ax - t * ux, ay - t * uy, az - t * uz
                d = np.sqrt(vx * vx + vy * vy + vz * vz)
                ds = dsa + t * ds_slope[r, k]
                if d - ds < best:
                    best, bd, bds, bt = d - ds, d, ds, t
                    bvx, bvy, bvz = vx, vy, vz
                    bslot = k
            if r == tri_region:
                for k in range(tri_p0.shape[0]):
                    ax, ay, az = px - tri_p0[k, 0], py - tri_p0[k, 1], pz - tri_p0[k, 2]
                    w1 = ax * tri_m1[k, 0] + ay * tri_m1[k, 1] + az * tri_m1[k, 2]
                    w2 = ax * tri_m2[k, 0] + ay * tri_m2[k, 1] + az * tri_m2[k, 2]
                    w0 = 1.0 - w1 - w2
                    if w0 < 0.0 or w1 < 0.0 or w2 < 0.0:
                        continue  # outside: the closest place is on an edge, a slot already
                    sd = ax * tri_n[k, 0] + ay * tri_n[k, 1] + az * tri_n[k, 2]
                    d = abs(sd)
                    ds = w0 * tri_ds[k, 0] + w1 * tri_ds[k, 1] + w2 * tri_ds[k, 2]
                    if d - ds < best:
                        best, bd, bds = d - ds, d, ds
                        bvx, bvy, bvz = sd * tri_n[k, 0], sd * tri_n[k, 1], sd * tri_n[k, 2]
                        btri = k
                        bw0, bw1, bw2 = w0, w1, w2
            out_slot[e, r], out_tri[e, r], out_t[e, r] = bslot, btri, bt
            out_w[e, r, 0], out_w[e, r, 1], out_w[e, r, 2] = bw0, bw1, bw2
            out_d[e, r], out_ds[e, r] = bd, bds
            out_closest[e, r, 0], out_closest[e, r, 1], out_closest[e, r, 2] = px - bvx, py - bvy, pz - bvz
            if btri >= 0:
                out_case[e, r] = 2  # PLANE
                out_pose[e, r] = tri_pose[btri]
                if bd > 0.0:
                    out_dir[e, r, 0], out_dir[e, r, 1], out_dir[e, r, 2] = bvx / bd, bvy / bd, bvz / bd
                else:  # on the plane: the side is undefined, take the normal
                    out_dir[e, r, 0], out_dir[e, r, 1], out_dir[e, r, 2] = tri_n[btri, 0], tri_n[btri, 1], tri_n[btri, 2]
                out_margin[e, r] = best
            elif bslot >= 0:
                interior = bt > 0.0 and bt < 1.0 and not zero_len[r, bslot]
                out_case[e, r] = 1 if interior else 0  # SEGMENT or POINT
                out_pose[e, r] = slot_pose[bslot]
                inv = 1.0 / bd if bd > 0.0 else 0.0
                out_dir[e, r, 0], out_dir[e, r, 1], out_dir[e, r, 2] = bvx * inv, bvy * inv, bvz * inv
                out_margin[e, r] = best
            else:
                out_case[e, r] = -1  # MISSING
                out_pose[e, r] = -1
                out_dir[e, r, 0] = out_dir[e, r, 1] = out_dir[e, r, 2] = np.nan
                out_margin[e, r] = np.nan


@numba.njit(cache=True, nogil=True)
def _slots_kernel(  # pragma: no cover - compiled; held to _slots_reference by the tests
    pos, ok, region_ds, joint_ds, slot_a, slot_b, slot_c, used, a_out, u_out, inv_uu_out, zero_len_out,
    ds_a_out, ds_slope_out, missing_out,
):
    """:func:`_slots_reference` into the ``*_out`` arrays."""
    n, (n_r, width) = pos.shape[0], slot_a.shape
    for r in range(n_r):
        any_ok = False
        for p in range(n):
            for k in range(width):
                i = p * width + k
                ja, jb, jc = slot_a[r, k], slot_b[r, k], slot_c[r, k]
                uu = 0.0
                for c in range(3):
                    a = pos[p, ja, c]
                    u = pos[p, jb, c] - a
                    a_out[r, i, c], u_out[r, i, c] = a, u
                    uu += u * u
                inv_uu_out[r, i] = 1.0 / uu if uu > 1e-24 else 0.0
                zero_len_out[r, i] = uu <= 1e-24
                if used[r, k] and ok[p, ja] and ok[p, jb] and ok[p, jc]:
                    ds_a = region_ds[r] + joint_ds[p, ja]
                    ds_a_out[r, i] = ds_a
                    ds_slope_out[r, i] = (region_ds[r] + joint_ds[p, jb]) - ds_a
                    any_ok = True
                else:  # unused, or touching a lost joint: marked by a -inf safe distance
                    ds_a_out[r, i] = -np.inf
                    ds_slope_out[r, i] = 0.0
        missing_out[r] = not any_ok


@numba.njit(cache=True, nogil=True)
def _triangle_kernel(  # pragma: no cover - compiled; held to _prepare_triangle_reference by the tests
    pos, ok, base_ds, joint_ds, ta, tb, tc, tol, p0_out, n_out, m1_out, m2_out, ds_out, pose_out
):
    """Per pose with a valid, non-degenerate torso triangle: its first vertex, unit normal,
    dual edge basis and vertex safe distances; returns how many."""
    count = 0
    for p in range(pos.shape[0]):
        if not (ok[p, ta] and ok[p, tb] and ok[p, tc]):
            continue
        p0x, p0y, p0z = pos[p, ta, 0], pos[p, ta, 1], pos[p, ta, 2]
        e1x, e1y, e1z = pos[p, tb, 0] - p0x, pos[p, tb, 1] - p0y, pos[p, tb, 2] - p0z
        e2x, e2y, e2z = pos[p, tc, 0] - p0x, pos[p, tc, 1] - p0y, pos[p, tc, 2] - p0z
        nx, ny, nz = e1y * e2z - e1z * e2y, e1z * e2x - e1x * e2z, e1x * e2y - e1y * e2x
        area2 = np.sqrt(nx * nx + ny * ny + nz * nz)
        g11 = e1x * e1x + e1y * e1y + e1z * e1z
        g12 = e1x * e2x + e1y * e2y + e1z * e2z
        g22 = e2x * e2x + e2y * e2y + e2z * e2z
        if not area2 > tol * (g11 + g22):
            continue
        det = g11 * g22 - g12 * g12
        p0_out[count, 0], p0_out[count, 1], p0_out[count, 2] = p0x, p0y, p0z
        n_out[count, 0], n_out[count, 1], n_out[count, 2] = nx / area2, ny / area2, nz / area2
        m1_out[count, 0] = (g22 * e1x - g12 * e2x) / det
        m1_out[count, 1] = (g22 * e1y - g12 * e2y) / det
        m1_out[count, 2] = (g22 * e1z - g12 * e2z) / det
        m2_out[count, 0] = (g11 * e2x - g12 * e1x) / det
        m2_out[count, 1] = (g11 * e2y - g12 * e1y) / det
        m2_out[count, 2] = (g11 * e2z - g12 * e1z) / det
        ds_out[count, 0] = base_ds + joint_ds[p, ta]
        ds_out[count, 1] = base_ds + joint_ds[p, tb]
        ds_out[count, 2] = base_ds + joint_ds[p, tc]
        pose_out[count] = p
        count += 1
    return count


def _slots_reference(
    clean: np.ndarray, ok: np.ndarray, region_ds: np.ndarray, joint_ds: np.ndarray
) -> tuple[np.ndarray, ...]:
    """The slot arrays of :class:`SkeletonObstacle` in numpy: ``a``, ``u``, ``inv_uu``,
    ``zero_len``, ``ds_a``, ``ds_slope``, ``missing``."""
    n = clean.shape[0]
    a = clean[:, _SLOT_A]  # (P, R, W, 3)
    b = clean[:, _SLOT_B]
    n_r, width = _SLOT_A.shape
    a_r = np.ascontiguousarray(np.moveaxis(a, 1, 0).reshape(n_r, n * width, 3))
    u_r = np.ascontiguousarray(np.moveaxis(b - a, 1, 0).reshape(n_r, n * width, 3))
    uu = (u_r * u_r).sum(axis=2)
    inv_uu = np.divide(1.0, uu, out=np.zeros_like(uu), where=uu > 1e-24)
    slot_ok = _SLOT_USED[None] & ok[:, _SLOT_A] & ok[:, _SLOT_B] & ok[:, _SLOT_C]  # (P, R, W)
    slot_ok = np.moveaxis(slot_ok, 1, 0).reshape(n_r, n * width)
    ds_a = np.moveaxis(region_ds[None, :, None] + joint_ds[:, _SLOT_A], 1, 0).reshape(n_r, n * width)
    ds_b = np.moveaxis(region_ds[None, :, None] + joint_ds[:, _SLOT_B], 1, 0).reshape(n_r, n * width)
    return (
        a_r, u_r, inv_uu, uu <= 1e-24, np.where(slot_ok, ds_a, -np.inf), np.where(slot_ok, ds_b - ds_a, 0.0),
        ~slot_ok.any(axis=1),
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
        ok = np.isfinite(pos).all(axis=-1)
        if valid is not None:
            ok &= np.broadcast_to(np.asarray(valid, dtype=bool), ok.shape)
        region_ds = np.zeros(len(REGIONS)) if d_safe_region is None else np.asarray(d_safe_region, float)
        joint_ds = (
            np.zeros((n, N_JOINTS))
            if d_safe_joint is None
            else np.broadcast_to(np.asarray(d_safe_joint, dtype=float), (n, N_JOINTS))
        )
        if region_ds.shape != (len(REGIONS),) or not np.isfinite(region_ds).all():
            raise ValueError(f"d_safe_region must be 3 finite distances (m); got {region_ds!r}")
        if not np.isfinite(joint_ds[ok]).all():
            raise ValueError("d_safe_joint must be finite where the joints are valid")
        self.n_poses = n
        all_ok = bool(ok.all())
        clean = pos if all_ok else np.where(ok[..., None], pos, 0.0)  # keeps NaN out of the kernel
        n_r, width = _SLOT_A.shape
        # Slots of a region from all poses side by side: (R, P * W), in one compiled pass
        # (_slots_reference is the numpy version).
        self._a, self._u = np.empty((n_r, n * width, 3)), np.empty((n_r, n * width, 3))
        self._inv_uu, self._ds_a, self._ds_slope = (np.empty((n_r, n * width)) for _ in range(3))
        self._zero_len = np.empty((n_r, n * width), dtype=np.bool_)
        self.missing = np.empty(n_r, dtype=np.bool_)
        _slots_kernel(
            np.ascontiguousarray(clean), np.ascontiguousarray(ok), region_ds, np.ascontiguousarray(joint_ds),
            _SLOT_A, _SLOT_B, _SLOT_C, _SLOT_USED, self._a, self._u, self._inv_uu, self._zero_len,
            self._ds_a, self._ds_slope, self.missing,
        )
        self._pose = np.repeat(np.arange(n), width)
        self.missing.setflags(write=False)
        if velocities is None:
            self._v_a = self._v_b = None
        else:
            vel = np.broadcast_to(np.asarray(velocities, dtype=float), pos.shape)
            vel = vel if all_ok else np.where(ok[..., None], vel, 0.0)
            self._v_a = np.moveaxis(vel[:, _SLOT_A], 1, 0).reshape(n_r, n * width, 3)
            self._v_b = np.moveaxis(vel[:, _SLOT_B], 1, 0).reshape(n_r, n * width, 3)
        self._prepare_triangle(clean, ok, region_ds[_TORSO_REGION], joint_ds, velocities)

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
        floats = np.empty((n_e, n_r, 13))
        margin, d, ds, t = floats[..., 0], floats[..., 1], floats[..., 2], floats[..., 3]
        closest, direction, w = floats[..., 4:7], floats[..., 7:10], floats[..., 10:13]
        ints = np.empty((n_e, n_r, 4), dtype=np.int64)
        case, pose, slot, tri = ints[..., 0], ints[..., 1], ints[..., 2], ints[..., 3]
        _critical_kernel(
            p, self._a, self._u, self._inv_uu, self._zero_len, self._ds_a, self._ds_slope, self._pose,
            self._tri_p0, self._tri_n, self._tri_m1, self._tri_m2, self._tri_ds, self._tri_pose,
            _TORSO_REGION, margin, d, ds, closest, direction, case, pose, slot, t, tri, w,
        )
        if self._v_a is None or self._v_b is None:
            velocity = _zero_velocity(n_e, n_r)
        else:
            velocity = self._closest_velocity(slot, t, tri, w)
        return CriticalPoints(
            distance=d, d_safe=ds, margin=margin, closest=closest, direction=direction,
            velocity=velocity, case=case, pose=pose, missing=self.missing,
        )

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

_TRI_A, _TRI_B, _TRI_C = TORSO_TRIANGLE


@numba.njit(cache=True, nogil=True)
def _pose_distance_kernel(  # pragma: no cover - compiled; held to SkeletonObstacle by the tests
    points, pose, slot_a, slot_b, slot_used, tri_a, tri_b, tri_c, tri_region, out
):
    """``out[e, r]``: distance from ``points[e]`` to region ``r`` of one complete ``pose``, the
    arithmetic of :class:`SkeletonObstacle` (its slots, then the torso triangle's interior)."""
    # The torso triangle's plane and dual edge basis, as SkeletonObstacle._prepare_triangle.
    p0x, p0y, p0z = pose[tri_a, 0], pose[tri_a, 1], pose[tri_a, 2]
    e1x, e1y, e1z = pose[tri_b, 0] - p0x, pose[tri_b, 1] - p0y, pose[tri_b, 2] - p0z
    e2x, e2y, e2z = pose[tri_c, 0] - p0x, pose[tri_c, 1] - p0y, pose[tri_c, 2] - p0z
    nx, ny, nz = e1y * e2z - e1z * e2y, e1z * e2x - e1x * e2z, e1x * e2y - e1y * e2x
    area2 = np.sqrt(nx * nx + ny * ny + nz * nz)
    g11 = e1x * e1x + e1y * e1y + e1z * e1z
    g12 = e1x * e2x + e1y * e2y + e1z * e2z
    g22 = e2x * e2x + e2y * e2y + e2z * e2z
    has_tri = area2 > 1e-9 * (g11 + g22)  # _TRI_TOL
    det = g11 * g22 - g12 * g12
    m1x = m1y = m1z = m2x = m2y = m2z = 0.0
    if has_tri:
        m1x, m1y, m1z = (g22 * e1x - g12 * e2x) / det, (g22 * e1y - g12 * e2y) / det, (g22 * e1z - g12 * e2z) / det
        m2x, m2y, m2z = (g11 * e2x - g12 * e1x) / det, (g11 * e2y - g12 * e1y) / det, (g11 * e2z - g12 * e1z) / det
        nx, ny, nz = nx / area2, ny / area2, nz / area2
    n_r, n_k = slot_a.shape
    for e in range(points.shape[0]):
        px, py, pz = points[e, 0], points[e, 1], points[e, 2]
        for r in range(n_r):
            best = np.inf
            for k in range(n_k):
                if not slot_used[r, k]:
                    continue
                ja, jb = slot_a[r, k], slot_b[r, k]
                ax, ay, az = px - pose[ja, 0], py - pose[ja, 1], pz - pose[ja, 2]
                ux, uy, uz = pose[jb, 0] - pose[ja, 0], pose[jb, 1] - pose[ja, 1], pose[jb, 2] - pose[ja, 2]
                uu = ux * ux + uy * uy + uz * uz
                inv_uu = 1.0 / uu if uu > 1e-24 else 0.0
                t = (ax * ux + ay * uy + az * uz) * inv_uu
                t = 0.0 if t < 0.0 else (1.0 if t > 1.0 else t)
                vx, vy, vz = ax - t * ux, ay - t * uy, az - t * uz
                d = np.sqrt(vx * vx + vy * vy + vz * vz)
                if d < best:
                    best = d
            if r == tri_region and has_tri:
                ax, ay, az = px - p0x, py - p0y, pz - p0z
                w1 = ax * m1x + ay * m1y + az * m1z
                w2 = ax * m2x + ay * m2y + az * m2z
                w0 = 1.0 - w1 - w2
                if w0 >= 0.0 and w1 >= 0.0 and w2 >= 0.0:
                    d = abs(ax * nx + ay * ny + az * nz)
                    if d < best:
                        best = d
            out[e, r] = best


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
