"""The filter's compiled per-tick kernels agree with their plain references (to 1e-12)."""

from __future__ import annotations

import numpy as np
import pytest

from hri_gym.geometry import SkeletonObstacle
from hri_gym.robot.model import RobotModel
from hri_gym.safety.constraints import HumanDistanceConstraint
from hri_gym.safety.guard import RANGE_TOLERANCE, _guard_kernel
from hri_gym.safety.qp import FilterProblem
from hri_gym.safety.vfi import FilterConfig, VFIController, _problem

TOL = 1e-12


def _critical(rng: np.random.Generator, n_entities: int, velocities: bool):
    poses = 0.3 * rng.normal(size=(4, 9, 3)) + np.array([1.0, 0.0, 0.3])
    extra = np.abs(0.05 * rng.normal(size=(4, 9)))
    vel = rng.normal(size=(4, 9, 3)) if velocities else None
    obstacle = SkeletonObstacle(poses, d_safe_region=(0.4, 0.5, 0.6), d_safe_joint=extra, velocities=vel)
    points = rng.normal(0.5, 0.4, (n_entities, 3))
    if rng.random() < 0.3:  # just in front of a torso triangle: plane rows
        points[0] = poses[0, [0, 3, 4]].mean(axis=0) + 0.05 * rng.normal(size=3)
    return obstacle.query(points), rng.normal(size=(n_entities, 3, 7))


@pytest.mark.parametrize("one_jacobian", [False, True])
@pytest.mark.parametrize("use_zeta", [False, True])
@pytest.mark.parametrize("regions", [(True, True, True), (False, True, False), (True, False, True)])
def test_human_rows_kernel_matches_reference(one_jacobian: bool, use_zeta: bool, regions: tuple[bool, ...]) -> None:
    rng = np.random.default_rng(hash((one_jacobian, use_zeta, regions)) % 2**32)
    constraint = HumanDistanceConstraint(eta_d=1.7, regions=regions, one_jacobian=one_jacobian, use_zeta=use_zeta)
    for _ in range(200):
        critical, jacobians = _critical(rng, int(rng.integers(1, 4)), use_zeta)
        g, h, region = constraint.compute_rows(critical, jacobians)
        g0, h0, region0 = constraint.compute_rows_reference(critical, jacobians)
        np.testing.assert_array_equal(g, g0)  # bitwise: the same numbers reach the solver
        np.testing.assert_array_equal(h, h0)
        np.testing.assert_array_equal(region, region0)


def test_rows_and_guard_state_match_reference_on_a_filter_tick() -> None:
    """compute() against compute_reference() (names, scale, pose) and the compiled guard's
    bounds against bounds(), on the filter's states at random configurations."""
    robot = RobotModel.panda()
    filt = VFIController(robot, FilterConfig(entities=("ee", "joint6")))
    rng = np.random.default_rng(5)
    poses = 0.3 * rng.normal(size=(9, 3)) + np.array([0.9, 0.0, 0.3])
    obstacle = SkeletonObstacle(poses, d_safe_region=(0.4, 0.5, 0.6))
    for _ in range(50):
        q = rng.uniform(robot.limits.q_min, robot.limits.q_max)
        prev = rng.normal(0.0, 0.5, 7)
        state = filt.prepare(q, prev, rng.normal(size=7), None, obstacle)
        rows, ref = filt.human_constraint.compute(state), filt.human_constraint.compute_reference(state)
        assert rows.names == ref.names
        np.testing.assert_array_equal(rows.pose, ref.pose)
        np.testing.assert_allclose(rows.scale, ref.scale, rtol=0, atol=TOL)
        out = np.empty((4, 7))
        code = _guard_kernel(
            q, prev, state.nominal, np.zeros(0), filt._qd_max, filt._qdd_step, filt._q_min, filt._q_max,
            filt.range_limit.gain, RANGE_TOLERANCE, out,
        )
        physical, full = filt.bounds(q, prev)
        assert code == 0
        np.testing.assert_array_equal(out, np.stack((physical.lower, physical.upper, full.lower, full.upper)))


def test_guard_kernel_reports_the_first_failed_check() -> None:
    robot = RobotModel.panda()
    filt = VFIController(robot)
    q, prev, nominal = np.array(robot.q_home), np.zeros(7), np.zeros(7)
    args = (filt._qd_max, filt._qdd_step, filt._q_min, filt._q_max, 1.0, RANGE_TOLERANCE, np.empty((4, 7)))
    bad_q = q.copy()
    bad_q[3] = np.nan
    far = q.copy()
    far[0] = robot.limits.q_max[0] + 2 * RANGE_TOLERANCE
    bad_nominal = nominal.copy()
    bad_nominal[6] = np.inf
    assert _guard_kernel(q, prev, nominal, np.zeros(0), *args) == 0
    assert _guard_kernel(bad_q, prev, bad_nominal, np.zeros(0), *args) == 1
    assert _guard_kernel(far, prev, bad_nominal, np.zeros(0), *args) == 2
    assert _guard_kernel(q, prev, bad_nominal, np.zeros(0), *args) == 3
    assert _guard_kernel(q, prev, nominal, np.array([0.0, np.nan, 0.0]), *args) == 3


def test_active_count_matches_reference() -> None:
    rng = np.random.default_rng(6)
    for _ in range(500):
        m = int(rng.integers(0, 8))
        g, x = rng.normal(size=(m, 7)), rng.normal(size=7)
        h = g @ x + np.where(rng.random(m) < 0.4, 0.0, rng.normal(size=m))
        lower, upper = -np.abs(rng.normal(size=7)), np.abs(rng.normal(size=7))
        problem = FilterProblem(P=np.eye(7), c=np.zeros(7), G=g, h=h, lower=lower, upper=upper)
        assert problem.n_active(x) == int(problem.active(x).sum())


@pytest.mark.parametrize("config", [
    FilterConfig(),
    FilterConfig(entities=("ee", "joint6", "joint5"), on_infeasible="stop"),
    FilterConfig(entities=("ee", "joint6"), jacobians=1, use_zeta=True, on_infeasible="stop"),
    FilterConfig(d_safe={"arms": 0.0, "torso": 0.5, "head": 0.6}, objective="thesis", use_zeta=True),
])
def test_compiled_problem_matches_the_constraint_classes_to_the_bit(config: FilterConfig) -> None:
    """build_problem (compiled rows) against build_problem_reference (the classes one by one),
    near a moving person with plane rows, rows cut to the box and rows that hold."""
    robot = RobotModel.panda()
    filt = VFIController(robot, config)
    rng = np.random.default_rng(7)
    cut = 0
    for _ in range(120):
        poses = 0.3 * rng.normal(size=(3, 9, 3)) + np.array([0.6, 0.0, 0.4])
        obstacle = SkeletonObstacle(
            poses, d_safe_region=(0.4, 0.5, 0.6), d_safe_joint=np.abs(0.05 * rng.normal(size=(3, 9))),
            velocities=rng.normal(size=(3, 9, 3)),
        )
        q = rng.uniform(robot.limits.q_min, robot.limits.q_max)
        v = rng.normal(size=3) if config.objective == "thesis" else None
        state = filt.prepare(q, rng.normal(0.0, 0.5, 7), rng.normal(size=7), v, obstacle)
        fast, ref = filt.build_problem(state), filt.build_problem_reference(state)
        for name in ("P", "c", "G", "h", "lower", "upper", "row_scale", "row_pose"):
            np.testing.assert_array_equal(getattr(fast, name), getattr(ref, name), err_msg=name)
        assert fast.row_names == ref.row_names
        uncut = _problem(ref.P, ref.c, [c.compute(state) for c in filt.constraints], state)
        cut += int((ref.h != uncut.h).sum())
    assert (cut > 0) == (config.on_infeasible == "stop")  # the cut to the box was exercised


@pytest.mark.parametrize("config", [
    FilterConfig(solver="goldfarb_idnani"),
    FilterConfig(entities=("ee", "joint6", "joint5"), on_infeasible="stop", solver="daqp"),
    FilterConfig(entities=("ee", "joint6"), jacobians=1, on_infeasible="stop", solver="goldfarb_idnani"),
    FilterConfig(d_safe={"arms": 0.0, "torso": 0.5, "head": 0.6}, objective="thesis"),
])
def test_rows_assembled_with_the_query_match_the_problem_to_the_bit(config: FilterConfig) -> None:
    """The tick's rows assembled with the person's query (TickRows, what decide() uses)
    against the guard's query and build_problem (what it uses otherwise): the same critical
    places, margins, rows, nominal check and command, to the bit."""
    robot = RobotModel.panda()
    filt = VFIController(robot, config)
    rng = np.random.default_rng(8)
    statuses = set()
    for _ in range(150):
        poses = 0.3 * rng.normal(size=(3, 9, 3)) + np.array([0.6, 0.0, 0.4])
        obstacle = SkeletonObstacle(
            poses, d_safe_region=(0.4, 0.5, 0.6), d_safe_joint=np.abs(0.05 * rng.normal(size=(3, 9))),
        )
        q = rng.uniform(robot.limits.q_min, robot.limits.q_max)
        v = rng.normal(size=3) if rng.random() < 0.5 else None
        args = (q, rng.normal(0.0, 0.5, 7), rng.normal(size=7), v, obstacle)
        commands, reports = [], []
        for assembled in (True, False):
            filt.reset()  # fresh solvers and report
            state = filt.prepare(*args)
            assert filt._tick_rows is not None and filt._tick_rows.ready
            if assembled:
                ref = obstacle.query(state.positions)
                for name in ("distance", "d_safe", "margin", "closest", "direction", "velocity", "case", "pose",
                             "missing"):
                    np.testing.assert_array_equal(getattr(state.critical, name), getattr(ref, name), err_msg=name)
                margin = np.where(filt.active, ref.margin.min(axis=0), np.nan)
                np.testing.assert_array_equal(filt.report.margin, margin)
            else:
                filt._tick_rows.ready = False  # decide() builds the problem instead
            commands.append(filt.decide(state).copy())
            report = filt.report.summary()
            report.pop("solve_time")  # the wall time
            report["margin"] = list(report["margin"].values())
            reports.append(report)
        np.testing.assert_array_equal(commands[0], commands[1])
        np.testing.assert_array_equal(reports[0].pop("margin"), reports[1].pop("margin"))  # NaN for an off region
        assert reports[0] == reports[1]
        statuses.add(reports[0]["status"])
    assert statuses >= {"ok", "stopped" if config.on_infeasible == "stop" else "relaxed"}


def test_violation_matches_reference() -> None:
    rng = np.random.default_rng(8)
    for k in range(500):
        m = int(rng.integers(0, 8))
        g, x, h = rng.normal(size=(m, 7)), rng.normal(size=7), rng.normal(size=m)
        lower, upper = -np.abs(rng.normal(size=7)), np.abs(rng.normal(size=7))
        if k % 50 == 0:
            x[k % 7] = np.nan
        problem = FilterProblem(P=np.eye(7), c=np.zeros(7), G=g, h=h, lower=lower, upper=upper)
        fast, ref = problem.violation(x), problem.violation_reference(x)
        assert (np.isnan(fast) and np.isnan(ref)) or abs(fast - ref) <= TOL * (1.0 + abs(ref)), (fast, ref)


def test_compiled_passes_refuse_a_point_of_the_wrong_size() -> None:
    problem = FilterProblem(P=np.eye(7), c=np.zeros(7), G=np.ones((2, 7)), h=np.zeros(2),
                            lower=-np.ones(7), upper=np.ones(7))
    for bad in (np.zeros(6), np.zeros(8), np.zeros((7, 1))):
        with pytest.raises(ValueError, match=r"x must have shape \(7,\)"):
            problem.violation(bad)
        with pytest.raises(ValueError, match=r"x must have shape \(7,\)"):
            problem.n_active(bad)


def test_prepare_keeps_the_bounds_of_bounds_whatever_the_previous_command() -> None:
    robot = RobotModel.panda()
    filt = VFIController(robot)
    obstacle = SkeletonObstacle(0.3 * np.ones((9, 3)) + np.array([0.9, 0.0, 0.3]), d_safe_region=(0.4, 0.5, 0.6))
    q = np.array(robot.q_home)
    for prev in (np.full(7, 0.1), np.array([0.1, np.nan, 0.0, 0.0, 0.0, 0.0, 0.0])):
        state = filt.prepare(q, prev, np.zeros(7), None, obstacle)
        physical, full = filt.bounds(q, prev)
        for got, want in ((state.physical, physical), (state.full, full)):
            np.testing.assert_array_equal(got.lower, want.lower)
            np.testing.assert_array_equal(got.upper, want.upper)


def test_rows_of_an_earlier_query_are_not_used_for_another_problem() -> None:
    """state_at() assembles the rows with the query; a constraint added after it makes the
    next tick build its problem, with the new rows (not the ones left from state_at)."""
    from hri_gym.humans.skeleton import HumanPose
    from hri_gym.safety.constraints import Rows
    from hri_gym.safety.tick import ControlTick
    from tests.people import STANDING

    robot = RobotModel.panda()

    def tick(t: float, nominal: list[float]) -> ControlTick:
        k = ControlTick(0.001)
        k.time, k.q, k.qd, k.qd_nominal = t, np.array(robot.q_home), np.zeros(7), np.asarray(nominal, float)
        k.v_nominal, k.qd_previous = None, np.zeros(7)
        k.human = HumanPose(STANDING + np.array([2.5, 0.0, -0.8]), time=0.0)
        return k

    class NoJoint1Forward:
        def compute(self, state: object) -> Rows:
            g = np.zeros((1, 7))
            g[0, 0] = 1.0
            return Rows(g, np.zeros(1), ("custom",), np.ones(1), np.full(1, -1))

    filt = VFIController(robot, FilterConfig(), dt=0.001)
    filt(tick(0.0, [0.0] * 7))
    filt.state_at(tick(0.001, [0.0] * 7))
    filt.constraints = [*filt.constraints, NoJoint1Forward()]  # type: ignore[list-item]
    qd = filt(tick(0.002, [0.001, 0, 0, 0, 0, 0, 0]))
    assert filt.report.n_rows == 5 and qd[0] <= 1e-9
