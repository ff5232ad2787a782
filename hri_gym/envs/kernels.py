"""Compiled per-control-tick kernels of the env, each next to the plain reference it must match.

The env runs these at every control tick (1 kHz by default), where numpy's and MuJoCo's
per-call costs on 3- to 7-element arrays add up to several times the physics step. Each
kernel does what its reference does, in one compiled call, with the same rounding:
``tests/test_env_kernels.py`` holds them to the bit (their numbers feed the physics).
"""

from __future__ import annotations

import numba
import numpy as np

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
