"""Compiled per-control-tick kernels of the env, each next to the plain reference it must match.

The env runs these at every control tick (1 kHz by default), where numpy's and MuJoCo's
per-call costs on 3- to 7-element arrays add up to several times the physics step. Each
kernel does what its reference does, in one compiled call; ``tests/test_env_kernels.py``
holds them together (to 1e-12).
"""

from __future__ import annotations

import numba
import numpy as np

N_ARM = 7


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


# -- the Cartesian resolve -------------------------------------------------------------------


def resolve_cartesian_reference(
    jacp: np.ndarray, jacr: np.ndarray, xmat: np.ndarray, goal: np.ndarray, v: np.ndarray,
    gain: float, damping: float,
) -> np.ndarray:
    """Damped least squares ``J^T (J J^T + damping^2 I)^-1 [v; w]`` of the end-effector site's
    ``(3, nv)`` Jacobians (the arm's first 7 columns), ``w`` the small-angle servo
    ``-gain/2 vee(R R_goal^T - R_goal R^T)`` back to the attitude ``goal`` (``(3, 3)``)."""
    jac = np.vstack((jacp[:, :N_ARM], jacr[:, :N_ARM]))
    e = xmat.reshape(3, 3) @ goal.T
    k = -0.5 * gain
    twist = np.concatenate((v, k * np.array([e[2, 1] - e[1, 2], e[0, 2] - e[2, 0], e[1, 0] - e[0, 1]])))
    a = jac @ jac.T + damping**2 * np.eye(6)
    return jac.T @ np.linalg.solve(a, twist)


@numba.njit(cache=True, nogil=True)
def resolve_cartesian(jacp, jacr, xmat, goal, v, gain, damping, out):  # pragma: no cover - compiled
    """:func:`resolve_cartesian_reference` into ``out`` ``(7,)`` (a Cholesky solve of the 6x6)."""
    jac = np.empty((6, N_ARM))
    for j in range(N_ARM):
        for i in range(3):
            jac[i, j] = jacp[i, j]
            jac[3 + i, j] = jacr[i, j]
    r = xmat.reshape(3, 3)
    e = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            e[i, j] = r[i, 0] * goal[j, 0] + r[i, 1] * goal[j, 1] + r[i, 2] * goal[j, 2]
    k = -0.5 * gain
    twist = np.empty(6)
    twist[0], twist[1], twist[2] = v[0], v[1], v[2]
    twist[3] = k * (e[2, 1] - e[1, 2])
    twist[4] = k * (e[0, 2] - e[2, 0])
    twist[5] = k * (e[1, 0] - e[0, 1])
    # A = J J^T + damping^2 I, factored A = L L^T.
    a = np.empty((6, 6))
    d2 = damping * damping
    for i in range(6):
        for j in range(i + 1):
            s = 0.0
            for c in range(N_ARM):
                s += jac[i, c] * jac[j, c]
            a[i, j] = s + (d2 if i == j else 0.0)
    for j in range(6):
        s = a[j, j]
        for c in range(j):
            s -= a[j, c] * a[j, c]
        a[j, j] = np.sqrt(s)
        for i in range(j + 1, 6):
            s = a[i, j]
            for c in range(j):
                s -= a[i, c] * a[j, c]
            a[i, j] = s / a[j, j]
    y = np.empty(6)
    for i in range(6):
        s = twist[i]
        for c in range(i):
            s -= a[i, c] * y[c]
        y[i] = s / a[i, i]
    for i in range(5, -1, -1):
        s = y[i]
        for c in range(i + 1, 6):
            s -= a[c, i] * y[c]
        y[i] = s / a[i, i]
    for j in range(N_ARM):
        s = 0.0
        for i in range(6):
            s += jac[i, j] * y[i]
        out[j] = s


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
