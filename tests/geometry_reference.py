"""The exhaustive NumPy geometry the tests hold :class:`hri_gym.geometry.SkeletonObstacle` to.

Exact distances and closest points from robot points to the 17 primitives of ``P`` poses: the
primitive functions (``point_point``, ``point_segment``, ``point_triangle``), the skeleton pass
(``human_primitives``, ``skeleton_distances``) and the per-region / overall minima. Only the tests
use it (it left ``hri_gym.geometry`` in issue 17).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import numpy.typing as npt

from hri_gym.geometry import (
    EDGES,
    MISSING,
    N_PRIMITIVES,
    PLANE,
    POINT,
    PRIMITIVE_JOINTS,
    PRIMITIVE_REGION,
    REGION_MASK,
    SEGMENT,
    TRIANGLE_INDEX,
)
from hri_gym.geometry.primitives import _TRI_TOL
from hri_gym.humans.skeleton import N_JOINTS, REGIONS, SEGMENTS, TORSO_TRIANGLE, check_positions

# Segments shorter than this (m) are treated as their first endpoint.
_SEG_EPS = 1e-12
_SEG_EPS2 = _SEG_EPS * _SEG_EPS
# The same, padded by repeating the primitive's first joint (for validity gathers).
_PRIM_JOINTS_REP = np.where(PRIMITIVE_JOINTS < 0, PRIMITIVE_JOINTS[:, :1], PRIMITIVE_JOINTS)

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

