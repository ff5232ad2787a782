"""Live skeletons on synthetic frames with known answers: Table 3.1 mapping, depth anchoring,
the scale of eq. 3.1 and its fallbacks, each check of thesis 3.5, the covered camera, the world
transform. numpy only (no camera, no MediaPipe)."""

import math

import numpy as np
import pytest

from hri_gym.humans.live import pose as lp
from hri_gym.humans.live.camera import CameraPose, Intrinsics, look_at
from hri_gym.humans.live.pose import Landmarks, PoseConfig, SkeletonBuilder, map_landmarks
from hri_gym.humans.live.synthetic import (
    KNOWN_ANSWER_TOLERANCE,
    body_points,
    landmarks_from_points,
    render_depth,
    true_skeleton,
)
from hri_gym.humans.skeleton import (
    HEAD,
    L_ELBOW,
    L_HAND,
    L_SHOULDER,
    N_JOINTS,
    NECK,
    R_ELBOW,
    R_HAND,
    R_SHOULDER,
    TORSO,
)

INTR = Intrinsics(640, 480, 600.0, 605.0, 321.5, 238.0)
#: A camera 1.3 m up, 0.2 m aside, looking down slightly at a person about 2 m away.
CAM = look_at((0.2, -0.1, 1.3), (2.0, 0.3, 1.0))
LM = {name: i for i, name in enumerate(lp.LANDMARK_NAMES)}


def scene(mp_scale=1.0, **body):
    points = body_points(**body)
    return points, landmarks_from_points(points, INTR, mp_scale), render_depth(INTR, points)


def expected_world(points):
    return CAM.to_world(true_skeleton(points))


def builder(**cfg):
    return SkeletonBuilder(INTR, CAM, PoseConfig(**cfg))


# -- Table 3.1 ----------------------------------------------------------------------------------


def test_mapping_is_table_3_1():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(33, 3))
    out = map_landmarks(x)
    np.testing.assert_allclose(out[TORSO], (x[11] + x[12] + x[23] + x[24]) / 4)
    np.testing.assert_allclose(out[NECK], (x[11] + x[12]) / 2)
    np.testing.assert_allclose(out[HEAD], x[LM["nose"]])
    for j, name in ((L_SHOULDER, "left_shoulder"), (R_SHOULDER, "right_shoulder"),
                    (L_ELBOW, "left_elbow"), (R_ELBOW, "right_elbow")):
        np.testing.assert_allclose(out[j], x[LM[name]])
    np.testing.assert_allclose(out[L_HAND], (x[LM["left_index"]] + x[LM["left_pinky"]]) / 2)
    np.testing.assert_allclose(out[R_HAND], (x[LM["right_index"]] + x[LM["right_pinky"]]) / 2)
    # batched and 2D (pixels) alike
    assert map_landmarks(np.zeros((4, 33, 2))).shape == (4, 9, 2)
    with pytest.raises(ValueError, match="33"):
        map_landmarks(np.zeros((17, 3)))


# -- anchoring and scale: known answers ---------------------------------------------------------


@pytest.mark.parametrize("mp_scale", [1.0, 0.8, 1.3])
@pytest.mark.parametrize("body", [{}, {"distance": 2.6, "lateral": -0.3, "yaw": 0.4}, {"size": 0.85, "distance": 1.4}])
def test_known_answer_within_1cm(mp_scale, body):
    points, lms, depth = scene(mp_scale, **body)
    frame = builder().build(lms, depth, 0.0)
    assert frame.accepted, frame.reason
    assert frame.valid.all()
    assert frame.anchor == L_SHOULDER
    assert frame.scale_pair == (L_SHOULDER, R_SHOULDER)
    assert frame.scale == pytest.approx(mp_scale, rel=1e-3)
    err = np.linalg.norm(frame.positions - expected_world(points), axis=1)
    assert (err < KNOWN_ANSWER_TOLERANCE).all(), err
    # the camera-frame skeleton too, and the pixels
    assert (np.linalg.norm(frame.camera_positions - true_skeleton(points), axis=1) < KNOWN_ANSWER_TOLERANCE).all()
    np.testing.assert_allclose(frame.pixels, map_landmarks(INTR.project(points)), atol=1e-9)


def test_anchor_falls_back_right_shoulder_then_nose():
    points, lms, depth = scene(mp_scale=1.2)
    truth = expected_world(points)
    b = builder()
    px = INTR.project(points)

    def hole(d, name, r=12):
        d = d.copy()
        u, v = np.round(px[LM[name]]).astype(int)
        d[max(v - r, 0) : v + r + 1, max(u - r, 0) : u + r + 1] = 0.0
        return d

    no_left = hole(depth, "left_shoulder")
    f = b.build(lms, no_left, 0.0)
    assert f.accepted and f.anchor == R_SHOULDER
    # the left shoulder's depth is gone, so the scale comes from the right shoulder and elbow
    assert f.scale_pair == (R_SHOULDER, R_ELBOW)
    assert f.scale == pytest.approx(1.2, rel=1e-3)
    assert (np.linalg.norm(f.positions - truth, axis=1) < KNOWN_ANSWER_TOLERANCE).all()

    no_shoulders = hole(no_left, "right_shoulder")
    b.reset()
    f = b.build(lms, no_shoulders, 0.0)
    assert f.accepted and f.anchor == HEAD
    assert f.scale_pair == (L_ELBOW, L_HAND)  # no shoulder depth: elbow-hand
    assert (np.linalg.norm(f.positions - truth, axis=1) < KNOWN_ANSWER_TOLERANCE).all()

    no_anchor = hole(no_shoulders, "nose")
    b.reset()
    f = b.build(lms, no_anchor, 0.0)
    assert f.reason == lp.NO_ANCHOR_DEPTH
    assert not f.valid.any() and np.isnan(f.positions).all() and not f.covered


def test_scale_falls_back_to_shoulder_elbow_when_a_shoulder_is_occluded():
    points, lms, depth = scene(mp_scale=0.9)
    vis = lms.visibility.copy()
    vis[LM["right_shoulder"]] = 0.05  # occluded
    f = builder().build(Landmarks(lms.pixels, lms.world, vis), depth, 0.0)
    assert f.accepted
    assert f.anchor == L_SHOULDER and f.scale_pair == (L_SHOULDER, L_ELBOW)
    assert f.scale == pytest.approx(0.9, rel=1e-3)
    # joints made of the occluded landmark are masked; the rest are right
    assert not f.valid[[R_SHOULDER, NECK, TORSO]].any()
    ok = f.valid
    assert ok.sum() == N_JOINTS - 3
    assert (np.linalg.norm(f.positions[ok] - expected_world(points)[ok], axis=1) < KNOWN_ANSWER_TOLERANCE[ok]).all()


def test_no_scale_pair_rejects():
    points, lms, _ = scene()
    only = render_depth(INTR, points, which=[LM["left_shoulder"]], background=0.0)
    f = builder().build(lms, only, 0.0)
    assert f.reason == lp.NO_SCALE and not f.valid.any()


def test_small_depth_holes_do_not_move_the_anchor():
    points, lms, depth = scene()
    u, v = np.round(INTR.project(points)[LM["left_shoulder"]]).astype(int)
    d = depth.copy()
    d[v, u] = 0.0
    d[v - 1, u + 1] = 0.0
    f = builder().build(lms, d, 0.0)
    assert f.accepted and f.anchor == L_SHOULDER
    assert (np.linalg.norm(f.positions - expected_world(points), axis=1) < KNOWN_ANSWER_TOLERANCE).all()


def test_scale_about_torso_is_the_thesis_wording():
    """Anchor mode on a zero-thickness body (the thesis's assumptions): MediaPipe's shape placed
    about the torso instead of the measured anchor."""
    def thesis_scene(mp_scale):
        points = body_points()
        return points, landmarks_from_points(points, INTR, mp_scale), render_depth(INTR, points, skin=False)

    points, lms, depth = thesis_scene(1.0)
    f = builder(scale_about="torso", depth_mode="anchor").build(lms, depth, 0.0)
    assert np.linalg.norm(f.positions - expected_world(points), axis=1).max() < 0.01
    # with a wrong MediaPipe scale the torso, not the measured anchor, stays put
    points, lms, depth = thesis_scene(1.25)
    f = builder(scale_about="torso", depth_mode="anchor").build(lms, depth, 0.0)
    err = np.linalg.norm(f.camera_positions[L_SHOULDER] - true_skeleton(points)[L_SHOULDER])
    assert err > 0.02
    g = builder(depth_mode="anchor").build(lms, depth, 0.0)
    assert np.linalg.norm(g.camera_positions[L_SHOULDER] - true_skeleton(points)[L_SHOULDER]) < 1e-3


# -- masks: half out of frame, low visibility ---------------------------------------------------


def test_person_half_out_of_frame_masks_the_missing_side():
    # the person's left side (image right) lies beyond the right border
    points, lms, depth = scene(lateral=0.95, distance=2.0)
    px = INTR.project(points)
    assert px[LM["left_shoulder"], 0] > INTR.width and px[LM["right_shoulder"], 0] < INTR.width
    f = builder().build(lms, depth, 0.0)
    assert f.accepted
    assert f.anchor == R_SHOULDER and f.scale_pair == (R_SHOULDER, R_ELBOW)
    gone = [TORSO, NECK, L_SHOULDER, L_ELBOW, L_HAND]
    assert not f.valid[gone].any() and np.isnan(f.positions[gone]).all()
    ok = [HEAD, R_SHOULDER, R_ELBOW, R_HAND]
    assert f.valid[ok].all()
    assert (np.linalg.norm(f.positions[ok] - expected_world(points)[ok], axis=1) < KNOWN_ANSWER_TOLERANCE[ok]).all()


def test_edge_margin_and_visibility_threshold():
    _, lms, depth = scene()
    vis = lms.visibility.copy()
    vis[LM["left_index"]] = 0.29
    f = builder().build(Landmarks(lms.pixels, lms.world, vis), depth, 0.0)
    assert not f.valid[L_HAND] and f.valid.sum() == 8
    f = builder(min_visibility=0.2).build(Landmarks(lms.pixels, lms.world, vis), depth, 0.0)
    assert f.valid.all()
    # a margin as wide as the image masks everything, so no anchor is left
    f = builder(edge_margin=400).build(lms, depth, 0.0)
    assert f.reason == lp.NO_ANCHOR_DEPTH


# -- the checks of thesis 3.5, each on frames built to trip it -----------------------------------


def test_scale_out_of_range_is_rejected():
    for mp_scale in (2.5, 0.4):
        _, lms, depth = scene(mp_scale)
        f = builder().build(lms, depth, 0.0)
        assert f.reason == lp.SCALE_OUT_OF_RANGE, mp_scale
        assert f.scale == pytest.approx(mp_scale, rel=1e-3)
        assert not f.valid.any() and not f.covered
    _, lms, depth = scene(2.5)
    assert builder(scale_range=(0.5, 3.0)).build(lms, depth, 0.0).accepted


def test_short_measured_limb_is_rejected():
    # a doll-sized "person" (shoulders 19 cm x 0.25 apart) with a plausible scale factor
    _, lms, depth = scene(mp_scale=1.0, size=0.25, distance=0.9)
    b = builder()
    f = b.build(lms, depth, 0.0)
    assert f.reason == lp.SHORT_LIMB
    assert f.limb_length == pytest.approx(0.38 * 0.25, rel=1e-3)
    assert 0.5 <= f.scale <= 2
    assert builder(min_limb_length=0.05).build(lms, depth, 0.0).accepted


def test_wrong_depth_at_a_scale_joint_hands_over_then_trips_the_scale_check():
    # the right shoulder's depth hits the wall behind the person: an impossible shoulder width,
    # so the next pair (left upper arm) gives the scale and the right shoulder is off the body
    points, lms, depth = scene()
    px = INTR.project(points)

    def wall(d, name):
        u, v = np.round(px[LM[name]]).astype(int)
        d[v - 12 : v + 13, u - 12 : u + 13] = 4.0

    d = depth.copy()
    wall(d, "right_shoulder")
    f = builder().build(lms, d, 0.0)
    assert f.accepted and f.scale_pair == (L_SHOULDER, L_ELBOW)
    assert f.sources[R_SHOULDER] == "model:off_body"
    assert (np.linalg.norm(f.positions - expected_world(points), axis=1) < KNOWN_ANSWER_TOLERANCE).all()
    # every pair that could give the scale is impossible: rejected, with the first pair's reason
    for name in ("left_elbow", "right_elbow"):
        wall(d, name)
    f = builder().build(lms, d, 0.0)
    assert f.reason == lp.SCALE_OUT_OF_RANGE and f.scale > 2 and f.scale_pair == (L_SHOULDER, R_SHOULDER)


def test_jump_between_consecutive_poses_is_rejected_then_a_new_track_starts():
    b = builder()
    _, l0, d0 = scene()
    assert b.build(l0, d0, 0.0).accepted
    _, l1, d1 = scene(lateral=0.02)  # 2 cm: a person moving
    f = b.build(l1, d1, 1 / 30)
    assert f.accepted and f.jump_mse == pytest.approx(0.02**2, rel=1e-2)
    _, l2, d2 = scene(lateral=0.6)  # 58 cm in one frame: a wrong detection
    f = b.build(l2, d2, 2 / 30)
    assert f.reason == lp.JUMP and f.jump_mse > 0.3 and not f.valid.any()
    # compared with the last accepted pose, not the rejected one
    assert b.build(l1, d1, 3 / 30).accepted
    # after jump_reset_s without an accepted frame, the far pose starts a new track
    f = b.build(l2, d2, 3 / 30 + 0.1)
    assert f.reason == lp.JUMP
    assert b.build(l2, d2, 3 / 30 + 0.6).accepted
    assert dict(b.counts) == {"ok": 4, "jump": 2}


# -- nobody detected: covered camera or empty scene ---------------------------------------------


def test_covered_camera_when_nobody_detected_and_depth_too_close():
    b = builder()
    covered = np.full((480, 640), 0.05, dtype=np.float32)
    f = b.build(None, covered, 0.0)
    assert f.covered and f.reason == lp.COVERED and not f.valid.any()
    # a lens covered from up close gives no depth at all: covered too (by default)
    blank = np.zeros((480, 640), dtype=np.float32)
    assert b.build(None, blank, 0.1).covered
    assert not builder(no_depth_is_close=False).build(None, blank, 0.1).covered
    # mostly close, not enough
    partly = np.full((480, 640), 3.0, dtype=np.float32)
    partly[:200] = 0.05
    f = b.build(None, partly, 0.2)
    assert not f.covered and f.reason == lp.NO_PERSON
    # an empty room: nobody, not covered
    room = np.full((480, 640), 3.5, dtype=np.float32)
    f = b.build(None, room, 0.3)
    assert f.reason == lp.NO_PERSON and not f.covered
    pose = f.to_pose()
    assert not pose.valid.any() and not pose.camera_covered
    assert b.counts[lp.COVERED] == 2 and b.counts[lp.NO_PERSON] == 2
    # a detected person is never reported covered (the check is for empty detections)
    _, lms, _ = scene()
    assert not b.build(lms, covered, 0.4).covered


def test_to_pose_and_summary():
    _, lms, depth = scene()
    f = builder().build(lms, depth, 1.5)
    pose = f.to_pose()
    assert pose.time == 1.5 and pose.complete
    assert f.to_pose(time=0.2).time == 0.2
    assert "anchor left shoulder" in f.summary() and "(shoulders)" in f.summary()
    assert "covered" in builder().build(None, np.zeros((480, 640), np.float32), 0).summary()


# -- intrinsics and camera pose -----------------------------------------------------------------


def test_deproject_inverts_project():
    rng = np.random.default_rng(1)
    pts = rng.uniform((-1, -1, 0.5), (1, 1, 4), size=(50, 3))
    uv = INTR.project(pts)
    np.testing.assert_allclose(INTR.deproject(uv, pts[:, 2]), pts, atol=1e-12)
    assert np.isnan(INTR.project([0.0, 0.0, -1.0])).all()
    i2 = Intrinsics.from_fov(640, 480, 69.0)
    assert i2.fx == pytest.approx(320 / math.tan(math.radians(34.5)))
    with pytest.raises(ValueError, match="fx"):
        Intrinsics(640, 480, -1.0, 600, 320, 240)
    with pytest.raises(ValueError, match="width"):
        Intrinsics(0, 480, 600, 600, 320, 240)


def test_camera_pose_round_trip_and_look_at():
    p = np.array([[2.0, 0.3, 1.0], [1.0, -0.5, 1.5]])
    np.testing.assert_allclose(CAM.to_world(CAM.to_camera(p)), p, atol=1e-12)
    # look_at: the target lies on the optical axis, image "down" points down in the world
    c = CAM.to_camera([2.0, 0.3, 1.0])
    assert abs(c[0]) < 1e-12 and abs(c[1]) < 1e-12 and c[2] > 0
    assert CAM.rotation[:, 1] @ [0, 0, 1] < 0
    np.testing.assert_allclose(CameraPose.from_matrix(CAM.matrix).matrix, CAM.matrix, atol=1e-12)


def test_config_rejects_bad_settings():
    for kwargs in ({"min_visibility": 2}, {"depth_window": 4}, {"scale_range": (2, 1)},
                   {"max_jump_mse": 0}, {"scale_about": "hips"}, {"covered_fraction": 0}):
        with pytest.raises(ValueError, match="PoseConfig"):
            PoseConfig(**kwargs)
    with pytest.raises(ValueError, match="33"):
        Landmarks(np.zeros((9, 2)), np.zeros((9, 3)), np.zeros(9))


def test_detector_switching_between_two_people_is_rejected():
    """Two people 0.8 m apart: a detector that jumps from one to the other (thesis Fig. 3.8b)
    is caught by the jump check; the first person's track goes on."""
    b = builder()
    _, near, d_near = scene(lateral=-0.4)
    _, far, d_far = scene(lateral=0.4, distance=2.2)
    outcomes = [b.build(lm, d, k / 30).reason
                for k, (lm, d) in enumerate([(near, d_near), (far, d_far), (near, d_near), (far, d_far)])]
    assert outcomes == [lp.OK, lp.JUMP, lp.OK, lp.JUMP]


def test_detector_specs(tmp_path):
    with pytest.raises(FileNotFoundError, match="does not exist"):
        lp.MediaPipeTasksPose(tmp_path / "pose_landmarker.task")
    with pytest.raises(FileNotFoundError, match="does not exist"):
        lp.make_detector(f"tasks:{tmp_path / 'missing.task'}")
    with pytest.raises(ValueError, match="unknown detector"):
        lp.make_detector("openpose")


def test_a_left_right_swap_by_the_detector_is_relabelled_to_the_track():
    """The detector exchanges left and right between two frames (as MediaPipe does on a blurred
    face): the frame matches the previous pose only with them exchanged, so it keeps the
    track's labels instead of being rejected as a jump."""
    _, lms, depth = scene()
    b = builder()
    first = b.build(lms, depth, 0.0)
    assert first.accepted
    swap = [0, 2, 1, 3, 5, 4, 6, 8, 7, 10, 9, 12, 11, 14, 13, 16, 15, 18, 17, 20, 19, 22, 21, 24, 23,
            26, 25, 28, 27, 30, 29, 32, 31]
    swapped = Landmarks(lms.pixels[swap], lms.world[swap], lms.visibility[swap])
    f = b.build(swapped, depth, 1 / 30)
    assert f.accepted and f.relabelled
    assert f.jump_mse < 1e-4
    np.testing.assert_allclose(f.positions, first.positions, atol=1e-6)
    # an ordinary next frame is not relabelled
    assert not b.build(lms, depth, 2 / 30).relabelled
    # with the thesis's anchor mode too
    b = builder(depth_mode="anchor")
    assert b.build(lms, depth, 0.0).accepted
    g = b.build(swapped, depth, 1 / 30)
    assert g.accepted and g.relabelled
