"""Behaviour of the VFI safety filter at the unit level (`VFIController` with hand-built ticks).

In the style of mink/pink: each test states one thing the filter must do, builds the smallest
situation that shows it (a `ControlTick` at a known configuration, a `HumanPose` placed
relative to a robot point), and checks the command against an independent computation
(finite differences of the exact distance, a closed-form projection, the joint limits).
"""

from __future__ import annotations

import itertools
import math
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from people import STANDING, walking_person

from hri_gym.geometry import SkeletonObstacle
from hri_gym.humans.prediction import ZeroVelocityPredictor
from hri_gym.humans.skeleton import HEAD, L_SHOULDER, N_JOINTS, R_SHOULDER, TORSO, HumanPose
from hri_gym.robot.model import RobotModel
from hri_gym.safety import (
    BACKENDS,
    FilterConfig,
    FilterProblem,
    QPSolver,
    VFIController,
    reasons,
    stop_command,
)
from hri_gym.safety.guard import RANGE_TOLERANCE
from hri_gym.safety.tick import ControlTick

ROBOT = RobotModel.panda()
LIM = ROBOT.limits
Q0 = np.array(ROBOT.q_home)
DT = 0.001
STEP = LIM.qdd_max * DT  # the most the command may change in one tick (rad/s)
HEAD_ONLY = {"arms": 0.0, "torso": 0.0, "head": 0.6}
TOL = 1e-9


# ---------------------------------------------------------------------------------------------
# Helpers
# ---------------------------------------------------------------------------------------------


def frame(name: str = "ee", q: np.ndarray = Q0) -> np.ndarray:
    return ROBOT.frame_position(name, q)


def _rotation_from_z(up: np.ndarray) -> np.ndarray:
    """A rotation taking the z axis onto the unit vector ``up``."""
    up = np.asarray(up, float) / np.linalg.norm(up)
    z = np.array([0.0, 0.0, 1.0])
    axis = np.cross(z, up)
    s, c = np.linalg.norm(axis), float(z @ up)
    if s < 1e-12:
        return np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    k = axis / s
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + s * kx + (1 - c) * kx @ kx


def head_first(point: np.ndarray, distance: float, direction=(1.0, 0.0, 0.0)) -> np.ndarray:
    """``(9, 3)``: a standing body with its head ``distance`` from ``point`` along ``direction``
    and the rest of the body beyond the head, so that the head point is the closest place of
    the whole person to ``point`` (distance exactly ``distance``)."""
    u = np.asarray(direction, float) / np.linalg.norm(direction)
    head = np.asarray(point, float) + distance * u
    rel = STANDING - STANDING[HEAD]  # the body below the head (z <= 0)
    return head + rel @ _rotation_from_z(-u).T


def pose(positions: np.ndarray, time: float = 0.0, **kwargs) -> HumanPose:
    return HumanPose(np.asarray(positions, float), time=time, **kwargs)


def far_person(time: float = 0.0) -> HumanPose:
    return pose(STANDING + np.array([2.5, 0.0, -0.8]), time)


def make_tick(
    q=Q0, qd_nominal=None, v_nominal=None, qd_previous=None, human=None, time: float = 0.0, dt: float = DT
) -> ControlTick:
    tick = ControlTick(dt)
    tick.time = time
    tick.q = np.asarray(q, float)
    tick.qd = np.zeros(7)
    tick.qd_nominal = np.zeros(7) if qd_nominal is None else np.asarray(qd_nominal, float)
    tick.v_nominal = None if v_nominal is None else np.asarray(v_nominal, float)
    tick.qd_previous = np.zeros(7) if qd_previous is None else np.asarray(qd_previous, float)
    tick.human = human
    return tick


def make_filter(predictor=None, dt: float = DT, **config) -> VFIController:
    return VFIController(ROBOT, FilterConfig(**config), predictor, dt=dt)


def resolve(v: np.ndarray, q: np.ndarray = Q0) -> np.ndarray:
    """Minimum-norm joint velocity giving the end-effector the linear velocity ``v``."""
    return np.linalg.pinv(ROBOT.frame_jacobian("ee", q)) @ np.asarray(v, float)


def region_distance(q: np.ndarray, positions: np.ndarray, region: int = 2, entity: str = "ee") -> float:
    """Exact distance from a robot point to a region of the person (independent of the rows)."""
    return float(SkeletonObstacle(positions).region_distances(frame(entity, q))[0, region])


def squared_distance_rate(q, qd, positions, region: int = 2, entity: str = "ee", eps: float = 1e-6) -> float:
    """``dD/dt`` (``D = d^2``) of ``q`` moving at ``qd``, by central differences."""
    up = region_distance(q + eps * qd, positions, region, entity) ** 2
    down = region_distance(q - eps * qd, positions, region, entity) ** 2
    return (up - down) / (2 * eps)


def settle(filt: VFIController, tick: ControlTick, max_ticks: int = 3000) -> np.ndarray:
    """Feed the command back as ``qd_previous`` at a fixed ``q`` until it stops changing."""
    for _ in range(max_ticks):
        qd = filt(tick)
        if not filt.report.relaxed and np.abs(qd - tick.qd_previous).max() < 1e-10:
            return qd
        tick.qd_previous = qd
    raise AssertionError("the command did not settle")


def assert_within_limits(qd: np.ndarray, qd_previous: np.ndarray, dt: float = DT) -> None:
    assert qd.shape == (7,)
    assert np.isfinite(qd).all()
    assert (np.abs(qd) <= LIM.qd_max + TOL).all(), "velocity limit"
    assert (np.abs(qd - qd_previous) <= LIM.qdd_max * dt + TOL).all(), "acceleration limit"


def assert_stop(filt: VFIController, tick: ControlTick, qd: np.ndarray, reason: str) -> None:
    """The stop command: the reason, the limits, and the hardest allowed deceleration."""
    report = filt.report
    assert report.stopped, f"expected a stop ({reason}); got {filt.report.summary()}"
    assert report.reason.startswith(reason), report.reason
    prev = np.asarray(tick.qd_previous, float)
    assert_within_limits(qd, prev)
    assert (qd * prev >= 0).all() and (np.abs(qd) <= np.abs(prev) + TOL).all(), "decelerating"
    # Away from the joint limits, each joint sheds as much speed as its acceleration allows.
    np.testing.assert_allclose(np.abs(qd), np.maximum(np.abs(prev) - STEP, 0.0), atol=1e-12)


MOVING = np.array([0.3, -0.2, 0.05, 0.4, -0.005, 0.6, -0.01])  # rad/s, within every limit


# ---------------------------------------------------------------------------------------------
# A satisfied constraint changes nothing
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("v", [(0.1, 0.0, 0.0), (0.05, -0.2, 0.1), (0.0, 0.0, -0.3)])
@pytest.mark.parametrize("mode", ["joint", "cartesian"])
def test_far_person_leaves_the_nominal_unchanged(v, mode) -> None:
    filt = make_filter()
    qd_nom = resolve(v)
    tick = make_tick(
        qd_nominal=qd_nom, v_nominal=v if mode == "cartesian" else None, qd_previous=qd_nom, human=far_person()
    )
    qd = filt(tick)
    assert not filt.report.stopped, filt.report.summary()
    np.testing.assert_allclose(qd, qd_nom, rtol=0, atol=1e-6)
    assert filt.report.active_rows == 0 and not filt.report.relaxed
    assert (filt.report.margin > 1.0).all()


def test_far_person_random_joint_nominals_pass_unchanged() -> None:
    rng = np.random.default_rng(0)
    filt = make_filter()
    gain = filt.config.joint_range_gain
    # Within the velocity limits and the range limits' velocity bounds eta (q_lim - q).
    low = np.maximum(-LIM.qd_max, gain * (LIM.q_min - Q0))
    high = np.minimum(LIM.qd_max, gain * (LIM.q_max - Q0))
    jz = ROBOT.frame_jacobian("ee", Q0)[2]
    floor = filt.config.floor_gain * (frame()[2] - filt.config.floor_height)
    for k in range(50):
        qd_nom = rng.uniform(0.99 * low, 0.99 * high)
        while -jz @ qd_nom > 0.99 * floor:  # nor down faster than the floor row allows
            qd_nom = rng.uniform(0.99 * low, 0.99 * high)
        qd = filt(make_tick(qd_nominal=qd_nom, qd_previous=qd_nom, human=far_person(k / 30), time=k / 30))
        np.testing.assert_allclose(qd, qd_nom, rtol=0, atol=1e-6)


def test_nominal_is_cut_only_by_the_bound_it_breaks() -> None:
    """A nominal that breaks the acceleration limit is not rejected: the command is the
    closest allowed one, the far person adds nothing."""
    filt = make_filter()
    qd_nom = np.full(7, 0.5)
    qd = filt(make_tick(qd_nominal=qd_nom, human=far_person()))
    np.testing.assert_allclose(qd, STEP, atol=1e-6)


# ---------------------------------------------------------------------------------------------
# A violated constraint pushes back at the rate eta_d sets
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("eta_d", [0.5, 2.0])
@pytest.mark.parametrize("direction", [(1.0, 0.0, 0.0), (0.3, 0.8, 0.2), (0.0, -1.0, 0.5)])
def test_violated_zone_pushes_back_at_eta_d(eta_d, direction) -> None:
    d, d_safe = 0.45, 0.6
    body = head_first(frame(), d, direction)
    assert region_distance(Q0, body) == pytest.approx(d)
    filt = make_filter(d_safe=HEAD_ONLY, eta_d=eta_d)
    tick = make_tick(human=pose(body))
    qd = settle(filt, tick)  # qd_previous is now the solution: the acceleration limit is slack
    assert not filt.report.stopped and not filt.report.relaxed
    assert filt.report.active_rows == 1
    rate = squared_distance_rate(Q0, qd, body)
    assert rate == pytest.approx(-eta_d * (d**2 - d_safe**2), rel=1e-5)
    assert filt.report.margin[2] == pytest.approx(d - d_safe)


def test_acceleration_limit_binds_on_a_violated_zone() -> None:
    body = head_first(frame(), 0.45)
    filt = make_filter(d_safe=HEAD_ONLY, eta_d=2.0)
    tick = make_tick(human=pose(body))  # at rest: the demanded push-out is beyond one tick
    qd = filt(tick)
    assert not filt.report.stopped
    assert filt.report.relaxed
    assert_within_limits(qd, tick.qd_previous)
    # As fast outward as the box allows: J_D qd at its maximum over |qd_i| <= step_i.
    p = frame()
    u = (p - body[HEAD]) / np.linalg.norm(p - body[HEAD])
    j_d = 2 * 0.45 * u @ ROBOT.frame_jacobian("ee", Q0)
    best = float(np.abs(j_d) @ STEP)
    assert float(j_d @ qd) == pytest.approx(best, rel=1e-6)
    assert squared_distance_rate(Q0, qd, body) > 0
    # Feeding the command back, the push-out grows tick by tick until it no longer binds.
    rates = [float(j_d @ qd)]
    for _ in range(5):
        tick.qd_previous = qd
        qd = filt(tick)
        rates.append(float(j_d @ qd))
    assert all(b > a for a, b in itertools.pairwise(rates))


# ---------------------------------------------------------------------------------------------
# Tangential motion on the boundary
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("tangent", [(0.0, 0.2, 0.0), (0.0, 0.0, 0.15), (0.0, -0.1, 0.1)])
def test_tangential_motion_on_the_boundary_passes(tangent) -> None:
    body = head_first(frame(), 0.6)  # the end-effector exactly on the head's boundary
    filt = make_filter(d_safe=HEAD_ONLY)
    qd_nom = resolve(tangent)
    qd = filt(make_tick(qd_nominal=qd_nom, v_nominal=tangent, qd_previous=qd_nom, human=pose(body)))
    assert not filt.report.stopped
    assert filt.report.margin[2] == pytest.approx(0.0, abs=1e-12)
    assert filt.report.active_rows == 1  # the row holds with equality, but does not bind
    np.testing.assert_allclose(qd, qd_nom, rtol=0, atol=1e-6)


@pytest.mark.parametrize("v", [(0.1, 0.1, 0.0), (0.05, 0.0, 0.05), (0.2, -0.1, 0.1)])
def test_velocity_into_the_zone_is_cut_to_its_tangential_part(v) -> None:
    v = np.asarray(v)
    body = head_first(frame(), 0.6)  # head on +x: +x is into the zone
    u = np.array([-1.0, 0.0, 0.0])  # outward normal at the end-effector
    jac = ROBOT.frame_jacobian("ee", Q0)
    qd_nom = resolve(v)
    # Closed form: the projection of the nominal onto u.J qd >= 0 in the filter's metric.
    w = jac.T @ jac + FilterConfig().damping * np.eye(7)
    a = jac.T @ u
    w_inv_a = np.linalg.solve(w, a)
    expected = qd_nom - w_inv_a * (a @ qd_nom) / (a @ w_inv_a)
    filt = make_filter(d_safe=HEAD_ONLY)
    qd = filt(make_tick(qd_nominal=qd_nom, v_nominal=v, qd_previous=expected, human=pose(body)))
    assert not filt.report.stopped and filt.report.active_rows == 1
    np.testing.assert_allclose(qd, expected, rtol=0, atol=1e-5)
    ee_velocity = jac @ qd
    assert u @ ee_velocity == pytest.approx(0.0, abs=1e-8)  # nothing into the zone
    tangential = v - (v @ u) * u
    np.testing.assert_allclose(ee_velocity, tangential, atol=1e-3 * np.linalg.norm(v))


# ---------------------------------------------------------------------------------------------
# The stop
# ---------------------------------------------------------------------------------------------


def _moving_tick(human, **kwargs) -> ControlTick:
    return make_tick(qd_nominal=MOVING, qd_previous=MOVING, human=human, **kwargs)


def test_stop_without_any_frame() -> None:
    filt = make_filter()
    tick = _moving_tick(None)
    assert_stop(filt, tick, filt(tick), reasons.NO_HUMAN_DATA)


def test_stop_when_the_camera_is_covered_and_resume() -> None:
    filt = make_filter()
    filt(_moving_tick(far_person(0.0)))
    assert not filt.report.stopped
    covered = HumanPose(np.full((N_JOINTS, 3), np.nan), np.zeros(N_JOINTS, bool), time=1 / 30, camera_covered=True)
    tick = _moving_tick(covered, time=1 / 30)
    assert_stop(filt, tick, filt(tick), reasons.CAMERA_COVERED)
    tick = _moving_tick(covered, time=1.5 / 30)  # the same frame again: still stopped
    assert_stop(filt, tick, filt(tick), reasons.CAMERA_COVERED)
    qd = filt(_moving_tick(far_person(2 / 30), time=2 / 30))
    assert not filt.report.stopped
    np.testing.assert_allclose(qd, MOVING, atol=1e-6)


@pytest.mark.parametrize("joint", [0, 2, 5, 8])
def test_stop_when_a_joint_is_missing(joint) -> None:
    filt = make_filter()
    valid = np.ones(N_JOINTS, bool)
    valid[joint] = False
    tick = _moving_tick(pose(STANDING + np.array([2.5, 0.0, -0.8]), valid=valid))
    assert_stop(filt, tick, filt(tick), reasons.HUMAN_JOINTS_MISSING)


def test_stop_on_a_skeleton_jump_and_recover_on_a_new_track() -> None:
    filt = make_filter()
    base = STANDING + np.array([2.0, 0.0, -0.8])
    filt(_moving_tick(pose(base, 0.0)))
    assert not filt.report.stopped
    # A small step is a person moving: accepted.
    filt(_moving_tick(pose(base + np.array([0.1, 0.0, 0.0]), 1 / 30), time=1 / 30))
    assert not filt.report.stopped
    jumped = base + np.array([0.6, 0.0, 0.0])
    n = filt.config.max_rejected_frames
    for k in range(2, 2 + n):
        tick = _moving_tick(pose(jumped, k / 30), time=k / 30)
        assert_stop(filt, tick, filt(tick), reasons.HUMAN_IMPLAUSIBLE)
    # One implausible frame more: it is a new track, not a glitch.
    qd = filt(_moving_tick(pose(jumped, (2 + n) / 30), time=(2 + n) / 30))
    assert not filt.report.stopped, filt.report.summary()
    np.testing.assert_allclose(qd, MOVING, atol=1e-6)


def test_a_single_glitch_frame_is_rejected_and_the_track_continues() -> None:
    filt = make_filter()
    base = STANDING + np.array([2.0, 0.0, -0.8])
    filt(_moving_tick(pose(base, 0.0)))
    tick = _moving_tick(pose(base + np.array([0.0, 0.5, 0.0]), 1 / 30), time=1 / 30)
    assert_stop(filt, tick, filt(tick), reasons.HUMAN_IMPLAUSIBLE)
    filt(_moving_tick(pose(base, 2 / 30), time=2 / 30))
    assert not filt.report.stopped


def test_stop_on_stale_frames() -> None:
    filt = make_filter()
    age = filt.config.max_frame_age
    filt(_moving_tick(far_person(0.0)))
    filt(_moving_tick(far_person(0.0), time=0.9 * age))
    assert not filt.report.stopped
    tick = _moving_tick(far_person(0.0), time=age + 0.01)
    assert_stop(filt, tick, filt(tick), reasons.HUMAN_STALE)
    filt(_moving_tick(far_person(age + 0.01), time=age + 0.02))
    assert not filt.report.stopped


class _RaisingPredictor:
    history_length, horizon, rate_hz = 5, 5, 30.0

    def __init__(self) -> None:
        self.broken = True

    def predict(self, history, mask=None, *, made_at=0.0):
        if self.broken:
            raise RuntimeError("the network is gone")
        return ZeroVelocityPredictor(self.horizon, history_length=self.history_length).predict(
            history, mask, made_at=made_at
        )


class _NaNPredictor:
    history_length, horizon, rate_hz = 5, 5, 30.0

    def __init__(self, what: str) -> None:
        self.what = what

    def predict(self, history, mask=None, *, made_at=0.0):
        mean = np.repeat(np.asarray(history)[-1:], self.horizon, axis=0)
        sigma = np.zeros((self.horizon, N_JOINTS))
        if self.what == "mean":
            mean[3, HEAD] = np.nan
        elif self.what == "sigma":
            sigma[2, 4] = np.inf
        elif self.what == "flat mean":  # one pose, not a forecast: broadcasting it must not pass
            mean = mean[0]
        else:  # "short sigma"
            sigma = sigma[:-1]
        return SimpleNamespace(mean=mean, point_sigma=sigma, made_at=made_at, horizon_s=self.horizon / 30, rate_hz=30.0)


def test_stop_when_the_predictor_raises_and_resume() -> None:
    predictor = _RaisingPredictor()
    filt = make_filter(predictor)
    tick = _moving_tick(far_person(0.0))
    assert_stop(filt, tick, filt(tick), reasons.PREDICTOR_FAILED)
    assert "the network is gone" in filt.report.reason
    predictor.broken = False
    filt(_moving_tick(far_person(1 / 30), time=1 / 30))
    assert not filt.report.stopped, filt.report.summary()


@pytest.mark.parametrize("what", ["mean", "sigma", "flat mean", "short sigma"])
def test_stop_when_the_predictor_returns_nan_or_wrong_shapes(what) -> None:
    filt = make_filter(_NaNPredictor(what), k_sigma=1.0)
    tick = _moving_tick(far_person(0.0))
    assert_stop(filt, tick, filt(tick), reasons.PREDICTOR_FAILED)
    if what in ("flat mean", "short sigma"):
        assert "are not (H, 9, 3) and (H, 9)" in filt.report.reason


def test_stop_when_the_prediction_runs_out() -> None:
    predictor = ZeroVelocityPredictor(horizon=3)  # 0.1 s ahead, less than max_frame_age
    filt = make_filter(predictor)
    filt(_moving_tick(far_person(0.0)))
    assert not filt.report.stopped
    tick = _moving_tick(far_person(0.0), time=0.15)
    assert_stop(filt, tick, filt(tick), reasons.PREDICTION_STALE)


def test_stop_when_q_is_outside_its_range_pulls_it_back() -> None:
    filt = make_filter()
    q = Q0.copy()
    q[0] = LIM.q_max[0] + 0.1
    q[3] = LIM.q_min[3] - 0.05
    prev = np.zeros(7)
    outside = [0.1, 0.05]
    for k in range(1500):
        tick = make_tick(q=q, qd_previous=prev, human=far_person(math.floor(k * DT * 30) / 30), time=k * DT)
        qd = filt(tick)
        if max(outside) > RANGE_TOLERANCE:  # a clear excursion stops; a small one only pulls back
            assert filt.report.stopped and filt.report.reason.startswith(reasons.ROBOT_OUT_OF_LIMITS)
            assert (qd[[1, 2, 4, 5, 6]] == 0).all()
        else:
            assert not filt.report.stopped, filt.report.reason
        assert_within_limits(qd, prev)
        assert qd[0] <= 0 and qd[3] >= 0  # never further out
        q = q + qd * DT
        prev = qd
        now = [q[0] - LIM.q_max[0], LIM.q_min[3] - q[3]]
        assert now[0] < outside[0] + 1e-15 and now[1] < outside[1] + 1e-15
        outside = now
    # Back most of the way (the range bound eta (q_max - q) is approached exponentially).
    assert outside[0] < 0.03 and outside[1] < 0.015


def test_stop_out_of_range_while_moving_outwards_turns_back() -> None:
    filt = make_filter()
    q = Q0.copy()
    q[5] = LIM.q_max[5] + 2 * RANGE_TOLERANCE
    prev = np.zeros(7)
    prev[5] = 0.5  # still moving further out
    tick = make_tick(q=q, qd_previous=prev, human=far_person())
    qd = filt(tick)
    assert filt.report.reason.startswith(reasons.ROBOT_OUT_OF_LIMITS)
    assert_within_limits(qd, prev)
    assert qd[5] == pytest.approx(prev[5] - STEP[5])  # the hardest braking allowed


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_stop_when_q_is_not_finite(bad) -> None:
    filt = make_filter()
    q = Q0.copy()
    q[2] = bad
    tick = _moving_tick(far_person(), q=q)
    assert_stop(filt, tick, filt(tick), reasons.ROBOT_STATE_NOT_FINITE)


@pytest.mark.parametrize("where", ["qd_nominal", "v_nominal"])
@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_stop_when_the_nominal_is_not_finite(where, bad) -> None:
    filt = make_filter()
    tick = _moving_tick(far_person())
    if where == "qd_nominal":
        tick.qd_nominal = MOVING.copy()
        tick.qd_nominal[4] = bad
    else:
        tick.v_nominal = np.array([0.1, bad, 0.0])
    assert_stop(filt, tick, filt(tick), reasons.NOMINAL_NOT_FINITE)


def test_stop_when_three_entities_are_boxed_in() -> None:
    """Thesis 6.3.3: with joints 5 and 6 as entities too and the head between them and the
    end-effector, no joint velocity moves all three out: the QP is infeasible."""
    entities = ("ee", "joint6", "joint5")
    centre = (frame("ee") + frame("joint5")) / 2
    body = head_first(centre, 0.0, (1.0, 0.0, 0.0))  # the head point right between them
    filt = make_filter(d_safe=HEAD_ONLY, entities=entities, on_infeasible="stop")
    tick = _moving_tick(pose(body))
    assert_stop(filt, tick, filt(tick), reasons.QP_INFEASIBLE)
    assert filt.report.solver_status.endswith("INFEASIBLE")
    # The conflict names the rows that cannot hold and the bounds the relaxed command meets.
    conflict = filt.report.conflict
    assert {r["entity"] for r in conflict["rows"]} <= set(entities) and conflict["rows"]
    assert all(r["region"] == "head" and r["slack"] > 0 for r in conflict["rows"])
    assert conflict["limits"] and all(" (" in name for name in conflict["limits"])


@pytest.mark.parametrize("mode", ["relax", "stop"])
def test_contradictory_rows_relax_within_the_limits_or_stop(monkeypatch, mode) -> None:
    filt = make_filter(on_infeasible=mode)
    build = filt.build_problem

    def contradictory(*args, **kwargs) -> FilterProblem:
        p = build(*args, **kwargs)
        rows = np.zeros((2, 7))
        rows[0, 1], rows[1, 1] = 1.0, -1.0  # qd_2 <= -0.001 and qd_2 >= 0.001
        return FilterProblem(
            P=p.P, c=p.c, G=np.vstack((p.G, rows)), h=np.concatenate((p.h, [-1e-3, -1e-3])),
            lower=p.lower, upper=p.upper, row_names=(*p.row_names, "a", "b"),
        )

    monkeypatch.setattr(filt, "build_problem", contradictory)
    tick = _moving_tick(far_person())
    qd = filt(tick)
    if mode == "stop":
        assert_stop(filt, tick, qd, reasons.QP_INFEASIBLE)
        return
    report = filt.report
    assert report.status == "relaxed" and report.reason.startswith(reasons.QP_INFEASIBLE)
    assert_within_limits(qd, tick.qd_previous)
    # Row a holds; row b (qd_2 >= 0.001) is broken by the least the acceleration limit allows:
    # joint 2 at its upper acceleration bound exactly, the other joints on the nominal.
    upper_2 = MOVING[1] + STEP[1]
    assert qd[1] == pytest.approx(upper_2, abs=1e-9)
    assert set(report.slack) == {"b"}
    assert report.slack["b"] == pytest.approx(1e-3 - upper_2, abs=1e-8)
    assert report.conflict["limits"] == ["joint2 upper (acceleration)"]
    np.testing.assert_allclose(np.delete(qd, 1), np.delete(MOVING, 1), atol=1e-6)


@pytest.mark.parametrize("backend", BACKENDS)
def test_qp_solver_reports_infeasible_without_garbage(backend) -> None:
    g = np.array([[1.0, 0.0], [-1.0, 0.0]])
    problem = FilterProblem(P=np.eye(2), c=np.zeros(2), G=g, h=np.array([-1.0, -1.0]),
                            lower=np.full(2, -5.0), upper=np.full(2, 5.0))
    solution = QPSolver(backend).solve(problem)
    assert not solution.found and np.isnan(solution.x).all()
    assert solution.status == "infeasible"


def test_a_cold_solver_at_its_iteration_limit_does_not_stop_the_robot() -> None:
    """The hard solve runs out of iterations on a problem that has a solution: the relaxed
    problem finds that out and its solution, which keeps every row, is sent."""
    filt = make_filter(d_safe=HEAD_ONLY)
    filt.solver = QPSolver("piqp", max_iter=1)  # an interior point started cold
    body = head_first(frame(), 0.62)  # just outside the zone, the nominal heading into it
    tick = make_tick(qd_nominal=resolve([-0.3, 0.0, 0.0]), human=pose(body))
    qd = filt(tick)
    assert filt.report.status == "ok" and filt.report.solver_status == "PIQP_MAX_ITER_REACHED"
    problem = filt.build_problem(filt.state_at(tick))
    assert problem.violation(qd) <= 1e-6


def test_stop_when_the_relaxed_problem_fails_too() -> None:
    filt = make_filter(d_safe=HEAD_ONLY)
    filt.solver = QPSolver(max_iter=1)
    filt.relaxation._worst = QPSolver(max_iter=1)
    tick = make_tick(qd_nominal=resolve([-0.3, 0.0, 0.0]), human=pose(head_first(frame(), 0.62)))
    assert_stop(filt, tick, filt(tick), reasons.SOLVER_FAILED)


def test_stop_on_the_solve_time_limit() -> None:
    filt = make_filter(d_safe=HEAD_ONLY, solve_timeout=1e-12)
    tick = _moving_tick(pose(head_first(frame(), 0.5)))
    assert_stop(filt, tick, filt(tick), reasons.SOLVER_TIMEOUT)


def test_stop_when_the_filter_itself_fails(monkeypatch) -> None:
    filt = make_filter()

    def broken(*args, **kwargs):
        raise ZeroDivisionError("a bug")

    monkeypatch.setattr(filt, "build_problem", broken)
    tick = _moving_tick(far_person())
    assert_stop(filt, tick, filt(tick), reasons.FILTER_ERROR)


def test_a_stop_brings_the_joints_to_rest_within_the_deceleration_time() -> None:
    filt = make_filter()
    covered = HumanPose(np.full((N_JOINTS, 3), np.nan), np.zeros(N_JOINTS, bool), camera_covered=True)
    prev = MOVING.copy()
    ticks = int(np.ceil((np.abs(MOVING) / LIM.qdd_max).max() / DT))
    for k in range(ticks + 1):
        tick = make_tick(qd_nominal=MOVING, qd_previous=prev, human=covered, time=k * DT)
        qd = filt(tick)
        assert_stop(filt, tick, qd, reasons.CAMERA_COVERED)
        prev = qd
    assert (prev == 0).all()


def test_stop_command_is_the_projection_of_zero() -> None:
    lower = np.array([-1.0, 0.2, -0.5, -3.0])
    upper = np.array([1.0, 0.4, -0.1, -2.0])
    np.testing.assert_array_equal(stop_command(lower, upper), [0.0, 0.2, -0.1, -2.0])


# ---------------------------------------------------------------------------------------------
# Properties: whatever comes in, a finite command within the limits comes out
# ---------------------------------------------------------------------------------------------

_BAD = st.sampled_from([math.nan, math.inf, -math.inf])


def _joint_in_range(i: int) -> st.SearchStrategy[float]:
    lo, hi = float(LIM.q_min[i]), float(LIM.q_max[i])
    return st.one_of(st.floats(lo, hi), st.floats(hi - 0.1, hi), st.floats(lo, lo + 0.1))


def _joint_anywhere(i: int) -> st.SearchStrategy[float]:
    lo, hi = float(LIM.q_min[i]), float(LIM.q_max[i])
    return st.one_of(_joint_in_range(i), st.floats(lo - 1.0, hi + 1.0), st.floats(-1e9, 1e9), _BAD)


_Q = st.one_of(
    st.tuples(*(_joint_in_range(i) for i in range(7))),  # in range, often near an end
    st.tuples(*(_joint_anywhere(i) for i in range(7))),  # out of range, huge, not finite
).map(np.array)
_QD_PREV = st.tuples(*(st.floats(-float(m), float(m)) for m in LIM.qd_max)).map(np.array)
_NUMBER = st.one_of(st.floats(-3.0, 3.0), st.floats(allow_nan=True, allow_infinity=True), st.just(1e300))
_NOMINAL = st.one_of(
    st.lists(st.floats(-3.0, 3.0), min_size=7, max_size=7), st.lists(_NUMBER, min_size=7, max_size=7)
).map(np.array)
_V = st.one_of(
    st.none(), st.lists(st.floats(-1.0, 1.0), min_size=3, max_size=3).map(np.array),
    st.lists(_NUMBER, min_size=3, max_size=3).map(np.array),
)


@st.composite
def _human(draw) -> HumanPose | None:
    kind = draw(st.sampled_from(["none", "covered", "body", "body", "body", "body"]))
    if kind == "none":
        return None
    if kind == "covered":
        return HumanPose(np.full((N_JOINTS, 3), np.nan), np.zeros(N_JOINTS, bool), camera_covered=True)
    centre = np.array([draw(st.floats(-1.5, 1.5)) for _ in range(3)])
    body = frame() + centre + (STANDING - STANDING[TORSO])
    noise = draw(st.floats(0.0, 0.3))
    seed = draw(st.integers(0, 2**16))
    body = body + np.random.default_rng(seed).normal(0.0, noise, body.shape)
    for _ in range(draw(st.integers(0, 3))):  # coincident joints
        a, b = draw(st.integers(0, 8)), draw(st.integers(0, 8))
        body[a] = body[b]
    if draw(st.booleans()):  # a degenerate torso triangle (collinear or a point)
        t = draw(st.floats(-1.0, 2.0))
        body[TORSO] = body[L_SHOULDER] + t * (body[R_SHOULDER] - body[L_SHOULDER])
    if draw(st.booleans()):  # the robot point on the person
        body[draw(st.integers(0, 8))] = frame()
    valid = np.ones(N_JOINTS, bool)
    lost = draw(st.one_of(st.just([]), st.lists(st.integers(0, 8), max_size=2)))
    for j in lost:
        body[j] = draw(_BAD)
        valid[j] = draw(st.booleans())
    return HumanPose(body, valid)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    q=_Q, prev=_QD_PREV, nominal=_NOMINAL, v=_V, humans=st.lists(_human(), min_size=1, max_size=3),
    config=st.sampled_from(
        [
            {},
            {"d_safe": HEAD_ONLY, "eta_d": 5.0},
            {"jacobians": 1, "entities": ("ee", "joint6")},
            {"use_zeta": True, "entities": ("ee", "joint5", "hand")},
            {"objective": "thesis", "d_safe": {"arms": 1.0, "torso": 1.0, "head": 1.0}},
            {"on_infeasible": "stop", "entities": ("ee", "joint6", "joint5")},
            {"on_infeasible": "stop", "jacobians": 1, "solver": "daqp"},
            {"solver": "daqp", "entities": ("ee", "joint6", "panda_link4"), "d_safe": {"arms": 0.6, "torso": 0.8, "head": 1.0}},
        ]
    ),
)
def test_property_command_is_finite_and_within_the_limits(q, prev, nominal, v, humans, config) -> None:
    filt = make_filter(**config)
    in_range = bool(np.isfinite(q).all() and (q >= LIM.q_min).all() and (q <= LIM.q_max).all())
    for k, human in enumerate(humans):
        if human is not None:
            human = HumanPose(human.positions, human.valid, time=k / 30, camera_covered=human.camera_covered)
        tick = make_tick(q=q, qd_nominal=nominal, v_nominal=v, qd_previous=prev, human=human, time=k / 30)
        qd = filt(tick)  # never raises
        assert not filt.report.reason.startswith(reasons.FILTER_ERROR), filt.report.reason
        assert_within_limits(qd, prev)
        if in_range:
            # Never further past a range bound: each joint meets eta (q_lim - q), or brakes
            # towards it as hard as the acceleration limit allows.
            gain = filt.config.joint_range_gain
            assert (qd <= np.maximum(gain * (LIM.q_max - q), prev - STEP) + TOL).all()
            assert (qd >= np.minimum(gain * (LIM.q_min - q), prev + STEP) - TOL).all()
        out_of_range = bool(np.isfinite(q).all()) and not in_range
        if filt.report.stopped and not out_of_range:  # a stop only brakes (out of range: returns)
            assert (np.abs(qd) <= np.abs(prev) + TOL).all() and (qd * prev >= 0).all()
        prev = qd


def test_a_fast_joint_near_its_range_bound_brakes_instead_of_following_the_nominal() -> None:
    """Joint 4 at 2.0 rad/s, 0.05 rad before its upper bound, with a nominal asking for more.
    The range bound (0.05 rad/s) cannot be met in one tick: the command must brake as hard as
    allowed, not keep accelerating towards the bound."""
    q = Q0.copy()
    q[3] = LIM.q_max[3] - 0.05
    prev = np.zeros(7)
    prev[3] = 2.0
    nominal = prev.copy()
    nominal[3] = LIM.qd_max[3]
    filt = make_filter()
    qd = filt(make_tick(q=q, qd_nominal=nominal, qd_previous=prev, human=far_person()))
    assert not filt.report.stopped
    assert qd[3] == pytest.approx(prev[3] - STEP[3])


# ---------------------------------------------------------------------------------------------
# Options: 1 vs 3 Jacobians, several entities, zeta, K_sigma
# ---------------------------------------------------------------------------------------------


def test_row_counts_and_names_for_one_and_three_jacobians() -> None:
    body = pose(head_first(frame(), 0.45, (1.0, 0.2, 0.0)))
    entities = ("ee", "joint6")
    three = make_filter(jacobians=3, entities=entities)
    one = make_filter(jacobians=1, entities=entities)
    obstacle = SkeletonObstacle(body.positions, d_safe_region=[0.4, 0.5, 0.6])
    p3 = three.build_problem(three.state_at(make_tick(human=body)))
    p1 = one.build_problem(one.state_at(make_tick(human=body)))
    assert p3.G.shape == (2 * 3 + 2, 7) and p1.G.shape == (2 + 2, 7)
    assert p3.row_names == (
        "human:ee:arms", "human:ee:torso", "human:ee:head",
        "human:joint6:arms", "human:joint6:torso", "human:joint6:head", "floor:ee", "floor:joint6",
    )
    # The one-Jacobian row of each entity is the three-Jacobian row of its most critical region.
    margins = obstacle.query(np.stack([frame(e) for e in entities])).margin
    for i, entity in enumerate(entities):
        region = ("arms", "torso", "head")[int(np.argmin(margins[i]))]
        assert p1.row_names[i] == f"human:{entity}:{region}"
        k = p3.row_names.index(f"human:{entity}:{region}")
        np.testing.assert_allclose(p1.G[i], p3.G[k])
        assert p1.h[i] == pytest.approx(p3.h[k])


@pytest.mark.parametrize("eta_d", [0.5, 2.0])
def test_one_and_three_jacobians_agree_with_one_region(eta_d) -> None:
    body = pose(head_first(frame(), 0.45, (1.0, -0.3, 0.4)))
    commands = []
    for jacobians in (1, 3):
        filt = make_filter(jacobians=jacobians, d_safe=HEAD_ONLY, eta_d=eta_d)
        commands.append(settle(filt, make_tick(human=body)))
    np.testing.assert_allclose(commands[0], commands[1], atol=1e-6)


def _simulate(filt: VFIController, frames: np.ndarray, seconds: float, nominal=None, q0=Q0, dt: float = 0.002):
    """Kinematic closed loop: ``q += qd dt``, a 30 Hz camera on ``frames`` (the last held)."""
    q, prev = np.array(q0, float), np.zeros(7)
    margins, commands = [], []
    for i in range(round(seconds / dt)):
        t = i * dt
        k = math.floor(t * 30 + 1e-9)
        human = HumanPose(frames[min(k, len(frames) - 1)], time=k / 30)
        qd = filt(make_tick(q=q, qd_nominal=nominal, qd_previous=prev, human=human, time=t, dt=dt))
        assert not filt.report.stopped, filt.report.reason
        assert_within_limits(qd, prev, dt)
        margins.append(filt.report.margin.copy())
        commands.append(qd)
        q, prev = q + qd * dt, qd
    return q, np.array(margins), np.array(commands)


def test_one_and_three_jacobians_both_clear_every_region_of_a_static_person() -> None:
    body = head_first(frame(), 0.5, (1.0, 0.1, -0.2))
    for jacobians in (1, 3):
        filt = make_filter(jacobians=jacobians, eta_d=2.0, dt=0.002)
        q, margins, _ = _simulate(filt, body[None], 4.0)
        final = SkeletonObstacle(body).region_distances(frame("ee", q))[0] - [0.4, 0.5, 0.6]
        assert (final > -5e-3).all(), (jacobians, final)
        assert margins[0, 2] == pytest.approx(-0.1)


def test_a_second_entity_keeps_its_own_distance() -> None:
    """A head near joint 6 but outside the end-effector's zone: only a filter that has joint 6
    as an entity reacts, and it pushes joint 6 out at the VFI rate."""
    ee, j6 = frame("ee"), frame("joint6")
    away = (j6 - ee) / np.linalg.norm(j6 - ee)
    body = head_first(j6, 0.45, away)
    assert region_distance(Q0, body) > 0.6
    ee_only = make_filter(d_safe=HEAD_ONLY)
    assert (ee_only(make_tick(human=pose(body))) == 0).all() and not ee_only.report.stopped
    both = make_filter(d_safe=HEAD_ONLY, entities=("ee", "joint6"))
    qd = settle(both, make_tick(human=pose(body)))
    assert np.abs(qd).max() > 0.01
    rate = squared_distance_rate(Q0, qd, body, entity="joint6")
    assert rate == pytest.approx(-(0.45**2 - 0.6**2), rel=1e-4)
    d_ee = region_distance(Q0, body)  # the end-effector's own row still holds
    assert squared_distance_rate(Q0, qd, body) >= -(d_ee**2 - 0.6**2) - 1e-6


def _approaching_person() -> np.ndarray:
    ee = frame()
    walk = walking_person(ee[0] + 1.6, ee[0] + 0.45, 1.5) + np.array([0.0, 0.0, ee[2] - STANDING[HEAD, 2]])
    return np.concatenate([walk, np.repeat(walk[-1:], 30, axis=0)])


def test_zeta_reacts_earlier_to_an_approaching_person() -> None:
    frames = _approaching_person()
    results = {}
    for zeta in (False, True):
        filt = make_filter(d_safe=HEAD_ONLY, use_zeta=zeta, dt=0.002)
        _, margins, commands = _simulate(filt, frames, 2.0)
        moving = np.flatnonzero(np.abs(commands).max(axis=1) > 1e-6)
        results[zeta] = (margins[:, 2], moving[0] * 0.002)
    (m_static, start_static), (m_zeta, start_zeta) = results[False], results[True]
    print(f"first motion: zeta off {start_static:.3f} s, on {start_zeta:.3f} s; "
          f"margin at 1.5 s: off {m_static[750]:.3f} m, on {m_zeta[750]:.3f} m")
    assert start_zeta < start_static - 0.3
    assert m_zeta[750] > m_static[750] + 0.1  # the same time after the start
    assert m_static.min() < -0.05  # the static-obstacle assumption lets the person in ...
    assert m_zeta.min() > 0.0  # ... the person's velocity keeps them out


def test_zeta_ignores_the_jump_to_a_new_track() -> None:
    """After a jump accepted as a new track, there is no velocity across the jump."""
    ee = frame()
    filt = make_filter(use_zeta=True)
    first = head_first(ee, 3.0)
    second = head_first(ee, 2.0)  # 1 m nearer in 4 frames: 7.5 m/s if it were a velocity
    filt(make_tick(human=pose(first, 0.0)))
    n = filt.config.max_rejected_frames + 1  # rejected frames, then the new track
    for k in range(1, n + 1):
        qd = filt(make_tick(human=pose(second, k / 30), time=k / 30))
    assert not filt.report.stopped
    assert (qd == 0).all()  # the person 2 m away and still: nothing to do
    # The next frame of the new track gives the person's real (zero) velocity.
    qd = filt(make_tick(human=pose(second, (n + 1) / 30), time=(n + 1) / 30))
    assert not filt.report.stopped and (qd == 0).all()


@pytest.mark.parametrize("sigma_rate", [0.02, 0.05])
def test_larger_k_sigma_keeps_the_robot_further_away(sigma_rate) -> None:
    body = head_first(frame(), 0.59)
    finals = []
    for k_sigma in (0.0, 1.0, 2.0):
        predictor = ZeroVelocityPredictor(sigma_rate=sigma_rate)
        filt = make_filter(predictor, d_safe=HEAD_ONLY, k_sigma=k_sigma, eta_d=2.0, dt=0.002)
        q, _, _ = _simulate(filt, body[None], 3.0)
        finals.append(region_distance(q, body))
        # Where it settles: d_safe + K_sigma * point_sigma of the last forecast frame.
        expected = 0.6 + k_sigma * math.sqrt(3) * sigma_rate * predictor.horizon / predictor.rate_hz
        assert finals[-1] == pytest.approx(expected, abs=5e-3)
    assert finals[0] < finals[1] < finals[2]


def test_filter_reset_after_the_clock_goes_back() -> None:
    """A new episode restarting the clock (an env reset without the wrapper's) starts afresh:
    the new person is not compared with the old one."""
    filt = make_filter()
    for k in range(10):
        filt(make_tick(human=far_person(k / 30), time=k / 30))
    elsewhere = pose(STANDING + np.array([-2.0, 2.0, -0.8]), 0.0)
    qd = filt(make_tick(qd_nominal=MOVING, qd_previous=MOVING, human=elsewhere, time=0.0))
    assert not filt.report.stopped, filt.report.summary()
    np.testing.assert_allclose(qd, MOVING, atol=1e-6)


def test_config_rejects_bad_values() -> None:
    for bad in (
        {"jacobians": 2}, {"objective": "fast"}, {"eta_d": 0.0}, {"k_sigma": -1.0}, {"damping": math.nan},
        {"d_safe": {"arms": 0.0, "torso": 0.0, "head": 0.0}}, {"entities": ("ee", "ee")}, {"entities": ("elbow",)},
    ):
        with pytest.raises(ValueError):
            FilterConfig(**bad)


def test_the_gates_jump_is_numpys_mean_joint_distance() -> None:
    """The gate's jump, in plain floats, rounds as ``np.linalg.norm(a - b, axis=1).mean()``:
    a jump at the threshold decides the same either way."""
    from hri_gym.safety.frames import _mean_distance

    rng = np.random.default_rng(7)
    for _ in range(2000):
        a = rng.normal(size=(N_JOINTS, 3))
        b = a + rng.normal(size=(N_JOINTS, 3)) * rng.uniform(0.001, 0.3)
        assert _mean_distance(a.tolist(), b.tolist()) == float(np.linalg.norm(a - b, axis=1).mean())
