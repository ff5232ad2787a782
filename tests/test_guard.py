"""One guard for every safety controller: the same bad input stops the VFI filter and both
reactive baselines in the same way, with the same reason (hri_gym.safety.guard)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest
from people import STANDING

from baselines import PotentialFieldController, SeparationMonitoringController
from hri_gym.humans.skeleton import HEAD, N_JOINTS, HumanPose
from hri_gym.robot.model import RobotModel
from hri_gym.safety import FilterConfig, GuardedController, VFIController, reasons, stop_command
from hri_gym.safety.tick import ControlTick

ROBOT = RobotModel.panda()
LIM = ROBOT.limits
Q0 = np.array(ROBOT.q_home)
DT = 0.001
D_SAFE = {"arms": 0.0, "torso": 0.0, "head": 0.6}
MOVING = np.array([0.3, -0.2, 0.05, 0.4, -0.005, 0.6, -0.01])

CONTROLLERS: dict[str, Callable[[], GuardedController]] = {
    "vfi": lambda: VFIController(ROBOT, FilterConfig(d_safe=D_SAFE), dt=DT),
    "potential_field": lambda: PotentialFieldController(ROBOT, D_SAFE, dt=DT),
    "separation_monitoring": lambda: SeparationMonitoringController(ROBOT, D_SAFE, dt=DT),
}


@pytest.fixture(params=list(CONTROLLERS))
def controller(request) -> GuardedController:
    return CONTROLLERS[request.param]()


def person(distance: float = 1.5, time: float = 0.0, **kwargs) -> HumanPose:
    head = ROBOT.frame_position("ee", Q0) + distance * np.array([0.0, 1.0, 0.0])
    return HumanPose(STANDING - STANDING[HEAD] + head, time=time, **kwargs)


def tick(human: HumanPose | None, time: float = 0.0, q=Q0, nominal=MOVING, previous=MOVING) -> ControlTick:
    t = ControlTick(DT)
    t.time, t.q, t.qd_nominal, t.qd_previous, t.human = time, np.asarray(q, float), np.asarray(nominal, float), np.asarray(previous, float), human
    return t


def assert_stopped(ctl: GuardedController, t: ControlTick, reason: str) -> None:
    out = ctl(t)
    assert ctl.report.stopped and ctl.report.status == "stopped", ctl.report.reason
    assert reasons.reason_code(ctl.report.reason) == reason, ctl.report.reason
    # Every joint brakes as hard as its acceleration limit allows, never beyond a limit.
    prev = np.asarray(t.qd_previous, float)
    np.testing.assert_array_equal(out, stop_command(prev - LIM.qdd_max * DT, prev + LIM.qdd_max * DT))


def test_a_trusted_person_passes_the_guard(controller) -> None:
    controller(tick(person()))
    assert not controller.report.stopped, controller.report.reason
    assert np.isfinite(controller.report.margin[2])


def test_no_frame_yet(controller) -> None:
    assert_stopped(controller, tick(None), reasons.NO_HUMAN_DATA)


def test_covered_camera_then_resume(controller) -> None:
    covered = HumanPose(np.full((N_JOINTS, 3), np.nan), np.zeros(N_JOINTS, bool), time=0.0, camera_covered=True)
    assert_stopped(controller, tick(covered), reasons.CAMERA_COVERED)
    controller(tick(person(time=1 / 30), time=1 / 30))
    assert not controller.report.stopped


def test_a_lost_joint(controller) -> None:
    lost = person().positions.copy()
    lost[HEAD] = np.nan
    assert_stopped(controller, tick(HumanPose(lost, np.isfinite(lost).all(axis=1))), reasons.HUMAN_JOINTS_MISSING)


def test_stale_frames(controller) -> None:
    controller(tick(person()))
    assert_stopped(controller, tick(person(), time=0.5), reasons.HUMAN_STALE)


def test_a_skeleton_jump(controller) -> None:
    controller(tick(person(1.5)))
    assert_stopped(controller, tick(person(2.6, time=1 / 30), time=1 / 30), reasons.HUMAN_IMPLAUSIBLE)


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_a_robot_state_not_finite(controller, bad) -> None:
    q = Q0.copy()
    q[2] = bad
    assert_stopped(controller, tick(person(), q=q), reasons.ROBOT_STATE_NOT_FINITE)


def test_a_robot_out_of_its_range(controller) -> None:
    q = Q0.copy()
    q[3] = LIM.q_max[3] + 0.1
    controller(tick(person(), q=q, previous=np.zeros(7)))
    assert controller.report.stopped and controller.report.reason == reasons.ROBOT_OUT_OF_LIMITS


def test_a_nominal_not_finite(controller) -> None:
    assert_stopped(controller, tick(person(), nominal=np.full(7, np.nan)), reasons.NOMINAL_NOT_FINITE)


def test_a_failure_inside_decide_stops(controller, monkeypatch) -> None:
    def broken(state):
        raise ZeroDivisionError("a bug")

    monkeypatch.setattr(controller, "decide", broken)
    assert_stopped(controller, tick(person()), reasons.FILTER_ERROR)
    assert "ZeroDivisionError" in controller.report.reason


def test_the_clock_going_back_starts_a_new_episode(controller) -> None:
    controller(tick(person(time=1.0), time=1.0))
    assert not controller.report.stopped
    assert_stopped(controller, tick(None, time=0.0), reasons.NO_HUMAN_DATA)  # the person forgotten


def test_every_reason_is_a_constant_of_one_module() -> None:
    names = [n for n in dir(reasons) if n.isupper()]
    values = [getattr(reasons, n) for n in names]
    assert len(set(values)) == len(values), "two reasons share a name"
