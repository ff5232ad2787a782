"""Compiled per-control-tick kernels of the env, each next to the plain reference it must match.

The env runs these at every control tick (1 kHz by default), where numpy's and MuJoCo's
per-call costs on 3- to 7-element arrays add up to several times the physics step. Each
kernel does what its reference does, in one compiled call, with the same rounding:
``tests/test_env_kernels.py`` holds them to the bit (their numbers feed the physics).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from hri_gym.envs import native
from hri_gym.humans.source import frame_pair

# -- the robot's command limits --------------------------------------------------------------


def limit_command_reference(
    qd_nominal: np.ndarray, previous: np.ndarray, qd_max: np.ndarray, dqd_max: np.ndarray
) -> np.ndarray:
    """The robot's own interface: the velocity limit, then the acceleration limit (the change
    from the previous command within ``dqd_max`` = ``qdd_max * dt``)."""
    qd = np.minimum(np.maximum(qd_nominal, -qd_max), qd_max)
    return np.minimum(np.maximum(qd, previous - dqd_max), previous + dqd_max)


@numba.njit(cache=True, nogil=True)
def limit_command(qd_nominal, previous, qd_max, dqd_max, out, ctrl):  # pragma: no cover - compiled
    """:func:`limit_command_reference` into ``out`` and ``ctrl[:7]`` (the actuators)."""
    for j in range(qd_nominal.shape[0]):
        v = max(qd_nominal[j], -qd_max[j])
        v = min(v, qd_max[j])
        v = max(v, previous[j] - dqd_max[j])
        v = min(v, previous[j] + dqd_max[j])
        out[j] = v
        ctrl[j] = v


# -- the person's body -----------------------------------------------------------------------


def blend_reference(
    pos_a: np.ndarray, pos_d: np.ndarray, quat_a: np.ndarray, quat_d: np.ndarray, w: float
) -> tuple[np.ndarray, np.ndarray]:
    """Part positions ``pos_a + w pos_d`` and (not normalised) quaternions ``quat_a + w quat_d``."""
    return pos_a + w * pos_d, quat_a + w * quat_d


@numba.njit(cache=True, nogil=True)
def blend(pos_a, pos_d, quat_a, quat_d, w, mocap_pos, mocap_quat, first, torso):  # pragma: no cover - compiled
    """:func:`blend_reference` written into the mocap arrays: parts ``first ..`` get the
    positions, the segments ``first ..`` the first quaternions and ``torso`` the last one."""
    for p in range(pos_a.shape[0]):
        for c in range(3):
            mocap_pos[first + p, c] = pos_a[p, c] + w * pos_d[p, c]
    n_seg = quat_a.shape[0] - 1
    for s in range(n_seg + 1):
        row = first + s if s < n_seg else torso
        for c in range(4):
            mocap_quat[row, c] = quat_a[s, c] + w * quat_d[s, c]


def torso_axes(
    lx: float, ly: float, lz: float, ux: float, uy: float, uz: float
) -> tuple[float, float, float, float, float, float, float, float, float, float, float]:
    """The torso box's axes from the shoulder line ``l`` and the spine ``u`` (m): x along the
    shoulders, z up the spine made orthogonal to x, y = z x x; returns x, y, z (each unit,
    world frame) and the shoulder width and spine height. Plain Python, which the numpy
    reference runs as is and :func:`part_states` compiled (one source for both)."""
    width = math.sqrt(lx * lx + ly * ly + lz * lz)
    if width > 1e-9:
        lx, ly, lz = lx / width, ly / width, lz / width
    else:
        lx, ly, lz = 0.0, 1.0, 0.0
    along = ux * lx + uy * ly + uz * lz
    ux, uy, uz = ux - along * lx, uy - along * ly, uz - along * lz
    height = math.sqrt(ux * ux + uy * uy + uz * uz)
    if height > 1e-9:
        ux, uy, uz = ux / height, uy / height, uz / height
    else:
        ux, uy, uz = 0.0, 0.0, 1.0
    return lx, ly, lz, uy * lz - uz * ly, uz * lx - ux * lz, ux * ly - uy * lx, ux, uy, uz, width, height


_torso_axes_compiled = numba.njit(cache=True, inline="always")(torso_axes)


@numba.njit(cache=True)
def part_states(  # pragma: no cover - compiled; held to HumanBody.part_states_reference
    positions, seg_a, seg_b, ends, shoulders, spine, seg_radius, min_half, half_depth, torso_mat, pos, quat, size
):
    """``HumanBody.part_states_reference`` into ``pos`` ``(11, 3)``, ``quat`` ``(8, 4)`` and
    ``size`` ``(8, 3)``, with its rounding: its linear maps have at most two nonzero weights
    per row (+-1 or 0.5), so each entry is one rounded sum in any order, and the norms sum
    their squares in numpy's order for these short rows."""
    n_seg = seg_a.shape[0]
    for i in range(n_seg):
        a, b = seg_a[i], seg_b[i]
        sx = positions[b, 0] - positions[a, 0]
        sy = positions[b, 1] - positions[a, 1]
        sz = positions[b, 2] - positions[a, 2]
        for c in range(3):
            pos[i, c] = 0.5 * positions[a, c] + 0.5 * positions[b, c]
        length = np.sqrt(sx * sx + sy * sy + sz * sz)
        q0, q1, q2 = length + sz, -sy, sx
        norm = np.sqrt(q0 * q0 + q1 * q1 + q2 * q2)  # the fourth entry is 0
        if norm < 1e-9:  # a segment pointing straight down, or of zero length
            q0, q1, q2, norm = 0.0, 1.0, 0.0, 1.0
        quat[i, 0], quat[i, 1], quat[i, 2], quat[i, 3] = q0 / norm, q1 / norm, q2 / norm, 0.0 / norm
        size[i, 0] = seg_radius[i]
        size[i, 1] = max(0.5 * length, min_half)
        size[i, 2] = 0.0
    for i in range(ends.shape[0]):
        for c in range(3):
            pos[n_seg + i, c] = positions[ends[i], c]
    # The torso box: x along the shoulders, z up the spine (made orthogonal to x), y = z x x.
    lx = positions[shoulders[1], 0] - positions[shoulders[0], 0]
    ly = positions[shoulders[1], 1] - positions[shoulders[0], 1]
    lz = positions[shoulders[1], 2] - positions[shoulders[0], 2]
    ux = positions[spine[1], 0] - positions[spine[0], 0]
    uy = positions[spine[1], 1] - positions[spine[0], 1]
    uz = positions[spine[1], 2] - positions[spine[0], 2]
    lx, ly, lz, yx, yy, yz, ux, uy, uz, width, height = _torso_axes_compiled(lx, ly, lz, ux, uy, uz)
    m = torso_mat
    m[0], m[1], m[2], m[3], m[4], m[5], m[6], m[7], m[8] = lx, yx, ux, ly, yy, uy, lz, yz, uz
    native.mju_mat2Quat(quat[n_seg:].ctypes.data, m.ctypes.data)
    size[n_seg, 0] = max(0.5 * width, min_half)
    size[n_seg, 1] = half_depth
    size[n_seg, 2] = max(height, min_half)


@numba.njit(cache=True)
def keyframes(  # pragma: no cover - compiled; held to HumanBody.set_keyframes_reference
    a, b, last_b, pos_b, quat_b, size_b, seg_a, seg_b, ends, shoulders, spine, seg_radius, min_half,
    half_depth, torso_mat, pos_a, quat_a, size_a, pos_d, quat_d, geom_size, geom_rbound, geom_aabb, g0, torso_geom,
):
    """``HumanBody.set_keyframes_reference`` in one call: the part states of frames ``a`` and
    ``b`` (``a``'s taken from the previous call's ``b`` where ``a`` equals ``last_b``; NaN
    before the first call), the blend's start and difference arrays, and the geom sizes,
    bounding spheres and boxes for the larger of the two frames. ``last_b``, ``pos_b``,
    ``quat_b`` and ``size_b`` carry ``b`` and its (not flipped) states to the next call."""
    same = True
    for j in range(a.shape[0]):
        for c in range(3):
            same = same and a[j, c] == last_b[j, c]  # NaN never equals: np.array_equal
    if same:
        pos_a[:], quat_a[:], size_a[:] = pos_b, quat_b, size_b
    else:
        part_states(a, seg_a, seg_b, ends, shoulders, spine, seg_radius, min_half, half_depth, torso_mat, pos_a,
                    quat_a, size_a)
    part_states(b, seg_a, seg_b, ends, shoulders, spine, seg_radius, min_half, half_depth, torso_mat, pos_b, quat_b,
                size_b)
    last_b[:] = b
    for p in range(pos_a.shape[0]):
        for c in range(3):
            pos_d[p, c] = pos_b[p, c] - pos_a[p, c]
    for s in range(quat_a.shape[0]):
        dot = quat_a[s, 0] * quat_b[s, 0] + quat_a[s, 1] * quat_b[s, 1]
        dot = dot + quat_a[s, 2] * quat_b[s, 2] + quat_a[s, 3] * quat_b[s, 3]
        sign = -1.0 if dot < 0.0 else 1.0  # same hemisphere for the blend
        for c in range(4):
            quat_d[s, c] = sign * quat_b[s, c] - quat_a[s, c]
    # MuJoCo culls contacts with the bounding sphere and box: keep them in step with the size.
    n_seg = seg_a.shape[0]
    for s in range(n_seg + 1):
        g = g0 + s if s < n_seg else torso_geom
        for c in range(3):
            geom_size[g, c] = max(size_a[s, c], size_b[s, c])
        if s < n_seg:
            geom_rbound[g] = geom_size[g, 1] + geom_size[g, 0]
            geom_aabb[g, 5] = geom_size[g, 1] + geom_size[g, 0]
        else:
            x, y, z = geom_size[g, 0], geom_size[g, 1], geom_size[g, 2]
            geom_rbound[g] = math.sqrt(x * x + y * y + z * z)
            geom_aabb[g, 3], geom_aabb[g, 4], geom_aabb[g, 5] = x, y, z


# -- the observation ---------------------------------------------------------------------------


@numba.njit(cache=True, nogil=True)
def observation(  # pragma: no cover - compiled; held to HRIEnv._observation_reference by the tests
    qpos, qpos_idx, qvel, qvel_idx, ee, target, task, seen, valid, age, out
):
    """The observation vector (``HRIEnv`` docs the layout): the arm's joint positions and
    velocities, the end-effector and the target relative to it, the task's own terms, the
    person's camera frame (``seen`` ``(J, 3)`` positions, 0 where ``valid`` is False, then
    the ``(J,)`` valid flags) and its age, into ``out``: False, with nothing written, where
    ``out`` is not ``n_q + n_v + 6 + n_t + 4 J + 1`` long, ``ee`` or ``target`` not 3 or
    ``valid`` not ``J`` (compiled code reads past an array's end without an error)."""
    n_q, n_v, n_t, n_j = qpos_idx.shape[0], qvel_idx.shape[0], task.shape[0], seen.shape[0]
    if (out.shape[0] != n_q + n_v + 6 + n_t + 4 * n_j + 1 or valid.shape[0] != n_j or ee.shape[0] != 3
            or target.shape[0] != 3):
        return False
    for i in range(n_q):
        out[i] = qpos[qpos_idx[i]]
    k = n_q
    for i in range(n_v):
        out[k + i] = qvel[qvel_idx[i]]
    k += n_v
    for c in range(3):
        out[k + c] = ee[c]
        out[k + 3 + c] = target[c] - ee[c]
    k += 6
    for i in range(n_t):
        out[k + i] = task[i]
    k += n_t
    for j in range(n_j):
        for c in range(3):
            out[k + 3 * j + c] = seen[j, c] if valid[j] else 0.0
        out[k + 3 * n_j + j] = 1.0 if valid[j] else 0.0
    out[k + 4 * n_j] = age
    return True


# -- the fused control tick ------------------------------------------------------------------

#: Why :func:`run_ticks` returned: every tick done; the person's key frame or camera frame
#: changes at the next tick (the env sets the new frame up in Python, then calls again, or runs
#: that tick in Python); a robot-human contact (the env lists the contacts).
TICKS_DONE, TICKS_PYTHON, TICKS_CONTACT = 0, 1, 2


@numba.njit(cache=True)
def run_ticks(  # pragma: no cover - compiled; held to HRIEnv._control_tick by the tests
    n, m_ptr, d_ptr, time, ncon, contact, contact_geom, contact_size, pair,
    key_frame, key_rate, seen_frame, seen_rate,
    pos_a, pos_d, quat_a, quat_d, mocap_pos, mocap_quat, first, torso,
    cartesian, motion, site, site_xmat, goal, gain, jacp, jacr, jac, rot_err, twist, jjt, damping_eye, sol,
    qd_nominal, previous, qd_max, dqd_max, ctrl, robot_geoms, human_geoms,
    frames, loop, key_out, settle, *keys,
):
    """Up to ``n`` control ticks of ``HRIEnv._control_tick`` without a tick controller, in
    one call: the body blend, the Cartesian resolve (``cartesian``; else ``motion`` is the
    joint velocity), the command limits into ``previous`` and ``ctrl``, ``mj_step`` and the
    contact check, with MuJoCo's own C functions (:mod:`hri_gym.envs.native`).

    Returns ``(ticks done, why)``, why one of ``TICKS_*``. It stops before a tick at which the
    person's key frame (``key_frame`` at ``key_rate``) or camera frame (``seen_frame`` at
    ``seen_rate``; rate 0 and frame 0: never) would change, leaving that tick undone, and
    after a tick with a robot-human contact. With ``frames`` (the source's ``(T, 9, 3)``
    key frames, :meth:`~hri_gym.humans.HumanSource.keyframe_table`; none: ``(0, 9, 3)``) it
    sets a new key frame up itself (:func:`advance_keyframe`; ``keys``: what :func:`keyframes`
    takes after the two frames, ``HumanBody.advance_arguments``) where there is one after it,
    and leaves the last one set up in ``key_out[0]``. With
    ``settle``, all ``n`` ticks done, it brings the kinematics up to date (``mj_kinematics``:
    ``mj_step`` leaves them one integration behind), as the env does at the end of a step.
    """
    for i in range(n):
        if frames.shape[0]:
            key_frame = advance_keyframe(time[0], key_frame, key_rate, frames, loop, keys)
            key_out[0] = key_frame
        if not tick_command(
            m_ptr, d_ptr, time, key_frame, key_rate, seen_frame, seen_rate, pos_a, pos_d, quat_a, quat_d,
            mocap_pos, mocap_quat, first, torso, cartesian, motion, site, site_xmat, goal, gain, jacp, jacr, jac,
            rot_err, twist, jjt, damping_eye, sol, qd_nominal,
        ):
            return i, TICKS_PYTHON
        if tick_physics(
            m_ptr, d_ptr, ncon, contact, contact_geom, contact_size, pair, qd_nominal, previous, qd_max, dqd_max,
            ctrl, robot_geoms, human_geoms,
        ):
            return i + 1, TICKS_CONTACT
    if settle:
        native.mj_kinematics(m_ptr, d_ptr)
    return n, TICKS_DONE


@numba.njit(cache=True)
def advance_keyframe(t, key_frame, key_rate, frames, loop, keys):  # pragma: no cover - compiled; ArrayHuman.keyframes then HumanBody.set_keyframes
    """The key frame at ``t``: where it is not ``key_frame`` and its next frame is in
    ``frames`` (or they ``loop``), ``ArrayHuman.keyframes(t)``'s two frames set up by
    :func:`keyframes` with ``keys`` (what ``HRIEnv`` does at the frame in Python); else
    ``key_frame`` unchanged (the end of a clip: the env holds the last frame in Python)."""
    k = int(max(t, 0.0) * key_rate)
    n = frames.shape[0]
    if k == key_frame or not (loop or k + 1 < n):
        return key_frame
    i, j = frame_pair(k, n, loop)
    keyframes(frames[i], frames[j], *keys)
    return k


@numba.njit(cache=True)
def tick_command(  # pragma: no cover - compiled; the first half of HRIEnv._control_tick
    m_ptr, d_ptr, time, key_frame, key_rate, seen_frame, seen_rate, pos_a, pos_d, quat_a, quat_d,
    mocap_pos, mocap_quat, first, torso, cartesian, motion, site, site_xmat, goal, gain, jacp, jacr, jac,
    rot_err, twist, jjt, damping_eye, sol, qd_nominal,
):
    """The tick's body blend and nominal joint velocity (into ``qd_nominal``): False, with
    nothing done, where the person's key frame or camera frame changes at this tick."""
    t = time[0]
    s = max(t, 0.0) * key_rate
    if int(s) != key_frame or int(t * seen_rate + 1e-9) != seen_frame:
        return False
    blend(pos_a, pos_d, quat_a, quat_d, s - key_frame, mocap_pos, mocap_quat, first, torso)
    if cartesian:
        _resolve(m_ptr, d_ptr, motion, site, site_xmat, goal, gain, jacp, jacr, jac, rot_err, twist, jjt,
                 damping_eye, sol, qd_nominal)
    else:
        qd_nominal[:] = motion
    return True


@numba.njit(cache=True)
def tick_physics(  # pragma: no cover - compiled; the second half of HRIEnv._control_tick
    m_ptr, d_ptr, ncon, contact, contact_geom, contact_size, pair, qd, previous, qd_max, dqd_max, ctrl,
    robot_geoms, human_geoms,
):
    """The command limits of ``qd`` (into ``previous``, the next tick's, and ``ctrl``),
    ``mj_step`` and the contact check: True on a robot-human contact."""
    limit_command(qd, previous, qd_max, dqd_max, previous, ctrl)
    native.mj_step(m_ptr, d_ptr)
    return ncon[0] > 0 and _human_contact(ncon[0], contact[0], contact_geom, contact_size, pair, robot_geoms,
                                          human_geoms)


@numba.njit(cache=True)
def _resolve(  # pragma: no cover - compiled; CartesianResolver.resolve, call for call
    m_ptr, d_ptr, v, site, site_xmat, goal, gain, jacp, jacr, jac, e, twist, a, damping_eye, sol, qd
):
    n_arm = jac.shape[1]
    native.mj_jacSite(m_ptr, d_ptr, jacp.ctypes.data, jacr.ctypes.data, site)
    for r in range(3):
        for c in range(n_arm):
            jac[r, c] = jacp[r, c]
            jac[3 + r, c] = jacr[r, c]
    native.mju_mulMatMatT(e.ctypes.data, site_xmat.ctypes.data, goal.ctypes.data, 3, 3, 3)
    k = -0.5 * gain
    for r in range(3):
        twist[r] = v[r]
    twist[3] = k * (e[2, 1] - e[1, 2])
    twist[4] = k * (e[0, 2] - e[2, 0])
    twist[5] = k * (e[1, 0] - e[0, 1])
    native.mju_mulMatMatT(a.ctypes.data, jac.ctypes.data, jac.ctypes.data, 6, n_arm, 6)
    for r in range(6):
        for c in range(6):
            a[r, c] += damping_eye[r, c]
    native.mju_cholFactor(a.ctypes.data, 6, 0.0)
    native.mju_cholSolve(sol.ctypes.data, a.ctypes.data, twist.ctypes.data, 6)
    native.mju_mulMatTVec(qd.ctypes.data, jac.ctypes.data, sol.ctypes.data, 6, n_arm)


@numba.njit(cache=True)
def _human_contact(  # pragma: no cover - compiled; the check at the end of _control_tick
    n, address, geom_offset, size, pair, robot_geoms, human_geoms
):
    for c in range(n):
        native.memcpy(pair.ctypes.data, address + c * size + geom_offset, 8)
        g0, g1 = pair[0], pair[1]
        if g0 < 0 or g1 < 0:  # flex contacts name no geom
            continue
        if (robot_geoms[g0] and human_geoms[g1]) or (robot_geoms[g1] and human_geoms[g0]):
            return True
    return False
