"""Scripted people: procedural body, scenario geometry, determinism and the HumanSource interface."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hri_gym.humans.procedural import (
    LEFT,
    RIGHT,
    BodyShape,
    MotionPlan,
    Posture,
    arm_fk,
    arm_ik,
    compose_skeleton,
    head_offset,
    lowered_head_posture,
    min_jerk,
    walk_profile,
)
from hri_gym.humans.scripted import SCENARIOS, ScriptedHuman, get_scenario, list_scenarios
from hri_gym.humans.skeleton import (
    HEAD,
    L_SHOULDER,
    NECK,
    R_SHOULDER,
    REGION_POINTS,
    TORSO,
    HumanPose,
    limb_lengths,
)
from hri_gym.humans.source import HumanSource

TARGET = np.array([0.5, 0.0, 0.5])
PICK = np.array([0.6, 0.5, 0.4])
PLACE = np.array([0.4, -0.5, 0.4])
SEEDS = (0, 1, 2, 3)
NAMES = list_scenarios()
# Scenarios whose person stands upright throughout (with the base on the floor).
UPRIGHT = ("approach_stay_leave", "arm_body_head", "out_of_reach")

_cache: dict[tuple[str, int], ScriptedHuman] = {}


def human(name: str, seed: int) -> ScriptedHuman:
    if (name, seed) not in _cache:
        _cache[(name, seed)] = ScriptedHuman(name, seed=seed)
    return _cache[(name, seed)]


def facing(frames: np.ndarray) -> np.ndarray:
    """Facing direction from the shoulders: left = z x f, so f = left x z."""
    left = frames[:, L_SHOULDER] - frames[:, R_SHOULDER]
    left[:, 2] = 0.0
    f = np.cross(left, [0.0, 0.0, 1.0])
    return f / np.linalg.norm(f, axis=1, keepdims=True)


def segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    d = b - a
    s = np.clip((p - a) @ d / (d @ d), 0.0, 1.0)
    return np.linalg.norm(p - (a + s[:, None] * d), axis=-1)


# --------------------------------------------------------------------------------------------
# Every scenario


def test_registry() -> None:
    assert (
        set(NAMES)
        == set(SCENARIOS)
        == {
            "approach_stay_leave",
            "arm_body_head",
            "beside_path",
            "at_place_then_leave",
            "out_of_reach",
        }
    )
    for name in NAMES:
        assert get_scenario(name).description


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("seed", SEEDS)
def test_frames_shape_bones_and_body(name: str, seed: int) -> None:
    h = human(name, seed)
    f = h.frames
    assert f.ndim == 3 and f.shape[1:] == (9, 3) and f.shape[0] == round(h.duration * 30) + 1
    assert np.isfinite(f).all()
    assert 15.0 <= h.duration <= 30.0
    lengths = limb_lengths(f)
    np.testing.assert_allclose(
        lengths, np.broadcast_to(h.body.bone_lengths(), lengths.shape), atol=1e-6
    )
    # Head above the shoulders above the torso, every frame.
    shoulders_z = f[:, [L_SHOULDER, R_SHOULDER], 2]
    assert (f[:, HEAD, 2, None] > shoulders_z).all()
    assert (shoulders_z > f[:, TORSO, 2, None]).all()
    # Smooth: no joint faster than 3 m/s, no jumps.
    speed = np.linalg.norm(np.diff(f, axis=0), axis=-1) * 30.0
    assert speed.max() < 3.0
    accel = np.linalg.norm(np.diff(f, 2, axis=0), axis=-1) * 900.0
    assert accel.max() < 15.0


@pytest.mark.parametrize("name", NAMES)
def test_faces_the_robot(name: str) -> None:
    for seed in SEEDS:
        f = human(name, seed).frames
        to_base = -f[:, TORSO, :2] / np.linalg.norm(f[:, TORSO, :2], axis=1, keepdims=True)
        cos = np.sum(facing(f)[:, :2] * to_base, axis=1)
        assert cos.min() > math.cos(math.radians(45.0)), (seed, cos.min())


def test_left_shoulder_on_the_persons_left() -> None:
    # Facing -x (bearing 0 from the base): the person's left is z x (-x) = -y.
    f = ScriptedHuman("out_of_reach", seed=0, bearing_deg=0.0).frames
    left_dir = np.cross([0.0, 0.0, 1.0], [-1.0, 0.0, 0.0])
    np.testing.assert_allclose(left_dir, [0.0, -1.0, 0.0])
    assert (f[:, L_SHOULDER, 1] < f[:, R_SHOULDER, 1]).all()
    # Independently of the builder: while approaching, the walking direction is the facing
    # direction, and the left shoulder lies along z x (walking direction).
    h = ScriptedHuman("approach_stay_leave", seed=5)
    name, t0, t1 = h.phases[1]
    assert name == "approach"
    k = np.arange(round(t0 * 30) + 10, round(t1 * 30) - 10)
    walk = h.frames[k + 1, TORSO] - h.frames[k - 1, TORSO]
    walk[:, 2] = 0.0
    left = np.cross([0.0, 0.0, 1.0], walk / np.linalg.norm(walk, axis=1, keepdims=True))
    shoulders = h.frames[k, L_SHOULDER] - h.frames[k, R_SHOULDER]
    assert (np.sum(shoulders * left, axis=1) > 0.9 * h.body.shoulder_width).all()


@pytest.mark.parametrize("name", NAMES)
def test_torso_height_plausible(name: str) -> None:
    for seed in SEEDS:
        f = human(name, seed).frames
        z = f[:, TORSO, 2]
        if name in UPRIGHT:
            assert 0.9 <= z.min() and z.max() <= 1.4
        else:
            # Crouching over the low robot points, but never lying on the floor.
            assert z.min() >= 0.4 and z.max() <= 1.4
    # At the end of at_place_then_leave the person stands upright again.
    assert 0.9 <= human("at_place_then_leave", 0).frames[-1, TORSO, 2] <= 1.4
    # With the floor 0.8 m below the base (robot on a table) the same scenario is done standing.
    raised = ScriptedHuman(name, seed=0, floor_z=-0.8).frames
    assert 0.9 <= (raised[:, TORSO, 2] + 0.8).min() and (raised[:, TORSO, 2] + 0.8).max() <= 1.4


@pytest.mark.parametrize("name", NAMES)
def test_deterministic_per_seed(name: str) -> None:
    a, b = ScriptedHuman(name, seed=7), ScriptedHuman(name, seed=7)
    np.testing.assert_array_equal(a.frames, b.frames)
    assert a.phases == b.phases
    # Different seeds give different people and motions.
    c = ScriptedHuman(name, seed=8)
    assert c.frames.shape != a.frames.shape or not np.allclose(c.frames, a.frames, atol=1e-3)
    # A seed given to reset overrides; the episode of a seed is the same however it is reached.
    c.reset(7)
    np.testing.assert_array_equal(c.frames, a.frames)
    # reset() without a seed draws the next episode, reproducibly from the first seed.
    a.reset()
    b.reset()
    np.testing.assert_array_equal(a.frames, b.frames)
    assert a.frames.shape != c.frames.shape or not np.allclose(a.frames, c.frames, atol=1e-3)


@pytest.mark.parametrize("name", NAMES)
def test_human_source_interface(name: str) -> None:
    h = human(name, 0)
    assert isinstance(h, HumanSource) and h.rate_hz == 30.0
    assert h.duration == pytest.approx((h.n_frames - 1) / 30.0)
    p = h.pose(1.01)
    assert isinstance(p, HumanPose) and p.complete and p.time == pytest.approx(1.01)
    np.testing.assert_allclose(p.positions, 0.7 * h.frames[30] + 0.3 * h.frames[31], atol=1e-9)
    o = h.observe(1.01)
    assert o.time == pytest.approx(1.0)
    np.testing.assert_array_equal(o.positions, h.frames[30])
    # After the scenario the person holds still.
    assert h.duration is not None
    np.testing.assert_array_equal(h.pose(h.duration + 5.0).positions, h.frames[-1])
    # Phases are ordered, inside the motion, and named.
    ends = [0.0]
    for phase, t0, t1 in h.phases:
        assert isinstance(phase, str) and t0 >= ends[-1] - 1e-9 and t1 > t0
        ends.append(t1)
    assert ends[-1] <= h.duration + 1e-6
    assert h.phase_at(h.phases[0][1]) == h.phases[0][0]


# --------------------------------------------------------------------------------------------
# Scenario geometry


def test_approach_stay_leave_geometry() -> None:
    for seed in SEEDS:
        h = human("approach_stay_leave", seed)
        f = h.frames
        d = np.linalg.norm(f - TARGET, axis=-1).min(axis=1)  # closest body point per frame
        k = int(d.argmin())
        assert d[k] < 1.0
        assert d[0] > 2.0 and d[-1] > 2.0 and d[k:].max() > 2.0
        stay = next(p for p in h.phases if p[0] == "stay")
        i = round(0.5 * (stay[1] + stay[2]) * 30)
        assert 0.8 <= np.linalg.norm(f[i, TORSO, :2]) <= 1.2
        assert stay[2] - stay[1] >= 3.0
        bearing = math.degrees(math.atan2(f[0, TORSO, 1], f[0, TORSO, 0]))
        assert abs(bearing) <= 31.0
        assert 2.4 <= np.linalg.norm(f[0, TORSO, :2]) <= 3.1
    # Parameters override the defaults.
    near = ScriptedHuman("approach_stay_leave", seed=0, stay_distance=0.8, variation=0.0)
    assert np.linalg.norm(near.frames[:, TORSO, :2], axis=1).min() == pytest.approx(0.8, abs=0.03)


def test_arm_body_head_areas() -> None:
    for seed in SEEDS:
        h = human("arm_body_head", seed)
        f = h.frames
        names = [p[0] for p in h.phases]
        assert {"I_arm", "II_body", "III_head"} <= set(names)
        assert names.index("I_arm") < names.index("II_body") < names.index("III_head")

        def closest(phase: str, region: str, h: ScriptedHuman = h, f: np.ndarray = f) -> float:
            (t0, t1) = next((a, b) for n, a, b in h.phases if n == phase)
            s = slice(round(t0 * 30), round(t1 * 30) + 1)
            pts = list(REGION_POINTS[region])
            return float(np.linalg.norm(f[s][:, pts] - TARGET, axis=-1).min())

        assert 1.2 <= np.linalg.norm(f[0, TORSO, :2]) <= 1.4
        assert closest("I_arm", "arms") < closest("start", "arms") - 0.2
        assert closest("I_arm", "torso") > closest("start", "torso") - 0.15
        assert closest("II_body", "torso") < closest("start", "torso") - 0.15
        assert closest("III_head", "head") < closest("II_body", "head") - 0.15
        # Back at the start at the end.
        np.testing.assert_allclose(f[-1, TORSO, :2], f[0, TORSO, :2], atol=0.05)


def test_beside_path_disturbs_but_leaves_endpoints() -> None:
    for seed in SEEDS:
        head = human("beside_path", seed).frames[:, HEAD]
        assert segment_distance(head, PICK, PLACE).max() < 0.6
        assert np.linalg.norm(head - PICK, axis=1).min() > 0.6
        assert np.linalg.norm(head - PLACE, axis=1).min() > 0.6
        assert (head[:, 0] > 0.6).all()  # on the person's (+x) side of the path
    # Standing on a floor 0.8 m below the base, the person stands 0.8-1.0 m out in +x.
    f = ScriptedHuman("beside_path", seed=0, floor_z=-0.8).frames
    assert 0.75 <= f[:, TORSO, 0].mean() <= 1.05
    assert segment_distance(f[:, HEAD], PICK, PLACE).max() < 0.6


def test_at_place_then_leave_geometry() -> None:
    for seed in SEEDS:
        h = human("at_place_then_leave", seed)
        d = np.linalg.norm(h.frames[:, HEAD] - PLACE, axis=1)
        assert d[0] < 0.6 and d[-1] > 1.5
        near = next(p for p in h.phases if p[0] == "near_place")
        assert near[2] - near[1] >= 6.0
        assert d[: round(near[2] * 30)].max() < 0.6
        body = np.linalg.norm(h.frames[-1] - PLACE, axis=-1).min()
        assert body > 1.5
        assert np.linalg.norm(h.frames[-1, TORSO, :2]) > 2.0


def test_out_of_reach_stays_away() -> None:
    for seed in SEEDS:
        f = human("out_of_reach", seed).frames
        for point in (TARGET, PICK, PLACE):
            assert np.linalg.norm(f - point, axis=-1).min() > 1.5


# --------------------------------------------------------------------------------------------
# Errors


def test_unknown_scenario_and_params() -> None:
    with pytest.raises(ValueError, match=r"did you mean 'approach_stay_leave'.*out_of_reach"):
        ScriptedHuman("approach_stay")
    with pytest.raises(ValueError, match=r"stay_distance.*valid parameters: .*walk_speed"):
        ScriptedHuman("approach_stay_leave", stay_distanse=0.9)
    with pytest.raises(ValueError, match="walk_speed"):
        ScriptedHuman("approach_stay_leave", walk_speed=-1.0)
    with pytest.raises(ValueError, match="arm"):
        ScriptedHuman("arm_body_head", arm="both")
    with pytest.raises(ValueError, match="place"):
        ScriptedHuman("at_place_then_leave", place=(1.0, 2.0))
    with pytest.raises(ValueError, match="seed"):
        ScriptedHuman("out_of_reach", seed=-1)


# --------------------------------------------------------------------------------------------
# Procedural body


def test_body_shape_sample_and_validation() -> None:
    rng = np.random.default_rng(0)
    median = BodyShape()
    for _ in range(50):
        b = BodyShape.sample(rng)
        ratio = b.bone_lengths() / median.bone_lengths()
        assert (np.abs(ratio - 1.0) <= 0.1 + 1e-9).all()
    with pytest.raises(ValueError, match="upper_arm"):
        BodyShape(upper_arm=-0.2)
    with pytest.raises(ValueError, match="spread"):
        BodyShape.sample(rng, spread=1.0)


def test_arm_ik_exact_clamped_and_elbow_down() -> None:
    rng = np.random.default_rng(1)
    a, b = 0.26, 0.28
    shoulder = np.zeros((200, 3))
    direction = rng.normal(size=(200, 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    dist = rng.uniform(0.2, 0.9, size=200)
    target = dist[:, None] * direction
    pole = np.broadcast_to([-1.0, 0.35, -0.6], target.shape)
    elbow, hand = arm_ik(shoulder, target, a, b, pole)
    np.testing.assert_allclose(np.linalg.norm(elbow, axis=1), a, atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(hand - elbow, axis=1), b, atol=1e-9)
    reach = np.linalg.norm(hand, axis=1)
    inside = dist < 0.9 * 0.995 * (a + b)
    np.testing.assert_allclose(hand[inside], target[inside], atol=1e-9)
    assert (reach <= 0.995 * (a + b) + 1e-12).all()
    np.testing.assert_allclose(hand / reach[:, None], direction, atol=1e-9)
    # Reaching straight forward (+x): the elbow drops below the shoulder-hand line.
    e, h = arm_ik(np.zeros(3), [0.4, 0.0, 0.0], a, b, [-1.0, 0.35, -0.6])
    assert e[2] < -0.05 and np.allclose(h, [0.4, 0.0, 0.0])


def test_compose_and_fk() -> None:
    shape = BodyShape()
    f = compose_skeleton(shape, [1.0, 0.0, 1.2], math.pi, lean=0.3, head_pitch=0.2)
    np.testing.assert_allclose(limb_lengths(f), shape.bone_lengths(), atol=1e-12)
    assert f[NECK, 0] < 1.0  # leaning towards -x, the way it faces
    np.testing.assert_allclose(f[NECK], 0.5 * (f[L_SHOULDER] + f[R_SHOULDER]), atol=1e-12)
    # Zero angles: the arm hangs straight down from the shoulder.
    _, h = arm_fk(
        np.zeros(3), [1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0], LEFT, [0.0, 0.0, 0.0], 0.26, 0.28
    )
    np.testing.assert_allclose(h, [0.0, 0.0, -0.54], atol=1e-12)
    # Flexion swings forward, abduction out to the arm's side.
    _, h = arm_fk(
        np.zeros(3), [1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0], RIGHT, [0.5, 0.3, 0.4], 0.26, 0.28
    )
    assert h[0] > 0 and h[1] < 0


def test_profiles_and_posture() -> None:
    assert min_jerk(0.0) == 0.0 and min_jerk(1.0) == 1.0 and min_jerk(0.5) == pytest.approx(0.5)
    profile, duration = walk_profile(2.0, 1.0, ramp=0.8)
    assert duration == pytest.approx(2.8)
    u = np.linspace(0.0, 1.0, 2801)
    x = profile(u) * 2.0
    v = np.gradient(x, u * duration)
    assert x[0] == 0.0 and x[-1] == pytest.approx(2.0) and (np.diff(x) >= -1e-12).all()
    assert v.max() == pytest.approx(1.0, abs=1e-3) and abs(v[0]) < 1e-3 and abs(v[-1]) < 1e-3
    shape = BodyShape()
    p = lowered_head_posture(shape, 0.5)
    _, up = head_offset(shape, p)
    assert up - p.crouch == pytest.approx(head_offset(shape, Posture())[1] - 0.5, abs=1e-6)
    assert lowered_head_posture(shape, -1.0) == Posture()


def test_motion_plan_phases_and_reach() -> None:
    shape = BodyShape()
    plan = MotionPlan(shape, (1.2, 0.0), math.pi)
    target = np.array([0.95, 0.1, 1.15])  # within reach of the right shoulder (1.2, 0.15, 1.39)
    with plan.phase("reach"):
        plan.reach(RIGHT, target, move=1.0, hold=1.0, back=1.0)
    with plan.phase("walk"):
        plan.walk_to((2.0, 0.0), 1.0, heading=0.0)
    motion = plan.render()
    assert [p[0] for p in motion.phases] == ["reach", "walk"]
    i = round(1.5 * 30)
    np.testing.assert_allclose(motion.frames[i, 8], target, atol=1e-9)  # right hand on target
    np.testing.assert_allclose(motion.frames[-1, TORSO, :2], [2.0, 0.0], atol=1e-3)
    assert facing(motion.frames[-1:])[0] @ [1.0, 0.0, 0.0] > 0.999  # turned to heading 0
    np.testing.assert_allclose(
        limb_lengths(motion.frames),
        np.broadcast_to(shape.bone_lengths(), (motion.frames.shape[0], 8)),
        atol=1e-9,
    )
