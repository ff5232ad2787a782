"""Behaviour of the `SafetyFilter` wrapper in the environments (and on a stub env).

Short episodes, ``control_hz=500`` where the rate does not matter. The distances checked are
the env's own metrics (``info["distance"]``: the true pose against MuJoCo's sites), not what
the filter saw.
"""

from __future__ import annotations

import math
import time

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from people import STANDING

import hri_gym  # noqa: F401
from hri_gym.envs.static_target_v0 import StaticTargetEnv
from hri_gym.humans import ArrayHuman
from hri_gym.humans.perception import PerceptionModel
from hri_gym.humans.skeleton import HEAD, N_JOINTS, REGIONS, HumanPose
from hri_gym.policies import GoToTarget
from hri_gym.robot.model import RobotModel
from hri_gym.safety import SafetyFilter, reasons
from hri_gym.safety.tick import ControlTick

ENV_IDS = ["hri_gym/StaticTarget-v0", "hri_gym/PickPlace-v0"]
FLOOR = -0.8  # the envs' default table height: people stand 0.8 m below the robot's base


def standing_at(x: float, y: float = 0.0) -> np.ndarray:
    return STANDING + np.array([x, y, FLOOR])


# ---------------------------------------------------------------------------------------------
# The registered environments
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_wrapped_env_passes_the_checker_and_filters_every_tick(env_id) -> None:
    env = SafetyFilter(gym.make(env_id, control_hz=500))
    check_env(env.unwrapped, skip_render_check=True)  # with the filter installed
    obs, info = env.reset(seed=3)
    assert info["safety_filter"]["ticks"] == 0
    n = env.unwrapped.n_substeps
    assert n == 10
    for _ in range(5):
        obs, _, _, _, info = env.step(env.action_space.sample())
        report = info["safety_filter"]
        assert report["ticks"] == n
        assert set(report) >= {
            "status", "reason", "ticks", "stopped_ticks", "reasons", "n_rows", "active_rows", "margin",
            "solve_time_mean", "solve_time_max",
        }
        assert set(report["margin"]) == set(REGIONS)
        assert env.observation_space.contains(obs)
    env.close()
    assert env.unwrapped.tick_controller is None


def test_unwrapped_reset_starts_the_filter_afresh() -> None:
    """check_env resets the unwrapped env, past the wrapper: the filter must not compare the
    new episode's person with the last one's."""
    env = SafetyFilter(gym.make("hri_gym/StaticTarget-v0", control_hz=500))
    base = env.unwrapped
    base.reset(seed=0)
    for _ in range(20):
        base.step(np.zeros(3))
    base.reset(seed=1)  # a person elsewhere
    base.step(np.zeros(3))
    assert not env.filter.report.reason.startswith(reasons.HUMAN_IMPLAUSIBLE), env.filter.report.summary()
    env.close()


def _rollout(seed: int, steps: int = 40) -> tuple[np.ndarray, list]:
    env = SafetyFilter(gym.make("hri_gym/StaticTarget-v0", control_hz=500), d_safe={"head": 1.0})
    rng = np.random.default_rng(11)
    obs, info = env.reset(seed=seed)
    observations, reports = [obs], []
    for _ in range(steps):
        obs, _, _, _, info = env.step(rng.uniform(env.action_space.low, env.action_space.high))
        observations.append(obs)
        report = info["safety_filter"]
        reports.append((report["status"], report["stopped_ticks"], report["margin"]["head"], report["active_rows"]))
    env.close()
    return np.array(observations), reports


def test_same_seed_same_trajectory_with_the_filter() -> None:
    a, ra = _rollout(seed=5)
    b, rb = _rollout(seed=5)
    np.testing.assert_array_equal(a, b)
    assert ra == rb
    c, _ = _rollout(seed=6, steps=5)
    assert not np.array_equal(a[:6], c)


# ---------------------------------------------------------------------------------------------
# A static person: the end-effector never enters the zone from outside
# ---------------------------------------------------------------------------------------------

#: How far below d_safe the measured distance may dip (m). The filter sees the true pose (a
#: static person, no camera effects) and the kinematics MuJoCo integrates, so what is left is
#: the discretisation of the VFI at 500 Hz and the velocity actuators' tracking error.
STATIC_TOLERANCE = 0.005


@pytest.mark.parametrize(
    ("seed", "person_xy", "target"),
    [
        (0, (1.15, 0.0), (0.5, 0.0, 0.5)),
        (1, (1.05, 0.3), (0.45, 0.1, 0.45)),
        (2, (0.95, -0.45), (0.4, -0.1, 0.55)),
        (3, (0.2, 1.05), (0.2, 0.4, 0.5)),
    ],
)
def test_static_person_the_end_effector_never_enters_the_head_zone(seed, person_xy, target) -> None:
    body = standing_at(*person_xy)
    env = SafetyFilter(StaticTargetEnv(human=ArrayHuman(body[None]), target=target, control_hz=500))
    d_safe = env.config.d_safe["head"]
    _obs, info = env.reset(seed=seed)
    start = info["distance"]["head"]
    assert start > d_safe + 0.02, "the end-effector must start outside the zone"
    closest = start
    for _ in range(200):  # 4 s of driving straight at the head at 0.4 m/s
        towards = body[HEAD] - info["ee_position"]
        _, _, _, _, info = env.step(0.4 * towards / np.linalg.norm(towards))
        assert info["safety_filter"]["status"] == "ok", info["safety_filter"]
        closest = min(closest, info["distance"]["head"])
    env.close()
    print(f"\nstatic person at {person_xy}, target {target}: start {start:.3f} m, closest {closest:.4f} m")
    assert closest >= d_safe - STATIC_TOLERANCE
    # It went as near as the filter allows and held there: on the boundary of some region
    # (the head's, or the torso's or arms' when those are in the way).
    margins = [info["distance"][r] - env.config.d_safe[r] for r in REGIONS]
    assert min(margins) == pytest.approx(0.0, abs=0.01), info["distance"]


def test_without_the_filter_the_same_policy_enters_the_zone() -> None:
    body = standing_at(1.15)
    env = StaticTargetEnv(human=ArrayHuman(body[None]), control_hz=500)
    _obs, info = env.reset(seed=0)
    for _ in range(60):
        towards = body[HEAD] - info["ee_position"]
        _, _, _, _, info = env.step(0.4 * towards / np.linalg.norm(towards))
    assert info["distance"]["head"] < 0.5


# ---------------------------------------------------------------------------------------------
# Thesis test 3 (figure 6.7): a person walks into the target, stays, leaves
# ---------------------------------------------------------------------------------------------

THESIS_TEST_3 = {"arms": 0.0, "torso": 0.0, "head": 1.0}


def _thesis_test_3(filtered: bool, seed: int = 0) -> dict:
    base = StaticTargetEnv(human="approach_stay_leave", d_safe=THESIS_TEST_3, control_hz=500)
    env = SafetyFilter(base, eta_d=1.0) if filtered else base
    policy = GoToTarget()
    obs, info = env.reset(seed=seed)
    duration = base.human.duration
    assert duration is not None
    rows = []
    for _ in range(math.ceil((duration + 1.0) / base.dt)):
        obs, _, _, _, info = env.step(policy(obs, info))
        if filtered:
            assert info["safety_filter"]["stopped_ticks"] == 0, info["safety_filter"]
        rows.append((info["time"], info["distance"]["head"], info["target_error"]))
    env.close()
    t, d, err = np.array(rows).T
    return {
        "time": t, "distance": d, "error": err, "dt": base.dt,
        "min": float(d.min()), "inside": float((d < 1.0).sum() * base.dt),
        "inside_deep": float((d < 1.0 - 0.02).sum() * base.dt),
    }


def test_thesis_test_3_retreats_from_the_person_and_returns() -> None:
    start = time.perf_counter()
    free, safe = _thesis_test_3(False), _thesis_test_3(True)
    print(
        f"\nthesis test 3 (head d_safe 1.0 m, eta_d 1, approach_stay_leave seed 0, 500 Hz, "
        f"{time.perf_counter() - start:.1f} s):\n"
        f"  without the filter: min head distance {free['min']:.3f} m, "
        f"{free['inside']:.2f} s inside ({free['inside_deep']:.2f} s more than 2 cm inside)\n"
        f"  with the filter:    min head distance {safe['min']:.3f} m, "
        f"{safe['inside']:.2f} s inside ({safe['inside_deep']:.2f} s more than 2 cm inside), "
        f"largest retreat {safe['error'].max():.3f} m, final target error {safe['error'][-1] * 1e3:.3f} mm"
    )
    # Without the filter the robot holds its target and the person walks into the zone.
    assert free["min"] < 0.8 and free["error"].max() < 1e-3
    # With it, the robot gives way ...
    assert safe["min"] > free["min"] + 0.05
    assert safe["inside"] < free["inside"]
    assert safe["error"].max() > 0.2
    # ... holds the boundary while the person stays (the VFI converges from inside: eta_d = 1) ...
    staying = (safe["time"] > 7.0) & (safe["time"] < 10.0)
    assert np.abs(safe["distance"][staying] - 1.0).max() < 0.02
    # ... and is back on its target once the person has left.
    assert safe["error"][-1] < 0.01


# ---------------------------------------------------------------------------------------------
# The camera covered
# ---------------------------------------------------------------------------------------------


def test_covered_camera_stops_the_robot_and_it_resumes() -> None:
    covered = (0.5, 1.0)
    env = SafetyFilter(
        StaticTargetEnv(
            human=ArrayHuman(standing_at(2.5)[None]), perception=PerceptionModel(covered=(covered,)), control_hz=500
        )
    )
    base = env.unwrapped
    limits = base.limits
    _obs, info = env.reset(seed=0)
    speeds, statuses, times, seen = [], [], [], set()
    qd_at_cover = None
    for _ in range(80):
        t = info["time"]
        _, _, _, _, info = env.step(np.array([0.0, 0.3 * math.cos(3 * t), 0.25 * math.sin(3 * t)]))
        if qd_at_cover is None and info["time"] >= covered[0]:
            qd_at_cover = np.abs(base._qd_cmd)
        speeds.append(np.abs(base.qd).max())
        statuses.append(info["safety_filter"]["status"])
        times.append(info["time"])
        seen |= set(info["safety_filter"]["reasons"])
    env.close()
    times, speeds = np.array(times), np.array(speeds)
    assert seen == {reasons.CAMERA_COVERED}
    assert speeds[times < covered[0]].min() > 0.1  # moving before
    # Stopped within the deceleration time (each joint at its acceleration limit) plus a step.
    assert qd_at_cover is not None
    brake = float((qd_at_cover / limits.qdd_max).max()) + base.dt
    print(f"\ncamera covered at {covered[0]} s: joints at rest {brake:.3f} s later")
    at_rest = (times > covered[0] + brake) & (times < covered[1])
    assert at_rest.any() and speeds[at_rest].max() < 1e-3
    during = (times > covered[0] + base.dt) & (times < covered[1])
    assert all(s == "stopped" for s, d in zip(statuses, during, strict=True) if d)
    after = times > covered[1] + 0.1
    assert all(s == "ok" for s, a in zip(statuses, after, strict=True) if a)
    assert speeds[after].max() > 0.1  # moving again


# ---------------------------------------------------------------------------------------------
# The wrapper's bookkeeping, on a stub env
# ---------------------------------------------------------------------------------------------

ROBOT = RobotModel.panda()


class StubEnv(gym.Env):
    """The least an env needs for the wrapper: the tick hook, a robot, a control period and
    safe distances. Each step runs ``n_ticks`` ticks of a kinematic robot, calling the filter."""

    observation_space = gym.spaces.Box(-np.inf, np.inf, (7,), np.float64)
    action_space = gym.spaces.Box(-1.0, 1.0, (7,), np.float32)

    def __init__(self, human, n_ticks: int = 5, control_dt: float = 0.002) -> None:
        self.robot = ROBOT
        self.control_dt = control_dt
        self.d_safe = {"arms": 0.4, "torso": 0.5, "head": 0.6}
        self.human = human  # time -> HumanPose | None
        self.n_ticks = n_ticks
        self.tick_controller = None
        self.commands: list[np.ndarray] = []

    def set_tick_controller(self, controller) -> None:
        self.tick_controller = controller

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.k = 0
        self.q = np.array(ROBOT.q_home)
        self.prev = np.zeros(7)
        return self.q.copy(), {"stub": True}

    def step(self, action):
        for _ in range(self.n_ticks):
            t = self.k * self.control_dt
            tick = ControlTick(self.control_dt)
            tick.time, tick.q, tick.qd_previous = t, self.q, self.prev
            tick.qd_nominal = np.asarray(action, float)
            tick.human = self.human(t)
            qd = tick.qd_nominal if self.tick_controller is None else self.tick_controller(tick)
            self.commands.append(qd)
            self.q = self.q + qd * self.control_dt
            self.prev = qd
            self.k += 1
        return self.q.copy(), 1.0, False, False, {"stub": True}


def _camera(covered=(), approach=0.0):
    """30 Hz frames of a person at 2 m from the end-effector, coming nearer at ``approach`` m/s."""
    ee = ROBOT.frame_position("ee", ROBOT.q_home)

    def human(t: float) -> HumanPose:
        k = math.floor(t * 30 + 1e-9)
        tf = k / 30
        if any(a <= tf < b for a, b in covered):
            return HumanPose(np.full((N_JOINTS, 3), np.nan), np.zeros(N_JOINTS, bool), time=tf, camera_covered=True)
        x = 2.0 - approach * tf
        return HumanPose(STANDING - STANDING[HEAD] + ee + [x, 0.0, 0.0], time=tf)

    return human


def test_stub_every_tick_goes_through_the_filter() -> None:
    stub = StubEnv(_camera(), n_ticks=7)
    env = SafetyFilter(stub)
    _, info = env.reset(seed=0)
    assert info["stub"] and info["safety_filter"]["ticks"] == 0
    nominal = np.full(7, 0.5)
    _obs, reward, terminated, truncated, info = env.step(nominal.astype(np.float32))
    assert reward == 1.0 and info["stub"] and not terminated and not truncated
    assert info["safety_filter"]["ticks"] == 7 and info["safety_filter"]["status"] == "ok"
    # The env commanded what the filter returned: the nominal, reached at the acceleration limit.
    step = ROBOT.limits.qdd_max * stub.control_dt
    expected = np.minimum(np.arange(1, 8)[:, None] * step, nominal)
    np.testing.assert_allclose(np.array(stub.commands), expected, atol=1e-6)
    *_, info = env.step(nominal.astype(np.float32))
    assert info["safety_filter"]["ticks"] == 7  # per step, not cumulative


def test_stub_counts_stops_and_reasons_per_step() -> None:
    # Steps of 10 ticks at 2 ms (20 ms); the camera is covered for frames in [0.1, 0.2) s.
    env = SafetyFilter(StubEnv(_camera(covered=((0.1, 0.2),)), n_ticks=10))
    env.reset(seed=0)
    per_step = []
    for _ in range(15):
        _, _, _, _, info = env.step(np.zeros(7, np.float32))
        report = info["safety_filter"]
        per_step.append((report["stopped_ticks"], tuple(report["reasons"]), report["status"]))
    assert per_step[0] == (0, (), "ok")
    # Frame 3 (0.1 s) arrives at tick 50: steps 5-9 cover [0.1, 0.2) s entirely.
    for k in range(5, 10):
        assert per_step[k] == (10, (reasons.CAMERA_COVERED,), "stopped"), (k, per_step[k])
    assert per_step[10] == (0, (), "ok")
    assert sum(s[0] for s in per_step) == 50


def test_stub_several_reasons_in_one_step_are_all_listed() -> None:
    frames = {0: "ok", 1: "covered", 2: "lost"}

    def human(t: float) -> HumanPose:
        k = math.floor(t * 30 + 1e-9)
        body = standing_at(2.5)
        kind = frames.get(k, "ok")
        if kind == "covered":
            return HumanPose(np.full((N_JOINTS, 3), np.nan), np.zeros(N_JOINTS, bool), time=k / 30, camera_covered=True)
        valid = np.ones(N_JOINTS, bool)
        valid[HEAD] = kind != "lost"
        return HumanPose(body, valid, time=k / 30)

    env = SafetyFilter(StubEnv(human, n_ticks=50, control_dt=0.002))  # one step: 0.1 s, frames 0-2
    env.reset()
    _, _, _, _, info = env.step(np.zeros(7, np.float32))
    report = info["safety_filter"]
    assert report["reasons"] == sorted([reasons.CAMERA_COVERED, reasons.HUMAN_JOINTS_MISSING])
    assert report["stopped_ticks"] == 50 - 17  # frames 1 and 2 arrive at ticks 17 and 34
    assert report["status"] == "stopped" and report["reason"].startswith(reasons.HUMAN_JOINTS_MISSING)
    assert "head" in report["reason"]


def test_stub_margin_is_the_smallest_of_the_step() -> None:
    env = SafetyFilter(StubEnv(_camera(approach=1.5), n_ticks=25))
    env.reset()
    margins = []
    original = env._tick

    def recording(tick):
        qd = original(tick)
        margins.append(env.filter.report.margin.copy())
        return qd

    env.unwrapped.set_tick_controller(recording)
    for _ in range(4):
        margins.clear()
        _, _, _, _, info = env.step(np.zeros(7, np.float32))
        expected = np.min(margins, axis=0)
        got = np.array([info["safety_filter"]["margin"][r] for r in REGIONS])
        np.testing.assert_allclose(got, expected)
        assert expected[2] < margins[0][2]  # the person came nearer within the step


def test_stub_solve_times_and_reset() -> None:
    # A person inside the head zone, the robot at rest: every tick solves a QP, and none can
    # push out at the rate the row asks for within the acceleration limit: all are relaxed.
    ee = ROBOT.frame_position("ee", ROBOT.q_home)

    def near(t: float) -> HumanPose:
        return HumanPose(STANDING - STANDING[HEAD] + ee + [0.4, 0.0, 0.0], time=math.floor(t * 30 + 1e-9) / 30)

    env = SafetyFilter(StubEnv(near, n_ticks=8), d_safe={"arms": 0.0, "torso": 0.0})
    env.reset()
    _, _, _, _, info = env.step(np.zeros(7, np.float32))
    report = info["safety_filter"]
    assert report["status"] == "relaxed" and report["n_rows"] == 2
    assert report["relaxed_ticks"] == report["ticks"] == 8 and report["stopped_ticks"] == 0
    assert set(report["slack"]) == {"human:ee:head"} and report["slack_max"] > 0
    assert 0 < report["solve_time_mean"] <= report["solve_time_max"]
    assert report["margin"]["head"] < 0 and math.isnan(report["margin"]["arms"])
    _, info = env.reset()
    report = info["safety_filter"]
    assert report["ticks"] == 0 and report["stopped_ticks"] == 0 and report["reasons"] == []
    assert report["relaxed_ticks"] == 0 and report["slack"] == {} and report["conflict"] == {}
    assert report["solve_time_mean"] == 0.0 and report["status"] == "ok" and report["reason"] == ""
    assert all(math.isnan(m) for m in report["margin"].values())


def test_stub_reset_info_does_not_carry_the_last_episode() -> None:
    env = SafetyFilter(StubEnv(_camera(covered=((0.0, 10.0),)), n_ticks=4))
    env.reset()
    _, _, _, _, info = env.step(np.zeros(7, np.float32))
    assert info["safety_filter"]["status"] == "stopped"
    _, info = env.reset()
    report = info["safety_filter"]
    assert (report["status"], report["reason"], report["n_rows"], report["ticks"]) == ("ok", "", 0, 0)


def test_stub_configuration_reaches_the_filter() -> None:
    env = SafetyFilter(
        StubEnv(_camera()), d_safe={"head": 1.0}, k_sigma=0.5, eta_d=2.0, jacobians=1,
        entities=("ee", "joint6"), use_zeta=True, max_jump=0.3, floor_height=0.1,
    )
    cfg = env.config
    assert dict(cfg.d_safe) == {"arms": 0.4, "torso": 0.5, "head": 1.0}  # merged with the env's
    assert (cfg.k_sigma, cfg.eta_d, cfg.jacobians, cfg.entities, cfg.use_zeta) == (0.5, 2.0, 1, ("ee", "joint6"), True)
    assert (cfg.max_jump, cfg.floor_height) == (0.3, 0.1)
    assert env.filter.dt == 0.002
    with pytest.warns(DeprecationWarning, match="use_zeta"):  # the old keyword still works
        assert SafetyFilter(StubEnv(_camera()), zeta=True).config.use_zeta
    with pytest.raises(TypeError):
        SafetyFilter(StubEnv(_camera()), no_such_option=1)
    with pytest.raises(ValueError):
        SafetyFilter(StubEnv(_camera()), jacobians=2)


def test_wrapping_an_env_without_the_hook_is_refused() -> None:
    with pytest.raises(ValueError, match="control-tick hook"):
        SafetyFilter(gym.make("Pendulum-v1"))


def test_close_removes_the_filter() -> None:
    stub = StubEnv(_camera())
    env = SafetyFilter(stub)
    assert stub.tick_controller is not None
    env.close()
    assert stub.tick_controller is None


@pytest.mark.parametrize("env_id", ["hri_gym/StaticTarget-v0", "hri_gym/PickPlace-v0"])
def test_a_seeded_episode_is_the_same_whatever_ran_before(env_id) -> None:
    """reset() gives the same episode as a fresh wrapper, with other episodes in between: no
    solver state (piqp's factorisation) leaks across episodes."""
    from hri_gym.humans.prediction import ConstantVelocityPredictor

    def make() -> SafetyFilter:
        return SafetyFilter(gym.make(env_id, human="approach_stay_leave" if "Static" in env_id else "beside_path"),
                            predictor=ConstantVelocityPredictor())

    def episode(env: SafetyFilter, seed: int, steps: int = 40) -> tuple[np.ndarray, list]:
        obs, _ = env.reset(seed=seed)
        rng = np.random.default_rng(seed)
        out, reports = [obs], []
        for _ in range(steps):
            obs, reward, _, _, info = env.step(rng.uniform(-1, 1, env.action_space.shape).astype(np.float32))
            out.append(np.append(obs, reward))
            sf = info["safety_filter"]
            reports.append((sf["status"], sf["stopped_ticks"], sf["relaxed_ticks"], sf["active_rows"]))
        return np.concatenate(out), reports

    env = make()
    first, first_reports = episode(env, seed=3)
    episode(env, seed=8)
    episode(env, seed=11, steps=25)
    again, again_reports = episode(env, seed=3)
    env.close()
    fresh_env = make()
    fresh, fresh_reports = episode(fresh_env, seed=3)
    fresh_env.close()
    np.testing.assert_array_equal(first, again)
    np.testing.assert_array_equal(first, fresh)
    assert first_reports == again_reports == fresh_reports
