"""Camera intrinsics, a colour + aligned depth frame, and the camera errors and limits."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from hri_gym.validation import positive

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
            object.__setattr__(self, name, positive(getattr(self, name), f"Intrinsics.{name}"))
        for name in ("cx", "cy"):
            v = float(getattr(self, name))
            if not math.isfinite(v):
                raise ValueError(f"Intrinsics.{name} must be finite; got {v!r}")
            object.__setattr__(self, name, v)

    @classmethod
    def from_fov(cls, width: int, height: int, hfov_deg: float) -> Intrinsics:
        """Square pixels, principal point at the centre, horizontal field of view in degrees."""
        f = 0.5 * width / math.tan(math.radians(positive(hfov_deg, "hfov_deg")) / 2)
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

