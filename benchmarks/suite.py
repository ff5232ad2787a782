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
import os
import sys
import time
from pathlib import Path
from typing import Any

from hri_gym.humans.prediction.registry import VAE_PREDICTORS

from . import report  # pandas: a missing bench extra fails here, before any episode runs
from .episode import (
    FORECAST_EVERY,
    TABLE_HEIGHT,
    TimedPredictor,
    _agent_name,
    agent_available,
    clip_available,
    contact_speed,
    perception_model,
    run_spec,
    score_forecasts,
    vae_available,
)
from .runner import _Progress, execute
from .spec import (
    RECORDED_PREFIXES,
    ExperimentError,
    episode_specs,
    experiment_names,
    resolve,
)
from .storage import check_writable, load_result, load_results, write_result

__all__ = [
    "DEFAULT_OUT",
    "FORECAST_EVERY",
    "TABLE_HEIGHT",
    "TimedPredictor",
    "agent_available",
    "check_writable",
    "clip_available",
    "contact_speed",
    "execute",
    "load_result",
    "load_results",
    "main",
    "parse_seeds",
    "perception_model",
    "run_spec",
    "run_suite",
    "score_forecasts",
    "vae_available",
    "write_result",
]

DEFAULT_OUT = Path("runs/bench")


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
        from .perf import run_perf

        try:
            check_writable(args.out)
        except OSError as err:
            print(f"hri-gym bench: error: {err}", file=sys.stderr)
            return 2
        return run_perf(args.out, quick=args.quick)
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
    return run_suite(
        experiments,
        args.out,
        seeds=args.seeds,
        quick=args.quick,
        workers=args.workers,
        backend=args.backend,
        ray_address=args.ray_address,
        restart=args.restart,
        plots=not args.no_plots,
    )


def run_suite(
    experiments: list[Any],
    out: Path,
    *,
    seeds: list[int] | None = None,
    quick: bool = False,
    workers: int = 1,
    backend: str = "process",
    ray_address: str | None = None,
    restart: bool = False,
    plots: bool = True,
) -> int:
    """Run ``experiments`` (:class:`benchmarks.spec.Experiment`) into ``out`` and write the tables;
    ``seeds`` default to each experiment's (its quick seeds with ``quick``). Returns the exit status
    (0 all episodes ok, 1 some failed, 2 a backend error, 130 interrupted)."""
    t_start = time.perf_counter()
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
        exp_seeds = seeds or list(range(exp.quick_seeds if quick else exp.seeds))
        specs = episode_specs(exp, exp_seeds, quick, series_seed=exp_seeds[0])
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
        stored = None if restart else load_result(out, spec["key"])
        if stored is not None and stored.get("status") == "ok":
            results[spec["key"]] = stored
        else:
            todo.append(spec)
    for stale in (out / "episodes").glob("*.json.tmp*"):
        stale.unlink(missing_ok=True)  # left by an interrupted run
    print(
        f"{len(all_specs)} episodes ({len(results)} stored, {len(todo)} to run) with "
        f"{workers} worker(s), backend {backend}; results in {out}",
        file=sys.stderr,
    )
    progress = _Progress(len(all_specs), len(results))

    def on_result(result: dict[str, Any]) -> None:
        write_result(out, result)
        results[result["key"]] = result
        progress.update(result)

    try:
        execute(todo, workers, backend, ray_address, on_result)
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
        plots=plots,
        elapsed=time.perf_counter() - t_start,
        quick=quick,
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
