"""The VAE predictor's pose representation (thesis 3.3, 4.2.1.4): torso + 8 limb-normalised points.

A window of poses is described in a *body frame*: its origin is the torso at the window's last
frame, its x axis the person's facing direction at that frame (from the shoulder line, about the
world z axis; z stays up). Two arrays go to the two VAEs:

* ``torso``: ``(..., T, 3)`` torso positions in the body frame, metres (the last history frame
  is at the origin): the torso model's input and output;
* ``limbs``: ``(..., T, 8, 3)`` the other 8 points relative to the torso of *their own* frame
  (the torso held static), limb-normalised: each limb (child minus parent along the tree
  torso -> neck -> head / shoulders -> elbows -> hands) is divided by the person's own length of
  that limb, and the points are rebuilt by chaining the unit-length limbs from the torso. With
  limbs of constant length every limb has length 1 (the thesis's "limbs about length 1"), and the
  map is linear and exactly invertible for any lengths (:func:`denormalise_limbs`).

The limb lengths and the heading are estimated from the history window itself (medians over
its frames), so the representation needs nothing but the stream. Everything here is numpy and
works on any number of leading batch dimensions.
"""

from __future__ import annotations

from typing import NamedTuple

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

__all__ = [
    "LIMBS",
    "LIMB_NAMES",
    "MIRROR",
    "N_LIMB_POINTS",
    "PARENT",
    "BodyFrame",
    "LimbLengthError",
    "body_frame",
    "chain_length",
    "decode",
    "denormalise_limbs",
    "encode",
    "estimate_heading",
    "estimate_limb_lengths",
    "fill_gaps",
    "mirror_body",
    "normalise_limbs",
    "rotate_z",
]

#: Parent of each of the 9 joints in the limb tree (-1 for the torso, the root).
PARENT: tuple[int, ...] = (-1, TORSO, NECK, NECK, NECK, L_SHOULDER, R_SHOULDER, L_ELBOW, R_ELBOW)
#: The 8 limbs as (parent, child); limb ``k`` ends at joint ``k + 1``.
LIMBS: tuple[tuple[int, int], ...] = tuple((PARENT[j], j) for j in range(1, N_JOINTS))
LIMB_NAMES: tuple[str, ...] = (
    "torso_neck",
    "neck_head",
    "neck_left_shoulder",
    "neck_right_shoulder",
    "left_upper_arm",
    "right_upper_arm",
    "left_forearm",
    "right_forearm",
)
#: Number of points the limb model sees (all but the torso).
N_LIMB_POINTS = N_JOINTS - 1
#: Joint permutation of a left-right mirror image (left and right swap).
MIRROR: tuple[int, ...] = (
    TORSO,
    NECK,
    HEAD,
    R_SHOULDER,
    L_SHOULDER,
    R_ELBOW,
    L_ELBOW,
    R_HAND,
    L_HAND,
)

_CHILD = np.arange(1, N_JOINTS)
_PARENT_OF_CHILD = np.array(PARENT[1:])
# chain[k, m] = 1 when limb m lies on the path from the torso to joint k + 1.
_CHAIN = np.zeros((N_LIMB_POINTS, N_LIMB_POINTS))
for _k in range(N_LIMB_POINTS):
    _j = _k + 1
    while _j > 0:
        _CHAIN[_k, _j - 1] = 1.0
        _j = PARENT[_j]
# bones = _UNCHAIN @ points (points of the 8 children, torso at 0): child minus parent.
_UNCHAIN = np.linalg.inv(_CHAIN)


class LimbLengthError(ValueError):
    """The person's limb lengths (or heading) can't be estimated from the window."""


class BodyFrame(NamedTuple):
    """Where a window's body frame sits in the world and the person's limb lengths."""

    #: ``(..., 3)`` world position of the torso at the window's last frame, metres.
    origin: np.ndarray
    #: ``(...)`` heading: angle (rad) of the facing direction about the world z axis.
    yaw: np.ndarray
    #: ``(..., 8)`` limb lengths, metres, ``LIMB_NAMES`` order.
    lengths: np.ndarray


def rotate_z(points: np.ndarray, angle: npt.ArrayLike) -> np.ndarray:
    """Rotate ``(..., K, 3)`` (or ``(..., 3)`` with ``angle`` of shape ``(...)``) about z by ``angle``.

    ``angle`` has the array's leading batch shape (one angle per batch item) and broadcasts over
    the remaining point axes.
    """
    a = np.asarray(angle, dtype=float)
    extra = points.ndim - 1 - a.ndim
    if extra < 0:
        raise ValueError(f"angle of shape {a.shape} has more axes than points {points.shape}")
    a = a.reshape(a.shape + (1,) * extra)
    c, s = np.cos(a), np.sin(a)
    x, y = points[..., 0], points[..., 1]
    return np.stack([c * x - s * y, s * x + c * y, points[..., 2]], axis=-1)


def fill_gaps(positions: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """``(..., T, 9, 3)`` positions with each unobserved entry replaced by the joint's last
    observed value before it (its first observed value before the first observation), as
    :func:`hri_gym.humans.prediction.prepare_history` does. A joint never observed stays NaN."""
    if valid.all():
        return np.array(positions, dtype=float)
    t = positions.shape[-3]
    frames = np.arange(t).reshape((t, 1))
    last = np.maximum.accumulate(np.where(valid, frames, -1), axis=-2)
    first = np.argmax(valid, axis=-2)[..., None, :]
    src = np.where(last < 0, first, last)  # (..., T, 9)
    out = np.take_along_axis(positions, src[..., None], axis=-3)
    never: np.ndarray = ~np.any(valid, axis=-2)  # (..., 9)
    if never.any():
        out = np.where(never[..., None, :, None], np.nan, out)
    return out


def estimate_limb_lengths(
    positions: np.ndarray,
    valid: np.ndarray,
    *,
    min_frames: int = 3,
    bounds: tuple[float, float] = (0.03, 1.0),
) -> tuple[np.ndarray, np.ndarray]:
    """The person's 8 limb lengths from a window: the median over the frames that observe both ends.

    Args:
        positions: ``(..., T, 9, 3)`` metres (unobserved entries are ignored).
        valid: ``(..., T, 9)`` bool.
        min_frames: frames that must observe both ends of every limb.
        bounds: plausible limb lengths (m); a median outside them fails.

    Returns:
        ``lengths`` ``(..., 8)`` (NaN where it failed) and ``ok`` ``(...)`` bool: True where all 8
        limbs were estimated and plausible.
    """
    d = positions[..., _CHILD, :] - positions[..., _PARENT_OF_CHILD, :]
    both = valid[..., _PARENT_OF_CHILD] & valid[..., _CHILD]  # (..., T, 8)
    length = np.sqrt((d * d).sum(axis=-1))
    count = both.sum(axis=-2)  # (..., 8)
    enough = count >= min_frames
    # Median over the frames observing both ends: unobserved ones sort last as +inf.
    srt = np.sort(np.where(both, length, np.inf), axis=-2)
    lo = np.maximum(count - 1, 0) // 2
    hi = count // 2
    lo_v = np.take_along_axis(srt, lo[..., None, :], axis=-2)[..., 0, :]
    hi_v = np.take_along_axis(srt, np.minimum(hi, srt.shape[-2] - 1)[..., None, :], axis=-2)[..., 0, :]
    with np.errstate(invalid="ignore"):
        med = np.where(count > 0, 0.5 * (lo_v + hi_v), np.nan)
    good = enough & np.isfinite(med) & (med >= bounds[0]) & (med <= bounds[1])
    return np.where(good, med, np.nan), good.all(axis=-1)


#: :func:`estimate_heading`'s defaults: frames of the mean shoulder line, and its shortest
#: horizontal width (m) that gives a heading.
HEADING_FRAMES, MIN_SHOULDER_WIDTH = 5, 0.05


def estimate_heading(
    positions: np.ndarray, valid: np.ndarray, *, frames: int = HEADING_FRAMES, min_width: float = MIN_SHOULDER_WIDTH
) -> tuple[np.ndarray, np.ndarray]:
    """The person's heading (rad about z) from the mean shoulder line of the last observations.

    The facing direction is ``(left_shoulder - right_shoulder) x z``. Uses the last ``frames``
    frames of the window that observe both shoulders.

    Returns:
        ``yaw`` ``(...)`` and ``ok`` ``(...)``: False where no frame observes both shoulders or
        their horizontal distance is under ``min_width`` metres.
    """
    both = valid[..., L_SHOULDER] & valid[..., R_SHOULDER]  # (..., T)
    v = positions[..., L_SHOULDER, :2] - positions[..., R_SHOULDER, :2]  # (..., T, 2)
    # Rank the frames observing both shoulders from the end; keep the last `frames` of them.
    rank = np.cumsum(both[..., ::-1], axis=-1)[..., ::-1]
    use = both & (rank <= frames)
    n = use.sum(axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(use[..., None], v, 0.0).sum(axis=-2) / n[..., None]
    width = np.linalg.norm(mean, axis=-1)
    ok = (n > 0) & (width >= min_width)
    yaw = np.arctan2(-mean[..., 0], mean[..., 1])
    return np.where(ok, yaw, 0.0), ok


def body_frame(
    positions: np.ndarray,
    valid: np.ndarray,
    *,
    min_limb_frames: int = 3,
) -> tuple[BodyFrame, np.ndarray, str]:
    """The body frame of a window of *filled* positions (see :func:`fill_gaps`).

    Returns:
        ``(frame, ok, reason)``: ``ok`` ``(...)`` bool, False where the limb lengths or the
        heading can't be estimated; ``reason`` describes the first failure ("" when all ok).
    """
    lengths, ok_len = estimate_limb_lengths(positions, valid, min_frames=min_limb_frames)
    yaw, ok_yaw = estimate_heading(positions, valid)
    origin = positions[..., -1, TORSO, :]
    ok = ok_len & ok_yaw & np.isfinite(origin).all(axis=-1)
    reason = ""
    if not np.all(ok_len):
        reason = (
            f"limb lengths can't be estimated yet (each limb needs {min_limb_frames} frames observing "
            "both its ends, with a length of 3-100 cm)"
        )
    elif not np.all(ok_yaw):
        reason = "heading can't be estimated (no frame with both shoulders at least 5 cm apart)"
    elif not np.all(ok):
        reason = "the torso's last position is unknown"
    return BodyFrame(origin, yaw, lengths), ok, reason


def normalise_limbs(relative: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """``(..., T, 9, 3)`` points relative to their frame's torso -> ``(..., T, 8, 3)`` limb-normalised.

    ``lengths`` is ``(..., 8)`` (one set per window, broadcast over its frames).
    """
    bones = relative[..., _CHILD, :] - relative[..., _PARENT_OF_CHILD, :]  # (..., T, 8, 3)
    unit = bones / lengths[..., None, :, None]
    return np.matmul(_CHAIN, unit)


def denormalise_limbs(normalised: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """Inverse of :func:`normalise_limbs`: ``(..., T, 8, 3)`` -> ``(..., T, 9, 3)`` with the torso at 0."""
    bones = np.matmul(_UNCHAIN, normalised) * lengths[..., None, :, None]
    rel = np.matmul(_CHAIN, bones)
    out = np.empty((*rel.shape[:-2], N_JOINTS, 3))
    out[..., 0, :] = 0.0
    out[..., 1:, :] = rel
    return out


def chain_length(lengths: np.ndarray) -> np.ndarray:
    """``(..., 8)``: for each limb point, the root mean square of the limb lengths on its chain
    from the torso: metres per normalised unit of that point's error, to first order (a point's
    normalised error is the sum of its chain's unit-limb errors, each scaled by its length)."""
    n = _CHAIN.sum(axis=-1)
    out: np.ndarray = np.sqrt((lengths**2) @ _CHAIN.T / n)
    return out


def encode(positions: np.ndarray, frame: BodyFrame) -> tuple[np.ndarray, np.ndarray]:
    """World-frame filled poses ``(..., T, 9, 3)`` -> ``(limbs (..., T, 8, 3), torso (..., T, 3))``.

    ``torso`` is in metres in the body frame; ``limbs`` are limb-normalised in the body frame's
    axes, relative to each frame's torso. Any ``T`` (history or future frames) works.
    """
    local = rotate_z(positions - frame.origin[..., None, None, :], -frame.yaw)
    torso = local[..., TORSO, :]
    relative = local - torso[..., None, :]
    return normalise_limbs(relative, frame.lengths), torso


def decode(limbs: np.ndarray, torso: np.ndarray, frame: BodyFrame) -> np.ndarray:
    """Inverse of :func:`encode`: ``(..., T, 8, 3)`` and ``(..., T, 3)`` -> world ``(..., T, 9, 3)``."""
    local = denormalise_limbs(limbs, frame.lengths) + torso[..., None, :]
    return rotate_z(local, frame.yaw) + frame.origin[..., None, None, :]


def mirror_body(limbs: np.ndarray, torso: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The left-right mirror image in the body frame (y negated, left and right swapped).

    Exact in the normalised representation, since mirroring swaps the limb lengths with the labels.
    """
    perm = [m - 1 for m in MIRROR[1:]]
    flip = np.array([1.0, -1.0, 1.0])
    return limbs[..., perm, :] * flip, torso * flip
