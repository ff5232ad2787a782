"""No impossible person: the body-model check of every camera frame, in the frame gate, behind
the VFI filter and the classic baselines; every shipped person still passes it."""

import math

import gymnasium as gym
import numpy as np
import pytest

import hri_gym  # noqa: F401  (registers the envs)
from baselines.methods import wrap
from hri_gym.humans.perception import PerceivedHuman
from hri_gym.humans.registry import make_human
from hri_gym.humans.scripted import SCENARIOS
from hri_gym.humans.skeleton import HEAD, R_ELBOW, R_HAND, HumanPose
from hri_gym.humans.source import ArrayHuman
from hri_gym.safety.frames import FrameGate
from hri_gym.safety.plausibility import MAX_JOINT_SPEED, WORKSPACE_RADIUS, implausibility
from hri_gym.safety.reasons import HUMAN_IMPLAUSIBLE

PERSON = np.array([
    [1.2, 0.0, 0.35], [1.2, 0.0, 0.60], [1.2, 0.0, 0.82], [1.2, -0.16, 0.60], [1.2, 0.16, 0.60],
    [1.2, -0.18, 0.34], [1.2, 0.18, 0.34], [1.2, -0.19, 0.06], [1.2, 0.19, 0.06],
])


def far_forearm(positions: np.ndarray, length: float = 1e9) -> np.ndarray:
    out = positions.copy()
    out[R_HAND] = out[R_ELBOW] + [length, 0.0, 0.0]
    return out


def test_a_normal_person_passes_and_impossible_ones_are_named():
    assert implausibility(PERSON) == ""
    assert implausibility(PERSON + 0.01, PERSON, 1 / 30) == ""
    reason = implausibility(far_forearm(PERSON))
    assert reason.startswith(f"{HUMAN_IMPLAUSIBLE}: right forearm 1e+09 m long")
    assert implausibility(far_forearm(PERSON, 3.0)).startswith(f"{HUMAN_IMPLAUSIBLE}: right forearm 3 m")
    far = implausibility(PERSON + np.array([1e9, 0, 0]))
    assert far.startswith(HUMAN_IMPLAUSIBLE) and "from the robot base" in far
    assert "workspace" in implausibility(PERSON + np.array([WORKSPACE_RADIUS, 0, 0]))
    millimetres = implausibility(PERSON * 1000)  # a unit mix-up
    assert millimetres.startswith(HUMAN_IMPLAUSIBLE)
    nan = PERSON.copy()
    nan[HEAD, 2] = np.nan
    assert implausibility(nan) == f"{HUMAN_IMPLAUSIBLE}: joint positions are not finite"
    collapsed = np.tile(PERSON[:1], (9, 1))
    assert "long" in implausibility(collapsed)


def test_joint_speed_spikes_are_caught_between_accepted_frames():
    moved = PERSON.copy()
    moved[R_HAND, 2] += 0.15  # an arm raised 15 cm in one frame: 4.5 m/s
    assert implausibility(moved, PERSON, 1 / 30) == ""
    spike = PERSON.copy()
    spike[R_HAND, 0] -= 0.1 + MAX_JOINT_SPEED / 30 + 0.05
    reason = implausibility(spike, PERSON, 1 / 30)
    assert reason.startswith(f"{HUMAN_IMPLAUSIBLE}: right_hand moved") and "m/s" in reason
    assert implausibility(spike, PERSON, 1.0) == ""  # the same step over a second is possible
    assert implausibility(spike) == ""  # a new track has no speed to check


def test_the_gate_never_takes_an_impossible_frame_as_a_new_track():
    gate = FrameGate(max_jump=0.15, max_rejected_frames=3)
    assert gate.check(HumanPose(PERSON, time=0.0)) == ""
    gate.accept(HumanPose(PERSON, time=0.0))
    reasons = []
    for k in range(1, 20):
        reasons.append(gate.check(HumanPose(far_forearm(PERSON), time=k / 30)))
        assert not gate.new_track
    assert all(r.startswith(HUMAN_IMPLAUSIBLE) for r in reasons)
    assert "right forearm" in reasons[-1]  # past the jump limit: the body model refuses it
    # A possible person again: taken as a new track.
    assert gate.check(HumanPose(PERSON + np.array([0.5, 0, 0]), time=1.0)) == ""
    assert gate.new_track
    # The first frame of an episode is checked too.
    gate.reset()
    assert gate.check(HumanPose(PERSON + np.array([1e9, 0, 0]), time=0.0)).startswith(HUMAN_IMPLAUSIBLE)


class CameraGlitch(ArrayHuman):
    """A person standing still whose camera reports ``corrupt(frame)`` from ``start`` s on."""

    def __init__(self, corrupt, start: float, base: np.ndarray = PERSON) -> None:
        super().__init__(base[None])
        self.corrupt, self.start = corrupt, start

    def observe(self, t: float) -> HumanPose:
        frame = super().observe(t)
        if frame.time < self.start:
            return frame
        return HumanPose(self.corrupt(frame.positions), frame.valid, time=frame.time)


@pytest.mark.parametrize("method", ["vfi", "potential_field", "separation_monitoring"])
def test_a_far_forearm_keeps_the_robot_stopped_with_a_reason_on_every_step(method):
    start = 0.5
    away = PERSON + np.array([1.3, 0.0, 0.0])  # 2.5 m out: far enough for every method to move
    env = wrap(gym.make("hri_gym/StaticTarget-v0", human=CameraGlitch(far_forearm, start, away)), method)
    try:
        env.reset(seed=0)
        action = np.array([0.1, 0.0, 0.0])
        before, after = [], []
        for _ in range(100):  # 2 s at 50 Hz
            _, _, _, _, info = env.step(action)
            report = info["safety_filter"]
            # a step whose every tick saw the corrupt frame: from start + one camera frame on
            (after if info["time"] > start + 1 / 30 + env.unwrapped.dt else before).append(report)
        assert any(r["status"] == "ok" for r in before), "the robot never moved before the glitch"
        assert after and all(r["status"] == "stopped" and r["stopped_ticks"] == r["ticks"] for r in after)
        assert all(r["reason"].startswith(HUMAN_IMPLAUSIBLE) for r in after), {r["reason"] for r in after}
        assert "right forearm" in after[-1]["reason"]
        assert np.abs(env.unwrapped.qd).max() < 1e-3  # it has come to rest
    finally:
        env.close()


@pytest.mark.parametrize("method", ["vfi", "potential_field", "separation_monitoring"])
def test_a_body_a_billion_metres_away_stops_with_a_reason_that_names_it(method):
    env = wrap(gym.make("hri_gym/StaticTarget-v0", human=CameraGlitch(lambda p: p + np.array([1e9, 0, 0]), 0.0)), method)
    try:
        env.reset(seed=0)
        for _ in range(10):
            _, _, _, _, info = env.step(np.array([0.1, 0.0, 0.0]))
            assert info["safety_filter"]["status"] == "stopped"
            assert info["safety_filter"]["reason"].startswith(HUMAN_IMPLAUSIBLE)
            assert "from the robot base" in info["safety_filter"]["reason"]
    finally:
        env.close()


def _frames(source, seeds, seconds=20.0):
    for seed in seeds:
        source.reset(seed)
        n = int(min(source.duration or seconds, seconds) * source.rate_hz) + 1
        for k in range(n):
            yield source.observe(k / source.rate_hz)


def _gate_rejections(source, seeds) -> tuple[int, int, list[str]]:
    gate = FrameGate()
    n = 0
    implausible = []
    for frame in _frames(source, seeds):
        verdict = gate.check(frame)
        if verdict == "":
            gate.accept(frame)
        if frame.complete:
            n += 1
            if verdict and verdict.startswith(HUMAN_IMPLAUSIBLE) and "on average" not in verdict:
                implausible.append(verdict)
    return n, len(implausible), implausible[:3]


@pytest.mark.parametrize("noise", [0.0, 0.02, 0.05])
@pytest.mark.parametrize("scenario", sorted(SCENARIOS))
def test_every_shipped_scenario_passes_the_body_model(scenario, noise):
    source = make_human(scenario, floor_z=-0.8)  # as the envs place them
    if noise:
        source = PerceivedHuman(source, noise_std=noise)
    n, bad, examples = _gate_rejections(source, range(3))
    assert n > 100 and bad == 0, examples


CLIPS = ["buetepage/shaking/pair_1_rec_0_user_1", "buetepage/waving/pair_1_rec_0_user_2",
         "buetepage/rocket/pair_1_rec_0_user_2", "buetepage/parachute/pair_1_rec_0_user_2",
         "thumm/RobotHandball/1", "thumm/CollaborativeHammering/0"]


@pytest.mark.parametrize("noise", [0.0, 0.05])
@pytest.mark.parametrize("clip", CLIPS)
def test_recorded_people_placed_by_the_envs_pass_the_body_model(clip, noise):
    from hri_gym.humans.datasets import list_clips

    try:
        known = list_clips()
    except FileNotFoundError:
        pytest.skip("no human-motion data (set HRI_GYM_DATA)")
    if clip not in known:
        pytest.skip(f"{clip} is not in the data folder")
    source = make_human(clip, floor_z=-0.8)
    if noise:
        source = PerceivedHuman(source, noise_std=noise)
    n, bad, examples = _gate_rejections(source, [0, 1])
    assert n > 100 and bad == 0, examples


def test_the_check_is_cheap_enough_for_the_control_loop():
    # Not a timing bar (those live in benchmarks/): a guard against an accidental slow path.
    import timeit

    per_call = min(timeit.repeat(lambda: implausibility(PERSON + 0.01, PERSON, 1 / 30), number=2000, repeat=3)) / 2000
    assert per_call < 1e-3 and math.isfinite(per_call)
