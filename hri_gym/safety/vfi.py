"""The VFI safety filter: per control tick, the closest safe joint velocity to a nominal one."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from hri_gym.constants import DEFAULT_BACKEND, DEFAULT_D_SAFE
from hri_gym.geometry import CriticalPoints, SkeletonObstacle
from hri_gym.humans.prediction import Predictor
from hri_gym.humans.skeleton import REGIONS
from hri_gym.robot.model import RobotModel
from hri_gym.safety.assembly import CAP_MARGIN, TickRows, default_rows
from hri_gym.safety.constraints import FloorConstraint, HumanDistanceConstraint, Rows
from hri_gym.safety.guard import GuardedController, TickState
from hri_gym.safety.person import PersonTracker
from hri_gym.safety.qp import BACKENDS, FilterProblem, QPSolution, QPSolver, _n_active
from hri_gym.safety.reasons import QP_INFEASIBLE, SOLVER_FAILED, SOLVER_TIMEOUT
from hri_gym.safety.relax import SLACK_TOLERANCE, Relaxation, RelaxedSolution
from hri_gym.validation import check_d_safe, check_entities

#: What the filter does when its hard QP has no solution (``FilterConfig.on_infeasible``).
ON_INFEASIBLE = ("relax", "stop")
_LIMIT_NAMES = ("velocity", "acceleration", "range")


@dataclass(frozen=True)
class FilterConfig:
    """Settings of the safety filter (thesis chapter 5; defaults follow the thesis except
    ``on_infeasible``).

    Attributes:
        d_safe: safe distance per region (m); 0 turns a region off, as in the thesis's tests.
        k_sigma: ``K_sigma`` of eq. 5.31: predicted points get ``d_safe + K_sigma * sigma``.
        eta_d: VFI gain (1/s).
        jacobians: 3 (one row per region, thesis's default) or 1 (the most critical region).
        entities: robot points kept away (``"ee"``, ``"joint7"``, ``"joint6"``, ``"joint5"``,
            ``"hand"``, or a Panda body such as ``"panda_link4"``).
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
        on_infeasible: ``"relax"``: when the hard QP has no solution, send the relaxed
            problem's (:mod:`hri_gym.safety.relax`: the robot's limits hard, the worst row
            violation smallest, never approaching a zone faster than stopping would);
            ``"stop"``: stop, as the thesis does (each row first cut to what the joint box
            reaches in one tick, so that only rows that conflict with each other stop it:
            the thesis had no acceleration limit).
        solver: the QP backend, ``"goldfarb_idnani"`` (default, :data:`~hri_gym.constants.DEFAULT_BACKEND`:
            :mod:`hri_gym.safety.dense_qp`, compiled; the compiled tick of
            :class:`~hri_gym.safety.SafetyFilter` calls it), ``"daqp"`` or ``"piqp"``. The two
            active-set ones are exact where piqp stops at its interior-point tolerance (up to
            about 5e-5 rad/s off); they agree with each other to 1e-14 and are about four and
            two times as fast as piqp on this filter's problems (``hri-gym bench perf``). piqp
            was the default until issue 16: the benchmark suite's results with each are in
            ``benchmarks/results/2026-12-17-gi/`` (relax-heavy episodes move, as with any
            change of the command at the solver's tolerance).
    """

    d_safe: Mapping[str, float] = field(default_factory=lambda: dict(DEFAULT_D_SAFE))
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
    on_infeasible: str = "relax"
    solver: str = DEFAULT_BACKEND

    def __post_init__(self) -> None:
        object.__setattr__(self, "d_safe", check_d_safe(self.d_safe, self.d_safe))
        object.__setattr__(self, "entities", check_entities(self.entities))
        if self.jacobians not in (1, 3):
            raise ValueError(f"jacobians must be 1 or 3; got {self.jacobians!r}")
        for name, allowed in (("objective", ("nominal", "thesis")), ("on_infeasible", ON_INFEASIBLE), ("solver", BACKENDS)):
            if getattr(self, name) not in allowed:
                raise ValueError(f"{name} must be one of {allowed}; got {getattr(self, name)!r}")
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


class VFIController(GuardedController):
    """The VFI controller (the filter itself), independent of any environment.

    Call it at every control tick with a :class:`~hri_gym.safety.tick.ControlTick`; it
    returns the joint velocity to command (rad/s), always within the velocity, acceleration
    and range limits, and leaves what it did in :attr:`report`. The guard
    (:class:`~hri_gym.safety.guard.GuardedController`) stops the robot for untrusted input;
    then the QP of :meth:`build_problem` is solved, and when it has no solution the filter
    relaxes it or stops (``config.on_infeasible``).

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
        cfg = self.config = config or FilterConfig()
        self.predictor = predictor
        region_ds = np.array([cfg.d_safe[r] for r in REGIONS])
        person = PersonTracker(
            region_ds, predictor, k_sigma=cfg.k_sigma, use_zeta=cfg.use_zeta,
            max_frame_age=cfg.max_frame_age, max_jump=cfg.max_jump,
            max_rejected_frames=cfg.max_rejected_frames,
        )
        self.human_constraint = HumanDistanceConstraint(
            eta_d=cfg.eta_d, regions=region_ds > 0, one_jacobian=cfg.jacobians == 1,
            use_zeta=cfg.use_zeta,
        )
        floor = FloorConstraint(cfg.floor_height, cfg.floor_gain)
        self.constraints: list[HumanDistanceConstraint | FloorConstraint] = [self.human_constraint, floor]
        self._eye = np.eye(robot.limits.qd_max.shape[0])
        self._damping_eye = cfg.damping * self._eye  # lambda I of the objective
        # The rows assembled with the query each tick (the person's rows without velocities).
        self._tick_rows = (
            None if cfg.use_zeta else TickRows(self.human_constraint, floor, len(cfg.entities))
        )
        super().__init__(robot, dict(cfg.d_safe), cfg.entities, dt, person, cfg.joint_range_gain)

    def reset(self) -> None:
        """Forget the person and the solvers' state (a new episode)."""
        super().reset()
        # Fresh solvers: piqp's factorisation carries over between solves, and a seeded
        # episode must not depend on the episodes that ran before it.
        self.solver = QPSolver(self.config.solver)
        self.relaxation = Relaxation(self.config.solver)

    # -- the problem ------------------------------------------------------------------------

    def _query(self, obstacle: SkeletonObstacle) -> CriticalPoints:
        rows = self._tick_rows
        if rows is None or obstacle.has_velocities or not self._default_problem(rows):
            if rows is not None:
                rows.ready = False  # rows from an earlier query are not this state's
            return super()._query(obstacle)
        return rows.locate(obstacle, self.state.positions, self.active, self.report.margin)

    def _default_problem(self, rows: TickRows) -> bool:
        """The tick's problem is the default constraints' as :meth:`build_problem` makes it
        (no other constraint list, no replaced ``build_problem``): the rows can be assembled
        with the query."""
        constraints = self.constraints  # the rows' own constraint objects, in their order
        return (
            len(constraints) == 2 and constraints[0] is rows.human and constraints[1] is rows.floor
            and "build_problem" not in self.__dict__
            and type(self).build_problem is VFIController.build_problem
        )

    def build_problem(self, state: TickState) -> FilterProblem:
        """The QP of one tick (thesis eq. 5.13) for a state that passed the guard: the rows of
        the default constraints in compiled passes (:mod:`hri_gym.safety.assembly`), the same
        numbers as :meth:`build_problem_reference`; other constraint lists go through it."""
        human, floor = self.constraints if len(self.constraints) == 2 else (None, None)
        if type(human) is not HumanDistanceConstraint or type(floor) is not FloorConstraint:
            return self.build_problem_reference(state)
        full = state.full
        g, h, scale, pose, region = default_rows(
            human, floor, state, full.lower, full.upper, self.config.on_infeasible == "stop",
        )
        names = human.row_names(state.entities, region) + floor.names(state.entities)
        p, c = self._objective(state)
        return FilterProblem(
            P=p, c=c, G=g, h=h, lower=full.lower, upper=full.upper, row_names=names, row_scale=scale, row_pose=pose,
        )

    def build_problem_reference(self, state: TickState) -> FilterProblem:
        """:meth:`build_problem` through the constraint classes one by one (any list of them)."""
        rows = [c.compute(state) for c in self.constraints]
        p, c = self._objective(state)
        problem = _problem(p, c, rows, state)
        return _capped(problem) if self.config.on_infeasible == "stop" else problem

    def _objective(self, state: TickState) -> tuple[np.ndarray, np.ndarray]:
        """``P`` and ``c`` of eq. 5.13: closest to the nominal in the metric ``J_t^T J_t +
        lambda I`` (the identity in joint mode), or the thesis's Cartesian objective."""
        j_t = state.entity_jacobians[0] if state.entities[0] == "ee" else self.robot.frame_jacobian("ee")
        if self.config.objective == "thesis" and state.v_nominal is not None:
            w = j_t.T @ j_t + self._damping_eye
            c = -2.0 * (j_t.T @ state.v_nominal)
        else:
            w = (j_t.T @ j_t + self._damping_eye) if state.v_nominal is not None else self._eye
            c = -2.0 * (w @ state.nominal)
        return 2.0 * w, c

    # -- the tick ---------------------------------------------------------------------------

    def decide(self, state: TickState) -> np.ndarray:
        """Solve the tick's QP (the rows :meth:`_query` assembled for ``state``, or
        :meth:`build_problem`'s), relax or stop."""
        rows = self._tick_rows
        if rows is None or not rows.ready:
            return self._decide_problem(self.build_problem(state), state)
        rows.ready = False
        full, nominal = state.full, state.nominal
        cap = self.config.on_infeasible == "stop"
        violation, active = rows.finish(state.entity_jacobians, full.lower, full.upper, cap, nominal)
        self.report.n_rows = rows.h.shape[0]
        if self._nominal_passes(state, violation, active):
            return nominal
        p, c = self._objective(state)
        solution = self.solver.solve_arrays(p, c, rows.g, rows.h, full.lower, full.upper)
        return self._solved(solution, rows.g, rows.h, lambda: self._rows_problem(rows, p, c, state), state)

    def _decide_problem(self, problem: FilterProblem, state: TickState) -> np.ndarray:
        """:meth:`decide` on a built problem."""
        self.report.n_rows = problem.G.shape[0]
        nominal = state.nominal
        if self._nominal_passes(state, problem.violation(nominal), problem.n_active(nominal)):
            return nominal
        return self._solved(self.solver.solve(problem), problem.G, problem.h, lambda: problem, state)

    def _nominal_passes(self, state: TickState, violation: float, active: int) -> bool:
        """A safe nominal is the optimum itself: pass it unchanged (an interior-point solve
        would return it only to about the square root of its tolerance on a row that holds
        with equality, e.g. moving along a zone's boundary). ``violation`` and ``active``: the
        nominal's in the problem."""
        if (self.config.objective == "nominal" or state.v_nominal is None) and violation <= 1e-12:
            self.report.active_rows = active
            return True
        return False

    def _solved(
        self, solution: QPSolution, g: np.ndarray, h: np.ndarray, problem: Callable[[], FilterProblem],
        state: TickState,
    ) -> np.ndarray:
        """The hard solve's command, or the relaxed problem's (``problem`` builds the tick's
        :class:`FilterProblem`, rows ``g``, ``h``, when it is needed)."""
        report = self.report
        report.solve_time = solution.solve_time
        report.solver_status = solution.raw_status
        timeout = self.config.solve_timeout
        if timeout is not None and solution.solve_time > timeout:
            return self.stop(state.full, f"{SOLVER_TIMEOUT}: {solution.solve_time * 1e3:.2f} ms")
        if solution.found:
            report.active_rows = int(_n_active(g, h, solution.x, 1e-6))
            return solution.x
        return self._infeasible(problem(), state, solution)

    def _rows_problem(self, rows: TickRows, p: np.ndarray, c: np.ndarray, state: TickState) -> FilterProblem:
        """The tick's :class:`FilterProblem` from the rows :meth:`_query` assembled."""
        full, entities = state.full, state.entities
        return FilterProblem(
            P=p, c=c, G=rows.g, h=rows.h, lower=full.lower, upper=full.upper,
            row_names=rows.human.row_names(entities, rows.region) + rows.floor.names(entities),
            row_scale=rows.scale, row_pose=rows.pose,
        )

    def _infeasible(self, problem: FilterProblem, state: TickState, hard: QPSolution) -> np.ndarray:
        """The hard solve failed: find out whether the problem has a solution at all (the
        relaxed problem's first stage says), then relax or stop."""
        relaxed = self.relaxation.solve(problem)
        report = self.report
        report.solve_time += relaxed.solve_time
        if not relaxed.found:
            return self.stop(state.full, f"{SOLVER_FAILED}: {hard.raw_status}; the relaxed problem failed too")
        if relaxed.feasible:  # the hard problem has a solution: the relaxed one is it
            report.active_rows = problem.n_active(relaxed.x)
            return relaxed.x
        report.conflict = self._conflict(problem, state, relaxed)
        worst = int(np.argmax(relaxed.slack))
        detail = f"{problem.row_names[worst]} short by {relaxed.slack[worst]:.3g} m/s"
        if self.config.on_infeasible == "stop":
            return self.stop(state.full, f"{QP_INFEASIBLE}: {detail}")
        report.relaxed = True
        report.reason = f"{QP_INFEASIBLE}: relaxed, {detail}"
        report.slack = {
            problem.row_names[i]: float(relaxed.slack[i]) for i in np.flatnonzero(relaxed.slack > SLACK_TOLERANCE)
        }
        report.active_rows = problem.n_active(relaxed.x)
        return relaxed.x

    def _conflict(self, problem: FilterProblem, state: TickState, relaxed: RelaxedSolution) -> dict[str, Any]:
        """Which rows the relaxed command breaks, and which joint bounds it sits on (and the
        limit each bound comes from)."""
        rows = []
        for i in np.flatnonzero(relaxed.slack > SLACK_TOLERANCE):
            # "human:<entity>:<region>" or "floor:<entity>" (the floor is its region).
            parts = problem.row_names[i].split(":")
            rows.append({
                "row": problem.row_names[i], "entity": parts[1] if len(parts) > 1 else "",
                "region": parts[2] if len(parts) > 2 else parts[0],
                "pose": int(problem.row_pose[i]), "slack": float(relaxed.slack[i]),
            })
        bounds = {
            "velocity": self.velocity_limit.compute(state), "acceleration": self.acceleration_limit.compute(state),
            "range": self.range_limit.compute(state),
        }
        limits = []
        x, tol = relaxed.x, 1e-7  # an interior-point solution meets a bound to ~1e-8
        for j in range(x.shape[0]):
            for side, value in (("lower", problem.lower[j]), ("upper", problem.upper[j])):
                if abs(x[j] - value) <= tol:
                    source = min(_LIMIT_NAMES, key=lambda k: abs(getattr(bounds[k], side)[j] - value))
                    limits.append(f"joint{j + 1} {side} ({source})")
        return {"rows": rows, "limits": limits}


def _capped(problem: FilterProblem) -> FilterProblem:
    """The problem with each row's demand cut to what the joint box reaches in one tick.

    ``on_infeasible="stop"`` mode: the thesis's QP has no acceleration limit, so one violated
    zone alone never makes it infeasible; with the limit, a row asking for more than the box
    reaches asks for the most it reaches (its best vertex) instead. Only rows that cannot hold
    together then stop the robot, as in the thesis (and in this project before the relaxed
    problem existed).
    """
    g = problem.G
    reachable = np.minimum(g * problem.lower, g * problem.upper).sum(axis=1)
    limited = problem.h < reachable
    if not limited.any():
        return problem
    return replace(problem, h=np.where(limited, reachable + CAP_MARGIN, problem.h))


_JOINED_NAMES: dict[tuple[tuple[str, ...], ...], tuple[str, ...]] = {}


def _joined_names(rows: list[Rows]) -> tuple[str, ...]:
    """The rows' names in order (the same few combinations every tick: joined once each)."""
    key = tuple(r.names for r in rows)
    joined = _JOINED_NAMES.get(key)
    if joined is None:
        if len(_JOINED_NAMES) > 4096:  # one-Jacobian rows name varying regions: stay bounded
            _JOINED_NAMES.clear()
        joined = _JOINED_NAMES[key] = tuple(n for names in key for n in names)
    return joined


def _problem(p: np.ndarray, c: np.ndarray, rows: list[Rows], state: TickState) -> FilterProblem:
    full = state.full
    return FilterProblem(
        P=p, c=c,
        G=np.concatenate([r.G for r in rows]), h=np.concatenate([r.h for r in rows]),
        lower=full.lower, upper=full.upper,
        row_names=_joined_names(rows),
        row_scale=np.concatenate([r.scale for r in rows]), row_pose=np.concatenate([r.pose for r in rows]),
    )


#: The controller's name before issue 17 (kept for existing code).
VFIFilter = VFIController

__all__ = ["ON_INFEASIBLE", "FilterConfig", "VFIController", "VFIFilter"]
