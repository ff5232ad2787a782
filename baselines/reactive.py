"""Shared parts of the classic reactive baselines: the camera-frame gate and the tick loop."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
import numpy.typing as npt

from hri_gym.geometry import CriticalPoints, SkeletonObstacle
from hri_gym.humans.skeleton import REGIONS, HumanPose
from hri_gym.metrics import check_d_safe, check_entities
from hri_gym.robot.model import RobotModel
from hri_gym.safety.constraints import JointAccelerationLimit, JointBounds, JointVelocityLimit
from hri_gym.safety.filter import (
    FILTER_ERROR,
    NOMINAL_NOT_FINITE,
    ROBOT_STATE_NOT_FINITE,
    TickReport,
)
from hri_gym.safety.frames import HUMAN_JOINTS_MISSING, HUMAN_STALE, NO_HUMAN_DATA, FrameGate
from hri_gym.safety.qp import stop_command
from hri_gym.safety.wrapper import ActionFilterWrapper

N_ARM = 7


class HumanGate:
    """The person as the baselines see them: camera frames checked by
    :class:`~hri_gym.safety.frames.FrameGate` (as the VFI filter checks them), the last
    trusted one kept as a :class:`~hri_gym.geometry.SkeletonObstacle` of the current pose, and
    a reason to stop (:meth:`reason`) while the frames cannot be trusted or have gone stale
    (older than ``max_frame_age`` s).
    """

    def __init__(
        self, d_safe_region: npt.ArrayLike, max_frame_age: float = 0.2, max_jump: float = 0.15,
        max_rejected_frames: int = 3,
    ) -> None:
        self.d_safe_region = np.asarray(d_safe_region, dtype=float)
        self.max_frame_age = float(max_frame_age)
        self.frames = FrameGate(max_jump, max_rejected_frames)
        self.reset()

    def reset(self) -> None:
        self.obstacle: SkeletonObstacle | None = None
        self.frames.reset()
        self._problem = NO_HUMAN_DATA

    def see(self, frame: HumanPose | None) -> None:
        """Take in a camera frame once (frames repeat between captures)."""
        verdict = self.frames.check(frame)
        if verdict is None:
            return
        if verdict:
            self._problem = verdict
            return
        assert frame is not None
        self.frames.accept(frame)
        self.obstacle = SkeletonObstacle(frame.positions, d_safe_region=self.d_safe_region)
        self._problem = ""

    def reason(self, time: float) -> str:
        """Why the person cannot be trusted at ``time`` ("" when they can)."""
        if self._problem:
            return self._problem
        age = time - self.frames.accepted_time
        if age > self.max_frame_age:
            return f"{HUMAN_STALE}: last frame {age:.3f} s old"
        return ""


class ReactiveController:
    """Base of the per-tick baselines: checks the robot state, the person and the nominal
    command, finds the person's closest places to the robot points, and calls
    :meth:`command`. It never raises: whatever it cannot decide stops the robot (each joint
    decelerates as fast as its acceleration limit allows), with the reason in :attr:`report`.

    Args:
        robot: kinematics of the robot.
        d_safe: safe distance per region (m); a region at 0 is ignored.
        entities: robot points watched (as :class:`~hri_gym.safety.FilterConfig`).
        dt: control period (s).
    """

    def __init__(
        self, robot: RobotModel, d_safe: dict[str, float], entities: tuple[str, ...] = ("ee",),
        dt: float = 0.001,
    ) -> None:
        self.robot = robot
        self.d_safe = check_d_safe(d_safe, d_safe)
        self.entities = check_entities(entities)
        self.dt = float(dt)
        self.region_ds = np.array([self.d_safe[r] for r in REGIONS])
        self.active = self.region_ds > 0
        if not self.active.any():
            raise ValueError("every safe distance is 0: the baseline would guard nothing")
        self.velocity_limit = JointVelocityLimit(robot.limits)
        self.acceleration_limit = JointAccelerationLimit(robot.limits, dt)
        self.gate = HumanGate(self.region_ds)
        n_e = len(self.entities)
        self.positions = np.zeros((n_e, 3))
        self.jacobians = np.zeros((n_e, 3, N_ARM))
        self.reset()

    def reset(self) -> None:
        self.report = TickReport()
        self.gate.reset()
        self._last_tick_time = -math.inf

    def physical_bounds(self, qd_previous: np.ndarray) -> JointBounds:
        return self.velocity_limit.compute_bounds().intersect(
            self.acceleration_limit.compute_bounds(qd_previous)
        )

    def stop(self, bounds: JointBounds, reason: str) -> np.ndarray:
        self.report.stopped = True
        self.report.reason = reason
        return stop_command(bounds.lower, bounds.upper)

    def __call__(self, tick: Any) -> np.ndarray:
        if tick.time < self._last_tick_time:  # the clock went back: a new episode
            self.reset()
        self._last_tick_time = tick.time
        report = self.report
        report.stopped, report.reason = False, ""
        report.margin[:] = np.nan
        prev = np.asarray(tick.qd_previous, dtype=float)
        if not np.isfinite(prev).all():
            prev = np.zeros(N_ARM)
        bounds = self.physical_bounds(prev)
        try:
            q = np.asarray(tick.q, dtype=float)
            if not np.isfinite(q).all():
                return self.stop(bounds, ROBOT_STATE_NOT_FINITE)
            nominal = np.asarray(tick.qd_nominal, dtype=float)
            if not np.isfinite(nominal).all():
                return self.stop(bounds, NOMINAL_NOT_FINITE)
            self.gate.see(tick.human)
            reason = self.gate.reason(tick.time)
            obstacle = self.gate.obstacle
            if reason or obstacle is None:
                return self.stop(bounds, reason or NO_HUMAN_DATA)
            if obstacle.missing[self.active].any():
                return self.stop(bounds, HUMAN_JOINTS_MISSING)
            self.robot.forward(q)
            for i, name in enumerate(self.entities):
                self.positions[i] = self.robot.frame_position(name)
                self.jacobians[i] = self.robot.frame_jacobian(name)
            critical = obstacle.query(self.positions)
            report.margin[:] = np.where(self.active, critical.margin.min(axis=0), np.nan)
            qd = self.command(tick.time, q, nominal, critical, bounds)
            if report.stopped:
                return qd
            return np.minimum(np.maximum(qd, bounds.lower), bounds.upper)
        except Exception as err:  # the control loop must never raise: stop instead
            return self.stop(bounds, f"{FILTER_ERROR}: {type(err).__name__}: {err}")

    def command(
        self, time: float, q: np.ndarray, nominal: np.ndarray, critical: CriticalPoints,
        bounds: JointBounds,
    ) -> np.ndarray:
        """The joint velocity (rad/s) for this tick; :meth:`stop` to stop."""
        raise NotImplementedError

    def summary(self) -> dict[str, Any]:
        r = self.report
        return {
            "status": "stopped" if r.stopped else "ok",
            "reason": r.reason,
            "margin": {reg: float(r.margin[i]) for i, reg in enumerate(REGIONS)},
            "solve_time": r.solve_time,
        }


def dls_inverse(jacobian: np.ndarray, velocity: np.ndarray, damping: float = 0.05) -> np.ndarray:
    """Joint velocity ``J^T (J J^T + damping^2 I)^-1 v`` for a ``(3, 7)`` Jacobian (rad/s)."""
    a = jacobian @ jacobian.T + damping**2 * np.eye(3)
    return jacobian.T @ np.linalg.solve(a, velocity)


class ReactiveFilter(ActionFilterWrapper):
    """Base of the baselines' wrappers: builds ``controller_class`` with a ``config_class``
    made from the keyword options, for the env's robot, safe distances and control period.

    Args:
        env: the environment (any wrapper of an hri-gym env).
        d_safe: safe distance per region (m); default the env's own.
        entities: robot points watched (default the end-effector).
        **options: fields of ``config_class``.
    """

    controller_class: ClassVar[Callable[..., ReactiveController]]
    config_class: ClassVar[type]

    def __init__(
        self, env: gym.Env, d_safe: Mapping[str, float] | None = None,
        entities: tuple[str, ...] = ("ee",), **options: Any,
    ) -> None:
        base: Any = env.unwrapped
        if not hasattr(base, "robot"):
            raise ValueError(f"{type(self).__name__} wraps hri_gym environments; got {type(base).__name__}")
        self.config = self.config_class(**options)
        controller = self.controller_class(
            base.robot, {**base.d_safe, **(d_safe or {})}, tuple(entities), base.control_dt,
            config=self.config,
        )
        super().__init__(env, controller)
