"""HumanSource behaviour: array replay, interpolation, masks, perception effects, resolution."""

import math

import numpy as np
import pytest
from people import STANDING, walking_person

from hri_gym.humans import ArrayHuman, HumanPose, PerceivedHuman, PerceptionModel, make_human
from hri_gym.humans.skeleton import L_HAND, N_JOINTS


def test_pose_interpolates_between_frames_and_holds_after_the_end():
    poses = walking_person(2.0, 1.0, 1.0)  # 31 frames, 1 m/s towards the robot
    human = ArrayHuman(poses)
    assert human.duration == pytest.approx(1.0)
    np.testing.assert_allclose(human.pose(0.5 / 30).positions[:, 0], 2.0 - 0.5 / 30, atol=1e-12)
    np.testing.assert_allclose(human.pose(5.0).positions, poses[-1])
    np.testing.assert_allclose(human.positions_at(0.25), human.pose(0.25).positions)
    _k, a, b, w = human.keyframes(0.25)
    np.testing.assert_allclose(a + w * (b - a), human.positions_at(0.25), atol=1e-12)


def test_observe_returns_the_latest_frame_with_its_capture_time():
    human = ArrayHuman(walking_person(2.0, 1.0, 1.0))
    seen = human.observe(0.1 + 0.01)
    assert seen.time == pytest.approx(3 / 30)
    np.testing.assert_allclose(seen.positions, human.frames[3])


def test_loop_replays_from_the_start():
    human = ArrayHuman(walking_person(2.0, 1.0, 1.0), loop=True)
    assert human.duration is None
    np.testing.assert_allclose(human.positions_at(31 / 30), human.frames[0])


def test_missing_joints_are_masked_in_observe_and_filled_in_pose():
    poses = walking_person(2.0, 1.0, 1.0)
    poses[10:15, L_HAND] = np.nan
    mask = np.ones(poses.shape[:2], dtype=bool)
    mask[20, 0] = False
    human = ArrayHuman(poses, mask=mask)
    seen = human.observe(12 / 30)
    assert not seen.valid[L_HAND] and np.isnan(seen.positions[L_HAND]).all()
    assert not human.observe(20 / 30).valid[0]
    truth = human.pose(12 / 30)
    assert truth.complete
    # Filled by interpolating across the gap: exact for this constant-speed walk.
    np.testing.assert_allclose(truth.positions[L_HAND], walking_person(2.0, 1.0, 1.0)[12, L_HAND], atol=1e-12)


def test_bad_arrays_are_rejected_with_clear_errors():
    with pytest.raises(ValueError, match=r"\(\.\.\., 9, 3\)"):
        ArrayHuman(np.zeros((10, 8, 3)))
    with pytest.raises(ValueError, match="mask must have shape"):
        ArrayHuman(walking_person(2, 1, 1), mask=np.ones((3, 9), dtype=bool))
    bad = walking_person(2, 1, 1)
    bad[:, 2] = np.nan
    with pytest.raises(ValueError, match="'head' is missing in every frame"):
        ArrayHuman(bad)
    with pytest.raises(ValueError, match="rate_hz"):
        ArrayHuman(walking_person(2, 1, 1), rate_hz=0.0)


def test_human_pose_marks_non_finite_joints_invalid():
    p = STANDING.copy()
    p[3] = np.inf
    pose = HumanPose(p)
    assert not pose.valid[3] and pose.valid.sum() == N_JOINTS - 1 and not pose.complete
    with pytest.raises(ValueError):
        pose.positions[0, 0] = 1.0  # read-only value object


def test_perception_noise_is_seeded_per_frame_and_leaves_truth_alone():
    base = ArrayHuman(walking_person(2.0, 1.0, 2.0))
    seen = PerceivedHuman(base, noise_std=0.02)
    seen.reset(5)
    first = seen.observe(0.5).positions
    _ = seen.observe(1.0)
    np.testing.assert_array_equal(seen.observe(0.5).positions, first)  # order-independent
    err = np.array([seen.observe(k / 30).positions - base.frames[k] for k in range(60)])
    assert 0.015 < err.std() < 0.025
    np.testing.assert_array_equal(seen.pose(0.5).positions, base.pose(0.5).positions)
    seen.reset(6)
    assert not np.allclose(seen.observe(0.5).positions, first)


def test_dropped_frames_repeat_the_last_delivered_frame():
    seen = PerceivedHuman(ArrayHuman(walking_person(2.0, 1.0, 3.0)), drop_rate=0.5)
    seen.reset(0)
    times = np.array([seen.observe(k / 30).time for k in range(90)])
    ages = np.arange(90) / 30 - times
    assert (ages >= -1e-12).all() and ages.max() > 0  # some frames were stale
    assert np.all(np.diff(times) >= -1e-12)  # never goes back in time


def test_covered_camera_reports_no_joints():
    seen = PerceivedHuman(ArrayHuman(walking_person(2.0, 1.0, 3.0)), covered=[(1.0, 2.0)])
    seen.reset(0)
    assert not seen.observe(0.9).camera_covered
    covered = seen.observe(1.5)
    assert covered.camera_covered and not covered.valid.any() and np.isnan(covered.positions).all()
    assert not seen.observe(2.1).camera_covered


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"noise_std": -0.1}, "noise_std"),
        ({"drop_rate": 1.0}, "drop_rate"),
        ({"joint_loss_rate": math.nan}, "joint_loss_rate"),
        ({"covered": ((2.0, 1.0),)}, "covered"),
    ],
)
def test_perception_model_validates(kwargs, match):
    with pytest.raises(ValueError, match=match):
        PerceptionModel(**kwargs)


def test_make_human_resolves_names_and_sources():
    source = ArrayHuman(walking_person(2, 1, 1))
    assert make_human(source) is source
    scripted = make_human("out_of_reach", floor_z=-0.8)
    scripted.reset(0)
    assert scripted.pose(0.0).positions[:, 2].min() > -0.8
    with pytest.raises(ValueError, match="scenario"):
        make_human("no_such_scenario")
    with pytest.raises(ValueError, match="HumanSource"):
        make_human(42)  # type: ignore[arg-type]


def test_observed_poses_are_read_only_in_copies_too() -> None:
    import copy
    import pickle

    rng = np.random.default_rng(0)
    mask = rng.random((20, 9)) > 0.2
    source = ArrayHuman(rng.normal(size=(20, 9, 3)), mask=mask)
    source.observe(0.2)  # a cached pose goes into the copies too
    for human in (source, copy.deepcopy(source), pickle.loads(pickle.dumps(source))):
        pose = human.observe(0.2)
        expected = HumanPose(human.frames[6], mask[6], time=0.2)  # the checked constructor
        np.testing.assert_array_equal(pose.positions, expected.positions)
        np.testing.assert_array_equal(pose.valid, expected.valid)
        with pytest.raises(ValueError, match="read-only"):
            pose.positions[0, 0] = 1.0
    with pytest.raises(ValueError, match="from_masked"):
        HumanPose.from_masked(np.zeros((9, 3)), np.ones(9, dtype=bool), 0.0)  # writeable: not masked_readonly's


def test_array_positions_at_is_its_numpy_reference() -> None:
    """The compiled blend gives the numpy blend's numbers to the bit: before the start, between
    frames, past the end (held) and looping (wrapped); a time that is not finite is refused."""
    import numpy as np
    import pytest

    from hri_gym.humans.source import ArrayHuman

    rng = np.random.default_rng(11)
    frames = rng.normal(size=(17, 9, 3))
    for loop in (False, True):
        source = ArrayHuman(frames, rate_hz=30.0, loop=loop)
        for t in (-1.0, 0.0, 1 / 30, *rng.uniform(-0.5, 2.0, 300), 16 / 30, 5.0):
            np.testing.assert_array_equal(source.positions_at(t), source.positions_at_reference(t))
    for bad in (float("nan"), float("inf")):
        with pytest.raises(ValueError, match="finite time"):
            ArrayHuman(frames).positions_at(bad)
