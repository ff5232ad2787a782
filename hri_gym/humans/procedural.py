"""Procedural upper-body motion: body shapes, an analytic arm IK and motion primitives.

Everything here is the project's own and needs no data files. A body is a rigid chain on the
9-point skeleton (order in :mod:`hri_gym.humans.skeleton`) with constant bone lengths:

* a hip pivot (not a skeleton point) carries the spine; leaning forward rotates the spine about it
  and crouching lowers it (knee bend, the legs are implicit);
* the torso point lies ``hip_drop`` up the spine, the neck ``torso_neck`` above the torso, the
  shoulders ``shoulder_width / 2`` to either side of the neck (the neck is their mean), and the
  head ``neck_head`` above the neck, pitched forward by the head pitch on top of the lean;
* each arm is a 2-link chain shoulder -> elbow -> hand, placed either by joint angles
  (:func:`arm_fk`) or by a hand target (:func:`arm_ik`, elbow down/out, reach clamped).

Heading is the yaw of the facing direction ``f = (cos h, sin h, 0)``; the person's left is
``z x f = (-sin h, cos h, 0)``: a person facing the robot from the +x side (``h = pi``) has the
left shoulder on the -y side.

:class:`MotionPlan` strings primitives (wait, walk, turn, posture changes, reaches) into a
timeline and renders it at the stream rate, with idle sway and a walking gait on top.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from contextlib import contextmanager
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
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"BodyShape.{f.name} must be positive and finite; got {value!r}")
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
    def arm_length(self) -> float:
        """Shoulder to hand with the elbow straight."""
        return self.upper_arm + self.forearm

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


# --------------------------------------------------------------------------------------------
# Time profiles

Profile = Callable[[np.ndarray], np.ndarray]


def min_jerk(u: npt.ArrayLike) -> np.ndarray:
    """Minimum-jerk progress ``10u^3 - 15u^4 + 6u^5`` for ``u`` clipped to [0, 1]."""
    s = np.clip(np.asarray(u, dtype=float), 0.0, 1.0)
    return s * s * s * (10.0 + s * (-15.0 + 6.0 * s))


def walk_profile(distance: float, speed: float, ramp: float = 0.8) -> tuple[Profile, float]:
    """Progress profile of a walk: smooth (raised-cosine) speed-up, cruise, slow-down.

    Args:
        distance: path length (m), > 0.
        speed: cruise speed (m/s), > 0; a walk shorter than ``speed * ramp`` never reaches it.
        ramp: seconds to speed up (and to slow down).

    Returns:
        ``(profile, duration)``: ``profile`` maps normalised time ``u`` in [0, 1] to the
        fraction of the distance covered (zero speed and acceleration at both ends).
    """
    if not (distance > 0 and speed > 0 and ramp > 0):
        raise ValueError(
            f"distance, speed and ramp must be positive; got {distance}, {speed}, {ramp}"
        )
    v = min(speed, distance / ramp)
    duration = distance / v + ramp

    def covered(tau: np.ndarray) -> np.ndarray:
        tau = np.clip(tau, 0.0, duration)
        ramp_part = (
            0.5
            * v
            * (
                np.minimum(tau, ramp)
                - ramp / math.pi * np.sin(math.pi * np.minimum(tau, ramp) / ramp)
            )
        )
        cruise = v * np.clip(tau - ramp, 0.0, duration - 2 * ramp)
        # Slow-down: speed v (1 + cos(pi b / ramp)) / 2 over the last ramp seconds.
        back = np.clip(tau - (duration - ramp), 0.0, ramp)
        slow = 0.5 * v * (back + ramp / math.pi * np.sin(math.pi * back / ramp))
        return ramp_part + cruise + slow

    def profile(u: np.ndarray) -> np.ndarray:
        return np.clip(covered(np.asarray(u, dtype=float) * duration) / distance, 0.0, 1.0)

    return profile, duration


def reach_weight(
    t: npt.ArrayLike, start: float, move: float, hold: float, back: float
) -> np.ndarray:
    """0 -> 1 -> 0 blend of a reach: minimum-jerk out over ``move``, ``hold``, back over ``back``."""
    tt = np.asarray(t, dtype=float)
    out = min_jerk((tt - start) / move)
    ret = min_jerk((tt - start - move - hold) / back)
    return out - ret


# --------------------------------------------------------------------------------------------
# Idle sway


@dataclass(frozen=True, eq=False)
class IdleSway:
    """Low-amplitude standing motion: postural sway, breathing, small head and arm motion.

    Sums of sinusoids with random frequencies and phases (:meth:`sample`); ``amplitude`` scales
    all of it (0: perfectly still).
    """

    amplitude: float
    freqs: np.ndarray  # (K,) Hz
    phases: np.ndarray  # (K,) rad

    # Channels and their nominal amplitudes (m or rad), two sinusoids each.
    CHANNELS = (
        ("x", 0.012),
        ("y", 0.010),
        ("z", 0.004),
        ("heading", 0.05),
        ("lean", 0.015),
        ("head_pitch", 0.05),
        ("l_flex", 0.04),
        ("r_flex", 0.04),
        ("l_abd", 0.02),
        ("r_abd", 0.02),
        ("l_elbow", 0.06),
        ("r_elbow", 0.06),
    )

    @classmethod
    def sample(cls, rng: np.random.Generator, amplitude: float = 1.0) -> IdleSway:
        if not (math.isfinite(amplitude) and amplitude >= 0):
            raise ValueError(f"idle amplitude must be >= 0; got {amplitude!r}")
        k = 2 * len(cls.CHANNELS)
        slow = rng.uniform(0.08, 0.22, size=k // 2)  # postural sway, breathing
        fast = rng.uniform(0.25, 0.45, size=k // 2)
        freqs = np.stack([slow, fast], axis=1).ravel()
        phases = rng.uniform(0.0, 2 * math.pi, size=k)
        return cls(float(amplitude), freqs, phases)

    def __call__(self, t: npt.ArrayLike) -> dict[str, np.ndarray]:
        tt = np.asarray(t, dtype=float)
        out = {}
        for i, (name, amp) in enumerate(self.CHANNELS):
            w = np.sin(2 * math.pi * self.freqs[2 * i] * tt + self.phases[2 * i])
            w = w + 0.5 * np.sin(2 * math.pi * self.freqs[2 * i + 1] * tt + self.phases[2 * i + 1])
            out[name] = (self.amplitude * amp / 1.5) * w
        return out


# --------------------------------------------------------------------------------------------
# Timeline


@dataclass
class _Segment:
    t0: float
    t1: float
    v0: float
    v1: float
    profile: Profile


class _Channel:
    """A scalar held between segments and interpolated through each segment's profile."""

    def __init__(self, value: float) -> None:
        self.initial = float(value)
        self.value = float(value)
        self.segments: list[_Segment] = []

    def add(self, t0: float, t1: float, value: float, profile: Profile = min_jerk) -> None:
        if self.segments and t0 < self.segments[-1].t1 - 1e-9:
            raise ValueError("motion segments of one channel must not overlap")
        if not t1 > t0:
            raise ValueError(f"a motion segment needs a positive duration; got {t1 - t0}")
        self.segments.append(_Segment(t0, t1, self.value, float(value), profile))
        self.value = float(value)

    def __call__(self, t: np.ndarray) -> np.ndarray:
        out = np.full(t.shape, self.initial)
        for seg in self.segments:
            m = t >= seg.t0
            u = (t[m] - seg.t0) / (seg.t1 - seg.t0)
            out[m] = seg.v0 + (seg.v1 - seg.v0) * seg.profile(np.clip(u, 0.0, 1.0))
        return out


def wrap_angle(a: float) -> float:
    """Angle in (-pi, pi]."""
    return math.pi - (math.pi - a) % (2 * math.pi)


@dataclass(frozen=True, eq=False)
class Motion:
    """A rendered motion: frames plus its named phases.

    Attributes:
        frames: ``(T, 9, 3)`` world-frame joint positions at ``rate_hz``.
        rate_hz: frame rate.
        phases: ``(name, t_start, t_end)`` in seconds, in time order.
        body: the body shape used.
    """

    frames: np.ndarray
    rate_hz: float
    phases: tuple[tuple[str, float, float], ...]
    body: BodyShape

    @property
    def duration(self) -> float:
        return (self.frames.shape[0] - 1) / self.rate_hz


@dataclass
class _Reach:
    start: float
    move: float
    hold: float
    back: float
    target: np.ndarray


class MotionPlan:
    """A person's timeline, built action by action, rendered to 9-point frames.

    The plan tracks the hip pivot's floor position, heading, lean, head pitch and crouch; each
    action appends to the timeline at :attr:`time` (the end of the plan so far). Walking adds a
    gait (vertical bob, lateral sway, arm swing) in proportion to the walking speed; idle sway
    runs throughout.

    Args:
        shape: the body.
        position: ``(x, y)`` of the hip pivot on the floor at ``t = 0``.
        heading: initial yaw (rad).
        floor_z: height of the floor the person stands on.
        rng: draws the idle sway's frequencies and phases (None: no idle sway).
        idle_amplitude: scale of the idle sway.
        posture: initial trunk posture (default upright).
    """

    def __init__(
        self,
        shape: BodyShape,
        position: npt.ArrayLike,
        heading: float,
        *,
        floor_z: float = 0.0,
        rng: np.random.Generator | None = None,
        idle_amplitude: float = 1.0,
        posture: Posture | None = None,
    ) -> None:
        pos = np.asarray(position, dtype=float)
        if pos.shape != (2,) or not np.isfinite(pos).all():
            raise ValueError(f"position must be a finite (x, y); got {position!r}")
        start = Posture() if posture is None else posture
        self.shape = shape
        self.floor_z = float(floor_z)
        self.time = 0.0
        self._ch = {
            "x": _Channel(pos[0]),
            "y": _Channel(pos[1]),
            "heading": _Channel(heading),
            "lean": _Channel(start.lean),
            "head_pitch": _Channel(start.head_pitch),
            "crouch": _Channel(start.crouch),
        }
        self._reaches: dict[int, list[_Reach]] = {LEFT: [], RIGHT: []}
        self._phases: list[tuple[str, float, float]] = []
        self.idle = (
            IdleSway.sample(rng, idle_amplitude)
            if rng is not None
            else IdleSway(
                0.0, np.zeros(2 * len(IdleSway.CHANNELS)), np.zeros(2 * len(IdleSway.CHANNELS))
            )
        )

    # State at the end of the plan so far.
    @property
    def position(self) -> np.ndarray:
        return np.array([self._ch["x"].value, self._ch["y"].value])

    @property
    def heading(self) -> float:
        return self._ch["heading"].value

    @property
    def posture(self) -> Posture:
        return Posture(
            self._ch["lean"].value, self._ch["head_pitch"].value, self._ch["crouch"].value
        )

    def facing(self, point: npt.ArrayLike, position: npt.ArrayLike | None = None) -> float:
        """Heading from ``position`` (default: the current one) towards ``point`` (x, y),
        unwrapped to the nearest turn from the current heading."""
        p = self.position if position is None else np.asarray(position, dtype=float)
        q = np.asarray(point, dtype=float)[:2]
        target = math.atan2(q[1] - p[1], q[0] - p[0])
        return self.heading + wrap_angle(target - self.heading)

    @contextmanager
    def phase(self, name: str) -> Iterator[None]:
        """Record the actions inside the ``with`` block as the phase ``name``."""
        start = self.time
        yield
        self._phases.append((name, start, self.time))

    def wait(self, duration: float) -> None:
        """Stand (idle sway only) for ``duration`` seconds."""
        if not (math.isfinite(duration) and duration >= 0):
            raise ValueError(f"duration must be >= 0; got {duration!r}")
        self.time += float(duration)

    def walk_to(
        self,
        xy: npt.ArrayLike,
        speed: float,
        *,
        heading: float | None = None,
        ramp: float = 0.8,
    ) -> float:
        """Walk in a straight line to ``xy`` at cruise ``speed`` (m/s); returns the duration.

        The heading turns smoothly to ``heading`` over the walk (None: keep it; walking
        backwards or sideways is allowed, the gait is the same).
        """
        target = np.asarray(xy, dtype=float)[:2]
        start = self.position
        dist = float(np.linalg.norm(target - start))
        if dist < 1e-9:
            return 0.0
        profile, duration = walk_profile(dist, speed, ramp)
        t0, t1 = self.time, self.time + duration
        self._ch["x"].add(t0, t1, target[0], profile)
        self._ch["y"].add(t0, t1, target[1], profile)
        if heading is not None and abs(heading - self.heading) > 1e-12:
            self._ch["heading"].add(t0, t1, self.heading + wrap_angle(heading - self.heading))
        self.time = t1
        return duration

    def turn_to(self, heading: float, duration: float) -> None:
        """Turn on the spot to ``heading`` (the shorter way) over ``duration`` seconds."""
        self._ch["heading"].add(
            self.time, self.time + duration, self.heading + wrap_angle(heading - self.heading)
        )
        self.time += duration

    def pose_to(self, posture: Posture, duration: float) -> None:
        """Move smoothly (minimum jerk) to ``posture`` over ``duration`` seconds."""
        t0, t1 = self.time, self.time + duration
        for name in ("lean", "head_pitch", "crouch"):
            value = getattr(posture, name)
            if abs(value - self._ch[name].value) > 1e-12:
                self._ch[name].add(t0, t1, value)
        self.time = t1

    def reach(
        self,
        side: int,
        target: npt.ArrayLike,
        *,
        move: float = 1.2,
        hold: float = 2.0,
        back: float = 1.2,
        advance: bool = True,
    ) -> None:
        """Move one hand to ``target`` (minimum jerk over ``move``), hold, and withdraw.

        A target beyond reach stretches the arm fully towards it. With ``advance`` the plan's
        time moves past the withdrawal; otherwise other actions can run meanwhile.
        """
        if side not in (LEFT, RIGHT):
            raise ValueError(f"side must be LEFT (+1) or RIGHT (-1); got {side!r}")
        tgt = np.asarray(target, dtype=float)
        if tgt.shape != (3,) or not np.isfinite(tgt).all():
            raise ValueError(f"reach target must be a finite (x, y, z); got {target!r}")
        if not (move > 0 and back > 0 and hold >= 0):
            raise ValueError("reach move and back must be > 0 and hold >= 0")
        reaches = self._reaches[side]
        if (
            reaches
            and self.time
            < reaches[-1].start + reaches[-1].move + reaches[-1].hold + reaches[-1].back
        ):
            raise ValueError("a reach of this arm starts before its previous reach has ended")
        reaches.append(_Reach(self.time, move, hold, back, tgt))
        if advance:
            self.time += move + hold + back

    def render(self, rate_hz: float = 30.0) -> Motion:
        """Sample the plan at ``rate_hz`` from 0 through :attr:`time` (the last frame at or just
        after it, so every phase ends within the frames)."""
        shape = self.shape
        n = math.ceil(self.time * rate_hz - 1e-9) + 1  # the last frame at or after the end
        t = np.arange(n) / rate_hz
        ch = {name: c(t) for name, c in self._ch.items()}
        x, y = ch["x"], ch["y"]
        if n > 1:
            speed = np.hypot(np.gradient(x, t), np.gradient(y, t))
            dist = np.concatenate([[0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) * np.diff(t))])
        else:
            speed = dist = np.zeros(1)
        amp = np.clip(speed / GAIT_SPEED, 0.0, 1.3)
        stride = 1.25 * shape.torso_height / 1.22
        gait = 2 * math.pi * dist / stride
        bob = -0.02 * amp * (0.5 - 0.5 * np.cos(2 * gait))
        sway = 0.012 * amp * np.sin(gait)
        swing = 0.3 * amp * np.sin(gait)

        idle = self.idle(t)
        heading = ch["heading"] + idle["heading"]
        lean = ch["lean"] + idle["lean"]
        head_pitch = ch["head_pitch"] + idle["head_pitch"]
        _, left = heading_frame(heading)
        hip_z = self.floor_z + shape.torso_height - shape.hip_drop - ch["crouch"] + bob + idle["z"]
        hip = np.stack([x + idle["x"], y + idle["y"], hip_z], axis=-1) + sway[:, None] * left
        torso = hip_to_torso(shape, hip, heading, lean)

        # Relaxed arms hang by gravity: flexion makes up for the trunk's lean; crouching, the
        # hands come forward (towards the knees) with the elbows bent.
        crouch = ch["crouch"] / (shape.torso_height - shape.hip_drop)
        angles = {}
        for side, key in ((LEFT, "l"), (RIGHT, "r")):
            flex = REST_ANGLES[0] + 0.85 * lean + 0.3 * crouch + side * swing + idle[f"{key}_flex"]
            abd = REST_ANGLES[1] + 0.1 * crouch + idle[f"{key}_abd"]
            elbow = (
                REST_ANGLES[2]
                + 1.0 * crouch
                + 0.1 * amp * (1 + side * np.sin(gait))
                + idle[f"{key}_elbow"]
            )
            angles[side] = np.stack([flex, abd, elbow], axis=-1)
        rest = compose_skeleton(
            shape,
            torso,
            heading,
            lean,
            head_pitch,
            left_angles=angles[LEFT],
            right_angles=angles[RIGHT],
        )
        hands = {LEFT: rest[:, L_HAND].copy(), RIGHT: rest[:, R_HAND].copy()}
        for side, reaches in self._reaches.items():
            for r in reaches:
                w = reach_weight(t, r.start, r.move, r.hold, r.back)[:, None]
                hands[side] += w * (r.target - hands[side])
        frames = compose_skeleton(
            shape, torso, heading, lean, head_pitch, left_hand=hands[LEFT], right_hand=hands[RIGHT]
        )
        return Motion(frames, float(rate_hz), tuple(self._phases), shape)
