"""`hri-gym bench perf`: the 1 kHz control tick against its own physics, as one table.

Every row is measured in this one run on this machine (ratios are what carry between machines;
the absolute times move). The scene: ``StaticTarget-v0`` with the scripted person
``approach_stay_leave`` (seed 0) standing and swaying about 1 m in front of the robot (the run
skips the approach), the go-to-target nominal, three regions (0.4 / 0.5 / 0.6 m), the
end-effector as the robot entity. Rows:

- bare ``mujoco.mj_step`` of that env's own model, at that state;
- the env tick without a filter, with the VFI filter and constant-velocity prediction
  (``K_sigma = 0.2``), and with the filter and the default learned predictor
  (:func:`hri_gym.humans.prediction.pretrained`): one ``env.step`` over its control ticks,
  each filter row twice: the default (the compiled tick of :mod:`hri_gym.safety.compiled`
  where it runs) and the Python tick (``compiled_tick=False``);
- the geometry query (one robot point against the current + 50 predicted poses);
- the QP solve per backend on the problems of a closed-loop filter run, and the largest
  difference of each backend's answers from daqp's;
- the filter tick (:class:`~hri_gym.safety.VFIController` alone, closed loop, ``bench_filter.py``)
  and, side by side, our tick and DQ Robotics' build of the same problem
  (``bench_filter_dqrobotics.py``; needs ``dqrobotics``), with the largest answer difference,
  and the compiled tick's filter (what it adds to the env tick) against DQ Robotics' tick;
- the predictor update (one core);
- real-time factors of the three env ticks;
- RL throughput: stable-baselines3 SAC and PPO training steps per second with and without
  the filter, ``SubprocVecEnv`` on 2 workers (needs ``stable-baselines3``).

``perf.md`` (the table) and ``perf.json`` (the same numbers under fixed keys, the machine
named) go to ``--out``.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

#: The scenario time from which the person stands near the robot (the approach is over).
NEAR_FROM_S = 4.0
BARS = {
    "env_tick_vs_mj_step": 1.5,
    "env_tick_filter_cv_vs_mj_step": 4.0,
    "env_tick_filter_learned_vs_mj_step": 5.0,
    "dq_speedup": 3.0,
    "predictor_update_ms": 1.0,
}


def filter_ticks(
    horizon: int, entities: tuple[str, ...], ticks: int = 1500
) -> tuple[float, float, float]:
    """Median and p99 tick time (us) and the stopped share, closed loop near a scripted person."""
    from .bench_filter import run

    times, stopped = run(entities, ticks, horizon=horizon)
    times = times[100:]
    return float(np.median(times)), float(np.percentile(times, 99)), stopped


# -- the env scene ---------------------------------------------------------------------------


def make_scene(predictor: str | None, control_hz: float = 1000.0, compiled: bool | None = None) -> Any:
    """The table's scene: ``predictor`` None (no filter), ``"constant"`` or ``"learned"``;
    ``compiled``: the filter's ``compiled_tick`` (None: its default)."""
    import gymnasium as gym

    import hri_gym  # noqa: F401
    from hri_gym.humans.prediction import ConstantVelocityPredictor, pretrained
    from hri_gym.safety import SafetyFilter

    env = gym.make("hri_gym/StaticTarget-v0", human="approach_stay_leave", control_hz=control_hz)
    if predictor == "constant":
        env = SafetyFilter(env, predictor=ConstantVelocityPredictor(sigma_rate=0.1), k_sigma=0.2, compiled_tick=compiled)
    elif predictor == "learned":
        env = SafetyFilter(env, predictor=pretrained(), k_sigma=0.2, compiled_tick=compiled)
    elif predictor is not None:
        raise ValueError(f"predictor must be None, 'constant' or 'learned'; got {predictor!r}")
    return env


def near_scene(predictor: str | None, compiled: bool | None = None) -> tuple[Any, Any, Any, Any]:
    """:func:`make_scene` stepped by the go-to-target policy to ``NEAR_FROM_S`` (the person
    near): ``(env, policy, obs, info)``."""
    from hri_gym.policies import GoToTarget

    env = make_scene(predictor, compiled=compiled)
    base, policy = env.unwrapped, GoToTarget()
    obs, info = env.reset(seed=0)
    while base.time < NEAR_FROM_S:
        obs, _, _, _, info = env.step(policy(obs, info))
    return env, policy, obs, info


@dataclass
class EnvTiming:
    tick_us: float  # median env.step time / control ticks per step
    ticks: int
    mj_step_us: float  # median bare mj_step of the same model, timed between the env's blocks
    stopped_share: float  # filter ticks that stopped (0 without a filter)
    ratio: float  # median over the blocks of each block's env time over its paired bare time


def time_env(predictor: str | None, seconds: float, block: int = 10, compiled: bool | None = None) -> EnvTiming:
    """Per-tick time of ``env.step`` with the person near, paired with bare ``mj_step``.

    The env steps in blocks of ``block`` policy steps; after each, its state is copied to a
    second ``MjData`` and as many bare ``mj_step`` calls as the block's control ticks are timed
    from it (with the last command held: the physics of the same scene and contacts). The
    ratio is the median of each block's env time over the bare time beside it, so it holds on
    a VM whose speed drifts by 2x within a minute (timing the two a minute apart did not).
    Blocks, not single steps, keep each side's data in cache as it is when it runs alone.
    """
    import mujoco

    env, policy, obs, info = near_scene(predictor, compiled)
    base = env.unwrapped
    blocks = max(round(seconds / base.dt / block), 3)
    m, d = base.model, mujoco.MjData(base.model)
    walls, bare = np.empty(blocks), np.empty(blocks)
    stopped = ticks = 0
    perf, step = time.perf_counter, mujoco.mj_step
    for k in range(blocks):
        wall = 0.0
        for _ in range(block):
            action = policy(obs, info)
            t0 = perf()
            obs, _, _, _, info = env.step(action)
            wall += perf() - t0
            sf = info.get("safety_filter")
            if sf:
                stopped += sf["stopped_ticks"]
                ticks += sf["ticks"]
        walls[k] = wall
        mujoco.mj_copyData(d, m, base.data)
        t0 = perf()
        for _ in range(block * base.n_substeps):
            step(m, d)
        bare[k] = perf() - t0
    env.close()
    per_tick = 1e6 / (block * base.n_substeps)
    return EnvTiming(per_tick * float(np.median(walls)), blocks * block * base.n_substeps,
                     per_tick * float(np.median(bare)), stopped / ticks if ticks else 0.0,
                     float(np.median(walls / bare)))


# -- geometry, QP, filter, predictor ------------------------------------------------------------


def _median_us(fn: Callable[[], object], repeats: int) -> float:
    for _ in range(min(100, repeats)):
        fn()
    perf = time.perf_counter
    times = np.empty(repeats)
    for k in range(repeats):
        t0 = perf()
        fn()
        times[k] = perf() - t0
    return 1e6 * float(np.median(times))


def near_person(t: float = 4.5) -> tuple[Any, Any]:
    """The scripted person near the robot at ``t`` and a constant-velocity forecast of them."""
    from hri_gym.humans.prediction import ConstantVelocityPredictor, PoseHistory
    from hri_gym.humans.scripted import ScriptedHuman

    human = ScriptedHuman("approach_stay_leave", seed=0, floor_z=-0.8)
    predictor = ConstantVelocityPredictor(sigma_rate=0.1)
    history = PoseHistory(predictor.history_length)
    for k in range(predictor.history_length):
        history.push(human.observe(t - (predictor.history_length - 1 - k) / 30.0))
    return history, predictor.predict(history.array, history.mask, made_at=t)


def time_geometry(repeats: int) -> float:
    """``SkeletonObstacle.query`` of the end-effector against the current + 50 predicted poses."""
    from hri_gym.geometry import SkeletonObstacle
    from hri_gym.robot.model import RobotModel

    history, prediction = near_person()
    poses = np.concatenate((history.array[-1:], prediction.mean))
    extra = np.concatenate((np.zeros((1, 9)), 0.2 * prediction.point_sigma))
    obstacle = SkeletonObstacle(poses, d_safe_region=(0.4, 0.5, 0.6), d_safe_joint=extra)
    robot = RobotModel.panda()
    point = robot.frame_position("ee", robot.q_home)[None]
    return _median_us(lambda: obstacle.query(point), repeats)


def filter_problems(ticks: int) -> list[Any]:
    """The QPs of a closed-loop filter run near the person (``bench_filter.py``'s loop), the
    ones where the nominal is unsafe (the filter solves only those)."""
    from hri_gym.constants import DEFAULT_D_SAFE
    from hri_gym.humans.prediction import ConstantVelocityPredictor
    from hri_gym.humans.scripted import ScriptedHuman
    from hri_gym.robot.model import RobotModel
    from hri_gym.safety import FilterConfig, VFIController
    from hri_gym.safety.tick import ControlTick

    robot = RobotModel.panda()
    config = FilterConfig(d_safe=DEFAULT_D_SAFE, k_sigma=0.2)
    filt = VFIController(robot, config, ConstantVelocityPredictor(sigma_rate=0.1), dt=0.001)
    human = ScriptedHuman("approach_stay_leave", seed=0, floor_z=-0.8)
    tick = ControlTick(0.001)
    q, qd = np.array(robot.q_home), np.zeros(7)
    problems = []
    for k in range(ticks):
        t = NEAR_FROM_S + k * 0.001
        tick.time, tick.q, tick.qd, tick.qd_previous = t, q, qd, qd
        tick.qd_nominal = 0.3 * np.cos(np.arange(7) + 2.0 * t)
        if tick.human is None or int(t * 30 + 1e-9) != int(tick.human.time * 30 + 1e-9):
            tick.human = human.observe(t)
        qd = filt(tick)
        if not filt.report.stopped:
            problem = filt.build_problem(filt.state)
            if problem.violation(filt.state.nominal) > 1e-12:
                problems.append(problem)
        q = q + qd * 0.001
    return problems


def time_backends(problems: list[Any]) -> tuple[dict[str, float], dict[str, float], int]:
    """Median solve time (us) per backend over ``problems``, the largest difference of each
    other backend's answers from daqp's (exact) where both solved, and how many reports differ
    from daqp's."""
    from hri_gym.safety.qp import BACKENDS, QPSolver

    times: dict[str, float] = {}
    answers: dict[str, list[Any]] = {}
    for backend in BACKENDS:
        solver = QPSolver(backend)
        for p in problems[: min(50, len(problems))]:  # warm-up
            solver.solve(p)
        solver = QPSolver(backend)
        sols = [solver.solve(p) for p in problems]
        answers[backend] = sols
        times[backend] = 1e6 * float(np.median([s.solve_time for s in sols])) if sols else float("nan")
    diff, unequal = {}, 0
    for backend in BACKENDS:
        if backend == "daqp":
            continue
        diff[backend] = 0.0
        for sa, sb in zip(answers[backend], answers["daqp"], strict=True):
            if sa.status != sb.status:
                unequal += 1
            elif sa.found:
                diff[backend] = max(diff[backend], float(np.abs(sa.x - sb.x).max()))
    return times, diff, unequal


def time_filter_tick(ticks: int) -> tuple[float, float]:
    """Median filter tick (us) and the stopped share: ``bench_filter.py``'s closed loop, ee,
    three regions, current + 50 constant-velocity poses."""
    from .bench_filter import run

    times, stopped = run(("ee",), ticks + 100, horizon=50)
    return float(np.median(times[100:])), stopped


def bare_step_us(steps: int = 2000) -> float:
    """Median time (us) of a bare ``mj_step`` of the table's scene with the person near, over
    blocks of 100 steps."""
    import mujoco

    env, *_ = near_scene(None)
    base = env.unwrapped
    m, d = base.model, mujoco.MjData(base.model)
    mujoco.mj_copyData(d, m, base.data)
    env.close()
    blocks = []
    for _ in range(max(steps // 100, 3)):
        t0 = time.perf_counter()
        for _ in range(100):
            mujoco.mj_step(m, d)
        blocks.append((time.perf_counter() - t0) / 100 * 1e6)
    return float(np.median(blocks))


def time_dqrobotics(ticks: int, solver: str | None = None) -> dict[str, float] | None:
    """Our tick against DQ Robotics' build of the same problem, both solved by ``solver`` (the
    default backend when None); None without dqrobotics."""
    try:
        import dqrobotics  # noqa: F401
    except ImportError:
        return None
    from .bench_filter_dqrobotics import run_case

    res = run_case(("ee",), ticks, solver=solver)
    ours, dq = float(np.median(res.ours)), float(np.median(res.dq))
    return {"ours_us": ours, "dq_us": dq, "speedup": dq / ours, "max_diff": res.max_dqd,
            "disagree": float(res.disagree)}


@contextmanager
def one_core() -> Iterator[None]:
    """Run the block on one CPU (so a BLAS thread pool cannot spread out)."""
    if not hasattr(os, "sched_getaffinity"):
        yield
        return
    before = os.sched_getaffinity(0)
    os.sched_setaffinity(0, {min(before)})
    try:
        yield
    finally:
        os.sched_setaffinity(0, before)


def time_predictors(repeats: int) -> dict[str, float]:
    """Median update time (us) on one core of the default learned and constant-velocity predictors."""
    from hri_gym.humans.prediction import ConstantVelocityPredictor, pretrained

    history, _ = near_person()
    out = {}
    with one_core():
        for name, pred in (("learned", pretrained()), ("constant", ConstantVelocityPredictor(sigma_rate=0.1))):
            arr, mask = history.array[-pred.history_length:], history.mask[-pred.history_length:]
            out[name] = _median_us(lambda p=pred, a=arr, m=mask: p.predict(a, m, made_at=4.5), repeats)
    return out


# -- RL throughput -----------------------------------------------------------------------------


def rl_throughput(algo: str, regime: str, steps: int) -> float:
    """Training steps per second of SB3 ``algo`` on StaticTarget-v0 (the training's control
    rate), ``SubprocVecEnv`` with 2 workers, behind the VFI filter for ``regime="vfi"``."""
    import torch
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import SubprocVecEnv

    from . import baselines_module

    rl = baselines_module("rl")
    train = baselines_module("train")
    algorithm_class, make_env = rl.algorithm_class, rl.make_env
    TRAIN_CONTROL_HZ, fit_rollout, hyperparameters = (
        train.TRAIN_CONTROL_HZ,
        train.fit_rollout,
        train.hyperparameters,
    )

    torch.set_num_threads(1)
    venv = make_vec_env(
        lambda: make_env("static_target", regime, control_hz=TRAIN_CONTROL_HZ), n_envs=2, seed=0,
        vec_env_cls=SubprocVecEnv,
    )
    try:
        hp = fit_rollout(hyperparameters(algo, steps), steps, 2)
        if algo == "sac":
            hp["learning_starts"] = min(hp["learning_starts"], steps // 4)
        model = algorithm_class(algo)("MlpPolicy", venv, seed=0, verbose=0, device="cpu", **hp)
        t0 = time.perf_counter()
        model.learn(total_timesteps=steps)
        wall = time.perf_counter() - t0
        return model.num_timesteps / wall
    finally:
        venv.close()


# -- the run -----------------------------------------------------------------------------------


def measure(quick: bool = False, rl: bool = True) -> dict[str, Any]:
    """Every number of the table, in one run (``quick``: far fewer samples, for tests)."""
    from hri_gym.safety import FilterConfig

    from .report import machine

    scale = 0.1 if quick else 1.0
    r: dict[str, Any] = {
        "machine": machine(),
        "time": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        "cpus_available": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count(),
        "load_average_1min": os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan"),
        "default_solver": FilterConfig().solver,
    }
    # Every env row over 5 s of the scene (25 blocks), all in the person's stay (t = 4-9 s; they
    # leave from 10 s): with 2 s (10 blocks) the filter rows' medians moved by 0.3x from run to
    # run on this VM.
    seconds = 5.0 * scale
    bare = time_env(None, seconds)
    r["mj_step_us"] = bare.mj_step_us
    runs = {"env_tick": bare, "env_tick_filter_cv": time_env("constant", seconds),
            "env_tick_filter_learned": time_env("learned", seconds),
            "env_tick_filter_cv_python": time_env("constant", seconds, compiled=False),
            "env_tick_filter_learned_python": time_env("learned", seconds, compiled=False)}
    scene = make_scene("constant")
    r["compiled_tick"] = scene.unwrapped.compiled_tick is not None  # the default tick the rows ran
    scene.close()
    for key, run in runs.items():
        r[f"{key}_us"] = run.tick_us
        r[f"{key}_paired_mj_step_us"] = run.mj_step_us
        r[f"{key}_vs_mj_step"] = run.ratio  # against the bare steps timed beside it
        r[f"rtf_{key.removeprefix('env_tick').strip('_') or 'no_filter'}"] = 1e3 / run.tick_us
        if key != "env_tick":
            r[f"{key}_stopped"] = run.stopped_share
    r["rtf_mj_step"] = 1e3 / r["mj_step_us"]
    r["geometry_query_us"] = time_geometry(int(3000 * scale))
    problems = filter_problems(int(2000 * scale))
    solve, diff, unequal = time_backends(problems)
    r["qp_problems"] = len(problems)
    for backend, us in solve.items():
        r[f"qp_solve_{backend}_us"] = us
    r["qp_backends_max_diff"] = max(diff.values(), default=0.0)
    for backend, d in diff.items():
        r[f"qp_diff_{backend}"] = d
    r["qp_backends_unequal_reports"] = unequal
    r["filter_tick_us"], r["filter_tick_stopped"] = time_filter_tick(int(3000 * scale))
    dq = time_dqrobotics(int(2000 * scale))
    if dq is not None:
        r["filter_tick_ours_vs_dq_us"] = dq["ours_us"]
        r["dqrobotics_tick_us"] = dq["dq_us"]
        r["dq_speedup"] = dq["speedup"]
        r["dq_max_diff"] = dq["max_diff"]
        r["dq_disagree_ticks"] = dq["disagree"]
        # The same with the compiled backend on both sides: what a solver without a library
        # call leaves of the gap (the build's share).
        bare_before = bare_step_us()
        compiled = time_dqrobotics(int(2000 * scale), solver="goldfarb_idnani")
        assert compiled is not None
        bare_at_dq = 0.5 * (bare_before + bare_step_us())
        r["filter_tick_ours_vs_dq_compiled_qp_us"] = compiled["ours_us"]
        r["dqrobotics_tick_compiled_qp_us"] = compiled["dq_us"]
        r["dq_speedup_compiled_qp"] = compiled["speedup"]
        # The compiled tick's filter (the default where it runs): what it adds to the env tick
        # in the table's scene, against DQ Robotics' tick of the bench's problem (the same
        # person, predictor and zones; the bench drives the hand into the torso zone). Its cost
        # in bare steps (the two paired ratios' difference) at the speed of bare steps timed
        # around DQ Robotics' run: absolute times from runs a minute apart moved 2x on this VM.
        r["dq_bare_mj_step_us"] = bare_at_dq
        r["compiled_filter_us"] = (r["env_tick_filter_cv_vs_mj_step"] - r["env_tick_vs_mj_step"]) * bare_at_dq
        r["dq_speedup_compiled_tick"] = r["dqrobotics_tick_compiled_qp_us"] / r["compiled_filter_us"]
    pred = time_predictors(int(2000 * scale))
    r["predictor_update_learned_us"] = pred["learned"]
    r["predictor_update_constant_us"] = pred["constant"]
    r["predictor_update_ms"] = pred["learned"] / 1e3
    if rl:
        try:
            import stable_baselines3  # noqa: F401
        except ImportError:
            rl = False
    if rl:
        steps = {"sac": max(int(600 * scale), 64), "ppo": max(int(1024 * scale), 64)}
        for algo in ("sac", "ppo"):
            for regime in ("none", "vfi"):
                r[f"rl_{algo}_{regime}_steps_per_s"] = rl_throughput(algo, regime, steps[algo])
    return r


def _bar(r: dict[str, Any], key: str) -> str:
    if key not in BARS or key not in r:
        return ""
    value, bar = r[key], BARS[key]
    at_least = key.startswith("dq_speedup")
    ok = value >= bar if at_least else value <= bar
    return f"{'met' if ok else 'NOT met'} ({'>=' if at_least else '<='} {bar:g})"


def table(r: dict[str, Any]) -> list[str]:
    """The markdown table of :func:`measure`'s numbers."""
    mj = r["mj_step_us"]
    rows: list[tuple[str, str, str, str, str]] = []

    def tick(label: str, key: str, rtf: str, ratio_key: str | None = None) -> None:
        us = r[key]
        # An env tick's ratio is to the bare steps timed beside it (time_env), not to the row above.
        ratio = f"{r[ratio_key] if ratio_key else us / mj:.2f}x"
        rows.append((label, f"{us:.1f} us", ratio, f"{r[rtf]:.1f}x", _bar(r, ratio_key or "")))

    tick("bare `mujoco.mj_step` (the env's model)", "mj_step_us", "rtf_mj_step")
    tick("env tick, no filter", "env_tick_us", "rtf_no_filter", "env_tick_vs_mj_step")
    how = "compiled tick" if r.get("compiled_tick") else "Python tick"
    tick(f"+ VFI filter, constant velocity ({how}, default)", "env_tick_filter_cv_us", "rtf_filter_cv",
         "env_tick_filter_cv_vs_mj_step")
    tick(f"+ VFI filter, default learned predictor ({how}, default)", "env_tick_filter_learned_us",
         "rtf_filter_learned", "env_tick_filter_learned_vs_mj_step")
    tick("+ VFI filter, constant velocity (Python tick)", "env_tick_filter_cv_python_us", "rtf_filter_cv_python",
         "env_tick_filter_cv_python_vs_mj_step")
    tick("+ VFI filter, default learned predictor (Python tick)", "env_tick_filter_learned_python_us",
         "rtf_filter_learned_python", "env_tick_filter_learned_python_vs_mj_step")
    rows.append(("geometry query (1 point, 51 poses)", f"{r['geometry_query_us']:.1f} us", "", "", ""))
    for key in sorted(k for k in r if k.startswith("qp_solve_")):
        backend = key.removeprefix("qp_solve_").removesuffix("_us")
        default = " (default)" if backend == r["default_solver"] else ""
        rows.append((f"QP solve, {backend}{default} ({r['qp_problems']} problems)", f"{r[key]:.1f} us", "", "", ""))
    for key in sorted(k for k in r if k.startswith("qp_diff_")):
        rows.append((f"QP answers, {key.removeprefix('qp_diff_')} against daqp: largest difference",
                     f"{r[key]:.1e} rad/s", "", "", ""))
    rows.append(("QP backends: reports unlike daqp's", f"{r['qp_backends_unequal_reports']}", "", "", ""))
    rows.append(("filter tick (VFIController alone, closed loop)", f"{r['filter_tick_us']:.1f} us", "", "",
                 f"stopped {r['filter_tick_stopped']:.1%}"))
    if "dqrobotics_tick_us" in r:
        rows.append(("our tick, same problem as DQ Robotics", f"{r['filter_tick_ours_vs_dq_us']:.1f} us", "", "", ""))
        rows.append(("DQ Robotics' tick", f"{r['dqrobotics_tick_us']:.1f} us",
                     f"{r['dq_speedup']:.2f}x ours", "", _bar(r, "dq_speedup")))
        rows.append(("our tick / DQ Robotics' tick, both with goldfarb_idnani",
                     f"{r['filter_tick_ours_vs_dq_compiled_qp_us']:.1f} / {r['dqrobotics_tick_compiled_qp_us']:.1f} us",
                     f"{r['dq_speedup_compiled_qp']:.2f}x ours", "", ""))
        if "dq_speedup_compiled_tick" in r:
            rows.append(("compiled tick's filter (the env tick's ratios with it less without, times a bare step "
                         "timed around DQ Robotics' run) / DQ Robotics' tick, goldfarb_idnani",
                         f"{r['compiled_filter_us']:.1f} / {r['dqrobotics_tick_compiled_qp_us']:.1f} us",
                         f"{r['dq_speedup_compiled_tick']:.2f}x ours", "", _bar({**r, "dq_speedup": r["dq_speedup_compiled_tick"]}, "dq_speedup")))
        rows.append(("ours vs DQ Robotics: largest answer difference", f"{r['dq_max_diff']:.1e} rad/s",
                     f"{r['dq_disagree_ticks']:.0f} ticks differ", "", "<= 1e-6" if r["dq_max_diff"] <= 1e-6 else "NOT <= 1e-6"))
    else:
        rows.append(("DQ Robotics' tick", "not measured (pip install --pre dqrobotics)", "", "", ""))
    rows.append(("predictor update, default learned (one core)", f"{r['predictor_update_learned_us']:.0f} us", "", "",
                 _bar(r, "predictor_update_ms")))
    rows.append(("predictor update, constant velocity (one core)", f"{r['predictor_update_constant_us']:.0f} us", "", "", ""))
    for algo in ("sac", "ppo"):
        for regime, label in (("none", "no filter"), ("vfi", "VFI filter")):
            key = f"rl_{algo}_{regime}_steps_per_s"
            if key in r:
                rows.append((f"RL training, {algo.upper()}, {label} (2 workers, 500 Hz)", f"{r[key]:.0f} steps/s", "", "", ""))
    lines = [
        "| what | per call | vs bare mj_step | real-time factor | bar |",
        "|---|---|---|---|---|",
    ]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return lines


def run_perf(out: Path, quick: bool = False) -> int:
    r = measure(quick=quick)
    header = [
        "# hri-gym performance: the control tick against its physics",
        "",
        f"{r['time']}; {r['machine']}; {r['cpus_available']} CPUs available; "
        f"1-min load average at the start {r['load_average_1min']:.2f}; default QP backend {r['default_solver']}",
        "",
        "Scene: StaticTarget-v0, scripted person near (approach_stay_leave, seed 0, from "
        f"t = {NEAR_FROM_S:g} s), go-to-target nominal, three regions, 1 kHz control. Each env "
        "tick's ratio is the median, over blocks of 10 policy steps, of the block's time over as many "
        "bare `mj_step` calls timed right after it from the env's state (the first row is the "
        "no-filter run's bare median); the real-time factor is 1 ms over the tick.",
        "",
    ]
    lines = header + table(r)
    text = "\n".join(lines) + "\n"
    print(text)
    out.mkdir(parents=True, exist_ok=True)
    (out / "perf.md").write_text(text)
    (out / "perf.json").write_text(json.dumps(r, indent=2, sort_keys=True) + "\n")
    print(f"written {out / 'perf.md'} and {out / 'perf.json'}")
    return 0
