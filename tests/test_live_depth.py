"""Per-joint depth on rendered bodies with a true surface: a hand in front of the torso, a hole
in the depth, the skin-to-centre offset, off-body samples, and the thesis's anchor mode beside
it. numpy only."""

import numpy as np
import pytest

from hri_gym.humans.live.accuracy import measure_accuracy
from hri_gym.humans.live.camera import CameraPose, Intrinsics
from hri_gym.humans.live.depth import (
    BODY_RADII,
    TORSO_HALF_WIDTH,
    depth_layers,
    surface_to_centre,
    torso_radius,
)
from hri_gym.humans.live.pose import Landmarks, PoseConfig, SkeletonBuilder, map_landmarks
from hri_gym.humans.live.synthetic import (
    BODY_LANDMARKS,
    body_points,
    landmarks_from_points,
    pose_arm,
    render_body,
    true_skeleton,
)
from hri_gym.humans.skeleton import (
    L_ELBOW,
    L_HAND,
    L_SHOULDER,
    N_JOINTS,
    R_ELBOW,
    R_SHOULDER,
    TORSO,
)

INTR = Intrinsics(640, 480, 613.2, 613.4, 319.9, 239.2)  # the D435's colour camera
CAMERA = CameraPose(np.eye(3), np.zeros(3))  # world = camera frame


def build(lms, depth, mode="per_joint", **cfg):
    return SkeletonBuilder(INTR, CAMERA, PoseConfig(depth_mode=mode, **cfg)).build(lms, depth, 0.0)


def with_depth_error(lms, landmark_ids, dz):
    """MediaPipe's world landmarks ``landmark_ids`` moved ``dz`` m along the optical axis."""
    world = lms.world.copy()
    world[list(landmark_ids), 2] += dz
    return Landmarks(lms.pixels, world, lms.visibility)


def hand_over_torso():
    """The left forearm across the belly, the hand about 0.14 m in front of the trunk's skin, the
    hips 1.8 m away."""
    shape = pose_arm(BODY_LANDMARKS, "left", (0.15, 1.0, -0.35), (-1.0, -0.05, -0.5))
    return body_points(distance=1.8, hip_below_camera=0.2, shape=shape)


# -- the pieces ----------------------------------------------------------------------------------


def test_depth_layers_split_a_hand_from_the_torso_and_report_holes():
    depth = np.full((40, 40), 2.0, dtype=np.float32)
    depth[:, :20] = 1.7  # a hand's edge, 0.3 m in front
    layers = depth_layers(depth, np.array([19.6, 20.0]), 7, (0.15, 8.0), 0.25, 0.05)
    assert [round(z, 3) for z, _ in layers] == [1.7, 2.0]
    assert sum(n for _, n in layers) == 49
    holed = depth.copy()
    holed[10:30, 10:30] = 0.0
    assert depth_layers(holed, np.array([20.0, 20.0]), 7, (0.15, 8.0), 0.25, 0.05) is None
    assert depth_layers(depth, np.array([np.nan, 3.0]), 7, (0.15, 8.0), 0.25, 0.05) is None
    assert depth_layers(depth, np.array([45.0, 3.0]), 7, (0.15, 8.0), 0.25, 0.05) is None


def test_surface_to_centre_moves_along_the_viewing_ray():
    skin = np.array([0.4, -0.3, 1.5])
    centre = surface_to_centre(skin, 0.06)
    assert np.linalg.norm(centre) == pytest.approx(np.linalg.norm(skin) + 0.06)
    np.testing.assert_allclose(np.cross(centre, skin), 0.0, atol=1e-12)  # same ray
    # the trunk is deeper seen from the side than from the front
    ls, rs = np.array([0.19, 0.0, 2.0]), np.array([-0.19, 0.0, 2.0])
    assert torso_radius(ls, rs, BODY_RADII[TORSO]) == pytest.approx(BODY_RADII[TORSO])
    side = torso_radius(np.array([0.0, 0.0, 1.81]), np.array([0.0, 0.0, 2.19]), BODY_RADII[TORSO])
    assert side == pytest.approx(TORSO_HALF_WIDTH)


def test_rendered_skin_lies_a_body_radius_in_front_of_each_joint():
    """The renderer's surface and the builder's radii agree at every joint of a frontal body,
    and per-joint depth returns the joints' centres, not the skin."""
    points = body_points(distance=2.0)
    depth = render_body(INTR, points)
    truth = true_skeleton(points)
    px = np.round(INTR.project(truth)).astype(int)
    skin = np.array([depth[v, u] for u, v in px])
    np.testing.assert_allclose(truth[:, 2] - skin, BODY_RADII, atol=6e-3)
    f = build(landmarks_from_points(points, INTR), depth)
    assert f.accepted and all(s == "depth" for s in f.sources)
    err = np.linalg.norm(f.camera_positions - truth, axis=1)
    assert err.max() < 0.01, err
    # the thesis's anchor is the shoulder's skin: the whole skeleton 6 cm too near
    g = build(landmarks_from_points(points, INTR), depth, mode="anchor")
    assert all(s == "model" for s in g.sources)
    np.testing.assert_allclose(truth[:, 2] - g.camera_positions[:, 2], BODY_RADII[L_SHOULDER], atol=5e-3)


# -- the scenes of the issue ---------------------------------------------------------------------


def test_hand_in_front_of_the_body_gets_its_own_depth():
    points = hand_over_torso()
    depth = render_body(INTR, points)
    truth = true_skeleton(points)
    # the scene does what it says: the forearm covers the torso's pixel, nearer than the trunk
    u, v = np.round(INTR.project(truth[TORSO])).astype(int)
    assert depth[v, u] < truth[TORSO, 2] - BODY_RADII[TORSO] - 0.1
    # MediaPipe puts the hand 0.3 m too far back (its weak axis)
    lms = with_depth_error(landmarks_from_points(points, INTR), (15, 17, 19, 21), 0.3)
    f = build(lms, depth)
    assert f.accepted, f.reason
    err = np.linalg.norm(f.camera_positions - truth, axis=1)
    assert f.sources[L_HAND] == "depth" and err[L_HAND] < 0.03, err
    # the torso's pixel sees the forearm, not the trunk: that sample is off the body
    assert f.sources[TORSO] == "model:off_body" and err[TORSO] < 0.03
    assert err.max() < 0.03, err
    # the thesis's method keeps MediaPipe's hand depth
    g = build(lms, depth, mode="anchor")
    assert g.accepted
    assert np.linalg.norm(g.camera_positions[L_HAND] - truth[L_HAND]) > 0.2


def test_a_hole_in_the_depth_falls_back_to_the_model_and_is_marked():
    points = body_points(distance=2.2, lateral=0.2)
    depth = render_body(INTR, points)
    truth = true_skeleton(points)
    u, v = np.round(INTR.project(truth[R_ELBOW])).astype(int)
    depth[v - 6 : v + 7, u - 6 : u + 7] = 0.0  # no depth at the right elbow
    lms = with_depth_error(landmarks_from_points(points, INTR), (14,), 0.15)  # MediaPipe's elbow off
    f = build(lms, depth)
    assert f.accepted and f.valid[R_ELBOW]
    assert f.sources[R_ELBOW] == "model:hole"
    assert [s for j, s in enumerate(f.sources) if j != R_ELBOW] == ["depth"] * (N_JOINTS - 1)
    # the fallback is the anchored, scaled MediaPipe estimate: its error is MediaPipe's
    elbow_err = f.camera_positions[R_ELBOW] - truth[R_ELBOW]
    assert elbow_err[2] == pytest.approx(0.15, abs=0.02) and np.abs(elbow_err[:2]).max() < 0.01
    others = np.delete(np.linalg.norm(f.camera_positions - truth, axis=1), R_ELBOW)
    assert others.max() < 0.01


def test_a_sample_off_the_body_at_an_edge_keeps_the_model():
    """MediaPipe puts the left hand's pixel just beside the hand: the patch sees the wall."""
    points = body_points(distance=1.8)
    depth = render_body(INTR, points, background=3.0)
    lms = landmarks_from_points(points, INTR)
    pixels = lms.pixels.copy()
    pixels[[17, 19]] += (25.0, 0.0)  # 25 px beside the hand: the wall
    f = build(Landmarks(pixels, lms.world, lms.visibility), depth)
    assert f.accepted and f.sources[L_HAND] == "model:off_body"
    assert abs(f.camera_positions[L_HAND, 2] - true_skeleton(points)[L_HAND, 2]) < 0.02


def test_a_hidden_shoulder_is_neither_anchor_nor_scale():
    """Seen from the side, the far shoulder's pixel sees the near side of the body: with a lower
    visibility it yields the anchor and the scale to visible joints."""
    points = body_points(distance=2.0, yaw=-1.2)  # the left side turned away
    depth = render_body(INTR, points)
    truth = true_skeleton(points)
    vis = np.ones(33)
    vis[[11, 13, 15, 17, 19, 21]] = 0.5  # the left arm is behind the body
    lms = landmarks_from_points(points, INTR, visibility=vis)
    f = build(lms, depth)
    assert f.accepted and f.anchor == R_SHOULDER and L_SHOULDER not in f.scale_pair
    err = np.linalg.norm(f.camera_positions - truth, axis=1)
    assert err[[TORSO, R_SHOULDER, R_ELBOW]].max() < 0.03, err
    assert f.sources[L_SHOULDER] == f.sources[L_ELBOW] == "model:hidden"
    assert build(lms, depth, mode="anchor").anchor == L_SHOULDER  # the thesis's order


def test_config_checks_the_new_settings():
    for kwargs, field in [({"depth_mode": "both"}, "depth_mode"), ({"joint_window": 4}, "joint_window"),
                          ({"body_radii": (0.1,) * 8}, "body_radii"), ({"layer_gap": 0.0}, "layer_gap"),
                          ({"model_depth_tolerance": (0.0,) * 9}, "model_depth_tolerance"),
                          ({"bone_tolerance": (-0.1, 0.5, 0.04)}, "bone_tolerance"),
                          ({"bone_tolerance": (0.2, 0.04)}, "bone_tolerance")]:
        with pytest.raises(ValueError, match=field):
            PoseConfig(**kwargs)


def test_per_joint_beats_the_thesis_anchor_on_noisy_rendered_scenes():
    """A small run of the accuracy table (docs): per-joint is nearer the truth on average and on
    the hands, every frame is accepted, no side swapped by per-joint."""
    results = measure_accuracy(n_scenes=4, families=("standing", "reaching", "side_view"))
    mean = {m: np.nanmean([np.nanmean(r.errors) for r in results if r.mode == m]) for m in ("anchor", "per_joint")}
    hands = {m: np.nanmean([np.nanmean(r.errors[:, L_HAND:]) for r in results if r.mode == m])
             for m in ("anchor", "per_joint")}
    assert mean["per_joint"] < 0.6 * mean["anchor"], mean
    assert hands["per_joint"] < 0.6 * hands["anchor"], hands
    assert all(r.accepted.all() for r in results)
    assert all(r.swaps == 0 for r in results if r.mode == "per_joint")
    assert map_landmarks(BODY_LANDMARKS).shape == (N_JOINTS, 3)
    assert L_ELBOW < L_HAND


def test_an_arm_pointing_at_the_camera_over_the_anchor_shoulder():
    """The left arm points at the camera and covers the left shoulder's pixel, which MediaPipe
    still reports as visible: the thesis anchors the whole skeleton on the arm (about 0.24 m
    too near); per-joint picks the anchor the other joints agree with."""
    shape = pose_arm(BODY_LANDMARKS, "left", (0.0, 0.0, -1.0), (0.0, -0.3, -1.0))
    points = body_points(distance=2.0, hip_below_camera=0.2, shape=shape)
    depth = render_body(INTR, points)
    truth = true_skeleton(points)
    u, v = np.round(INTR.project(truth[L_SHOULDER])).astype(int)
    assert depth[v, u] < truth[L_SHOULDER, 2] - 0.2  # the arm covers the shoulder
    lms = landmarks_from_points(points, INTR)
    thesis = build(lms, depth, mode="anchor")
    assert thesis.accepted and thesis.anchor == L_SHOULDER
    assert np.linalg.norm(thesis.camera_positions - truth, axis=1).min() > 0.2
    f = build(lms, depth)
    assert f.accepted and f.anchor == R_SHOULDER
    assert f.sources[L_SHOULDER] == "model:off_body"
    err = np.linalg.norm(f.camera_positions - truth, axis=1)
    assert err.max() < 0.05, err
