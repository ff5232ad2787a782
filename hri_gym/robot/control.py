"""Robot-model work on the simulated Panda: inverse kinematics and the damped least-squares
resolution of a Cartesian velocity command (both on a MuJoCo model and data)."""

from __future__ import annotations

import mujoco
import numpy as np

from hri_gym.constants import N_ARM
from hri_gym.robot.model import RobotLimits

__all__ = ["CartesianResolver", "solve_ik"]


class CartesianResolver:
    """Joint velocities for an end-effector velocity: damped least squares of ``[v; w]``, ``w``
    servoing the gripper to an attitude goal (the env calls :meth:`resolve` at every tick).

    MuJoCo's own small dense routines, not a compiled kernel: a Cholesky solve of ours
    differs from ``mju_cholFactor`` in the last bit, and that bit, fed back through the
    physics and the filter, moved a relax-heavy benchmark episode by centimetres.

    Args:
        nv: the model's number of degrees of freedom (the arm's come first).
        damping: damping (m) of the least squares.
    """

    def __init__(self, nv: int, damping: float) -> None:
        self._jacp = np.zeros((3, nv))
        self._jacr = np.zeros((3, nv))
        self._jac6 = np.zeros((6, N_ARM))
        self._twist = np.zeros(6)
        self._sol = np.zeros(6)
        self._rot_err = np.zeros((3, 3))
        self._jjt = np.zeros((6, 6))
        self._damping_eye = damping**2 * np.eye(6)

    @property
    def scratch(self) -> tuple[np.ndarray, ...]:
        """The work arrays, in :func:`hri_gym.envs.kernels.run_ticks`'s order: ``jacp``,
        ``jacr`` ``(3, nv)``, the arm's ``(6, 7)`` Jacobian, the ``(3, 3)`` attitude error,
        the ``(6,)`` twist, ``(6, 6)`` ``J J^T``, its damping, the ``(6,)`` solve."""
        return (self._jacp, self._jacr, self._jac6, self._rot_err, self._twist, self._jjt, self._damping_eye, self._sol)

    def resolve(
        self, m: mujoco.MjModel, d: mujoco.MjData, site: int, site_xmat: np.ndarray,
        v: np.ndarray, attitude_goal: np.ndarray, orientation_gain: float,
    ) -> np.ndarray:
        """``(7,)`` joint velocity (rad/s) for the end-effector velocity ``v`` (m/s) at ``site``,
        servoing to the attitude ``attitude_goal`` (``(3, 3)``) with ``orientation_gain`` (1/s);
        ``site_xmat`` is the site's live ``d.site_xmat`` row."""
        # MuJoCo's small dense-matrix routines: numpy's per-call cost is larger at this size.
        mujoco.mj_jacSite(m, d, self._jacp, self._jacr, site)
        jac = self._jac6
        jac[:3] = self._jacp[:, :N_ARM]
        jac[3:] = self._jacr[:, :N_ARM]
        e = self._rot_err
        mujoco.mju_mulMatMatT(e, site_xmat.reshape(3, 3), attitude_goal)
        # Small-angle axis of the rotation that takes the current attitude back to the held one.
        k = -0.5 * orientation_gain
        twist = self._twist
        twist[:3] = v
        twist[3] = k * (e[2, 1] - e[1, 2])
        twist[4] = k * (e[0, 2] - e[2, 0])
        twist[5] = k * (e[1, 0] - e[0, 1])
        a = self._jjt
        mujoco.mju_mulMatMatT(a, jac, jac)
        a += self._damping_eye
        mujoco.mju_cholFactor(a, 0.0)
        mujoco.mju_cholSolve(self._sol, a, twist)
        qd = np.empty(N_ARM)
        mujoco.mju_mulMatTVec(qd, jac, self._sol)
        return qd


def solve_ik(
    m: mujoco.MjModel, d: mujoco.MjData, site: int, qpos_idx: np.ndarray, qvel_idx: np.ndarray,
    limits: RobotLimits, q_start: np.ndarray, goal: np.ndarray, rotation: np.ndarray | None,
    iters: int,
) -> np.ndarray:
    """Joint positions placing ``site`` at ``goal`` (m) with attitude ``rotation`` (``(3, 3)``
    world-frame matrix; None: the attitude at ``q_start``), by damped least squares on the
    scratch data ``d`` (its arm joints are overwritten).

    Raises:
        ValueError: if the pose is out of reach (residual above 1 mm or 0.01 rad).
    """
    d.qpos[:] = 0.0
    d.qpos[qpos_idx] = q_start
    mujoco.mj_kinematics(m, d)
    rot_goal = d.site_xmat[site].reshape(3, 3).copy() if rotation is None else rotation
    jacp, jacr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    lim = limits
    for _ in range(iters):
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        err_p = goal - d.site_xpos[site]
        rot = d.site_xmat[site].reshape(3, 3) @ rot_goal.T
        err_r = -0.5 * np.array([rot[2, 1] - rot[1, 2], rot[0, 2] - rot[2, 0], rot[1, 0] - rot[0, 1]])
        if np.trace(rot) < 1.0:  # far from the goal attitude: the small-angle error stalls
            err_r = err_r / max(float(np.linalg.norm(err_r)), 1e-9)
        if np.linalg.norm(err_p) < 1e-5 and np.linalg.norm(err_r) < 1e-4:
            break
        mujoco.mj_jacSite(m, d, jacp, jacr, site)
        jac = np.vstack((jacp[:, qvel_idx], jacr[:, qvel_idx]))
        err = np.concatenate((err_p, err_r))
        inv = jac.T @ np.linalg.inv(jac @ jac.T + 1e-4 * np.eye(6))
        # The redundant degree of freedom drifts towards mid-range, away from the limits.
        centre = 0.02 * (0.5 * (lim.q_min + lim.q_max) - d.qpos[qpos_idx])
        dq = inv @ err + (np.eye(N_ARM) - inv @ jac) @ centre
        dq *= min(1.0, 0.2 / max(np.abs(dq).max(), 1e-12))
        q = np.clip(d.qpos[qpos_idx] + dq, lim.q_min + 1e-3, lim.q_max - 1e-3)
        d.qpos[qpos_idx] = q
    mujoco.mj_kinematics(m, d)
    residual = float(np.linalg.norm(goal - d.site_xpos[site]))
    rot = d.site_xmat[site].reshape(3, 3) @ rot_goal.T
    angle = float(np.arccos(np.clip(0.5 * (np.trace(rot) - 1.0), -1.0, 1.0)))
    if residual > 1e-3 or angle > 1e-2:
        raise ValueError(
            f"target {goal.tolist()} is out of the Panda's reach with the gripper's attitude "
            f"(IK residual {residual:.3f} m, {np.degrees(angle):.1f} deg); choose a point "
            "about 0.3-0.8 m from the base"
        )
    return d.qpos[qpos_idx].copy()
