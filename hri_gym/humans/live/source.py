"""`LiveHuman`: a person seen by a camera (in-process or over a ZeroMQ stream) as a `HumanSource`.

Three ways to feed it:

* a recording (session file, frame folder, frames in memory), ``clock="stream"``: the env's
  time drives the replay; :meth:`LiveHuman.observe` at ``t`` processes every frame captured at
  or before ``t`` seconds after the first one, so a replay is deterministic however slow the
  pipeline is;
* a connected camera, ``clock="wall"``: a background thread reads and processes frames; a frame
  is reported at the env time of the call that first sees it, less its age on the wall clock;
* a ZeroMQ subscription (:meth:`LiveHuman.subscribe`) to a camera process that publishes
  (``hri-gym live --publish``), on the wall clock too.

In every mode, a stream that stops (recording over, camera unplugged, publisher gone) is
reported as a covered camera after ``timeout_s``, so the safety filter stops the robot; and
nothing a camera does makes :meth:`observe` raise: failures are kept in :attr:`LiveHuman.error`
and reported as a covered camera.

There is no ground truth for a real person: :meth:`pose` is the best estimate, each joint held
at its last observed position (``initial_pose`` until the camera first sees the person).
"""

from __future__ import annotations

import math
import os
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any
from urllib.parse import parse_qs

import numpy as np
import numpy.typing as npt

from hri_gym.constants import SKELETON_RATE_HZ
from hri_gym.humans.live.camera import (
    CameraPose,
    FrameSource,
    default_camera_pose,
    load_calibration,
    open_camera,
)
from hri_gym.humans.live.pose import (
    DEPTH_MODES,
    LivePipeline,
    PoseConfig,
    PoseDetector,
    SkeletonFrame,
    make_detector,
)
from hri_gym.humans.live.recording import SKELETON_STREAM_SUFFIX, SkeletonStreamHuman
from hri_gym.humans.skeleton import N_JOINTS, HumanPose, check_positions
from hri_gym.humans.source import HumanSource
from hri_gym.validation import positive

__all__ = ["DEFAULT_INITIAL_POSE", "LiveHuman", "is_live_name", "make_live_human"]

#: The body :meth:`LiveHuman.pose` reports before the camera has seen anyone (on a floor at
#: z = 0; shifted to the source's ``floor_z``): standing 3 m out along +x, facing the robot (the
#: metrics see nobody near; the filter sees no valid joint).
DEFAULT_INITIAL_POSE = np.array(
    [
        [3.0, 0.0, 1.15], [3.0, 0.0, 1.40], [3.0, 0.0, 1.62],
        [3.0, -0.18, 1.40], [3.0, 0.18, 1.40], [3.0, -0.20, 1.14], [3.0, 0.20, 1.14],
        [3.0, -0.21, 0.86], [3.0, 0.21, 0.86],
    ]
)
DEFAULT_TIMEOUT_S = 0.5


class _Sample:
    """A frame as LiveHuman keeps it."""

    __slots__ = ("covered", "positions", "reason", "seq", "stamp", "valid")

    def __init__(self, positions: np.ndarray, valid: np.ndarray, covered: bool, reason: str,
                 stamp: float, seq: int) -> None:
        self.positions, self.valid, self.covered, self.reason = positions, valid, covered, reason
        self.stamp = stamp  # stream clock: capture time since the first frame; wall: monotonic time
        self.seq = seq


class LiveHuman(HumanSource):
    """A live person as a :class:`HumanSource`; build one with :meth:`from_camera`,
    :meth:`from_pipeline` or :meth:`subscribe`.

    Attributes:
        error: the last failure of the camera, pipeline or stream (None when all is well).
        counts: frames by outcome (``ok``, ``no_person``, ``camera_covered``, ``jump`` ...).
        latest_frame: the last :class:`SkeletonFrame` processed in-process (None when subscribed).
    """

    rate_hz = SKELETON_RATE_HZ

    def __init__(
        self,
        *,
        pipeline: LivePipeline | None = None,
        subscriber: Any = None,
        clock: str = "auto",
        timeout_s: float = DEFAULT_TIMEOUT_S,
        initial_pose: npt.ArrayLike | None = None,
        floor_z: float = 0.0,
        publisher: Any = None,
        on_frame: Callable[[SkeletonFrame], None] | None = None,
    ) -> None:
        if (pipeline is None) == (subscriber is None):
            raise ValueError("LiveHuman needs exactly one of a pipeline or a subscriber")
        positive(timeout_s, "timeout_s", "s")
        if clock == "auto":
            clock = "wall" if subscriber is not None or (pipeline is not None and pipeline.camera.live) else "stream"
        if clock not in ("stream", "wall"):
            raise ValueError(f"clock must be 'auto', 'stream' or 'wall'; got {clock!r}")
        if subscriber is not None and clock != "wall":
            raise ValueError("a subscribed LiveHuman runs on the wall clock")
        init = (DEFAULT_INITIAL_POSE + np.array([0.0, 0.0, float(floor_z)]) if initial_pose is None
                else check_positions(initial_pose, "initial_pose"))
        if init.shape != (N_JOINTS, 3) or not np.isfinite(init).all():
            raise ValueError(f"initial_pose must be a finite (9, 3) array; got shape {init.shape}")
        self.pipeline = pipeline
        self.subscriber = subscriber
        self.publisher = publisher
        self.on_frame = on_frame
        self.clock = clock
        self.timeout_s = float(timeout_s)
        self.initial_pose = init.copy()
        if pipeline is not None:
            self.rate_hz = float(pipeline.camera.rate_hz)
        self.error: BaseException | None = None
        self.latest_frame: SkeletonFrame | None = None
        self._lock = threading.Lock()
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._closed = False
        self._seq = 0
        self._reset_state()
        if pipeline is not None and clock == "wall":
            self._thread = threading.Thread(target=self._run, name="hri-gym-live-camera", daemon=True)
            self._thread.start()

    # -- construction -----------------------------------------------------------------------

    @classmethod
    def from_camera(
        cls,
        camera: str | os.PathLike[str] | FrameSource | None = None,
        *,
        calibration: str | os.PathLike[str] | CameraPose | None = None,
        detector: str | PoseDetector | None = None,
        config: PoseConfig | None = None,
        publish: str | None = None,
        floor_z: float = 0.0,
        **kwargs: Any,
    ) -> LiveHuman:
        """Open the camera, the calibration and the detector now (so a missing camera, a bad
        session file or calibration fails here, with a clear message).

        Args:
            camera: a :class:`FrameSource`, or a string for
                :func:`~hri_gym.humans.live.camera.open_camera` (None: a connected RealSense).
            calibration: the camera's pose: a :class:`CameraPose` or a calibration file (None:
                :func:`~hri_gym.humans.live.camera.default_camera_pose` for ``floor_z``).
            detector: a :class:`PoseDetector` or a spec for :func:`make_detector`.
            config: the checks' settings.
            publish: also publish every processed frame on this ZeroMQ address.
            floor_z: height of the floor in the world frame (m): places the default camera and
                the body reported before anyone is seen.
            **kwargs: for the constructor (``clock``, ``timeout_s``, ``initial_pose``).
        """
        pose = calibration if isinstance(calibration, CameraPose) else (
            default_camera_pose(floor_z) if calibration is None else load_calibration(calibration)
        )
        source = camera if isinstance(camera, FrameSource) else open_camera(camera)
        try:
            det = detector if detector is not None and not isinstance(detector, str) else make_detector(detector)
            publisher = None
            if publish:
                from hri_gym.humans.live.stream import PosePublisher

                publisher = PosePublisher(publish)
        except Exception:
            source.close()
            raise
        return cls.from_pipeline(LivePipeline(source, det, pose, config), publisher=publisher,
                                 floor_z=floor_z, **kwargs)

    @classmethod
    def from_pipeline(cls, pipeline: LivePipeline, **kwargs: Any) -> LiveHuman:
        """Around an existing pipeline (a custom detector or frame source)."""
        return cls(pipeline=pipeline, **kwargs)

    @classmethod
    def subscribe(cls, address: str | None = None, timeout_s: float = DEFAULT_TIMEOUT_S,
                  **kwargs: Any) -> LiveHuman:
        """Subscribe to a camera process's ``human_pose`` stream (default address
        ``tcp://127.0.0.1:5556``); no message for ``timeout_s`` counts as a covered camera."""
        from hri_gym.humans.live.stream import DEFAULT_ADDRESS, PoseSubscriber

        sub = PoseSubscriber(address or DEFAULT_ADDRESS, timeout_s=timeout_s)
        return cls(subscriber=sub, clock="wall", timeout_s=timeout_s, **kwargs)

    # -- state ------------------------------------------------------------------------------

    def _reset_state(self) -> None:
        with self._lock:
            self._latest: _Sample | None = None
        self._reset_wall = time.monotonic()
        self._first_stamp: float | None = None  # stream clock: camera time of the first frame
        self._pending: Any = None  # stream clock: a frame read but not yet due
        self._held = self.initial_pose.copy()
        self._reported_seq = -1
        self._reported_time = -math.inf
        self._last_t = -math.inf
        self._last_returned: HumanPose | None = None

    @property
    def counts(self) -> dict[str, int]:
        """In-process: frames by outcome; subscribed: the stream's message counters."""
        if self.pipeline is not None:
            return dict(self.pipeline.counts)
        sub = self.subscriber
        return {"messages": sub.n_messages, "bad_messages": sub.bad_messages,
                "flooded_polls": sub.flooded_polls}

    def reset(self, seed: int | None = None) -> None:
        """Restart: a recording from its first frame; a live camera or stream: forget what was
        seen, frames captured before now are not reported."""
        self.error = None
        if self.pipeline is not None and self.clock == "stream":
            try:
                self.pipeline.reset()
            except Exception as err:  # a session file that cannot be reopened
                self.error = err
        elif self.pipeline is not None:
            self.pipeline.builder.reset()
        self._reset_state()

    def close(self) -> None:
        """Stop the camera thread; close the camera, detector, stream sockets (idempotent)."""
        if self._closed:
            return
        self._closed = True
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        for part in (self.pipeline, self.subscriber, self.publisher):
            if part is not None:
                try:
                    part.close()
                except Exception:
                    pass

    # -- taking frames in ---------------------------------------------------------------------

    def _take(self, frame: SkeletonFrame, stamp: float) -> None:
        self.latest_frame = frame
        self._seq += 1
        sample = _Sample(frame.positions, frame.valid, frame.covered, frame.reason, stamp, self._seq)
        with self._lock:
            self._latest = sample
        if self.publisher is not None:
            try:
                self.publisher.publish_pose(time.time(), frame.positions, frame.valid, frame.covered, frame.reason)
            except Exception as err:
                self.error = err
        if self.on_frame is not None:
            self.on_frame(frame)

    def _run(self) -> None:
        """The camera thread (wall clock)."""
        assert self.pipeline is not None
        while not self._stop.is_set():
            try:
                frame = self.pipeline.step(timeout_s=0.2)
            except Exception as err:  # the camera failed: the stream goes stale -> covered
                self.error = err
                return
            if frame is None:
                if self.pipeline.camera.ended:
                    return
                continue
            self._take(frame, time.monotonic())

    def _advance_stream(self, t: float) -> None:
        """Stream clock: process every frame captured at or before ``t`` after the first."""
        assert self.pipeline is not None
        camera = self.pipeline.camera
        while True:
            if self._pending is None:
                if camera.ended:
                    return
                frame = camera.read(timeout_s=1.0)
                if frame is None:
                    return
                if self._first_stamp is None:
                    self._first_stamp = frame.time
                self._pending = frame
            rel = self._pending.time - (self._first_stamp or 0.0)
            if rel > t + 1e-9:
                return
            frame, self._pending = self._pending, None
            out = self.pipeline.process(frame)
            self._take(out, rel)

    def _poll_subscriber(self) -> None:
        sub = self.subscriber
        sub.poll(0.0)
        msg = sub.latest_pose
        if msg is not None and msg.seq != getattr(self, "_sub_seq", None) and msg.time >= self._reset_wall:
            self._sub_seq = msg.seq
            self._seq += 1
            with self._lock:
                self._latest = _Sample(msg.positions, msg.valid, msg.covered, msg.reason, msg.time, self._seq)

    def _update(self, t: float) -> None:
        if self.error is not None and self.clock == "stream":
            return
        try:
            if self.subscriber is not None:
                self._poll_subscriber()
                self.error = None  # a stream that works again is not failed for ever
            elif self.clock == "stream":
                self._advance_stream(t)
        except Exception as err:  # never let a camera problem crash the control loop
            self.error = err

    # -- the HumanSource interface --------------------------------------------------------------

    def _age(self, sample: _Sample, t: float) -> float:
        if self.clock == "stream":
            return t - sample.stamp
        return time.monotonic() - sample.stamp

    def observe(self, t: float) -> HumanPose:
        """The latest frame at env time ``t``: its joints and mask; a covered camera when the
        camera says so, or when no frame came for ``timeout_s`` (stream stopped or failed)."""
        t = float(t)
        if t < self._last_t and self._last_returned is not None:
            return self._last_returned  # time does not run backwards for a live person
        self._last_t = t
        self._update(t)
        if self.subscriber is not None and self.subscriber.flooding:
            # More messages than a poll may take: none of them can be trusted to be current.
            pose = self._covered_pose(t)
            self._last_returned = pose
            return pose
        with self._lock:
            sample = self._latest
        if sample is None:
            started = self.clock == "stream" or time.monotonic() - self._reset_wall <= self.timeout_s
            if started and self.error is None:
                pose = HumanPose(np.full((N_JOINTS, 3), np.nan), np.zeros(N_JOINTS, dtype=bool), time=0.0)
            else:
                pose = self._covered_pose(t)
            self._last_returned = pose
            return pose
        age = self._age(sample, t)
        if age > self.timeout_s:
            pose = self._covered_pose(t)
        else:
            if sample.seq != self._reported_seq:
                # Fix the frame's env time when first seen: now less its age; never backwards.
                when = sample.stamp if self.clock == "stream" else t - max(age, 0.0)
                self._reported_time = max(min(when, t), self._reported_time + 1e-6)
                self._reported_seq = sample.seq
                if sample.valid.any():
                    self._held = np.where(sample.valid[:, None], sample.positions, self._held)
            pose = HumanPose(sample.positions, sample.valid, time=self._reported_time,
                             camera_covered=sample.covered)
        self._last_returned = pose
        return pose

    def _covered_pose(self, t: float) -> HumanPose:
        self._reported_time = max(t, self._reported_time)
        return HumanPose(np.full((N_JOINTS, 3), np.nan), np.zeros(N_JOINTS, dtype=bool),
                         time=self._reported_time, camera_covered=True)

    def pose(self, t: float) -> HumanPose:
        """The best estimate of the body (complete): each joint's last observed position."""
        return HumanPose(self.positions_at(t), time=t)

    def positions_at(self, t: float) -> np.ndarray:
        if float(t) >= self._last_t:
            self.observe(t)
        return self._held.copy()

    @property
    def stale(self) -> bool:
        """True when the last observation reported a covered camera because no frame came."""
        return self._last_returned is not None and self._last_returned.camera_covered


# --------------------------------------------------------------------------------------------
# Names
# --------------------------------------------------------------------------------------------


def is_live_name(name: str) -> bool:
    """Whether ``make_human`` should hand ``name`` to :func:`make_live_human`."""
    return (name == "live" or name.startswith(("live:", "zmq://", "tcp://"))
            or name.endswith(SKELETON_STREAM_SUFFIX))


def make_live_human(name: str, floor_z: float = 0.0) -> HumanSource:
    """A source from a name:

    * ``"live"``: a connected RealSense camera;
    * ``"live:<camera>"``: ``<camera>`` as :func:`~hri_gym.humans.live.camera.open_camera`
      takes it (``realsense:<serial>``, a ``.db3``/``.bag`` session file, a frame folder);
    * options after ``?``, joined by ``&``: ``calibration=<file>``, ``detector=tasks:<model>``,
      ``timeout=<s>``, ``publish=<address>``, ``depth=per_joint|anchor`` (the thesis's method)
      (e.g. ``live:session.bag?calibration=cam.json&depth=anchor``);
    * ``"zmq://host:port"`` or ``"tcp://host:port"``: subscribe to a camera process
      (option ``?timeout=<s>``);
    * ``"<file>.skeleton.csv"``: replay a recorded skeleton stream in its world frame.

    A calibrated camera's skeletons are already in the world frame; ``floor_z`` (the floor's
    height in it) only places the default camera (1.3 m above the floor) and the body reported
    before anyone is seen.

    Raises:
        ValueError: a malformed name or option; the camera, stream and calibration errors of
            :meth:`LiveHuman.from_camera` / :meth:`LiveHuman.subscribe` (CameraError,
            CalibrationError, StreamError) at once.
    """
    if name.endswith(SKELETON_STREAM_SUFFIX) and not name.startswith("live"):
        return SkeletonStreamHuman(name)
    base, _, query = name.partition("?")
    options = {k: v[-1] for k, v in parse_qs(query, keep_blank_values=True).items()}
    unknown = set(options) - {"calibration", "detector", "timeout", "publish", "depth"}
    if unknown:
        raise ValueError(f"unknown live source option(s) {sorted(unknown)} in {name!r}; "
                         "use calibration=, detector=, timeout=, publish=, depth=")
    config = None
    if "depth" in options:
        if options["depth"] not in DEPTH_MODES:
            raise ValueError(f"depth must be one of {', '.join(DEPTH_MODES)} in {name!r}")
        config = PoseConfig(depth_mode=options["depth"])
    try:
        timeout = float(options.get("timeout", DEFAULT_TIMEOUT_S))
    except ValueError:
        raise ValueError(f"timeout must be a number of seconds in {name!r}") from None
    if base.startswith(("zmq://", "tcp://")):
        return LiveHuman.subscribe(base, timeout_s=timeout, floor_z=floor_z)
    if base == "live":
        camera: str | None = None
    elif base.startswith("live:"):
        camera = base[len("live:"):] or None
        if camera and not camera.startswith("realsense"):
            camera = str(Path(camera).expanduser())
    else:
        raise ValueError(f"{name!r} is not a live source name (live, live:<camera>, zmq://host:port)")
    return LiveHuman.from_camera(
        camera, calibration=options.get("calibration") or None, detector=options.get("detector") or None,
        publish=options.get("publish") or None, timeout_s=timeout, floor_z=floor_z, config=config,
    )
