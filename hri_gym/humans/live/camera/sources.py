"""Frame sources: the interface, frames in memory, a folder (or video) with depth, and :func:`open_camera`."""

from __future__ import annotations

import json
import math
import os
from abc import ABC, abstractmethod
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np

from hri_gym.humans.live.camera.intrinsics import (
    IMAGE_SUFFIXES,
    MAX_FRAME_GAP_S,
    RATE_RANGE_HZ,
    SESSION_SUFFIXES,
    VIDEO_SUFFIXES,
    CameraError,
    CameraFrame,
    Intrinsics,
    depth_to_metres,
)
from hri_gym.validation import natural_key, positive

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
        self.rate_hz = positive(rate_hz, "rate_hz")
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


def _by_name(path: Path) -> list[int | str]:
    return natural_key(path.name)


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
            self.rate_hz = positive(meta.get("rate_hz", 30.0), "rate_hz")
            lo, hi = RATE_RANGE_HZ
            if not lo <= self.rate_hz <= hi:
                raise ValueError(f"rate_hz must be within {lo:g}-{hi:g} Hz; got {self.rate_hz:g}")
            self.depth_scale = positive(meta.get("depth_scale", 0.001), "depth_scale")
        except (ValueError, TypeError, AttributeError) as err:
            raise CameraError(f"{meta_path}: {err}") from None
        self.folder = root
        images = sorted(
            (p for p in root.iterdir() if p.name.startswith("color") and p.suffix.lower() in IMAGE_SUFFIXES),
            key=_by_name,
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
                key=_by_name,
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
    from hri_gym.humans.live.camera.realsense import RealSenseCamera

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

