"""Per-episode metrics of the benchmark suite, computed from per-step rows of the true human pose.

Everything here is plain numpy on a :class:`Trajectory` (one sample per policy step, the reset
first), so the metrics can be checked on hand-made trajectories with known answers. A sample
holds for one step: time inside a safe distance is ``(samples inside) * dt``.

Definitions (per region ``r`` with ``d_safe[r] > 0``; distances are the smallest over the robot
entities unless the name says ``<entity>``):

- ``min_distance_<r>`` (m); ``time_inside_<r>`` (s) and ``frac_inside_<r>``: samples closer than
  ``d_safe[r]`` (strictly: a VFI converges onto the boundary, so a robot that holds the boundary
  sits a hair inside it); ``time_deep_<r>`` (s): samples more than :data:`DEEP` inside;
  ``deepest_<r>`` (m): largest ``d_safe - d`` (0 if never inside);
  ``events_<r>``: intrusions, runs of consecutive samples more than :data:`DEEP` inside (a start
  inside counts); ``recover_mean_<r>`` / ``recover_max_<r>`` (s): length of those runs, the time
  from entering to leaving the deep zone (NaN without events).
- ``*_any``: the same over "inside any active region".
- ``min_distance_<entity>_<r>``, ``time_inside_<entity>_<r>``: per robot entity.
- ``collision_steps``, ``collision_events``.
- Speed-aware safety (ISO/TS 15066's speed and separation monitoring draws the line between a
  robot that moves into a person and a person who walks into a robot that stands still; a
  robot point counts as moving above :data:`MOVING_SPEED`): ``time_inside_moving_any`` (s):
  samples inside any active region's safe distance while the robot point closest to the
  person (the entity with the smallest margin ``d - d_safe`` over the active regions) moves
  faster than :data:`MOVING_SPEED`; ``moving_contact_steps``: contact steps whose fastest
  contacting robot body (the speed at its geom's centre) moves faster than :data:`MOVING_SPEED`;
  ``closing_speed_max_inside`` (m/s): the largest speed at which that closest point's own motion
  shrinks its distance to its most critical region (the person held still over the step), over
  the samples inside; 0 when never inside or only ever receding. Without the speeds in the
  trajectory (hand-made ones) they are NaN.
- Forecast error (:func:`forecast_metrics`, rows with a predictor only): ``forecast_ade`` (m,
  joint and horizon mean of the distance from the forecast to the true pose),
  ``forecast_err_0.5s`` / ``forecast_err_1s`` / ``forecast_fde`` (m, at 0.5 s, 1 s and the
  horizon's end), ``forecast_coverage`` (fraction of true joints within ``2 * point_sigma`` of
  the forecast; 0 for a predictor with sigma 0), ``forecasts_scored``.
- ``jerk_rms`` (m/s^3): RMS of the end-effector's third finite difference / dt^3.
- ``region_changes_per_s``: changes of the most critical region (smallest ``d - d_safe`` over
  the active regions) between consecutive samples while it is *engaged* (its margin below
  :data:`ENGAGED` m), per second of episode: the thesis's "jitter" (6.3.2).
- ``stop_fraction``: stopped control ticks / all ticks; ``stop_time`` (s); ``stop_events``:
  runs of steps with a stopped tick; ``stop_reasons``: ``"reason:steps;..."``.
- ``relax_fraction``: control ticks sent from the VFI filter's relaxed problem (its hard QP
  had no solution; ``on_infeasible="relax"``) / all ticks.
- ``target_error_mean`` / ``target_error_final`` (m); ``cycles`` (places completed),
  ``cycle_time`` (s, mean time between places, the first from the start; NaN without places),
  ``path_length`` (m, end-effector), ``waiting_time`` (s: slower than :data:`WAIT_SPEED` while
  farther than :data:`WAIT_DISTANCE` from the task's target).
- ``mean_speed`` (m/s): ``path_length`` / duration; ``success`` (0 or 1): pick-and-place: at
  least one cube placed; otherwise: the end-effector ends within :data:`SUCCESS_DISTANCE` of
  its target.
- compute (:data:`COMPUTE_COLUMNS`, wall-clock, not deterministic): ``solve_us_per_tick``,
  ``step_us_per_tick``, ``predictor_ms_per_call``, ``predictor_us_per_tick``, ``realtime_factor``.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from hri_gym import constants
from hri_gym.constants import DEEP, REGIONS

#: A critical region counts for jitter only while its margin is below this (m).
ENGAGED = 0.1
#: Waiting: end-effector slower than this (m/s) ...
WAIT_SPEED = 0.02
#: ... while farther than this from its target (m).
WAIT_DISTANCE = 0.05

#: A robot point faster than this (m/s) counts as moving (speed-aware metrics).
MOVING_SPEED = 0.05

#: A static-target episode succeeds when it ends this close to the target (m).
SUCCESS_DISTANCE = constants.SUCCESS_DISTANCE

#: Wall-clock columns: excluded from determinism checks.
COMPUTE_COLUMNS: tuple[str, ...] = (
    "solve_us_per_tick",
    "step_us_per_tick",
    "predictor_ms_per_call",
    "predictor_us_per_tick",
    "realtime_factor",
    "wall_s",
)


@dataclass
class Trajectory:
    """One episode, one sample per policy step (the reset first).

    Attributes:
        time: ``(T,)`` s.
        distance: ``(T, E, 3)`` true distance from each robot entity to each region (m).
        d_safe: region -> safe distance (m); 0 switches the region off.
        entities: the ``E`` robot entity names.
        ee: ``(T, 3)`` end-effector position (m).
        collision: ``(T,)`` robot-human contact during the step.
        stopped_ticks, ticks: ``(T,)`` control ticks stopped / run in the step (0 without filter).
        relaxed_ticks: ``(T,)`` control ticks sent from the relaxed problem, or None.
        reasons: per step, the stop reasons seen.
        target_error: ``(T,)`` m, or None.
        places: ``(T,)`` places completed so far (pick-and-place), or None.
        solve_time: total QP solve time (s); step_wall: total wall time of the steps (s).
        predictor_time: total predictor time (s); predictor_calls: how many forecasts.
        entity_speed: ``(T, E)`` speed (m/s) of each robot entity over the step, or None.
        closing_speed: ``(T, E, 3)`` rate (m/s) at which each entity's own motion shrank its
            distance to each region over the step (positive: approaching), or None.
        contact_speed: ``(T,)`` speed (m/s) of the fastest robot body in contact (0 without
            contact), or None.
    """

    time: np.ndarray
    distance: np.ndarray
    d_safe: Mapping[str, float]
    entities: Sequence[str] = ("ee",)
    ee: np.ndarray | None = None
    collision: np.ndarray | None = None
    stopped_ticks: np.ndarray | None = None
    ticks: np.ndarray | None = None
    relaxed_ticks: np.ndarray | None = None
    reasons: list[list[str]] = field(default_factory=list)
    target_error: np.ndarray | None = None
    places: np.ndarray | None = None
    solve_time: float = 0.0
    step_wall: float = 0.0
    predictor_time: float = 0.0
    predictor_calls: int = 0
    entity_speed: np.ndarray | None = None
    closing_speed: np.ndarray | None = None
    contact_speed: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.time = np.asarray(self.time, dtype=float)
        self.distance = np.asarray(self.distance, dtype=float)
        t = len(self.time)
        if self.distance.ndim == 2:  # (T, 3): one entity
            self.distance = self.distance[:, None, :]
        if self.distance.shape != (t, len(self.entities), len(REGIONS)):
            raise ValueError(
                f"distance must have shape (T={t}, E={len(self.entities)}, 3); got {self.distance.shape}"
            )
        e = len(self.entities)
        for name, shape in (("entity_speed", (t, e)), ("closing_speed", (t, e, len(REGIONS))),
                            ("contact_speed", (t,))):
            value = getattr(self, name)
            if value is not None:
                value = np.asarray(value, dtype=float)
                if value.shape != shape:
                    raise ValueError(f"{name} must have shape {shape}; got {value.shape}")
                setattr(self, name, value)
        unknown = set(self.d_safe) - set(REGIONS)
        if unknown:
            raise ValueError(f"d_safe has unknown regions {sorted(unknown)}; regions are {REGIONS}")


def _runs(mask: np.ndarray) -> list[int]:
    """Lengths (samples) of the runs of True in ``mask``."""
    m = np.concatenate(([False], np.asarray(mask, dtype=bool), [False]))
    d = np.diff(m.astype(np.int8))
    starts, ends = np.flatnonzero(d == 1), np.flatnonzero(d == -1)
    return (ends - starts).tolist()


def sample_dt(time: np.ndarray) -> float:
    """The step (s) of a uniformly sampled time axis (0 for fewer than two samples)."""
    return float(np.median(np.diff(time))) if len(time) > 1 else 0.0


def _intrusion(
    inside: np.ndarray, deep: np.ndarray, dt: float, suffix: str, out: dict[str, float]
) -> None:
    runs = _runs(deep)
    out[f"time_inside_{suffix}"] = float(inside.sum() * dt)
    out[f"frac_inside_{suffix}"] = float(inside.mean()) if len(inside) else 0.0
    out[f"time_deep_{suffix}"] = float(deep.sum() * dt)
    out[f"events_{suffix}"] = float(len(runs))
    out[f"recover_mean_{suffix}"] = float(np.mean(runs) * dt) if runs else float("nan")
    out[f"recover_max_{suffix}"] = float(np.max(runs) * dt) if runs else float("nan")


def jerk_rms(ee: np.ndarray, dt: float) -> float:
    """RMS (m/s^3) of the third finite difference of ``(T, 3)`` positions sampled every ``dt``."""
    ee = np.asarray(ee, dtype=float)
    if len(ee) < 4 or dt <= 0:
        return float("nan")
    jerk = np.diff(ee, n=3, axis=0) / dt**3
    return float(np.sqrt(np.mean(np.sum(jerk**2, axis=1))))


def region_changes_per_s(
    distance: np.ndarray, d_safe: Mapping[str, float], duration: float
) -> float:
    """Changes of the most critical active region per second while it is engaged."""
    active = np.array([d_safe.get(r, 0.0) > 0 for r in REGIONS])
    if active.sum() < 2 or duration <= 0:
        return 0.0
    d_arr = np.array([d_safe.get(r, 0.0) for r in REGIONS])
    margin = distance.min(axis=1) - d_arr  # (T, 3)
    margin = np.where(active, margin, np.inf)
    closest = margin.argmin(axis=1)
    engaged = margin.min(axis=1) < ENGAGED
    both = engaged[1:] & engaged[:-1]
    changes = (closest[1:] != closest[:-1]) & both
    return float(changes.sum() / duration)


def speed_metrics(traj: Trajectory, col: np.ndarray) -> dict[str, float]:
    """``time_inside_moving_any``, ``moving_contact_steps``, ``closing_speed_max_inside``."""
    t = len(traj.time)
    d_arr = np.array([traj.d_safe.get(r, 0.0) for r in REGIONS])
    active = d_arr > 0
    out = {"time_inside_moving_any": float("nan"), "closing_speed_max_inside": float("nan")}
    if traj.entity_speed is not None and active.any() and t:
        margin = np.where(active, traj.distance - d_arr, np.inf)  # (T, E, 3)
        flat = margin.reshape(t, -1).argmin(axis=1)
        k, r = np.unravel_index(flat, margin.shape[1:])  # closest entity and its critical region
        rows = np.arange(t)
        inside = margin[rows, k, r] < 0
        moving = traj.entity_speed[rows, k] > MOVING_SPEED
        out["time_inside_moving_any"] = float((inside & moving).sum() * sample_dt(traj.time))
        if traj.closing_speed is not None:
            closing = traj.closing_speed[rows, k, r][inside]
            out["closing_speed_max_inside"] = float(max(0.0, closing.max())) if len(closing) else 0.0
    elif not active.any():
        out = {"time_inside_moving_any": 0.0, "closing_speed_max_inside": 0.0}
    out["moving_contact_steps"] = (
        float((col & (traj.contact_speed > MOVING_SPEED)).sum())
        if traj.contact_speed is not None
        else float("nan")
    )
    return out


def forecast_metrics(error: np.ndarray, inside: np.ndarray, rate_hz: float) -> dict[str, float]:
    """Forecast error columns from ``error (N, H)`` (m, joint mean per forecast and frame ahead)
    and ``inside (N, H)`` (fraction of joints within 2 sigma); NaN without scored forecasts."""
    n, h = error.shape
    nan = float("nan")
    if n == 0 or h == 0:
        return {"forecast_ade": nan, "forecast_err_0.5s": nan, "forecast_err_1s": nan,
                "forecast_fde": nan, "forecast_coverage": nan, "forecasts_scored": 0.0}

    def at(seconds: float) -> float:
        k = min(max(round(seconds * rate_hz) - 1, 0), h - 1)  # frame k is (k + 1) / rate ahead
        return float(error[:, k].mean())

    return {
        "forecast_ade": float(error.mean()),
        "forecast_err_0.5s": at(0.5),
        "forecast_err_1s": at(1.0),
        "forecast_fde": float(error[:, -1].mean()),
        "forecast_coverage": float(inside.mean()),
        "forecasts_scored": float(n),
    }


def compute(traj: Trajectory) -> dict[str, float | str]:
    """All per-episode metrics of ``traj`` (see the module docstring)."""
    out: dict[str, float | str] = {}
    t = traj.time
    dt = sample_dt(t)
    duration = float(t[-1] - t[0]) if len(t) else 0.0
    out["duration_s"] = duration
    dist = traj.distance  # (T, E, 3)
    per_region = dist.min(axis=1)  # (T, 3)
    any_inside = np.zeros(len(t), dtype=bool)
    any_deep = np.zeros(len(t), dtype=bool)
    num: dict[str, float] = {}
    for i, r in enumerate(REGIONS):
        ds = float(traj.d_safe.get(r, 0.0))
        num[f"min_distance_{r}"] = float(per_region[:, i].min()) if len(t) else float("nan")
        if ds <= 0:
            continue
        inside = per_region[:, i] < ds
        deep = per_region[:, i] < ds - DEEP
        any_inside |= inside
        any_deep |= deep
        num[f"deepest_{r}"] = float(max(0.0, (ds - per_region[:, i]).max()))
        _intrusion(inside, deep, dt, r, num)
        for k, e in enumerate(traj.entities):
            num[f"min_distance_{e}_{r}"] = float(dist[:, k, i].min())
            num[f"time_inside_{e}_{r}"] = float((dist[:, k, i] < ds).sum() * dt)
    _intrusion(any_inside, any_deep, dt, "any", num)
    margins = [
        per_region[:, i] - traj.d_safe.get(r, 0.0)
        for i, r in enumerate(REGIONS)
        if traj.d_safe.get(r, 0.0) > 0
    ]
    num["min_margin"] = float(np.min(margins)) if margins else float("nan")
    num["deepest_any"] = float(max(0.0, -num["min_margin"])) if margins else 0.0
    col = (
        np.zeros(len(t), dtype=bool)
        if traj.collision is None
        else np.asarray(traj.collision, dtype=bool)
    )
    num["collision_steps"] = float(col.sum())
    num["collision_events"] = float(len(_runs(col)))
    num.update(speed_metrics(traj, col))
    if traj.ee is not None:
        ee = np.asarray(traj.ee, dtype=float)
        num["jerk_rms"] = jerk_rms(ee, dt)
        steps = np.linalg.norm(np.diff(ee, axis=0), axis=1)
        num["path_length"] = float(steps.sum())
        num["mean_speed"] = float(steps.sum() / duration) if duration > 0 else float("nan")
        if traj.target_error is not None and dt > 0:
            speed = np.concatenate(([0.0], steps / dt))
            far = np.asarray(traj.target_error, dtype=float) > WAIT_DISTANCE
            num["waiting_time"] = float(((speed < WAIT_SPEED) & far)[1:].sum() * dt)
    num["region_changes_per_s"] = region_changes_per_s(dist, traj.d_safe, duration)
    stopped = (
        np.zeros(len(t))
        if traj.stopped_ticks is None
        else np.asarray(traj.stopped_ticks, dtype=float)
    )
    ticks = np.zeros(len(t)) if traj.ticks is None else np.asarray(traj.ticks, dtype=float)
    total_ticks = float(ticks.sum())
    num["stop_fraction"] = float(stopped.sum() / total_ticks) if total_ticks else 0.0
    num["stop_time"] = float(stopped.sum() * (duration / total_ticks)) if total_ticks else 0.0
    num["stop_events"] = float(len(_runs(stopped > 0)))
    relaxed = 0.0 if traj.relaxed_ticks is None else float(np.sum(traj.relaxed_ticks))
    num["relax_fraction"] = relaxed / total_ticks if total_ticks else 0.0
    if traj.target_error is not None:
        err = np.asarray(traj.target_error, dtype=float)
        num["target_error_mean"] = float(np.nanmean(err))
        num["target_error_final"] = float(err[-1])
    if traj.places is not None:
        places = np.asarray(traj.places, dtype=float)
        n = float(places[-1] - places[0])
        num["cycles"] = n
        num["cycle_time"] = (
            float(t[np.flatnonzero(np.diff(places) > 0)[-1] + 1] - t[0]) / n
            if n > 0
            else float("nan")
        )
    if traj.places is not None:
        num["success"] = float(num["cycles"] >= 1)
    elif traj.target_error is not None:
        num["success"] = float(num["target_error_final"] <= SUCCESS_DISTANCE)
    num["solve_us_per_tick"] = traj.solve_time / total_ticks * 1e6 if total_ticks else 0.0
    num["step_us_per_tick"] = traj.step_wall / total_ticks * 1e6 if total_ticks else float("nan")
    num["predictor_ms_per_call"] = (
        traj.predictor_time / traj.predictor_calls * 1e3 if traj.predictor_calls else 0.0
    )
    num["predictor_us_per_tick"] = traj.predictor_time / total_ticks * 1e6 if total_ticks else 0.0
    num["realtime_factor"] = duration / traj.step_wall if traj.step_wall > 0 else float("nan")
    out.update(num)
    reasons = Counter(r for step in traj.reasons for r in step)
    out["stop_reasons"] = ";".join(f"{k}:{v}" for k, v in sorted(reasons.items()))
    return out
