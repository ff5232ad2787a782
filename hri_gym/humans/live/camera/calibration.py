"""The camera's pose in the world frame and its calibration file."""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from hri_gym.humans.live.camera.intrinsics import (
    CALIBRATION_FORMAT,
    MAX_CAMERA_DISTANCE,
    CalibrationError,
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


