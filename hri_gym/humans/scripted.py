"""Scripted people: named scenarios of the thesis's experiments (chapter 6.3), no data needed.

A :class:`ScriptedHuman` renders one scenario of :data:`SCENARIOS` at 30 Hz with the procedural
body of :mod:`hri_gym.humans.procedural`; the seed varies the person (body size within ±10%,
walking speed, approach direction, distances and timing) and the same seed gives the same frames.
After the scenario's duration the person holds still.

The world frame is the project's (z up, robot base at the origin on the floor, the person on the
+x side). The robot's points (static target, pick and place) are scenario parameters, so this
module knows nothing of robots or environments.

Geometry to keep in mind: with the base on the floor, the robot points (z = 0.4-0.5 m) are at
knee-to-hip height of a standing adult, whose head is about 1.6 m up. The pick-and-place
scenarios that need the head near those points therefore crouch and bend over them; with
``floor_z`` set below zero (a robot mounted on a table, as in most labs) the same scenarios are
done standing.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from hri_gym.constants import SKELETON_RATE_HZ
from hri_gym.humans.procedural import (
    LEFT,
    RIGHT,
    BodyShape,
    Motion,
    MotionPlan,
    Posture,
    head_offset,
    lowered_head_posture,
)
from hri_gym.humans.source import ArrayHuman
from hri_gym.validation import did_you_mean

Point2 = tuple[float, float]
Point3 = tuple[float, float, float]


def _point(value: Any, n: int, name: str) -> tuple[float, ...]:
    arr = np.asarray(value, dtype=float)
    if arr.shape != (n,) or not np.isfinite(arr).all():
        raise ValueError(f"{name} must be {n} finite numbers (metres); got {value!r}")
    return tuple(float(v) for v in arr)


# Parameters that are points (x, y, z), and numbers that may be negative.
_POINT3 = frozenset({"target", "pick", "place"})
_SIGNED = frozenset({"floor_z", "bearing_deg", "elevation_deg"})


@dataclass(frozen=True)
class ScenarioParams:
    """Parameters every scenario takes.

    Attributes:
        floor_z: height of the floor the person stands on in the world frame (m). 0 with the
            robot base on the floor; e.g. -0.8 for a robot on a 0.8 m table.
        base_xy: the robot base in the floor plane; distances and bearings are measured from it.
        body: a fixed body; None samples one from the seed (the median body at ``variation=0``).
        variation: scale of the seed's variation of the scenario's numbers and body (0: the
            nominal person every time; the idle sway still follows the seed).
        idle_amplitude: scale of the idle sway (0: perfectly still while standing).
    """

    floor_z: float = 0.0
    base_xy: Point2 = (0.0, 0.0)
    body: BodyShape | None = None
    variation: float = 1.0
    idle_amplitude: float = 1.0

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name == "body":
                if value is not None and not isinstance(value, BodyShape):
                    raise ValueError(f"body must be a BodyShape or None; got {value!r}")
            elif f.name.endswith("_xy") or f.name in _POINT3:
                n = 2 if f.name.endswith("_xy") else 3
                object.__setattr__(self, f.name, _point(value, n, f.name))
            elif isinstance(f.default, str):
                if not isinstance(value, str):
                    raise ValueError(f"{f.name} must be a string; got {value!r}")
            elif isinstance(f.default, bool):
                if not isinstance(value, bool):
                    raise ValueError(f"{f.name} must be True or False; got {value!r}")
            elif value is None and f.default is None:
                continue
            else:
                if isinstance(value, bool) or not isinstance(value, (int, float)):
                    raise ValueError(f"{f.name} must be a number; got {value!r}")
                if not math.isfinite(value):
                    raise ValueError(f"{f.name} must be finite; got {value!r}")
                if f.name not in _SIGNED and value < 0:
                    raise ValueError(f"{f.name} must be >= 0; got {value!r}")
                object.__setattr__(self, f.name, float(value))
        if not 0.0 <= self.variation <= 2.0:
            raise ValueError(f"variation must be in [0, 2]; got {self.variation}")
        self.check()

    def check(self) -> None:
        """Scenario-specific consistency checks (raise ``ValueError``)."""


class _Vary:
    """Seeded variation of nominal numbers, scaled by ``variation`` (always draws, so the
    sequence of draws does not depend on the parameters)."""

    def __init__(self, rng: np.random.Generator, variation: float) -> None:
        self.rng = rng
        self.k = variation

    def rel(self, nominal: float, frac: float) -> float:
        return nominal * (1.0 + self.k * self.rng.uniform(-frac, frac))

    def abs(self, nominal: float, delta: float) -> float:
        return nominal + self.k * self.rng.uniform(-delta, delta)


def _start(p: ScenarioParams, rng: np.random.Generator) -> tuple[BodyShape, _Vary]:
    sampled = BodyShape.sample(rng, spread=min(0.1 * p.variation, 0.2))
    return (p.body if p.body is not None else sampled), _Vary(rng, p.variation)


def _bearing(p: Any, v: _Vary, spread_deg: float) -> float:
    drawn = v.abs(0.0, math.radians(spread_deg))
    return drawn if p.bearing_deg is None else math.radians(p.bearing_deg)


def _unit2(angle: float) -> np.ndarray:
    return np.array([math.cos(angle), math.sin(angle)])


def _place_head(
    body: BodyShape, floor_z: float, head: np.ndarray, towards: np.ndarray
) -> tuple[np.ndarray, float, Posture]:
    """Hip position, heading and posture that put the head on ``head`` while facing along the
    horizontal direction from the person to ``towards``'s side (crouching as needed)."""
    posture = lowered_head_posture(body, floor_z + body.head_height - float(head[2]))
    forward, _ = head_offset(body, posture)
    f = towards / np.linalg.norm(towards)
    hip = head[:2] - forward * f
    return hip, math.atan2(f[1], f[0]), posture


# --------------------------------------------------------------------------------------------
# Scenarios


@dataclass(frozen=True)
class ApproachStayLeave(ScenarioParams):
    """Walk up to the robot, stay, walk away (thesis tests 1-6, figures 6.5-6.10).

    The person starts ``start_distance`` from the base (seed: ±0.2 m, 2.65-3.05 m) on a bearing within
    ±30° of +x, waits ``wait`` s, walks straight at the base at ``walk_speed`` (±15%) to
    ``stay_distance`` (±0.1 m), stays ``stay`` s (±20%) with idle sway, backs away at
    ``leave_speed`` still facing the robot (``turn_away``: turns round and walks) to
    ``leave_distance`` (default: the start distance) and stands ``away`` s.
    Phases: wait, approach, stay, leave, away.
    """

    start_distance: float = 2.85
    stay_distance: float = 1.0
    leave_distance: float | None = None
    bearing_deg: float | None = None
    walk_speed: float = 1.0
    leave_speed: float = 0.8
    wait: float = 1.5
    stay: float = 6.0
    away: float = 4.0
    turn_away: bool = False

    def check(self) -> None:
        if not 0.5 <= self.stay_distance < self.start_distance:
            raise ValueError("need 0.5 <= stay_distance < start_distance")
        if self.leave_distance is not None and self.leave_distance <= self.stay_distance:
            raise ValueError("leave_distance must exceed stay_distance")
        if self.walk_speed <= 0 or self.leave_speed <= 0:
            raise ValueError("walk_speed and leave_speed must be > 0")


def _approach_stay_leave(p: ApproachStayLeave, rng: np.random.Generator) -> Motion:
    body, v = _start(p, rng)
    bearing = _bearing(p, v, 30.0)
    start = v.abs(p.start_distance, 0.2)
    stay_d = min(v.abs(p.stay_distance, 0.1), start - 0.3)
    speed, leave_speed = v.rel(p.walk_speed, 0.15), v.rel(p.leave_speed, 0.15)
    wait, stay = max(v.abs(p.wait, 0.5), 0.0), v.rel(p.stay, 0.2)
    leave_d = start if p.leave_distance is None else max(p.leave_distance, stay_d + 0.3)
    base, u = np.asarray(p.base_xy), _unit2(bearing)
    plan = MotionPlan(
        body,
        base + start * u,
        bearing + math.pi,
        floor_z=p.floor_z,
        rng=rng,
        idle_amplitude=p.idle_amplitude,
    )
    with plan.phase("wait"):
        plan.wait(wait)
    with plan.phase("approach"):
        plan.walk_to(base + stay_d * u, speed)
    with plan.phase("stay"):
        plan.wait(stay)
    with plan.phase("leave"):
        if p.turn_away:
            plan.turn_to(bearing, 1.2)
            plan.walk_to(base + leave_d * u, speed)
        else:
            plan.walk_to(base + leave_d * u, leave_speed)
    with plan.phase("away"):
        plan.wait(p.away)
    return plan.render(SKELETON_RATE_HZ)


@dataclass(frozen=True)
class ArmBodyHead(ScenarioParams):
    """Arm, then body, then head towards the target (thesis tests 7-8, figures 6.11-6.13).

    The person stands ``stand_distance`` (±0.05 m) from the base, bearing within ±15° of +x,
    facing the target. (I) ``I_arm``: stretches the ``arm`` towards ``target`` (minimum jerk over
    ``reach_move`` s, fully stretched if out of reach, leaning ``reach_lean_deg`` forward), holds
    ``reach_hold`` s and withdraws. (II) ``II_body``: steps in to ``step_distance`` (±0.05 m) and
    stands ``body_hold`` s. (III) ``III_head``: leans ``lean_deg`` forward with the head pitched
    ``head_pitch_deg`` towards the target, holds ``lean_hold`` s, straightens. Then ``return``:
    steps back to the start and stands ``end`` s. Timing varies ±15% with the seed.
    Phases: start, I_arm, II_body, III_head, return.
    """

    target: Point3 = (0.5, 0.0, 0.5)
    stand_distance: float = 1.3
    step_distance: float = 0.95
    bearing_deg: float | None = None
    arm: str = "right"
    reach_lean_deg: float = 25.0
    lean_deg: float = 35.0
    head_pitch_deg: float = 20.0
    start: float = 2.0
    reach_move: float = 1.2
    reach_hold: float = 2.5
    gap: float = 1.5
    step_speed: float = 0.5
    body_hold: float = 3.0
    lean_move: float = 1.5
    lean_hold: float = 3.0
    end: float = 2.0

    def check(self) -> None:
        if self.arm not in ("left", "right"):
            raise ValueError(f"arm must be 'left' or 'right'; got {self.arm!r}")
        if not 0.4 <= self.step_distance < self.stand_distance:
            raise ValueError("need 0.4 <= step_distance < stand_distance")
        for name in ("reach_move", "lean_move", "step_speed"):
            if getattr(self, name) <= 0:
                raise ValueError(f"{name} must be > 0")
        if self.lean_deg > 80 or self.reach_lean_deg > 80:
            raise ValueError("lean angles must be <= 80 degrees")


def _arm_body_head(p: ArmBodyHead, rng: np.random.Generator) -> Motion:
    body, v = _start(p, rng)
    bearing = _bearing(p, v, 15.0)
    stand_d = v.abs(p.stand_distance, 0.05)
    step_d = min(v.abs(p.step_distance, 0.05), stand_d - 0.15)
    tv = [v.rel(1.0, 0.15) for _ in range(6)]
    base, u = np.asarray(p.base_xy), _unit2(bearing)
    target = np.asarray(p.target)
    side = RIGHT if p.arm == "right" else LEFT
    start_xy = base + stand_d * u
    heading = math.atan2(target[1] - start_xy[1], target[0] - start_xy[0])
    plan = MotionPlan(
        body, start_xy, heading, floor_z=p.floor_z, rng=rng, idle_amplitude=p.idle_amplitude
    )
    with plan.phase("start"):
        plan.wait(p.start * tv[0])
    with plan.phase("I_arm"):
        move, hold = p.reach_move * tv[1], p.reach_hold * tv[2]
        plan.reach(side, target, move=move, hold=hold, back=move, advance=False)
        lean = math.radians(p.reach_lean_deg)
        plan.pose_to(Posture(lean, 0.3 * lean), move)
        plan.wait(hold)
        plan.pose_to(Posture(), move)
    with plan.phase("gap"):
        plan.wait(p.gap * tv[3])
    with plan.phase("II_body"):
        step_xy = base + step_d * u
        plan.walk_to(step_xy, p.step_speed, heading=plan.facing(target, step_xy))
        plan.wait(p.body_hold * tv[4])
    with plan.phase("III_head"):
        lean = math.radians(p.lean_deg)
        plan.pose_to(Posture(lean, math.radians(p.head_pitch_deg)), p.lean_move)
        plan.wait(p.lean_hold * tv[5])
        plan.pose_to(Posture(), p.lean_move)
    with plan.phase("return"):
        plan.walk_to(start_xy, p.step_speed, heading=plan.facing(target, start_xy))
        plan.wait(p.end)
    return plan.render(SKELETON_RATE_HZ)


@dataclass(frozen=True)
class BesidePath(ScenarioParams):
    """Stand beside the pick-and-place path (thesis 6.3.4, scenario 2, figures 6.18-6.19).

    The head is held ``head_offset`` (±0.02 m) from the middle of the pick-place segment, on the
    plane halfway between the points (so both points are equally far from it:
    ``sqrt(head_offset**2 + (|place - pick| / 2)**2)``, 0.73 m by default) on the side away from
    the base, ``elevation_deg`` above the horizontal; the person faces the path and idles for
    ``duration`` s. Close enough to disturb a head safe distance of 0.6 m on the path, far
    enough to leave both endpoints reachable. With the base on the floor the person crouches and
    bends over to get the head that low (see the module notes).
    Phases: beside_path.
    """

    pick: Point3 = (0.6, 0.5, 0.4)
    place: Point3 = (0.4, -0.5, 0.4)
    head_offset: float = 0.52
    elevation_deg: float = 50.0
    duration: float = 20.0

    def check(self) -> None:
        if np.allclose(np.asarray(self.pick)[:2], np.asarray(self.place)[:2]):
            raise ValueError("pick and place must differ in the floor plane")
        if self.duration <= 0 or self.head_offset <= 0:
            raise ValueError("duration and head_offset must be > 0")
        if not -30.0 <= self.elevation_deg <= 90.0:
            raise ValueError("elevation_deg must be in [-30, 90]")


def _beside_path(p: BesidePath, rng: np.random.Generator) -> Motion:
    body, v = _start(p, rng)
    offset = v.abs(p.head_offset, 0.02)
    along = v.abs(0.0, 0.03)
    pick, place = np.asarray(p.pick), np.asarray(p.place)
    mid = 0.5 * (pick + place)
    d = (place - pick)[:2]
    n = np.array([d[1], -d[0]]) / np.linalg.norm(d)
    if np.dot(n, mid[:2] - np.asarray(p.base_xy)) < 0:
        n = -n
    e = math.radians(p.elevation_deg)
    head = mid + offset * np.array([n[0] * math.cos(e), n[1] * math.cos(e), math.sin(e)])
    head[:2] += along * d / np.linalg.norm(d)
    hip, heading, posture = _place_head(body, p.floor_z, head, -n)
    plan = MotionPlan(
        body,
        hip,
        heading,
        floor_z=p.floor_z,
        rng=rng,
        idle_amplitude=p.idle_amplitude,
        posture=posture,
    )
    with plan.phase("beside_path"):
        plan.wait(p.duration)
    return plan.render(SKELETON_RATE_HZ)


@dataclass(frozen=True)
class AtPlaceThenLeave(ScenarioParams):
    """At the place point, then away (thesis 6.3.4, scenario 3, figures 6.20-6.22).

    From the start the head is ``head_distance`` (±0.03 m) from ``place``, in the direction
    ``bearing_deg`` (default within ±20° of +x) and ``elevation_deg`` above the horizontal, the
    person facing the place point (crouching and bending over it when the base is on the floor).
    It stays ``stay`` s (±1 s; thesis area I), straightens up over ``stand_up`` s and backs away
    at ``leave_speed`` (±15%) facing the robot (``turn_away``: turns and walks) to
    ``leave_distance`` from the base (area II), where it stands ``away`` s.
    Phases: near_place, leave, away.
    """

    place: Point3 = (0.4, -0.5, 0.4)
    head_distance: float = 0.4
    elevation_deg: float = 60.0
    bearing_deg: float | None = None
    stay: float = 8.0
    stand_up: float = 1.5
    leave_distance: float = 2.6
    leave_speed: float = 0.8
    away: float = 4.5
    turn_away: bool = False

    def check(self) -> None:
        if not -30.0 <= self.elevation_deg <= 90.0:
            raise ValueError("elevation_deg must be in [-30, 90]")
        if self.stand_up <= 0 or self.leave_speed <= 0:
            raise ValueError("stand_up and leave_speed must be > 0")


def _at_place_then_leave(p: AtPlaceThenLeave, rng: np.random.Generator) -> Motion:
    body, v = _start(p, rng)
    bearing = _bearing(p, v, 20.0)
    dist = v.abs(p.head_distance, 0.03)
    stay = max(v.abs(p.stay, 1.0), 0.0)
    leave_speed = v.rel(p.leave_speed, 0.15)
    place = np.asarray(p.place)
    e = math.radians(p.elevation_deg)
    b = _unit2(bearing)
    head = place + dist * np.array([b[0] * math.cos(e), b[1] * math.cos(e), math.sin(e)])
    hip, heading, posture = _place_head(body, p.floor_z, head, -b)
    plan = MotionPlan(
        body,
        hip,
        heading,
        floor_z=p.floor_z,
        rng=rng,
        idle_amplitude=p.idle_amplitude,
        posture=posture,
    )
    base = np.asarray(p.base_xy)
    out = hip - base
    if np.linalg.norm(out) < 1e-6:
        out = b
    out = out / np.linalg.norm(out)
    goal = base + max(p.leave_distance, float(np.linalg.norm(hip - base)) + 0.3) * out
    with plan.phase("near_place"):
        plan.wait(stay)
    with plan.phase("leave"):
        if posture != Posture():
            plan.pose_to(Posture(), p.stand_up)
        if p.turn_away:
            plan.turn_to(math.atan2(out[1], out[0]), 1.2)
            plan.walk_to(goal, leave_speed)
        else:
            plan.walk_to(goal, leave_speed, heading=plan.facing(base, goal))
    with plan.phase("away"):
        plan.wait(p.away)
    return plan.render(SKELETON_RATE_HZ)


@dataclass(frozen=True)
class OutOfReach(ScenarioParams):
    """Stand far from the robot (thesis 6.3.4, scenario 1, figure 6.17: the undisturbed run).

    The person stands ``distance`` (±0.2 m) from the base on a bearing within ±30° of +x, facing
    the robot, idling for ``duration`` s.
    Phases: out_of_reach.
    """

    distance: float = 2.6
    bearing_deg: float | None = None
    duration: float = 20.0

    def check(self) -> None:
        if self.distance < 0.5 or self.duration <= 0:
            raise ValueError("need distance >= 0.5 and duration > 0")


def _out_of_reach(p: OutOfReach, rng: np.random.Generator) -> Motion:
    body, v = _start(p, rng)
    bearing = _bearing(p, v, 30.0)
    dist = v.abs(p.distance, 0.2)
    base = np.asarray(p.base_xy)
    plan = MotionPlan(
        body,
        base + dist * _unit2(bearing),
        bearing + math.pi,
        floor_z=p.floor_z,
        rng=rng,
        idle_amplitude=p.idle_amplitude,
    )
    with plan.phase("out_of_reach"):
        plan.wait(p.duration)
    return plan.render(SKELETON_RATE_HZ)


# --------------------------------------------------------------------------------------------
# Registry


@dataclass(frozen=True)
class Scenario:
    """A named scenario: its default parameters and the generator that renders it."""

    name: str
    defaults: ScenarioParams
    generate: Callable[[Any, np.random.Generator], Motion]

    @property
    def description(self) -> str:
        """The parameters class's docstring: what the person does, with the key numbers."""
        return (type(self.defaults).__doc__ or "").strip()

    @property
    def param_names(self) -> tuple[str, ...]:
        return tuple(f.name for f in fields(self.defaults))

    def params(self, **overrides: Any) -> ScenarioParams:
        """The defaults with ``overrides``; unknown names raise ``ValueError``."""
        valid = self.param_names
        for key in overrides:
            if key not in valid:
                hint = did_you_mean(key, valid)
                raise ValueError(
                    f"unknown parameter {key!r} for scenario {self.name!r}{hint}; "
                    f"valid parameters: {', '.join(valid)}"
                )
        return dataclasses.replace(self.defaults, **overrides)

    def render(self, seed: int | None = None, **overrides: Any) -> Motion:
        return self.generate(self.params(**overrides), np.random.default_rng(seed))


SCENARIOS: dict[str, Scenario] = {
    s.name: s
    for s in (
        Scenario("approach_stay_leave", ApproachStayLeave(), _approach_stay_leave),
        Scenario("arm_body_head", ArmBodyHead(), _arm_body_head),
        Scenario("beside_path", BesidePath(), _beside_path),
        Scenario("at_place_then_leave", AtPlaceThenLeave(), _at_place_then_leave),
        Scenario("out_of_reach", OutOfReach(), _out_of_reach),
    )
}


def list_scenarios() -> list[str]:
    """Names of the scripted scenarios."""
    return list(SCENARIOS)


def get_scenario(name: str) -> Scenario:
    """The scenario called ``name``; an unknown name raises ``ValueError`` listing them."""
    if not isinstance(name, str) or name not in SCENARIOS:
        hint = did_you_mean(str(name), SCENARIOS, parens=False)
        raise ValueError(
            f"unknown scripted scenario {name!r}{hint} (scenarios: {', '.join(SCENARIOS)})"
        )
    return SCENARIOS[name]


class ScriptedHuman(ArrayHuman):
    """A scripted person replayed as a 30 Hz stream (see :data:`SCENARIOS`).

    Args:
        scenario: a name from :func:`list_scenarios`.
        seed: seeds the stream of episodes: the frames built here equal those of ``reset(seed)``.
        **params: overrides of the scenario's parameters (``SCENARIOS[name].param_names``).

    :meth:`reset` with a seed rebuilds exactly that episode; without one it draws the next
    episode from the stream (a different person, reproducible from the constructor's seed).
    After :attr:`duration` the person holds the last pose.
    """

    def __init__(self, scenario: str, seed: int | None = None, **params: Any) -> None:
        self._scenario = get_scenario(scenario)
        self.params = self._scenario.params(**params)
        self._motion = self._build(seed)
        super().__init__(self._motion.frames, rate_hz=self._motion.rate_hz)

    def _build(self, seed: int | None) -> Motion:
        if seed is not None:
            if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
                raise ValueError(f"seed must be a non-negative integer or None; got {seed!r}")
            self._stream = np.random.default_rng(int(seed))
        elif not hasattr(self, "_stream"):
            self._stream = np.random.default_rng()
        self.episode_seed = int(self._stream.integers(2**63 - 1))
        return self._scenario.generate(self.params, np.random.default_rng(self.episode_seed))

    def reset(self, seed: int | None = None) -> None:
        """Regenerate the frames: the episode of ``seed``, or the stream's next one."""
        self._motion = self._build(seed)
        self._set_frames(self._motion.frames, None)

    @property
    def duration(self) -> float:
        """Seconds of scripted motion; the person holds the last pose afterwards."""
        return (self.n_frames - 1) / self.rate_hz

    @property
    def scenario(self) -> str:
        return self._scenario.name

    @property
    def body(self) -> BodyShape:
        """The body of the current episode."""
        return self._motion.body

    @property
    def phases(self) -> list[tuple[str, float, float]]:
        """``(name, t_start, t_end)`` of the current episode's phases, in seconds."""
        return list(self._motion.phases)

    def phase_at(self, t: float) -> str | None:
        """Name of the phase at ``t`` (None after the last one)."""
        for name, t0, t1 in self._motion.phases:
            if t0 <= t < t1:
                return name
        return None

    def __repr__(self) -> str:
        return f"ScriptedHuman({self.scenario!r}, episode_seed={self.episode_seed}, duration={self.duration:.1f} s)"
