"""The camera pipeline's topics over ZeroMQ: ``human_pose``, ``predicted_poses``, ``camera_covered``.

What the thesis's ROS topics carried, as ZeroMQ PUB/SUB messages, so the camera pipeline can run
in its own process (``hri-gym live --publish``) and the environments subscribe
(:meth:`hri_gym.humans.live.source.LiveHuman.subscribe`).

Every message is three or more ZeroMQ frames: the topic, a UTF-8 JSON header, and for array
topics one raw little-endian buffer per array (its dtype and shape are in the header's
``"arrays"`` list). Headers carry ``"v": 1``, ``"seq"`` (per publisher) and ``"sent"`` (the
publisher's ``time.time()`` when sending).

* ``human_pose``: header ``time`` (capture time, publisher's ``time.time()`` clock), ``reason``,
  ``covered``; arrays ``positions`` float64 ``(9, 3)`` (world frame, m; NaN where not valid)
  and ``valid`` uint8 ``(9,)``.
* ``camera_covered``: header ``covered`` (bool) and ``time``; sent with every camera frame, so
  it is also the stream's heartbeat.
* ``predicted_poses``: header ``made_at`` (capture time of the last frame used), ``rate_hz``;
  arrays ``mean`` and ``sigma`` float64 ``(H, 9, 3)``.

The subscriber converts capture times to its own clock as ``receive time - (sent - time)``, so
the two processes' clocks need not agree. When no message has arrived for ``timeout_s``, the
stream is stale and :attr:`PoseSubscriber.covered` is True: the safety filter stops the robot.

The subscriber runs inside the control loop, so a peer must not be able to stall it or fill its
memory: a message part over :data:`MAX_MESSAGE_BYTES` drops the connection (ZeroMQ's
``MAXMSGSIZE``), at most :data:`RECEIVE_QUEUE` messages wait in ZeroMQ's queue (``RCVHWM``; the
rest are dropped there), and one :meth:`PoseSubscriber.poll` takes at most
:data:`MAX_MESSAGES_PER_POLL` messages or :data:`MAX_POLL_S` seconds. A poll that finds a
full queue (:data:`RECEIVE_QUEUE` messages or more: some were dropped) or runs out of time is
a flood: counted, and the stream counts as stale until ``timeout_s`` after the last flooded
poll, so the robot stops rather than act on a stream it cannot keep up with. A camera sends
two or three messages a frame (60-90 a second); an env polls at least once a camera frame.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from hri_gym.humans.live.camera import LIVE_INSTALL_HINT
from hri_gym.humans.prediction.base import Prediction
from hri_gym.humans.skeleton import N_JOINTS
from hri_gym.validation import positive

__all__ = [
    "DEFAULT_ADDRESS",
    "MAX_MESSAGES_PER_POLL",
    "MAX_MESSAGE_BYTES",
    "MAX_POLL_S",
    "RECEIVE_QUEUE",
    "TOPIC_COVERED",
    "TOPIC_POSE",
    "TOPIC_PREDICTION",
    "PosePublisher",
    "PoseSubscriber",
    "StreamError",
    "StreamPose",
    "normalise_address",
]

DEFAULT_ADDRESS = "tcp://127.0.0.1:5556"
TOPIC_POSE = b"human_pose"
TOPIC_PREDICTION = b"predicted_poses"
TOPIC_COVERED = b"camera_covered"
VERSION = 1

#: Largest message part the subscriber takes (bytes): a pose is about 500 bytes, a 20 s
#: forecast at 30 Hz (two float64 ``(600, 9, 3)`` arrays) about 260 kB.
MAX_MESSAGE_BYTES = 512 * 1024
#: Messages ZeroMQ queues for the subscriber before dropping new ones: five camera frames. A
#: poll that takes this many has found the queue full: a flood.
RECEIVE_QUEUE = 16
#: Budget of one :meth:`PoseSubscriber.poll`: at most this many messages ...
MAX_MESSAGES_PER_POLL = 2 * RECEIVE_QUEUE
#: ... and this many seconds (a 1 kHz control loop polls between its ticks).
MAX_POLL_S = 0.002


class StreamError(RuntimeError):
    """A stream socket cannot be opened (bad address, port in use, pyzmq missing)."""


def _import_zmq() -> Any:
    try:
        import zmq
    except ImportError as err:
        raise StreamError(f"pyzmq cannot be imported ({err}); {LIVE_INSTALL_HINT}") from None
    return zmq


def normalise_address(address: str) -> str:
    """``zmq://host:port`` -> ``tcp://host:port``; ``tcp://``, ``ipc://`` and ``inproc://`` as is."""
    text = str(address).strip()
    if text.startswith("zmq://"):
        text = "tcp://" + text[len("zmq://"):]
    if not text.startswith(("tcp://", "ipc://", "inproc://")):
        raise StreamError(f"stream address {address!r} must look like tcp://127.0.0.1:5556 (or zmq://...)")
    return text


def _pack(topic: bytes, header: dict[str, Any], arrays: dict[str, np.ndarray]) -> list[bytes]:
    specs = []
    buffers = []
    for name, arr in arrays.items():
        a = np.ascontiguousarray(arr)
        if a.dtype.byteorder == ">":
            a = a.astype(a.dtype.newbyteorder("<"))
        specs.append({"name": name, "dtype": a.dtype.str, "shape": list(a.shape)})
        buffers.append(a.tobytes())
    header = {**header, "arrays": specs}
    return [topic, json.dumps(header, allow_nan=True).encode(), *buffers]


def _unpack(parts: list[bytes]) -> tuple[bytes, dict[str, Any], dict[str, np.ndarray]]:
    """Raises ValueError on any malformed message."""
    if len(parts) < 2:
        raise ValueError("message has no header")
    topic = bytes(parts[0])
    header = json.loads(bytes(parts[1]).decode())
    if not isinstance(header, dict) or header.get("v") != VERSION:
        raise ValueError(f"unknown message version {header.get('v') if isinstance(header, dict) else None}")
    specs = header.get("arrays", [])
    if len(specs) != len(parts) - 2:
        raise ValueError("array count does not match the header")
    arrays = {}
    for spec, buf in zip(specs, parts[2:], strict=True):
        dtype = np.dtype(spec["dtype"])
        shape = tuple(int(s) for s in spec["shape"])
        if dtype.kind not in "fiub":
            raise ValueError(f"unexpected dtype {dtype}")
        arr = np.frombuffer(bytes(buf), dtype=dtype)
        arrays[str(spec["name"])] = arr.reshape(shape)
    return topic, header, arrays


class PosePublisher:
    """Publishes the camera pipeline's topics.

    Args:
        address: where to bind (``tcp://127.0.0.1:5556``; port ``*`` picks a free one, see
            :attr:`address`).
        bind: bind (the usual: the camera process owns the address) or connect.

    Raises:
        StreamError: when pyzmq is missing, the address is malformed or already in use.
    """

    def __init__(self, address: str = DEFAULT_ADDRESS, *, bind: bool = True) -> None:
        zmq = _import_zmq()
        self._zmq = zmq
        self._socket = zmq.Context.instance().socket(zmq.PUB)
        self._socket.setsockopt(zmq.LINGER, 0)
        self._socket.setsockopt(zmq.SNDHWM, 100)
        target = normalise_address(address)
        try:
            if bind:
                self._socket.bind(target)
            else:
                self._socket.connect(target)
        except zmq.ZMQError as err:
            self._socket.close()
            raise StreamError(f"cannot {'bind' if bind else 'connect'} the publisher to {target}: {err}") from None
        endpoint = self._socket.getsockopt(zmq.LAST_ENDPOINT)
        self.address = endpoint.decode() if bind and endpoint else target
        self._seq = 0

    def _send(self, topic: bytes, header: dict[str, Any], arrays: dict[str, np.ndarray] | None = None) -> None:
        self._seq += 1
        head = {"v": VERSION, "seq": self._seq, "sent": time.time(), **header}
        try:
            self._socket.send_multipart(_pack(topic, head, arrays or {}), flags=self._zmq.NOBLOCK)
        except self._zmq.Again:  # no subscriber keeping up: drop, like a camera topic
            pass

    def publish_pose(self, capture_time: float, positions: np.ndarray, valid: np.ndarray,
                     covered: bool = False, reason: str = "ok") -> None:
        """One camera frame's ``camera_covered`` and ``human_pose`` messages (``capture_time``
        on this process's ``time.time()`` clock)."""
        pos = np.asarray(positions, dtype=np.float64).reshape(N_JOINTS, 3)
        ok = np.asarray(valid, dtype=bool).reshape(N_JOINTS) & np.isfinite(pos).all(axis=1)
        self._send(TOPIC_COVERED, {"covered": bool(covered), "time": float(capture_time)})
        self._send(
            TOPIC_POSE,
            {"time": float(capture_time), "covered": bool(covered), "reason": str(reason)},
            {"positions": np.where(ok[:, None], pos, np.nan), "valid": ok.astype(np.uint8)},
        )

    def publish_prediction(self, prediction: Prediction, made_at: float | None = None) -> None:
        """A forecast; ``made_at`` (default ``prediction.made_at``) on the ``time.time()`` clock."""
        self._send(
            TOPIC_PREDICTION,
            {"made_at": float(prediction.made_at if made_at is None else made_at),
             "rate_hz": float(prediction.rate_hz)},
            {"mean": np.asarray(prediction.mean, dtype=np.float64),
             "sigma": np.asarray(prediction.sigma, dtype=np.float64)},
        )

    def close(self) -> None:
        self._socket.close()

    def __enter__(self) -> PosePublisher:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


@dataclass(frozen=True)
class StreamPose:
    """A received ``human_pose`` message.

    Attributes:
        time: capture time on the subscriber's clock (s).
        positions: ``(9, 3)`` world frame, NaN where not valid.
        valid: ``(9,)`` bool.
        covered: the camera was covered.
        reason: the frame's outcome.
        seq: the publisher's message number.
    """

    time: float
    positions: np.ndarray
    valid: np.ndarray
    covered: bool
    reason: str
    seq: int


class PoseSubscriber:
    """Receives the topics; :meth:`poll` drains what has arrived without blocking.

    Args:
        address: the publisher's address (``tcp://127.0.0.1:5556``).
        timeout_s: no message for this long makes the stream stale (:attr:`covered` True).
        clock: the local clock (s), ``time.monotonic`` by default.

    Malformed messages (any exception while parsing one, ``RecursionError`` included) are
    counted in :attr:`bad_messages` and ignored. Flooded polls (see the module docstring) are
    counted in :attr:`flooded_polls`; the stream is stale for ``timeout_s`` after each.

    Attributes:
        n_messages: good messages taken in.
        bad_messages: malformed messages ignored.
        flooded_polls: polls that found a full queue or ran out of time.
    """

    def __init__(self, address: str = DEFAULT_ADDRESS, timeout_s: float = 0.5,
                 clock: Callable[[], float] = time.monotonic) -> None:
        positive(timeout_s, "timeout_s", "s")
        zmq = _import_zmq()
        self._zmq = zmq
        self.address = normalise_address(address)
        self.timeout_s = float(timeout_s)
        self.clock = clock
        self._socket = zmq.Context.instance().socket(zmq.SUB)
        self._socket.setsockopt(zmq.LINGER, 0)
        self._socket.setsockopt(zmq.RCVHWM, RECEIVE_QUEUE)
        self._socket.setsockopt(zmq.MAXMSGSIZE, MAX_MESSAGE_BYTES)
        for topic in (TOPIC_POSE, TOPIC_PREDICTION, TOPIC_COVERED):
            self._socket.setsockopt(zmq.SUBSCRIBE, topic)
        try:
            self._socket.connect(self.address)
        except zmq.ZMQError as err:
            self._socket.close()
            raise StreamError(f"cannot connect the subscriber to {self.address}: {err}") from None
        self._poller = zmq.Poller()
        self._poller.register(self._socket, zmq.POLLIN)
        self.started_at = clock()
        self.last_message_at: float | None = None
        self.latest_pose: StreamPose | None = None
        self.latest_prediction: Prediction | None = None
        self.camera_reported_covered = False
        self.bad_messages = 0
        self.n_messages = 0
        self.flooded_polls = 0
        self._flooded_at = -math.inf  # clock time of the last flooded poll

    def _local_time(self, header: dict[str, Any], key: str, received: float) -> float:
        latency = float(header["sent"]) - float(header[key])
        if not math.isfinite(latency):
            raise ValueError("non-finite time")
        return received - max(latency, 0.0)

    def _handle(self, parts: list[bytes], received: float) -> None:
        topic, header, arrays = _unpack(parts)
        if topic == TOPIC_COVERED:
            self.camera_reported_covered = bool(header["covered"])
        elif topic == TOPIC_POSE:
            pos = np.asarray(arrays["positions"], dtype=float).reshape(N_JOINTS, 3)
            valid = np.asarray(arrays["valid"]).reshape(N_JOINTS).astype(bool) & np.isfinite(pos).all(axis=1)
            covered = bool(header.get("covered", False))
            self.camera_reported_covered = covered
            self.latest_pose = StreamPose(self._local_time(header, "time", received), pos, valid, covered,
                                          str(header.get("reason", "")), int(header["seq"]))
        elif topic == TOPIC_PREDICTION:
            self.latest_prediction = Prediction(
                arrays["mean"], arrays["sigma"], rate_hz=float(header["rate_hz"]),
                made_at=self._local_time(header, "made_at", received),
            )
        else:
            raise ValueError(f"unknown topic {topic!r}")

    def poll(self, wait_s: float = 0.0) -> int:
        """Take in the messages that have arrived (waiting up to ``wait_s`` for the first), at
        most :data:`MAX_MESSAGES_PER_POLL` of them or for :data:`MAX_POLL_S` seconds; returns
        how many were good."""
        timeout_ms = max(int(wait_s * 1000), 0)
        if not self._poller.poll(timeout_ms):
            return 0
        zmq = self._zmq
        deadline = time.perf_counter() + MAX_POLL_S
        good = taken = 0
        out_of_time = False
        while taken < MAX_MESSAGES_PER_POLL:
            try:
                parts = self._socket.recv_multipart(flags=zmq.NOBLOCK)
            except zmq.Again:
                break
            taken += 1
            received = self.clock()
            try:
                self._handle(parts, received)
            except Exception:  # any malformed message, RecursionError of deep JSON included
                self.bad_messages += 1
            else:
                self.last_message_at = received
                self.n_messages += 1
                good += 1
            if time.perf_counter() > deadline:
                # Out of time with messages still waiting is a flood; a poll merely slowed by
                # a loaded machine, its queue empty, is not.
                out_of_time = bool(self._poller.poll(0))
                break
        if taken >= RECEIVE_QUEUE or out_of_time:
            self.flooded_polls += 1
            self._flooded_at = self.clock()
        return good

    @property
    def flooding(self) -> bool:
        """A poll within the last ``timeout_s`` was flooded."""
        return self.clock() - self._flooded_at <= self.timeout_s

    def stale(self, now: float | None = None) -> bool:
        """No good message within ``timeout_s`` (counting from start-up before the first), or a
        flooded poll within it."""
        t = self.clock() if now is None else now
        if t - self._flooded_at <= self.timeout_s:
            return True
        last = self.started_at if self.last_message_at is None else self.last_message_at
        return t - last > self.timeout_s

    def summary(self) -> str:
        """The counters in one line, e.g. ``"120 good, 3 bad, 0 flooded polls"``."""
        text = f"{self.n_messages} good, {self.bad_messages} bad, {self.flooded_polls} flooded polls"
        return text + (" (flooding now)" if self.flooding else "")

    @property
    def covered(self) -> bool:
        """The camera reported covered, or the stream is stale."""
        return self.camera_reported_covered or self.stale()

    def close(self) -> None:
        self._socket.close()

    def __enter__(self) -> PoseSubscriber:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
