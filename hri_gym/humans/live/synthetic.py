"""Synthetic camera scenes with known answers: a body's 33 landmarks, their depth image, a
detector that replays them. The offline twins of a person in front of a camera (tests,
benchmarks, demos without hardware).

The known answer: for landmarks ``points`` (camera frame) made into :class:`Landmarks` by
:func:`landmarks_from_points` (MediaPipe's metric shape wrong by the factor ``mp_scale``) and
a depth image from :func:`render_depth`, the skeleton builder must return
``camera_pose.to_world(map_landmarks(points))``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from hri_gym.humans.live.camera import Intrinsics
from hri_gym.humans.live.depth import BODY_RADII
from hri_gym.humans.live.pose import N_LANDMARKS, Landmarks, map_landmarks
from hri_gym.humans.skeleton import L_ELBOW, L_HAND, L_SHOULDER, TORSO

__all__ = [
    "BODY_LANDMARKS",
    "KNOWN_ANSWER_TOLERANCE",
    "LANDMARK_RADII",
    "ReplayDetector",
    "body_points",
    "landmarks_from_points",
    "paste_image",
    "render_depth",
    "true_skeleton",
]

#: A standing adult facing the camera, 33 MediaPipe landmarks (m) relative to the hip centre in
#: camera-aligned axes: x to the person's left (the image's right), y down, z away from the camera.
#: Index and pinky of a hand share their depth, so the hand's pixel (their mean) sees its depth.
BODY_LANDMARKS = np.array(
    [
        [0.0, -0.62, -0.10],  # nose
        [0.015, -0.65, -0.09], [0.03, -0.65, -0.085], [0.045, -0.65, -0.08],  # left eye
        [-0.015, -0.65, -0.09], [-0.03, -0.65, -0.085], [-0.045, -0.65, -0.08],  # right eye
        [0.075, -0.63, 0.0], [-0.075, -0.63, 0.0],  # ears
        [0.025, -0.58, -0.09], [-0.025, -0.58, -0.09],  # mouth
        [0.19, -0.48, 0.0], [-0.19, -0.48, 0.0],  # shoulders
        [0.24, -0.20, 0.02], [-0.24, -0.20, 0.02],  # elbows
        [0.26, 0.05, -0.02], [-0.26, 0.05, -0.02],  # wrists
        [0.275, 0.12, -0.03], [-0.275, 0.12, -0.03],  # pinkies
        [0.255, 0.13, -0.03], [-0.255, 0.13, -0.03],  # index fingers
        [0.24, 0.10, -0.05], [-0.24, 0.10, -0.05],  # thumbs
        [0.10, 0.0, 0.0], [-0.10, 0.0, 0.0],  # hips
        [0.10, 0.45, 0.0], [-0.10, 0.45, 0.0],  # knees
        [0.10, 0.88, 0.02], [-0.10, 0.88, 0.02],  # ankles
        [0.10, 0.92, 0.05], [-0.10, 0.92, 0.05],  # heels
        [0.10, 0.93, -0.08], [-0.10, 0.93, -0.08],  # foot tips
    ]
)
assert BODY_LANDMARKS.shape == (N_LANDMARKS, 3)


#: Skin-to-landmark distance (m) of each of the 33 landmarks for :func:`render_depth`: face
#: landmarks lie on the skin; shoulders, elbows and hands use the joints' :data:`BODY_RADII`
#: (wrists and fingers as the hand); hips, knees and feet the trunk's and a limb's.
LANDMARK_RADII = np.zeros(N_LANDMARKS)
LANDMARK_RADII[[11, 12]] = BODY_RADII[L_SHOULDER]
LANDMARK_RADII[[13, 14]] = BODY_RADII[L_ELBOW]
LANDMARK_RADII[15:23] = BODY_RADII[L_HAND]
LANDMARK_RADII[[23, 24]] = BODY_RADII[TORSO]
LANDMARK_RADII[25:33] = BODY_RADII[L_ELBOW]


#: How close (m, per joint) the skeleton builder lands to the known answer on
#: :func:`render_depth`'s scenes: 1 cm, but 3 cm for the hands, whose depth patch also sees the
#: thumb and fingers (up to 3 cm nearer the camera than the hand's point, as on a real hand).
KNOWN_ANSWER_TOLERANCE = np.array([0.01] * 7 + [0.03, 0.03])


def body_points(
    distance: float = 1.8,
    lateral: float = 0.0,
    hip_below_camera: float = 0.25,
    yaw: float = 0.0,
    size: float = 1.0,
    shape: npt.ArrayLike | None = None,
) -> np.ndarray:
    """``(33, 3)`` camera-frame landmarks of a person facing the camera.

    Args:
        distance: hip centre's depth (m).
        lateral: hip centre's x (m, image right).
        hip_below_camera: hip centre's y (m, down).
        yaw: the person's turn about the camera's y axis (rad).
        size: body size factor (1: :data:`BODY_LANDMARKS`).
        shape: other ``(33, 3)`` hip-relative landmarks instead of :data:`BODY_LANDMARKS`.
    """
    base = BODY_LANDMARKS if shape is None else np.asarray(shape, dtype=float)
    c, s = math.cos(yaw), math.sin(yaw)
    rot = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
    return size * base @ rot.T + np.array([lateral, hip_below_camera, distance])


def landmarks_from_points(
    points: npt.ArrayLike,
    intrinsics: Intrinsics,
    mp_scale: float = 1.0,
    visibility: float | npt.ArrayLike = 1.0,
) -> Landmarks:
    """What a perfect detector would report for camera-frame ``points`` ``(33, 3)``, except that
    its metric shape is ``mp_scale`` times too small (the scale eq. 3.1 must recover)."""
    p = np.asarray(points, dtype=float)
    pixels = intrinsics.project(p)
    hip = 0.5 * (p[23] + p[24])
    vis = np.broadcast_to(np.asarray(visibility, dtype=float), (N_LANDMARKS,)).copy()
    return Landmarks(pixels, (p - hip) / mp_scale, vis)


def true_skeleton(points: npt.ArrayLike) -> np.ndarray:
    """The 9 camera-frame joints ``(9, 3)`` of landmarks ``(33, 3)`` (thesis Table 3.1)."""
    return map_landmarks(points)


def render_depth(
    intrinsics: Intrinsics,
    points: npt.ArrayLike,
    radius_px: float = 10.0,
    background: float = 4.0,
    which: Sequence[int] | None = None,
    skin: bool = True,
) -> np.ndarray:
    """``(H, W)`` float32 depth: ``background`` metres everywhere, and a disc of ``radius_px``
    around each point's pixel holding the depth a camera sees there (nearer drawn over farther).

    Args:
        points: ``(N, 3)`` camera-frame points.
        which: indices of the points to draw (default: all).
        skin: the skin in front of each landmark (33 points: :data:`LANDMARK_RADII` nearer
            along the viewing ray), as a depth camera sees a body; False: the point's own depth
            (a body of zero thickness, what the thesis's anchor assumes).
    """
    p = np.asarray(points, dtype=float)
    idx = np.arange(len(p)) if which is None else np.asarray(which)
    depth = np.full((intrinsics.height, intrinsics.width), background, dtype=np.float32)
    uv = intrinsics.project(p[idx])
    z = p[idx, 2].copy()
    if skin:
        if len(p) != N_LANDMARKS:
            raise ValueError(f"skin=True needs the 33 landmarks; got {len(p)} points (pass skin=False)")
        dist = np.linalg.norm(p[idx], axis=1)
        z *= (dist - LANDMARK_RADII[idx]) / dist
    order = np.argsort(-z)
    r = math.ceil(radius_px)
    yy, xx = np.mgrid[-r : r + 1, -r : r + 1]
    disc = xx**2 + yy**2 <= radius_px**2
    for k in order:
        if not np.isfinite(uv[k]).all():
            continue
        u, v = round(float(uv[k, 0])), round(float(uv[k, 1]))
        ys, xs = yy[disc] + v, xx[disc] + u
        inside = (xs >= 0) & (xs < intrinsics.width) & (ys >= 0) & (ys < intrinsics.height)
        depth[ys[inside], xs[inside]] = z[k]
    return depth


def paste_image(image: np.ndarray, width: int, height: int, shift: tuple[int, int] = (0, 0),
                fill: int = 90) -> np.ndarray:
    """``image`` (RGB) centred on a ``width x height`` canvas, moved by ``shift`` pixels
    (resized to fit the height first when it is taller)."""
    img = np.asarray(image, dtype=np.uint8)
    if img.shape[0] > height:
        rows = (np.arange(height) * img.shape[0] / height).astype(int)
        new_w = max(round(img.shape[1] * height / img.shape[0]), 1)
        cols = (np.arange(new_w) * img.shape[1] / new_w).astype(int)
        img = img[rows][:, cols]
    canvas = np.full((height, width, 3), fill, dtype=np.uint8)
    h, w = img.shape[:2]
    y0 = (height - h) // 2 + shift[1]
    x0 = (width - w) // 2 + shift[0]
    ys = slice(max(y0, 0), min(y0 + h, height))
    xs = slice(max(x0, 0), min(x0 + w, width))
    canvas[ys, xs] = img[ys.start - y0 : ys.stop - y0, xs.start - x0 : xs.stop - x0]
    return canvas


class ReplayDetector:
    """A detector that returns given landmarks in turn (None entries: nobody found), to run the
    real pipeline on synthetic frames; after the last entry it repeats the last one."""

    def __init__(self, landmarks: Sequence[Landmarks | None]) -> None:
        if not landmarks:
            raise ValueError("ReplayDetector needs at least one entry")
        self.landmarks = list(landmarks)
        self.calls = 0

    def detect(self, rgb: np.ndarray, time_s: float) -> Landmarks | None:
        k = min(self.calls, len(self.landmarks) - 1)
        self.calls += 1
        return self.landmarks[k]

    def reset(self) -> None:
        self.calls = 0

    def close(self) -> None:
        pass
