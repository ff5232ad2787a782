"""The 9-point upper-body skeleton: joint order, distance primitives, safety regions, pose values."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from hri_gym.constants import REGIONS as REGIONS  # the safety regions, re-exported here

JOINT_NAMES: tuple[str, ...] = (
    "torso",
    "neck",
    "head",
    "left_shoulder",
    "right_shoulder",
    "left_elbow",
    "right_elbow",
    "left_hand",
    "right_hand",
)
N_JOINTS = len(JOINT_NAMES)

TORSO, NECK, HEAD, L_SHOULDER, R_SHOULDER, L_ELBOW, R_ELBOW, L_HAND, R_HAND = range(N_JOINTS)

# The 7 bounded segments of thesis 5.2.1, as (start joint, end joint).
SEGMENTS: tuple[tuple[int, int], ...] = (
    (NECK, HEAD),
    (NECK, L_SHOULDER),
    (NECK, R_SHOULDER),
    (L_SHOULDER, L_ELBOW),
    (L_ELBOW, L_HAND),
    (R_SHOULDER, R_ELBOW),
    (R_ELBOW, R_HAND),
)
SEGMENT_NAMES: tuple[str, ...] = (
    "neck_head",
    "neck_left_shoulder",
    "neck_right_shoulder",
    "left_upper_arm",
    "left_forearm",
    "right_upper_arm",
    "right_forearm",
)
# The bounded torso triangle (left shoulder, right shoulder, torso).
TORSO_TRIANGLE: tuple[int, int, int] = (L_SHOULDER, R_SHOULDER, TORSO)

# Which points, segments and triangles belong to which region (DESIGN.md, "Conventions").
REGION_POINTS: dict[str, tuple[int, ...]] = {
    "head": (HEAD,),
    "torso": (TORSO, NECK, L_SHOULDER, R_SHOULDER),
    "arms": (L_ELBOW, R_ELBOW, L_HAND, R_HAND),
}
REGION_SEGMENTS: dict[str, tuple[int, ...]] = {
    "head": (0,),
    "torso": (1, 2),
    "arms": (3, 4, 5, 6),
}
REGION_HAS_TRIANGLE: dict[str, bool] = {"head": False, "torso": True, "arms": False}


def check_positions(positions: npt.ArrayLike, name: str = "positions") -> np.ndarray:
    """Return ``positions`` as a float array of shape ``(..., 9, 3)`` or raise ``ValueError``."""
    arr = np.asarray(positions, dtype=float)
    if arr.ndim < 2 or arr.shape[-2:] != (N_JOINTS, 3):
        raise ValueError(
            f"{name} must have shape (..., {N_JOINTS}, 3) in the joint order {JOINT_NAMES}; "
            f"got shape {arr.shape}"
        )
    return arr


def check_mask(mask: npt.ArrayLike | None, shape: tuple[int, ...], name: str = "mask") -> np.ndarray:
    """Return a boolean valid-joint mask of ``shape`` (all valid when ``mask`` is None)."""
    if mask is None:
        return np.ones(shape, dtype=bool)
    arr = np.asarray(mask)
    if arr.shape != shape:
        raise ValueError(f"{name} must have shape {shape}; got {arr.shape}")
    if arr.dtype != bool:
        raise ValueError(f"{name} must be boolean (True = joint valid); got dtype {arr.dtype}")
    return arr.copy()


def masked_readonly(positions: np.ndarray, valid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Copies of ``positions`` ``(..., 9, 3)`` and ``valid`` ``(..., 9)`` in which non-finite
    joints are invalid, invalid joints are NaN, and both arrays are read-only."""
    pos = positions.copy()
    ok = valid & np.isfinite(pos).all(axis=-1)
    pos[~ok] = np.nan
    pos.setflags(write=False)
    ok.setflags(write=False)
    return pos, ok


@dataclass(frozen=True)
class HumanPose:
    """One skeleton sample.

    Attributes:
        positions: ``(9, 3)`` joint positions in the world frame, metres, in ``JOINT_NAMES`` order.
            Entries of invalid joints are NaN.
        valid: ``(9,)`` True where the joint was observed.
        time: seconds since the source was reset.
        camera_covered: True when the sensor reports its view blocked (then no joint is valid).
    """

    positions: np.ndarray
    valid: np.ndarray = field(default_factory=lambda: np.ones(N_JOINTS, dtype=bool))
    time: float = 0.0
    camera_covered: bool = False

    def __post_init__(self) -> None:
        pos = check_positions(self.positions)
        if pos.shape != (N_JOINTS, 3):
            raise ValueError(f"HumanPose.positions must have shape (9, 3); got {pos.shape}")
        pos, valid = masked_readonly(pos, check_mask(self.valid, (N_JOINTS,), "HumanPose.valid"))
        object.__setattr__(self, "positions", pos)
        object.__setattr__(self, "valid", valid)
        object.__setattr__(self, "time", float(self.time))
        object.__setattr__(self, "camera_covered", bool(self.camera_covered))

    @classmethod
    def from_masked(
        cls, positions: np.ndarray, valid: np.ndarray, time: float, camera_covered: bool = False
    ) -> HumanPose:
        """A pose from arrays that :func:`masked_readonly` made (read-only, invalid joints NaN),
        shared without the copies and checks: a source that masks its frames once when it gets
        them hands out a pose per camera frame without redoing them."""
        if (positions.shape != (N_JOINTS, 3) or valid.shape != (N_JOINTS,) or positions.flags.writeable
                or valid.flags.writeable):
            raise ValueError("from_masked takes masked_readonly's (9, 3) and (9,) read-only arrays")
        pose = object.__new__(cls)
        # The frozen dataclass's fields set in its __dict__ at once (four object.__setattr__
        # calls cost twice as much, once per camera frame).
        pose.__dict__.update(positions=positions, valid=valid, time=float(time), camera_covered=bool(camera_covered))
        return pose

    @property
    def complete(self) -> bool:
        """True when every joint is valid and the camera is not covered."""
        return bool(self.valid.all()) and not self.camera_covered


def limb_lengths(positions: npt.ArrayLike) -> np.ndarray:
    """Length (m) of each of the 7 ``SEGMENTS`` plus torso-neck, shape ``(..., 8)``."""
    pos = check_positions(positions)
    pairs = (*SEGMENTS, (TORSO, NECK))
    a = pos[..., [p[0] for p in pairs], :]
    b = pos[..., [p[1] for p in pairs], :]
    return np.linalg.norm(b - a, axis=-1)
