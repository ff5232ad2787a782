"""3D accuracy of the skeleton builder, per joint, on scenes with known answers.

Each scene (:data:`~hri_gym.humans.live.synthetic.SCENE_FAMILIES`) is a posed body whose depth
image is ray cast from a body surface (:func:`~hri_gym.humans.live.synthetic.render_body`), with
a depth camera's noise and holes (:func:`~hri_gym.humans.live.synthetic.add_depth_noise`), and
landmarks with a detector's errors (:func:`~hri_gym.humans.live.synthetic.detector_errors`:
weak along the optical axis, as MediaPipe's). Landmarks hidden behind the body get a lowered
visibility (still above the default threshold, as MediaPipe often reports hidden joints). The
same frames go through :class:`~hri_gym.humans.live.pose.SkeletonBuilder` with
``depth_mode="anchor"`` (the thesis) and ``"per_joint"``.

``python -m benchmarks.bench_live --accuracy`` prints the table.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hri_gym.humans.live.camera import CameraPose, Intrinsics
from hri_gym.humans.live.pose import DEPTH_MODES, Landmarks, PoseConfig, SkeletonBuilder
from hri_gym.humans.live.synthetic import (
    SCENE_FAMILIES,
    add_depth_noise,
    detector_errors,
    landmarks_from_points,
    render_body,
    scene_family,
    true_skeleton,
)
from hri_gym.humans.skeleton import JOINT_NAMES, L_HAND, L_SHOULDER, N_JOINTS, R_HAND, R_SHOULDER

__all__ = ["D435_COLOR", "AccuracyResult", "format_table", "measure_accuracy"]

#: The colour intrinsics of the shared D435 recording (640 x 480).
D435_COLOR = Intrinsics(640, 480, 613.2, 613.4, 319.9, 239.2)
_IDENTITY = CameraPose(np.eye(3), np.zeros(3))
#: Visibility given to a landmark that the body surface hides from the camera.
HIDDEN_VISIBILITY = 0.5


@dataclass(frozen=True)
class AccuracyResult:
    """Per family and depth mode: errors ``(n_frames, 9)`` (m; NaN where not valid or the frame
    rejected), accepted ``(n_frames,)``, from_depth ``(n_frames, 9)``, reasons, swaps (frames
    whose left and right shoulders or hands are nearer the other side's truth)."""

    family: str
    mode: str
    errors: np.ndarray
    accepted: np.ndarray
    from_depth: np.ndarray
    reasons: tuple[str, ...]
    swaps: int


def _visibility(points: np.ndarray, depth: np.ndarray, intr: Intrinsics) -> np.ndarray:
    px = np.round(intr.project(points)).astype(int)
    vis = np.ones(len(points))
    for i, (u, v) in enumerate(px):
        if 0 <= u < intr.width and 0 <= v < intr.height and depth[v, u] < points[i, 2] - 0.12:
            vis[i] = HIDDEN_VISIBILITY
    return vis


def _swapped(cam: np.ndarray, truth: np.ndarray) -> bool:
    for a, b in ((L_SHOULDER, R_SHOULDER), (L_HAND, R_HAND)):
        if np.isfinite(cam[[a, b]]).all():
            straight = np.linalg.norm(cam[a] - truth[a]) + np.linalg.norm(cam[b] - truth[b])
            crossed = np.linalg.norm(cam[a] - truth[b]) + np.linalg.norm(cam[b] - truth[a])
            if crossed < straight:
                return True
    return False


def measure_accuracy(
    n_scenes: int = 30,
    seed: int = 0,
    families: tuple[str, ...] = tuple(SCENE_FAMILIES),
    intrinsics: Intrinsics = D435_COLOR,
    noise: bool = True,
) -> list[AccuracyResult]:
    """Run ``n_scenes`` scenes per family through both depth modes (module docstring);
    ``noise=False``: a perfect detector and noise-free depth."""
    out = []
    for fi, family in enumerate(families):
        rng = np.random.default_rng([seed, fi])
        frames = []
        for _ in range(n_scenes):
            points = scene_family(family, rng)
            depth = render_body(intrinsics, points)
            vis = _visibility(points, depth, intrinsics)
            lms = landmarks_from_points(points, intrinsics, mp_scale=float(rng.uniform(0.9, 1.1)), visibility=vis)
            if noise:
                depth = add_depth_noise(depth, rng)
                lms = detector_errors(lms, rng)
            frames.append((true_skeleton(points), lms, depth))
        for mode in DEPTH_MODES:
            out.append(_run(family, mode, frames, intrinsics))
    return out


def _run(family: str, mode: str, frames: list[tuple[np.ndarray, Landmarks, np.ndarray]],
         intr: Intrinsics) -> AccuracyResult:
    builder = SkeletonBuilder(intr, _IDENTITY, PoseConfig(depth_mode=mode))
    errors = np.full((len(frames), N_JOINTS), np.nan)
    accepted = np.zeros(len(frames), dtype=bool)
    from_depth = np.zeros((len(frames), N_JOINTS), dtype=bool)
    reasons, swaps = [], 0
    for k, (truth, lms, depth) in enumerate(frames):
        builder.reset()
        f = builder.build(lms, depth, 0.0)
        reasons.append(f.reason)
        accepted[k] = f.accepted
        if f.accepted:
            errors[k] = np.where(f.valid, np.linalg.norm(f.camera_positions - truth, axis=1), np.nan)
            from_depth[k] = [s == "depth" for s in f.sources]
            swaps += _swapped(np.where(f.valid[:, None], f.camera_positions, np.nan), truth)
    return AccuracyResult(family, mode, errors, accepted, from_depth, tuple(reasons), swaps)


def format_table(results: list[AccuracyResult]) -> str:
    """Markdown: mean error per joint (cm) for each mode over all families, then per family the
    mean of the 9 points, the accepted frames, and the share of joints placed from depth."""
    by_mode = {m: [r for r in results if r.mode == m] for m in DEPTH_MODES}
    lines = ["| joint | anchor (cm) | per_joint (cm) | per_joint from depth |", "|---|---:|---:|---:|"]
    for j, name in enumerate(JOINT_NAMES):
        cells = []
        for m in ("anchor", "per_joint"):
            e = np.concatenate([r.errors[:, j] for r in by_mode[m]])
            cells.append(f"{100 * np.nanmean(e):.1f}")
        pj = by_mode["per_joint"]
        valid = np.concatenate([np.isfinite(r.errors[:, j]) for r in pj])
        share = np.concatenate([r.from_depth[:, j] for r in pj])[valid].mean() if valid.any() else float("nan")
        lines.append(f"| {name} | {cells[0]} | {cells[1]} | {100 * share:.0f}% |")
    lines += ["", "| scenes | mode | mean of 9 (cm) | worst joint mean (cm) | accepted | L/R swaps |",
              "|---|---|---:|---:|---:|---:|"]
    for r in results:
        per_joint = np.nanmean(r.errors, axis=0)
        n = len(r.accepted)
        lines.append(f"| {r.family} | {r.mode} | {100 * np.nanmean(r.errors):.1f} | {100 * np.nanmax(per_joint):.1f} "
                     f"| {int(r.accepted.sum())}/{n} | {r.swaps} |")
    return "\n".join(lines)
