"""The live pipeline on real footage: the four calibrated demo videos of the pose2sim wheel.

``pip download --no-deps pose2sim -d /tmp/pose2sim`` gives a wheel with
``Pose2Sim/Demo_SinglePerson``: four 60 fps videos (100 frames each) of one person, from four
calibrated cameras (a Qualisys calibration). The videos are read from the wheel at run time and
never copied into the project. They have no depth and no ground truth, so:

* **Reference.** MediaPipe's 33 landmarks are triangulated from the four views (per landmark:
  the camera pair whose triangulation most views agree with, within ``INLIER_PX``, refined on
  those views; at least 3). This is a multi-view estimate, not ground truth: its reprojection
  error is about 15-20 px (about 3 cm at 3 m).
* **Depth.** Each camera's depth image is rendered from the reference body
  (:func:`~hri_gym.humans.live.synthetic.render_body`). ``rays=True`` puts the reference
  landmarks on this view's own pixel rays at the triangulated depth, so colour and depth agree
  as in an aligned RGB-D camera (then the error is almost all along the optical axis).
* **Single view.** Each camera's own MediaPipe landmarks (the real detector, with its real
  errors) and that depth go through :class:`~hri_gym.humans.live.pose.SkeletonBuilder` in both
  depth modes, and the 9 points are compared with the reference.

:func:`frame_outcomes` instead runs every frame with a depth plane at the camera's distance, to
count the checks' rejection reasons on the real 2D poses.
"""

from __future__ import annotations

import io
import itertools
import xml.etree.ElementTree as ET
import zipfile
from collections import Counter
from dataclasses import dataclass

import numpy as np

from hri_gym.humans.live.camera import CameraPose, Intrinsics
from hri_gym.humans.live.pose import (
    DEPTH_MODES,
    Landmarks,
    PoseConfig,
    SkeletonBuilder,
    map_landmarks,
)

DEMO = "Pose2Sim/Demo_SinglePerson"
CAMERAS = ("cam01", "cam02", "cam03", "cam04")
FPS = 60.0
#: A view agrees with a triangulated landmark when it reprojects within this (px).
INLIER_PX = 30.0
#: Qualisys rotations map the world into a camera whose y and z axes are flipped relative to the
#: optical (x right, y down, z forward) frame; chosen by the reprojection error of the four views.
_FLIP = np.diag([1.0, -1.0, -1.0])
_IDENTITY = CameraPose(np.eye(3), np.zeros(3))


@dataclass(frozen=True)
class View:
    """One camera: intrinsics (of its video's size), world-to-camera rotation ``(3, 3)`` and
    translation ``(3,)`` (m), projection matrix ``(3, 4)``, and its detections per frame."""

    intrinsics: Intrinsics
    rotation: np.ndarray
    translation: np.ndarray
    projection: np.ndarray
    landmarks: tuple[Landmarks | None, ...]

    @property
    def distance(self) -> float:
        """From the camera to the calibration's origin (m), about where the person walks."""
        return float(np.linalg.norm(self.translation))


def load_views(wheel_path: str) -> dict[str, View]:
    """The four calibrated views with MediaPipe run on every frame (video mode)."""
    import imageio.v3 as iio

    from hri_gym.humans.live.pose import MediaPipePose

    views = {}
    with zipfile.ZipFile(wheel_path) as wheel:
        root = ET.fromstring(wheel.read(f"{DEMO}/calibration/Calib.qca.txt"))
        calib = {str(c.get("serial")): c for c in root.iter("camera")}
        for name in CAMERAS:
            frames = list(iio.imiter(io.BytesIO(wheel.read(f"{DEMO}/videos/{name}.mp4")), extension=".mp4"))
            t, i = calib[name].find("transform"), calib[name].find("intrinsic")
            assert t is not None and i is not None
            m = np.array([[float(t.get(f"r{a}{b}", 0)) for b in (1, 2, 3)] for a in (1, 2, 3)])
            centre = np.array([float(t.get(k, 0)) for k in "xyz"]) / 1000  # mm
            rot = _FLIP @ m
            trans = -rot @ centre
            h, w = frames[0].shape[:2]  # two videos are 8 px narrower than the sensor: same centre
            intr = Intrinsics(w, h, float(i.get("focalLengthU", 0)) / 64, float(i.get("focalLengthV", 0)) / 64,
                              float(i.get("centerPointU", 0)) / 64, float(i.get("centerPointV", 0)) / 64)
            k = np.array([[intr.fx, 0, intr.cx], [0, intr.fy, intr.cy], [0, 0, 1]])
            det = MediaPipePose()
            lms = tuple(det.detect(np.ascontiguousarray(f[:, :, :3]), n / FPS) for n, f in enumerate(frames))
            det.close()
            views[name] = View(intr, rot, trans, k @ np.hstack([rot, trans[:, None]]), lms)
    return views


def _triangulate(projections: list[np.ndarray], pixels: list[np.ndarray]) -> np.ndarray:
    rows = []
    for p, (u, v) in zip(projections, pixels, strict=True):
        rows += [u * p[2] - p[0], v * p[2] - p[1]]
    x = np.linalg.svd(np.array(rows))[2][-1]
    return x[:3] / x[3]


def _reprojection(p: np.ndarray, x: np.ndarray, uv: np.ndarray) -> float:
    h = p @ np.append(x, 1.0)
    return float(np.linalg.norm(h[:2] / h[2] - uv)) if h[2] > 0 else float("inf")


def reference(views: dict[str, View], frame: int) -> np.ndarray | None:
    """``(33, 3)`` world landmarks of one frame triangulated from the views (module docstring),
    or None when a landmark has fewer than 3 agreeing views or a view saw nobody."""
    if any(v.landmarks[frame] is None for v in views.values()):
        return None
    out = np.zeros((33, 3))
    for j in range(33):
        uv = {n: v.landmarks[frame].pixels[j] for n, v in views.items()}  # type: ignore[union-attr]
        best: list[str] = []
        for a, b in itertools.combinations(views, 2):
            x = _triangulate([views[a].projection, views[b].projection], [uv[a], uv[b]])
            agree = [n for n in views if _reprojection(views[n].projection, x, uv[n]) < INLIER_PX]
            best = agree if len(agree) > len(best) else best
        if len(best) < 3:
            return None
        out[j] = _triangulate([views[n].projection for n in best], [uv[n] for n in best])
    return out


@dataclass(frozen=True)
class ViewResult:
    camera: str
    mode: str
    errors: np.ndarray  # (frames, 9) m, NaN where not valid or rejected
    reasons: tuple[str, ...]
    swaps: int


def accuracy(views: dict[str, View], step: int = 5, rays: bool = False) -> list[ViewResult]:
    """Every ``step``-th frame with a reference, each camera alone, both depth modes."""
    from hri_gym.humans.live.synthetic import render_body

    refs = {k: reference(views, k) for k in range(0, len(next(iter(views.values())).landmarks), step)}
    out = []
    for name, view in views.items():
        for mode in DEPTH_MODES:
            builder = SkeletonBuilder(view.intrinsics, _IDENTITY, PoseConfig(depth_mode=mode))
            errors, reasons, swaps = [], [], 0
            for k, ref in refs.items():
                lms = view.landmarks[k]
                if ref is None or lms is None:
                    continue
                cam = ref @ view.rotation.T + view.translation
                if rays:
                    cam = view.intrinsics.deproject(lms.pixels, cam[:, 2])
                truth = map_landmarks(cam)
                builder.reset()
                f = builder.build(lms, render_body(view.intrinsics, cam, background=6.0), 0.0)
                reasons.append(f.reason)
                e = np.linalg.norm(f.camera_positions - truth, axis=1)
                errors.append(np.where(f.valid & f.accepted, e, np.nan))
                for a, b in ((3, 4), (7, 8)):
                    if f.accepted and f.valid[[a, b]].all():
                        straight = np.linalg.norm(f.camera_positions[[a, b]] - truth[[a, b]], axis=1).sum()
                        crossed = np.linalg.norm(f.camera_positions[[a, b]] - truth[[b, a]], axis=1).sum()
                        swaps += bool(crossed < straight)
            out.append(ViewResult(name, mode, np.array(errors), tuple(reasons), swaps))
    return out


def frame_outcomes(views: dict[str, View]) -> dict[str, dict[str, Counter[str]]]:
    """Every frame of each video, depth a plane at the camera's distance to the origin, both
    depth modes: {camera: {mode: Counter of outcomes}} (tracking on, so jumps count)."""
    out: dict[str, dict[str, Counter[str]]] = {}
    for name, view in views.items():
        plane = np.full((view.intrinsics.height, view.intrinsics.width), view.distance, dtype=np.float32)
        out[name] = {}
        for mode in DEPTH_MODES:
            builder = SkeletonBuilder(view.intrinsics, _IDENTITY, PoseConfig(depth_mode=mode))
            for k, lms in enumerate(view.landmarks):
                builder.build(lms, plane, k / FPS)
            out[name][mode] = Counter(builder.counts)
    return out


def report(wheel_path: str, step: int = 5) -> str:
    """The outcome counts and the accuracy tables (both reference variants), as markdown."""
    views = load_views(wheel_path)
    lines = ["frame outcomes, depth a plane at the camera's distance:", "",
             "| camera | " + " | ".join(DEPTH_MODES) + " |", "|---|" + "---|" * len(DEPTH_MODES)]
    for cam, modes in frame_outcomes(views).items():
        lines.append(f"| {cam} | " + " | ".join(str(dict(sorted(modes[m].items()))) for m in DEPTH_MODES) + " |")
    for rays in (False, True):
        results = accuracy(views, step, rays)
        what = "on this view's rays at the triangulated depth" if rays else "triangulated"
        lines += ["", f"mean error per joint (cm), reference {what}, every {step}th frame:", "",
                  "| mode | accepted | mean of 9 | " + " | ".join(_SHORT) + " | L/R swaps |",
                  "|---|---:|---:|" + "---:|" * len(_SHORT) + "---:|"]
        for mode in DEPTH_MODES:
            rs = [r for r in results if r.mode == mode]
            e = np.concatenate([r.errors for r in rs])
            n_ok = sum(x == "ok" for r in rs for x in r.reasons)
            n = sum(len(r.reasons) for r in rs)
            per = " | ".join(f"{100 * v:.1f}" for v in np.nanmean(e, axis=0))
            lines.append(f"| {mode} | {n_ok}/{n} | {100 * np.nanmean(e):.1f} | {per} | {sum(r.swaps for r in rs)} |")
    return "\n".join(lines)


_SHORT = ("torso", "neck", "head", "l_sh", "r_sh", "l_elb", "r_elb", "l_hand", "r_hand")
