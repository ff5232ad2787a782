"""The VFI safety filter: per control tick, the closest safe joint velocity to a nominal one."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from hri_gym.geometry import SkeletonObstacle
from hri_gym.humans.prediction import PoseHistory, Predictor
from hri_gym.humans.skeleton import REGIONS, HumanPose
from hri_gym.metrics import check_d_safe, check_entities
from hri_gym.robot.model import RobotModel
from hri_gym.safety.constraints import (
    FloorConstraint,
    HumanDistanceConstraint,
    JointAccelerationLimit,
    JointBounds,
    JointRangeLimit,
    JointVelocityLimit,
)
from hri_gym.safety.frames import (  # noqa: F401  (reasons re-exported for callers)
    CAMERA_COVERED,
    HUMAN_IMPLAUSIBLE,
    HUMAN_JOINTS_MISSING,
    HUMAN_STALE,
    NO_HUMAN_DATA,
    FrameGate,
)
from hri_gym.safety.qp import FilterProblem, QPSolution, QPSolver, stop_command

if TYPE_CHECKING:
    from hri_gym.envs.base import ControlTick

N_ARM = 7
#: How far past a range limit (rad) a joint may be before the filter stops the robot.
RANGE_TOLERANCE = 1e-3

# Why the filter stopped the robot (``TickReport.reason``); those about the camera frames come
# from hri_gym.safety.frames.
PREDICTOR_FAILED = "predictor_failed"
PREDICTION_STALE = "prediction_stale"
ROBOT_STATE_NOT_FINITE = "robot_state_not_finite"
ROBOT_OUT_OF_LIMITS = "robot_out_of_limits"
NOMINAL_NOT_FINITE = "nominal_not_finite"
LIMITS_INFEASIBLE = "limits_infeasible"
QP_INFEASIBLE = "qp_infeasible"
SOLVER_TIMEOUT = "solver_timeout"
FILTER_ERROR = "filter_error"


@dataclass(frozen=True)
class FilterConfig:
    """Settings of the safety filter (thesis chapter 5; defaults follow the thesis).

    Attributes:
        d_safe: safe distance per region (m); 0 turns a region off, as in the thesis's tests.
        k_sigma: ``K_sigma`` of eq. 5.31: predicted points get ``d_safe + K_sigma * sigma``.
        eta_d: VFI gain (1/s).
        jacobians: 3 (one row per region, thesis's default) or 1 (the most critical region).
        entities: robot points kept away (``"ee"``, ``"joint7"``, ``"joint6"``, ``"joint5"``,
            ``"hand"``).
        use_zeta: add the person's velocity to the rows (the thesis's future work); False
            reproduces the thesis's static-obstacle assumption.
        damping: ``lambda`` of eq. 5.12/5.13.
        objective: ``"nominal"``: stay closest to the policy's joint velocity in the metric
            ``J_t^T J_t + lambda I`` (the nominal passes unchanged when it is safe);
            ``"thesis"``: ``||J_t qd - v||^2 + lambda ||qd||^2`` on the Cartesian nominal.
        joint_range_gain: ``eta_JRL`` (1/s).
        floor_height: entities stay above this height (m; the robot's table top is z = 0).
        floor_gain: gain of the floor VFI (1/s).
        max_frame_age: camera frames older than this (s) stop the robot.
        max_jump: a mean joint displacement between consecutive frames above this (m) is an
            implausible detection (thesis 3.5) and stops the robot.
        max_rejected_frames: after this many implausible frames in a row the next one is taken
            as a new track (the prediction restarts).
        solve_timeout: a solve slower than this (s) counts as failed; None: no wall-clock
            limit (keeps simulations deterministic; the iteration limit still applies).
    """

    d_safe: Mapping[str, float] = field(default_factory=lambda: {"arms": 0.4, "torso": 0.5, "head": 0.6})
    k_sigma: float = 0.0
    eta_d: float = 1.0
    jacobians: int = 3
    entities: tuple[str, ...] = ("ee",)
    use_zeta: bool = False
    damping: float = 1e-3
    objective: str = "nominal"
    joint_range_gain: float = 1.0
    floor_height: float = 0.02
    floor_gain: float = 1.0
    max_frame_age: float = 0.2
    max_jump: float = 0.15
    max_rejected_frames: int = 3
    solve_timeout: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "d_safe", check_d_safe(self.d_safe, self.d_safe))
        object.__setattr__(self, "entities", check_entities(self.entities))
        if self.jacobians not in (1, 3):
            raise ValueError(f"jacobians must be 1 or 3; got {self.jacobians!r}")
        if self.objective not in ("nominal", "thesis"):
            raise ValueError(f"objective must be 'nominal' or 'thesis'; got {self.objective!r}")
        for name in ("k_sigma", "damping"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be finite and >= 0; got {value!r}")
        for name in ("eta_d", "joint_range_gain", "floor_gain", "max_frame_age", "max_jump"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be finite and > 0; got {value!r}")
        if not any(v > 0 for v in self.d_safe.values()):
            raise ValueError("every safe distance is 0: the filter would guard nothing")


class TickReport:
    """What the filter did at the last control tick (one object, refreshed every tick).

    Attributes:
        stopped: True when the stop command was sent instead of the QP's solution.
        reason: why it stopped ("" when it did not); one of the module's reason constants,
            possibly followed by ``": detail"``.
        n_rows: VFI rows in the QP; active_rows: those holding with equality; limited_rows:
            rows whose demand was cut to what the joint bounds allow in one tick.
        margin: ``(3,)`` most critical ``distance - d_safe`` per region over the entities (m);
            NaN for a region that is off or was not evaluated.
        solve_time: seconds spent in the QP solver (0 when not solved).
        status: the solver's status name ("" when not solved).
    """

    __slots__ = ("active_rows", "limited_rows", "margin", "n_rows", "reason", "solve_time", "status", "stopped")

    def __init__(self) -> None:
        self.stopped = False
        self.reason = ""
        self.n_rows = 0
        self.active_rows = 0
        self.limited_rows = 0
        self.margin = np.full(len(REGIONS), np.nan)
        self.solve_time = 0.0
        self.status = ""


class VFIFilter:
    """The filter itself, independent of any environment.

    Call it at every control tick with a :class:`~hri_gym.envs.base.ControlTick`; it returns
    the joint velocity to command (rad/s), always within the velocity, acceleration and range
    limits, and leaves what it did in :attr:`report`.

    Args:
        robot: kinematics of the robot (Pinocchio, from the same MJCF as the simulation).
        config: the settings.
        predictor: forecasts the person from the camera stream (any object with the
            :class:`~hri_gym.humans.prediction.Predictor` interface); None uses the current pose only.
        dt: control period (s).
    """

    def __init__(
        self, robot: RobotModel, config: FilterConfig | None = None,
        predictor: Predictor | None = None, dt: float = 0.001,
    ) -> None:
        self.robot = robot
        self.config = config or FilterConfig()
        self.predictor = predictor
        self.dt = float(dt)
        cfg = self.config
        lim = robot.limits
        self.velocity_limit = JointVelocityLimit(lim)
        self.range_limit = JointRangeLimit(lim, cfg.joint_range_gain)
        self.acceleration_limit = JointAccelerationLimit(lim, dt)
        self._region_ds = np.array([cfg.d_safe[r] for r in REGIONS])
        self.human_constraint = HumanDistanceConstraint(
            eta_d=cfg.eta_d, regions=self._region_ds > 0, one_jacobian=cfg.jacobians == 1,
            use_zeta=cfg.use_zeta,
        )
        self.floor_constraint = FloorConstraint(cfg.floor_height, cfg.floor_gain)
        self.solver = QPSolver()
        self.gate = FrameGate(cfg.max_jump, cfg.max_rejected_frames)
        self.history = PoseHistory(predictor.history_length) if predictor is not None else None
        self._eye = np.eye(N_ARM)
        n_e = len(cfg.entities)
        self._positions = np.zeros((n_e, 3))
        self._jacobians = np.zeros((n_e, 3, N_ARM))
        active = [REGIONS[r] for r in np.flatnonzero(self._region_ds > 0)]
        self._floor_names = tuple(f"floor:{e}" for e in cfg.entities)
        self._region_names = [[f"human:{e}:{r}" for r in REGIONS] for e in cfg.entities]
        self._fixed_names = tuple(f"human:{e}:{r}" for e in cfg.entities for r in active) + self._floor_names
        self.reset()

    def reset(self) -> None:
        """Forget the person (a new episode)."""
        self.report = TickReport()
        self._last_tick_time = -math.inf
        self.obstacle: SkeletonObstacle | None = None
        self.gate.reset()
        self._accepted: HumanPose | None = None
        self._accepted_time = -math.inf
        self._human_problem = NO_HUMAN_DATA
        self._prediction_made_at = -math.inf
        self._prediction_horizon = math.inf
        if self.history is not None:
            self.history.reset()

    # -- the person -------------------------------------------------------------------------

    def _see(self, frame: HumanPose | None) -> None:
        """Take in a camera frame once (frames repeat between captures)."""
        verdict = self.gate.check(frame)
        if verdict is None:
            return
        if verdict:
            self._human_problem = verdict
            return
        assert frame is not None
        if self.gate.new_track:  # no velocity, no history across the jump
            self._accepted = None
            if self.history is not None:
                self.history.reset()
        self.gate.accept(frame)
        self._accept(frame)

    def _accept(self, frame: HumanPose) -> None:
        cfg = self.config
        current = frame.positions
        velocity = None
        if cfg.use_zeta and self._accepted is not None and frame.time > self._accepted_time:
            velocity = (current - self._accepted.positions) / (frame.time - self._accepted_time)
        self._accepted, self._accepted_time = frame, frame.time
        poses = current[None]
        extra = None
        velocities = None if velocity is None else velocity[None]
        if self.predictor is not None and self.history is not None:
            self.history.push(frame)
            try:
                prediction = self.predictor.predict(self.history.array, self.history.mask, made_at=frame.time)
                mean, sigma = prediction.mean, prediction.point_sigma
                if not (np.isfinite(mean).all() and np.isfinite(sigma).all()):
                    raise ValueError("the prediction is not finite")
            except Exception as err:  # any failure of the predictor must stop, not crash
                self._human_problem = f"{PREDICTOR_FAILED}: {err}"
                self.obstacle = None
                return
            poses = np.concatenate((poses, mean))
            extra = np.concatenate((np.zeros((1, current.shape[0])), cfg.k_sigma * sigma))
            self._prediction_made_at = prediction.made_at
            self._prediction_horizon = prediction.horizon_s
            if velocities is not None:
                future = np.diff(poses, axis=0) * prediction.rate_hz
                velocities = np.concatenate((velocities, future))
        self.obstacle = SkeletonObstacle(
            poses, d_safe_region=self._region_ds, d_safe_joint=extra, velocities=velocities
        )
        self._human_problem = ""

    def _human_reason(self, time: float) -> str:
        if self._human_problem:
            return self._human_problem
        if time - self._accepted_time > self.config.max_frame_age:
            return f"{HUMAN_STALE}: last frame {time - self._accepted_time:.3f} s old"
        if time - self._prediction_made_at > self._prediction_horizon:
            return PREDICTION_STALE
        return ""

    # -- the problem ------------------------------------------------------------------------

    def bounds(self, q: np.ndarray, qd_previous: np.ndarray) -> tuple[JointBounds, JointBounds]:
        """``(physical, full)`` joint bounds: velocity and acceleration limits, and those with
        the range limits too. Where a range bound cannot be reached within the acceleration
        limit (a joint past its range, or moving too fast towards it), that joint's bounds
        collapse onto the physical bound nearest to the range bound: it goes towards it as
        fast as it may, never further away."""
        physical = self.velocity_limit.compute_bounds().intersect(
            self.acceleration_limit.compute_bounds(qd_previous)
        )
        rng = self.range_limit.compute_bounds(q)
        # The range interval clipped into the physical box: their intersection where they
        # overlap, else the physical bound on the range's side.
        full = JointBounds(
            np.minimum(np.maximum(rng.lower, physical.lower), physical.upper),
            np.minimum(np.maximum(rng.upper, physical.lower), physical.upper),
        )
        return physical, full

    def build_problem(
        self, q: np.ndarray, qd_nominal: np.ndarray, v_nominal: np.ndarray | None,
        full: JointBounds, obstacle: SkeletonObstacle,
    ) -> FilterProblem:
        """The QP of one tick (thesis eq. 5.13), for inspection or solving."""
        robot = self.robot
        robot.forward(q)
        entities = self.config.entities
        positions, jacobians = self._positions, self._jacobians
        for i, name in enumerate(entities):
            positions[i] = robot.frame_position(name)
            jacobians[i] = robot.frame_jacobian(name)
        critical = obstacle.query(positions)
        self._critical = critical
        g_h, h_h, region = self.human_constraint.compute_rows(critical, jacobians)
        g_f, h_f = self.floor_constraint.compute_rows(positions, jacobians)
        j_t = jacobians[0] if entities[0] == "ee" else robot.frame_jacobian("ee")
        lam = self.config.damping
        if self.config.objective == "thesis" and v_nominal is not None:
            w = j_t.T @ j_t + lam * self._eye
            c = -2.0 * (j_t.T @ v_nominal)
        else:
            w = (j_t.T @ j_t + lam * self._eye) if v_nominal is not None else self._eye
            c = -2.0 * (w @ qd_nominal)
        g = np.concatenate((g_h, g_f))
        h = np.concatenate((h_h, h_f))
        # A row asking for more than the joint bounds allow in this tick (a violated zone, with
        # the acceleration limit) asks for the most they allow instead: the robot then moves
        # out as fast as its limits permit, rather than the problem being infeasible.
        reachable = np.minimum(g * full.lower, g * full.upper).sum(axis=1)
        limited = h < reachable
        if limited.any():
            h = np.where(limited, reachable + 1e-9, h)
        self.report.limited_rows = int(limited.sum())
        names = self._row_names(region)
        return FilterProblem(P=2.0 * w, c=c, G=g, h=h, lower=full.lower, upper=full.upper, row_names=names)

    def _row_names(self, region: np.ndarray) -> tuple[str, ...]:
        if self.human_constraint.one_jacobian:
            # Each entity's single row follows its most critical region, which compute_rows
            # picked: name it from that choice.
            human = tuple(self._region_names[e][r] for e, r in enumerate(region.tolist()))
            return human + self._floor_names
        return self._fixed_names

    # -- the tick ---------------------------------------------------------------------------

    def __call__(self, tick: ControlTick) -> np.ndarray:
        if tick.time < self._last_tick_time:  # the clock went back: a new episode
            self.reset()
        self._last_tick_time = tick.time
        report = self.report
        report.n_rows = report.active_rows = report.limited_rows = 0
        report.solve_time = 0.0
        report.status = ""
        report.margin[:] = np.nan
        prev = np.asarray(tick.qd_previous, dtype=float)
        if not np.isfinite(prev).all():
            prev = np.zeros(N_ARM)
        try:
            return self._filter(tick, prev)
        except Exception as err:  # the control loop must never raise: stop instead
            physical, _ = self.bounds(np.zeros(N_ARM), prev)
            return self._stop(physical, f"{FILTER_ERROR}: {type(err).__name__}: {err}")

    def _filter(self, tick: ControlTick, prev: np.ndarray) -> np.ndarray:
        q = np.asarray(tick.q, dtype=float)
        if not np.isfinite(q).all():
            physical, _ = self.bounds(np.zeros(N_ARM), prev)
            return self._stop(physical, ROBOT_STATE_NOT_FINITE)
        physical, full = self.bounds(q, prev)
        lim = self.robot.limits
        # A joint resting on its limit may sit a hair past it (the simulator's limits are soft):
        # the range bounds pull it back; only a clear excursion stops the robot.
        if (q < lim.q_min - RANGE_TOLERANCE).any() or (q > lim.q_max + RANGE_TOLERANCE).any():
            return self._stop(full, ROBOT_OUT_OF_LIMITS)
        self._see(tick.human)
        reason = self._human_reason(tick.time)
        if reason or self.obstacle is None:
            return self._stop(full, reason or NO_HUMAN_DATA)
        nominal = np.asarray(tick.qd_nominal, dtype=float)
        v_nominal = None if tick.v_nominal is None else np.asarray(tick.v_nominal, dtype=float)
        if not np.isfinite(nominal).all() or (v_nominal is not None and not np.isfinite(v_nominal).all()):
            return self._stop(full, NOMINAL_NOT_FINITE)
        active = self.human_constraint.regions
        if self.obstacle.missing[active].any():
            return self._stop(full, HUMAN_JOINTS_MISSING)
        problem = self.build_problem(q, nominal, v_nominal, full, self.obstacle)
        critical = self._critical
        self.report.margin[:] = np.where(active, critical.margin.min(axis=0), np.nan)
        self.report.n_rows = problem.G.shape[0]
        if (self.config.objective == "nominal" or v_nominal is None) and problem.violation(nominal) <= 1e-12:
            # A safe nominal is the optimum itself: pass it unchanged (an interior-point solve
            # would return it only to about the square root of its tolerance on a row that
            # holds with equality, e.g. moving along a zone's boundary).
            self.report.active_rows = int(problem.active(nominal).sum())
            self.report.stopped = False
            self.report.reason = ""
            return np.minimum(np.maximum(nominal, full.lower), full.upper)
        solution = self.solver.solve(problem)
        self.report.solve_time = solution.solve_time
        self.report.status = solution.status
        self.report.n_rows = problem.G.shape[0]
        timeout = self.config.solve_timeout
        if not solution.found:
            return self._stop(full, _failure_reason(solution))
        if timeout is not None and solution.solve_time > timeout:
            return self._stop(full, f"{SOLVER_TIMEOUT}: {solution.solve_time * 1e3:.2f} ms")
        self.report.active_rows = int(problem.active(solution.x).sum())
        self.report.stopped = False
        self.report.reason = ""
        # The solver's tolerance may leave the box by ~1e-9: the command itself never does.
        return np.minimum(np.maximum(solution.x, full.lower), full.upper)

    def _stop(self, bounds: JointBounds, reason: str) -> np.ndarray:
        self.report.stopped = True
        self.report.reason = reason
        return stop_command(bounds.lower, bounds.upper)

    def summary(self) -> dict[str, Any]:
        """The last tick's report as plain values."""
        r = self.report
        return {
            "status": "stopped" if r.stopped else "ok",
            "reason": r.reason,
            "n_rows": r.n_rows,
            "active_rows": r.active_rows,
            "limited_rows": r.limited_rows,
            "margin": {reg: float(r.margin[i]) for i, reg in enumerate(REGIONS)},
            "solve_time": r.solve_time,
        }


def _failure_reason(solution: QPSolution) -> str:
    if "INFEASIBLE" in solution.status:
        return QP_INFEASIBLE
    if "MAX_ITER" in solution.status:
        return f"{SOLVER_TIMEOUT}: iteration limit"
    return f"solver_failed: {solution.status} (violation {solution.violation:.2e})"
