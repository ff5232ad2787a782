"""`hri-gym bench`: the thesis's four experiments as seeded benchmark tasks, and `bench perf`.

Usage::

    hri-gym bench all --quick                 # a first look, about a minute or two on 2 cores
    hri-gym bench prediction --seeds 20 --workers 2 --out runs/bench
    hri-gym bench all --backend ray [--ray-address auto]
    hri-gym bench perf

Each episode (experiment, condition, seed) is a plain dict (:func:`benchmarks.spec.episode_specs`)
whose result is written atomically to ``OUT/episodes/<key>.json`` as soon as it finishes, the key
a hash of its configuration and seed: a rerun with the same options loads what is there and runs
only what is missing or failed, so an interrupted run resumes and never mixes half-written
results. A crashing episode is recorded as failed with its error; the others finish. Then
``OUT/episodes.csv`` (one row per episode), ``OUT/summary.csv``, ``OUT/summary.md`` and
``OUT/plots/*.png`` are written and a table per experiment is printed.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
import traceback
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.spec import (
    RECORDED_PREFIXES,
    VAE_PREDICTORS,
    ExperimentError,
    episode_specs,
    experiment_names,
    resolve,
)

#: Robot on a 0.8 m table, as in the thesis's lab (world z = 0 at the robot's base).
TABLE_HEIGHT = 0.8
DEFAULT_OUT = Path("runs/bench")

_VAE_CACHE: dict[str, Any] = {}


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


def _make_predictor(name: str) -> Any:
    from hri_gym.humans.prediction import ConstantVelocityPredictor, ZeroVelocityPredictor

    if name == "none":
        return None
    if name == "zero_velocity":
        return ZeroVelocityPredictor()
    if name == "constant_velocity":
        return ConstantVelocityPredictor()
    if name == "mlp":  # the default learned predictor (numpy only: no extra needed)
        from hri_gym.humans.prediction import pretrained

        return pretrained()
    if name in ("zero_vel_sigma", "const_vel_sigma"):
        from hri_gym.humans.prediction.borrowed import BorrowedSigmaPredictor

        point = ZeroVelocityPredictor() if name == "zero_vel_sigma" else ConstantVelocityPredictor()
        return BorrowedSigmaPredictor(point, _make_predictor("vae"))
    if name == "vae":
        if "vae" not in _VAE_CACHE:
            try:
                import torch

                torch.set_num_threads(1)
            except ImportError:
                pass
            from hri_gym.humans.prediction.vae_predictor import VAEPredictor

            _VAE_CACHE["vae"] = VAEPredictor.pretrained()
        vae = _VAE_CACHE["vae"]
        if hasattr(vae, "reset"):
            vae.reset()
        return vae
    raise ValueError(f"unknown predictor {name!r}")


# -- policies -----------------------------------------------------------------------------------


def is_pick_place(env_id: str) -> bool:
    return "PickPlace" in env_id


def _agent_name(spec: dict[str, Any]) -> str:
    """``<task>-<agent>-<trained_with>[-s<seed>]``: the shipped policy file's stem."""
    from baselines.rl import policy_path, task_of

    return policy_path(task_of(spec["env"]), spec["agent"], spec["trained_with"], seed=spec.get("agent_seed")).stem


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
        from baselines.rl import algorithm_class, policy_path, task_of

        algorithm_class(spec["agent"])
        path = policy_path(task_of(spec["env"]), spec["agent"], spec["trained_with"], seed=spec.get("agent_seed"))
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
    from baselines.rl import load_shipped, task_of

    return load_shipped(task_of(spec["env"]), spec["agent"], spec["trained_with"], env=env, seed=spec.get("agent_seed"))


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
    from baselines.methods import wrap
    from benchmarks.episode_metrics import REGIONS, Trajectory, compute, forecast_metrics
    from hri_gym.humans.scripted import ScriptedHuman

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
            zeta=spec["zeta"],
            on_infeasible=spec["on_infeasible"],
        )
    elif method == "none":
        env = wrap(env, "none")
    else:
        env = wrap(env, method, d_safe=d_safe, entities=entities, **spec.get("method_options", {}))
    policy = _make_policy(spec, env)
    base: Any = env.unwrapped
    n_steps = round(spec["duration"] / base.dt)
    rows: dict[str, list[Any]] = {
        k: []
        for k in (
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
    }
    d_safe_used = dict(base.d_safe)
    step_wall = 0.0

    def record(info: dict[str, Any]) -> None:
        rows["time"].append(float(info["time"]))
        per = info["distance_per_entity"]
        rows["dist"].append([[per[e][r] for r in REGIONS] for e in entities])
        rows["ee"].append(np.asarray(info["ee_position"], dtype=float).tolist())
        rows["collision"].append(bool(info["collision"]))
        sf = info["safety_filter"]
        rows["stopped"].append(int(sf["stopped_ticks"]))
        rows["relaxed"].append(int(sf.get("relaxed_ticks", 0)))
        rows["ticks"].append(int(sf["ticks"]))
        rows["reasons"].append(list(sf["reasons"]))
        rows["target_error"].append(float(info.get("target_error", np.nan)))
        rows["places"].append(float(info.get("places", 0.0)))
        rows["solve"].append(float(sf["solve_time_mean"]) * int(sf["ticks"]))
        rows["entity_speed"].append([info["entity_speed"][e] for e in entities])
        closing = info["robot_closing_speed"]
        rows["closing"].append([[closing[e][r] for r in REGIONS] for e in entities])
        rows["contact_speed"].append(contact_speed(base, info.get("contacts", [])))

    obs, info = env.reset(seed=spec["seed"])
    policy.reset()
    record(info)
    phases = list(getattr(human, "phases", []) or [])
    for _ in range(n_steps):
        action = policy(obs, info)
        s0 = time.perf_counter()
        obs, _, terminated, truncated, info = env.step(action)
        step_wall += time.perf_counter() - s0
        record(info)
        if terminated or truncated:
            break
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
        step_wall=step_wall,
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
    import dataclasses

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


# -- storage ------------------------------------------------------------------------------------


def check_writable(out: Path) -> None:
    """Create ``out`` and check a file can be written there, or raise with a clear message."""
    try:
        (out / "episodes").mkdir(parents=True, exist_ok=True)
        probe = out / f".write-test-{os.getpid()}"
        probe.write_text("ok")
        probe.unlink()
    except OSError as err:
        raise OSError(
            f"output folder {out} is not writable ({err.strerror or err}); choose another with --out"
        ) from None


def write_result(out: Path, result: dict[str, Any]) -> Path:
    """Write one episode's result atomically (temporary file + rename)."""
    path = out / "episodes" / f"{result['key']}.json"
    tmp = path.with_suffix(f".json.tmp{os.getpid()}")
    tmp.write_text(json.dumps(result, default=_json_default))
    os.replace(tmp, path)
    return path


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    raise TypeError(f"not JSON-able: {type(obj).__name__}")


def load_result(out: Path, key: str) -> dict[str, Any] | None:
    path = out / "episodes" / f"{key}.json"
    if not path.is_file():
        return None
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return None  # unreadable: run it again


# -- execution ----------------------------------------------------------------------------------


class _Progress:
    def __init__(self, total: int, initial: int) -> None:
        self.bar = None
        try:
            from tqdm import tqdm

            self.bar = tqdm(
                total=total, initial=initial, unit="ep", file=sys.stderr, dynamic_ncols=True
            )
        except ImportError:
            self.done, self.total = initial, total
        self.failed = 0

    def update(self, result: dict[str, Any]) -> None:
        if result["status"] != "ok":
            self.failed += 1
        if self.bar is not None:
            self.bar.set_postfix_str(f"failed={self.failed}" if self.failed else "")
            self.bar.update(1)
        else:
            self.done += 1
            print(f"\r{self.done}/{self.total} episodes", end="", file=sys.stderr, flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
        else:
            print(file=sys.stderr)


def execute(
    specs: list[dict[str, Any]],
    workers: int,
    backend: str,
    ray_address: str | None,
    on_result: Callable[[dict[str, Any]], None],
) -> None:
    """Run ``specs`` and hand each result to ``on_result`` as it finishes."""
    if not specs:
        return
    if backend == "ray":
        _execute_ray(specs, workers, ray_address, on_result)
    elif workers <= 1:
        for spec in specs:
            on_result(run_spec(spec))
    else:
        _execute_pool(specs, workers, on_result)


def _ignore_sigint() -> None:
    """Worker start-up: Ctrl-C is the parent's to handle (it stops the workers itself)."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _execute_pool(
    specs: list[dict[str, Any]], workers: int, on_result: Callable[[dict[str, Any]], None],
    run: Callable[[dict[str, Any]], dict[str, Any]] = run_spec,
) -> None:
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed, wait
    from concurrent.futures.process import BrokenProcessPool

    ctx = mp.get_context("forkserver" if sys.platform.startswith("linux") else "spawn")
    pending = list(specs)
    while pending:
        pool = ProcessPoolExecutor(max_workers=min(workers, len(pending)), mp_context=ctx,
                                   initializer=_ignore_sigint)
        futures: dict[Any, dict[str, Any]] = {}
        delivered: set[Any] = set()
        try:
            futures = {pool.submit(run, s): s for s in pending}
            pending = []
            broken = False
            for fut in as_completed(futures):
                spec = futures[fut]
                try:
                    result = fut.result()
                except BrokenProcessPool as err:
                    # A worker died (killed, out of memory, segfault): the episode it held is
                    # reported as failed; the others are run again in a fresh pool.
                    if not broken:
                        broken = True
                        on_result(_failed(spec, f"worker process died: {err}"))
                    else:
                        pending.append(spec)
                    continue
                delivered.add(fut)
                on_result(result)
        except BaseException:
            # Interrupted (Ctrl-C) or the parent failed: keep the episodes that have finished,
            # then stop the workers now rather than after the episodes they hold.
            processes = list(getattr(pool, "_processes", {}).values())
            pool.shutdown(wait=False, cancel_futures=True)
            wait([f for f in futures if f not in delivered], timeout=0.5)  # results in transit
            for p in processes:
                p.terminate()
            for fut in futures:
                if fut not in delivered and fut.done() and not fut.cancelled() and fut.exception() is None:
                    on_result(fut.result())
            for p in processes:
                p.join(timeout=2.0)
            raise
        pool.shutdown(wait=True)


def _failed(spec: dict[str, Any], error: str) -> dict[str, Any]:
    return {
        "status": "failed",
        "error": error,
        "metrics": {},
        "wall_s": 0.0,
        "spec": spec,
        "key": spec["key"],
    }


def _execute_ray(
    specs: list[dict[str, Any]],
    workers: int,
    address: str | None,
    on_result: Callable[[dict[str, Any]], None],
) -> None:
    try:
        import ray
    except ImportError:
        raise RuntimeError('the Ray backend needs Ray: pip install "ray>=2.9"') from None
    started = False
    if not ray.is_initialized():
        kwargs: dict[str, Any] = {
            "include_dashboard": False,
            "log_to_driver": False,
            "configure_logging": False,
        }
        if address:
            kwargs["address"] = address
        else:
            kwargs["num_cpus"] = max(workers, 1)
        # Workers import `benchmarks` from this checkout.
        root = str(Path(__file__).resolve().parent.parent)
        kwargs["runtime_env"] = {
            "env_vars": {
                "PYTHONPATH": os.pathsep.join(
                    p for p in (root, os.environ.get("PYTHONPATH", "")) if p
                )
            }
        }
        ray.init(**kwargs)
        started = True
    try:
        remote = ray.remote(num_cpus=1, max_retries=0)(run_spec)
        refs = {remote.remote(s): s for s in specs}
        waiting = list(refs)
        while waiting:
            done, waiting = ray.wait(waiting, num_returns=1)
            for ref in done:
                try:
                    on_result(ray.get(ref))
                except Exception as err:  # the worker itself died
                    on_result(_failed(refs[ref], f"ray worker failed: {type(err).__name__}: {err}"))
    finally:
        if started:
            ray.shutdown()


# -- the command --------------------------------------------------------------------------------


def parse_seeds(text: str | None) -> list[int] | None:
    """``"N"`` -> 0..N-1; ``"a-b"`` -> a..b; ``"a,b,c"`` -> those."""
    if text is None:
        return None
    try:
        if "," in text:
            seeds = [int(s) for s in text.split(",") if s.strip()]
        elif "-" in text.strip("-"):
            a, b = text.split("-", 1)
            seeds = list(range(int(a), int(b) + 1))
        else:
            n = int(text)
            if n < 1:
                raise ValueError
            seeds = list(range(n))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--seeds takes a count (20), a range (0-19) or a list (0,3,7); got {text!r}"
        ) from None
    if any(s < 0 for s in seeds) or not seeds:
        raise argparse.ArgumentTypeError(f"--seeds must be non-negative integers; got {text!r}")
    return seeds


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="hri-gym bench",
        description="Run the benchmark suite (thesis chapter 6.3 as seeded experiments) or the performance benchmarks.",
    )
    p.add_argument(
        "experiment",
        help=f"one of: {', '.join(experiment_names())}, all, perf (or a path to a .toml file)",
    )
    p.add_argument(
        "--seeds",
        type=parse_seeds,
        default=None,
        help="a count (N: seeds 0..N-1), a range (a-b) or a list (a,b,c); default the experiment's (10; 1 with --quick)",
    )
    p.add_argument("--quick", action="store_true", help="short episodes and one seed: a first look")
    p.add_argument(
        "--out", type=Path, default=DEFAULT_OUT, help=f"output folder (default {DEFAULT_OUT})"
    )
    p.add_argument(
        "--workers",
        type=int,
        default=min(2, os.cpu_count() or 1),
        help="parallel episodes (default: 2)",
    )
    p.add_argument("--backend", choices=("process", "ray"), default="process")
    p.add_argument(
        "--ray-address", default=None, help="Ray cluster address (default: start a local Ray)"
    )
    p.add_argument(
        "--restart",
        action="store_true",
        help="discard stored episodes of these runs and start again",
    )
    p.add_argument("--no-plots", action="store_true", help="skip the figures")
    return p


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``hri-gym bench``; returns the exit status (0 ok, 1 failed episodes, 2 usage)."""
    parser = _parser()
    args = parser.parse_args(argv)
    if args.workers < 1:
        parser.error("--workers must be >= 1")
    if args.experiment == "perf":
        from benchmarks.perf import run_perf

        try:
            check_writable(args.out)
        except OSError as err:
            print(f"hri-gym bench: error: {err}", file=sys.stderr)
            return 2
        return run_perf(args.out)
    try:
        names = experiment_names() if args.experiment == "all" else [args.experiment]
        experiments = [resolve(n) for n in names]
    except ExperimentError as err:
        print(f"hri-gym bench: error: {err}", file=sys.stderr)
        return 2
    try:
        check_writable(args.out)
    except OSError as err:
        print(f"hri-gym bench: error: {err}", file=sys.stderr)
        return 2
    return run_suite(experiments, args)


def run_suite(experiments: list[Any], args: argparse.Namespace) -> int:
    from benchmarks import report

    t_start = time.perf_counter()
    out: Path = args.out
    need_vae = any(
        c.settings["predictor"] in VAE_PREDICTORS and c.settings["method"] == "vfi"
        for e in experiments
        for c in e.conditions
    )
    vae_ok, why = vae_available() if need_vae else (True, "")
    if not vae_ok:
        print(
            f"note: the VAE predictor is not available ({why}); its rows are skipped.",
            file=sys.stderr,
        )
    all_specs: list[dict[str, Any]] = []
    for exp in experiments:
        seeds = args.seeds or list(range(exp.quick_seeds if args.quick else exp.seeds))
        specs = episode_specs(exp, seeds, args.quick, series_seed=seeds[0])
        if not vae_ok:
            specs = [s for s in specs if not (s["method"] == "vfi" and s["predictor"] in VAE_PREDICTORS)]
        all_specs.extend(specs)
    # Recorded clips run when the data is here (`hri-gym data download`), else are skipped.
    clips = sorted({s["scenario"] for s in all_specs if s["scenario"].startswith(RECORDED_PREFIXES)})
    missing_clips = [c for c in clips if not clip_available(c)]
    if missing_clips:
        print(
            f"note: {len(missing_clips)} recorded clip(s) are not in the data folder "
            f"(e.g. {missing_clips[0]}; `hri-gym data download`, or set HRI_GYM_DATA); their rows are skipped.",
            file=sys.stderr,
        )
        all_specs = [s for s in all_specs if s["scenario"] not in missing_clips]
    missing_agents: dict[str, str] = {}
    for spec in all_specs:
        if spec["policy"] == "agent":
            name = _agent_name(spec)
            if name not in missing_agents:
                ok, why_not = agent_available(spec)
                missing_agents[name] = "" if ok else why_not
    skipped = {k: v for k, v in missing_agents.items() if v}
    if skipped and len(set(skipped.values())) == 1 and len(skipped) > 1:
        print(
            f"note: the {len(skipped)} RL policies' rows are skipped ({next(iter(skipped.values()))}).",
            file=sys.stderr,
        )
    else:
        for name, why_not in skipped.items():
            print(f"note: RL policy {name} is not available ({why_not}); its rows are skipped.", file=sys.stderr)
    if skipped:
        all_specs = [
            s for s in all_specs
            if not (s["policy"] == "agent" and _agent_name(s) in skipped)
        ]
    results: dict[str, dict[str, Any]] = {}
    todo = []
    for spec in all_specs:
        stored = None if args.restart else load_result(out, spec["key"])
        if stored is not None and stored.get("status") == "ok":
            results[spec["key"]] = stored
        else:
            todo.append(spec)
    for stale in (out / "episodes").glob("*.json.tmp*"):
        stale.unlink(missing_ok=True)  # left by an interrupted run
    print(
        f"{len(all_specs)} episodes ({len(results)} stored, {len(todo)} to run) with "
        f"{args.workers} worker(s), backend {args.backend}; results in {out}",
        file=sys.stderr,
    )
    progress = _Progress(len(all_specs), len(results))

    def on_result(result: dict[str, Any]) -> None:
        write_result(out, result)
        results[result["key"]] = result
        progress.update(result)

    try:
        execute(todo, args.workers, args.backend, args.ray_address, on_result)
    except KeyboardInterrupt:
        progress.close()
        print(
            f"interrupted: {len(results)} finished episodes are kept in {out}/episodes; "
            "rerun the same command to resume",
            file=sys.stderr,
        )
        return 130
    except RuntimeError as err:
        progress.close()
        print(f"hri-gym bench: error: {err}", file=sys.stderr)
        return 2
    progress.close()
    ordered = [results[s["key"]] for s in all_specs if s["key"] in results]
    text = report.write_all(
        out,
        experiments,
        ordered,
        plots=not args.no_plots,
        elapsed=time.perf_counter() - t_start,
        quick=args.quick,
        notes=([] if vae_ok else [f"VAE rows skipped: {why}"])
        + [f"RL rows {name} skipped: {why_not}" for name, why_not in skipped.items()]
        + ([f"rows of {len(missing_clips)} recorded clip(s) skipped: no data"] if missing_clips else []),
    )
    print(text)
    failed = [r for r in ordered if r["status"] != "ok"]
    for r in failed:
        s = r["spec"]
        print(
            f"FAILED {s['experiment']} {s['condition']} seed {s['seed']}: {r['error']}",
            file=sys.stderr,
        )
    print(
        f"done in {time.perf_counter() - t_start:.1f} s; {out}/summary.md, {out}/episodes.csv, {out}/plots/",
        file=sys.stderr,
    )
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
