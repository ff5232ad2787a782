"""One benchmark episode: its predictor, policy and person from the spec dict, run through
:func:`hri_gym.rollout.run_episode` (the project's one episode loop), and its metrics.

:func:`run_spec` never raises: a crash comes back as ``status="failed"`` with its error.
"""

from __future__ import annotations

import dataclasses
import time
import traceback
from typing import Any

import numpy as np

from hri_gym.humans.prediction.registry import make_predictor

from . import baselines_module
from .spec import RECORDED_PREFIXES

#: Robot on a 0.8 m table, as in the thesis's lab (world z = 0 at the robot's base).
TABLE_HEIGHT = 0.8

_VAE_CACHE: dict[str, Any] = {}

#: What each step keeps (per-step lists, then arrays of the trajectory).
STEP_FIELDS = (
    "time",
    "dist",
    "ee",
    "collision",
    "stopped",
    "relaxed",
    "ticks",
    "reasons",
    "target_error",
    "places",
    "solve",
    "entity_speed",
    "closing",
    "contact_speed",
)


# -- predictors ---------------------------------------------------------------------------------


class TimedPredictor:
    """Wraps a predictor, adds up the wall time of its forecasts and keeps every
    :data:`FORECAST_EVERY`-th forecast (``made_at``, mean, point sigma) to score afterwards."""

    def __init__(self, inner: Any) -> None:
        self.inner = inner
        self.total = 0.0
        self.calls = 0
        self.kept: list[tuple[float, np.ndarray, np.ndarray]] = []

    def __getattr__(self, name: str) -> Any:
        return getattr(self.inner, name)

    def predict(self, *args: Any, **kwargs: Any) -> Any:
        t0 = time.perf_counter()
        try:
            out = self.inner.predict(*args, **kwargs)
        finally:
            self.total += time.perf_counter() - t0
            self.calls += 1
        if (self.calls - 1) % FORECAST_EVERY == 0:
            self.kept.append((float(out.made_at), np.array(out.mean), np.array(out.point_sigma)))
        return out


#: Every how many forecasts one is scored against the true future (at 30 Hz: 10 per second).
FORECAST_EVERY = 3


def score_forecasts(
    kept: list[tuple[float, np.ndarray, np.ndarray]], human: Any, rate_hz: float, end: float
) -> dict[str, np.ndarray]:
    """The kept forecasts against the true poses: ``error (N, H)`` m, mean over joints;
    ``inside (N, H)`` fraction of joints inside ``mean +- 2 point_sigma``. Only forecasts whose
    horizon ends by ``end`` (s, the episode's end) count."""
    errors, inside = [], []
    for made_at, mean, sigma in kept:
        times = made_at + np.arange(1, len(mean) + 1) / rate_hz
        if times[-1] > end + 1e-9:
            continue
        truth = np.stack([human.positions_at(float(t)) for t in times])  # (H, 9, 3)
        e = np.linalg.norm(mean - truth, axis=-1)  # (H, 9)
        errors.append(e.mean(axis=1))
        inside.append((e <= 2.0 * sigma).mean(axis=1))
    h = len(kept[0][1]) if kept else 0
    return {
        "error": np.array(errors).reshape(-1, h),
        "inside": np.array(inside).reshape(-1, h),
    }


def vae_available() -> tuple[bool, str]:
    """Whether ``VAEPredictor.pretrained()`` loads here, and why not."""
    try:
        _make_predictor("vae")
    except Exception as err:
        return False, f"{type(err).__name__}: {err}"
    return True, ""


def _cached_vae() -> Any:
    """The shipped VAE, loaded once per process (one torch thread) and reset for each episode."""
    if "vae" not in _VAE_CACHE:
        try:
            import torch

            torch.set_num_threads(1)
        except ImportError:
            pass
        from hri_gym.humans.prediction.registry import load_vae

        _VAE_CACHE["vae"] = load_vae()
    vae = _VAE_CACHE["vae"]
    if hasattr(vae, "reset"):
        vae.reset()
    return vae


def _make_predictor(name: str) -> Any:
    """The predictor registry's ``name`` (:mod:`hri_gym.humans.prediction.registry`), the VAE cached."""
    return make_predictor(name, vae=_cached_vae)


# -- policies -----------------------------------------------------------------------------------


def is_pick_place(env_id: str) -> bool:
    return "PickPlace" in env_id


def _agent_name(spec: dict[str, Any]) -> str:
    """``<task>-<agent>-<trained_with>[-s<seed>]``: the shipped policy file's stem."""
    rl = baselines_module("rl")
    return rl.policy_path(
        rl.task_of(spec["env"]), spec["agent"], spec["trained_with"], seed=spec.get("agent_seed")
    ).stem


def clip_available(name: str) -> bool:
    """Whether the recorded clip ``name`` loads from the data folder here."""
    try:
        from hri_gym.humans.datasets import load_clip

        load_clip(name)
    except Exception:
        return False
    return True


def agent_available(spec: dict[str, Any]) -> tuple[bool, str]:
    """Whether the shipped RL policy of ``spec`` is there and loads here, and why not."""
    try:
        rl = baselines_module("rl")
        rl.algorithm_class(spec["agent"])
        path = rl.policy_path(
            rl.task_of(spec["env"]), spec["agent"], spec["trained_with"], seed=spec.get("agent_seed")
        )
    except Exception as err:
        return False, f"{type(err).__name__}: {err}"
    if not path.is_file():
        return False, f"no shipped policy {path.name} (train it with python -m baselines.train --ship)"
    return True, ""


def _make_policy(spec: dict[str, Any], env: Any) -> Any:
    from hri_gym.policies import GoToTarget, PickPlaceSequencer

    if spec["policy"] == "go_to_target":
        return GoToTarget()
    if spec["policy"] == "pick_place":
        return PickPlaceSequencer()
    rl = baselines_module("rl")
    return rl.load_shipped(
        rl.task_of(spec["env"]), spec["agent"], spec["trained_with"], env=env, seed=spec.get("agent_seed")
    )


# -- one episode --------------------------------------------------------------------------------


def run_spec(spec: dict[str, Any]) -> dict[str, Any]:
    """Run one episode; never raises: a crash is returned as ``status="failed"`` with its error."""
    t0 = time.perf_counter()
    try:
        result = _run_spec(spec)
        result["status"] = "ok"
        result["error"] = ""
    except Exception as err:
        result = {
            "status": "failed",
            "error": f"{type(err).__name__}: {err}",
            "traceback": traceback.format_exc(limit=8),
            "metrics": {},
        }
    result["wall_s"] = time.perf_counter() - t0
    result["spec"] = spec
    result["key"] = spec["key"]
    return result


def _run_spec(spec: dict[str, Any]) -> dict[str, Any]:
    import gymnasium as gym

    import hri_gym  # noqa: F401
    wrap = baselines_module("methods").wrap
    from hri_gym.humans.scripted import ScriptedHuman
    from hri_gym.rollout import run_episode

    from .episode_metrics import Trajectory, compute, forecast_metrics

    if spec["scenario"].startswith(RECORDED_PREFIXES):
        from hri_gym.humans.recorded import RecordedHuman

        human: Any = RecordedHuman(spec["scenario"], floor_z=-TABLE_HEIGHT, **spec["scenario_params"])
    else:
        human = ScriptedHuman(spec["scenario"], floor_z=-TABLE_HEIGHT, **spec["scenario_params"])
    d_safe = spec["d_safe"]
    entities = tuple(spec["entities"])
    env = gym.make(
        spec["env"],
        human=human,
        d_safe=d_safe,
        entities=entities,
        table_height=TABLE_HEIGHT,
        perception=perception_model(spec.get("perception")),
        **spec["env_options"],
    )
    method = spec.get("method", "vfi")
    timed = None
    if method == "vfi":
        predictor = _make_predictor(spec["predictor"])
        timed = TimedPredictor(predictor) if predictor is not None else None
        env = wrap(
            env,
            "vfi",
            predictor=timed,
            d_safe=d_safe,
            k_sigma=spec["k_sigma"],
            eta_d=spec["eta_d"],
            jacobians=spec["jacobians"],
            entities=entities,
            use_zeta=spec["zeta"],
            on_infeasible=spec["on_infeasible"],
        )
    elif method == "none":
        env = wrap(env, "none")
    else:
        env = wrap(env, method, d_safe=d_safe, entities=entities, **spec.get("method_options", {}))
    policy = _make_policy(spec, env)
    base: Any = env.unwrapped
    n_steps = round(spec["duration"] / base.dt)
    d_safe_used = dict(base.d_safe)

    def row(info: Any) -> dict[str, Any]:
        return step_fields(info, base, entities)

    record = run_episode(env, policy, seed=spec["seed"], max_steps=n_steps, row=row, summarize=False)
    rows = {k: [r[k] for r in record.rows] for k in STEP_FIELDS}
    phases = list(getattr(human, "phases", []) or [])
    env.close()
    traj = Trajectory(
        time=np.array(rows["time"]),
        distance=np.array(rows["dist"]),
        d_safe=d_safe_used,
        entities=entities,
        ee=np.array(rows["ee"]),
        collision=np.array(rows["collision"]),
        stopped_ticks=np.array(rows["stopped"]),
        relaxed_ticks=np.array(rows["relaxed"]),
        ticks=np.array(rows["ticks"]),
        reasons=rows["reasons"],
        target_error=np.array(rows["target_error"]),
        places=np.array(rows["places"]) if is_pick_place(spec["env"]) else None,
        solve_time=float(np.sum(rows["solve"])),
        step_wall=record.step_wall,
        predictor_time=timed.total if timed else 0.0,
        predictor_calls=timed.calls if timed else 0,
        entity_speed=np.array(rows["entity_speed"]),
        closing_speed=np.array(rows["closing"]),
        contact_speed=np.array(rows["contact_speed"]),
    )
    metrics = compute(traj)
    if timed is not None and timed.kept:
        # The forecasts against the true person (the source under any perception wrapper).
        scored = score_forecasts(timed.kept, human, float(timed.rate_hz), float(traj.time[-1]))
        metrics.update(forecast_metrics(scored["error"], scored["inside"], float(timed.rate_hz)))
    out: dict[str, Any] = {"metrics": metrics, "d_safe": d_safe_used}
    if spec.get("series"):
        out["series"] = {
            "time": np.round(traj.time, 4).tolist(),
            "distance": np.round(traj.distance, 4).tolist(),
            "ee": np.round(traj.ee, 4).tolist(),
            "stopped": rows["stopped"],
            "entities": list(entities),
            "phases": [[str(n), float(a), float(b)] for n, a, b in phases],
        }
    return out


def step_fields(info: Any, base: Any, entities: tuple[str, ...]) -> dict[str, Any]:
    """What one step of a benchmark episode keeps (:data:`STEP_FIELDS`), from its ``info``."""
    from hri_gym.constants import REGIONS

    per = info["distance_per_entity"]
    sf = info["safety_filter"]
    closing = info["robot_closing_speed"]
    return {
        "time": float(info["time"]),
        "dist": [[per[e][r] for r in REGIONS] for e in entities],
        "ee": np.asarray(info["ee_position"], dtype=float).tolist(),
        "collision": bool(info["collision"]),
        "stopped": int(sf["stopped_ticks"]),
        "relaxed": int(sf.get("relaxed_ticks", 0)),
        "ticks": int(sf["ticks"]),
        "reasons": list(sf["reasons"]),
        "target_error": float(info.get("target_error", np.nan)),
        "places": float(info.get("places", 0.0)),
        "solve": float(sf["solve_time_mean"]) * int(sf["ticks"]),
        "entity_speed": [info["entity_speed"][e] for e in entities],
        "closing": [[closing[e][r] for r in REGIONS] for e in entities],
        "contact_speed": contact_speed(base, info.get("contacts", [])),
    }


def perception_model(table: dict[str, Any] | None) -> Any:
    """The calibrated perception model with a condition's changes (None: a perfect camera)."""
    if table is None:
        return None
    from hri_gym.humans.live.camera import default_camera_pose
    from hri_gym.humans.perception import calibrated

    camera = default_camera_pose(-TABLE_HEIGHT).translation
    base = calibrated(camera_position=tuple(float(c) for c in camera))
    model = base.scaled(float(table.get("noise", 1.0)))
    changes: dict[str, Any] = {k: float(table[k]) for k in ("latency", "drop_rate", "joint_loss_rate") if k in table}
    # table["calibration"] (the file's digest) only keys the stored episodes.
    if "covered" in table:
        changes["covered"] = tuple((float(a), float(b)) for a, b in table["covered"])
    return dataclasses.replace(model, **changes)


def contact_speed(base: Any, contacts: list[tuple[str, str, float]]) -> float:
    """Speed (m/s) of the fastest robot geom in ``contacts`` (at its centre; 0 without contact)."""
    if not contacts:
        return 0.0
    import mujoco

    res = np.zeros(6)
    fastest = 0.0
    for robot_geom, _, _ in contacts:
        gid = mujoco.mj_name2id(base.model, mujoco.mjtObj.mjOBJ_GEOM, robot_geom)
        if gid < 0:
            continue
        mujoco.mj_objectVelocity(base.model, base.data, mujoco.mjtObj.mjOBJ_GEOM, gid, res, 0)
        fastest = max(fastest, float(np.linalg.norm(res[3:])))
    return fastest
