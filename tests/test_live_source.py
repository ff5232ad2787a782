"""`LiveHuman` as a HumanSource (replayed frames, a live camera thread, failures), live source
names, the skeleton stream file and its replay, an environment with the safety filter on a
live person, and the `hri-gym live` command's start-up errors."""

import threading
import time

import numpy as np
import pytest

from hri_gym.humans.live.camera import (
    ArrayCamera,
    CameraError,
    CameraFrame,
    FrameSource,
    Intrinsics,
    default_camera_pose,
    look_at,
    write_folder,
)
from hri_gym.humans.live.pose import LivePipeline
from hri_gym.humans.live.recording import (
    FORMAT_LINE,
    SkeletonStreamHuman,
    SkeletonStreamWriter,
    load_skeleton_stream,
)
from hri_gym.humans.live.source import (
    DEFAULT_INITIAL_POSE,
    LiveHuman,
    is_live_name,
    make_live_human,
)
from hri_gym.humans.live.synthetic import (
    KNOWN_ANSWER_TOLERANCE,
    ReplayDetector,
    body_points,
    landmarks_from_points,
    render_depth,
    true_skeleton,
)
from hri_gym.humans.skeleton import HEAD, L_HAND, N_JOINTS, HumanPose

INTR = Intrinsics(640, 480, 600.0, 600.0, 319.5, 239.5)
CAM = look_at((0.0, 0.1, 1.3), (2.0, 0.0, 1.1))
BLACK = np.zeros((480, 640, 3), np.uint8)
NEAR = np.full((480, 640), 0.04, np.float32)


def replay(n=30, covered=(), lost=(), rate_hz=30.0):
    """A person swaying sideways; frames in ``covered`` have the lens covered, in ``lost`` nobody."""
    colors, depths, lms, truth = [], [], [], []
    for k in range(n):
        points = body_points(distance=2.0, lateral=0.1 * np.sin(k / 10))
        colors.append(BLACK)
        if k in covered:
            depths.append(NEAR)
            lms.append(None)
        else:
            depths.append(render_depth(INTR, points))
            lms.append(None if k in lost else landmarks_from_points(points, INTR, 1.15))
        truth.append(CAM.to_world(true_skeleton(points)))
    camera = ArrayCamera(colors, depths, INTR, rate_hz=rate_hz)
    return LivePipeline(camera, ReplayDetector(lms), CAM), np.array(truth)


# -- replayed frames (stream clock) -------------------------------------------------------------


def test_stream_clock_replays_frames_on_the_env_clock_within_1cm():
    pipe, truth = replay()
    human = LiveHuman.from_pipeline(pipe, timeout_s=0.2)
    assert human.clock == "stream" and human.rate_hz == 30
    human.reset(0)
    for tick in range(0, 1000, 7):  # control ticks at 1 kHz, sampled
        t = tick / 1000
        k = int(t * 30 + 1e-9)
        seen = human.observe(t)
        assert seen.time == pytest.approx(k / 30)
        assert seen.valid.all() and not seen.camera_covered
        assert (np.linalg.norm(seen.positions - truth[k], axis=1) < KNOWN_ANSWER_TOLERANCE).all()
    assert pipe.times.frames == 30  # each frame processed once
    # the body estimate is complete and follows the frames
    np.testing.assert_allclose(human.pose(0.5).positions, human.observe(0.5).positions)
    assert human.pose(0.5).complete


def test_covered_lens_nobody_and_stream_end():
    pipe, truth = replay(covered=range(10, 15), lost=(20,))
    human = LiveHuman.from_pipeline(pipe, timeout_s=0.2)
    assert human.observe(9 / 30).valid.all()
    held = human.pose(9 / 30).positions
    c = human.observe(12 / 30)
    assert c.camera_covered and not c.valid.any() and np.isnan(c.positions).all()
    np.testing.assert_allclose(human.pose(12 / 30).positions, held)  # the estimate holds
    assert human.observe(16 / 30).valid.all()
    nobody = human.observe(20 / 30)
    assert not nobody.valid.any() and not nobody.camera_covered
    assert human.counts == {"ok": 15, "camera_covered": 5, "no_person": 1}
    # the last frame is at 29/30 s; the stream then stops: covered after the timeout
    assert human.observe(29 / 30 + 0.19).valid.all()
    late = human.observe(29 / 30 + 0.21)
    assert late.camera_covered and late.time == pytest.approx(29 / 30 + 0.21)
    # reset replays from the start
    human.reset(1)
    again = human.observe(0.0)
    assert again.valid.all() and again.time == 0
    np.testing.assert_allclose(again.positions, truth[0], atol=0.01)


def test_before_any_frame_and_time_never_runs_backwards():
    pipe, truth = replay(n=5, lost=(0, 1))  # nobody in the first two frames
    human = LiveHuman.from_pipeline(pipe, floor_z=-0.8)
    np.testing.assert_allclose(human.pose(0.0).positions, DEFAULT_INITIAL_POSE + np.array([0, 0, -0.8]))
    assert not human.observe(0.05).valid.any()
    first = human.observe(0.1)
    assert first.valid.all()
    np.testing.assert_allclose(human.pose(0.1).positions, truth[3], atol=0.01)
    back = human.observe(0.05)  # asked about the past: the latest frame, unchanged
    assert back.time == first.time == pytest.approx(3 / 30)
    np.testing.assert_array_equal(back.positions, first.positions)


class _FailingDetector(ReplayDetector):
    def detect(self, rgb, time_s):
        if self.calls >= 3:
            raise RuntimeError("the detector crashed")
        return super().detect(rgb, time_s)


def test_a_failing_pipeline_never_crashes_observe():
    pipe, _ = replay(n=10)
    pipe.detector = _FailingDetector(pipe.detector.landmarks)
    human = LiveHuman.from_pipeline(pipe, timeout_s=0.1)
    assert human.observe(2 / 30).valid.all()
    frame = human.observe(3 / 30)  # the detector raises here: kept, not raised
    assert isinstance(human.error, RuntimeError)
    assert frame.valid.all()  # the last good frame, until it goes stale
    assert human.observe(2 / 30 + 0.15).camera_covered


# -- a live camera (wall clock, background thread) ----------------------------------------------


class _LiveCamera(FrameSource):
    """Frames at about 100 Hz in real time, then an unplugged camera."""

    live = True

    def __init__(self, frames, fail_after):
        self.intrinsics = INTR
        self.rate_hz = 100.0
        self.frames = frames
        self.fail_after = fail_after
        self.k = 0
        self.failed = threading.Event()
        self.may_fail = threading.Event()  # set by the test once it has seen a frame

    def read(self, timeout_s=1.0):
        time.sleep(0.01)
        if self.k >= self.fail_after and self.may_fail.is_set():
            self.failed.set()
            raise CameraError("the camera was unplugged")
        color, depth = self.frames[self.k % len(self.frames)]
        self.k += 1
        return CameraFrame(color, depth, time.monotonic(), self.k)


def test_wall_clock_thread_then_unplugged_camera_reads_as_covered():
    points = body_points(distance=2.0)
    camera = _LiveCamera([(BLACK, render_depth(INTR, points))], fail_after=15)
    pipe = LivePipeline(camera, ReplayDetector([landmarks_from_points(points, INTR)]), CAM)
    human = LiveHuman.from_pipeline(pipe, timeout_s=0.1)
    assert human.clock == "wall"
    try:
        human.reset()
        t0 = time.monotonic()
        deadline = t0 + 5
        seen = human.observe(0.0)
        while not seen.valid.any():
            assert time.monotonic() < deadline
            time.sleep(0.01)
            seen = human.observe(time.monotonic() - t0)
        t = time.monotonic() - t0
        assert seen.time <= t + 1e-9
        np.testing.assert_allclose(seen.positions, CAM.to_world(true_skeleton(points)), atol=0.01)
        camera.may_fail.set()  # unplugged only now: a slow start cannot miss every frame
        assert camera.failed.wait(5)
        deadline = time.monotonic() + 5  # the reading thread records the error when scheduled
        while human.error is None:
            assert time.monotonic() < deadline
            time.sleep(0.01)
        time.sleep(0.15)  # longer than the timeout since the last frame
        gone = human.observe(time.monotonic() - t0)
        assert gone.camera_covered and isinstance(human.error, CameraError)
    finally:
        human.close()


# -- names ---------------------------------------------------------------------------------------


def test_live_names():
    for name in ("live", "live:session.db3", "zmq://127.0.0.1:5556", "tcp://127.0.0.1:5556", "a/b.skeleton.csv"):
        assert is_live_name(name)
    for name in ("approach_stay_leave", "buetepage/waving/pair_1_rec_0_user_1", "lively"):
        assert not is_live_name(name)
    with pytest.raises(CameraError, match="does not exist"):
        make_live_human("live:/nonexistent/session.db3")
    with pytest.raises(ValueError, match="unknown live source option"):
        make_live_human("live:x.db3?calibraton=cam.json")
    with pytest.raises(ValueError, match="timeout"):
        make_live_human("zmq://127.0.0.1:5556?timeout=soon")
    with pytest.raises(ValueError, match="not a live source"):
        make_live_human("camera:0")


def test_live_name_with_calibration_error_fails_at_start_up(tmp_path):
    bad = tmp_path / "cam.json"
    bad.write_text('{"T_world_camera": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, -1, 0], [0, 0, 0, 1]]}')
    from hri_gym.humans.live.camera import CalibrationError

    with pytest.raises(CalibrationError, match="reflection"):
        make_live_human(f"live:{tmp_path}?calibration={bad}")


def test_live_folder_name_with_mediapipe(tmp_path):
    pytest.importorskip("mediapipe", reason="mediapipe (the live extra) is not installed")
    root = write_folder(tmp_path / "rec", [(BLACK, NEAR)] * 3, INTR)
    human = make_live_human(f"live:{root}?timeout=0.3", floor_z=-0.8)
    try:
        assert isinstance(human, LiveHuman) and human.clock == "stream"
        assert human.observe(0.0).camera_covered  # a black image with depth at 4 cm
        np.testing.assert_allclose(human.pipeline.builder.camera_pose.matrix, default_camera_pose(-0.8).matrix)
    finally:
        human.close()


# -- the skeleton stream file --------------------------------------------------------------------


def test_skeleton_stream_round_trip_and_replay(tmp_path):
    path = tmp_path / "person.skeleton.csv"
    rng = np.random.default_rng(0)
    frames = rng.normal(size=(12, 9, 3))
    with SkeletonStreamWriter(path) as w:
        for k in range(12):
            valid = np.ones(N_JOINTS, bool)
            if k == 3:
                valid[L_HAND] = False
            t = 100.0 + k / 30 + (0.004 if k % 2 else 0.0)  # jittery capture times
            if k == 7:
                continue  # a dropped frame
            w.write(t, frames[k], valid, covered=k == 9, reason="camera_covered" if k == 9 else "ok")
        assert not w.write(50.0, frames[0], valid)  # older frames are refused
    text = path.read_text().splitlines()
    assert text[0] == FORMAT_LINE and len(text) == 3 + 11
    stream = load_skeleton_stream(path)
    assert stream.n_frames == 11 and stream.times[0] == 0.0 and stream.rate_hz == 30
    assert stream.covered.sum() == 1 and stream.reasons[8] == "camera_covered"
    pos, valid, covered = stream.resample()
    assert pos.shape == (12, 9, 3)
    assert not valid[7].any()  # the dropped frame's slot
    assert not valid[3, L_HAND] and valid[3].sum() == 8
    assert covered[9] and not valid[9].any()
    np.testing.assert_allclose(pos[5], frames[5], atol=1e-5)
    human = SkeletonStreamHuman(path)
    assert human.observe(9 / 30).camera_covered
    np.testing.assert_allclose(human.observe(5 / 30).positions, frames[5], atol=1e-5)
    assert human.pose(7 / 30).complete  # gaps filled for the body
    # any recorded source can take it, as a Recording
    from hri_gym.humans.recorded import RecordedHuman

    rec = stream.to_recording()
    assert rec.dataset == "live" and rec.n_frames == 12
    placed = RecordedHuman(rec, position=(1.0, 0.0))
    assert placed.observe(0.0).valid.all()
    # and an env name: make_human would hand it to make_live_human
    assert isinstance(make_live_human(str(path)), SkeletonStreamHuman)


def test_skeleton_stream_bad_files(tmp_path):
    with pytest.raises(FileNotFoundError):
        load_skeleton_stream(tmp_path / "missing.skeleton.csv")
    other = tmp_path / "other.csv"
    other.write_text("a,b,c\n1,2,3\n")
    with pytest.raises(ValueError, match="not a skeleton stream"):
        load_skeleton_stream(other)
    path = tmp_path / "x.skeleton.csv"
    with SkeletonStreamWriter(path) as w:
        w.write(0.0, np.zeros((9, 3)), np.ones(9, bool))
        w.write(0.1, np.ones((9, 3)), np.ones(9, bool))
    with path.open("a") as f:
        f.write("0.2,0,ok,1,2\n")  # truncated
        f.write("zzz," + ",".join(["1"] * 29) + "\n")
        f.write("0.05," + ",".join(["0"] * 29) + "\n")  # goes back in time
    s = load_skeleton_stream(path)
    assert s.n_frames == 2 and s.skipped_lines == 3
    empty = tmp_path / "e.skeleton.csv"
    SkeletonStreamWriter(empty).close()
    with pytest.raises(ValueError, match="no frame lines"):
        load_skeleton_stream(empty)
    never = tmp_path / "n.skeleton.csv"
    with SkeletonStreamWriter(never) as w:
        valid = np.ones(9, bool)
        valid[HEAD] = False
        w.write(0.0, np.zeros((9, 3)), valid)
    with pytest.raises(ValueError, match="head"):
        SkeletonStreamHuman(never)


# -- an environment and the safety filter on a live person ------------------------------------------


def test_env_with_safety_filter_on_a_live_person_stops_when_covered():
    gym = pytest.importorskip("gymnasium")
    import hri_gym  # noqa: F401
    from hri_gym.safety import SafetyFilter

    floor = -0.8
    camera_pose = default_camera_pose(floor)  # 0.5 m above the robot base
    colors, depths, lms = [], [], []
    for k in range(30):
        points = body_points(distance=1.5, hip_below_camera=0.35)
        colors.append(BLACK)
        if 12 <= k < 18:
            depths.append(NEAR)
            lms.append(None)
        else:
            depths.append(render_depth(INTR, points))
            lms.append(landmarks_from_points(points, INTR))
    world = camera_pose.to_world(true_skeleton(points))
    assert abs(world[0, 0] - 1.55) < 0.1 and world[HEAD, 2] > world[0, 2]  # in front of the robot
    pipe = LivePipeline(ArrayCamera(colors, depths, INTR), ReplayDetector(lms), camera_pose)
    human = LiveHuman.from_pipeline(pipe, timeout_s=0.2, floor_z=floor)
    env = SafetyFilter(gym.make("hri_gym/StaticTarget-v0", human=human, control_hz=500))
    try:
        _, info = env.reset(seed=0)
        covered, reasons = [], set()
        for _ in range(40):  # 0.8 s at 50 Hz steps
            *_, info = env.step(np.zeros(env.action_space.shape))
            covered.append(info["camera_covered"])
            reasons |= set(info["safety_filter"]["reasons"])
            # the metrics use the live body estimate: the person about 1.5 m in front of the robot
            assert 0.8 < info["distance"]["torso"] < 2.0
        assert any(covered) and not covered[0] and not covered[-1]
        assert "camera_covered" in reasons
        assert isinstance(env.unwrapped.human.observe(0.7), HumanPose)
    finally:
        env.close()
        human.close()


# -- the command ---------------------------------------------------------------------------------


def test_live_command_start_up_errors(tmp_path, capsys):
    from hri_gym.humans.live.app import main

    assert main(["--camera", str(tmp_path / "missing.db3"), "--show", "none"]) == 2
    assert "missing.db3" in capsys.readouterr().err
    bad = tmp_path / "cam.json"
    bad.write_text('{"T_world_camera": [[2, 0, 0, 0], [0, 2, 0, 0], [0, 0, 2, 0], [0, 0, 0, 1]]}')
    assert main(["--calibration", str(bad), "--show", "none"]) == 2
    assert "not a rotation" in capsys.readouterr().err
    assert main(["--camera", str(tmp_path), "--show", "none"]) == 2  # a folder without frames
    assert "intrinsics.json" in capsys.readouterr().err


def test_live_name_takes_the_depth_mode(tmp_path):
    with pytest.raises(ValueError, match="depth must be one of per_joint, anchor"):
        make_live_human("live:nowhere.db3?depth=both")
    with pytest.raises(ValueError, match="depth="):
        make_live_human("live:nowhere.db3?deep=anchor")
