"""The timeline: :class:`MotionPlan` strings primitives together and renders them at the stream rate."""

from __future__ import annotations

import math
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from hri_gym.constants import SKELETON_RATE_HZ

#: Side signs of the arms: the person's left is ``+left`` in the body frame.
from hri_gym.humans.procedural.body import (
    GAIT_SPEED,
    LEFT,
    REST_ANGLES,
    RIGHT,
    BodyShape,
    Posture,
    compose_skeleton,
    heading_frame,
    hip_to_torso,
)
from hri_gym.humans.procedural.profiles import (
    IdleSway,
    Profile,
    min_jerk,
    reach_weight,
    walk_profile,
)
from hri_gym.humans.skeleton import (
    L_HAND,
    R_HAND,
)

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

    def render(self, rate_hz: float = SKELETON_RATE_HZ) -> Motion:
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
