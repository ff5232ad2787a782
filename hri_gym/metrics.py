"""Per-step and per-episode safety and task metrics, measured on the true current human pose."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from hri_gym.geometry import pose_region_distances
from hri_gym.humans.skeleton import REGIONS

#: Depth (m) inside a safe distance from which time counts as "deep" in the summary.
DEEP = 0.02

#: Robot points the metrics (and the safety filter) can measure; each is a site ``<name>_site``.
ENTITY_NAMES: tuple[str, ...] = ("ee", "hand", "joint7", "joint6", "joint5")


def check_d_safe(d_safe: Mapping[str, float] | None, defaults: Mapping[str, float]) -> dict[str, float]:
    """Validated safe distances per region (metres); regions left out keep ``defaults``.

    Raises:
        ValueError: for an unknown region or a negative or non-finite distance.
    """
    out = {r: float(defaults[r]) for r in REGIONS}
    if d_safe is None:
        return out
    if not isinstance(d_safe, Mapping):
        raise ValueError(f"d_safe must be a dict region -> metres with regions {REGIONS}; got {d_safe!r}")
    for region, value in d_safe.items():
        if region not in REGIONS:
            raise ValueError(f"d_safe has unknown region {region!r}; the regions are {REGIONS}")
        try:
            v = float(value)
        except (TypeError, ValueError):
            raise ValueError(f"d_safe[{region!r}] must be a number of metres; got {value!r}") from None
        if not math.isfinite(v) or v < 0:
            raise ValueError(f"d_safe[{region!r}] must be finite and >= 0 metres; got {value!r}")
        out[region] = v
    return out


def check_entities(entities: tuple[str, ...] | list[str]) -> tuple[str, ...]:
    """Validated robot entity names: :data:`ENTITY_NAMES` or a body of the Panda MJCF
    (``"panda_<...>"``, e.g. ``"panda_link4"``); at least one, no repeats."""
    ents = tuple(entities)
    if not ents:
        raise ValueError(f"entities must name at least one robot point of {ENTITY_NAMES}")
    for e in ents:
        if not isinstance(e, str) or not (e in ENTITY_NAMES or e.startswith("panda_")):
            raise ValueError(
                f"unknown robot entity {e!r}; choose from {ENTITY_NAMES} or a Panda body such as 'panda_link4'"
            )
    if len(set(ents)) != len(ents):
        raise ValueError(f"entities must not repeat; got {ents}")
    return ents


@dataclass(frozen=True)
class EpisodeSummary:
    """Safety over one episode.

    Attributes:
        steps: policy steps measured.
        duration: seconds.
        min_distance: region -> smallest distance (m) over the episode.
        time_unsafe: region -> seconds spent closer than the region's safe distance.
        time_unsafe_deep: region -> seconds spent more than :data:`DEEP` inside it (a VFI
            converges onto the boundary from inside, so strict time inside overstates it).
        max_violation: region -> largest ``d_safe - distance`` (m), 0 when never violated.
        cost_rate: fraction of steps with cost 1.
        collision_steps: policy steps with a robot-human contact.
    """

    steps: int
    duration: float
    min_distance: dict[str, float]
    time_unsafe: dict[str, float]
    time_unsafe_deep: dict[str, float]
    max_violation: dict[str, float]
    cost_rate: float
    collision_steps: int

    def as_row(self) -> dict[str, float]:
        row: dict[str, float] = {"steps": self.steps, "duration_s": self.duration}
        for r in REGIONS:
            row[f"min_distance_{r}"] = self.min_distance[r]
            row[f"time_unsafe_{r}"] = self.time_unsafe[r]
            row[f"time_unsafe_deep_{r}"] = self.time_unsafe_deep[r]
            row[f"max_violation_{r}"] = self.max_violation[r]
        row["cost_rate"] = self.cost_rate
        row["collision_steps"] = self.collision_steps
        return row


class SafetyMetrics:
    """Distances from robot points to the person's regions, their costs, and an episode summary.

    A region whose safe distance is 0 still reports its distance but never costs.
    """

    def __init__(self, entities: tuple[str, ...] | list[str], d_safe: Mapping[str, float]) -> None:
        self.entities = check_entities(entities)
        self.d_safe = {r: float(d_safe[r]) for r in REGIONS}
        self._d_safe_arr = np.array([self.d_safe[r] for r in REGIONS])
        self.reset()

    def reset(self) -> None:
        self._steps = 0
        self._min = np.full(len(REGIONS), np.inf)
        self._unsafe_steps = np.zeros(len(REGIONS), dtype=int)
        self._deep_steps = np.zeros(len(REGIONS), dtype=int)
        self._max_violation = np.zeros(len(REGIONS))
        self._cost_steps = 0
        self._collision_steps = 0
        self._t0: float | None = None
        self._t_last = 0.0
        self._dt = 0.0
        self._prev_points: np.ndarray | None = None
        self._prev_time: float | None = None

    def update(
        self, points: np.ndarray, human: np.ndarray, collision: bool, time: float | None = None
    ) -> dict[str, Any]:
        """Measure one step.

        Args:
            points: ``(E, 3)`` robot entity positions in ``entities`` order (m).
            human: ``(9, 3)`` true current human pose (m).
            collision: whether the robot touched the person during the step.
            time: simulation time (s), for the summary's durations.

        Returns:
            The step's ``info`` terms: ``distance``, ``distance_per_entity``, ``d_safe``,
            ``cost``, ``cost_<region>``, ``collision``, and the robot's own motion since the
            previous call (0 on the first call after :meth:`reset`, or without ``time``):
            ``entity_speed`` (entity -> m/s) and ``robot_closing_speed`` (entity -> region ->
            m/s: how fast the entity's own motion shrank its distance to the region, the person
            held at this step's pose, so a person walking into a still robot gives 0).
        """
        per_entity, speed, closing = self._distances_and_motion(points, human, time)
        dist = per_entity.min(axis=0)
        unsafe = (dist < self._d_safe_arr) & (self._d_safe_arr > 0)
        cost = float(unsafe.any() or collision)
        if time is not None:
            if self._t0 is None:
                self._t0 = time
            elif self._steps:
                self._dt = time - self._t_last
            self._t_last = time
        self._steps += 1
        self._min = np.minimum(self._min, dist)
        self._unsafe_steps += unsafe
        self._deep_steps += (dist < self._d_safe_arr - DEEP) & (self._d_safe_arr > 0)
        self._max_violation = np.maximum(self._max_violation, np.where(self._d_safe_arr > 0, self._d_safe_arr - dist, 0.0))
        self._cost_steps += int(cost)
        self._collision_steps += int(collision)
        info: dict[str, Any] = {
            "distance": {r: float(dist[i]) for i, r in enumerate(REGIONS)},
            "distance_per_entity": {
                e: {r: float(per_entity[k, i]) for i, r in enumerate(REGIONS)}
                for k, e in enumerate(self.entities)
            },
            "d_safe": dict(self.d_safe),
            "cost": cost,
            "collision": bool(collision),
            "entity_speed": {e: float(speed[k]) for k, e in enumerate(self.entities)},
            "robot_closing_speed": {
                e: {r: float(closing[k, i]) for i, r in enumerate(REGIONS)}
                for k, e in enumerate(self.entities)
            },
        }
        for i, r in enumerate(REGIONS):
            info[f"cost_{r}"] = float(unsafe[i])
        return info

    def _distances_and_motion(
        self, points: np.ndarray, human: np.ndarray, time: float | None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(E, 3)`` distances per entity and region, ``(E,)`` entity speeds and ``(E, 3)``
        robot-caused closing speeds (m/s) since the last call: one compiled pass over this
        step's points and, for the closing speeds, the previous step's (both against this
        step's person: only the robot moved)."""
        pts = np.array(points, dtype=float)
        n = len(pts)
        prev, t_prev = self._prev_points, self._prev_time
        moved = prev is not None and t_prev is not None and time is not None and time > t_prev
        self._prev_points, self._prev_time = pts, time
        if not moved:
            return pose_region_distances(pts, human), np.zeros(n), np.zeros((n, len(REGIONS)))
        assert prev is not None and t_prev is not None and time is not None
        both = pose_region_distances(np.concatenate((pts, prev)), human)
        per_entity = both[:n]
        dt = time - t_prev
        speed = np.linalg.norm(pts - prev, axis=1) / dt
        closing = (both[n:] - per_entity) / dt
        return per_entity, speed, closing

    def summary(self) -> EpisodeSummary:
        dt = self._dt
        return EpisodeSummary(
            steps=self._steps,
            duration=(self._t_last - self._t0) if self._t0 is not None else 0.0,
            min_distance={r: float(self._min[i]) for i, r in enumerate(REGIONS)},
            time_unsafe={r: float(self._unsafe_steps[i] * dt) for i, r in enumerate(REGIONS)},
            time_unsafe_deep={r: float(self._deep_steps[i] * dt) for i, r in enumerate(REGIONS)},
            max_violation={r: float(max(self._max_violation[i], 0.0)) for i, r in enumerate(REGIONS)},
            cost_rate=self._cost_steps / max(self._steps, 1),
            collision_steps=self._collision_steps,
        )
