"""`GuardedController`: the one per-tick guard every safety controller runs before deciding.

At every control tick it checks, in this order, and stops the robot with the reason when a
check fails (each joint decelerates as fast as its acceleration limit allows; see
:func:`~hri_gym.safety.qp.stop_command`):

1. the clock: a tick earlier than the last one starts a new episode (:meth:`reset`);
2. the robot state: finite joint positions, within their range (``RANGE_TOLERANCE``);
3. the nominal command: finite;
4. the person (:class:`~hri_gym.safety.person.PersonTracker`): a trusted, fresh frame
   (covered camera, lost, implausible or stale joints, a failed or stale prediction stop);
   every joint of a guarded region present;
5. the kinematics of the robot entities and the person's closest places to them.

Then it hands a :class:`TickState` to the subclass's :meth:`decide`. Any exception stops the
robot with :data:`~hri_gym.safety.reasons.FILTER_ERROR`: the control loop never raises.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod

import numba
import numpy as np

from hri_gym.constants import N_ARM
from hri_gym.geometry import CriticalPoints, SkeletonObstacle
from hri_gym.geometry.kernels import region_margin
from hri_gym.humans.skeleton import REGIONS, HumanPose
from hri_gym.robot.model import RobotModel
from hri_gym.safety.constraints import (
    JointAccelerationLimit,
    JointBounds,
    JointRangeLimit,
    JointVelocityLimit,
)
from hri_gym.safety.person import PersonTracker
from hri_gym.safety.qp import stop_command
from hri_gym.safety.reasons import (
    FILTER_ERROR,
    HUMAN_JOINTS_MISSING,
    NO_HUMAN_DATA,
    NOMINAL_NOT_FINITE,
    ROBOT_OUT_OF_LIMITS,
    ROBOT_STATE_NOT_FINITE,
)
from hri_gym.safety.tick import ControlTick, TickReport
from hri_gym.validation import all_finite, check_d_safe, check_entities

#: How far past a range limit (rad) a joint may be before the robot is stopped; within it the
#: range bounds pull the joint back. The simulator's limits are soft and its velocity servos
#: track a command within a few hundredths of a rad/s while other joints accelerate hard, so a
#: joint driven to its limit overshoots it by a few milliradians (measured: joint 7 by 1.3 mrad
#: while the relaxed filter swung the elbow away, issue 11). A state further out is a fault.
RANGE_TOLERANCE = 0.02


class TickState:
    """What a controller decides on, after the guard's checks (one object, refreshed).

    Attributes:
        time: s. q, qd_previous, nominal: ``(7,)`` rad, rad/s (the previous command, the
            policy's joint velocity). v_nominal: ``(3,)`` m/s or None (joint-velocity policy).
        physical: velocity and acceleration bounds; full: those with the range limits.
        entities: the robot points' names; positions ``(E, 3)`` m; entity_jacobians ``(E, 3, 7)``
            (their translation Jacobians).
        obstacle: the person; critical: their closest places to the entities.
    """

    __slots__ = (
        "critical", "entities", "entity_jacobians", "full", "nominal", "obstacle", "physical",
        "positions", "q", "qd_previous", "time", "v_nominal",
    )

    def __init__(self, entities: tuple[str, ...]) -> None:
        self.entities = entities
        self.positions = np.zeros((len(entities), 3))
        self.entity_jacobians = np.zeros((len(entities), 3, N_ARM))
        self.time = 0.0
        self.q = np.zeros(N_ARM)
        self.qd_previous = np.zeros(N_ARM)
        self.nominal = np.zeros(N_ARM)
        self.v_nominal: np.ndarray | None = None

    # Set by the guard before ``decide``; typed here for readers and the type checker.
    physical: JointBounds
    full: JointBounds
    obstacle: SkeletonObstacle
    critical: CriticalPoints


class GuardedController(ABC):
    """Base of the per-tick safety controllers (the VFI filter and the reactive baselines).

    Args:
        robot: kinematics of the robot (Pinocchio, from the same MJCF as the simulation).
        d_safe: safe distance per region (m); a region at 0 is not guarded.
        entities: robot points kept away from the person (``"ee"``, ``"joint6"``, ...).
        dt: control period (s).
        person: the tracker of the person (the VFI filter's has the predictor); None: one
            of the current camera frame only, with the default frame checks.
        range_gain: ``eta_JRL`` of the joint range limit (1/s).
    """

    def __init__(
        self, robot: RobotModel, d_safe: dict[str, float], entities: tuple[str, ...],
        dt: float, person: PersonTracker | None = None, range_gain: float = 1.0,
    ) -> None:
        self.robot = robot
        self.d_safe = check_d_safe(d_safe, d_safe)
        self.entities = check_entities(entities)
        self.dt = float(dt)
        self.region_ds = np.array([self.d_safe[r] for r in REGIONS])
        self.active = self.region_ds > 0
        if not self.active.any():
            raise ValueError("every safe distance is 0: the controller would guard nothing")
        self.velocity_limit = JointVelocityLimit(robot.limits)
        self.acceleration_limit = JointAccelerationLimit(robot.limits, dt)
        self.range_limit = JointRangeLimit(robot.limits, range_gain)
        self._qd_max = np.array(robot.limits.qd_max, dtype=float)
        self._qdd_step = np.array(self.acceleration_limit.step, dtype=float)
        self._q_min = np.array(robot.limits.q_min, dtype=float)
        self._q_max = np.array(robot.limits.q_max, dtype=float)
        self.person = person if person is not None else PersonTracker(self.region_ds)
        self.state = TickState(self.entities)
        self.report = TickReport()
        self.reset()

    def reset(self) -> None:
        """Forget the episode."""
        self.report.clear()
        self.person.reset()
        self._last_tick_time = -math.inf
        self.frame_error: Exception | None = None

    def observe(self, frame: HumanPose | None) -> None:
        """Take in a camera frame between ticks (the next tick sees it as already taken in);
        an error in it stops the next tick, as it would have inside the tick."""
        try:
            self.person.see(frame)
        except Exception as err:  # kept for the next tick: the caller's loop must not raise
            self.frame_error = err

    @property
    def obstacle(self) -> SkeletonObstacle | None:
        """The person as last trusted (None before the first trusted frame)."""
        return self.person.obstacle

    def bounds(
        self, q: np.ndarray, qd_previous: np.ndarray, physical: JointBounds | None = None,
    ) -> tuple[JointBounds, JointBounds]:
        """``(physical, full)`` joint bounds: velocity and acceleration limits, and those with
        the range limits too. Where a range bound cannot be reached within the acceleration
        limit (a joint past its range, or moving too fast towards it), that joint's bounds
        collapse onto the physical bound nearest to the range bound: it goes towards it as
        fast as it may, never further away. ``physical``: those of ``qd_previous``, if the
        caller has them already."""
        if physical is None:
            physical = self._physical(qd_previous)
        rng = self.range_limit.compute_bounds(q)
        full = JointBounds(
            np.minimum(np.maximum(rng.lower, physical.lower), physical.upper),
            np.minimum(np.maximum(rng.upper, physical.lower), physical.upper),
        )
        return physical, full

    def _physical(self, qd_previous: np.ndarray) -> JointBounds:
        return self.velocity_limit.compute_bounds().intersect(
            self.acceleration_limit.compute_bounds(qd_previous)
        )

    def stop(self, bounds: JointBounds, reason: str) -> np.ndarray:
        """The stop command within ``bounds``, with ``reason`` in the report."""
        self.report.stopped = True
        self.report.reason = reason
        return stop_command(bounds.lower, bounds.upper)

    def __call__(self, tick: ControlTick) -> np.ndarray:
        if tick.time < self._last_tick_time:  # the clock went back: a new episode
            self.reset()
        self._last_tick_time = tick.time
        self.report.clear()
        prev = _previous(tick)
        physical: JointBounds | None = None
        try:
            self.observe(tick.human)
            if self.frame_error is not None:
                err, self.frame_error = self.frame_error, None
                raise err
            q = np.asarray(tick.q, dtype=float)
            nominal = np.asarray(tick.qd_nominal, dtype=float)
            v_nominal = None if tick.v_nominal is None else np.asarray(tick.v_nominal, dtype=float)
            if q.shape == (N_ARM,) and nominal.shape == (N_ARM,) and (v_nominal is None or v_nominal.ndim == 1):
                # Physical and full bounds and the state's checks in one compiled pass (the
                # plain version: _physical(), bounds() and _check()).
                bounds = np.empty((4, N_ARM))
                code = _guard_kernel(
                    q, prev, nominal, _EMPTY if v_nominal is None else v_nominal, self._qd_max,
                    self._qdd_step, self._q_min, self._q_max, self.range_limit.gain, RANGE_TOLERANCE, bounds,
                )
                physical = JointBounds(bounds[0], bounds[1])
                reason = self._checked(tick, q, prev, nominal, v_nominal, physical, bounds, code)
            else:
                physical = self._physical(prev)
                reason = self._check(tick, prev, physical)
            if reason:
                return self.stop(self.state.full if reason != ROBOT_STATE_NOT_FINITE else physical, reason)
            qd = self.decide(self.state)
            if self.report.stopped:
                return qd
            full = self.state.full
            # A solver's tolerance may leave the box by ~1e-9: the command itself never does.
            return np.minimum(np.maximum(qd, full.lower), full.upper)
        except Exception as err:  # the control loop must never raise: stop instead
            if physical is None:
                physical = self._physical(prev)
            return self.stop(physical, f"{FILTER_ERROR}: {type(err).__name__}: {err}")

    def state_at(self, tick: ControlTick) -> TickState:
        """The state :meth:`decide` gets at ``tick`` (to inspect a controller's problem).

        Raises:
            ValueError: with the reason, where a check would stop the robot.
        """
        self.person.see(tick.human)
        reason = self._check(tick, _previous(tick))
        if reason:
            raise ValueError(f"the guard would stop the robot at this tick: {reason}")
        return self.state

    def _checked(
        self, tick: ControlTick, q: np.ndarray, prev: np.ndarray, nominal: np.ndarray,
        v_nominal: np.ndarray | None, physical: JointBounds, bounds: np.ndarray, code: int,
    ) -> str:
        """:meth:`_check` after :func:`_guard_kernel` (``code``: the first failed state check)."""
        if code == _NOT_FINITE:
            return ROBOT_STATE_NOT_FINITE
        s = self.state
        s.time, s.q, s.qd_previous = float(tick.time), q, prev
        s.physical, s.full = physical, JointBounds(bounds[2], bounds[3])
        if code == _OUT_OF_LIMITS:
            return ROBOT_OUT_OF_LIMITS
        s.nominal, s.v_nominal = nominal, v_nominal
        if code == _NOMINAL_NOT_FINITE:
            return NOMINAL_NOT_FINITE
        return self._check_person()

    def _check(self, tick: ControlTick, prev: np.ndarray, physical: JointBounds | None = None) -> str:
        """Fill :attr:`state`; the reason to stop, or ""."""
        s = self.state
        q = np.asarray(tick.q, dtype=float)
        if q.shape != (N_ARM,) or not np.isfinite(q).all():
            return ROBOT_STATE_NOT_FINITE
        s.time, s.q, s.qd_previous = float(tick.time), q, prev
        s.physical, s.full = self.bounds(q, prev, physical)
        lim = self.robot.limits
        if (q < lim.q_min - RANGE_TOLERANCE).any() or (q > lim.q_max + RANGE_TOLERANCE).any():
            return ROBOT_OUT_OF_LIMITS
        s.nominal = np.asarray(tick.qd_nominal, dtype=float)
        s.v_nominal = None if tick.v_nominal is None else np.asarray(tick.v_nominal, dtype=float)
        if not np.isfinite(s.nominal).all() or (s.v_nominal is not None and not np.isfinite(s.v_nominal).all()):
            return NOMINAL_NOT_FINITE
        return self._check_person()

    def _check_person(self) -> str:
        """The state's last check (after the robot's and the nominal's): a trusted person with
        every guarded joint, then their closest places (:meth:`_locate`); the reason, or ""."""
        reason = self.person.reason(self.state.time)
        obstacle = self.person.obstacle
        if reason or obstacle is None:
            return reason or NO_HUMAN_DATA
        if self.guarded_region_missing(obstacle):
            return HUMAN_JOINTS_MISSING
        self._locate(obstacle)
        return ""

    def guarded_region_missing(self, obstacle: SkeletonObstacle) -> bool:
        """A region the filter guards has no primitive left in ``obstacle`` (its joints lost):
        ``obstacle.missing[self.active].any()``, in plain Python (cheaper on 3 values)."""
        return any(m and a for m, a in zip(obstacle.missing.tolist(), self.active.tolist(), strict=True))

    def _locate(self, obstacle: SkeletonObstacle) -> None:
        """The entities' kinematics at ``state.q`` and the person's closest places to them."""
        s = self.state
        s.obstacle = obstacle
        self.robot.frames_into(s.q, self.entities, s.positions, s.entity_jacobians)
        s.critical = self._query(obstacle)

    def _query(self, obstacle: SkeletonObstacle) -> CriticalPoints:
        """The person's closest places to the entities at ``state.positions``, and the
        report's margin per region (a subclass may assemble its rows in the same pass)."""
        critical = obstacle.query(self.state.positions)
        # np.where(self.active, critical.margin.min(axis=0), np.nan) in one compiled pass.
        region_margin(critical.margin, self.active, self.report.margin)
        return critical

    def prepare(
        self, q: np.ndarray, qd_previous: np.ndarray, nominal: np.ndarray,
        v_nominal: np.ndarray | None, obstacle: SkeletonObstacle,
    ) -> TickState:
        """The state for a given robot state, command and person, without the guard's checks
        (for benchmarks and tests that build the problem directly)."""
        s = self.state
        s.q, s.qd_previous = np.asarray(q, dtype=float), np.asarray(qd_previous, dtype=float)
        s.nominal = np.asarray(nominal, dtype=float)
        s.v_nominal = None if v_nominal is None else np.asarray(v_nominal, dtype=float)
        bounds = np.empty((4, N_ARM))  # bounds() in the guard's compiled pass where it runs
        # (The kernel reads N_ARM values of each and its min/max pass a NaN previous command by,
        # where bounds() keeps it; a q that is not finite stops it before the range bounds.)
        shaped = s.q.shape == s.qd_previous.shape == s.nominal.shape == (N_ARM,)
        if shaped and np.isfinite(s.qd_previous).all() and _guard_kernel(
            s.q, s.qd_previous, s.nominal, _EMPTY, self._qd_max, self._qdd_step, self._q_min, self._q_max,
            self.range_limit.gain, RANGE_TOLERANCE, bounds,
        ) != _NOT_FINITE:
            s.physical, s.full = JointBounds(bounds[0], bounds[1]), JointBounds(bounds[2], bounds[3])
        else:
            s.physical, s.full = self.bounds(s.q, s.qd_previous)
        self._locate(obstacle)
        return s

    @abstractmethod
    def decide(self, state: TickState) -> np.ndarray:
        """The joint velocity (rad/s) for this tick, from a state that passed every check;
        :meth:`stop` to stop. The guard clips it into ``state.full``."""


_EMPTY = np.zeros(0)
_NOT_FINITE, _OUT_OF_LIMITS, _NOMINAL_NOT_FINITE = 1, 2, 3


@numba.njit(cache=True, nogil=True)
def _guard_kernel(  # pragma: no cover - compiled; held to bounds() and _check() by the tests
    q, prev, nominal, v_nominal, qd_max, qdd_step, q_min, q_max, gain, tol, out
):
    """``out``: physical lower, upper, full lower, upper (``bounds()``); returns 0, or the
    first failed check of ``_check``: 1 q not finite, 2 q out of range, 3 nominal not finite."""
    n = q.shape[0]
    for j in range(n):  # velocity limit and acceleration limit around the previous command
        out[0, j] = max(-qd_max[j], prev[j] - qdd_step[j])
        out[1, j] = min(qd_max[j], prev[j] + qdd_step[j])
    for j in range(n):
        if not np.isfinite(q[j]):
            return 1
    for j in range(n):  # the range bounds, clipped into the physical ones
        lo, hi = out[0, j], out[1, j]
        out[2, j] = min(max(gain * (q_min[j] - q[j]), lo), hi)
        out[3, j] = min(max(gain * (q_max[j] - q[j]), lo), hi)
    for j in range(n):
        if q[j] < q_min[j] - tol or q[j] > q_max[j] + tol:
            return 2
    for j in range(n):
        if not np.isfinite(nominal[j]):
            return 3
    for j in range(v_nominal.shape[0]):
        if not np.isfinite(v_nominal[j]):
            return 3
    return 0


def _previous(tick: ControlTick) -> np.ndarray:
    """The previous command, or rest when it is not finite (the bounds stay usable)."""
    prev = np.asarray(tick.qd_previous, dtype=float)
    return prev if prev.shape == (N_ARM,) and all_finite(prev) else np.zeros(N_ARM)
