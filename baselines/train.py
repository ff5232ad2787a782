"""`python -m baselines.train`: train a SAC, PPO or PPO-Lagrangian agent on an hri-gym task, with or without the filter.

Usage::

    python -m baselines.train --algo sac --task static_target --regime none   # or: hri-gym train-agent ...
    python -m baselines.train --algo ppo --task pick_place --regime vfi --steps 100000 --ship
    python -m baselines.train ... --resume        # continue an interrupted run from its checkpoint

Writes ``OUT/model.zip``, ``OUT/model.vecnormalize.pkl`` (the observation normaliser the policy
needs) and ``OUT/model.json`` (how it was made), ``OUT/checkpoints/`` and
``OUT/tb/`` (TensorBoard: ``tensorboard --logdir OUT/tb``). ``--ship`` copies the policy and its
record to ``baselines/policies/<task>-<algo>-<regime>-s<seed>.zip``, where the benchmark finds it
(it runs every shipped seed). The record holds the command line, the wall time and steps/s.

Training aids (baselines/wrappers.py; they leave the task as it is measured): ``--observation
features`` (target and cube relative to the end-effector, computed from the raw observation, so
the policy acts on the registered env), ``--random-start STEPS`` (episodes begin after a random
drift), ``--person-curriculum EPISODES``, ``--person-absent-share P`` and ``--human out_of_reach``
(no person near).
``--algo ppo_lag`` is PPO-Lagrangian (baselines/lagrangian.py) with ``--cost-limit`` and
``--lambda-lr``. ``--algo ppo_bc`` first pre-trains the policy by DAgger on the task's scripted
teacher (baselines/imitation.py; ``--dagger-rounds``, ``--dagger-episodes``, ``--dagger-epochs``,
in the same training env), then trains it with PPO for ``--steps``, the actor held for the first
``--critic-warmup`` of them and the observation normaliser held throughout.
"""

from __future__ import annotations

import argparse
import copy
import json
import re
import shlex
import shutil
import sys
import time
from collections import deque
from pathlib import Path
from typing import Any

import numpy as np

from .imitation import DaggerConfig
from .lagrangian import DEFAULT_COST_LIMIT, DEFAULT_LAMBDA_LR
from .rl import (
    ALGORITHMS,
    HYPERPARAMETERS,
    REGIMES,
    TASKS,
    VFI_OPTIONS,
    algorithm_class,
    make_env,
    normalizer_path,
    policy_path,
)
from .wrappers import OBSERVATIONS, wrap_for_training

#: Default budgets (env steps): each trains in minutes to a quarter of an hour on one core here.
DEFAULT_STEPS = {"sac": 60_000, "ppo": 200_000, "ppo_lag": 200_000, "ppo_bc": 100_000}
#: Training runs the control loop (and the filter) at this rate to halve the simulation cost;
#: the policy acts at 50 Hz either way and is evaluated at the envs' default 1 kHz.
TRAIN_CONTROL_HZ = 500.0
CHECKPOINT = re.compile(r"model_(\d+)_steps\.zip$")


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m baselines.train", description=__doc__.split("\n")[0])
    p.add_argument("--algo", required=True, choices=ALGORITHMS)
    p.add_argument("--task", required=True, choices=list(TASKS))
    p.add_argument("--regime", default="none", choices=REGIMES, help="none: the bare env; vfi: behind the VFI filter")
    p.add_argument("--steps", type=int, default=None, help=f"env steps (default {DEFAULT_STEPS})")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--n-envs", type=int, default=2, help="environments in the vectorised env (default 2)")
    p.add_argument("--subproc", action="store_true", help="one process per env (default: all in this one)")
    p.add_argument("--control-hz", type=float, default=TRAIN_CONTROL_HZ)
    p.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    p.add_argument("--checkpoints", type=int, default=10, help="checkpoints over the run (default 10)")
    p.add_argument("--out", type=Path, default=None, help="run folder (default runs/rl/<task>-<algo>-<regime>-s<seed>)")
    p.add_argument("--resume", action="store_true", help="continue from the run folder's last checkpoint")
    p.add_argument("--ship", action="store_true", help="copy the trained policy to baselines/policies/")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--human", default=None, help="the person in training (default: the env's; out_of_reach: none near)")
    p.add_argument("--observation", default="raw", choices=OBSERVATIONS,
                   help="features: the raw observation plus target/cube relative to the end-effector")
    p.add_argument("--random-start", type=int, default=0, metavar="STEPS",
                   help="start episodes after up to STEPS steps of random drift (default 0: off)")
    p.add_argument("--person-curriculum", type=int, default=0, metavar="EPISODES",
                   help="person out of reach in a share of episodes falling to 0 over EPISODES per env")
    p.add_argument("--person-absent-share", type=float, default=0.0, metavar="P",
                   help="person out of reach in a share P of the episodes throughout (default 0)")
    p.add_argument("--episode-steps", type=int, default=0, metavar="STEPS",
                   help="truncate training episodes after STEPS steps (default 0: the registered limit)")
    p.add_argument("--cost-limit", type=float, default=DEFAULT_COST_LIMIT,
                   help=f"ppo_lag: episode cost limit, steps inside (default {DEFAULT_COST_LIMIT})")
    p.add_argument("--lambda-lr", type=float, default=DEFAULT_LAMBDA_LR,
                   help=f"ppo_lag: dual learning rate (default {DEFAULT_LAMBDA_LR})")
    p.add_argument("--dagger-rounds", type=int, default=DaggerConfig.rounds,
                   help=f"ppo_bc: DAgger rounds after the teacher's own (default {DaggerConfig.rounds})")
    p.add_argument("--dagger-episodes", type=int, default=DaggerConfig.episodes,
                   help=f"ppo_bc: episodes per DAgger round (default {DaggerConfig.episodes})")
    p.add_argument("--dagger-epochs", type=int, default=DaggerConfig.epochs,
                   help=f"ppo_bc: passes over the data set per DAgger refit (default {DaggerConfig.epochs})")
    p.add_argument("--critic-warmup", type=int, default=10_000, metavar="STEPS",
                   help="ppo_bc: PPO's first STEPS steps fit only the value function (default 10000)")
    return p


def hyperparameters(algo: str, steps: int) -> dict[str, Any]:
    """A copy of :data:`HYPERPARAMETERS` for a run of ``steps`` (SAC starts learning by half
    of a short run; stable-baselines3 edits the dicts it is given, hence the copy)."""
    hp = copy.deepcopy(HYPERPARAMETERS[algo])
    if algo == "sac":
        hp["learning_starts"] = min(hp["learning_starts"], steps // 2)
    return hp


def fit_rollout(hp: dict[str, Any], steps: int, n_envs: int) -> dict[str, Any]:
    """PPO's rollout shortened for a run shorter than one rollout (a smoke test)."""
    if "n_steps" in hp and hp["n_steps"] * n_envs > steps:
        hp["n_steps"] = max(steps // n_envs, 8)
        hp["batch_size"] = hp["n_steps"] * n_envs
    return hp


def latest_checkpoint(folder: Path) -> tuple[Path, int] | None:
    """The newest complete checkpoint in ``folder`` and its step count, or None.

    A run killed while writing leaves a truncated zip (and, with a replay buffer, possibly no
    buffer beside it): such a checkpoint is skipped for the one before it."""
    import zipfile

    found = [(p, int(m.group(1))) for p in folder.glob("model_*_steps.zip") if (m := CHECKPOINT.search(p.name))]
    for path, steps in sorted(found, key=lambda x: -x[1]):
        try:
            with zipfile.ZipFile(path) as z:
                if z.testzip() is None and "data" in z.namelist():
                    return path, steps
        except (zipfile.BadZipFile, OSError):
            pass
        print(f"note: checkpoint {path.name} is incomplete; using an earlier one", file=sys.stderr)
    return None


class _EpisodeStats:
    """Returns and costs (steps inside a safe distance) of finished episodes, per env."""

    def __init__(self, n_envs: int) -> None:
        self.cost = np.zeros(n_envs)
        self.returns: deque[float] = deque(maxlen=20)
        self.costs: deque[float] = deque(maxlen=20)
        self.episodes = 0


def _callbacks(args: argparse.Namespace, out: Path, steps: int, stats: _EpisodeStats) -> list[Any]:
    from stable_baselines3.common.callbacks import BaseCallback, CheckpointCallback

    class Stats(BaseCallback):
        def _on_step(self) -> bool:
            for i, info in enumerate(self.locals["infos"]):
                stats.cost[i] += float(info.get("cost", 0.0))
                if "episode" in info:
                    stats.returns.append(float(info["episode"]["r"]))
                    stats.costs.append(stats.cost[i])
                    stats.cost[i] = 0.0
                    stats.episodes += 1
                    self.logger.record("rollout/ep_cost_steps", float(np.mean(stats.costs)))
            return True

    class Checkpoints(CheckpointCallback):
        """Checkpoints; only the newest replay buffer is kept (each is tens of MB)."""

        def _on_step(self) -> bool:
            keep = super()._on_step()
            buffers = sorted(
                (out / "checkpoints").glob("model_replay_buffer_*_steps.pkl"),
                key=lambda p: int(p.stem.split("_")[-2]),
            )
            for old in buffers[:-1]:
                old.unlink(missing_ok=True)
            return keep

    every = max(steps // max(args.checkpoints, 1) // args.n_envs, 1)
    return [
        Checkpoints(
            save_freq=every, save_path=str(out / "checkpoints"), name_prefix="model",
            save_replay_buffer=args.algo == "sac", save_vecnormalize=True,
        ),
        Stats(),
    ]


def train(args: argparse.Namespace, argv: list[str] | None = None) -> dict[str, Any]:
    """Run the training ``args`` describe (``argv``: the command line, for the record)."""
    import stable_baselines3 as sb3
    import torch
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecNormalize

    torch.set_num_threads(args.threads)
    steps = args.steps or DEFAULT_STEPS[args.algo]
    out: Path = args.out or Path("runs/rl") / f"{args.task}-{args.algo}-{args.regime}-s{args.seed}"
    ckpt = latest_checkpoint(out / "checkpoints")
    if ckpt and not args.resume:
        raise SystemExit(
            f"{out} holds checkpoints of an earlier run (last {ckpt[0].name}); pass --resume to "
            "continue it, or choose another --out"
        )
    out.mkdir(parents=True, exist_ok=True)
    cls = algorithm_class(args.algo)
    task, regime, hz = args.task, args.regime, args.control_hz
    env_options: dict[str, Any] = {"control_hz": hz} | ({"human": args.human} if args.human else {})
    aids = {"observation": args.observation, "random_start": args.random_start,
            "person_curriculum": args.person_curriculum, "person_absent_share": args.person_absent_share,
            "episode_steps": args.episode_steps}
    def make_one() -> Any:
        return wrap_for_training(make_env(task, regime, **env_options), task, **aids)

    venv = make_vec_env(
        make_one,
        n_envs=args.n_envs,
        seed=args.seed,
        vec_env_cls=SubprocVecEnv if args.subproc else DummyVecEnv,
    )
    try:
        import tensorboard  # noqa: F401

        tb: str | None = str(out / "tb")
    except ImportError:
        tb = None
        print("note: tensorboard is not installed; no TensorBoard logs", file=sys.stderr)
    progress = not args.no_progress
    if progress:
        try:
            import rich  # noqa: F401
            import tqdm  # noqa: F401
        except ImportError:
            progress = False
    penalty = None
    if args.algo == "ppo_lag":
        from .lagrangian import CostPenalty, LagrangeMultiplier

        saved = out / "lagrangian.json"
        multiplier = (
            LagrangeMultiplier.load(saved) if args.resume and saved.is_file()
            else LagrangeMultiplier(cost_limit=args.cost_limit, lr=args.lambda_lr)
        )
        venv = penalty = CostPenalty(venv, multiplier)
    stats_file = out / "checkpoints" / f"model_vecnormalize_{ckpt[1]}_steps.pkl" if ckpt else None
    if ckpt and args.resume and stats_file is not None and stats_file.is_file():
        venv = VecNormalize.load(str(stats_file), venv)
    else:
        # Observations mix radians, m/s and metres. PPO's value targets also get scaled
        # returns; SAC learns from the raw reward (scaling it changes its entropy trade-off).
        venv = VecNormalize(
            venv, norm_obs=True, norm_reward=args.algo != "sac", clip_obs=10.0,
            gamma=HYPERPARAMETERS[args.algo]["gamma"],
        )
    if ckpt and args.resume:
        model = cls.load(ckpt[0], env=venv, device="cpu", tensorboard_log=tb)
        buffer = out / "checkpoints" / f"model_replay_buffer_{ckpt[1]}_steps.pkl"
        if args.algo == "sac" and buffer.is_file():
            model.load_replay_buffer(buffer)
        elif args.algo == "sac":
            print(f"note: no replay buffer beside {ckpt[0].name}; SAC continues with an empty one", file=sys.stderr)
        print(f"resuming from {ckpt[0]} ({ckpt[1]} of {steps} steps)", file=sys.stderr)
    else:
        hp = fit_rollout(hyperparameters(args.algo, steps), steps, args.n_envs)
        model = cls("MlpPolicy", venv, seed=args.seed, device="cpu", tensorboard_log=tb, verbose=0, **hp)
    imitation = _imitate(args, model, venv, make_one) if args.algo == "ppo_bc" and not (ckpt and args.resume) else None
    if args.algo == "ppo_bc":
        # The imitated actor is a function of the normalised observation: the normaliser stays
        # as the imitation fitted it (PPO's own rollouts would move the statistics under it).
        venv.training = False
    done = int(model.num_timesteps)
    stats = _EpisodeStats(args.n_envs)
    t0 = time.perf_counter()
    callbacks = _callbacks(args, out, steps, stats)
    if args.algo == "ppo_bc":  # on resume too: the warm-up counts the run's steps
        from .imitation import critic_warmup

        callbacks.append(critic_warmup(args.critic_warmup))
    if penalty is not None:
        from .lagrangian import lagrangian_callback

        callbacks.append(lagrangian_callback(penalty, out / "lagrangian.json"))
    if steps > done:
        model.learn(
            total_timesteps=steps - done,
            callback=callbacks,
            reset_num_timesteps=not (ckpt and args.resume),
            tb_log_name=f"{args.algo}",
            progress_bar=progress,
        )
    wall_s = time.perf_counter() - t0
    minutes = wall_s / 60.0
    model.save(out / "model.zip")
    venv.save(str(out / "model.vecnormalize.pkl"))
    venv.close()
    record = {
        "algo": args.algo,
        "task": task,
        "env": TASKS[task],
        "regime": regime,
        "filter": VFI_OPTIONS if regime == "vfi" else None,
        "steps": int(model.num_timesteps),
        "seed": args.seed,
        "n_envs": args.n_envs,
        "control_hz": hz,
        "hyperparameters": fit_rollout(hyperparameters(args.algo, steps), steps, args.n_envs),
        "command": "python -m baselines.train " + shlex.join(sys.argv[1:] if argv is None else argv),
        "train_minutes_this_run": round(minutes, 2),
        "train_wall_s_this_run": round(wall_s, 1),
        "steps_per_s_this_run": round((int(model.num_timesteps) - done) / wall_s, 1) if wall_s > 0 else None,
        "human": args.human,
        **aids,
        "lagrangian": None if penalty is None else {
            "cost_limit": penalty.multiplier.cost_limit,
            "lambda_lr": penalty.multiplier.lr,
            "lambda_final": penalty.multiplier.value,
            "updates": len(penalty.multiplier.history),
            "history_last": penalty.multiplier.history[-10:],
        },
        "imitation": imitation,
        "resumed_from": ckpt[1] if ckpt and args.resume else None,
        "episodes_this_run": stats.episodes,
        "last_episodes_return_mean": float(np.mean(stats.returns)) if stats.returns else None,
        "last_episodes_cost_steps_mean": float(np.mean(stats.costs)) if stats.costs else None,
        "observation_space": list(model.observation_space.shape),
        "action_space": list(model.action_space.shape),
        "stable_baselines3": sb3.__version__,
        "torch": torch.__version__,
    }
    (out / "model.json").write_text(json.dumps(record, indent=2))
    if args.ship:
        dest = policy_path(task, args.algo, regime, seed=args.seed)
        dest.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(out / "model.zip", dest)
        shutil.copyfile(out / "model.vecnormalize.pkl", normalizer_path(dest))
        dest.with_suffix(".json").write_text(json.dumps(record, indent=2))
        record["shipped_to"] = str(dest)
    return record


def _imitate(args: argparse.Namespace, model: Any, normalizer: Any, make_one: Any) -> dict[str, Any]:
    """``ppo_bc``: DAgger pre-training of ``model`` on one more env of the training's kind;
    what it did, for the record (its wall time is not in the run's steps/s)."""
    from dataclasses import asdict

    from .imitation import dagger

    cfg = DaggerConfig(rounds=args.dagger_rounds, episodes=args.dagger_episodes, epochs=args.dagger_epochs)
    env = make_one()
    try:
        log = dagger(model, normalizer, env, args.task, cfg, args.seed)
    finally:
        env.close()
    print(f"DAgger: {len(log.rounds)} rounds in {log.wall_s:.0f} s; last round's places "
          f"{log.rounds[-1]['places_mean']:.2f}", file=sys.stderr)
    return {"method": "dagger", "config": asdict(cfg), "wall_s": round(log.wall_s, 1), "rounds": log.rounds,
            "critic_warmup_steps": args.critic_warmup}


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    if args.n_envs < 1 or (args.steps is not None and args.steps < 1):
        print("error: --n-envs and --steps must be >= 1", file=sys.stderr)
        return 2
    try:
        record = train(args, argv)
    except ImportError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    print(json.dumps(record, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
