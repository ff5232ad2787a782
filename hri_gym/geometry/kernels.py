"""The obstacle's compiled passes (numba, cached), with the numpy references the tests hold
them to (bitwise) beside them."""

from __future__ import annotations

import math

import numba
import numpy as np

from hri_gym.geometry.primitives import _SLOT_A, _SLOT_B, _SLOT_C, _SLOT_USED, _TORSO_REGION

#: The last axis of :func:`critical_into`'s outputs: floats margin, distance, d_safe, t,
#: closest (3), direction (3), triangle weights (3); ints case, pose, slot, triangle.
FLOAT_FIELDS, INT_FIELDS = 13, 4


@numba.njit(cache=True, nogil=True)
def critical_into(  # pragma: no cover - compiled; its results are tested through the class
    p, a, u, inv_uu, zero_len, ds_a, ds_slope, slot_pose, tri_p0, tri_n, tri_m1, tri_m2, tri_ds, tri_pose,
    floats, ints,
):
    """:func:`_critical_kernel` for robot points ``p`` ``(E, 3)`` against an obstacle's
    ``kernel_arrays``, into ``floats`` ``(E, 3, FLOAT_FIELDS)`` and ``ints`` ``(E, 3, INT_FIELDS)``."""
    _critical_kernel(
        p, a, u, inv_uu, zero_len, ds_a, ds_slope, slot_pose, tri_p0, tri_n, tri_m1, tri_m2, tri_ds, tri_pose,
        _TORSO_REGION, floats[..., 0], floats[..., 1], floats[..., 2], floats[..., 4:7], floats[..., 7:10],
        ints[..., 0], ints[..., 1], ints[..., 2], floats[..., 3], ints[..., 3], floats[..., 10:13],
    )


@numba.njit(cache=True, nogil=True)
def region_margin(margin, active, out):  # pragma: no cover - compiled; held to numpy by the tests
    """``out[r]``: the smallest ``margin[e, r]`` over the robot points (NaN if one is NaN,
    as ``min`` is) for an ``active`` region, NaN for the others:
    ``np.where(active, margin.min(axis=0), np.nan)``."""
    for r in range(out.shape[0]):
        if not active[r]:
            out[r] = np.nan
            continue
        best = np.inf
        for e in range(margin.shape[0]):
            m = margin[e, r]
            if np.isnan(m):
                best = np.nan
                break
            best = min(best, m)
        out[r] = best


@numba.njit(cache=True, nogil=True, inline="always")
def _clamp01(t):  # pragma: no cover - compiled
    return 0.0 if t < 0.0 else (1.0 if t > 1.0 else t)


@numba.njit(cache=True, nogil=True)
def _slot_margins(px, py, pz, ax_, ay_, az_, ux_, uy_, uz_, inv_uu, ds_a, ds_slope, out):  # pragma: no cover - compiled
    """``out[k]``: the margin (distance less safe distance, m) from the point ``p`` to slot
    ``k`` of one region, its segment ``a + t u`` (coordinate rows ``a*_``, ``u*_``)."""
    for k in range(out.shape[0]):
        ax, ay, az = px - ax_[k], py - ay_[k], pz - az_[k]
        ux, uy, uz = ux_[k], uy_[k], uz_[k]
        t = _clamp01((ax * ux + ay * uy + az * uz) * inv_uu[k])
        vx, vy, vz = ax - t * ux, ay - t * uy, az - t * uz
        out[k] = np.sqrt(vx * vx + vy * vy + vz * vz) - (ds_a[k] + t * ds_slope[k])


@numba.njit(cache=True, nogil=True)
def _critical_kernel(  # pragma: no cover - compiled; its results are tested through the class
    p, a, u, inv_uu, zero_len, ds_a, ds_slope, slot_pose, tri_p0, tri_n, tri_m1, tri_m2, tri_ds,
    tri_pose, tri_region, out_margin, out_d, out_ds, out_closest, out_dir, out_case, out_pose,
    out_slot, out_t, out_tri, out_w,
):
    """For each robot point and region, the slot (segment) or triangle of smallest margin.

    The slots in two passes: every slot's margin (:func:`_slot_margins`, a loop the compiler
    vectorises), then the first smallest, whose closest place is worked out again with the same
    arithmetic; a slot unused or touching a lost joint (safe distance -inf) has margin +inf."""
    n_e, n_r, n_k = p.shape[0], a.shape[0], a.shape[2]
    margins = np.empty(n_k)
    for e in range(n_e):
        px, py, pz = p[e, 0], p[e, 1], p[e, 2]
        for r in range(n_r):
            _slot_margins(px, py, pz, a[r, 0], a[r, 1], a[r, 2], u[r, 0], u[r, 1], u[r, 2], inv_uu[r], ds_a[r],
                          ds_slope[r], margins)
            best = np.inf
            bslot = btri = -1
            for k in range(n_k):
                if margins[k] < best:
                    best, bslot = margins[k], k
            bd = bds = bt = np.nan
            bvx = bvy = bvz = np.nan
            bw0 = bw1 = bw2 = 0.0
            if bslot >= 0:
                k = bslot
                ax, ay, az = px - a[r, 0, k], py - a[r, 1, k], pz - a[r, 2, k]
                ux, uy, uz = u[r, 0, k], u[r, 1, k], u[r, 2, k]
                t = _clamp01((ax * ux + ay * uy + az * uz) * inv_uu[r, k])
                bvx, bvy, bvz = ax - t * ux, ay - t * uy, az - t * uz
                bd, bds, bt = np.sqrt(bvx * bvx + bvy * bvy + bvz * bvz), ds_a[r, k] + t * ds_slope[r, k], t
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
def _valid_joints(pos, mask, joint_ds, ok):  # pragma: no cover - compiled; held to numpy by the tests
    """Into ``(P, 9)`` ``ok``: the joints of ``(P, 9, 3)`` ``pos`` that are finite and valid in
    ``mask`` (``(P, 9)``, or ``(1, 9)`` for every pose). Returns ``(every joint ok, the ``(P, 9)``
    ``joint_ds`` finite at every ok joint)``."""
    every, ds_finite = True, True
    for p in range(pos.shape[0]):
        row = 0 if mask.shape[0] == 1 else p
        for j in range(pos.shape[1]):
            good = (mask[row, j] and math.isfinite(pos[p, j, 0]) and math.isfinite(pos[p, j, 1])
                    and math.isfinite(pos[p, j, 2]))
            ok[p, j] = good
            every = every and good
            if good and not math.isfinite(joint_ds[p, j]):
                ds_finite = False
    return every, ds_finite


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
                    a_out[r, c, i], u_out[r, c, i] = a, u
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
    """The slot arrays of :class:`SkeletonObstacle` in numpy: ``a`` and ``u`` ``(R, 3, K)``
    (coordinate-major, so the slot search runs over contiguous rows), ``inv_uu``, ``zero_len``,
    ``ds_a``, ``ds_slope`` ``(R, K)``, ``missing`` ``(R,)``."""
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
        np.ascontiguousarray(a_r.transpose(0, 2, 1)), np.ascontiguousarray(u_r.transpose(0, 2, 1)), inv_uu,
        uu <= 1e-24, np.where(slot_ok, ds_a, -np.inf), np.where(slot_ok, ds_b - ds_a, 0.0), ~slot_ok.any(axis=1),
    )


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
