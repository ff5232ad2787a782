"""Camera input without a camera: a RealSense session file recorded through a pyrealsense2
software device and played back, frame folders, frames in memory, calibration files; and the
start-up errors of each (no camera, missing or corrupt session file, bad calibration)."""

import json
import os
from pathlib import Path

import numpy as np
import pytest

from hri_gym.humans.live.camera import (
    DEFAULT_CAMERA_POSE,
    ArrayCamera,
    CalibrationError,
    CameraError,
    CameraPose,
    FolderCamera,
    Intrinsics,
    load_calibration,
    look_at,
    open_camera,
    save_calibration,
    write_folder,
)
from hri_gym.humans.live.pose import LivePipeline
from hri_gym.humans.live.synthetic import (
    KNOWN_ANSWER_TOLERANCE,
    ReplayDetector,
    body_points,
    landmarks_from_points,
    render_depth,
    true_skeleton,
)

INTR = Intrinsics(640, 480, 610.0, 610.0, 319.5, 239.5)
CAM = look_at((0.0, 0.3, 1.25), (1.9, 0.0, 1.05))
N = 12


def moving_person(n=N):
    """Frames of a person stepping sideways 1 cm per frame: (colour, depth, landmarks, truth)."""
    out = []
    for k in range(n):
        points = body_points(distance=1.9, lateral=-0.06 + 0.01 * k, yaw=0.1)
        color = np.full((INTR.height, INTR.width, 3), 60, dtype=np.uint8)
        color[:8, :8] = (10 * k, 255 - 10 * k, 7)  # the frame number, to check the order
        depth = render_depth(INTR, points, background=3.2)
        out.append((color, depth, landmarks_from_points(points, INTR, mp_scale=1.1),
                    CAM.to_world(true_skeleton(points))))
    return out


# -- calibration ---------------------------------------------------------------------------------


def test_calibration_file_forms(tmp_path):
    path = save_calibration(tmp_path / "cam.json", CAM)
    np.testing.assert_allclose(load_calibration(path).matrix, CAM.matrix, atol=1e-12)
    (tmp_path / "q.json").write_text(json.dumps({"position": [1, 2, 0.5], "quaternion_wxyz": [0.5, -0.5, 0.5, -0.5]}))
    q = load_calibration(tmp_path / "q.json")
    np.testing.assert_allclose(q.translation, [1, 2, 0.5])
    # that quaternion turns the optical axis (camera z) to world +x and image down to world -z
    np.testing.assert_allclose(q.rotation[:, 2], [1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(q.rotation[:, 1], [0, 0, -1], atol=1e-12)
    np.testing.assert_allclose(q.rotation, DEFAULT_CAMERA_POSE.rotation, atol=1e-12)
    (tmp_path / "l.json").write_text(json.dumps({"position": [0, 0, 1.3], "look_at": [1, 0, 1.3]}))
    np.testing.assert_allclose(load_calibration(tmp_path / "l.json").matrix, DEFAULT_CAMERA_POSE.matrix, atol=1e-12)


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (None, "does not exist"),
        ("{not json", "not readable JSON"),
        ("[1, 2]", "JSON object"),
        ({"T_world_camera": np.eye(3).tolist()}, "4x4"),
        ({"T_world_camera": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, "x"], [0, 0, 0, 1]]}, "4x4 matrix of numbers"),
        ({"T_world_camera": (np.eye(4) * np.nan).tolist()}, "NaN"),
        ({"T_world_camera": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0.5, 0.2, 1.0, 1]]}, "transposed"),
        ({"T_world_camera": (np.diag([2.0, 2, 2, 1])).tolist()}, "not a rotation"),
        ({"T_world_camera": (np.diag([1.0, -1, 1, 1])).tolist()}, "reflection"),
        ({"T_world_camera": [[1, 0, 0, 200], [0, 1, 0, 0], [0, 0, 1, 1300], [0, 0, 0, 1]]}, "millimetres"),
        ({"position": [0, 0, 1], "quaternion_wxyz": [1, 1, 0, 0]}, "unit norm"),
        ({"position": [0, 0, 1], "look_at": [0, 0, 3]}, "parallel"),
        ({"rotation": [1, 0, 0]}, "needs 'T_world_camera'"),
    ],
)
def test_bad_calibration_files_fail_clearly(tmp_path, content, message):
    path = tmp_path / "cam.json"
    if content is not None:
        path.write_text(content if isinstance(content, str) else json.dumps(content))
    with pytest.raises(CalibrationError, match=message) as err:
        load_calibration(path)
    assert str(path) in str(err.value)


def test_camera_pose_nearly_orthonormal_is_cleaned():
    r = CAM.rotation + 1e-5
    pose = CameraPose(r, CAM.translation)
    np.testing.assert_allclose(pose.rotation.T @ pose.rotation, np.eye(3), atol=1e-12)


# -- frames in memory and frame folders ---------------------------------------------------------


def test_array_camera_through_the_pipeline_within_1cm():
    frames = moving_person()
    cam = ArrayCamera([f[0] for f in frames], [f[1] for f in frames], INTR)
    pipe = LivePipeline(cam, ReplayDetector([f[2] for f in frames]), CAM)
    outs = []
    while (out := pipe.step()) is not None:
        outs.append(out)
    assert len(outs) == N and cam.ended
    for out, f in zip(outs, frames, strict=True):
        assert out.accepted
        assert (np.linalg.norm(out.positions - f[3], axis=1) < KNOWN_ANSWER_TOLERANCE).all()
    assert pipe.counts["ok"] == N
    np.testing.assert_allclose([o.time for o in outs], np.arange(N) / 30)


def test_array_camera_checks_sizes():
    with pytest.raises(ValueError, match="intrinsics"):
        ArrayCamera([np.zeros((10, 10, 3), np.uint8)], np.zeros((10, 10)), INTR)
    with pytest.raises(ValueError, match="aligned"):
        ArrayCamera([np.zeros((480, 640, 3), np.uint8)], np.zeros((240, 320)), INTR)


def test_folder_camera_round_trip(tmp_path):
    frames = moving_person(4)
    root = write_folder(tmp_path / "rec", [(f[0], f[1]) for f in frames], INTR)
    cam = open_camera(root)
    assert isinstance(cam, FolderCamera) and cam.n_frames == 4 and cam.intrinsics == INTR
    got = list(cam)
    assert len(got) == 4
    for g, f in zip(got, frames, strict=True):
        np.testing.assert_array_equal(g.color, f[0])
        np.testing.assert_allclose(g.depth, f[1])
    cam.restart()
    assert cam.read().index == 0


def test_folder_camera_video_with_depth_stack_and_times(tmp_path):
    import imageio.v2 as imageio

    frames = moving_person(5)
    root = tmp_path / "vid"
    root.mkdir()
    (root / "intrinsics.json").write_text(json.dumps({**INTR.to_dict(), "depth_scale": 0.001}))
    with imageio.get_writer(str(root / "color.mp4"), fps=30, macro_block_size=1) as w:
        for f in frames:
            w.append_data(f[0])
    np.save(root / "depth.npy", np.stack([np.round(f[1] * 1000).astype(np.uint16) for f in frames]))
    (root / "times.txt").write_text("\n".join(str(0.5 + 0.04 * k) for k in range(5)))
    got = list(FolderCamera(root))
    assert len(got) == 5
    np.testing.assert_allclose([g.time for g in got], 0.5 + 0.04 * np.arange(5))
    np.testing.assert_allclose(got[2].depth, frames[2][1], atol=6e-4)  # 1 mm units
    assert abs(int(got[3].color[100, 100, 0]) - 60) < 8  # lossy video


@pytest.mark.parametrize(
    ("setup", "message"),
    [
        ("none", "does not exist"),
        ("no_intrinsics", "intrinsics.json"),
        ("bad_intrinsics", "fx"),
        ("no_color", "no colour frames"),
        ("no_depth", "no depth frames"),
        ("count", "3 colour frames but 2 depth"),
    ],
)
def test_folder_camera_start_up_errors(tmp_path, setup, message):
    frames = moving_person(3)
    root = tmp_path / "rec"
    if setup != "none":
        write_folder(root, [(f[0], f[1]) for f in frames], INTR)
    if setup == "no_intrinsics":
        (root / "intrinsics.json").unlink()
    if setup == "bad_intrinsics":
        (root / "intrinsics.json").write_text(json.dumps({**INTR.to_dict(), "fx": -3}))
    if setup == "no_color":
        for p in root.glob("color_*"):
            p.unlink()
    if setup == "no_depth":
        for p in root.glob("depth_*"):
            p.unlink()
    if setup == "count":
        (root / "depth_000002.npy").unlink()
    with pytest.raises(CameraError, match=message):
        FolderCamera(root)


@pytest.mark.parametrize(
    ("times", "meta", "message"),
    [
        ("0.0\n0.033\nabc\n", {}, r"times.txt, line 3: 'abc' is not a time"),
        ("0.0\n0.033\n0.033\n", {}, r"line 3: time 0.033 s is not after"),
        ("0.0\n0.033\n100000\n", {}, r"line 3: 100000 s after the frame before"),
        ("0.0\nnan\n0.1\n", {}, r"line 2: the time 'nan' is not finite"),
        ("0.0\n0.033\n", {}, r"holds 2 times but the folder has 3 frames"),
        (None, {"rate_hz": 1e7}, r"rate_hz must be within 1-1000 Hz; got 1e\+07"),
        (None, {"rate_hz": 0.01}, r"rate_hz must be within 1-1000 Hz"),
    ],
)
def test_folder_camera_checks_times_and_rate_before_reading(tmp_path, times, meta, message):
    frames = moving_person(3)
    root = write_folder(tmp_path / "rec", [(f[0], f[1]) for f in frames], INTR)
    if times is not None:
        (root / "times.txt").write_text(times)
    if meta:
        (root / "intrinsics.json").write_text(json.dumps({**INTR.to_dict(), **meta}))
    with pytest.raises(CameraError, match=message):
        FolderCamera(root)


def test_folder_camera_size_mismatch_while_reading(tmp_path):
    frames = moving_person(2)
    root = write_folder(tmp_path / "rec", [(f[0], f[1]) for f in frames], INTR)
    np.save(root / "depth_000001.npy", np.zeros((10, 10), np.float32))
    cam = FolderCamera(root)
    assert cam.read() is not None
    with pytest.raises(CameraError, match="frame 1"):
        cam.read()


def test_open_camera_rejects_unknown(tmp_path):
    with pytest.raises(CameraError, match="neither"):
        open_camera(tmp_path / "nothing_here")


# -- RealSense: software device -> session file -> playback -----------------------------------------


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    pytest.importorskip("pyrealsense2", reason="pyrealsense2 (the live extra) is not installed")
    from hri_gym.humans.live.camera import record_session

    frames = moving_person()
    path = record_session(tmp_path_factory.mktemp("rs") / "person.db3", [(f[0], f[1]) for f in frames], INTR)
    return path, frames


def test_session_file_plays_back_colour_depth_intrinsics(session):
    from hri_gym.humans.live.camera import RealSenseCamera

    path, frames = session
    cam = RealSenseCamera(path)
    try:
        assert cam.intrinsics == INTR
        assert not cam.live and cam.rate_hz == 30
        assert cam.depth_scale == pytest.approx(0.001)
        got = []
        while (f := cam.read()) is not None:
            got.append(f)
        assert cam.ended
    finally:
        cam.close()
    assert len(got) == N
    assert [int(g.color[0, 0, 0]) // 10 for g in got] == list(range(N))  # all frames, in order
    np.testing.assert_allclose([g.time for g in got], np.arange(N) / 30, atol=1e-6)
    for g, f in zip(got, frames, strict=True):
        np.testing.assert_array_equal(g.color[8:, 8:], f[0][8:, 8:])
        inner = (slice(20, -20), slice(20, -20))  # rs.align leaves the image border empty
        np.testing.assert_allclose(g.depth[inner], f[1][inner], atol=6e-4)


def test_session_file_replays_every_frame_on_every_run(session):
    """Deterministic playback: all frames, in order, identical, on each of several runs (the
    first frame used to be lost now and then when the playback started before the pipeline
    listened)."""
    path, _ = session
    first = None
    for _ in range(4):
        _, got = _play(path)
        assert [int(g.color[0, 0, 0]) // 10 for g in got] == list(range(N))
        if first is None:
            first = got
        for a, b in zip(got, first, strict=True):
            np.testing.assert_array_equal(a.depth, b.depth)
            assert a.time == b.time and a.index == b.index


def test_session_file_through_the_pipeline_within_1cm(session):
    from hri_gym.humans.live.camera import RealSenseCamera

    path, frames = session
    pipe = LivePipeline(RealSenseCamera(path), ReplayDetector([f[2] for f in frames]), CAM)
    try:
        outs = []
        while (out := pipe.step()) is not None:
            outs.append(out)
        assert len(outs) == N
        for out, f in zip(outs, frames, strict=True):
            assert out.accepted, out.reason
            assert (np.linalg.norm(out.positions - f[3], axis=1) < KNOWN_ANSWER_TOLERANCE).all()
        # restart plays the file again from its first frame
        pipe.reset()
        again = pipe.step()
        assert again is not None and again.time == pytest.approx(0.0)
    finally:
        pipe.close()


def test_session_file_errors_at_start_up(tmp_path, session):
    from hri_gym.humans.live.camera import RealSenseCamera

    path, _ = session
    with pytest.raises(CameraError, match="does not exist"):
        RealSenseCamera(tmp_path / "missing.db3")
    truncated = tmp_path / "truncated.db3"
    truncated.write_bytes(path.read_bytes()[:4096])
    with pytest.raises(CameraError, match="cannot start"):
        RealSenseCamera(truncated)
    garbage = tmp_path / "garbage.db3"
    garbage.write_bytes(b"this is not a recording\n" * 100)
    with pytest.raises(CameraError, match="cannot start"):
        RealSenseCamera(garbage)
    wrong = tmp_path / "session.mp4"
    wrong.write_bytes(b"x")
    with pytest.raises(CameraError, match="RealSense recording"):
        RealSenseCamera(wrong)


def test_no_camera_connected_is_a_clear_error():
    rs = pytest.importorskip("pyrealsense2", reason="pyrealsense2 (the live extra) is not installed")
    from hri_gym.humans.live.camera import RealSenseCamera

    if len(rs.context().query_devices()) > 0:
        pytest.skip("a RealSense camera is connected")
    with pytest.raises(CameraError, match="no RealSense camera found"):
        RealSenseCamera()
    with pytest.raises(CameraError, match="no RealSense camera found"):
        open_camera("realsense")


def test_session_with_depth_in_its_own_view_is_aligned(tmp_path):
    """Depth recorded by a depth camera with other intrinsics (as a D435 records it) goes
    through rs.align into the colour image's pixels; the skeleton stays within 1 cm."""
    pytest.importorskip("pyrealsense2", reason="pyrealsense2 (the live extra) is not installed")
    from hri_gym.humans.live.camera import RealSenseCamera, record_session

    depth_intr = Intrinsics(640, 480, 430.0, 430.0, 322.0, 236.0)  # a wider depth view
    frames = moving_person(4)
    pairs = []
    for k, f in enumerate(frames):
        points = body_points(distance=1.9, lateral=-0.06 + 0.01 * k, yaw=0.1)
        pairs.append((f[0], render_depth(depth_intr, points, radius_px=9, background=3.2)))
    path = record_session(tmp_path / "aligned.db3", pairs, INTR, depth_intrinsics=depth_intr)
    pipe = LivePipeline(RealSenseCamera(path), ReplayDetector([f[2] for f in frames]), CAM)
    try:
        assert not pipe.camera.aligned
        outs = [pipe.step() for _ in range(4)]
    finally:
        pipe.close()
    for out, f in zip(outs, frames, strict=True):
        assert out is not None and out.accepted, out and out.reason
        assert (np.linalg.norm(out.positions - f[3], axis=1) < KNOWN_ANSWER_TOLERANCE).all()


# -- RealSense: a real recording written by the SDK's own recorder ----------------------------------

REAL_BAG = Path("/work/shared/data/camera/d435_office_640x480.bag")
REAL_BAG = Path(os.environ.get("HRI_GYM_CAMERA_BAG", REAL_BAG))


@pytest.fixture(scope="module")
def real_bag():
    pytest.importorskip("pyrealsense2", reason="pyrealsense2 (the live extra) is not installed")
    if not REAL_BAG.is_file():
        pytest.skip(f"the real D435 recording {REAL_BAG} is absent (set HRI_GYM_CAMERA_BAG to its path)")
    return REAL_BAG


def _play(path):
    cam = open_camera(path)
    try:
        return cam, list(cam)
    finally:
        cam.close()


def test_real_sdk_bag_opens_with_d435_intrinsics_and_aligned_depth(real_bag):
    """The SDK-written .bag (one colour, two depth frames; depth in its own view): the colour
    intrinsics the file stores, 1 mm depth units, depth aligned to colour, and the same frames
    on every playback."""
    cam, frames = _play(real_bag)
    assert cam.intrinsics.width == 640 and cam.intrinsics.height == 480
    assert cam.intrinsics.fx == pytest.approx(613.2, abs=0.05)
    assert cam.intrinsics.fy == pytest.approx(613.4, abs=0.05)
    assert cam.depth_scale == pytest.approx(0.001)
    assert not cam.aligned  # the depth camera has its own intrinsics (fx 390.4): rs.align runs
    assert cam.ended and len(frames) == 1
    f = frames[0]
    assert f.color.shape == (480, 640, 3) and f.color.std() > 10  # a real picture, not blank
    centre = f.depth[235:246, 315:326]
    assert float(np.median(centre[centre > 0])) == pytest.approx(1.563, abs=0.005)
    assert (f.depth > 0).mean() > 0.5
    _, again = _play(real_bag)
    assert len(again) == 1
    np.testing.assert_array_equal(again[0].color, f.color)
    np.testing.assert_array_equal(again[0].depth, f.depth)


def test_truncated_bag_is_a_clear_error(real_bag, tmp_path):
    data = real_bag.read_bytes()
    for fraction in (0.5, 0.97):
        cut = tmp_path / f"cut_{fraction}.bag"
        cut.write_bytes(data[: int(len(data) * fraction)])
        with pytest.raises(CameraError, match=r"cannot start the session file .*truncated"):
            open_camera(cut)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"color_format": "yuyv"}, r"colour format yuyv; hri-gym reads rgb8 or bgr8"),
        ({"with_depth": False}, r"has no depth stream"),
    ],
)
def test_session_without_depth_or_with_another_colour_format_is_refused(tmp_path, kwargs, message):
    pytest.importorskip("pyrealsense2", reason="pyrealsense2 (the live extra) is not installed")
    from hri_gym.humans.live.realsense import record_session

    frames = moving_person(2)
    path = record_session(tmp_path / "s.db3", [(f[0], f[1]) for f in frames], INTR, **kwargs)
    with pytest.raises(CameraError, match=message):
        open_camera(path)


def test_bgr8_session_reads_as_rgb(tmp_path):
    pytest.importorskip("pyrealsense2", reason="pyrealsense2 (the live extra) is not installed")
    from hri_gym.humans.live.realsense import record_session

    frames = moving_person(3)
    colors = [np.random.default_rng(k).integers(0, 255, (INTR.height, INTR.width, 3), dtype=np.uint8)
              for k in range(3)]
    path = record_session(tmp_path / "bgr.db3", [(c, f[1]) for c, f in zip(colors, frames, strict=True)],
                          INTR, color_format="bgr8")
    _, got = _play(path)
    assert len(got) == 3
    for g, c in zip(got, colors, strict=True):
        np.testing.assert_array_equal(g.color, c)
