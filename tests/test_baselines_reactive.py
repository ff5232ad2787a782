"""The classic reactive baselines (potential field, speed and separation monitoring, no filter):
each behaves as its definition says on hand-made scenes, stops on bad input, and runs in the
environments behind the same interface as the VFI filter."""

from __future__ import annotations

import itertools

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from people import STANDING

import hri_gym  # noqa: F401
from baselines import (
    METHODS,
    PROTECTIVE_STOP,
    NoFilter,
    PotentialField,
    PotentialFieldConfig,
    PotentialFieldController,
    SeparationConfig,
    SeparationMonitoringController,
    SpeedSeparationMonitoring,
    repulsion,
    wrap,
)
from hri_gym.envs.static_target_v0 import StaticTargetEnv
from hri_gym.humans import ArrayHuman
from hri_gym.humans.skeleton import HEAD, N_JOINTS, HumanPose
from hri_gym.robot.model import RobotModel
from hri_gym.safety import reasons
from hri_gym.safety.qp import stop_command
from hri_gym.safety.tick import ControlTick

ROBOT = RobotModel.panda()
Q = ROBOT.q_home.copy()
EE = ROBOT.frame_position("ee", Q)
J = ROBOT.frame_jacobian("ee", Q)
HEAD_ONLY = {"arms": 0.0, "torso": 0.0, "head": 0.6}
AWAY = np.array([0.0, 1.0, 0.0])  # the person stands to the robot's left (+y) of the end-effector


def head_at(point: np.ndarray, time: float = 0.0) -> HumanPose:
    """A standing person whose head is at ``point``: at the head's height its closest place to
    the end-effector is the head itself (the neck hangs below it)."""
    return HumanPose(STANDING - STANDING[HEAD] + point, time=time)


def person_at(distance: float, time: float = 0.0) -> HumanPose:
    return head_at(EE + distance * AWAY, time)


def tick(human: HumanPose | None, nominal: np.ndarray, time: float = 0.0, previous=None) -> ControlTick:
    t = ControlTick(0.001)
    t.time = time
    t.q = Q.copy()
    t.qd = np.zeros(7)
    t.qd_nominal = np.asarray(nominal, dtype=float)
    t.qd_previous = np.zeros(7) if previous is None else np.asarray(previous, dtype=float)
    t.human = human
    return t


def joint_velocity_for(v: np.ndarray) -> np.ndarray:
    return J.T @ np.linalg.solve(J @ J.T, v)


# ---------------------------------------------------------------------------------------------
# Potential field
# ---------------------------------------------------------------------------------------------


def test_repulsion_follows_khatibs_law() -> None:
    cfg = PotentialFieldConfig(influence=0.25, balance_speed=0.5, max_speed=1.5)
    n = np.array([0.0, 0.6, 0.8])
    assert np.array_equal(repulsion(0.85, n, 0.6, cfg), np.zeros(3))  # at the influence distance
    assert np.array_equal(repulsion(2.0, n, 0.6, cfg), np.zeros(3))
    at_boundary = repulsion(0.6, n, 0.6, cfg)
    assert np.linalg.norm(at_boundary) == pytest.approx(0.5)  # balances the fastest nominal
    assert np.allclose(at_boundary / np.linalg.norm(at_boundary), n)
    speeds = [np.linalg.norm(repulsion(d, n, 0.6, cfg)) for d in np.linspace(0.3, 0.85, 30)]
    assert all(a >= b for a, b in itertools.pairwise(speeds))  # stronger when nearer
    assert np.linalg.norm(repulsion(0.01, n, 0.6, cfg)) == pytest.approx(1.5)  # capped


def test_potential_field_leaves_a_far_person_alone() -> None:
    ctl = PotentialFieldController(ROBOT, HEAD_ONLY, dt=1.0)
    nominal = joint_velocity_for(np.array([0.1, 0.0, 0.0]))
    out = ctl(tick(person_at(1.5), nominal))
    assert not ctl.report.stopped
    assert np.array_equal(out, nominal)
    assert ctl.report.margin[2] == pytest.approx(0.9, abs=1e-9)


def test_potential_field_pushes_away_from_a_near_person() -> None:
    ctl = PotentialFieldController(ROBOT, HEAD_ONLY, dt=1.0)  # dt = 1 s: no acceleration clipping
    out = ctl(tick(person_at(0.45), np.zeros(7)))
    v = J @ out
    assert not ctl.report.stopped
    assert v @ -AWAY > 0.5  # away from the head, faster than the nominal speed bound
    assert np.linalg.norm(v - (v @ -AWAY) * -AWAY) < 0.1 * np.linalg.norm(v)  # and mostly straight away
    # A nominal straight at the person is turned back inside the safe distance.
    towards = joint_velocity_for(0.5 * AWAY)
    assert (J @ ctl(tick(person_at(0.5, time=1.0), towards, time=1.0))) @ AWAY < 0


def test_potential_field_keeps_a_still_person_out_in_the_env() -> None:
    target = np.array([0.5, 0.0, 0.5])
    body = head_at(target + 0.45 * AWAY).positions  # 0.45 m from the target, inside 0.6 m
    env = PotentialField(StaticTargetEnv(human=ArrayHuman(body[None]), target=target, d_safe=HEAD_ONLY, control_hz=500))
    _, info = env.reset(seed=0)
    assert info["distance"]["head"] == pytest.approx(0.45, abs=1e-3)
    head = []
    for _ in range(150):  # 3 s; the policy keeps asking for the target
        v = 2.0 * (info["target"] - info["ee_position"])
        _, _, _, _, info = env.step(np.clip(v, -0.5, 0.5))
        head.append(info["distance"]["head"])
    assert min(head[-50:]) > 0.6  # pushed out of the safe distance and held there
    assert max(head) < 0.85  # no further than the field reaches
    assert info["safety_filter"]["stopped_ticks"] == 0


# ---------------------------------------------------------------------------------------------
# Speed and separation monitoring
# ---------------------------------------------------------------------------------------------


def test_protective_distance_and_allowed_speed_are_inverse() -> None:
    cfg = SeparationConfig(human_speed=1.6, reaction_time=0.1, deceleration=2.0, uncertainty=0.05)
    assert cfg.protective_distance(0.0) == pytest.approx(1.6 * 0.1 + 0.05)
    # v_h (T_r + v/a) + v T_r + v^2 / (2a) + Z at v = 0.5 m/s
    assert cfg.protective_distance(0.5) == pytest.approx(1.6 * (0.1 + 0.25) + 0.05 + 0.0625 + 0.05)
    for s in (0.25, 0.5, 1.0, 2.0):
        assert cfg.protective_distance(cfg.allowed_speed(s)) == pytest.approx(s)
    assert cfg.allowed_speed(cfg.protective_distance(0.0)) == 0.0
    assert cfg.allowed_speed(0.0) == 0.0
    with pytest.raises(ValueError, match="deceleration"):
        SeparationConfig(deceleration=0.0)


def test_separation_monitor_slows_then_stops_and_resumes_with_hysteresis() -> None:
    cfg = SeparationConfig()
    ctl = SeparationMonitoringController(ROBOT, HEAD_ONLY, dt=1.0, config=cfg)
    ctl.person.gate.max_jump = 10.0  # the person teleports between the test's distances
    v_nom = np.array([0.3, 0.0, 0.0])
    nominal = joint_velocity_for(v_nom)
    stop_at = cfg.protective_distance(0.0)
    t = 0.0

    def at(separation: float) -> np.ndarray:
        nonlocal t
        t += 0.04
        return ctl(tick(person_at(0.6 + separation, time=t), nominal, time=t, previous=nominal))

    far = cfg.protective_distance(0.3) + 0.1
    assert np.array_equal(at(far), nominal) and not ctl.report.stopped  # far: full speed
    mid = 0.5 * (stop_at + cfg.protective_distance(0.3))
    out = at(mid)
    assert not ctl.report.stopped
    assert np.linalg.norm(J @ out) == pytest.approx(cfg.allowed_speed(mid), rel=1e-6)  # slowed
    assert np.allclose(out / np.linalg.norm(out), nominal / np.linalg.norm(nominal))  # same path
    out = at(stop_at - 0.01)
    assert ctl.report.stopped and ctl.report.reason.startswith(PROTECTIVE_STOP)
    assert np.array_equal(out, guard_stop(ctl, ctl.state.q, nominal))
    at(stop_at + 0.5 * cfg.resume_margin)  # left the stop distance but not by the margin
    assert ctl.report.stopped
    out = at(stop_at + 2 * cfg.resume_margin)  # clearly away: moves again (slowly, this near)
    assert not ctl.report.stopped
    assert np.linalg.norm(J @ out) == pytest.approx(cfg.allowed_speed(stop_at + 2 * cfg.resume_margin), rel=1e-6)


def test_separation_monitoring_stops_while_the_person_is_near_and_resumes_in_the_env() -> None:
    target = np.array([0.5, 0.0, 0.5])
    cfg = SeparationConfig()
    near = head_at(target + (0.6 + cfg.protective_distance(0.0) - 0.05) * AWAY).positions
    far = head_at(target + 2.5 * AWAY).positions
    frames = np.stack([near] * 60 + [far] * 60)  # near for 2 s, then gone
    env = SpeedSeparationMonitoring(
        StaticTargetEnv(human=ArrayHuman(frames), target=target, d_safe=HEAD_ONLY, control_hz=500)
    )
    _, info = env.reset(seed=0)
    start = info["ee_position"].copy()
    action = np.array([0.1, 0.0, 0.0])  # the policy wants to move away along x
    moved, stopped = [], []
    for _ in range(150):
        _obs, _, _, _, info = env.step(action)
        moved.append(float(np.linalg.norm(info["ee_position"] - start)))
        stopped.append(info["safety_filter"]["stopped_ticks"])
    assert moved[90] < 1e-3  # held still while the person stood near (until 2 s)
    assert all(s == 10 for s in stopped[1:95])  # every tick a protective stop
    assert info["safety_filter"]["status"] == "ok"
    assert moved[-1] > 0.05  # and moving again once they left
    assert stopped[-1] == 0


@pytest.mark.parametrize("direction", [(1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, 0, 1)])
def test_the_monitors_braking_assumption_holds_for_the_simulated_panda(direction) -> None:
    """The protective distance counts on ``v^2 / (2 a)`` of braking: the simulated robot, each
    joint braking at its acceleration limit, must stop within that."""
    env = StaticTargetEnv(human="out_of_reach", control_hz=500)
    env.reset(seed=0)
    v = 0.5 * np.array(direction, dtype=float)
    for _ in range(15):  # up to speed
        env.step(v)
    lim = env.limits
    env.set_tick_controller(
        lambda t: stop_command(t.qd_previous - lim.qdd_max * t.dt, t.qd_previous + lim.qdd_max * t.dt)
    )
    start = env.ee_position
    travelled = 0.0
    for _ in range(25):
        env.step(v)
        travelled = max(travelled, float(np.linalg.norm(env.ee_position - start)))
    assert np.linalg.norm(env.qd) < 1e-3  # stopped
    assert travelled <= 0.5**2 / (2 * SeparationConfig().deceleration)


# ---------------------------------------------------------------------------------------------
# Shared behaviour: bad input stops, the interface matches the VFI filter's
# ---------------------------------------------------------------------------------------------

CONTROLLERS = [PotentialFieldController, SeparationMonitoringController]


def guard_stop(ctl, q: np.ndarray, previous: np.ndarray) -> np.ndarray:
    """The stop command the shared guard sends: within every limit (the range limits too)
    where ``q`` is known, within the velocity and acceleration limits where it is not."""
    physical, full = ctl.bounds(np.nan_to_num(q, posinf=0.0, neginf=0.0), previous)
    bounds = full if np.isfinite(q).all() else physical
    return stop_command(bounds.lower, bounds.upper)


@pytest.mark.parametrize("cls", CONTROLLERS)
def test_bad_input_stops_the_robot(cls) -> None:
    ctl = cls(ROBOT, HEAD_ONLY, dt=0.001)
    moving = joint_velocity_for(np.array([0.2, 0.0, 0.0]))

    def check(t: ControlTick, reason: str) -> None:
        out = ctl(t)
        assert ctl.report.stopped and ctl.report.reason.startswith(reason), ctl.report.reason
        assert np.array_equal(out, guard_stop(ctl, t.q, t.qd_previous))

    check(tick(None, moving, previous=moving), reasons.NO_HUMAN_DATA)
    covered = HumanPose(np.full((N_JOINTS, 3), np.nan), np.zeros(N_JOINTS, bool), time=0.1, camera_covered=True)
    check(tick(covered, moving, time=0.1, previous=moving), reasons.CAMERA_COVERED)
    ctl.reset()
    lost = person_at(1.5, time=0.2).positions.copy()
    lost[HEAD] = np.nan
    check(tick(HumanPose(lost, np.isfinite(lost).all(axis=1), time=0.2), moving, time=0.2, previous=moving), reasons.HUMAN_JOINTS_MISSING)
    ctl.reset()
    ctl(tick(person_at(1.5, time=0.0), moving, time=0.0))
    assert not ctl.report.stopped
    check(tick(person_at(1.5, time=0.0), moving, time=0.5, previous=moving), reasons.HUMAN_STALE)  # no new frame for 0.5 s
    check(tick(person_at(1.5, time=0.5), np.full(7, np.nan), time=0.5, previous=moving), reasons.NOMINAL_NOT_FINITE)
    bad_q = tick(person_at(1.5, time=0.6), moving, time=0.6, previous=moving)
    bad_q.q = np.full(7, np.inf)
    check(bad_q, reasons.ROBOT_STATE_NOT_FINITE)
    # A jump of the whole skeleton by a metre between frames is implausible.
    ctl.reset()
    ctl(tick(person_at(1.5, time=0.0), moving, time=0.0))
    check(tick(person_at(2.6, time=1 / 30), moving, time=1 / 30, previous=moving), reasons.HUMAN_IMPLAUSIBLE)


@pytest.mark.parametrize("method", list(METHODS))
def test_every_method_wraps_the_envs_with_the_filters_interface(method) -> None:
    for env_id in ("hri_gym/StaticTarget-v0", "hri_gym/PickPlace-v0"):
        env = wrap(gym.make(env_id, control_hz=500), method)
        check_env(env.unwrapped, skip_render_check=True)
        env.reset(seed=1)
        for _ in range(3):
            _, _, _, _, info = env.step(env.action_space.sample())
        report = info["safety_filter"]
        assert set(report) >= {"status", "reason", "ticks", "stopped_ticks", "reasons", "margin", "solve_time_mean", "solve_time_max"}
        assert report["ticks"] == env.unwrapped.n_substeps
        env.close()
        assert env.unwrapped.tick_controller is None


def test_no_filter_changes_nothing() -> None:
    def rollout(make):
        env = make(gym.make("hri_gym/StaticTarget-v0", control_hz=500))
        obs, _ = env.reset(seed=4)
        rng = np.random.default_rng(0)
        out = []
        for _ in range(20):
            obs, *_ = env.step(rng.uniform(-0.5, 0.5, 3))
            out.append(obs)
        return np.array(out)

    assert np.array_equal(rollout(lambda e: e), rollout(NoFilter))


def test_unknown_method_and_bad_settings_are_clear_errors() -> None:
    env = gym.make("hri_gym/StaticTarget-v0")
    with pytest.raises(ValueError, match="did you mean 'potential_field'"):
        wrap(env, "potental_field")
    with pytest.raises(ValueError, match="influence"):
        PotentialField(env, influence=-1.0)
    with pytest.raises(ValueError, match="every safe distance is 0"):
        SpeedSeparationMonitoring(env, d_safe={"arms": 0.0, "torso": 0.0, "head": 0.0})
    with pytest.raises(ValueError, match="hri_gym environments"):
        PotentialField(gym.make("Pendulum-v1"))
