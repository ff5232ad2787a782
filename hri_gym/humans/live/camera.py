"""Colour + aligned depth frames, camera intrinsics and the camera's pose in the world frame.

Frame sources (all give :class:`CameraFrame`: RGB ``uint8`` colour and depth in metres, aligned
pixel for pixel, with a capture time):

* :class:`RealSenseCamera`: a connected Intel RealSense camera, or a recorded session file
  (``.db3``, as written by the RealSense Viewer or :func:`record_session`; older ``.bag`` files
  too) played back through ``rs.config().enable_device_from_file``;
* :class:`FolderCamera`: a folder of colour images (or one video file) with a depth array per
  frame, for users without a RealSense (format below);
* :class:`ArrayCamera`: frames already in memory (tests, benchmarks).

:func:`open_camera` picks one from a string (``"realsense"``, ``"realsense:<serial>"``, a session
file, a folder). :func:`record_session` writes synthetic frames to a session file through a
``pyrealsense2`` software device, so the RealSense path can be tested without a camera.

Frames. The camera frame is the optical frame of the colour camera (RealSense and OpenCV
convention): x to the image's right, y down, z along the optical axis, metres.
:class:`CameraPose` is the camera's pose in the robot's world frame (``p_world = R p_cam + t``),
read from a calibration file by :func:`load_calibration`:

.. code-block:: json

    {"format": "hri-gym camera calibration v1",
     "T_world_camera": [[r00, r01, r02, tx], [r10, r11, r12, ty], [r20, r21, r22, tz], [0, 0, 0, 1]]}

or ``{"position": [x, y, z], "quaternion_wxyz": [w, x, y, z]}`` instead of the matrix, or
``{"position": [x, y, z], "look_at": [x, y, z]}`` (a level camera looking at a point).

Folder format (:class:`FolderCamera`)::

    <folder>/intrinsics.json    {"width": W, "height": H, "fx": .., "fy": .., "cx": .., "cy": ..,
                                 "rate_hz": 30 (optional), "depth_scale": 0.001 (optional)}
    <folder>/color_000000.png   colour images (png/jpg, RGB), sorted by name ...
    <folder>/color.mp4          ... or one video file (mp4/avi/mkv/mov)
    <folder>/depth_000000.npy   depth per frame: float (metres) or integer (depth units of
                                depth_scale metres, default 1 mm), or a 16-bit PNG
                                depth_000000.png ...
    <folder>/depth.npy          ... or all frames in one (T, H, W) array
    <folder>/times.txt          optional: one capture time (s) per line

Depth 0 (or NaN) means "no depth at this pixel".
"""

from __future__ import annotations

import json
import math
import os
import queue
import re
import threading
import time
import weakref
from abc import ABC, abstractmethod
from collections import deque
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np
import numpy.typing as npt

__all__ = [
    "DEFAULT_CAMERA_HEIGHT",
    "DEFAULT_CAMERA_POSE",
    "ArrayCamera",
    "CalibrationError",
    "CameraError",
    "CameraFrame",
    "CameraPose",
    "FolderCamera",
    "FrameSource",
    "Intrinsics",
    "RealSenseCamera",
    "default_camera_pose",
    "import_realsense",
    "load_calibration",
    "look_at",
    "open_camera",
    "record_session",
    "save_calibration",
    "write_folder",
]

SESSION_SUFFIXES = (".db3", ".bag")
VIDEO_SUFFIXES = (".mp4", ".avi", ".mkv", ".mov", ".webm")
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp")
CALIBRATION_FORMAT = "hri-gym camera calibration v1"
#: A camera further than this from the world origin (m) is taken for a unit mistake.
MAX_CAMERA_DISTANCE = 20.0
LIVE_INSTALL_HINT = (
    "install the live extra: `apt-get install libusb-1.0-0` (Debian/Ubuntu; pyrealsense2 needs it) "
    "and `pip install 'hri-gym[live]'`"
)


class CameraError(RuntimeError):
    """A camera or recorded session cannot be opened or read."""


class CalibrationError(ValueError):
    """A calibration file is missing, unreadable or holds an impossible camera pose."""


# --------------------------------------------------------------------------------------------
# Intrinsics and frames
# --------------------------------------------------------------------------------------------


def _positive(value: Any, name: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number; got {value!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise ValueError(f"{name} must be positive and finite; got {value!r}")
    return v


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics of the colour image (the depth image is aligned to it).

    Attributes:
        width, height: image size in pixels.
        fx, fy: focal lengths in pixels; cx, cy: principal point in pixels.

    Lens distortion is not modelled (the RealSense D4xx colour streams report zero coefficients).
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    def __post_init__(self) -> None:
        for name in ("width", "height"):
            value = getattr(self, name)
            if isinstance(value, bool) or int(value) != value or int(value) < 1:
                raise ValueError(f"Intrinsics.{name} must be a positive integer (pixels); got {value!r}")
            object.__setattr__(self, name, int(value))
        for name in ("fx", "fy"):
            object.__setattr__(self, name, _positive(getattr(self, name), f"Intrinsics.{name}"))
        for name in ("cx", "cy"):
            v = float(getattr(self, name))
            if not math.isfinite(v):
                raise ValueError(f"Intrinsics.{name} must be finite; got {v!r}")
            object.__setattr__(self, name, v)

    @classmethod
    def from_fov(cls, width: int, height: int, hfov_deg: float) -> Intrinsics:
        """Square pixels, principal point at the centre, horizontal field of view in degrees."""
        f = 0.5 * width / math.tan(math.radians(_positive(hfov_deg, "hfov_deg")) / 2)
        return cls(width, height, f, f, (width - 1) / 2, (height - 1) / 2)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Intrinsics:
        missing = [k for k in ("width", "height", "fx", "fy", "cx", "cy") if k not in data]
        if missing:
            raise ValueError(f"intrinsics need the keys width, height, fx, fy, cx, cy; missing {missing}")
        return cls(data["width"], data["height"], data["fx"], data["fy"], data["cx"], data["cy"])

    def to_dict(self) -> dict[str, float | int]:
        return {"width": self.width, "height": self.height, "fx": self.fx, "fy": self.fy,
                "cx": self.cx, "cy": self.cy}

    def deproject(self, pixels: npt.ArrayLike, depth: npt.ArrayLike) -> np.ndarray:
        """Camera-frame points ``(..., 3)`` of pixels ``(..., 2)`` (u right, v down) at ``depth``
        ``(...)`` metres along the optical axis."""
        uv = np.asarray(pixels, dtype=float)
        z = np.asarray(depth, dtype=float)
        x = (uv[..., 0] - self.cx) / self.fx * z
        y = (uv[..., 1] - self.cy) / self.fy * z
        return np.stack((x, y, z), axis=-1)

    def project(self, points: npt.ArrayLike) -> np.ndarray:
        """Pixels ``(..., 2)`` of camera-frame points ``(..., 3)`` (NaN behind the camera)."""
        p = np.asarray(points, dtype=float)
        z = p[..., 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            u = self.fx * p[..., 0] / z + self.cx
            v = self.fy * p[..., 1] / z + self.cy
        out = np.stack((u, v), axis=-1)
        out[~(z > 1e-9)] = np.nan
        return out


@dataclass(frozen=True)
class CameraFrame:
    """One colour + aligned depth frame.

    Attributes:
        color: ``(H, W, 3)`` ``uint8`` RGB image.
        depth: ``(H, W)`` ``float32`` depth in metres along the optical axis; 0 = no depth.
        time: capture time in seconds on the camera's clock.
        index: frame number from the source (0, 1, ...).
    """

    color: np.ndarray
    depth: np.ndarray
    time: float
    index: int = 0

    def __post_init__(self) -> None:
        color, depth = self.color, self.depth
        if color.ndim != 3 or color.shape[2] != 3 or color.dtype != np.uint8:
            raise ValueError(f"CameraFrame.color must be (H, W, 3) uint8 RGB; got {color.shape} {color.dtype}")
        if depth.shape != color.shape[:2]:
            raise ValueError(
                f"CameraFrame.depth must be aligned to the colour image, shape {color.shape[:2]}; "
                f"got {depth.shape}"
            )
        if depth.dtype != np.float32:
            object.__setattr__(self, "depth", depth.astype(np.float32))
        object.__setattr__(self, "time", float(self.time))
        object.__setattr__(self, "index", int(self.index))


def depth_to_metres(depth: np.ndarray, depth_scale: float = 0.001) -> np.ndarray:
    """``float32`` metres from integer depth units (``depth_scale`` m each) or float metres;
    NaN, infinite and negative entries become 0 (no depth)."""
    if np.issubdtype(depth.dtype, np.integer):
        out = depth.astype(np.float32) * np.float32(depth_scale)
    else:
        out = depth.astype(np.float32, copy=True)
    out[~np.isfinite(out) | (out < 0)] = 0.0
    return out


# --------------------------------------------------------------------------------------------
# Sources
# --------------------------------------------------------------------------------------------


class FrameSource(ABC):
    """Where frames come from.

    Attributes:
        intrinsics: of the colour image (and the aligned depth).
        rate_hz: nominal frame rate.
        live: True for a connected camera (frames arrive in real time and are dropped when not
            read); False for recordings (every frame is delivered, as fast as it is read).
    """

    intrinsics: Intrinsics
    rate_hz: float = 30.0
    live: bool = False

    @abstractmethod
    def read(self, timeout_s: float = 1.0) -> CameraFrame | None:
        """The next frame, or None at the end of a recording or when a live camera delivers
        nothing within ``timeout_s``.

        Raises:
            CameraError: when the device or file fails while reading.
        """

    @property
    def ended(self) -> bool:
        """True once a recording has delivered its last frame."""
        return False

    def restart(self) -> None:  # noqa: B027 - a live camera has nothing to do
        """Play a recording again from its first frame (a live camera: nothing to do)."""

    def close(self) -> None:  # noqa: B027 - most sources hold nothing
        """Release the device or file."""

    def __iter__(self) -> Iterator[CameraFrame]:
        while True:
            frame = self.read()
            if frame is None:
                if self.live:
                    continue
                return
            yield frame

    def __enter__(self) -> FrameSource:
        return self

    def __exit__(
        self, kind: type[BaseException] | None, value: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()


class ArrayCamera(FrameSource):
    """Frames from memory.

    Args:
        colors: sequence of ``(H, W, 3)`` uint8 RGB images.
        depths: sequence of ``(H, W)`` depth images, metres (float) or depth units (integer,
            ``depth_scale`` m each); one image is used for every frame when a single one is given.
        intrinsics: of the images.
        rate_hz: frame rate; frame ``k`` is captured at ``times[k]`` or ``k / rate_hz``.
        loop: start again after the last frame (for benchmarks).
    """

    def __init__(
        self,
        colors: Sequence[np.ndarray],
        depths: Sequence[np.ndarray] | np.ndarray,
        intrinsics: Intrinsics,
        rate_hz: float = 30.0,
        times: Sequence[float] | None = None,
        depth_scale: float = 0.001,
        loop: bool = False,
    ) -> None:
        if len(colors) == 0:
            raise ValueError("ArrayCamera needs at least one colour image")
        if isinstance(depths, np.ndarray) and depths.ndim == 2:
            depths = [depths]
        if len(depths) not in (1, len(colors)):
            raise ValueError(f"ArrayCamera got {len(colors)} colour images and {len(depths)} depth images")
        self.rate_hz = _positive(rate_hz, "rate_hz")
        if times is not None and len(times) != len(colors):
            raise ValueError(f"ArrayCamera got {len(colors)} colour images and {len(times)} times")
        self._colors = [np.ascontiguousarray(c) for c in colors]
        self._depths = [depth_to_metres(np.asarray(d), depth_scale) for d in depths]
        for k, c in enumerate(self._colors):
            d = self._depths[k if len(self._depths) > 1 else 0]
            CameraFrame(c, d, 0.0)  # shape checks
            if c.shape[:2] != (intrinsics.height, intrinsics.width):
                raise ValueError(
                    f"image {k} is {c.shape[1]}x{c.shape[0]} but the intrinsics say "
                    f"{intrinsics.width}x{intrinsics.height}"
                )
        self._times = None if times is None else [float(t) for t in times]
        self.intrinsics = intrinsics
        self.loop = bool(loop)
        self._k = 0

    @property
    def n_frames(self) -> int:
        return len(self._colors)

    @property
    def ended(self) -> bool:
        return not self.loop and self._k >= len(self._colors)

    def restart(self) -> None:
        self._k = 0

    def read(self, timeout_s: float = 1.0) -> CameraFrame | None:
        n = len(self._colors)
        k = self._k
        if k >= n and not self.loop:
            return None
        self._k += 1
        i = k % n
        depth = self._depths[i if len(self._depths) > 1 else 0]
        if self._times is not None:
            t = self._times[i] + (k // n) * (self._times[-1] + 1 / self.rate_hz)
        else:
            t = k / self.rate_hz
        return CameraFrame(self._colors[i], depth, t, k)


def _natural_key(path: Path) -> list[Any]:
    return [int(p) if p.isdigit() else p for p in re.split(r"(\d+)", path.name)]


class FolderCamera(FrameSource):
    """Colour images or a video with a depth array per frame (see the module docstring).

    Raises:
        CameraError: at start-up when the folder, its ``intrinsics.json``, its colour frames or
            its depth frames are missing or do not match (counts, sizes).
    """

    def __init__(self, folder: str | os.PathLike[str]) -> None:
        root = Path(folder)
        if not root.is_dir():
            raise CameraError(f"camera folder {root} does not exist (or is not a folder)")
        meta_path = root / "intrinsics.json"
        if not meta_path.is_file():
            raise CameraError(
                f"{root} has no intrinsics.json; write one with the keys width, height, fx, fy, cx, cy "
                "(pixels), and optionally rate_hz and depth_scale"
            )
        try:
            meta = json.loads(meta_path.read_text())
            self.intrinsics = Intrinsics.from_dict(meta)
            self.rate_hz = _positive(meta.get("rate_hz", 30.0), "rate_hz")
            self.depth_scale = _positive(meta.get("depth_scale", 0.001), "depth_scale")
        except (ValueError, TypeError, AttributeError) as err:
            raise CameraError(f"{meta_path}: {err}") from None
        self.folder = root
        images = sorted(
            (p for p in root.iterdir() if p.name.startswith("color") and p.suffix.lower() in IMAGE_SUFFIXES),
            key=_natural_key,
        )
        videos = sorted(p for p in root.iterdir() if p.name.startswith("color") and p.suffix.lower() in VIDEO_SUFFIXES)
        if images:
            self._images: list[Path] | None = images
            self._video: Path | None = None
            n_color: int | None = len(images)
        elif videos:
            self._images, self._video = None, videos[0]
            n_color = None
        else:
            raise CameraError(f"{root} has no colour frames (color_000000.png ... or color.mp4)")
        stack = [p for p in (root / "depth.npy", root / "depth.npz") if p.is_file()]
        self._depth_stack: np.ndarray | None = None
        self._depth_files: list[Path] = []
        if stack:
            try:
                arr = np.load(stack[0])
                if isinstance(arr, np.lib.npyio.NpzFile):
                    arr = arr[arr.files[0]]
            except (OSError, ValueError) as err:
                raise CameraError(f"cannot read {stack[0]}: {err}") from None
            if arr.ndim != 3:
                raise CameraError(f"{stack[0]} must hold a (T, H, W) depth array; got shape {arr.shape}")
            self._depth_stack = arr
            n_depth = arr.shape[0]
        else:
            self._depth_files = sorted(
                (p for p in root.iterdir() if p.name.startswith("depth") and p.suffix.lower() in (".npy", ".png")),
                key=_natural_key,
            )
            n_depth = len(self._depth_files)
        if n_depth == 0:
            raise CameraError(f"{root} has no depth frames (depth_000000.npy ... or depth.npy)")
        if n_color is not None and n_color != n_depth:
            raise CameraError(f"{root} has {n_color} colour frames but {n_depth} depth frames")
        self._n = n_depth if n_color is None else min(n_color, n_depth)
        times_path = root / "times.txt"
        self._times: list[float] | None = None
        if times_path.is_file():
            try:
                self._times = [float(x) for x in times_path.read_text().split()]
            except ValueError as err:
                raise CameraError(f"{times_path}: {err}") from None
            if len(self._times) < self._n or any(b <= a for a, b in zip(self._times, self._times[1:], strict=False)):
                raise CameraError(f"{times_path} must hold {self._n} increasing times (s)")
        self._reader: Any = None
        self._k = 0
        self.restart()

    @property
    def n_frames(self) -> int:
        return self._n

    @property
    def ended(self) -> bool:
        return self._k >= self._n

    def restart(self) -> None:
        self.close()
        self._k = 0
        if self._video is not None:
            import imageio.v2 as imageio

            try:
                self._reader = iter(imageio.get_reader(str(self._video)))  # type: ignore[type-var]
            except Exception as err:
                raise CameraError(f"cannot open the video {self._video}: {err}") from None

    def close(self) -> None:
        self._reader = None

    def _depth(self, k: int) -> np.ndarray:
        if self._depth_stack is not None:
            raw = np.asarray(self._depth_stack[k])
        else:
            path = self._depth_files[k]
            if path.suffix.lower() == ".npy":
                raw = np.load(path)
            else:
                import imageio.v3 as iio

                raw = np.asarray(iio.imread(path))
        return depth_to_metres(raw, self.depth_scale)

    def read(self, timeout_s: float = 1.0) -> CameraFrame | None:
        k = self._k
        if k >= self._n:
            return None
        try:
            if self._images is not None:
                import imageio.v3 as iio

                color = np.asarray(iio.imread(self._images[k]))
            else:
                try:
                    color = np.asarray(next(self._reader))
                except StopIteration:
                    self._k = self._n
                    return None
            if color.ndim == 2:
                color = np.repeat(color[:, :, None], 3, axis=2)
            color = np.ascontiguousarray(color[:, :, :3]).astype(np.uint8, copy=False)
            depth = self._depth(k)
        except (OSError, ValueError) as err:
            raise CameraError(f"{self.folder}: frame {k} cannot be read: {err}") from None
        self._k += 1
        size = (self.intrinsics.height, self.intrinsics.width)
        if color.shape[:2] != size or depth.shape != size:
            raise CameraError(
                f"{self.folder}: frame {k} is colour {color.shape[:2]}, depth {depth.shape}; "
                f"intrinsics.json says {size} (height, width)"
            )
        t = self._times[k] if self._times is not None else k / self.rate_hz
        return CameraFrame(color, depth, t, k)


def write_folder(
    folder: str | os.PathLike[str],
    frames: Iterable[tuple[np.ndarray, np.ndarray]],
    intrinsics: Intrinsics,
    rate_hz: float = 30.0,
) -> Path:
    """Write ``(color, depth_metres)`` pairs as a :class:`FolderCamera` folder (PNG + NPY)."""
    import imageio.v3 as iio

    root = Path(folder)
    root.mkdir(parents=True, exist_ok=True)
    (root / "intrinsics.json").write_text(json.dumps({**intrinsics.to_dict(), "rate_hz": rate_hz}))
    for k, (color, depth) in enumerate(frames):
        iio.imwrite(root / f"color_{k:06d}.png", np.asarray(color, dtype=np.uint8))
        np.save(root / f"depth_{k:06d}.npy", np.asarray(depth, dtype=np.float32))
    return root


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


_RS_COLOR_CONVERT = {"rgb8": None, "bgr8": (2, 1, 0), "rgba8": (0, 1, 2), "bgra8": (2, 1, 0)}


class RealSenseCamera(FrameSource):
    """A connected RealSense camera, or a session file played back; colour and depth aligned to
    the colour image by ``rs.align``.

    Args:
        session_file: a ``.db3`` (or ``.bag``) recording; None opens a connected camera.
        serial: the camera's serial number when several are connected (None: the first).
        width, height, fps: stream settings of a connected camera (colour and depth alike).
        real_time: playback paced at the recording's rate, dropping frames that are not read in
            time (None: False for files, so every recorded frame is processed).
        timeout_s: how long :meth:`start` waits for the first frame.

    Attributes:
        aligned: the recorded depth is already in the colour image's pixels (same intrinsics,
            no offset), so ``rs.align`` is skipped; otherwise every frame is aligned.
        depth_scale: metres per depth unit.

    Raises:
        CameraError: at start-up: pyrealsense2 missing, no camera connected (or none with that
            serial), a session file that does not exist, is corrupt or lacks a colour or depth
            stream.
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
        self._sensors: list[Any] = []
        self._halves: dict[Any, Any] = {}
        self._pair: tuple[Any, Any] = (None, None)
        self._stopping: threading.Event | None = None
        self._queue: queue.Queue[Any] = queue.Queue()
        self.aligned = False
        self.depth_scale = 0.001
        self._ended = False
        self._first: CameraFrame | None = None
        self.start()

    # -- start and stop ---------------------------------------------------------------------

    def _describe(self) -> str:
        return f"session file {self.session_file}" if self.session_file else "RealSense camera"

    def start(self) -> None:
        rs = self._rs
        try:
            if self.session_file is None:
                color_profile, depth_profile, depth_scale = self._start_device()
            else:
                color_profile, depth_profile, depth_scale = self._start_playback()
        except RuntimeError as err:
            self.close()
            if isinstance(err, CameraError):
                raise
            raise CameraError(f"cannot start the {self._describe()}: {err}") from None
        try:
            self._format = str(color_profile.format()).split(".")[-1]
            if self._format not in _RS_COLOR_CONVERT:
                raise CameraError(f"the {self._describe()} has colour format {self._format}; need rgb8 or bgr8")
            intr = color_profile.get_intrinsics()
            self.intrinsics = Intrinsics(intr.width, intr.height, intr.fx, intr.fy, intr.ppx, intr.ppy)
            self.rate_hz = float(color_profile.fps()) or self.rate_hz
            self.depth_scale = float(depth_scale)
            self.aligned = _same_view(depth_profile, color_profile)
        except Exception:
            self.close()
            raise
        # Depth already in the colour camera's view (same intrinsics, no offset): rs.align
        # would only resample it (it drops rows and shifts edges by a pixel), so it is skipped.
        self._align = None if self.aligned else rs.align(rs.stream.color)
        self._ended = False
        # The first frame proves the stream works (a truncated file fails here, at start-up).
        first = self._read(self.timeout_s)
        if first is None:
            self.close()
            raise CameraError(f"the {self._describe()} delivered no frame within {self.timeout_s} s")
        self._first = first

    def _start_device(self) -> tuple[Any, Any, float]:
        rs = self._rs
        devices = list(rs.context().query_devices())
        if not devices:
            raise CameraError(
                "no RealSense camera found (pyrealsense2 lists 0 devices): connect one by USB 3, "
                "or pass a recorded session file (.db3/.bag) or a folder of frames instead"
            )
        serials = [d.get_info(rs.camera_info.serial_number) for d in devices]
        cfg = rs.config()
        if self.serial is not None:
            if self.serial not in serials:
                raise CameraError(f"no RealSense camera with serial {self.serial}; connected: {serials}")
            cfg.enable_device(self.serial)
        cfg.enable_stream(rs.stream.color, self.width, self.height, rs.format.rgb8, self.fps)
        cfg.enable_stream(rs.stream.depth, self.width, self.height, rs.format.z16, self.fps)
        pipe = rs.pipeline()
        profile = pipe.start(cfg)
        self._pipe = pipe
        color = profile.get_stream(rs.stream.color).as_video_stream_profile()
        depth = profile.get_stream(rs.stream.depth).as_video_stream_profile()
        return color, depth, profile.get_device().first_depth_sensor().get_depth_scale()

    def _start_playback(self) -> tuple[Any, Any, float]:
        """A session file through the playback device's sensors (not rs.pipeline: it starts the
        playback in real time before that can be switched off, which drops or mismatches the
        first frames). Frames go through a small blocking queue, so a non-real-time playback
        waits for the reader and never drops a frame."""
        rs = self._rs
        device = rs.context().load_device(str(self.session_file))
        playback = device.as_playback()
        playback.set_real_time(self.real_time)
        self._playback = playback
        kinds = {rs.stream.color: None, rs.stream.depth: None}
        opened = []
        for sensor in device.query_sensors():
            wanted = [p for p in sensor.get_stream_profiles() if p.stream_type() in kinds]
            for p in wanted:
                kinds[p.stream_type()] = p.as_video_stream_profile()
            if wanted:
                opened.append((sensor, wanted))
        if kinds[rs.stream.color] is None or kinds[rs.stream.depth] is None:
            raise CameraError(f"the {self._describe()} needs both a colour and a depth stream")
        depth_scale = 0.001
        for sensor, _ in opened:
            if sensor.is_depth_sensor():
                depth_scale = sensor.as_depth_sensor().get_depth_scale()
        self._halves = {}
        self._queue = queue.Queue(maxsize=4)
        self._stopping = threading.Event()
        stopping, frames = self._stopping, self._queue
        # An unclosed camera must not leave the playback thread waiting at interpreter exit.
        weakref.finalize(self, stopping.set)

        def on_frame(frame: Any) -> None:  # the playback thread: wait while the reader is behind
            frame.keep()
            while not stopping.is_set():
                try:
                    frames.put(frame, timeout=0.1)
                    return
                except queue.Full:
                    continue

        self._sensors = []
        playback.pause()  # until every sensor listens, or the first frames of the others are lost
        for sensor, wanted in opened:
            sensor.open(wanted)
            sensor.start(on_frame)
            self._sensors.append(sensor)
        playback.resume()
        # Joins a colour and a depth frame into one frameset for rs.align.
        self._joined = rs.frame_queue(2, keep_frames=True)
        self._joiner = rs.processing_block(self._join)
        self._joiner.start(self._joined)
        return kinds[rs.stream.color], kinds[rs.stream.depth], depth_scale

    def _join(self, frame: Any, source: Any) -> None:
        source.frame_ready(source.allocate_composite_frame(list(self._pair)))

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
        if self._stopping is not None:
            self._stopping.set()
        for sensor in self._sensors:
            for step in (sensor.stop, sensor.close):
                try:
                    step()
                except RuntimeError:
                    pass
        self._sensors = []
        self._playback = None
        self._halves = {}

    @property
    def ended(self) -> bool:
        return self._ended

    # -- frames -----------------------------------------------------------------------------

    def _wait(self, timeout_s: float) -> tuple[Any, Any] | None:
        """The next ``(colour, depth)`` frames, aligned; None on a timeout or at the file's end."""
        if self._pipe is not None:
            ok, frames = self._pipe.try_wait_for_frames(max(int(timeout_s * 1000), 1))
            if not ok:
                return None
            if self._align is not None:
                frames = self._align.process(frames)
            return frames.get_color_frame(), frames.get_depth_frame()
        if self._playback is None:
            return None
        rs = self._rs
        deadline = time.monotonic() + timeout_s
        while True:
            try:
                frame = self._queue.get(timeout=0.05)
            except queue.Empty:
                if self._playback.current_status() == rs.playback_status.stopped and self._queue.empty():
                    self._ended = True
                    return None
                if time.monotonic() >= deadline:
                    return None
                continue
            kind = frame.get_profile().stream_type()
            if kind not in (rs.stream.color, rs.stream.depth):
                continue
            self._halves[kind] = frame  # a half without its partner is replaced by the next one
            if len(self._halves) < 2:
                continue
            color, depth = self._halves[rs.stream.color], self._halves[rs.stream.depth]
            if abs(color.get_timestamp() - depth.get_timestamp()) >= 500.0 / self.rate_hz:
                older = rs.stream.color if color.get_timestamp() < depth.get_timestamp() else rs.stream.depth
                del self._halves[older]
                continue
            self._halves = {}
            if self._align is None:
                return color, depth
            self._pair = (depth, color)
            self._joiner.invoke(depth)
            frames = self._align.process(self._joined.wait_for_frame(1000).as_frameset())
            return frames.get_color_frame(), frames.get_depth_frame()

    def _read(self, timeout_s: float) -> CameraFrame | None:
        if self._pipe is None and self._playback is None:
            return None
        try:
            pair = self._wait(timeout_s)
            if pair is None:
                return None
            color_frame, depth_frame = pair
            if not color_frame or not depth_frame:
                return None
            color = np.asanyarray(color_frame.get_data())
            raw = np.asanyarray(depth_frame.get_data())
            stamp = color_frame.get_timestamp() / 1000.0
            index = color_frame.get_frame_number()
        except RuntimeError as err:
            raise CameraError(f"the {self._describe()} failed while streaming: {err}") from None
        order = _RS_COLOR_CONVERT[self._format]
        color = np.ascontiguousarray(color[:, :, list(order)] if order else color).astype(np.uint8, copy=False)
        depth = raw.astype(np.float32) * np.float32(self.depth_scale)
        return CameraFrame(color.copy(), depth, stamp, index)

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
) -> Path:
    """Record ``(color RGB uint8 (H, W, 3), depth metres (H, W))`` pairs to a RealSense session
    file through a ``pyrealsense2`` software device; :class:`RealSenseCamera` plays it back.

    Depth is stored as 16-bit units of ``depth_scale`` m (1 mm: up to 65.5 m); NaN, negative or
    zero depth is stored as 0 (no depth). With ``depth_intrinsics`` the depth images are in a
    depth camera's own view (same centre and axes as the colour camera), as a real camera
    records them, and playback aligns them to the colour image. Returns the path (``.db3``, the
    recorder's format).
    """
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
    color_profile = color_sensor.add_video_stream(stream(rs.stream.color, 1, 3, rs.format.rgb8, intrinsics))
    depth_sensor.add_read_only_option(rs.option.depth_units, float(depth_scale))
    same_place = rs.extrinsics()
    same_place.rotation = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    same_place.translation = [0.0, 0.0, 0.0]
    depth_profile.register_extrinsics_to(color_profile, same_place)
    recorder = rs.recorder(str(out), device)
    queue = rs.frame_queue(64)
    depth_sensor.open(depth_profile)
    color_sensor.open(color_profile)
    depth_sensor.start(queue)
    color_sensor.start(queue)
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
            keep.extend((c, units))
            stamp = k * 1000.0 / rate_hz
            for sensor, profile, pixels, bpp, width in (
                (depth_sensor, depth_profile, units, 2, dw),
                (color_sensor, color_profile, c, 3, w),
            ):
                f = rs.software_video_frame()
                f.pixels, f.bpp, f.stride = pixels, bpp, bpp * width
                f.timestamp, f.domain, f.frame_number = stamp, rs.timestamp_domain.system_time, k
                f.profile = profile.as_video_stream_profile()
                if bpp == 2:
                    f.depth_units = float(depth_scale)
                sensor.on_video_frame(f)
            n += 1
    finally:
        for sensor in (depth_sensor, color_sensor):
            sensor.stop()
            sensor.close()
        del recorder, device  # closing the recorder writes the file
        import gc

        gc.collect()
    if n == 0:
        raise ValueError("record_session got no frames")
    return out


def open_camera(spec: str | os.PathLike[str] | None = None, **kwargs: Any) -> FrameSource:
    """A frame source from a string: None, ``"realsense"`` or ``"realsense:<serial>"`` (a
    connected camera), a session file (``.db3``/``.bag``) or a :class:`FolderCamera` folder.

    Raises:
        CameraError: when it does not exist or cannot be opened (the message says why).
    """
    if spec is None or str(spec) in ("", "realsense", "device"):
        return RealSenseCamera(**kwargs)
    text = str(spec)
    if text.startswith("realsense:"):
        return RealSenseCamera(serial=text.split(":", 1)[1], **kwargs)
    path = Path(text).expanduser()
    if path.suffix.lower() in SESSION_SUFFIXES:
        return RealSenseCamera(path, **kwargs)
    if path.is_dir():
        return FolderCamera(path)
    raise CameraError(
        f"camera {text!r} is neither 'realsense[:<serial>]', an existing session file "
        f"({', '.join(SESSION_SUFFIXES)}) nor a folder of frames"
    )


# --------------------------------------------------------------------------------------------
# The camera's pose in the world frame
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class CameraPose:
    """The camera's pose in the world frame: ``p_world = rotation @ p_camera + translation``.

    Attributes:
        rotation: ``(3, 3)`` proper rotation (world_R_camera; its columns are the camera's x
            right, y down and z optical axes in world coordinates).
        translation: ``(3,)`` camera centre in the world frame, metres.

    Raises:
        CalibrationError: for a matrix that is not a rotation (within 1e-3), a reflection, a
            non-finite entry, or a camera more than :data:`MAX_CAMERA_DISTANCE` from the origin.
    """

    rotation: np.ndarray
    translation: np.ndarray

    def __post_init__(self) -> None:
        r = np.array(self.rotation, dtype=float)
        t = np.array(self.translation, dtype=float).reshape(-1)
        if r.shape != (3, 3) or t.shape != (3,):
            raise CalibrationError(f"camera rotation must be 3x3 and translation 3; got {r.shape}, {t.shape}")
        if not (np.isfinite(r).all() and np.isfinite(t).all()):
            raise CalibrationError("the camera pose has NaN or infinite entries")
        err = float(np.abs(r.T @ r - np.eye(3)).max())
        if err > 1e-3:
            raise CalibrationError(
                f"the camera rotation is not a rotation matrix (R^T R differs from I by up to {err:.3g}); "
                "check the calibration's units and that the matrix is not scaled or sheared"
            )
        if np.linalg.det(r) < 0:
            raise CalibrationError(
                "the camera rotation is a reflection (determinant -1): an axis is flipped or the frame "
                "is left-handed; the camera frame is x right, y down, z forward"
            )
        distance = float(np.linalg.norm(t))
        if distance > MAX_CAMERA_DISTANCE:
            raise CalibrationError(
                f"the camera is {distance:.1f} m from the world origin (more than {MAX_CAMERA_DISTANCE} m); "
                "is the translation in millimetres? the world frame is in metres"
            )
        u, _, vt = np.linalg.svd(r)  # the nearest exact rotation
        r = u @ vt
        r.setflags(write=False)
        t.setflags(write=False)
        object.__setattr__(self, "rotation", r)
        object.__setattr__(self, "translation", t)

    @classmethod
    def from_matrix(cls, matrix: npt.ArrayLike) -> CameraPose:
        """From a ``4 x 4`` homogeneous transform T_world_camera."""
        try:
            m = np.asarray(matrix, dtype=float)
        except (TypeError, ValueError):
            raise CalibrationError("T_world_camera must be a 4x4 matrix of numbers") from None
        if m.shape != (4, 4):
            raise CalibrationError(f"T_world_camera must be a 4x4 matrix; got shape {m.shape}")
        if not np.isfinite(m).all():
            raise CalibrationError("T_world_camera has NaN or infinite entries")
        if not np.allclose(m[3], (0.0, 0.0, 0.0, 1.0), atol=1e-6):
            hint = " (it looks transposed: the translation is in the last row)" if np.allclose(m[:3, 3], 0) else ""
            raise CalibrationError(f"T_world_camera's last row must be [0, 0, 0, 1]; got {m[3].tolist()}{hint}")
        return cls(m[:3, :3], m[:3, 3])

    @classmethod
    def from_quaternion(cls, position: npt.ArrayLike, quaternion_wxyz: npt.ArrayLike) -> CameraPose:
        q = np.asarray(quaternion_wxyz, dtype=float).reshape(-1)
        if q.shape != (4,) or not np.isfinite(q).all():
            raise CalibrationError(f"quaternion_wxyz must be 4 finite numbers; got {q.tolist()}")
        norm = float(np.linalg.norm(q))
        if abs(norm - 1.0) > 1e-3:
            raise CalibrationError(f"quaternion_wxyz must have unit norm; got norm {norm:.6g}")
        w, x, y, z = q / norm
        r = np.array(
            [
                [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
            ]
        )
        return cls(r, np.asarray(position, dtype=float))

    @property
    def matrix(self) -> np.ndarray:
        """The ``4 x 4`` transform T_world_camera."""
        m = np.eye(4)
        m[:3, :3] = self.rotation
        m[:3, 3] = self.translation
        return m

    def to_world(self, points: npt.ArrayLike) -> np.ndarray:
        """World-frame points of camera-frame points ``(..., 3)``."""
        return np.asarray(points, dtype=float) @ self.rotation.T + self.translation

    def to_camera(self, points: npt.ArrayLike) -> np.ndarray:
        """Camera-frame points of world-frame points ``(..., 3)``."""
        return (np.asarray(points, dtype=float) - self.translation) @ self.rotation


def look_at(
    position: npt.ArrayLike, target: npt.ArrayLike, up: npt.ArrayLike = (0.0, 0.0, 1.0)
) -> CameraPose:
    """A camera at ``position`` whose optical axis points at ``target``, image "up" towards
    ``up`` (world frame, metres)."""
    p = np.asarray(position, dtype=float)
    z = np.asarray(target, dtype=float) - p
    if not (np.isfinite(z).all() and np.linalg.norm(z) > 1e-9):
        raise CalibrationError("look_at needs a finite target different from the position")
    z /= np.linalg.norm(z)
    x = np.cross(z, np.asarray(up, dtype=float))  # image right
    if np.linalg.norm(x) < 1e-9:
        raise CalibrationError("look_at: the optical axis is parallel to 'up'; give another up vector")
    x /= np.linalg.norm(x)
    y = np.cross(z, x)  # image down
    return CameraPose(np.stack((x, y, z), axis=1), p)


#: Height (m) of the default camera above the floor: a person's chest.
DEFAULT_CAMERA_HEIGHT = 1.3


def default_camera_pose(floor_z: float = 0.0) -> CameraPose:
    """Without a calibration file: a level camera at the robot base's xy,
    :data:`DEFAULT_CAMERA_HEIGHT` above the floor at height ``floor_z``, looking along +x, so a
    person in front of it stands where the environments put people by default."""
    z = float(floor_z) + DEFAULT_CAMERA_HEIGHT
    return look_at((0.0, 0.0, z), (1.0, 0.0, z))


#: :func:`default_camera_pose` for a robot standing on the floor (``floor_z = 0``).
DEFAULT_CAMERA_POSE = default_camera_pose(0.0)


def load_calibration(path: str | os.PathLike[str]) -> CameraPose:
    """Read a calibration file (format in the module docstring).

    Raises:
        CalibrationError: when the file is missing, not JSON, lacks the pose, or the pose is
            impossible (see :class:`CameraPose`); the message names the file.
    """
    p = Path(path)
    if not p.is_file():
        raise CalibrationError(f"calibration file {p} does not exist")
    try:
        data = json.loads(p.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise CalibrationError(f"calibration file {p} is not readable JSON: {err}") from None
    if not isinstance(data, dict):
        raise CalibrationError(f"calibration file {p} must hold a JSON object")
    try:
        if "T_world_camera" in data:
            return CameraPose.from_matrix(data["T_world_camera"])
        if "position" in data and "quaternion_wxyz" in data:
            return CameraPose.from_quaternion(data["position"], data["quaternion_wxyz"])
        if "position" in data and "look_at" in data:
            return look_at(data["position"], data["look_at"])
    except CalibrationError as err:
        raise CalibrationError(f"calibration file {p}: {err}") from None
    except (TypeError, ValueError) as err:
        raise CalibrationError(f"calibration file {p}: {err}") from None
    raise CalibrationError(
        f"calibration file {p} needs 'T_world_camera' (4x4), or 'position' with 'quaternion_wxyz' "
        "or 'look_at'"
    )


def save_calibration(path: str | os.PathLike[str], pose: CameraPose) -> Path:
    """Write ``pose`` as a calibration file :func:`load_calibration` reads."""
    p = Path(path)
    p.write_text(json.dumps({"format": CALIBRATION_FORMAT, "T_world_camera": pose.matrix.tolist()}, indent=1))
    return p
