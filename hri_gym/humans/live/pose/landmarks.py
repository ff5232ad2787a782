"""MediaPipe's 33 landmarks, their mapping to the 9 points (thesis Table 3.1), and the frame-rejection reasons."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from hri_gym.humans.skeleton import (
    HEAD,
    L_ELBOW,
    L_HAND,
    L_SHOULDER,
    N_JOINTS,
    NECK,
    R_ELBOW,
    R_HAND,
    R_SHOULDER,
    TORSO,
)

#: MediaPipe's 33 pose landmarks, in its order.
LANDMARK_NAMES: tuple[str, ...] = (
    "nose", "left_eye_inner", "left_eye", "left_eye_outer", "right_eye_inner", "right_eye",
    "right_eye_outer", "left_ear", "right_ear", "mouth_left", "mouth_right", "left_shoulder",
    "right_shoulder", "left_elbow", "right_elbow", "left_wrist", "right_wrist", "left_pinky",
    "right_pinky", "left_index", "right_index", "left_thumb", "right_thumb", "left_hip",
    "right_hip", "left_knee", "right_knee", "left_ankle", "right_ankle", "left_heel",
    "right_heel", "left_foot_index", "right_foot_index",
)
N_LANDMARKS = len(LANDMARK_NAMES)
_LM = {name: i for i, name in enumerate(LANDMARK_NAMES)}

#: Thesis Table 3.1: each of the 9 points is the mean of these MediaPipe landmarks.
MAPPING: tuple[tuple[int, ...], ...] = (
    (_LM["left_shoulder"], _LM["right_shoulder"], _LM["left_hip"], _LM["right_hip"]),  # torso
    (_LM["left_shoulder"], _LM["right_shoulder"]),  # neck
    (_LM["nose"],),  # head
    (_LM["left_shoulder"],),
    (_LM["right_shoulder"],),
    (_LM["left_elbow"],),
    (_LM["right_elbow"],),
    (_LM["left_index"], _LM["left_pinky"]),  # left hand
    (_LM["right_index"], _LM["right_pinky"]),  # right hand
)
_MAP_MATRIX = np.zeros((N_JOINTS, N_LANDMARKS))
for _j, _members in enumerate(MAPPING):
    _MAP_MATRIX[_j, list(_members)] = 1.0 / len(_members)
_MEMBERS = np.zeros((N_JOINTS, N_LANDMARKS), dtype=bool)
for _j, _members in enumerate(MAPPING):
    _MEMBERS[_j, list(_members)] = True

#: Where the skeleton is anchored in depth, in order of preference (thesis 3.4).
ANCHORS: tuple[int, ...] = (L_SHOULDER, R_SHOULDER, HEAD)
#: Which measured length gives the scale, in order of preference (thesis 3.4, eq. 3.1).
SCALE_PAIRS: tuple[tuple[int, int], ...] = (
    (L_SHOULDER, R_SHOULDER),
    (L_SHOULDER, L_ELBOW),
    (R_SHOULDER, R_ELBOW),
    (L_ELBOW, L_HAND),
    (R_ELBOW, R_HAND),
)

#: In per-joint mode, a measured joint agrees with an anchor and scale when it lies within this
#: (m) of the skeleton they give (MediaPipe's shape is good to a few cm on the trunk).
CONSENSUS_TOLERANCE = 0.12
#: Joint order with left and right exchanged.
_MIRROR = np.array([TORSO, NECK, HEAD, R_SHOULDER, L_SHOULDER, R_ELBOW, L_ELBOW, R_HAND, L_HAND])

_ANCHOR_TEXT = {L_SHOULDER: "left shoulder", R_SHOULDER: "right shoulder", HEAD: "nose"}
_PAIR_TEXT = dict(zip(SCALE_PAIRS, ("shoulders", "left upper arm", "right upper arm", "left forearm",
                                    "right forearm"), strict=True))

# Frame outcomes (SkeletonFrame.reason; "" = accepted). Counted by SkeletonBuilder.counts.
OK = "ok"
NO_PERSON = "no_person"
COVERED = "camera_covered"
NO_ANCHOR_DEPTH = "no_anchor_depth"
NO_SCALE = "no_scale"
SHORT_LIMB = "short_limb"
SCALE_OUT_OF_RANGE = "scale_out_of_range"
JUMP = "jump"
REASONS: tuple[str, ...] = (OK, NO_PERSON, COVERED, NO_ANCHOR_DEPTH, NO_SCALE, SHORT_LIMB,
                            SCALE_OUT_OF_RANGE, JUMP)
#: How joints other than the anchor get their depth (PoseConfig.depth_mode).
DEPTH_MODES: tuple[str, ...] = ("per_joint", "anchor")


def map_landmarks(points: npt.ArrayLike) -> np.ndarray:
    """The 9 points ``(..., 9, D)`` of 33 landmarks ``(..., 33, D)`` (thesis Table 3.1)."""
    arr = np.asarray(points, dtype=float)
    if arr.ndim < 2 or arr.shape[-2] != N_LANDMARKS:
        raise ValueError(f"landmarks must have shape (..., {N_LANDMARKS}, D); got {arr.shape}")
    return np.einsum("jl,...ld->...jd", _MAP_MATRIX, arr)


@dataclass(frozen=True)
class Landmarks:
    """One person's pose landmarks from a detector.

    Attributes:
        pixels: ``(33, 2)`` image positions ``(u, v)`` in pixels (u right, v down); may lie
            outside the image, where the detector guesses.
        world: ``(33, 3)`` MediaPipe's metric 3D landmarks, origin between the hips, axes as the
            camera's (x right, y down, z away from the camera).
        visibility: ``(33,)`` the detector's likelihood, 0-1, that each landmark is visible.
        n_people: how many people the detector found (the legacy API finds at most one).
    """

    pixels: np.ndarray
    world: np.ndarray
    visibility: np.ndarray
    n_people: int = 1

    def __post_init__(self) -> None:
        px = np.asarray(self.pixels, dtype=float)
        w = np.asarray(self.world, dtype=float)
        vis = np.asarray(self.visibility, dtype=float)
        if px.shape != (N_LANDMARKS, 2) or w.shape != (N_LANDMARKS, 3) or vis.shape != (N_LANDMARKS,):
            raise ValueError(
                f"Landmarks need pixels (33, 2), world (33, 3), visibility (33,); "
                f"got {px.shape}, {w.shape}, {vis.shape}"
            )
        object.__setattr__(self, "pixels", px)
        object.__setattr__(self, "world", w)
        object.__setattr__(self, "visibility", vis)


