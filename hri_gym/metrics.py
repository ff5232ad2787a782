"""Per-step and per-episode safety and task metrics, measured on the true current human pose."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numba
import numpy as np

from hri_gym.constants import DEEP, ENTITY_NAMES, REGIONS
from hri_gym.geometry import pose_region_distances
from hri_gym.geometry.kernels import _pose_distance_kernel
from hri_gym.geometry.primitives import (
    _SLOT_A,
    _SLOT_B,
    _SLOT_USED,
    _TORSO_REGION,
    _TRI_A,
    _TRI_B,
    _TRI_C,
)
from hri_gym.humans.skeleton import N_JOINTS
from hri_gym.validation import check_d_safe, check_entities

# DEEP, ENTITY_NAMES and the checks live in hri_gym.constants and hri_gym.validation since issue
# 17; re-exported for code that imported them from here.
__all__ = ["DEEP", "ENTITY_NAMES", "EpisodeSummary", "SafetyMetrics", "check_d_safe", "check_entities"]

#: The three regions (DESIGN.md), unpacked for the step's dict displays, and their cost keys.
_R0, _R1, _R2 = REGIONS
_COST_KEYS = tuple(f"cost_{r}" for r in REGIONS)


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


class SafetyMetrics:
    """Distances from robot points to the person's regions, their costs, and an episode summary.

    A region whose safe distance is 0 still reports its distance but never costs.
    """

    def __init__(self, entities: tuple[str, ...] | list[str], d_safe: Mapping[str, float]) -> None:
        self.entities = check_entities(entities)
        self.d_safe = {r: float(d_safe[r]) for r in REGIONS}
        self._d_safe_arr = np.array([self.d_safe[r] for r in REGIONS])
        n, r = len(self.entities), len(REGIONS)
        # update()'s outputs, written in place each step and read out as lists.
        self._buffers = (np.empty((n, r)), np.empty((n, r)), np.empty(n), np.empty((n, r)), np.empty(r), np.empty(r))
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
        pts = np.array(points, dtype=float)  # this step's points, the next step's previous ones
        n = len(self.entities)
        if pts.shape != (n, 3):
            raise ValueError(f"points must have shape ({n}, 3), one row per entity {self.entities}; got {pts.shape}")
        return self.update_owned(pts, human, collision, time)

    def update_owned(
        self, points: np.ndarray, human: np.ndarray, collision: bool, time: float | None = None
    ) -> dict[str, Any]:
        """:meth:`update` for a caller that hands over a ``points`` array it made for the
        purpose (the env, every step: a new ``(E, 3)`` float64 array, kept as the next step's
        previous points), without copying and checking it again; ``human`` is checked."""
        pts = points
        h = human if type(human) is np.ndarray and human.dtype == np.float64 else np.asarray(human, dtype=float)
        if h.shape != (N_JOINTS, 3):  # the compiled pass reads 9 joints
            raise ValueError(f"human must have shape ({N_JOINTS}, 3); got {h.shape}")
        prev, t_prev = self._prev_points, self._prev_time
        dt = time - t_prev if time is not None and t_prev is not None else 0.0
        moved = prev is not None and dt > 0.0
        self._prev_points, self._prev_time = pts, time
        per_entity, prev_dist, speed, closing, dist, unsafe = self._buffers  # read out as lists below
        # Distances, the robot's own motion since the last step, and the episode's running
        # minimum, steps inside (and deep inside) and worst violation: one compiled pass
        # (_measure_reference is the plain version); it declines a pose with a lost joint.
        any_unsafe: bool | int = _measure(
            pts, pts if prev is None else prev, moved, dt if moved else 1.0, h, self._d_safe_arr, DEEP,
            per_entity, prev_dist, speed, closing, dist, unsafe, self._min, self._unsafe_steps, self._deep_steps,
            self._max_violation,
        )
        if any_unsafe < 0:  # SkeletonObstacle's missing regions
            per_entity, speed, closing = _motion_reference(pts, prev, t_prev, time, moved, h)
            any_unsafe = _accumulate(
                per_entity, self._d_safe_arr, DEEP, dist, unsafe, self._min, self._unsafe_steps, self._deep_steps,
                self._max_violation,
            )
        cost = float(any_unsafe or collision)
        if time is not None:
            if self._t0 is None:
                self._t0 = time
            elif self._steps:
                self._dt = time - self._t_last
            self._t_last = time
        self._steps += 1
        self._cost_steps += int(cost)
        self._collision_steps += int(collision)
        return self._step_terms(per_entity, speed, closing, dist, unsafe, cost, bool(collision))

    def _step_terms(
        self, per_entity: np.ndarray, speed: np.ndarray, closing: np.ndarray, dist: np.ndarray, unsafe: np.ndarray,
        cost: float, collision: bool,
    ) -> dict[str, Any]:
        """The step's ``info`` terms from the measured arrays (rows in the entities' order)."""
        # Dict displays of the three regions: dict(zip(REGIONS, ...)) costs 4x as much, per
        # step and entity.
        entities = self.entities
        d = dist.tolist()
        u = unsafe.tolist()
        info: dict[str, Any] = {
            "distance": {_R0: d[0], _R1: d[1], _R2: d[2]},
            "distance_per_entity": dict(zip(entities, [{_R0: a, _R1: b, _R2: c} for a, b, c in per_entity.tolist()], strict=True)),
            "d_safe": self.d_safe.copy(),
            "cost": cost,
            "collision": collision,
            "entity_speed": dict(zip(entities, speed.tolist(), strict=True)),
            "robot_closing_speed": dict(zip(entities, [{_R0: a, _R1: b, _R2: c} for a, b, c in closing.tolist()], strict=True)),
            _COST_KEYS[0]: u[0],
            _COST_KEYS[1]: u[1],
            _COST_KEYS[2]: u[2],
        }
        return info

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


def _motion_reference(
    pts: np.ndarray, prev: np.ndarray | None, t_prev: float | None, time: float | None, moved: bool, human: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(E, 3)`` distances per entity and region, ``(E,)`` entity speeds and ``(E, 3)``
    robot-caused closing speeds (m/s) since the last step, in numpy: this step's points and,
    for the closing speeds, the previous step's, both against this step's person (only the
    robot moved). Zero motion where not ``moved``."""
    n = len(pts)
    if not moved:
        return pose_region_distances(pts, human), np.zeros(n), np.zeros((n, len(REGIONS)))
    assert prev is not None and t_prev is not None and time is not None
    both = pose_region_distances(np.concatenate((pts, prev)), human)
    per_entity = both[:n]
    dt = time - t_prev
    step = pts - prev
    speed = np.sqrt((step * step).sum(axis=1)) / dt  # np.linalg.norm(axis=1), without its overhead
    closing = (both[n:] - per_entity) / dt
    return per_entity, speed, closing


def _measure_reference(
    pts: np.ndarray, prev: np.ndarray | None, t_prev: float | None, time: float | None, moved: bool, human: np.ndarray,
    d_safe: np.ndarray, deep: float, minimum: np.ndarray, unsafe_steps: np.ndarray, deep_steps: np.ndarray,
    max_violation: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`_measure` in numpy: ``(per_entity, speed, closing, dist, unsafe)``."""
    per_entity, speed, closing = _motion_reference(pts, prev, t_prev, time, moved, human)
    dist, unsafe = _accumulate_reference(per_entity, d_safe, deep, minimum, unsafe_steps, deep_steps, max_violation)
    return per_entity, speed, closing, dist, unsafe


@numba.njit(cache=True, nogil=True)
def _measure(  # pragma: no cover - compiled; held to _measure_reference by the tests
    pts, prev, moved, dt, human, d_safe, deep, per_entity, prev_dist, speed, closing, dist, unsafe, minimum,
    unsafe_steps, deep_steps, max_violation,
):
    """One step of :meth:`SafetyMetrics.update`: the distances, the robot's own motion (zero
    where not ``moved``) and the episode bookkeeping; whether any region costs, or -1 (and
    nothing written) for a pose with a non-finite joint. pose_region_distances' tables are
    globals (compiled in as constants; each array argument costs ~0.1 us a call)."""
    for j in range(human.shape[0]):
        for c in range(3):
            if not math.isfinite(human[j, c]):
                return -1
    _pose_distance_kernel(pts, human, _SLOT_A, _SLOT_B, _SLOT_USED, _TRI_A, _TRI_B, _TRI_C, _TORSO_REGION, per_entity)
    if moved:
        _pose_distance_kernel(prev, human, _SLOT_A, _SLOT_B, _SLOT_USED, _TRI_A, _TRI_B, _TRI_C, _TORSO_REGION, prev_dist)
    for e in range(pts.shape[0]):
        if moved:
            sx, sy, sz = pts[e, 0] - prev[e, 0], pts[e, 1] - prev[e, 1], pts[e, 2] - prev[e, 2]
            speed[e] = math.sqrt(sx * sx + sy * sy + sz * sz) / dt
        else:
            speed[e] = 0.0
        for r in range(per_entity.shape[1]):
            closing[e, r] = (prev_dist[e, r] - per_entity[e, r]) / dt if moved else 0.0
    return 1 if _accumulate(per_entity, d_safe, deep, dist, unsafe, minimum, unsafe_steps, deep_steps, max_violation) else 0


def _accumulate_reference(
    per_entity: np.ndarray, d_safe: np.ndarray, deep: float, minimum: np.ndarray, unsafe_steps: np.ndarray,
    deep_steps: np.ndarray, max_violation: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """One step of :meth:`SafetyMetrics.update`'s bookkeeping in numpy (the arrays in place):
    ``(dist, unsafe)``, the ``(3,)`` closest distance per region and 1.0 where it costs."""
    dist = per_entity.min(axis=0)
    guarded = d_safe > 0
    unsafe = (dist < d_safe) & guarded
    minimum[:] = np.minimum(minimum, dist)
    unsafe_steps += unsafe
    deep_steps += (dist < d_safe - deep) & guarded
    max_violation[:] = np.maximum(max_violation, np.where(guarded, d_safe - dist, 0.0))
    return dist, unsafe.astype(float)


@numba.njit(cache=True, nogil=True)
def _accumulate(  # pragma: no cover - compiled; held to _accumulate_reference by the tests
    per_entity, d_safe, deep, dist, unsafe, minimum, unsafe_steps, deep_steps, max_violation
):
    any_unsafe = False
    for r in range(d_safe.shape[0]):
        v = per_entity[0, r]
        for e in range(1, per_entity.shape[0]):
            v = _minimum(v, per_entity[e, r])
        dist[r] = v
        guarded = d_safe[r] > 0
        inside = v < d_safe[r] and guarded
        unsafe[r] = 1.0 if inside else 0.0
        any_unsafe = any_unsafe or inside
        minimum[r] = _minimum(minimum[r], v)
        unsafe_steps[r] += 1 if inside else 0
        deep_steps[r] += 1 if (v < d_safe[r] - deep and guarded) else 0
        max_violation[r] = _maximum(max_violation[r], d_safe[r] - v if guarded else 0.0)
    return any_unsafe


@numba.njit(cache=True, nogil=True, inline="always")
def _minimum(a, b):  # pragma: no cover - compiled; np.minimum: NaN wins
    if a != a or b != b:
        return np.nan
    return a if a <= b else b


@numba.njit(cache=True, nogil=True, inline="always")
def _maximum(a, b):  # pragma: no cover - compiled; np.maximum: NaN wins
    if a != a or b != b:
        return np.nan
    return a if a >= b else b
