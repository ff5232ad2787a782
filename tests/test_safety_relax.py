"""The relaxed problem and the QP backends: when the filter's constraints conflict it keeps
evading within the robot's limits instead of freezing, never approaching faster than a stop;
``on_infeasible="stop"`` still stops; piqp and daqp give the same answers."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from people import STANDING
from scipy.optimize import linprog

from hri_gym.geometry import SkeletonObstacle
from hri_gym.humans.skeleton import HEAD, HumanPose
from hri_gym.robot.model import RobotModel
from hri_gym.safety import (
    BACKENDS,
    FilterConfig,
    FilterProblem,
    QPSolver,
    Relaxation,
    VFIController,
    stop_command,
)
from hri_gym.safety.tick import ControlTick

ROBOT = RobotModel.panda()
LIM = ROBOT.limits
Q0 = np.array(ROBOT.q_home)
DT = 0.001
STEP = LIM.qdd_max * DT
HEAD_ONLY = {"arms": 0.0, "torso": 0.0, "head": 0.6}
BOXED = ("ee", "joint6", "joint5")


def head_at(point: np.ndarray, time: float = 0.0) -> HumanPose:
    return HumanPose(STANDING - STANDING[HEAD] + np.asarray(point, float), time=time)


def make_tick(human: HumanPose, nominal=None, previous=None, q=Q0) -> ControlTick:
    tick = ControlTick(DT)
    tick.q = np.asarray(q, float)
    tick.qd_nominal = np.zeros(7) if nominal is None else np.asarray(nominal, float)
    tick.qd_previous = np.zeros(7) if previous is None else np.asarray(previous, float)
    tick.human = human
    return tick


def boxed_in_tick(offset=(0.0, 0.0, 0.0), previous=None) -> ControlTick:
    """The head between the end-effector and joint 5: no velocity moves all three out."""
    centre = (ROBOT.frame_position("ee", Q0) + ROBOT.frame_position("joint5", Q0)) / 2
    return make_tick(head_at(centre + np.asarray(offset)), previous=previous)


def distances_after(filt: VFIController, qd: np.ndarray, obstacle: SkeletonObstacle) -> np.ndarray:
    """``(E, 3)`` margins to the person after one tick at ``qd`` (exact geometry)."""
    q = Q0 + qd * DT
    points = np.stack([ROBOT.frame_position(e, q) for e in filt.entities])
    return obstacle.query(points).margin


# ---------------------------------------------------------------------------------------------
# The relaxed problem on its own
# ---------------------------------------------------------------------------------------------


def _random_infeasible(rng: np.random.Generator) -> FilterProblem:
    n, m = 7, 4
    g = rng.normal(size=(m, n))
    g[1] = -g[0] + 0.1 * rng.normal(size=n)  # two rows pulling opposite ways
    h = np.array([-1.0, -1.0, *rng.uniform(-0.2, 1.0, m - 2)])
    centre = rng.uniform(-0.5, 0.5, n)
    a = rng.normal(size=(n, n))
    return FilterProblem(
        P=a @ a.T + np.eye(n), c=rng.normal(size=n), G=g, h=h, lower=centre - 0.05, upper=centre + 0.05,
        row_names=tuple(f"row{i}" for i in range(m)), row_scale=rng.uniform(0.5, 2.0, m),
    )


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("seed", range(5))
def test_relaxed_solution_keeps_the_box_and_minimises_the_worst_violation(backend, seed) -> None:
    problem = _random_infeasible(np.random.default_rng(seed))
    assert not QPSolver(backend).solve(problem).found
    relaxed = Relaxation(backend).solve(problem)
    assert relaxed.found and not relaxed.feasible
    x = relaxed.x
    assert (x >= problem.lower - 1e-9).all() and (x <= problem.upper + 1e-9).all()  # limits hard
    g, h = problem.G / problem.row_scale[:, None], problem.h / problem.row_scale
    np.testing.assert_allclose(relaxed.slack, np.maximum(g @ x - h, 0.0), atol=1e-12)
    # The smallest worst violation, by an independent LP (HiGHS): min t, g x - h <= t, no row
    # broken by more than the stop command breaks it, box.
    m = g.shape[0]
    cap = np.maximum(g @ stop_command(problem.lower, problem.upper) - h, 0.0)
    lp = linprog(
        np.r_[np.zeros(7), 1.0],
        A_ub=np.vstack((np.hstack((g, -np.ones((m, 1)))), np.hstack((g, np.zeros((m, 1)))))),
        b_ub=np.r_[h, h + cap], bounds=[*zip(problem.lower, problem.upper, strict=True), (0, None)],
    )
    assert lp.status == 0
    assert relaxed.worst == pytest.approx(lp.fun, abs=1e-6)
    assert relaxed.slack.max() == pytest.approx(lp.fun, abs=1e-5)
    # Never a row broken by more than the stop command breaks it.
    stop = stop_command(problem.lower, problem.upper)
    assert (relaxed.slack <= np.maximum(g @ stop - h, 0.0) + 3e-6).all()  # SLACK_TOLERANCE + solver


def test_a_feasible_problem_relaxes_to_its_own_solution() -> None:
    rng = np.random.default_rng(3)
    problem = _random_infeasible(rng)
    problem = FilterProblem(
        P=problem.P, c=problem.c, G=problem.G, h=np.abs(problem.h) + 0.5, lower=problem.lower,
        upper=problem.upper,
    )
    hard = QPSolver("daqp").solve(problem)
    relaxed = Relaxation("daqp").solve(problem)
    assert hard.found and relaxed.feasible
    np.testing.assert_allclose(relaxed.x, hard.x, atol=1e-5)


# ---------------------------------------------------------------------------------------------
# The filter: relax by default, stop on request
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("backend", BACKENDS)
def test_boxed_in_relaxes_within_the_limits_and_names_the_conflict(backend) -> None:
    filt = VFIController(ROBOT, FilterConfig(d_safe=HEAD_ONLY, entities=BOXED, solver=backend), dt=DT)
    tick = boxed_in_tick()
    qd = filt(tick)
    report = filt.report
    assert report.status == "relaxed" and not report.stopped
    assert (np.abs(qd) <= STEP + 1e-12).all()  # from rest: the acceleration limit, exactly kept
    rows = report.conflict["rows"]
    assert rows and {r["entity"] for r in rows} <= set(BOXED) and all(r["pose"] == 0 for r in rows)
    assert set(report.slack) == {r["row"] for r in rows}
    assert report.conflict["limits"], "the relaxed command sits on some joint bounds"


@pytest.mark.parametrize("mode", ["relax", "stop"])
def test_on_infeasible_chooses_between_relaxing_and_stopping(mode) -> None:
    filt = VFIController(ROBOT, FilterConfig(d_safe=HEAD_ONLY, entities=BOXED, on_infeasible=mode), dt=DT)
    prev = np.full(7, 0.1)
    qd = filt(boxed_in_tick(previous=prev))
    if mode == "stop":
        assert filt.report.stopped and filt.report.reason.startswith("qp_infeasible")
        np.testing.assert_array_equal(qd, stop_command(prev - STEP, prev + STEP))
        assert filt.report.conflict["rows"], "a stop still says which rows conflicted"
    else:
        assert filt.report.relaxed and not filt.report.stopped


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    offset=st.tuples(*(st.floats(-0.15, 0.15) for _ in range(3))),
    previous=st.lists(st.floats(-0.3, 0.3), min_size=7, max_size=7).map(np.array),
    backend=st.sampled_from(BACKENDS),
)
def test_relaxed_command_never_nearer_than_the_stop_after_one_tick(offset, previous, backend) -> None:
    filt = VFIController(ROBOT, FilterConfig(d_safe=HEAD_ONLY, entities=BOXED, solver=backend), dt=DT)
    tick = boxed_in_tick(offset, previous)
    qd = filt(tick)
    assume(filt.report.relaxed)  # an offset that leaves a way out has nothing to compare
    obstacle = filt.obstacle
    assert obstacle is not None
    _, full = filt.bounds(Q0, previous)
    stop = stop_command(full.lower, full.upper)
    after_relaxed = distances_after(filt, qd, obstacle)[:, 2]
    after_stop = distances_after(filt, stop, obstacle)[:, 2]
    now = obstacle.query(filt.state.positions).margin[:, 2]
    inside = now < 0
    # Every entity inside the zone ends the tick no nearer than the stop would leave it, and the
    # most critical margin is no worse than the stop's. Tolerance 1 um: the cap holds on the
    # linearised rows to the solver's 1e-8, the true distance after a tick adds second-order
    # terms (hypothesis found a 2e-8 m miss at offset (0.0625, 1e-7, 0) with piqp).
    tol = 1e-6
    assert (after_relaxed[inside] >= after_stop[inside] - tol).all()
    assert after_relaxed.min() >= after_stop.min() - tol


# ---------------------------------------------------------------------------------------------
# The two backends agree
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("backend", [b for b in BACKENDS if b != "daqp"])
def test_the_backends_agree_on_the_filters_problems(backend) -> None:
    """20 random ticks near a person (some infeasible from the acceleration limit): each
    backend finds the same ones solvable as daqp, with the same solution, and reports the rest
    the same."""
    solved = 0
    for seed in range(20):
        rng = np.random.default_rng(seed)
        filt = VFIController(ROBOT, FilterConfig(entities=("ee", "joint6")), dt=DT)
        q = Q0 + rng.uniform(-0.3, 0.3, 7)
        ee = ROBOT.frame_position("ee", q)
        direction = rng.normal(size=3)
        direction /= np.linalg.norm(direction)
        body = head_at(ee + rng.uniform(0.62, 0.8) * direction)
        nominal = np.linalg.pinv(ROBOT.frame_jacobian("ee", q)) @ (-0.4 * direction)
        tick = make_tick(body, nominal=nominal, previous=rng.uniform(-0.2, 0.2, 7), q=q)
        problem = filt.build_problem(filt.state_at(tick))
        a, b = QPSolver(backend).solve(problem), QPSolver("daqp").solve(problem)
        assert a.found == b.found, (seed, a.status, b.status)
        if a.found:
            solved += 1
            np.testing.assert_allclose(a.x, b.x, atol=1e-6)
            assert a.status == b.status == "solved"
        else:
            assert a.status == b.status == "infeasible", (seed, a.status, b.status)
    assert solved >= 10, f"only {solved} of 20 problems solvable: the comparison says little"
