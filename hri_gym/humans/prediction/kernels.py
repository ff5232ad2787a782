"""Compiled kernels of the per-camera-frame forecast, each held to its numpy version by
``tests/test_prediction_kernels.py`` (to the bit: the same operations in the same order).

A safety filter forecasts the person at every camera frame, inside its control loop: in numpy
the constant-velocity forecast was some twenty small-array calls, ~180 us per frame with the
caches cold from the physics between frames; these kernels do it in a few.
"""

from __future__ import annotations

import math

import numba

#: :func:`history_status`'s answers.
HISTORY_COMPLETE, HISTORY_GAPS, HISTORY_BAD_ENTRY, HISTORY_UNSEEN_JOINT = 0, 1, -1, -2


@numba.njit(cache=True, nogil=True)
def history_status(positions, valid):  # pragma: no cover - compiled; held to prepare_history's numpy checks
    """What :func:`~hri_gym.humans.prediction.base.prepare_history` finds in ``(L, 9, 3)``
    ``positions`` and their ``(L, 9)`` ``valid`` mask: :data:`HISTORY_COMPLETE` (every entry
    observed), :data:`HISTORY_GAPS` (some unobserved, to fill), or its first error in its order:
    :data:`HISTORY_BAD_ENTRY` (an observed entry not finite), :data:`HISTORY_UNSEEN_JOINT`."""
    n_frames, n_joints = valid.shape
    gaps = False
    for k in range(n_frames):
        for j in range(n_joints):
            if not valid[k, j]:
                gaps = True
            elif not (math.isfinite(positions[k, j, 0]) and math.isfinite(positions[k, j, 1])
                      and math.isfinite(positions[k, j, 2])):
                return HISTORY_BAD_ENTRY
    if gaps:
        for j in range(n_joints):
            seen = False
            for k in range(n_frames):
                seen = seen or valid[k, j]
            if not seen:
                return HISTORY_UNSEEN_JOINT
        return HISTORY_GAPS
    return HISTORY_COMPLETE


@numba.njit(cache=True, nogil=True)
def line_fit(recent, w_end, w_vel, anchor, velocity):  # pragma: no cover - compiled; the einsums of ConstantVelocityPredictor._fit
    """The least-squares line through each joint's ``(W, 9, 3)`` ``recent`` frames with the fixed
    weights of a gap-free window: ``anchor = sum_k w_end[k] recent[k]`` (m) and ``velocity =
    sum_k w_vel[k] recent[k]`` (m/frame), each ``(9, 3)``, summed in frame order."""
    for j in range(recent.shape[1]):
        for c in range(3):
            a = 0.0
            v = 0.0
            for k in range(recent.shape[0]):
                a += w_end[k] * recent[k, j, c]
                v += w_vel[k] * recent[k, j, c]
            anchor[j, c] = a
            velocity[j, c] = v


@numba.njit(cache=True, nogil=True)
def extrapolate(anchor, velocity, max_step, ahead, stale, mean):  # pragma: no cover - compiled; ConstantVelocityPredictor.predict's numpy
    """Each joint's ``(9, 3)`` ``velocity`` (m/frame, in place) clipped to ``max_step`` m/frame,
    and followed from its ``anchor`` for ``ahead[h] + stale[j]`` frames into ``(H, 9, 3)``
    ``mean`` (m): ``stale`` ``(9,)`` frames since each joint's last observation."""
    for j in range(velocity.shape[0]):
        vx, vy, vz = velocity[j, 0], velocity[j, 1], velocity[j, 2]
        speed = math.sqrt(vx * vx + vy * vy + vz * vz)
        if speed > max_step:
            scale = max_step / speed
            for c in range(3):
                velocity[j, c] *= scale
    for h in range(mean.shape[0]):
        for j in range(velocity.shape[0]):
            steps = ahead[h] + stale[j]
            for c in range(3):
                mean[h, j, c] = anchor[j, c] + steps * velocity[j, c]


@numba.njit(cache=True, nogil=True)
def growing_sigma(sigma_rate, rate_hz, ahead, stale, sigma):  # pragma: no cover - compiled; the baselines' _sigma
    """``(H, 9, 3)`` ``sigma`` (m): ``sigma_rate`` (m/s per axis) times the seconds from each
    joint's last observation (``stale`` ``(9,)`` frames before the last) to each forecast frame
    (``ahead`` ``(H,)`` frames after it)."""
    for h in range(sigma.shape[0]):
        for j in range(sigma.shape[1]):
            s = sigma_rate * ((ahead[h] + stale[j]) / rate_hz)
            for c in range(3):
                sigma[h, j, c] = s


# -- the motion MLP's window and decoding (MotionMLPPredictor.forecast_batch) -----------------


@numba.njit(cache=True, nogil=True)
def point_norms(sigma, out):  # pragma: no cover - compiled; Prediction.point_sigma_reference
    """``out[h, j]``: the Euclidean norm of ``sigma[h, j]`` ``(3,)``, summed as its reference."""
    for h in range(sigma.shape[0]):
        for j in range(sigma.shape[1]):
            x, y, z = sigma[h, j, 0], sigma[h, j, 1], sigma[h, j, 2]
            out[h, j] = math.sqrt((x * x + z * z) + y * y)


@numba.njit(cache=True, nogil=True)
def heading(positions, valid, left, right, frames, min_width, yaw, ok):  # pragma: no cover - compiled; representation.estimate_heading
    """:func:`~hri_gym.humans.prediction.representation.estimate_heading` of ``(B, T, 9, 3)``
    windows into ``(B,)`` ``yaw`` (rad) and ``ok``: the mean shoulder line (``left`` minus
    ``right`` shoulder, horizontal) of the last ``frames`` frames that observe both, summed in
    frame order as numpy sums it."""
    for b in range(valid.shape[0]):
        n, sx, sy = 0, 0.0, 0.0
        first = valid.shape[1]
        for t in range(valid.shape[1] - 1, -1, -1):  # the frames used, from the end
            if n == frames:
                break
            if valid[b, t, left] and valid[b, t, right]:
                n += 1
                first = t
        for t in range(first, valid.shape[1]):
            if valid[b, t, left] and valid[b, t, right]:
                sx += positions[b, t, left, 0] - positions[b, t, right, 0]
                sy += positions[b, t, left, 1] - positions[b, t, right, 1]
        if n == 0:
            yaw[b], ok[b] = 0.0, False
            continue
        mx, my = sx / n, sy / n
        ok[b] = math.sqrt(mx * mx + my * my) >= min_width
        yaw[b] = math.atan2(-mx, my) if ok[b] else 0.0


@numba.njit(cache=True, nogil=True)
def window_checks(positions, valid, max_stale, stale, ok):  # pragma: no cover - compiled; forecast_batch's numpy
    """Into ``(B, 9)`` ``stale`` each joint's frames since its last observation (the window
    length if never) and into ``(B,)`` ``ok`` (in place) False where a joint is staler than
    ``max_stale`` frames or a position is not finite."""
    n_frames = valid.shape[1]
    for b in range(valid.shape[0]):
        worst = 0
        for j in range(valid.shape[2]):
            s = n_frames
            for t in range(n_frames - 1, -1, -1):
                if valid[b, t, j]:
                    s = n_frames - 1 - t
                    break
            stale[b, j] = s
            worst = max(worst, s)
        good = worst <= max_stale
        for t in range(n_frames):
            for j in range(positions.shape[2]):
                for c in range(3):
                    good = good and math.isfinite(positions[b, t, j, c])
        ok[b] = ok[b] and good


@numba.njit(cache=True, nogil=True)
def body_window(positions, torso, cos_back, sin_back, disp, last, velocity):  # pragma: no cover - compiled; mlp_net.body_inputs
    """``mlp_net.body_inputs``' elementwise part for ``(B, L, 9, 3)`` windows: each pose about
    the last frame's ``torso`` rotated by the heading's ``(B,)`` ``cos_back`` / ``sin_back``
    (of minus the yaw) into the body frame; into ``disp`` ``(B, L, 9, 3)`` its displacement from
    the last pose, ``last`` ``(B, 9, 3)`` that pose and ``velocity`` ``(B, 9, 3)`` the last step."""
    n_frames = positions.shape[1]
    for b in range(positions.shape[0]):
        c, s = cos_back[b], sin_back[b]
        ox, oy, oz = positions[b, -1, torso, 0], positions[b, -1, torso, 1], positions[b, -1, torso, 2]
        for j in range(positions.shape[2]):
            for t in (n_frames - 1, n_frames - 2):  # the last pose first: the others are relative to it
                x, y = positions[b, t, j, 0] - ox, positions[b, t, j, 1] - oy
                lx, ly, lz = c * x - s * y, s * x + c * y, positions[b, t, j, 2] - oz
                if t == n_frames - 1:
                    last[b, j, 0], last[b, j, 1], last[b, j, 2] = lx, ly, lz
                else:
                    velocity[b, j, 0] = last[b, j, 0] - lx
                    velocity[b, j, 1] = last[b, j, 1] - ly
                    velocity[b, j, 2] = last[b, j, 2] - lz
            for t in range(n_frames):
                x, y = positions[b, t, j, 0] - ox, positions[b, t, j, 1] - oy
                disp[b, t, j, 0] = (c * x - s * y) - last[b, j, 0]
                disp[b, t, j, 1] = (s * x + c * y) - last[b, j, 1]
                disp[b, t, j, 2] = (positions[b, t, j, 2] - oz) - last[b, j, 2]


@numba.njit(cache=True, nogil=True)
def decode(  # pragma: no cover - compiled; MotionMLPPredictor._network and forecast_batch's numpy
    last, gain, velocity, corr, unit, spread, cos_yaw, sin_yaw, torso, world_last, fade, scale, mean, raw_mean,
    sigma, raw_sigma,
):
    """The network's outputs into the world: the body-frame mean ``last + gain[h] velocity +
    unit corr`` (``corr`` ``(B, H, 9, 3)`` in ``unit`` m) rotated by the yaw about the last
    frame's torso ``(B, 3)`` into ``raw_mean``, and with the offset to the last observed pose
    ``world_last`` ``(B, 9, 3)`` faded by ``fade`` ``(H,)`` into ``mean``; the per-axis sigma
    ``unit spread`` (``spread`` = exp of the log sigma) rotated as a variance into ``raw_sigma``
    and times ``scale`` ``(H, 9)`` into ``sigma``. All ``(B, H, 9, 3)``."""
    for b in range(corr.shape[0]):
        c, s = cos_yaw[b], sin_yaw[b]
        cc, ss = c * c, s * s
        for h in range(corr.shape[1]):
            for j in range(corr.shape[2]):
                bx = (last[b, j, 0] + gain[h] * velocity[b, j, 0]) + unit * corr[b, h, j, 0]
                by = (last[b, j, 1] + gain[h] * velocity[b, j, 1]) + unit * corr[b, h, j, 1]
                bz = (last[b, j, 2] + gain[h] * velocity[b, j, 2]) + unit * corr[b, h, j, 2]
                raw_mean[b, h, j, 0] = (c * bx - s * by) + torso[b, 0]
                raw_mean[b, h, j, 1] = (s * bx + c * by) + torso[b, 1]
                raw_mean[b, h, j, 2] = bz + torso[b, 2]
                ux, uy, uz = unit * spread[b, h, j, 0], unit * spread[b, h, j, 1], unit * spread[b, h, j, 2]
                vx, vy = ux * ux, uy * uy
                raw_sigma[b, h, j, 0] = math.sqrt(cc * vx + ss * vy)
                raw_sigma[b, h, j, 1] = math.sqrt(ss * vx + cc * vy)
                raw_sigma[b, h, j, 2] = math.sqrt(uz * uz)
                for k in range(3):
                    mean[b, h, j, k] = raw_mean[b, h, j, k] - fade[h] * (raw_mean[b, 0, j, k] - world_last[b, j, k])
                    sigma[b, h, j, k] = raw_sigma[b, h, j, k] * scale[h, j]
