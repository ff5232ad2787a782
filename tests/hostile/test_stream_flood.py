"""A hostile or broken peer on the ZeroMQ stream: floods, huge and deeply nested messages.

The flood runs in a real second process (multiprocessing, spawned) on loopback only."""

import gc
import json
import math
import multiprocessing as mp
import time

import gymnasium as gym
import numpy as np
import pytest
from clocks import ManualClock

zmq = pytest.importorskip("zmq", reason="pyzmq (the live extra) is not installed")

import hri_gym  # noqa: E402, F401  (registers the envs)
from hri_gym.humans.live.source import LiveHuman  # noqa: E402
from hri_gym.humans.live.stream import (  # noqa: E402
    MAX_MESSAGE_BYTES,
    MAX_MESSAGES_PER_POLL,
    TOPIC_COVERED,
    TOPIC_POSE,
    PosePublisher,
    PoseSubscriber,
)
from hri_gym.humans.skeleton import N_JOINTS  # noqa: E402
from hri_gym.safety.reasons import CAMERA_COVERED  # noqa: E402
from hri_gym.safety.wrapper import SafetyFilter  # noqa: E402

# A person 1.2 m in front of the robot base, standing on the envs' floor (z = -0.8).
PERSON = np.array([
    [1.2, 0.0, 0.35], [1.2, 0.0, 0.60], [1.2, 0.0, 0.82], [1.2, -0.16, 0.60], [1.2, 0.16, 0.60],
    [1.2, -0.18, 0.34], [1.2, 0.18, 0.34], [1.2, -0.19, 0.06], [1.2, 0.19, 0.06],
])
CALM_S, FLOOD_S = 2.0, 4.0


def _flooder(queue, start_flood, stop) -> None:
    """Second process: a camera publishing a person at 30 Hz; on ``start_flood`` also small
    garbage on the subscribed topics as fast as it can, for FLOOD_S seconds."""
    pub = PosePublisher("tcp://127.0.0.1:*")
    queue.put(pub.address)
    raw = pub._socket  # the same socket: what a hostile peer bound to the port would send
    garbage = [TOPIC_POSE, b"{not json"]
    next_frame = time.monotonic()
    sent = 0
    flood_until = None
    while not stop.is_set():
        now = time.monotonic()
        if now >= next_frame:
            pub.publish_pose(time.time(), PERSON, np.ones(N_JOINTS, bool))
            next_frame += 1 / 30
        if flood_until is None and start_flood.is_set():
            flood_until = now + FLOOD_S
        if flood_until is not None and now < flood_until:
            for _ in range(100):
                try:
                    raw.send_multipart(garbage, flags=zmq.NOBLOCK)
                    sent += 1
                except zmq.Again:
                    break
        else:
            time.sleep(0.001)
    queue.put(sent)
    pub.close()


@pytest.fixture
def flooder():
    ctx = mp.get_context("spawn")
    queue, start_flood, stop = ctx.Queue(), ctx.Event(), ctx.Event()
    proc = ctx.Process(target=_flooder, args=(queue, start_flood, stop), daemon=True)
    proc.start()
    try:
        address = queue.get(timeout=60)
        yield address, start_flood, stop, queue
    finally:
        stop.set()
        proc.join(timeout=10)
        if proc.is_alive():
            proc.kill()


def test_a_flood_from_another_process_never_stalls_a_step_and_stops_the_robot(flooder):
    address, start_flood, stop, queue = flooder
    env = SafetyFilter(gym.make("hri_gym/StaticTarget-v0", human=address))
    try:
        env.reset(seed=0)
        live = env.unwrapped.human
        assert isinstance(live, LiveHuman)
        action = np.zeros(env.action_space.shape)
        env.step(action)  # the first filtered step may compile kernels (a cold cache): untimed
        deadline = time.monotonic() + 20
        while True:  # the calm stream reaches the robot: it is free to move
            _, _, _, _, info = env.step(action)
            if info["safety_filter"]["status"] == "ok":
                break
            assert time.monotonic() < deadline, f"no calm frame reached the filter: {info['safety_filter']}"
        start_flood.set()
        flood_started = time.monotonic()
        durations, steps = [], []
        seen_at = None  # env time of the step in which the first flooded poll happened
        seen_after = math.inf  # wall time from the flood's start to that step
        end = time.monotonic() + FLOOD_S
        gc.disable()  # a collection's pause is not the stream's doing
        try:
            while time.monotonic() < end:
                t0 = time.perf_counter()
                _, _, _, _, info = env.step(action)
                durations.append(time.perf_counter() - t0)
                if live.subscriber.flooded_polls and seen_at is None:
                    seen_at, seen_after = info["time"], time.monotonic() - flood_started
                steps.append((info["time"], info["safety_filter"]))
        finally:
            gc.enable()
        counts = live.counts
    finally:
        stop.set()
        env.close()
    sent = queue.get(timeout=10)
    assert sent > 10_000, f"the second process sent only {sent} garbage messages"
    # No step stalls on the flood (a loaded machine may preempt one step, not many).
    slow = float(np.quantile(durations, 0.99))
    assert slow < 0.25 and max(durations) < 1.0, f"env.step during the flood: 99% {slow:.3f} s, max {max(durations):.3f} s"
    assert counts["flooded_polls"] > 0 and counts["bad_messages"] > 0, counts
    assert seen_at is not None and seen_after < 2.0, f"the flood was seen {seen_after:.2f} s after it began"
    # The filter sees the stream at each camera frame (30 Hz): from the step that starts a
    # camera frame after the flood was first seen, every tick is stopped, for the stale stream.
    after = [r for t, r in steps if t - env.unwrapped.dt > seen_at + 1 / 30]
    assert len(after) > 0.8 * len(steps)
    moving = [r for r in after if r["stopped_ticks"] != r["ticks"]]
    assert not moving, f"moved on {len(moving)} of {len(after)} flooded steps"
    assert {r["reason"].split(":")[0] for r in after} == {CAMERA_COVERED}


def _pub_sub(clock=time.monotonic):
    pub = PosePublisher("tcp://127.0.0.1:*")
    sub = PoseSubscriber(pub.address, timeout_s=0.5, clock=clock)
    deadline = time.monotonic() + 5
    while sub.latest_pose is None:
        assert time.monotonic() < deadline
        pub.publish_pose(time.time(), PERSON, np.ones(N_JOINTS, bool))
        sub.poll(0.02)
    return pub, sub


def test_one_poll_takes_a_bounded_number_of_messages_and_counts_the_flood():
    # However long a loaded machine takes to drain the queue, the flood stays within timeout_s
    # until the test moves past it.
    clock = ManualClock()
    pub, sub = _pub_sub(clock)
    try:
        for _ in range(200):  # queued faster than read
            pub._socket.send_multipart([TOPIC_COVERED, b"[]"])
        time.sleep(0.2)
        for _ in range(20):  # (on a loaded machine ZeroMQ may take a moment to fill the queue)
            before = sub.bad_messages
            sub.poll(0.0)
            assert sub.bad_messages - before <= MAX_MESSAGES_PER_POLL
            if sub.flooded_polls:
                break
            time.sleep(0.05)
        assert sub.flooding and sub.flooded_polls == 1 and sub.stale() and sub.covered
        assert "1 flooded polls (flooding now)" in sub.summary()
        deadline = time.monotonic() + 5
        quiet_since = time.monotonic()
        while time.monotonic() - quiet_since < 0.2:  # the queue drains (slowly when loaded)
            assert time.monotonic() < deadline
            seen = sub.n_messages + sub.bad_messages
            sub.poll(0.0)
            if sub.n_messages + sub.bad_messages != seen:
                quiet_since = time.monotonic()
        assert sub.flooding, "stale for timeout_s after the last flooded poll"
        clock.advance(0.6)  # past timeout_s (0.5 s) after the last flooded poll
        flooded = sub.flooded_polls
        pub.publish_pose(time.time(), PERSON, np.ones(N_JOINTS, bool))
        deadline = time.monotonic() + 5
        while sub.poll(0.05) == 0:  # camera_covered and human_pose arrive
            assert time.monotonic() < deadline
        assert sub.flooded_polls == flooded and not sub.flooding and not sub.stale()
    finally:
        sub.close()
        pub.close()


def test_deeply_nested_json_is_one_bad_message_and_the_error_does_not_stick():
    pub = PosePublisher("tcp://127.0.0.1:*")
    live = LiveHuman.subscribe(pub.address, timeout_s=0.5)
    sub = live.subscriber
    try:
        deadline = time.monotonic() + 5
        while sub.latest_pose is None:
            assert time.monotonic() < deadline
            pub.publish_pose(time.time(), PERSON, np.ones(N_JOINTS, bool))
            live.observe(0.0)
            time.sleep(0.02)
        before = sub.bad_messages
        nested = b"[" * 100_000 + b"]" * 100_000
        with pytest.raises(RecursionError):
            json.loads(nested)  # what the probe sent
        pub._socket.send_multipart([TOPIC_POSE, nested])
        deadline = time.monotonic() + 5
        while sub.bad_messages == before:
            assert time.monotonic() < deadline
            live.observe(0.0)
            time.sleep(0.01)
        assert sub.bad_messages == before + 1
        assert live.error is None
        live.subscriber.poll = _raise_once(live.subscriber.poll)  # a socket failure, once
        live.observe(0.1)
        assert isinstance(live.error, OSError)
        deadline = time.monotonic() + 5  # a loaded machine may take a while to deliver
        while True:
            pub.publish_pose(time.time(), PERSON, np.ones(N_JOINTS, bool))
            time.sleep(0.02)
            pose = live.observe(0.2)
            if live.error is None and pose.valid.all():
                break
            assert time.monotonic() < deadline, (live.error, pose.valid)
    finally:
        live.close()
        pub.close()


def _raise_once(poll):
    state = {"raised": False}

    def wrapper(*args, **kwargs):
        if not state["raised"]:
            state["raised"] = True
            raise OSError("socket failed")
        return poll(*args, **kwargs)

    return wrapper


def test_a_message_over_the_size_limit_is_refused_by_zeromq():
    pub, sub = _pub_sub()
    try:
        assert sub._socket.getsockopt(zmq.MAXMSGSIZE) == MAX_MESSAGE_BYTES
        assert sub._socket.getsockopt(zmq.RCVHWM) <= 100
        seq = sub.latest_pose.seq
        pub._socket.send_multipart([TOPIC_POSE, b"x" * (MAX_MESSAGE_BYTES + 1)])
        for _ in range(20):
            sub.poll(0.01)
        # Never parsed (the connection was dropped instead), and nothing else happened.
        assert sub.bad_messages == 0 and sub.latest_pose.seq == seq
    finally:
        sub.close()
        pub.close()


def test_hri_gym_live_subscribe_reports_the_flood(capsys):
    import threading

    from hri_gym.humans.live.app import main

    pub = PosePublisher("tcp://127.0.0.1:*")
    done = threading.Event()

    def flood() -> None:  # the socket is used by this thread only from here on
        while not done.is_set():
            pub.publish_pose(time.time(), PERSON, np.ones(N_JOINTS, bool))
            for _ in range(200):
                try:
                    pub._socket.send_multipart([TOPIC_POSE, b"\x00garbage"], flags=zmq.NOBLOCK)
                except zmq.Again:
                    break
            time.sleep(0.001)

    thread = threading.Thread(target=flood, daemon=True)
    thread.start()
    try:
        code = main(["--subscribe", pub.address, "--seconds", "2.5"])
    finally:
        done.set()
        thread.join(timeout=5)
        pub.close()
    out = capsys.readouterr().out
    assert code == 1
    assert "flooded " in out  # the per-second state line
    summary = out.strip().splitlines()[-1]
    assert summary.startswith("hri-gym live: ") and " bad, " in summary
    flooded = int(summary.split(" bad, ")[1].split(" flooded polls")[0])
    assert flooded > 0, summary
