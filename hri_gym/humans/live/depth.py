"""Per-joint depth: every visible joint placed by the aligned depth image, not only the anchor.

The thesis (3.4) takes one depth sample (the anchor, a shoulder) and places every other joint
by MediaPipe's relative 3D landmarks, scaled by eq. 3.1. Those landmarks are weak along the
optical axis: on real people the hands come out 0.2-0.47 m off, almost all of it in depth.
Here each observed joint gets its own depth:

1. **Samples.** The valid depth values in a ``window x window`` patch around the joint's pixel
   (values outside ``depth_range`` are no measurement). Too few valid values: a **hole**.
2. **Layers.** The sorted values are split where two neighbours differ by more than
   ``layer_gap``: at a body's edge the patch holds the body and the wall behind it; where a
   hand is in front of the torso, the torso's patch holds the hand and the torso. Each layer
   with enough samples is a candidate surface (its median).
3. **Surface to centre.** A depth camera sees the skin, the joint is inside: each candidate is
   moved away from the camera along the pixel's ray by the joint's body radius
   (:data:`BODY_RADII`).
4. **Consistency.** Joints are placed outward from the anchor along the bones
   (:data:`BONES`). A candidate is kept only when its depth is within ``model_tolerance`` of
   the MediaPipe estimate's (a loose prior, :data:`MODEL_DEPTH_TOLERANCE`: it catches a far
   shoulder whose pixel sees the near one, a torso pixel covered by an arm) and its distance
   to the joint's already placed parent matches the bone's length in the scaled MediaPipe
   skeleton (within ``bone_tolerance``, looser on the long side: MediaPipe's metric bones that
   point along the optical axis come out too short); of several, the best match. None matches: the sample
   fell **off the body** (the wall behind an edge, a hand over the torso's pixel), and the
   joint keeps the anchored and scaled MediaPipe estimate (the thesis's).

A joint the detector reports as probably hidden (low visibility) keeps the estimate too
(:data:`HIDDEN`): its pixel sees whatever hides it.

Each joint's source is reported: :data:`FROM_DEPTH`, or :data:`FROM_MODEL` with the reason
(:data:`HOLE`, :data:`OFF_BODY`, :data:`HIDDEN`), or :data:`NOT_OBSERVED`.

Measured accuracy, mean 3D error per joint in cm, 2026-12-17 (README "Live input" says more):
*rendered*: 150 scenes with a true body surface, D435-like depth noise and a detector error
model (:mod:`~hri_gym.humans.live.accuracy`, ``python -m benchmarks.bench_live --accuracy 30``;
the radii above are also the renderer's, so this measures the method's logic, not the radii's
anatomy); *real*: 56 frames of the pose2sim wheel's calibrated videos, each camera's real
MediaPipe landmarks alone, against MediaPipe triangulated from the four views (not ground
truth) with depth rendered from that body (``--pose2sim``).

=============== ================ =================== ============ ===============
joint           rendered: anchor rendered: per_joint real: anchor real: per_joint
=============== ================ =================== ============ ===============
torso           8.6              2.4                 11.3         3.0
neck            8.1              1.7                 7.9          3.6
head            11.5             3.4                 8.4          7.2
left shoulder   7.2              2.7                 7.1          2.6
right shoulder  10.3             2.7                 10.0         3.6
left elbow      12.0             3.6                 15.3         3.5
right elbow     14.9             3.8                 17.6         6.2
left hand       19.1             2.7                 28.5         14.1
right hand      19.6             3.0                 21.4         12.4
=============== ================ =================== ============ ===============
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from hri_gym.humans.live.camera import Intrinsics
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
    SEGMENTS,
    TORSO,
)

__all__ = [
    "BODY_RADII",
    "BONES",
    "FROM_DEPTH",
    "FROM_MODEL",
    "HIDDEN",
    "HOLE",
    "MODEL_DEPTH_TOLERANCE",
    "NOT_OBSERVED",
    "OFF_BODY",
    "TORSO_HALF_WIDTH",
    "JointDepth",
    "depth_layers",
    "place_joints",
    "surface_to_centre",
    "torso_radius",
]

#: Distance (m) from the skin a camera sees in front of each joint to the joint's point, per
#: joint in :data:`~hri_gym.humans.skeleton.JOINT_NAMES` order. Adult anthropometry, rounded:
#: the trunk is about 0.22 m deep front to back (torso point at its middle; seen from the side,
#: see :func:`torso_radius`); the base of the
#: neck about 0.12 m; the shoulder joint sits about 6 cm behind the front of the deltoid, the
#: elbow about 4 cm behind the skin of the arm; a hand is about 3 cm thick; the head point is
#: MediaPipe's nose landmark, on the skin already.
BODY_RADII = np.array([0.11, 0.06, 0.0, 0.06, 0.06, 0.04, 0.04, 0.015, 0.015])
#: How far (m) a joint's depth may lie from the anchored MediaPipe estimate's, per joint: about
#: three times the spread of MediaPipe's relative depth on real people (DESIGN.md, "Measured
#: facts": hands 0.2-0.47 m off): tight on the trunk and head, loose on the arms.
MODEL_DEPTH_TOLERANCE = np.array([0.1, 0.1, 0.2, 0.1, 0.1, 0.35, 0.35, 0.5, 0.5])
#: Half the width (m) of an adult trunk, left to right: seen from the side, the torso point is
#: this far behind the skin (:data:`BODY_RADII` holds the front-to-back half depth).
TORSO_HALF_WIDTH = 0.17
#: The bones joints are placed along, outward from the anchor (the 7 segments, and torso-neck).
BONES: tuple[tuple[int, int], ...] = (*SEGMENTS, (TORSO, NECK))

FROM_DEPTH = "depth"
FROM_MODEL = "model"
NOT_OBSERVED = "none"
HOLE = "hole"
HIDDEN = "hidden"
OFF_BODY = "off_body"

_NEIGHBOURS: dict[int, list[int]] = {j: [] for j in range(N_JOINTS)}
for _a, _b in BONES:
    _NEIGHBOURS[_a].append(_b)
    _NEIGHBOURS[_b].append(_a)
assert {HEAD, L_ELBOW, L_HAND, L_SHOULDER, R_ELBOW, R_HAND, R_SHOULDER, NECK, TORSO} == set(_NEIGHBOURS)


def depth_layers(
    depth: np.ndarray,
    pixel: np.ndarray,
    window: int,
    depth_range: tuple[float, float],
    min_fraction: float,
    layer_gap: float,
    min_layer_fraction: float = 0.2,
) -> list[tuple[float, int]] | None:
    """Candidate surfaces ``(median depth m, samples)``, nearest first, in the
    ``window x window`` patch around ``pixel`` ``(u, v)``; None for a hole (fewer than
    ``min_fraction`` of the patch valid, or the pixel outside the image). A layer needs
    ``min_layer_fraction`` of the valid samples."""
    if not np.isfinite(pixel).all():
        return None
    h, w = depth.shape
    u, v = round(float(pixel[0])), round(float(pixel[1]))
    if not (0 <= u < w and 0 <= v < h):
        return None
    r = window // 2
    patch = depth[max(v - r, 0) : v + r + 1, max(u - r, 0) : u + r + 1]
    near, far = depth_range
    good = np.sort(patch[(patch > near) & (patch < far)], axis=None)
    if good.size == 0 or good.size < min_fraction * window * window:
        return None
    cuts = np.flatnonzero(np.diff(good) > layer_gap) + 1
    need = max(min_layer_fraction * good.size, 1)
    return [(float(np.median(layer)), int(layer.size)) for layer in np.split(good, cuts) if layer.size >= need]


def surface_to_centre(point: np.ndarray, radius: float) -> np.ndarray:
    """``point`` ``(3,)`` (camera frame, m) moved ``radius`` m further along its viewing ray."""
    norm = float(np.linalg.norm(point))
    return point * ((norm + radius) / norm) if norm > 0 else point


def torso_radius(left_shoulder: np.ndarray, right_shoulder: np.ndarray, front: float,
                 half_width: float = TORSO_HALF_WIDTH) -> float:
    """Skin-to-centre distance (m) of the trunk along the camera's view of it: an ellipse of
    half depth ``front`` and half width ``half_width``, turned as the shoulder line is."""
    across = right_shoulder - left_shoulder
    mid = 0.5 * (left_shoulder + right_shoulder)
    n_across, n_mid = float(np.linalg.norm(across)), float(np.linalg.norm(mid))
    if n_across < 1e-6 or n_mid < 1e-6:
        return front
    sin_phi = abs(float(across @ mid)) / (n_across * n_mid)  # the view along the shoulder line: 1
    cos_phi = math.sqrt(max(1.0 - sin_phi**2, 0.0))
    return front * half_width / math.hypot(half_width * cos_phi, front * sin_phi)


@dataclass(frozen=True)
class JointDepth:
    """The outcome of :func:`place_joints`.

    Attributes:
        positions: ``(9, 3)`` camera-frame joints (m): from depth where :attr:`sources` says
            :data:`FROM_DEPTH`, else the model estimate it was given.
        sources: per joint, :data:`FROM_DEPTH`, ``"model:hole"``, ``"model:off_body"``,
            ``"model:hidden"`` or :data:`NOT_OBSERVED`.
    """

    positions: np.ndarray
    sources: tuple[str, ...]

    def __post_init__(self) -> None:
        if self.positions.shape != (N_JOINTS, 3) or len(self.sources) != N_JOINTS:
            raise ValueError(f"JointDepth needs positions (9, 3) and 9 sources; got {self.positions.shape}, "
                             f"{len(self.sources)}")

    @property
    def from_depth(self) -> np.ndarray:
        """``(9,)`` True where the joint's position came from the depth image."""
        return np.array([s == FROM_DEPTH for s in self.sources])


def place_joints(
    model: np.ndarray,
    pixels: np.ndarray,
    observed: np.ndarray,
    depth: np.ndarray,
    intrinsics: Intrinsics,
    anchor: int,
    *,
    window: int,
    depth_range: tuple[float, float],
    min_fraction: float,
    layer_gap: float,
    bone_tolerance: tuple[float, float, float],
    model_slack: float,
    radii: np.ndarray = BODY_RADII,
    model_tolerance: np.ndarray = MODEL_DEPTH_TOLERANCE,
    hidden: np.ndarray | None = None,
) -> JointDepth:
    """Per-joint depth (module docstring) for one frame.

    Args:
        model: ``(9, 3)`` the anchored and scaled MediaPipe estimate (camera frame, m); its bone
            lengths are the expected ones, and it is the fallback.
        pixels: ``(9, 2)`` the joints' pixels; observed: ``(9,)`` which joints are seen.
        anchor: the joint placed first (its dominant depth layer); -1: none (all from model).
        bone_tolerance: ``(shorter, longer, absolute)``: a candidate's distance to its parent may
            be shorter than the bone length by ``max(shorter * length, absolute)`` m, longer by
            ``max(longer * length, absolute)`` m (MediaPipe's bones that point along the optical
            axis come out short: its weak axis).
        model_slack: extra tolerance (m) when the parent itself is the model estimate.
        model_tolerance: ``(9,)`` how far (m) each joint's depth may lie from the model's.
        hidden: ``(9,)`` joints the detector reports as probably hidden (kept from the model;
            the anchor is used even so: the caller picks a visible one where it can).
    """
    out = model.astype(float, copy=True)
    sources = [NOT_OBSERVED] * N_JOINTS
    placed_by_depth = np.zeros(N_JOINTS, dtype=bool)

    def candidates(j: int) -> list[tuple[np.ndarray, int]] | None:
        layers = depth_layers(depth, pixels[j], window, depth_range, min_fraction, layer_gap)
        if layers is None:
            return None
        r = float(radii[j])
        if j == TORSO:  # deeper seen from the side: turn the trunk's ellipse with the shoulders
            r = torso_radius(out[L_SHOULDER], out[R_SHOULDER], r)
        return [(surface_to_centre(intrinsics.deproject(pixels[j], z), r), n) for z, n in layers]

    order: list[tuple[int, int]] = []  # (joint, parent), breadth first from the anchor
    if anchor >= 0:
        seen, todo = {anchor}, deque([anchor])
        order.append((anchor, -1))
        while todo:
            j = todo.popleft()
            for k in _NEIGHBOURS[j]:
                if k not in seen:
                    seen.add(k)
                    order.append((k, j))
                    todo.append(k)
    for j, parent in order:
        if not observed[j]:
            continue
        if hidden is not None and hidden[j] and parent >= 0:
            sources[j] = f"{FROM_MODEL}:{HIDDEN}"
            continue
        cands = candidates(j)
        if cands is None:
            sources[j] = f"{FROM_MODEL}:{HOLE}"
            continue
        if parent >= 0:
            cands = [c for c in cands if abs(float(c[0][2] - model[j, 2])) <= model_tolerance[j]]
        if not cands:
            sources[j] = f"{FROM_MODEL}:{OFF_BODY}"
            continue
        if parent < 0:  # the anchor: the surface most of its patch sees
            best = max(cands, key=lambda c: c[1])[0]
        else:
            length = float(np.linalg.norm(model[j] - model[parent]))
            short, long, absolute = bone_tolerance
            slack = 0.0 if placed_by_depth[parent] else model_slack
            tol_short = max(short * length, absolute) + slack
            tol_long = max(long * length, absolute) + slack
            # Each candidate's bone-length error as a fraction of what is allowed on its side.
            misfit = []
            for c, _ in cands:
                d = float(np.linalg.norm(c - out[parent])) - length
                misfit.append(d / tol_long if d >= 0 else -d / tol_short)
            k = int(np.argmin(misfit))
            if misfit[k] > 1.0:
                sources[j] = f"{FROM_MODEL}:{OFF_BODY}"
                continue
            best = cands[k][0]
        out[j] = best
        placed_by_depth[j] = True
        sources[j] = FROM_DEPTH
    for j in range(N_JOINTS):
        if observed[j] and sources[j] == NOT_OBSERVED:  # not reached from the anchor
            sources[j] = f"{FROM_MODEL}:{OFF_BODY}"
    return JointDepth(out, tuple(sources))
