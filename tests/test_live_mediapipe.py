"""MediaPipe on a real photograph of a person (scikit-image's astronaut) with a synthetic depth
image: the joints found where a person would put them, in 2D and in 3D; nobody in a blank
image; a covered camera; the whole chain from a recorded session file to a LiveHuman."""

import numpy as np
import pytest

mp = pytest.importorskip("mediapipe", reason="mediapipe (the live extra) is not installed")
skimage_data = pytest.importorskip("skimage.data", reason="scikit-image is not installed")

from hri_gym.humans.live import pose as lp  # noqa: E402
from hri_gym.humans.live.camera import DEFAULT_CAMERA_POSE, ArrayCamera, Intrinsics  # noqa: E402
from hri_gym.humans.live.depth import BODY_RADII  # noqa: E402
from hri_gym.humans.live.pose import LivePipeline, MediaPipePose, SkeletonBuilder  # noqa: E402
from hri_gym.humans.live.synthetic import paste_image  # noqa: E402
from hri_gym.humans.skeleton import (  # noqa: E402
    HEAD,
    L_ELBOW,
    L_SHOULDER,
    NECK,
    R_ELBOW,
    R_SHOULDER,
)

#: Where a person looking at the 512 x 512 photo puts her joints (u, v pixel boxes). She faces
#: the camera, so her left shoulder is on the image's right; her left elbow is behind the helmet.
BOXES = {
    HEAD: ((180, 265), (95, 170)),  # the nose, in the middle of the face
    L_SHOULDER: ((265, 365), (195, 290)),
    R_SHOULDER: ((55, 155), (195, 290)),
    L_ELBOW: ((270, 390), (320, 450)),
    R_ELBOW: ((25, 135), (360, 480)),
}
ASTRO_INTR = Intrinsics.from_fov(512, 512, 37.0)  # about 765 px focal length
DISTANCE = 1.6


def astronaut_depth(shape=(512, 512)):
    """The person at 1.6 m in front of a wall at 3 m."""
    depth = np.full(shape, 3.0, dtype=np.float32)
    depth[20:, 20:490] = DISTANCE
    return depth


@pytest.fixture(scope="module")
def astronaut():
    return np.ascontiguousarray(skimage_data.astronaut())


@pytest.fixture(scope="module")
def detector():
    det = MediaPipePose()
    yield det
    det.close()


def test_astronaut_joints_found_where_a_person_would_put_them(astronaut, detector):
    detector.reset()
    for k in range(3):  # tracking mode: the first frame detects, the next ones track
        lms = detector.detect(astronaut, k / 30)
        assert lms is not None
    assert lms.n_people == 1
    # the thesis's method (the depth here is a flat board, not a body)
    builder = SkeletonBuilder(ASTRO_INTR, DEFAULT_CAMERA_POSE, lp.PoseConfig(depth_mode="anchor"))
    frame = builder.build(lms, astronaut_depth(), 0.1)
    assert frame.accepted, frame.reason
    for joint, ((u0, u1), (v0, v1)) in BOXES.items():
        u, v = frame.pixels[joint]
        assert u0 <= u <= u1 and v0 <= v <= v1, (joint, u, v)
    # the head, shoulders and elbows are observed with the default visibility threshold
    assert frame.valid[[HEAD, NECK, L_SHOULDER, R_SHOULDER, L_ELBOW, R_ELBOW]].all()
    # 3D: anchored at the left shoulder's depth, scaled by the shoulders (eq. 3.1)
    assert frame.anchor == L_SHOULDER and frame.scale_pair == (L_SHOULDER, R_SHOULDER)
    assert frame.camera_positions[L_SHOULDER, 2] == pytest.approx(DISTANCE, abs=1e-3)
    # per-joint: the anchor shoulder from depth, a body radius behind the board
    per_joint = SkeletonBuilder(ASTRO_INTR, DEFAULT_CAMERA_POSE).build(lms, astronaut_depth(), 0.1)
    assert per_joint.accepted, per_joint.reason
    a = per_joint.anchor
    assert a in (L_SHOULDER, R_SHOULDER) and per_joint.sources[a] == "depth"
    assert per_joint.camera_positions[a, 2] == pytest.approx(DISTANCE + BODY_RADII[a], abs=3e-3)
    width = np.linalg.norm(frame.positions[L_SHOULDER] - frame.positions[R_SHOULDER])
    assert 0.3 < width < 0.5 and 0.5 < frame.scale < 2
    p = frame.positions  # world: camera at the robot base looking along +x, person facing it
    assert p[HEAD, 2] > p[NECK, 2] > p[L_ELBOW, 2] and p[NECK, 2] > p[R_ELBOW, 2]
    assert p[L_SHOULDER, 1] < p[R_SHOULDER, 1]  # facing -x, her left is -y
    assert 1.2 < p[NECK, 0] < 2.0


def test_nobody_in_a_blank_image_and_a_covered_lens(detector):
    detector.reset()
    grey = np.full((480, 640, 3), 128, dtype=np.uint8)
    assert detector.detect(grey, 0.0) is None
    intr = Intrinsics.from_fov(640, 480, 69.0)
    cam = ArrayCamera([grey, np.zeros_like(grey)],
                      [np.full((480, 640), 3.0, np.float32), np.full((480, 640), 0.03, np.float32)], intr)
    pipe = LivePipeline(cam, detector)
    first, second = pipe.step(), pipe.step()
    assert first.reason == lp.NO_PERSON and not first.covered
    assert second.reason == lp.COVERED and second.covered and not second.valid.any()


def test_pipeline_at_640x480_tracks_a_moving_photo(astronaut, detector):
    detector.reset()
    intr = Intrinsics.from_fov(640, 480, 45.0)
    frames = [paste_image(astronaut, 640, 480, shift=(2 * k, 0)) for k in range(6)]
    depth = np.full((480, 640), DISTANCE, dtype=np.float32)
    pipe = LivePipeline(ArrayCamera(frames, depth, intr), detector)
    outs = [pipe.step() for _ in frames]
    assert all(o.accepted for o in outs), [o.reason for o in outs]
    # the photo moves 2 px per frame to the right: so does the tracked nose
    u = np.array([o.pixels[HEAD, 0] for o in outs])
    assert 6 < u[-1] - u[0] < 14
    assert pipe.times.frames == 6 and pipe.times.detect > 0


def test_session_file_to_live_human_with_mediapipe(tmp_path, astronaut):
    """Camera file -> RealSense playback -> MediaPipe -> checks -> LiveHuman.observe."""
    pytest.importorskip("pyrealsense2", reason="pyrealsense2 (the live extra) is not installed")
    from hri_gym.humans.live.camera import record_session
    from hri_gym.humans.live.source import LiveHuman

    intr = Intrinsics.from_fov(640, 480, 45.0)
    frames = [(paste_image(astronaut, 640, 480, shift=(k, 0)), np.full((480, 640), DISTANCE, np.float32))
              for k in range(8)]
    path = record_session(tmp_path / "astronaut.db3", frames, intr)
    human = LiveHuman.from_camera(path, timeout_s=0.2)
    try:
        assert human.clock == "stream"
        seen = [human.observe(k / 30 + 0.001) for k in range(8)]
        assert all(s.valid[[HEAD, L_SHOULDER, R_SHOULDER]].all() for s in seen)
        np.testing.assert_allclose([s.time for s in seen], np.arange(8) / 30, atol=1e-6)
        assert human.counts == {"ok": 8}
        # after the last frame the stream has stopped: covered once the timeout has passed
        assert not human.observe(7 / 30 + 0.15).camera_covered
        assert human.observe(7 / 30 + 0.25).camera_covered
        # the body estimate holds the last observed joints
        np.testing.assert_allclose(human.pose(0.5).positions[HEAD], seen[-1].positions[HEAD])
        human.reset()
        assert human.observe(0.0).valid[HEAD]
    finally:
        human.close()


def test_live_command_draws_records_and_replays(tmp_path, astronaut, capsys):
    """`hri-gym live` on a recorded session: the view with the skeleton and forecast, the
    skeleton stream file, and its replay by a recorded source."""
    pytest.importorskip("pyrealsense2", reason="pyrealsense2 (the live extra) is not installed")
    from hri_gym.humans.live.app import main
    from hri_gym.humans.live.camera import record_session
    from hri_gym.humans.live.recording import SkeletonStreamHuman, load_skeleton_stream

    intr = Intrinsics.from_fov(640, 480, 45.0)
    frames = [(paste_image(astronaut, 640, 480, shift=(k, 0)), np.full((480, 640), DISTANCE, np.float32))
              for k in range(6)]
    session = record_session(tmp_path / "s.db3", frames, intr)
    record = tmp_path / "out" / "astronaut.skeleton.csv"
    code = main(["--camera", str(session), "--show", "folder", "--png", "--out", str(tmp_path / "view"),
                 "--record", str(record), "--predictor", "zero", "--quiet"])
    out = capsys.readouterr().out
    assert code == 0, out
    assert "6 frames" in out and "ok" in out
    pngs = sorted((tmp_path / "view").glob("frame_*.png"))
    assert len(pngs) == 6
    import imageio.v3 as iio

    drawn = iio.imread(pngs[-1])
    assert drawn.shape == (480, 640, 3)
    assert (np.abs(drawn.astype(int) - frames[-1][0].astype(int)).sum(axis=2) > 60).mean() > 0.002  # lines drawn
    stream = load_skeleton_stream(record)
    assert stream.n_frames == 6 and all(r == "ok" for r in stream.reasons)
    replay = SkeletonStreamHuman(record)
    assert replay.observe(0.1).valid[[HEAD, L_SHOULDER, R_SHOULDER]].all()
    # and the video view
    assert main(["--camera", str(session), "--show", "folder", "--out", str(tmp_path / "video"),
                 "--max-frames", "3", "--quiet"]) == 0
    assert (tmp_path / "video" / "live.mp4").stat().st_size > 0


def test_two_people_give_one_coherent_skeleton(astronaut, detector):
    """Two people in view: the legacy detector follows one of them; every joint it reports
    belongs to that one person (none mixed in from the other)."""
    detector.reset()
    small = astronaut[::2, ::2]  # 256 x 256
    img = np.full((480, 640, 3), 90, dtype=np.uint8)
    img[112:368, 32:288] = small
    img[112:368, 352:608] = small
    builder = SkeletonBuilder(Intrinsics.from_fov(640, 480, 60.0), DEFAULT_CAMERA_POSE)
    depth = np.full((480, 640), DISTANCE, dtype=np.float32)
    sides = set()
    for k in range(4):
        lms = detector.detect(img, k / 30)
        assert lms is not None and lms.n_people == 1
        frame = builder.build(lms, depth, k / 30)
        assert frame.accepted, frame.reason
        u = frame.pixels[frame.valid, 0]
        assert (u < 320).all() or (u >= 320).all(), u
        sides.add(bool(u[0] >= 320))
    assert len(sides) == 1  # the same person in every frame


def test_real_d435_recording_has_nobody_in_it():
    """The SDK-recorded office scene (a wall, a backpack, a board) through the whole pipeline:
    read, aligned, nobody detected, not taken for a covered camera."""
    pytest.importorskip("pyrealsense2", reason="pyrealsense2 (the live extra) is not installed")
    from pathlib import Path

    from hri_gym.humans.live.camera import open_camera

    bag = Path("/work/shared/data/camera/d435_office_640x480.bag")
    if not bag.is_file():
        pytest.skip(f"the real D435 recording {bag} is absent")
    pipe = LivePipeline(open_camera(bag), MediaPipePose())
    try:
        outs = []
        while (out := pipe.step()) is not None:
            outs.append(out)
    finally:
        pipe.close()
    assert len(outs) == 1
    assert outs[0].reason == lp.NO_PERSON and not outs[0].covered
