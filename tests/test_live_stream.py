"""The ZeroMQ stream on loopback (127.0.0.1 only): topics round trip, the timeout that counts as a
covered camera, malformed messages, start-up errors, a subscribed LiveHuman."""

import json
import time

import numpy as np
import pytest
from clocks import ManualClock

zmq = pytest.importorskip("zmq", reason="pyzmq (the live extra) is not installed")

from hri_gym.humans.live.stream import (  # noqa: E402
    TOPIC_POSE,
    PosePublisher,
    PoseSubscriber,
    StreamError,
    normalise_address,
)
from hri_gym.humans.prediction import Prediction  # noqa: E402
from hri_gym.humans.skeleton import N_JOINTS  # noqa: E402

LOOPBACK = "tcp://127.0.0.1:*"
POSE = np.arange(27, dtype=float).reshape(9, 3) / 10


def connected(timeout_s=0.3, clock=None):
    pub = PosePublisher(LOOPBACK)
    assert pub.address.startswith("tcp://127.0.0.1:")
    sub = PoseSubscriber(pub.address, timeout_s=timeout_s, **({} if clock is None else {"clock": clock}))
    # PUB/SUB drops messages until the subscription has reached the publisher
    deadline = time.monotonic() + 5
    while sub.latest_pose is None:
        assert time.monotonic() < deadline, "no message over loopback within 5 s"
        pub.publish_pose(time.time(), POSE, np.ones(N_JOINTS, bool))
        sub.poll(0.02)
    return pub, sub


def settled(timeout_s=0.3):
    """`connected` on a manual clock, its queue drained and any flood flagged while connecting
    (a slow poll with messages still waiting) moved out of the timeout window."""
    clock = ManualClock()
    pub, sub = connected(timeout_s, clock)
    while sub.poll(0.2):
        pass
    clock.advance(2 * timeout_s)
    return pub, sub, clock


def wait_for(sub, check, seconds=5.0):
    deadline = time.monotonic() + seconds
    while not check():
        assert time.monotonic() < deadline
        sub.poll(0.02)


def test_pose_round_trip_with_mask_reason_and_capture_time():
    pub, sub, _ = settled()
    try:
        valid = np.ones(N_JOINTS, bool)
        valid[[2, 7]] = False
        captured = time.time() - 0.05  # 50 ms of processing before sending
        seq = sub.latest_pose.seq
        pub.publish_pose(captured, POSE, valid, covered=False, reason="ok")
        wait_for(sub, lambda: sub.latest_pose.seq > seq)
        msg = sub.latest_pose
        np.testing.assert_array_equal(msg.valid, valid)
        np.testing.assert_allclose(msg.positions[valid], POSE[valid])
        assert np.isnan(msg.positions[~valid]).all()
        assert msg.reason == "ok" and not msg.covered
        # on the subscriber's clock, about 50 ms before it arrived
        assert 0.04 < sub.last_message_at - msg.time < 0.5
        assert not sub.covered and not sub.stale()
    finally:
        pub.close()
        sub.close()


def test_covered_flag_and_prediction_round_trip():
    pub, sub = connected()
    try:
        pub.publish_pose(time.time(), np.full((9, 3), np.nan), np.zeros(9, bool), covered=True, reason="camera_covered")
        wait_for(sub, lambda: sub.latest_pose.covered)
        assert sub.camera_reported_covered and sub.covered
        mean = np.random.default_rng(0).normal(size=(50, 9, 3))
        sigma = np.abs(mean) / 10
        pub.publish_prediction(Prediction(mean, sigma, rate_hz=30.0, made_at=0.0), made_at=time.time())
        wait_for(sub, lambda: sub.latest_prediction is not None)
        pred = sub.latest_prediction
        np.testing.assert_array_equal(pred.mean, mean)
        np.testing.assert_array_equal(pred.sigma, sigma)
        assert pred.rate_hz == 30.0 and pred.horizon == 50
    finally:
        pub.close()
        sub.close()


def test_stream_that_stops_is_stale_then_covered_and_recovers():
    pub, sub, clock = settled(timeout_s=0.15)
    try:
        assert sub.covered  # settling waited past the timeout with nothing sent
        pub.publish_pose(time.time(), POSE, np.ones(9, bool))
        wait_for(sub, lambda: not sub.stale())
        assert not sub.covered
        clock.advance(0.2)
        assert sub.poll() == 0
        assert sub.stale() and sub.covered  # no message for longer than the timeout
        pub.publish_pose(time.time(), POSE, np.ones(9, bool))
        wait_for(sub, lambda: not sub.stale())
        assert not sub.covered
    finally:
        pub.close()
        sub.close()
    # a subscriber that never hears anything is stale after its timeout too
    lonely_clock = ManualClock()
    lonely = PoseSubscriber("tcp://127.0.0.1:1", timeout_s=0.05, clock=lonely_clock)
    try:
        assert not lonely.stale()
        lonely_clock.advance(0.08)
        assert lonely.poll() == 0 and lonely.covered and lonely.latest_pose is None
    finally:
        lonely.close()


def test_malformed_messages_are_counted_not_fatal():
    ctx = zmq.Context.instance()
    raw = ctx.socket(zmq.PUB)
    raw.setsockopt(zmq.LINGER, 0)
    port = raw.bind_to_random_port("tcp://127.0.0.1")
    sub = PoseSubscriber(f"tcp://127.0.0.1:{port}", timeout_s=1.0)
    try:
        good = {"v": 1, "seq": 1, "sent": time.time(), "time": time.time(), "covered": False, "arrays": [
            {"name": "positions", "dtype": "<f8", "shape": [9, 3]}, {"name": "valid", "dtype": "|u1", "shape": [9]}]}
        bad = [
            [TOPIC_POSE, b"not json"],
            [TOPIC_POSE, json.dumps({**good, "v": 7}).encode(), b"", b""],
            [TOPIC_POSE, json.dumps(good).encode(), b"short", b"x"],
            [TOPIC_POSE, json.dumps(good).encode()],
            [TOPIC_POSE],
        ]
        deadline = time.monotonic() + 5
        while sub.bad_messages < len(bad):
            assert time.monotonic() < deadline
            for parts in bad:
                raw.send_multipart(parts)
            sub.poll(0.05)
        assert sub.latest_pose is None and sub.n_messages == 0
        raw.send_multipart([TOPIC_POSE, json.dumps(good).encode(), POSE.tobytes(), np.ones(9, np.uint8).tobytes()])
        wait_for(sub, lambda: sub.latest_pose is not None)
        np.testing.assert_allclose(sub.latest_pose.positions, POSE)
    finally:
        raw.close()
        sub.close()


def test_start_up_errors():
    pub = PosePublisher(LOOPBACK)
    try:
        with pytest.raises(StreamError, match="cannot bind"):
            PosePublisher(pub.address)  # address in use
    finally:
        pub.close()
    with pytest.raises(StreamError, match="must look like"):
        PoseSubscriber("127.0.0.1:5556")
    with pytest.raises(ValueError, match="timeout"):
        PoseSubscriber("tcp://127.0.0.1:5556", timeout_s=0)
    assert normalise_address("zmq://127.0.0.1:5556") == "tcp://127.0.0.1:5556"


def test_subscribed_live_human_reports_frames_then_covered_when_the_stream_stops():
    from hri_gym.humans.live.source import LiveHuman, make_live_human

    pub = PosePublisher(LOOPBACK)
    human = make_live_human(pub.address.replace("tcp://", "zmq://") + "?timeout=2")
    assert isinstance(human, LiveHuman) and human.clock == "wall"
    try:
        human.reset()
        t0 = time.monotonic()
        deadline = t0 + 5
        seen = None
        while seen is None or not seen.valid.any():
            assert time.monotonic() < deadline
            pub.publish_pose(time.time(), POSE, np.ones(9, bool))
            time.sleep(0.02)
            seen = human.observe(time.monotonic() - t0)
        np.testing.assert_allclose(seen.positions, POSE)
        assert not seen.camera_covered
        t = time.monotonic() - t0
        again = human.observe(t + 0.001)
        assert again.time == seen.time <= t  # a frame keeps its time across calls
        np.testing.assert_allclose(human.pose(t).positions, POSE)
        time.sleep(2.5)  # the publisher goes quiet for longer than the timeout
        late = human.observe(time.monotonic() - t0)
        assert late.camera_covered and not late.valid.any()
        assert late.time > seen.time
        np.testing.assert_allclose(human.pose(t + 1).positions, POSE)  # the estimate holds
    finally:
        human.close()
        pub.close()


def test_in_process_live_human_publishes_its_frames():
    from hri_gym.humans.live.camera import ArrayCamera, Intrinsics, look_at
    from hri_gym.humans.live.pose import LivePipeline
    from hri_gym.humans.live.source import LiveHuman
    from hri_gym.humans.live.synthetic import (
        ReplayDetector,
        body_points,
        landmarks_from_points,
        render_depth,
    )

    intr = Intrinsics(640, 480, 600.0, 600.0, 320.0, 240.0)
    cam_pose = look_at((0, 0, 1.2), (1, 0, 1.2))
    points = body_points()
    depth = render_depth(intr, points)
    color = np.zeros((480, 640, 3), np.uint8)
    camera = ArrayCamera([color] * 400, depth, intr)  # enough for a slow subscription to connect
    pub = PosePublisher(LOOPBACK)
    sub = PoseSubscriber(pub.address, timeout_s=1.0)
    human = LiveHuman.from_pipeline(
        LivePipeline(camera, ReplayDetector([landmarks_from_points(points, intr)]), cam_pose), publisher=pub)
    try:
        deadline = time.monotonic() + 5
        k = 0
        while sub.latest_pose is None:
            assert time.monotonic() < deadline and k < 400
            human.observe(k / 30)
            k += 1
            sub.poll(0.02)
        assert sub.latest_pose.valid.all()
        np.testing.assert_allclose(sub.latest_pose.positions, human.observe(k / 30).positions, atol=1e-9)
    finally:
        human.close()
        sub.close()


@pytest.mark.slow
def test_camera_process_publishes_to_a_subscribed_live_human(tmp_path):
    """`hri-gym live --publish` in its own process (on a recorded session), an env-side
    LiveHuman subscribed on loopback: frames arrive, then the stream stops and reads covered."""
    pytest.importorskip("mediapipe", reason="mediapipe (the live extra) is not installed")
    pytest.importorskip("pyrealsense2", reason="pyrealsense2 (the live extra) is not installed")
    skimage_data = pytest.importorskip("skimage.data", reason="scikit-image is not installed")
    import subprocess
    import sys

    from hri_gym.humans.live.camera import Intrinsics, record_session
    from hri_gym.humans.live.source import LiveHuman
    from hri_gym.humans.live.synthetic import paste_image

    intr = Intrinsics.from_fov(640, 480, 45.0)
    photo = skimage_data.astronaut()
    frames = [(paste_image(photo, 640, 480, shift=(k % 10, 0)), np.full((480, 640), 1.6, np.float32))
              for k in range(90)]
    session = record_session(tmp_path / "s.db3", frames, intr)
    probe = zmq.Context.instance().socket(zmq.PUB)
    port = probe.bind_to_random_port("tcp://127.0.0.1")
    probe.close()
    address = f"tcp://127.0.0.1:{port}"
    human = LiveHuman.subscribe(address, timeout_s=0.5)
    proc = subprocess.Popen(
        [sys.executable, "-m", "hri_gym.humans.live.app", "--camera", str(session), "--publish", address,
         "--show", "none", "--quiet"],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
    )
    try:
        t0 = time.monotonic()
        valid_frames = set()
        while proc.poll() is None and time.monotonic() - t0 < 60:
            seen = human.observe(time.monotonic() - t0)
            if seen.valid.any():
                valid_frames.add(seen.time)
            time.sleep(0.01)
        out = proc.communicate(timeout=30)[0]
        assert proc.returncode == 0, out
        assert len(valid_frames) > 20, out
        time.sleep(0.6)
        assert human.observe(time.monotonic() - t0).camera_covered  # the publisher is gone
    finally:
        if proc.poll() is None:
            proc.kill()
        human.close()
