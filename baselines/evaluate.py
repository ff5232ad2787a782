"""`python -m baselines.evaluate`: success of trained policies on their task, with or without a person.

Usage::

    python -m baselines.evaluate baselines/policies/static_target-sac-none-s0.zip --episodes 10
    python -m baselines.evaluate runs/rl/*/model.zip --human out_of_reach --seconds 20
    python -m baselines.evaluate runs/rl/RUN --curve     # every checkpoint of a finished run

Success as the benchmark counts it: static target, the end-effector ends within 5 cm of its
target; pick-and-place, the number of cubes placed (cycles). Episodes run at the envs' default
1 kHz control rate, seeds ``0..episodes-1``.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hri_gym.constants import SUCCESS_DISTANCE
from hri_gym.rollout import run_episode as rollout_episode

from .rl import Agent, load_agent, make_env, task_of


@dataclass
class Evaluation:
    """Per-episode outcomes of one policy (see :func:`evaluate`)."""

    policy: str
    task: str
    regime: str
    human: str | None
    seconds: float
    final_error: list[float] = field(default_factory=list)
    cycles: list[int] = field(default_factory=list)
    cost_steps: list[float] = field(default_factory=list)

    @property
    def success(self) -> float:
        if self.task == "pick_place":
            return float(np.mean([c >= 1 for c in self.cycles]))
        return float(np.mean([e <= SUCCESS_DISTANCE for e in self.final_error]))

    def summary(self) -> dict[str, Any]:
        out = asdict(self)
        out["success"] = self.success
        out["cycles_mean"] = float(np.mean(self.cycles)) if self.cycles else None
        return out


def _outcome(info: Any) -> dict[str, Any]:
    return {
        "target_error": float(info["target_error"]),
        "places": int(info.get("places", 0)),
        "cost": float(info.get("cost", 0.0)),
    }


def run_episode(agent: Agent, env: Any, seed: int, steps: int) -> tuple[float, int, float]:
    """One episode of at most ``steps`` through the project's one episode loop
    (:func:`hri_gym.rollout.run_episode`): (final target error m, places, cost steps)."""
    rec = rollout_episode(env, agent, seed=seed, max_steps=steps, row=_outcome, summarize=False)
    last = rec.rows[-1]
    # rows[0] is the reset's info; the cost counts the steps.
    return last["target_error"], last["places"], sum(r["cost"] for r in rec.rows[1:])


def evaluate(
    path: str | Path,
    episodes: int = 10,
    seconds: float | None = None,
    human: str | None = None,
    regime: str | None = None,
    first_seed: int = 0,
) -> Evaluation:
    """Run the policy at ``path`` for ``episodes`` episodes of ``seconds`` (default: the
    benchmark's, 9 s static target, 20 s pick-and-place) with ``human`` (default: the env's
    person) behind the filter of ``regime`` (default: the regime it was trained in)."""
    agent = load_agent(path)
    task = agent.record.get("task") or task_of(str(agent.record.get("env")))
    regime = regime or agent.record.get("regime", "none")
    seconds = seconds if seconds is not None else (20.0 if task == "pick_place" else 9.0)
    options: dict[str, Any] = {} if human is None else {"human": human}
    env = make_env(task, str(regime), **options)
    load_agent(path, env=env)  # checks the spaces
    steps = round(seconds / float(env.unwrapped.dt))  # type: ignore[attr-defined]
    ev = Evaluation(str(path), task, str(regime), human, seconds)
    try:
        for i in range(episodes):
            err, places, cost = run_episode(agent, env, first_seed + i, steps)
            ev.final_error.append(err)
            ev.cycles.append(places)
            ev.cost_steps.append(cost)
    finally:
        env.close()
    return ev


def checkpoint_policies(run: Path, into: Path) -> list[tuple[int, Path]]:
    """The checkpoints of the finished training run ``run`` (``run/model.json`` gives their
    record) as policy files in ``into``, with the final model: ``[(steps, path), ...]``."""
    import shutil

    from .rl import normalizer_path
    from .train import CHECKPOINT

    if not (run / "model.json").is_file():
        raise SystemExit(
            f"error: {run} has no model.json: --curve takes the folder of a finished "
            "`python -m baselines.train --out` run (it writes model.json at the end)"
        )
    record = (run / "model.json").read_text()
    found = []
    for ckpt in (run / "checkpoints").glob("model_*_steps.zip"):
        m = CHECKPOINT.search(ckpt.name)
        norm = run / "checkpoints" / f"model_vecnormalize_{m.group(1)}_steps.pkl" if m else None
        if m and norm is not None and norm.is_file():
            dest = into / f"model_{m.group(1)}.zip"
            shutil.copyfile(ckpt, dest)
            shutil.copyfile(norm, normalizer_path(dest))
            dest.with_suffix(".json").write_text(record)
            found.append((int(m.group(1)), dest))
    final_steps = int(json.loads(record)["steps"])
    if all(steps != final_steps for steps, _ in found):
        found.append((final_steps, run / "model.zip"))
    return sorted(found)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m baselines.evaluate", description=__doc__.split("\n")[0])
    p.add_argument("policies", nargs="+", type=Path, help="policy files (with --curve: run folders)")
    p.add_argument("--curve", action="store_true", help="evaluate every checkpoint of each run folder")
    p.add_argument("--episodes", type=int, default=10)
    p.add_argument("--seconds", type=float, default=None)
    p.add_argument("--human", default=None, help="scenario or clip (default: the env's); out_of_reach: no person near")
    p.add_argument("--regime", default=None, help="filter at evaluation (default: the training regime)")
    args = p.parse_args(argv)
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        jobs: list[tuple[int | None, Path]] = []
        for path in args.policies:
            jobs += list(checkpoint_policies(path, Path(tmp))) if args.curve else [(None, path)]
        for steps, path in jobs:
            ev = evaluate(path, args.episodes, args.seconds, args.human, args.regime)
            s = ev.summary()
            keys = ("policy", "regime", "human", "seconds", "success", "cycles_mean")
            print(json.dumps({"steps": steps} | {k: s[k] for k in keys}
                             | {"final_error_mean": round(float(np.mean(ev.final_error)), 4),
                                "cost_steps_mean": float(np.mean(ev.cost_steps))}), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
