"""Stages 2-7 with numpy only: :class:`PoseConfig`, :class:`SkeletonFrame` and :class:`SkeletonBuilder`."""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass
from typing import Any

import numpy as np

from hri_gym.humans.live.camera import (
    DEFAULT_CAMERA_POSE,
    CameraPose,
    Intrinsics,
)
from hri_gym.humans.live.depth import (
    BODY_RADII,
    MODEL_DEPTH_TOLERANCE,
    NOT_OBSERVED,
    place_joints,
    surface_to_centre,
)
from hri_gym.humans.live.pose.landmarks import (
    _ANCHOR_TEXT,
    _MEMBERS,
    _MIRROR,
    _PAIR_TEXT,
    ANCHORS,
    CONSENSUS_TOLERANCE,
    COVERED,
    DEPTH_MODES,
    JUMP,
    NO_ANCHOR_DEPTH,
    NO_PERSON,
    NO_SCALE,
    OK,
    SCALE_OUT_OF_RANGE,
    SCALE_PAIRS,
    SHORT_LIMB,
    Landmarks,
    map_landmarks,
)
from hri_gym.humans.skeleton import (
    N_JOINTS,
    TORSO,
    HumanPose,
)


@dataclass(frozen=True)
class PoseConfig:
    """Settings of the skeleton builder's checks (thesis 3.4-3.5).

    Attributes:
        min_visibility: a joint is observed only when each landmark it is made of has at least
            this visibility (MediaPipe's likelihood that the landmark is in view, not occluded).
        edge_margin: landmarks closer than this to the image border (pixels), or outside it,
            are not observed (MediaPipe extrapolates body parts out of the frame).
        depth_window: side (pixels, odd) of the window around a joint's pixel whose valid depth
            values' median is the joint's depth.
        depth_range: ``(near, far)`` depth values (m) taken as valid measurements.
        min_depth_fraction: fraction of the depth window that must hold valid depth, else the
            joint has no depth (a hole: the anchor falls back to the next joint).
        scale_range: accepted range of the scale factor ``s_f`` (thesis: 0.5-2).
        min_limb_length: the measured length that gives the scale must be at least this (m).
        max_jump_mse: mean over the joints of the squared displacement (m^2) from the previous
            accepted pose above which a frame is a wrong detection (0.01 m^2 = 10 cm rms).
        jump_reset_s: after this long without an accepted pose, the next detection starts a new
            track instead of being compared with the old one (s).
        covered_depth: depth (m) below which a pixel counts as "too close" for the covered-camera
            check; pixels without depth count too when ``no_depth_is_close``.
        covered_fraction: nobody detected and at least this fraction of the depth image too
            close: the camera is covered.
        no_depth_is_close: count pixels without depth as too close (a lens covered from up close
            gives the RealSense no depth at all).
        scale_about: ``"anchor"`` (default: the measured anchor stays where the depth put it) or
            ``"torso"`` (the thesis's wording; moves the anchor when ``s_f != 1``).
        depth_mode: ``"per_joint"`` (default: each joint from its own depth sample where it is
            consistent) or ``"anchor"`` (the thesis: one depth sample, MediaPipe's shape).
        joint_window: side (pixels, odd) of each joint's depth patch in per-joint mode.
        layer_gap: a jump (m) between sorted depth samples that separates two surfaces (the
            body and the wall behind, a hand and the torso behind it).
        bone_tolerance: ``(shorter, longer, absolute m)``: how far a joint's distance from its
            parent may fall short of, or exceed, the scaled bone length (fractions of it, at
            least ``absolute``) before its depth is taken as off the body. Longer is looser:
            on the pose2sim footage the true forearm was 1.06-1.22 times MediaPipe's scaled one
            (median; 90th percentile 1.47-1.64), its bones along the optical axis being short.
        model_slack: extra tolerance (m) when the parent joint is itself the model estimate.
        body_radii: ``(9,)`` skin-to-joint distances (m), see
            :data:`~hri_gym.humans.live.depth.BODY_RADII`.
        hidden_visibility: in per-joint mode, a joint seen with less visibility than this is
            probably hidden behind another body part (MediaPipe gives visible joints about 0.99):
            it keeps the model estimate, and is the anchor or gives the scale only when no
            unhidden joint can.
        model_depth_tolerance: ``(9,)`` how far (m) a joint's measured depth may lie from the
            MediaPipe estimate's, see :data:`~hri_gym.humans.live.depth.MODEL_DEPTH_TOLERANCE`.
    """

    min_visibility: float = 0.3
    edge_margin: float = 0.0
    depth_window: int = 5
    depth_range: tuple[float, float] = (0.15, 8.0)
    min_depth_fraction: float = 0.25
    scale_range: tuple[float, float] = (0.5, 2.0)
    min_limb_length: float = 0.1
    max_jump_mse: float = 0.01
    jump_reset_s: float = 0.5
    covered_depth: float = 0.25
    covered_fraction: float = 0.7
    no_depth_is_close: bool = True
    scale_about: str = "anchor"
    depth_mode: str = "per_joint"
    joint_window: int = 7
    layer_gap: float = 0.05
    bone_tolerance: tuple[float, float, float] = (0.2, 0.5, 0.04)
    model_slack: float = 0.15
    body_radii: tuple[float, ...] = tuple(float(r) for r in BODY_RADII)
    model_depth_tolerance: tuple[float, ...] = tuple(float(r) for r in MODEL_DEPTH_TOLERANCE)
    hidden_visibility: float = 0.75

    def __post_init__(self) -> None:
        def check(name: str, ok: bool, what: str) -> None:
            if not ok:
                raise ValueError(f"PoseConfig.{name} must be {what}; got {getattr(self, name)!r}")

        fin = math.isfinite
        check("min_visibility", fin(self.min_visibility) and 0 <= self.min_visibility <= 1, "in [0, 1]")
        check("edge_margin", fin(self.edge_margin) and self.edge_margin >= 0, ">= 0 pixels")
        check("depth_window", isinstance(self.depth_window, int) and self.depth_window >= 1
              and self.depth_window % 2 == 1, "an odd number of pixels >= 1")
        near, far = self.depth_range
        check("depth_range", fin(near) and fin(far) and 0 <= near < far, "(near, far) with 0 <= near < far")
        check("min_depth_fraction", fin(self.min_depth_fraction) and 0 < self.min_depth_fraction <= 1, "in (0, 1]")
        lo, hi = self.scale_range
        check("scale_range", fin(lo) and fin(hi) and 0 < lo < hi, "(low, high) with 0 < low < high")
        check("min_limb_length", fin(self.min_limb_length) and self.min_limb_length >= 0, ">= 0 m")
        check("max_jump_mse", self.max_jump_mse > 0, "> 0 m^2 (inf turns the check off)")
        check("jump_reset_s", self.jump_reset_s > 0, "> 0 s")
        check("covered_depth", fin(self.covered_depth) and self.covered_depth > 0, "> 0 m")
        check("covered_fraction", fin(self.covered_fraction) and 0 < self.covered_fraction <= 1, "in (0, 1]")
        check("scale_about", self.scale_about in ("anchor", "torso"), "'anchor' or 'torso'")
        check("depth_mode", self.depth_mode in DEPTH_MODES, " or ".join(map(repr, DEPTH_MODES)))
        check("joint_window", isinstance(self.joint_window, int) and self.joint_window >= 1
              and self.joint_window % 2 == 1, "an odd number of pixels >= 1")
        check("layer_gap", fin(self.layer_gap) and self.layer_gap > 0, "> 0 m")
        check("bone_tolerance", len(self.bone_tolerance) == 3
              and all(fin(x) and x >= 0 for x in self.bone_tolerance), "(shorter >= 0, longer >= 0, absolute >= 0 m)")
        check("model_slack", fin(self.model_slack) and self.model_slack >= 0, ">= 0 m")
        radii = np.asarray(self.body_radii, dtype=float)
        check("body_radii", radii.shape == (N_JOINTS,) and bool(np.isfinite(radii).all())
              and bool((radii >= 0).all()) and bool((radii < 0.3).all()), "9 distances in [0, 0.3) m")
        check("hidden_visibility", fin(self.hidden_visibility) and 0 <= self.hidden_visibility <= 1, "in [0, 1]")
        tol = np.asarray(self.model_depth_tolerance, dtype=float)
        check("model_depth_tolerance", tol.shape == (N_JOINTS,) and bool((tol > 0).all()), "9 distances > 0 m")


@dataclass(frozen=True)
class SkeletonFrame:
    """The outcome of one camera frame.

    Attributes:
        time: capture time (s, the camera's clock).
        positions: ``(9, 3)`` world-frame joints (metres; NaN where not valid).
        valid: ``(9,)`` True where the joint is observed and the frame accepted.
        camera_positions: ``(9, 3)`` the same joints in the camera frame (NaN where unknown).
        pixels: ``(9, 2)`` the joints' image positions (NaN when nobody was detected).
        reason: :data:`OK` or why the frame was rejected (one of :data:`REASONS`).
        covered: the camera is covered (thesis 3.5).
        scale: the scale factor ``s_f`` (NaN when none could be measured).
        anchor: index of the anchor joint (-1 when none).
        scale_pair: the two joints whose measured distance gave the scale ((-1, -1) when none).
        limb_length: that measured distance (m, NaN when none).
        jump_mse: mean square joint displacement from the previous accepted pose (m^2, NaN
            when there was none to compare with).
        n_people: people the detector found.
        sources: per joint, where its position came from: ``"depth"`` (its own depth sample),
            ``"model"`` (the anchored, scaled MediaPipe estimate; ``"model:hole"``,
            ``"model:off_body"`` or ``"model:hidden"`` say why per-joint depth was not used), or
            ``"none"``.
        relabelled: the detector had swapped left and right (the frame matched the previous
            pose only with them exchanged); the joints carry the track's labels.
    """

    time: float
    positions: np.ndarray
    valid: np.ndarray
    camera_positions: np.ndarray
    pixels: np.ndarray
    reason: str = OK
    covered: bool = False
    scale: float = math.nan
    anchor: int = -1
    scale_pair: tuple[int, int] = (-1, -1)
    limb_length: float = math.nan
    jump_mse: float = math.nan
    n_people: int = 0
    sources: tuple[str, ...] = (NOT_OBSERVED,) * N_JOINTS
    relabelled: bool = False

    @property
    def accepted(self) -> bool:
        return self.reason == OK

    def to_pose(self, time: float | None = None) -> HumanPose:
        """As a :class:`HumanPose` (its ``time`` is ``time`` when given, else the capture time)."""
        return HumanPose(
            self.positions, self.valid, time=self.time if time is None else time, camera_covered=self.covered
        )

    def summary(self) -> str:
        """One line for logs and the live view."""
        if self.covered:
            return "camera covered"
        if self.reason == NO_PERSON:
            return "nobody detected"
        if not self.accepted:
            return f"rejected: {self.reason}"
        pair = self.scale_pair if self.scale_pair in _PAIR_TEXT else self.scale_pair[::-1]
        depth = sum(s == "depth" for s in self.sources)
        return (f"ok {int(self.valid.sum())}/9 joints ({depth} from depth), anchor {_ANCHOR_TEXT[self.anchor]}, "
                f"scale {self.scale:.2f} ({_PAIR_TEXT.get(pair, 'mirrored')})")


def _empty_frame(t: float, reason: str, pixels: np.ndarray | None = None, covered: bool = False,
                 **extra: Any) -> SkeletonFrame:
    nan = np.full((N_JOINTS, 3), np.nan)
    return SkeletonFrame(
        time=t, positions=nan, valid=np.zeros(N_JOINTS, dtype=bool), camera_positions=nan.copy(),
        pixels=np.full((N_JOINTS, 2), np.nan) if pixels is None else pixels, reason=reason,
        covered=covered, **extra,
    )


class SkeletonBuilder:
    """Landmarks + depth -> a checked world-frame skeleton (stages 2-6 of the module docstring).

    Args:
        intrinsics: of the colour image the landmarks were found in (depth aligned to it).
        camera_pose: the camera's pose in the world frame.
        config: the checks' settings.

    :meth:`build` keeps the last accepted pose for the jump check; :meth:`reset` forgets it.
    :attr:`counts` counts the frames by outcome (:data:`REASONS`).
    """

    def __init__(
        self,
        intrinsics: Intrinsics,
        camera_pose: CameraPose = DEFAULT_CAMERA_POSE,
        config: PoseConfig | None = None,
    ) -> None:
        self.intrinsics = intrinsics
        self.camera_pose = camera_pose
        self.config = config or PoseConfig()
        self.counts: Counter[str] = Counter()
        self.reset()

    def reset(self) -> None:
        """Forget the previous pose (a new track) and the counts."""
        self._last_positions: np.ndarray | None = None
        self._last_valid: np.ndarray | None = None
        self._last_from_depth = np.zeros(N_JOINTS, dtype=bool)
        self._last_choice: tuple[int, tuple[int, int]] | None = None
        self._last_time = -math.inf
        self.counts.clear()

    # -- pieces -------------------------------------------------------------------------------

    def observed(self, landmarks: Landmarks) -> np.ndarray:
        """``(9,)`` which joints are observed: every landmark they are made of visible and in
        the image (with the edge margin)."""
        cfg = self.config
        m = cfg.edge_margin
        u, v = landmarks.pixels[:, 0], landmarks.pixels[:, 1]
        w, h = self.intrinsics.width, self.intrinsics.height
        ok = (landmarks.visibility >= cfg.min_visibility) & (u >= m) & (u <= w - 1 - m) & (v >= m) & (v <= h - 1 - m)
        return np.asarray(~(_MEMBERS & ~ok[None, :]).any(axis=1))

    def depth_at(self, depth: np.ndarray, pixel: np.ndarray) -> float:
        """Median valid depth (m) in the window around ``pixel``; NaN for a hole."""
        cfg = self.config
        if not np.isfinite(pixel).all():
            return math.nan
        r = cfg.depth_window // 2
        u, v = round(float(pixel[0])), round(float(pixel[1]))
        h, w = depth.shape
        if not (0 <= u < w and 0 <= v < h):
            return math.nan
        patch = depth[max(v - r, 0) : v + r + 1, max(u - r, 0) : u + r + 1]
        near, far = cfg.depth_range
        good = patch[(patch > near) & (patch < far)]
        if good.size < cfg.min_depth_fraction * patch.size or good.size == 0:
            return math.nan
        return float(np.median(good))

    def is_covered(self, depth: np.ndarray) -> bool:
        """The covered-camera test on a depth image (used when nobody is detected)."""
        cfg = self.config
        close = depth < cfg.covered_depth
        if not cfg.no_depth_is_close:
            close &= depth > 0
        return bool(close.mean() >= cfg.covered_fraction)

    def _consensus(
        self, measured: Any, world9: np.ndarray, anchors: tuple[int, ...], pairs: tuple[tuple[int, int], ...],
        hidden: np.ndarray,
    ) -> tuple[tuple[int, ...], tuple[tuple[int, int], ...]]:
        """``anchors`` and ``pairs`` with the anchor and scale pair first that most measured,
        unhidden joints agree with (within :data:`CONSENSUS_TOLERANCE`): a shoulder whose pixel
        sees another body part (the detector not saying it is hidden) would otherwise misplace
        and misscale the whole skeleton. Unhidden candidates only, where there are any; the
        previous frame's choice gets two votes more (a change of anchor moves the joints taken
        from the model, so it must not flip between frames on near ties: on the pose2sim
        footage with one vote, 34 jump rejections in 400 frames; with two, 4); other ties keep
        the given order."""
        cfg = self.config
        points = {j: measured(j) for j in range(N_JOINTS)}
        seen = {j: p for j, p in points.items() if p is not None}
        voters = {j: p for j, p in seen.items() if not hidden[j]} or seen
        open_anchors = [x for x in anchors if x in voters] or [x for x in anchors if x in seen]
        open_pairs = [y for y in pairs if y[0] in voters and y[1] in voters] or list(pairs)
        best, best_key = None, (-1, 0)
        for rank, (anchor, (a, b)) in enumerate((x, y) for x in open_anchors for y in open_pairs):
            if anchor not in seen or a not in seen or b not in seen:
                continue
            model = float(np.linalg.norm(world9[a] - world9[b]))
            limb = float(np.linalg.norm(seen[a] - seen[b]))
            if model < 1e-6 or limb < cfg.min_limb_length:
                continue
            scale = limb / model
            if not cfg.scale_range[0] <= scale <= cfg.scale_range[1]:
                continue
            estimate = seen[anchor] + scale * (world9 - world9[anchor])
            agree = sum(float(np.linalg.norm(p - estimate[j])) < CONSENSUS_TOLERANCE for j, p in voters.items())
            agree += 2 * ((anchor, (a, b)) == self._last_choice)
            if (agree, -rank) > best_key:
                best, best_key = (anchor, (a, b)), (agree, -rank)
        if best is None:
            return anchors, pairs
        self._last_choice = best
        anchor, pair = best
        return (anchor, *(j for j in anchors if j != anchor)), (pair, *(p for p in pairs if p != pair))

    def _jump(self, world: np.ndarray, observed: np.ndarray, sources: tuple[str, ...]) -> tuple[float | None, bool]:
        """Mean square displacement (m^2) from the last accepted pose, and whether left and
        right must be exchanged: a frame too far from it that is within the jump limit with
        them exchanged (the value is then the exchanged one)."""
        last, last_valid = self._last_positions, self._last_valid
        assert last is not None and last_valid is not None
        from_depth = np.array([s == "depth" for s in sources])

        def mse(w: np.ndarray, obs: np.ndarray, depth: np.ndarray) -> float | None:
            both = obs & last_valid
            # Measured joints move with the person; a model estimate also moves when the anchor
            # or the scale pair changes, and a joint whose source changed (depth <-> model) by
            # the two estimates' difference. So: the joints measured in both frames where there
            # are 3, else those that kept their source, else all.
            measured_both = both & depth & self._last_from_depth
            same = both & (depth == self._last_from_depth)
            both = measured_both if measured_both.sum() >= 3 else same if same.any() else both
            if not both.any():
                return None
            return float(np.mean(np.sum((w[both] - last[both]) ** 2, axis=1)))

        straight = mse(world, observed, from_depth)
        if straight is None or straight <= self.config.max_jump_mse:
            return straight, False  # labels are exchanged only to save a frame from the jump check
        crossed = mse(world[_MIRROR], observed[_MIRROR], from_depth[_MIRROR])
        if crossed is not None and crossed <= self.config.max_jump_mse:
            return crossed, True
        return straight, False

    # -- the whole frame ----------------------------------------------------------------------

    def build(self, landmarks: Landmarks | None, depth: np.ndarray, t: float) -> SkeletonFrame:
        """One frame's skeleton (never raises on bad measurements: they give a rejected frame)."""
        frame = self._build(landmarks, depth, float(t))
        self.counts[frame.reason] += 1
        return frame

    def _build(self, landmarks: Landmarks | None, depth: np.ndarray, t: float) -> SkeletonFrame:
        cfg = self.config
        if landmarks is None:
            if self.is_covered(depth):
                return _empty_frame(t, COVERED, covered=True)
            return _empty_frame(t, NO_PERSON)
        pixels9 = map_landmarks(landmarks.pixels)
        world9 = map_landmarks(landmarks.world)  # MediaPipe's metric frame
        observed = self.observed(landmarks)
        extra: dict[str, Any] = {"n_people": landmarks.n_people}

        depth_cache: dict[int, np.ndarray | None] = {}

        def measured(j: int) -> np.ndarray | None:
            """Camera-frame position of joint ``j`` from its pixel and depth (None: no depth)."""
            if j not in depth_cache:
                z = self.depth_at(depth, pixels9[j]) if observed[j] else math.nan
                p = None if math.isnan(z) else self.intrinsics.deproject(pixels9[j], z)
                if p is not None and cfg.depth_mode == "per_joint":  # the joint's centre, not its skin
                    p = surface_to_centre(p, cfg.body_radii[j])
                depth_cache[j] = p
            return depth_cache[j]

        anchors, pairs, hidden = ANCHORS, SCALE_PAIRS, np.zeros(N_JOINTS, dtype=bool)
        if cfg.depth_mode == "per_joint":  # hidden joints last: their pixels see another body part
            vis = np.array([landmarks.visibility[_MEMBERS[j]].mean() for j in range(N_JOINTS)])
            hidden = vis < cfg.hidden_visibility
            anchors = tuple(sorted(ANCHORS, key=lambda j: bool(hidden[j])))
            pairs = tuple(sorted(SCALE_PAIRS, key=lambda ab: bool(hidden[ab[0]] or hidden[ab[1]])))
            anchors, pairs = self._consensus(measured, world9, anchors, pairs, hidden)
        anchor = next((j for j in anchors if measured(j) is not None), -1)
        if anchor < 0:
            return _empty_frame(t, NO_ANCHOR_DEPTH, pixels9, **extra)
        extra["anchor"] = anchor
        failure, pair, limb, scale = "", (-1, -1), math.nan, math.nan
        for a, b in pairs:
            pa, pb = measured(a), measured(b)
            if pa is None or pb is None:
                continue
            model = float(np.linalg.norm(world9[a] - world9[b]))
            if model < 1e-6:
                continue
            limb_ab = float(np.linalg.norm(pa - pb))
            scale_ab = limb_ab / model
            if limb_ab < cfg.min_limb_length:
                why = SHORT_LIMB
            elif not (cfg.scale_range[0] <= scale_ab <= cfg.scale_range[1]):
                why = SCALE_OUT_OF_RANGE
            else:
                failure, pair, limb, scale = "", (a, b), limb_ab, scale_ab
                break
            if not failure:  # the first pair's failure is the one reported
                failure, pair, limb, scale = why, (a, b), limb_ab, scale_ab
        extra.update(scale=scale, scale_pair=pair, limb_length=limb)
        if pair[0] < 0:
            return _empty_frame(t, NO_SCALE, pixels9, **extra)
        if failure:
            return _empty_frame(t, failure, pixels9, **extra)

        anchor_cam = measured(anchor)
        assert anchor_cam is not None
        if cfg.scale_about == "anchor":
            cam = anchor_cam + scale * (world9 - world9[anchor])
        else:  # thesis wording: the torso stays where the unscaled skeleton put it
            torso_cam = anchor_cam + (world9[TORSO] - world9[anchor])
            cam = torso_cam + scale * (world9 - world9[TORSO])
        if cfg.depth_mode == "per_joint":
            placed = place_joints(
                cam, pixels9, observed, depth, self.intrinsics, anchor, window=cfg.joint_window,
                depth_range=cfg.depth_range, min_fraction=cfg.min_depth_fraction, layer_gap=cfg.layer_gap,
                bone_tolerance=cfg.bone_tolerance, model_slack=cfg.model_slack,
                radii=np.asarray(cfg.body_radii), model_tolerance=np.asarray(cfg.model_depth_tolerance),
                hidden=hidden,
            )
            cam, sources = placed.positions, placed.sources
        else:
            sources = tuple("model" if o else NOT_OBSERVED for o in observed)
        extra["sources"] = sources
        world = self.camera_pose.to_world(cam)

        if self._last_positions is not None and t - self._last_time <= cfg.jump_reset_s:
            mse, swap = self._jump(world, observed, sources)
            if swap:  # the detector swapped left and right: the track's labels are kept
                world, cam, pixels9, observed = (a[_MIRROR] for a in (world, cam, pixels9, observed))
                sources = tuple(sources[j] for j in _MIRROR)
                a, b = extra["scale_pair"]
                extra.update(sources=sources, relabelled=True, anchor=int(_MIRROR[extra["anchor"]]),
                             scale_pair=(int(_MIRROR[a]), int(_MIRROR[b])))
            if mse is not None:
                extra["jump_mse"] = mse
                if mse > cfg.max_jump_mse:
                    return _empty_frame(t, JUMP, pixels9, **extra)
        positions = np.where(observed[:, None], world, np.nan)
        camera_positions = np.where(observed[:, None], cam, np.nan)
        self._last_positions, self._last_valid, self._last_time = world, observed, t
        self._last_from_depth = np.array([s == "depth" for s in sources])
        return SkeletonFrame(
            time=t, positions=positions, valid=observed.copy(), camera_positions=camera_positions,
            pixels=pixels9, reason=OK, **extra,
        )


