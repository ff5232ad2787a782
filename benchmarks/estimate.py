"""Estimate the wall time of a full benchmark run from the episodes of an earlier (quick) run.

Usage::

    python -m benchmarks.estimate runs/quick [--workers 2] [--experiments prediction,faults]
    python -m benchmarks.estimate benchmarks/results/2026-12-14-full --scale 2.4

Each stored episode gives a cost ratio, worker seconds per simulated second
(``wall_s / duration``). Episodes are grouped by cost class (:func:`cost_class`: the method,
whether the predictor runs the VAE, an RL policy or not, perceived people or not); the full run's
episodes (:func:`benchmarks.spec.episode_specs` with each experiment's ``seeds`` and
``duration``) get their class's median ratio (the overall median where the class was not seen)
times ``--scale`` (e.g. the speed ratio of the machine the episodes came from to this one).
The estimate is ``sum(duration * ratio) / workers``: the pool keeps every worker busy until the
queue drains. Wall-clock measurements on a shared machine carry its load; say which.
"""

from __future__ import annotations

import argparse
import json
import statistics
from pathlib import Path
from typing import Any

from hri_gym.humans.prediction.registry import VAE_PREDICTORS

from .spec import episode_specs, experiment_names, resolve


def cost_class(spec: dict[str, Any]) -> tuple[str, bool, bool, bool]:
    """What an episode's cost per simulated second depends on most."""
    vae = spec.get("method", "vfi") == "vfi" and spec.get("predictor") in VAE_PREDICTORS
    return (spec.get("method", "vfi"), vae, spec.get("policy") == "agent", spec.get("people") == "perceived")


def ratios(folder: Path) -> dict[tuple[str, bool, bool, bool], list[float]]:
    """Worker seconds per simulated second of the ok episodes in ``folder/episodes`` (or, for a
    folder of committed results without them, its ``episodes.csv``)."""
    out: dict[tuple[str, bool, bool, bool], list[float]] = {}
    if not (folder / "episodes").is_dir() and (folder / "episodes.csv").is_file():
        import csv

        with (folder / "episodes.csv").open() as f:
            for row in csv.DictReader(f):
                if row["status"] == "ok" and float(row["duration"] or 0) > 0:
                    spec = {"method": row.get("method") or "vfi", "predictor": row["predictor"],
                            "people": row.get("people") or "scripted"}
                    out.setdefault(cost_class(spec), []).append(float(row["wall_s"]) / float(row["duration"]))
        return out
    for path in sorted((folder / "episodes").glob("*.json")):
        try:
            r = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError):
            continue
        if r.get("status") != "ok" or not r["spec"].get("duration"):
            continue
        out.setdefault(cost_class(r["spec"]), []).append(float(r["wall_s"]) / float(r["spec"]["duration"]))
    return out


def estimate(folder: Path, names: list[str], workers: int, scale: float) -> list[dict[str, Any]]:
    """Per experiment: full-run episodes, simulated seconds, estimated worker and wall seconds."""
    seen = ratios(folder)
    if not seen:
        raise SystemExit(f"no finished episodes in {folder}/episodes to estimate from")
    overall = statistics.median(v for vals in seen.values() for v in vals)
    rows = []
    for name in names:
        exp = resolve(name)
        specs = episode_specs(exp, list(range(exp.seeds)), quick=False, series_seed=0)
        work = sum(
            s["duration"] * scale * (statistics.median(seen[c]) if (c := cost_class(s)) in seen else overall)
            for s in specs
        )
        rows.append({
            "experiment": name, "episodes": len(specs), "simulated_s": sum(s["duration"] for s in specs),
            "worker_s": work, "wall_s": work / workers,
        })
    return rows


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("results", type=Path, help="a run's output folder (with episodes/)")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--scale", type=float, default=1.0, help="factor on the measured ratios")
    p.add_argument("--experiments", default="", help="comma-separated names (default: all)")
    args = p.parse_args(argv)
    names = [n for n in args.experiments.split(",") if n] or experiment_names()
    rows = estimate(args.results, names, args.workers, args.scale)
    for r in rows:
        print(f"{r['experiment']:<12} {r['episodes']:>5} episodes {r['simulated_s']:>8.0f} sim-s "
              f"{r['worker_s']:>8.0f} worker-s {r['wall_s'] / 60:>6.1f} min")
    total = sum(r["wall_s"] for r in rows)
    print(f"{'total':<12} {sum(r['episodes'] for r in rows):>5} episodes, about {total / 60:.1f} min "
          f"with {args.workers} worker(s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
