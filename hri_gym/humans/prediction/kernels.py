"""Compiled kernels of the per-camera-frame forecast, each held to its numpy version by
``tests/test_prediction_kernels.py`` (to the bit: the same operations in the same order).

A safety filter forecasts the person at every camera frame, inside its control loop: in numpy
the constant-velocity forecast is some twenty small-array calls, ~180 us per frame with the
caches cold from the physics between frames; these kernels do it in three calls.
"""

from __future__ import annotations

import math

import numba
import numpy as np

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


@numba.njit(cache=True, nogil=True)
def finite_nonnegative(values, nonnegative):  # pragma: no cover - compiled; np.isfinite(v).all() (and (v >= 0).all())
    """Every entry of ``values`` (any shape) is finite, and with ``nonnegative`` also >= 0."""
    for x in values.flat:
        if not math.isfinite(x) or (nonnegative and x < 0):
            return False
    return True


def finite(values: np.ndarray, nonnegative: bool = False) -> bool:
    """:func:`finite_nonnegative` of a float array (any other dtype: numpy's check)."""
    if values.dtype != np.float64:
        ok = bool(np.isfinite(values).all())
        return ok and not (nonnegative and bool((values < 0).any()))
    return bool(finite_nonnegative(values, nonnegative))
