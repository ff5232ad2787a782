"""Colour + aligned depth frames, camera intrinsics and the camera's pose in the world frame.

Frame sources (all give :class:`CameraFrame`: RGB ``uint8`` colour and depth in metres, aligned
pixel for pixel, with a capture time):

* :class:`~hri_gym.humans.live.realsense.RealSenseCamera`: a connected Intel RealSense camera,
  or a recorded session file (``.bag`` or ``.db3``, as the RealSense Viewer, ``rs-record`` or
  :func:`~hri_gym.humans.live.realsense.record_session` write them) played back through
  pyrealsense2's pipeline;
* :class:`FolderCamera`: a folder of colour images (or one video file) with a depth array per
  frame, for users without a RealSense (format below);
* :class:`ArrayCamera`: frames already in memory (tests, benchmarks).

:func:`open_camera` picks one from a string (``"realsense"``, ``"realsense:<serial>"``, a session
file, a folder).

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
import re
from abc import ABC, abstractmethod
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
    "default_camera_pose",
    "load_calibration",
    "look_at",
    "open_camera",
    "save_calibration",
    "write_folder",
]

SESSION_SUFFIXES = (".db3", ".bag")
VIDEO_SUFFIXES = (".mp4", ".avi", ".mkv", ".mov", ".webm")
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp")
CALIBRATION_FORMAT = "hri-gym camera calibration v1"
#: A camera further than this from the world origin (m) is taken for a unit mistake.
MAX_CAMERA_DISTANCE = 20.0
#: Frame rates (Hz) a camera folder may declare; outside them it is a unit or typing mistake.
RATE_RANGE_HZ = (1.0, 1000.0)
#: Longest gap (s) between two frames' capture times in a camera folder's times.txt: a larger
#: one is a wrong timestamp (a replay would otherwise hold one frame for that long).
MAX_FRAME_GAP_S = 5.0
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
            lo, hi = RATE_RANGE_HZ
            if not lo <= self.rate_hz <= hi:
                raise ValueError(f"rate_hz must be within {lo:g}-{hi:g} Hz; got {self.rate_hz:g}")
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
                arr = np.load(stack[0], mmap_mode="r")  # frames are read when played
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
        self._times = read_times(times_path, self._n) if times_path.is_file() else None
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


def read_times(path: Path, n: int) -> list[float]:
    """The first ``n`` capture times (s) of a ``times.txt`` (one per line; blank lines skipped).

    Raises:
        CameraError: naming the file and line, for a line that is not a finite number, a time
            not after the one before, a gap over :data:`MAX_FRAME_GAP_S`, or fewer than ``n``
            times.
    """
    times: list[float] = []
    try:
        handle = path.open()
    except OSError as err:
        raise CameraError(f"cannot read {path}: {err}") from None
    with handle:
        for line_no, line in enumerate(handle, start=1):
            text = line.strip()
            if not text:
                continue
            try:
                t = float(text)
            except ValueError:
                raise CameraError(f"{path}, line {line_no}: {text[:40]!r} is not a time in seconds") from None
            if not math.isfinite(t):
                raise CameraError(f"{path}, line {line_no}: the time {text!r} is not finite")
            if times and t <= times[-1]:
                raise CameraError(
                    f"{path}, line {line_no}: time {t:g} s is not after the one before ({times[-1]:g} s); "
                    "capture times must increase"
                )
            if times and t - times[-1] > MAX_FRAME_GAP_S:
                raise CameraError(
                    f"{path}, line {line_no}: {t - times[-1]:g} s after the frame before (at most "
                    f"{MAX_FRAME_GAP_S:g} s); is the time in milliseconds, or mistyped?"
                )
            times.append(t)
            if len(times) == n:
                break
    if len(times) < n:
        raise CameraError(f"{path} holds {len(times)} times but the folder has {n} frames; give one per frame")
    return times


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


def open_camera(spec: str | os.PathLike[str] | None = None, **kwargs: Any) -> FrameSource:
    """A frame source from a string: None, ``"realsense"`` or ``"realsense:<serial>"`` (a
    connected camera), a session file (``.db3``/``.bag``) or a :class:`FolderCamera` folder.

    Raises:
        CameraError: when it does not exist or cannot be opened (the message says why).
    """
    from hri_gym.humans.live.realsense import RealSenseCamera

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


# The RealSense reader lives in its own module; its names stay importable from here.
from hri_gym.humans.live.realsense import RealSenseCamera, import_realsense, record_session  # noqa: E402

__all__ += ["RealSenseCamera", "import_realsense", "record_session"]
