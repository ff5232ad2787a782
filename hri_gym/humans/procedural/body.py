"""Body shapes and their kinematics: heading frames, the analytic arm IK/FK, skeleton composition and postures."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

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
from hri_gym.validation import positive

#: Side signs of the arms: the person's left is ``+left`` in the body frame.


LEFT = 1
RIGHT = -1

_Z = np.array([0.0, 0.0, 1.0])

#: Relaxed arm joint angles (flexion, abduction, elbow flexion) in radians: arms hanging, elbows
#: slightly bent.
REST_ANGLES = (0.05, 0.12, 0.30)

#: Cruise speed (m/s) at which the gait's arm swing and bob reach their nominal amplitude.
GAIT_SPEED = 1.0


@dataclass(frozen=True)
class BodyShape:
    """Bone lengths and standing height of one person (metres).

    The defaults are adult medians (shoulder width, upper arm and forearm to the hand point,
    torso to neck and neck to head as in depth-sensor skeletons of the thesis's data).

    Attributes:
        shoulder_width: left to right shoulder.
        upper_arm: shoulder to elbow.
        forearm: elbow to the hand point.
        torso_neck: torso point (mean of shoulders and hips) to the neck.
        neck_head: neck to the head point.
        torso_height: torso point above the floor when standing upright.
        hip_drop: torso point above the hip pivot a forward lean rotates about (not a skeleton
            point; it only shapes how the trunk bends).
    """

    shoulder_width: float = 0.30
    upper_arm: float = 0.26
    forearm: float = 0.28
    torso_neck: float = 0.17
    neck_head: float = 0.20
    torso_height: float = 1.22
    hip_drop: float = 0.22

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ValueError(f"BodyShape.{f.name} must be a number of metres; got {value!r}")
            positive(value, f"BodyShape.{f.name}")
            object.__setattr__(self, f.name, float(value))
        if self.hip_drop >= self.torso_height:
            raise ValueError(
                f"BodyShape.hip_drop ({self.hip_drop}) must be below torso_height ({self.torso_height})"
            )

    @classmethod
    def sample(cls, rng: np.random.Generator, spread: float = 0.1) -> BodyShape:
        """A random adult: an overall size factor plus small per-bone deviations.

        Every length stays within ``±spread`` (default ±10%) of the median
        (``size`` in ``1 ± 0.8 spread`` times ``1 ± 0.2 spread`` per length).
        """
        if not (math.isfinite(spread) and 0.0 <= spread <= 0.4):
            raise ValueError(f"spread must be in [0, 0.4]; got {spread!r}")
        size = 1.0 + spread * rng.uniform(-0.8, 0.8)
        median = cls()
        values = {}
        for f in fields(cls):
            own = 1.0 + spread * rng.uniform(-0.2, 0.2)
            values[f.name] = getattr(median, f.name) * size * own
        return cls(**values)

    @property
    def head_height(self) -> float:
        """Head point above the floor when standing upright."""
        return self.torso_height + self.torso_neck + self.neck_head

    def bone_lengths(self) -> np.ndarray:
        """The 8 lengths in :func:`hri_gym.humans.skeleton.limb_lengths` order."""
        half = 0.5 * self.shoulder_width
        return np.array(
            [
                self.neck_head,
                half,
                half,
                self.upper_arm,
                self.forearm,
                self.upper_arm,
                self.forearm,
                self.torso_neck,
            ]
        )


# --------------------------------------------------------------------------------------------
# Kinematics


def heading_frame(heading: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Horizontal facing direction ``f`` and the person's left ``z x f``, each ``(..., 3)``."""
    h = np.asarray(heading, dtype=float)
    c, s = np.cos(h), np.sin(h)
    zero = np.zeros_like(h)
    return np.stack([c, s, zero], axis=-1), np.stack([-s, c, zero], axis=-1)


def _unit(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    n = np.linalg.norm(v, axis=-1)
    safe = np.where(n > 1e-12, n, 1.0)
    return v / safe[..., None], n


def arm_ik(
    shoulder: npt.ArrayLike,
    target: npt.ArrayLike,
    upper_arm: float,
    forearm: float,
    pole: npt.ArrayLike,
    max_reach: float = 0.995,
    min_elbow_angle: float = math.radians(35.0),
) -> tuple[np.ndarray, np.ndarray]:
    """Analytic 2-link arm: elbow and hand positions that put the hand on ``target``.

    The hand lies on the ray from the shoulder through ``target`` at the target's distance
    when that is within 90% of ``d_max = max_reach * (upper_arm + forearm)``; farther targets
    saturate smoothly towards ``d_max`` (never beyond), and nearer than ``d_min`` (the tightest
    elbow, ``min_elbow_angle`` between the bones) is clamped. The elbow lies in the plane of that ray and ``pole``,
    on the pole's side (pass a direction pointing down/out/back of the body for a natural elbow).
    Bone lengths are exact.

    Args:
        shoulder, target, pole: ``(..., 3)`` arrays, broadcast together.
        upper_arm, forearm: bone lengths (m).

    Returns:
        ``(elbow, hand)``, each ``(..., 3)``.
    """
    a, b = float(upper_arm), float(forearm)
    if not (a > 0 and b > 0):
        raise ValueError(f"bone lengths must be positive; got {a}, {b}")
    if not 0.5 <= max_reach <= 1.0:
        raise ValueError(f"max_reach must be in [0.5, 1]; got {max_reach}")
    s = np.asarray(shoulder, dtype=float)
    t = np.asarray(target, dtype=float)
    p = np.asarray(pole, dtype=float)
    s, t, p = np.broadcast_arrays(s, t, p)
    u, dist = _unit(t - s)
    # A target on the shoulder has no direction: point the arm down.
    u = np.where((dist > 1e-9)[..., None], u, -_Z)
    d_min = math.sqrt(a * a + b * b - 2 * a * b * math.cos(min_elbow_angle))
    # Soft clamp: exact up to 90% of the longest reach, then a smooth (C1) saturation, so a
    # target moving out of reach does not jerk the hand to a stop.
    d_max = max_reach * (a + b)
    knee = 0.9 * d_max
    span = d_max - knee
    d = np.where(dist > knee, knee + span * np.tanh((dist - knee) / span), dist)
    d = np.maximum(d, d_min)
    cos_a = np.clip((a * a + d * d - b * b) / (2 * a * d), -1.0, 1.0)
    sin_a = np.sqrt(1.0 - cos_a * cos_a)
    v = p - np.sum(p * u, axis=-1, keepdims=True) * u
    v, vn = _unit(v)
    # Pole along the arm: any direction perpendicular to the arm will do.
    alt = np.cross(u, np.where(np.abs(u[..., 2:3]) < 0.9, _Z, np.array([1.0, 0.0, 0.0])))
    alt, _ = _unit(alt)
    v = np.where((vn > 1e-6)[..., None], v, alt)
    elbow = s + a * (cos_a[..., None] * u + sin_a[..., None] * v)
    hand = s + d[..., None] * u
    return elbow, hand


def arm_fk(
    shoulder: npt.ArrayLike,
    forward: npt.ArrayLike,
    left: npt.ArrayLike,
    up: npt.ArrayLike,
    side: int,
    angles: npt.ArrayLike,
    upper_arm: float,
    forearm: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Elbow and hand from joint angles in the trunk frame ``(forward, left, up)``.

    ``angles[..., :]`` = (flexion, abduction, elbow flexion) in radians: zero is the arm hanging
    along ``-up``; abduction swings it out to the side; flexion then swings it forward (negative:
    backward); elbow flexion bends the forearm forward/up from the upper arm's line.
    ``side`` is :data:`LEFT` or :data:`RIGHT`.
    """
    if side not in (LEFT, RIGHT):
        raise ValueError(f"side must be LEFT (+1) or RIGHT (-1); got {side!r}")
    ang = np.asarray(angles, dtype=float)
    flex, abd, elb = ang[..., 0:1], ang[..., 1:2], ang[..., 2:3]
    f = np.asarray(forward, dtype=float)
    up_ = np.asarray(up, dtype=float)
    out = side * np.asarray(left, dtype=float)
    down = -up_
    d1 = np.cos(abd) * (np.cos(flex) * down + np.sin(flex) * f) + np.sin(abd) * out
    n = np.cos(flex) * f + np.sin(flex) * up_
    d2 = np.cos(elb) * d1 + np.sin(elb) * n
    elbow = np.asarray(shoulder, dtype=float) + upper_arm * d1
    return elbow, elbow + forearm * d2


def default_pole(heading: npt.ArrayLike, side: int) -> np.ndarray:
    """Elbow pole for :func:`arm_ik`: back, out to the arm's side and down (``(..., 3)``)."""
    f, left = heading_frame(heading)
    return -1.0 * f + 0.35 * side * left - 0.6 * _Z


def compose_skeleton(
    shape: BodyShape,
    torso: npt.ArrayLike,
    heading: npt.ArrayLike,
    lean: npt.ArrayLike = 0.0,
    head_pitch: npt.ArrayLike = 0.0,
    *,
    left_hand: npt.ArrayLike | None = None,
    right_hand: npt.ArrayLike | None = None,
    left_angles: npt.ArrayLike | None = None,
    right_angles: npt.ArrayLike | None = None,
    max_reach: float = 0.995,
) -> np.ndarray:
    """Build the 9 points from a torso position, heading, lean and the two arms.

    Args:
        shape: bone lengths.
        torso: ``(..., 3)`` torso point in the world frame.
        heading: ``(...)`` yaw of the facing direction (rad).
        lean: ``(...)`` forward lean of the spine about the torso point (rad, positive forward;
            see :func:`hip_to_torso` for a lean about the hips).
        head_pitch: ``(...)`` extra forward pitch of the neck-head bone (rad).
        left_hand, right_hand: ``(..., 3)`` hand targets (arm placed by :func:`arm_ik`); when
            None the arm is placed by ``left_angles`` / ``right_angles`` (:func:`arm_fk`,
            default :data:`REST_ANGLES`).

    Returns:
        ``(..., 9, 3)`` joint positions in the skeleton order.
    """
    torso_a = np.asarray(torso, dtype=float)
    h = np.asarray(heading, dtype=float)
    th = np.asarray(lean, dtype=float)
    ph = np.asarray(head_pitch, dtype=float)
    batch = np.broadcast_shapes(torso_a.shape[:-1], h.shape, th.shape, ph.shape)
    torso_a = np.broadcast_to(torso_a, (*batch, 3))
    h = np.broadcast_to(h, batch)
    th = np.broadcast_to(th, batch)[..., None]
    ph = np.broadcast_to(ph, batch)[..., None]
    f, left = heading_frame(h)
    up = np.cos(th) * _Z + np.sin(th) * f
    fwd = np.cos(th) * f - np.sin(th) * _Z
    neck = torso_a + shape.torso_neck * up
    head = neck + shape.neck_head * (np.cos(th + ph) * _Z + np.sin(th + ph) * f)
    half = 0.5 * shape.shoulder_width
    shoulders = {LEFT: neck + half * left, RIGHT: neck - half * left}
    arms = {}
    for side, hand, angles in ((LEFT, left_hand, left_angles), (RIGHT, right_hand, right_angles)):
        if hand is not None:
            arms[side] = arm_ik(
                shoulders[side],
                hand,
                shape.upper_arm,
                shape.forearm,
                default_pole(h, side),
                max_reach=max_reach,
            )
        else:
            ang = REST_ANGLES if angles is None else angles
            ang_b = np.broadcast_to(np.asarray(ang, dtype=float), (*batch, 3))
            arms[side] = arm_fk(
                shoulders[side], fwd, left, up, side, ang_b, shape.upper_arm, shape.forearm
            )
    out = np.empty((*batch, N_JOINTS, 3))
    out[..., TORSO, :] = torso_a
    out[..., NECK, :] = neck
    out[..., HEAD, :] = head
    out[..., L_SHOULDER, :] = shoulders[LEFT]
    out[..., R_SHOULDER, :] = shoulders[RIGHT]
    out[..., L_ELBOW, :] = np.broadcast_to(arms[LEFT][0], (*batch, 3))
    out[..., R_ELBOW, :] = np.broadcast_to(arms[RIGHT][0], (*batch, 3))
    out[..., L_HAND, :] = np.broadcast_to(arms[LEFT][1], (*batch, 3))
    out[..., R_HAND, :] = np.broadcast_to(arms[RIGHT][1], (*batch, 3))
    return out


def hip_to_torso(
    shape: BodyShape, hip: npt.ArrayLike, heading: npt.ArrayLike, lean: npt.ArrayLike
) -> np.ndarray:
    """Torso point ``hip_drop`` up a spine leaning forward by ``lean`` about the hip pivot."""
    f, _ = heading_frame(heading)
    th = np.asarray(lean, dtype=float)[..., None]
    return np.asarray(hip, dtype=float) + shape.hip_drop * (np.sin(th) * f + np.cos(th) * _Z)


@dataclass(frozen=True)
class Posture:
    """Trunk posture: forward lean about the hips, extra head pitch (rad), crouch depth (m)."""

    lean: float = 0.0
    head_pitch: float = 0.0
    crouch: float = 0.0


def head_offset(shape: BodyShape, posture: Posture) -> tuple[float, float]:
    """Head point relative to the hip pivot: (forward, up) in metres."""
    spine = shape.hip_drop + shape.torso_neck
    a = posture.lean + posture.head_pitch
    forward = spine * math.sin(posture.lean) + shape.neck_head * math.sin(a)
    up = spine * math.cos(posture.lean) + shape.neck_head * math.cos(a)
    return forward, up


def lowered_head_posture(
    shape: BodyShape,
    drop: float,
    max_lean: float = math.radians(60.0),
    max_crouch: float | None = None,
    pitch_ratio: float = 0.35,
) -> Posture:
    """The posture that lowers the head by ``drop`` metres below its standing height.

    The person first bends forward up to 30°, then crouches (up to ``max_crouch``, default 60% of
    the standing hip height: a deep squat or kneel), then bends further up to ``max_lean``; the
    head pitches forward by ``pitch_ratio`` of the lean. A drop beyond that range gives the
    lowest posture. A drop <= 0 gives the upright posture.
    """
    hip_height = shape.torso_height - shape.hip_drop
    crouch_max = 0.6 * hip_height if max_crouch is None else float(max_crouch)
    first = min(math.radians(30.0), max_lean)
    _, up0 = head_offset(shape, Posture())

    def at(u: float) -> Posture:
        if u <= 1 / 3:
            lean = first * 3 * u
            crouch = 0.0
        elif u <= 2 / 3:
            lean, crouch = first, crouch_max * (3 * u - 1)
        else:
            lean, crouch = first + (max_lean - first) * (3 * u - 2), crouch_max
        return Posture(lean, pitch_ratio * lean, crouch)

    def lowered(u: float) -> float:
        p = at(u)
        return up0 - head_offset(shape, p)[1] + p.crouch

    if drop <= 0:
        return Posture()
    if drop >= lowered(1.0):
        return at(1.0)
    lo, hi = 0.0, 1.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if lowered(mid) < drop:
            lo = mid
        else:
            hi = mid
    return at(0.5 * (lo + hi))


