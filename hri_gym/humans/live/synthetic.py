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
    "SCENE_FAMILIES",
    "WORLD_DEPTH_SD",
    "ReplayDetector",
    "add_depth_noise",
    "body_capsules",
    "body_points",
    "detector_errors",
    "landmarks_from_points",
    "paste_image",
    "pose_arm",
    "render_body",
    "render_depth",
    "scene_family",
    "seated",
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


# --------------------------------------------------------------------------------------------
# A body with a surface: capsules around the landmarks, ray cast into a depth image
# --------------------------------------------------------------------------------------------

_L = {name: i for i, name in enumerate((
    "nose", "l_eye_in", "l_eye", "l_eye_out", "r_eye_in", "r_eye", "r_eye_out", "l_ear", "r_ear",
    "mouth_l", "mouth_r", "l_sh", "r_sh", "l_el", "r_el", "l_wr", "r_wr", "l_pinky", "r_pinky",
    "l_index", "r_index", "l_thumb", "r_thumb", "l_hip", "r_hip", "l_knee", "r_knee", "l_ankle",
    "r_ankle", "l_heel", "r_heel", "l_foot", "r_foot"))}


def body_capsules(points: npt.ArrayLike) -> list[tuple[np.ndarray, np.ndarray, float]]:
    """The surface of a simplified adult body around 33 landmarks ``(33, 3)`` (m): capsules
    ``(start (3,), end (3,), radius m)``; a sphere has start == end.

    Sizes (adult anthropometry, rounded): head sphere 0.095 m about the ears' midpoint with
    the nose on its skin; neck 0.06; shoulder caps 0.06; upper arm and elbow 0.04; forearm
    0.033; hand 0.015 (two capsules, wrist to index and to pinky) and thumb 0.012; trunk three
    vertical capsules, the middle one 0.11 (0.22 m deep) from 0.12 m below the shoulders' midpoint
    to the hips' midpoint, the sides 0.09 from 0.08 m beside the midline below the shoulders
    (about 0.34 m across the chest) to each hip; thigh 0.07,
    shank 0.05. At each joint's pixel in a frontal view the nearest skin is then the joint's
    :data:`~hri_gym.humans.live.depth.BODY_RADII` in front of it: this body checks the method
    (layers, occlusion, fallbacks, noise), not the radii's anatomy.
    """
    p = np.asarray(points, dtype=float)
    if p.shape != (N_LANDMARKS, 3):
        raise ValueError(f"body_capsules needs (33, 3) landmarks; got {p.shape}")
    g = {k: p[i] for k, i in _L.items()}
    neck = 0.5 * (g["l_sh"] + g["r_sh"])
    hip = 0.5 * (g["l_hip"] + g["r_hip"])
    up = neck - hip
    up /= np.linalg.norm(up)
    head = 0.5 * (g["l_ear"] + g["r_ear"])
    face = g["nose"] - head
    nose_centre = g["nose"] - 0.012 * face / max(float(np.linalg.norm(face)), 1e-9)
    caps: list[tuple[np.ndarray, np.ndarray, float]] = [
        (head, head, 0.095), (nose_centre, nose_centre, 0.012), (neck, head - 0.05 * up, 0.06),
        (neck - 0.12 * up, hip, 0.11),
    ]
    for s in ("l", "r"):
        sh, el, wr = g[f"{s}_sh"], g[f"{s}_el"], g[f"{s}_wr"]
        inward = neck - sh
        side_top = sh + 0.58 * inward - 0.12 * up
        caps += [
            (sh, sh, 0.06), (sh, el, 0.04), (el, el, 0.04), (el, wr, 0.033),
            (wr, g[f"{s}_index"], 0.015), (wr, g[f"{s}_pinky"], 0.015), (wr, g[f"{s}_thumb"], 0.012),
            (side_top, g[f"{s}_hip"], 0.09),
            (g[f"{s}_hip"], g[f"{s}_knee"], 0.07), (g[f"{s}_knee"], g[f"{s}_ankle"], 0.05),
        ]
    return caps


def render_body(
    intrinsics: Intrinsics,
    points: npt.ArrayLike,
    background: float = 4.0,
    capsules: Sequence[tuple[np.ndarray, np.ndarray, float]] | None = None,
) -> np.ndarray:
    """``(H, W)`` float32 depth (m along the optical axis) of the body surface of
    :func:`body_capsules` around camera-frame landmarks ``points`` ``(33, 3)``, ray cast per
    pixel, before a wall at ``background`` m."""
    caps = body_capsules(points) if capsules is None else list(capsules)
    h, w = intrinsics.height, intrinsics.width
    depth = np.full((h, w), float(background))
    for a, b, r in caps:
        length = float(np.linalg.norm(b - a))
        n = math.ceil(length / (r / 3)) + 1  # sphere sweep, < 1 mm from the capsule
        centres = a + np.linspace(0.0, 1.0, n)[:, None] * (b - a)
        if (centres[:, 2] <= r).any():
            continue  # at or behind the camera
        uv = intrinsics.project(centres)
        pad_u = intrinsics.fx * r / (centres[:, 2] - r)
        pad_v = intrinsics.fy * r / (centres[:, 2] - r)
        u0, u1 = int(max(math.floor((uv[:, 0] - pad_u).min()), 0)), int(min(math.ceil((uv[:, 0] + pad_u).max()), w - 1))
        v0, v1 = int(max(math.floor((uv[:, 1] - pad_v).min()), 0)), int(min(math.ceil((uv[:, 1] + pad_v).max()), h - 1))
        if u0 > u1 or v0 > v1:
            continue
        vv, uu = np.mgrid[v0 : v1 + 1, u0 : u1 + 1]
        rays = np.stack(((uu - intrinsics.cx) / intrinsics.fx, (vv - intrinsics.cy) / intrinsics.fy,
                         np.ones(uu.shape)), axis=-1)
        rays /= np.linalg.norm(rays, axis=-1, keepdims=True)
        s = rays @ centres.T  # (..., n) distance along each ray to each centre's foot point
        disc = s**2 - (np.sum(centres**2, axis=1) - r * r)
        t = np.where(disc >= 0, s - np.sqrt(np.maximum(disc, 0.0)), np.inf).min(axis=-1)
        z = t * rays[..., 2]
        patch = depth[v0 : v1 + 1, u0 : u1 + 1]
        np.minimum(patch, z, out=patch)
    return depth.astype(np.float32)


def add_depth_noise(depth: np.ndarray, rng: np.random.Generator, rms_at_1m: float = 0.0042,
                    dropout: float = 0.02, edge_dropout: float = 0.5, edge_step: float = 0.1) -> np.ndarray:
    """A depth camera's errors on a rendered depth image: Gaussian noise of ``rms_at_1m * z^2``
    m (a D435's stereo error: about 1.7 cm at 2 m), ``dropout`` of the pixels lost at random,
    and ``edge_dropout`` of those beside a step of more than ``edge_step`` m (the holes stereo
    leaves at object edges). Lost pixels read 0."""
    d = np.asarray(depth, dtype=np.float64)
    out = d + rng.normal(size=d.shape) * rms_at_1m * d**2
    step = np.zeros(d.shape, dtype=bool)
    step[:, 1:] |= np.abs(np.diff(d, axis=1)) > edge_step
    step[:, :-1] |= np.abs(np.diff(d, axis=1)) > edge_step
    step[1:] |= np.abs(np.diff(d, axis=0)) > edge_step
    step[:-1] |= np.abs(np.diff(d, axis=0)) > edge_step
    lost = (rng.random(d.shape) < dropout) | (step & (rng.random(d.shape) < edge_dropout))
    out[lost] = 0.0
    return out.astype(np.float32)


# --------------------------------------------------------------------------------------------
# Posed bodies and a detector's errors, for measuring accuracy
# --------------------------------------------------------------------------------------------

UPPER_ARM, FOREARM = 0.28, 0.27  # m, as in BODY_LANDMARKS


def _unit(v: npt.ArrayLike) -> np.ndarray:
    a = np.asarray(v, dtype=float)
    return a / np.linalg.norm(a)


def pose_arm(shape: npt.ArrayLike, side: str, upper: npt.ArrayLike, fore: npt.ArrayLike) -> np.ndarray:
    """``shape`` ``(33, 3)`` (hip-relative, body axes of :data:`BODY_LANDMARKS`) with the
    ``side`` (``"left"``/``"right"``) arm along the directions ``upper`` (shoulder to elbow) and
    ``fore`` (elbow to wrist); the hand's landmarks follow the forearm."""
    out = np.array(shape, dtype=float)
    s = {"left": 0, "right": 1}[side]
    sh = out[11 + s]
    u, f = _unit(upper), _unit(fore)
    el = sh + UPPER_ARM * u
    wr = el + FOREARM * f
    across = np.cross(f, (0.0, 0.0, 1.0))
    across = _unit(across) if np.linalg.norm(across) > 1e-6 else _unit(np.cross(f, (1.0, 0.0, 0.0)))
    palm = np.cross(f, across)
    sign = 1.0 if s == 0 else -1.0  # the little finger on the outside
    out[13 + s], out[15 + s] = el, wr
    out[17 + s] = wr + 0.075 * f + sign * 0.012 * across  # pinky
    out[19 + s] = wr + 0.08 * f - sign * 0.01 * across  # index
    out[21 + s] = wr + 0.05 * f - sign * 0.025 * across + 0.02 * palm  # thumb
    return out


def seated(shape: npt.ArrayLike = BODY_LANDMARKS) -> np.ndarray:
    """``shape`` sitting on a chair: thighs level and towards the camera, shanks down
    (hip-relative coordinates: only the legs move; place the hips lower)."""
    out = np.array(shape, dtype=float)
    for s in (0, 1):
        hip = out[23 + s]
        knee = hip + np.array((0.0, 0.0, -0.45))
        ankle = knee + np.array((0.0, 0.43, 0.0))
        out[25 + s], out[27 + s] = knee, ankle
        out[29 + s], out[31 + s] = ankle + np.array((0.0, 0.04, 0.05)), ankle + np.array((0.0, 0.05, -0.12))
    return out


#: The scene families of the accuracy table: name -> what the body does.
SCENE_FAMILIES: dict[str, str] = {
    "standing": "facing the camera, arms hanging",
    "reaching": "one or both hands reaching 0.2-0.5 m towards the camera",
    "hand_over_torso": "a forearm across the belly, the hand in front of the torso",
    "side_view": "turned 55-80 degrees away from the camera, arms slightly forward",
    "seated": "sitting, thighs towards the camera, forearms on the lap",
}


def scene_family(name: str, rng: np.random.Generator) -> np.ndarray:
    """Random camera-frame landmarks ``(33, 3)`` of one :data:`SCENE_FAMILIES` scene (distance
    1.2-3 m, up to 0.4 m aside, the hips 0.1-0.4 m below the camera)."""
    if name not in SCENE_FAMILIES:
        raise ValueError(f"unknown scene family {name!r}; one of {sorted(SCENE_FAMILIES)}")
    shape = BODY_LANDMARKS
    yaw = float(rng.uniform(-0.3, 0.3))
    if name == "reaching":
        for side in ("left", "right")[: int(rng.integers(1, 3))]:
            up = (rng.uniform(-0.1, 0.3) * (1 if side == "left" else -1), rng.uniform(0.2, 0.9), -rng.uniform(0.3, 1.0))
            fore = (rng.uniform(-0.2, 0.2), rng.uniform(-0.3, 0.3), -1.0)
            shape = pose_arm(shape, side, up, fore)
    elif name == "hand_over_torso":
        side = ("left", "right")[int(rng.integers(0, 2))]
        sign = 1.0 if side == "left" else -1.0
        shape = pose_arm(shape, side, (0.15 * sign, 1.0, -rng.uniform(0.2, 0.5)), (-sign, rng.uniform(-0.3, 0.1), -0.25))
    elif name == "side_view":
        yaw = float(rng.choice((-1, 1)) * rng.uniform(0.95, 1.4))
        for side in ("left", "right"):
            shape = pose_arm(shape, side, (0.0, 1.0, -rng.uniform(0.0, 0.4)), (0.0, 1.0, -rng.uniform(0.2, 0.8)))
    elif name == "seated":
        shape = seated(shape)
        for side in ("left", "right"):
            shape = pose_arm(shape, side, (0.0, 1.0, -0.2), (0.0, 0.1, -1.0))
    else:
        for side in ("left", "right"):
            sign = 1.0 if side == "left" else -1.0
            shape = pose_arm(shape, side, (0.15 * sign, 1.0, rng.uniform(-0.2, 0.1)), (0.05 * sign, 1.0, rng.uniform(-0.3, 0.1)))
    drop = 0.35 if name == "seated" else 0.0
    hip_below = float(rng.uniform(0.1, 0.4)) + drop
    return body_points(distance=float(rng.uniform(1.2, 3.0)), lateral=float(rng.uniform(-0.4, 0.4)),
                       hip_below_camera=hip_below, yaw=yaw, shape=shape)


#: Standard deviations (m) of the detector error model of :func:`detector_errors` along the
#: camera axis: of each shoulder, hip and leg landmark, of the face (one draw), and of the
#: elbow's and the wrist's depth relative to the joint before (the limb turns, its length kept).
WORLD_DEPTH_SD = {"trunk": 0.06, "face": 0.08, "upper_arm": 0.15, "forearm": 0.2}


def _turn_in_depth(start: np.ndarray, vector: np.ndarray, dz: float) -> np.ndarray:
    """``vector`` tilted by ``dz`` m along the camera axis, its length kept."""
    moved = vector + np.array((0.0, 0.0, dz))
    return start + moved * (np.linalg.norm(vector) / max(float(np.linalg.norm(moved)), 1e-9))


def detector_errors(
    landmarks: Landmarks,
    rng: np.random.Generator,
    pixel_sd: float = 2.0,
    world_xy_sd: float = 0.02,
    depth_sd: dict[str, float] | None = None,
) -> Landmarks:
    """``landmarks`` with a detector's errors: pixel noise (``pixel_sd`` px), and errors in the
    metric world landmarks, small across the image (``world_xy_sd`` m) and large along the
    optical axis (:data:`WORLD_DEPTH_SD`). The arms' errors turn each limb in depth and keep
    its length, as a detector that regresses a body model does; a hand's landmarks move with
    its wrist. A model, set so the thesis's anchor method shows errors of the size reported on
    real photographs (DESIGN.md, "Measured facts": 0.14-0.17 m mean, hands 0.2-0.47 m, mostly
    in depth); not itself measured from MediaPipe."""
    sd = {**WORLD_DEPTH_SD, **(depth_sd or {})}
    src = landmarks.world
    world = src.copy()
    world[:11, 2] += rng.normal() * sd["face"]
    world[:11, :2] += rng.normal(size=2) * world_xy_sd
    for i in (11, 12, 23, 24, *range(25, 33)):
        world[i, 2] += rng.normal() * sd["trunk"]
        world[i, :2] += rng.normal(size=2) * world_xy_sd
    for s in (0, 1):  # shoulder 11+s, elbow 13+s, wrist 15+s, hand 17+s, 19+s, 21+s
        sh, el, wr = 11 + s, 13 + s, 15 + s
        world[el] = _turn_in_depth(world[sh], src[el] - src[sh], rng.normal() * sd["upper_arm"])
        world[wr] = _turn_in_depth(world[el], src[wr] - src[el], rng.normal() * sd["forearm"])
        for k in (17 + s, 19 + s, 21 + s):
            world[k] = world[wr] + (src[k] - src[wr])
    pixels = landmarks.pixels + rng.normal(size=landmarks.pixels.shape) * pixel_sd
    return Landmarks(pixels, world, landmarks.visibility, landmarks.n_people)
