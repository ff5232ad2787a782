"""Intel RealSense input: a connected camera or a recorded session file, through pyrealsense2.

:class:`RealSenseCamera` reads both with pyrealsense2's plain ``rs.pipeline``: a session file is
opened with ``rs.config.enable_device_from_file(path, repeat_playback=False)`` and played back
not in real time, so every recorded frame is delivered in order however slowly it is read; depth
is aligned to the colour image with ``rs.align(rs.stream.color)`` unless it is already in the
colour camera's pixels. Session files of every kind the SDK writes open this way: ``.bag`` (ROS 1,
RealSense Viewer and ``rs-record`` up to SDK 2.55), ``.db3`` (ROS 2, newer SDKs) and the files
:func:`record_session` writes.

:func:`record_session` writes synthetic frames to a session file through a ``pyrealsense2``
software device, so the RealSense path can be tested without a camera.
"""

from __future__ import annotations

import gc
import os
import time
from collections import deque
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from hri_gym.humans.live.camera.intrinsics import (
    LIVE_INSTALL_HINT,
    SESSION_SUFFIXES,
    CameraError,
    CameraFrame,
    Intrinsics,
)
from hri_gym.humans.live.camera.sources import FrameSource

__all__ = ["COLOR_FORMATS", "RealSenseCamera", "import_realsense", "record_session"]

#: Colour formats read, and the channel order that makes each RGB.
COLOR_FORMATS: dict[str, tuple[int, int, int]] = {"rgb8": (0, 1, 2), "bgr8": (2, 1, 0)}
#: After a session file's playback has stopped, how long (s) to wait for frames still on their
#: way through the pipeline's queues before calling the file ended.
_END_GRACE_S = 0.5  # a loaded machine delivers the last frames late (0.15 s was short)


def import_realsense() -> Any:
    """``pyrealsense2``, or a :class:`CameraError` saying how to install it."""
    try:
        import pyrealsense2 as rs
    except ImportError as err:
        raise CameraError(f"pyrealsense2 cannot be imported ({err}); {LIVE_INSTALL_HINT}") from None
    return rs


def _same_view(depth_profile: Any, color_profile: Any) -> bool:
    """Whether depth is already in the colour image's pixels (same intrinsics, identity extrinsics)."""
    try:
        a, b = depth_profile.get_intrinsics(), color_profile.get_intrinsics()
        ext = depth_profile.get_extrinsics_to(color_profile)
    except RuntimeError:
        return False
    same = (a.width, a.height) == (b.width, b.height) and all(
        abs(x - y) < 1e-6 for x, y in ((a.fx, b.fx), (a.fy, b.fy), (a.ppx, b.ppx), (a.ppy, b.ppy))
    )
    return bool(same and np.allclose(np.reshape(ext.rotation, (3, 3)), np.eye(3), atol=1e-9)
                and np.allclose(ext.translation, 0.0, atol=1e-9))


class RealSenseCamera(FrameSource):
    """A connected RealSense camera, or a session file played back; colour and depth aligned to
    the colour image.

    Args:
        session_file: a ``.bag`` or ``.db3`` recording; None opens a connected camera.
        serial: the camera's serial number when several are connected (None: the first).
        width, height, fps: stream settings of a connected camera (colour and depth alike).
        real_time: playback paced at the recording's rate, dropping frames that are not read in
            time (None: False for files, so every recorded frame is processed, in order).
        timeout_s: how long :meth:`start` waits for the first frame.

    Attributes:
        aligned: the recorded depth is already in the colour image's pixels (same intrinsics,
            no offset), so ``rs.align`` is skipped; otherwise every frame is aligned.
        depth_scale: metres per depth unit.

    Raises:
        CameraError: at start-up: pyrealsense2 missing, no camera connected (or none with that
            serial), a session file that does not exist, is truncated or corrupt, lacks a colour
            or depth stream, or holds colour in a format other than rgb8/bgr8.
    """

    def __init__(
        self,
        session_file: str | os.PathLike[str] | None = None,
        *,
        serial: str | None = None,
        width: int = 640,
        height: int = 480,
        fps: int = 30,
        real_time: bool | None = None,
        timeout_s: float = 5.0,
    ) -> None:
        self.session_file = None if session_file is None else Path(session_file)
        if self.session_file is not None:
            if not self.session_file.is_file():
                raise CameraError(f"session file {self.session_file} does not exist")
            if self.session_file.suffix.lower() not in SESSION_SUFFIXES:
                raise CameraError(
                    f"session file {self.session_file} must be a RealSense recording ({', '.join(SESSION_SUFFIXES)})"
                )
        self.serial = serial
        self.width, self.height, self.fps = int(width), int(height), int(fps)
        self.live = self.session_file is None
        self.real_time = self.live if real_time is None else bool(real_time)
        self.rate_hz = float(fps)
        self.timeout_s = float(timeout_s)
        self._rs = import_realsense()
        self._pipe: Any = None
        self._playback: Any = None
        self._align: Any = None
        self.aligned = False
        self.depth_scale = 0.001
        self._ended = False
        self._count = 0
        self._first: CameraFrame | None = None
        self.start()

    # -- start and stop ---------------------------------------------------------------------

    def _describe(self) -> str:
        return f"session file {self.session_file}" if self.session_file else "RealSense camera"

    def _config(self) -> Any:
        rs = self._rs
        cfg = rs.config()
        if self.session_file is not None:
            cfg.enable_device_from_file(str(self.session_file), repeat_playback=False)
            return cfg
        devices = list(rs.context().query_devices())
        if not devices:
            raise CameraError(
                "no RealSense camera found (pyrealsense2 lists 0 devices): connect one by USB 3, "
                "or pass a recorded session file (.bag/.db3) or a folder of frames instead"
            )
        serials = [d.get_info(rs.camera_info.serial_number) for d in devices]
        if self.serial is not None:
            if self.serial not in serials:
                raise CameraError(f"no RealSense camera with serial {self.serial}; connected: {serials}")
            cfg.enable_device(self.serial)
        cfg.enable_stream(rs.stream.color, self.width, self.height, rs.format.rgb8, self.fps)
        cfg.enable_stream(rs.stream.depth, self.width, self.height, rs.format.z16, self.fps)
        return cfg

    def start(self) -> None:
        rs = self._rs
        try:
            cfg = self._config()
            pipe = rs.pipeline()
            if self.session_file is not None:
                # Resolving first opens the playback device the pipeline will use, so real time
                # is off before the first frame is read; switched off after start(), the first
                # frames are sometimes skipped (measured: 2 of 25 in one run of three).
                playback = cfg.resolve(rs.pipeline_wrapper(pipe)).get_device().as_playback()
                playback.set_real_time(self.real_time)
                # Paused until the pipeline listens: started playing, the first frame is now and
                # then lost (measured: 2 of 60 runs of a 25-frame file; 0 of 60 paused).
                playback.pause()
            profile = pipe.start(cfg)
            if self.session_file is not None:
                playback.resume()
        except RuntimeError as err:
            self.close()
            if isinstance(err, CameraError):
                raise
            what = " (is it truncated or not a RealSense recording?)" if self.session_file else ""
            raise CameraError(f"cannot start the {self._describe()}{what}: {err}") from None
        self._pipe = pipe
        try:
            device = profile.get_device()
            self._playback = device.as_playback() if self.session_file is not None else None
            kinds = {s.stream_type(): s for s in profile.get_streams()}
            missing = [name for kind, name in ((rs.stream.color, "colour"), (rs.stream.depth, "depth"))
                       if kind not in kinds]
            if missing:
                raise CameraError(
                    f"the {self._describe()} has no {' and no '.join(missing)} stream "
                    f"(it holds {sorted(str(k).split('.')[-1] for k in kinds)}); hri-gym needs colour and depth"
                )
            color = kinds[rs.stream.color].as_video_stream_profile()
            depth = kinds[rs.stream.depth].as_video_stream_profile()
            self._format = str(color.format()).split(".")[-1]
            if self._format not in COLOR_FORMATS:
                raise CameraError(
                    f"the {self._describe()} has colour format {self._format}; hri-gym reads rgb8 or bgr8 "
                    "(record the colour stream as RGB8 or BGR8)"
                )
            intr = color.get_intrinsics()
            self.intrinsics = Intrinsics(intr.width, intr.height, intr.fx, intr.fy, intr.ppx, intr.ppy)
            self.rate_hz = float(color.fps()) or self.rate_hz
            self.depth_scale = float(device.first_depth_sensor().get_depth_scale())
            self.aligned = _same_view(depth, color)
        except RuntimeError as err:
            self.close()
            if isinstance(err, CameraError):
                raise
            raise CameraError(f"the {self._describe()} cannot be read: {err}") from None
        # Depth already in the colour camera's view (same intrinsics, no offset): rs.align
        # would only resample it (it drops rows and shifts edges by a pixel), so it is skipped.
        self._align = None if self.aligned else rs.align(rs.stream.color)
        self._ended = False
        self._count = 0
        self._last_color: tuple[int, float] | None = None
        # The first frame proves the stream works (a file that lost its frames fails here).
        first = self._read(self.timeout_s)
        if first is None:
            self.close()
            raise CameraError(f"the {self._describe()} delivered no frame within {self.timeout_s} s")
        self._first = first

    def restart(self) -> None:
        if self.live:
            return
        self.close()
        self.start()

    def close(self) -> None:
        if self._pipe is not None:
            try:
                self._pipe.stop()
            except RuntimeError:
                pass
            self._pipe = None
        self._playback = None
        self._first = None

    @property
    def ended(self) -> bool:
        return self._ended

    # -- frames -----------------------------------------------------------------------------

    def _wait(self, timeout_s: float) -> Any:
        """The next frameset, or None on a timeout or at the file's end."""
        if self._playback is None:
            ok, frames = self._pipe.try_wait_for_frames(max(int(timeout_s * 1000), 1))
            return frames if ok else None
        stopped = self._rs.playback_status.stopped
        deadline = time.monotonic() + timeout_s
        stopped_since: float | None = None
        while True:
            ok, frames = self._pipe.try_wait_for_frames(20)
            if ok:
                return frames
            now = time.monotonic()
            if self._playback.current_status() == stopped:
                stopped_since = now if stopped_since is None else stopped_since
                if now - stopped_since >= _END_GRACE_S:
                    self._ended = True
                    return None
            if now >= deadline:
                return None

    def _read(self, timeout_s: float) -> CameraFrame | None:
        if self._pipe is None or self._ended:
            return None
        try:
            # One frame per colour frame: a frameset with one stream only, or with a colour frame
            # already delivered (paired again with the next depth frame, as in real recordings
            # whose depth runs faster than colour), is skipped.
            while True:
                frames = self._wait(timeout_s)
                if frames is None:
                    return None
                color_frame = frames.get_color_frame()
                if not (color_frame and frames.get_depth_frame()):
                    continue
                key = (color_frame.get_frame_number(), color_frame.get_timestamp())
                if key != self._last_color:
                    self._last_color = key
                    break
            if self._align is not None:
                frames = self._align.process(frames)
            color_frame, depth_frame = frames.get_color_frame(), frames.get_depth_frame()
            color = np.asanyarray(color_frame.get_data())
            raw = np.asanyarray(depth_frame.get_data())
            stamp = color_frame.get_timestamp() / 1000.0
        except RuntimeError as err:
            raise CameraError(f"the {self._describe()} failed while streaming: {err}") from None
        rgb = np.ascontiguousarray(color[:, :, list(COLOR_FORMATS[self._format])], dtype=np.uint8)
        depth = raw.astype(np.float32) * np.float32(self.depth_scale)
        index, self._count = self._count, self._count + 1
        return CameraFrame(rgb, depth, stamp, index)

    def read(self, timeout_s: float = 1.0) -> CameraFrame | None:
        if self._first is not None:
            first, self._first = self._first, None
            return first
        return self._read(timeout_s)


def record_session(
    path: str | os.PathLike[str],
    frames: Iterable[tuple[np.ndarray, np.ndarray]],
    intrinsics: Intrinsics,
    rate_hz: float = 30.0,
    depth_scale: float = 0.001,
    depth_intrinsics: Intrinsics | None = None,
    color_format: str = "rgb8",
    with_depth: bool = True,
) -> Path:
    """Record ``(color RGB uint8 (H, W, 3), depth metres (H, W))`` pairs to a RealSense session
    file through a ``pyrealsense2`` software device; :class:`RealSenseCamera` plays it back.

    Depth is stored as 16-bit units of ``depth_scale`` m (1 mm: up to 65.5 m); NaN, negative or
    zero depth is stored as 0 (no depth). With ``depth_intrinsics`` the depth images are in a
    depth camera's own view (same centre and axes as the colour camera), as a real camera
    records them, and playback aligns them to the colour image. Returns the path (``.db3``, the
    recorder's format).

    ``color_format`` is how the colour stream is stored: ``"rgb8"``, ``"bgr8"``, or ``"yuyv"``
    (pixels not converted, only to test that such a file is refused); ``with_depth=False``
    records the colour stream alone (the depth images are ignored).
    """
    bpp_of = {"rgb8": 3, "bgr8": 3, "yuyv": 2}
    if color_format not in bpp_of:
        raise ValueError(f"color_format must be one of {sorted(bpp_of)}; got {color_format!r}")
    color_bpp = bpp_of[color_format]
    rs = import_realsense()
    out = Path(path)
    if out.suffix.lower() != ".db3":
        raise ValueError(f"pyrealsense2 records to .db3 files; got {out}")
    out.parent.mkdir(parents=True, exist_ok=True)
    if out.exists():
        out.unlink()
    w, h = intrinsics.width, intrinsics.height
    di = depth_intrinsics or intrinsics
    dw, dh = di.width, di.height

    def rs_intrinsics(i: Intrinsics) -> Any:
        out = rs.intrinsics()
        out.width, out.height = i.width, i.height
        out.fx, out.fy, out.ppx, out.ppy = i.fx, i.fy, i.cx, i.cy
        out.model = rs.distortion.none
        out.coeffs = [0.0] * 5
        return out

    fps = max(round(rate_hz), 1)

    device = rs.software_device()
    depth_sensor = device.add_sensor("Depth")
    color_sensor = device.add_sensor("Color")

    def stream(kind: Any, uid: int, bpp: int, fmt: Any, i: Intrinsics) -> Any:
        s = rs.video_stream()
        s.type, s.index, s.uid = kind, 0, uid
        s.width, s.height, s.fps, s.bpp, s.fmt = i.width, i.height, fps, bpp, fmt
        s.intrinsics = rs_intrinsics(i)
        return s

    depth_profile = depth_sensor.add_video_stream(stream(rs.stream.depth, 0, 2, rs.format.z16, di))
    color_profile = color_sensor.add_video_stream(
        stream(rs.stream.color, 1, color_bpp, getattr(rs.format, color_format), intrinsics))
    depth_sensor.add_read_only_option(rs.option.depth_units, float(depth_scale))
    same_place = rs.extrinsics()
    same_place.rotation = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    same_place.translation = [0.0, 0.0, 0.0]
    depth_profile.register_extrinsics_to(color_profile, same_place)
    recorder = rs.recorder(str(out), device)
    queue = rs.frame_queue(64)
    sensors = [(color_sensor, color_profile)] + ([(depth_sensor, depth_profile)] if with_depth else [])
    for sensor, profile in sensors:
        sensor.open(profile)
        sensor.start(queue)
    keep: deque[np.ndarray] = deque(maxlen=16)  # pixel buffers must outlive their frames' hand-off
    n = 0
    try:
        for k, (color, depth) in enumerate(frames):
            c = np.ascontiguousarray(color, dtype=np.uint8)
            if c.shape != (h, w, 3):
                raise ValueError(f"frame {k}: colour must be ({h}, {w}, 3) uint8 RGB; got {c.shape}")
            d = np.asarray(depth, dtype=float)
            if d.shape != (dh, dw):
                raise ValueError(f"frame {k}: depth must be ({dh}, {dw}) metres; got {d.shape}")
            units = np.where(np.isfinite(d) & (d > 0), np.round(d / depth_scale), 0.0)
            units = np.ascontiguousarray(np.clip(units, 0, 65535).astype(np.uint16))
            if color_format == "bgr8":
                c = np.ascontiguousarray(c[:, :, ::-1])
            elif color_format == "yuyv":
                c = np.ascontiguousarray(c[:, :, :2])
            keep.extend((c, units))
            stamp = k * 1000.0 / rate_hz
            streams = [(depth_sensor, depth_profile, units, 2, dw)] if with_depth else []
            for sensor, profile, pixels, bpp, width in (
                *streams,
                (color_sensor, color_profile, c, color_bpp, w),
            ):
                f = rs.software_video_frame()
                f.pixels, f.bpp, f.stride = pixels, bpp, bpp * width
                f.timestamp, f.domain, f.frame_number = stamp, rs.timestamp_domain.system_time, k
                f.profile = profile.as_video_stream_profile()
                if sensor is depth_sensor:
                    f.depth_units = float(depth_scale)
                sensor.on_video_frame(f)
            n += 1
    finally:
        for sensor, _ in sensors:
            sensor.stop()
            sensor.close()
        del recorder, device  # closing the recorder writes the file
        gc.collect()
    if n == 0:
        raise ValueError("record_session got no frames")
    return out
