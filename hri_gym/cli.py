"""The `hri-gym` command: run an episode and write its video, plot and CSV; list and fetch data."""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

from hri_gym.constants import DEFAULT_BACKEND, DEFAULT_D_SAFE, REGIONS
from hri_gym.humans.prediction.registry import PREDICTORS, canonical_name, make_predictor

if TYPE_CHECKING:
    import gymnasium as gym

ENV_IDS = {"static": "hri_gym/StaticTarget-v0", "pick_place": "hri_gym/PickPlace-v0"}


def _seed(text: str) -> int:
    """A ``--seed``: a whole number >= 0 (what Gymnasium's ``reset`` takes)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a whole number >= 0; got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0 (Gymnasium seeds are non-negative); got {value}")
    return value


def _predictor(text: str) -> str:
    """A ``--predictor``: a name of the predictor registry (the bench's names), or an old alias."""
    try:
        name = canonical_name(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None
    if name != text:
        print(f"hri-gym: note: --predictor {text} is now called {name}", file=sys.stderr)
    return name


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="hri-gym",
        description="Human-aware collision avoidance for robot arms. With no command, runs the "
        "demo episode (`run`): a Panda holds a target while a person walks up to it. Also: "
        "`hri-gym bench ...` (the benchmark suite), `hri-gym live ...` (camera input), "
        "`hri-gym predictor-train ...` / `predictor-evaluate ...` (the VAE predictor), "
        "`hri-gym train-agent ...` (an RL baseline); each "
        "takes --help.",
    )
    sub = parser.add_subparsers(dest="command")

    run = sub.add_parser("run", help="run an episode; write a video, a distance plot and a CSV")
    run.add_argument("--env", choices=sorted(ENV_IDS), default="static", help="task (default: static)")
    run.add_argument("--human", default=None,
                     help="scripted scenario or recorded clip (default: the env's own; see `hri-gym scenarios`)")
    run.add_argument("--seed", type=_seed, default=0, help="episode seed, a whole number >= 0")
    run.add_argument("--seconds", type=float, default=None, help="episode length (default: the registered limit)")
    run.add_argument("--out", type=Path, default=Path("hri_gym_runs"), help="output folder")
    run.add_argument("--no-video", action="store_true", help="skip rendering (much faster)")
    run.add_argument("--camera", default="overview", choices=["overview", "side", "top"])
    run.add_argument("--video-fps", type=float, default=25.0)
    run.add_argument("--d-safe", type=float, nargs=3, metavar=("ARMS", "TORSO", "HEAD"), default=None,
                     help="safe distances in metres (default: " + " ".join(f"{DEFAULT_D_SAFE[r]:g}" for r in REGIONS)
                          + "; 0 turns a region off for the filter)")
    run.add_argument("--filter", action="store_true", help="wrap the env in the VFI safety filter")
    run.add_argument("--predictor", type=_predictor, default="none",
                     help="with --filter: forecast the person: " + ", ".join(PREDICTORS) + " (zero or constant "
                          "velocity, the shipped motion MLP, the shipped VAE: needs the predict extra; the *_sigma "
                          "ones borrow the VAE's sigma). The old spellings zero and constant still work")
    run.add_argument("--k-sigma", type=float, default=0.0, help="with --filter: K_sigma of eq. 5.31")
    run.add_argument("--eta-d", type=float, default=1.0, help="with --filter: VFI gain (1/s)")
    run.add_argument("--jacobians", type=int, choices=[1, 3], default=3, help="with --filter: rows per entity")
    run.add_argument("--entities", nargs="+", default=["ee"], help="with --filter: robot points kept away")
    run.add_argument("--use-zeta", "--zeta", dest="use_zeta", action="store_true",
                     help="with --filter: use the person's velocity (FilterConfig.use_zeta; --zeta is the old spelling)")
    # Validated by FilterConfig (one list of the options), reported as a clear error.
    run.add_argument("--on-infeasible", default="relax",
                     help="with --filter: when the QP has no solution, 'relax' the distance rows (default) or 'stop' (the thesis)")
    run.add_argument("--solver", default=DEFAULT_BACKEND, help="with --filter: the QP backend, 'goldfarb_idnani' (default: compiled, exact; the compiled tick's), 'daqp' or 'piqp' (interior point, about four times slower)")

    sub.add_parser("scenarios", help="list the scripted human scenarios")

    data = sub.add_parser("data", help="recorded human-motion data")
    data_sub = data.add_subparsers(dest="data_command", required=True)
    listing = data_sub.add_parser("list", help="list the clips found in the data folder")
    listing.add_argument("--root", type=Path, default=None, help="data folder (default: $HRI_GYM_DATA or the cache)")
    listing.add_argument("--dataset", choices=["buetepage", "thumm"], default=None)
    download = data_sub.add_parser("download", help="download the original recordings into the user cache")
    download.add_argument("--dataset", choices=["buetepage", "thumm", "all"], default="all")
    download.add_argument("--dest", type=Path, default=None, help="target folder (default: the user cache)")
    return parser


def _cmd_run(args: argparse.Namespace) -> int:
    if not args.no_video:
        os.environ.setdefault("MUJOCO_GL", "egl")
    import gymnasium as gym

    import hri_gym  # noqa: F401  (registers the environments)
    from hri_gym.constants import REGIONS
    from hri_gym.envs.base import HRIEnv
    from hri_gym.plots import plot_distances, write_video
    from hri_gym.policies import GoToTarget, PickPlaceSequencer
    from hri_gym.rollout import run_episode

    env_id = ENV_IDS[args.env]
    kwargs: dict = {"render_mode": None if args.no_video else "rgb_array", "camera": args.camera}
    if args.human:
        kwargs["human"] = args.human
    if args.d_safe:
        kwargs["d_safe"] = dict(zip(REGIONS, args.d_safe, strict=True))
    env = gym.make(env_id, **kwargs)
    base = env.unwrapped
    assert isinstance(base, HRIEnv)
    if args.filter:
        env = _wrap_filter(env, args)
    policy = GoToTarget() if args.env == "static" else PickPlaceSequencer()
    steps = None if args.seconds is None else round(args.seconds / base.dt)
    every = 0 if args.no_video else max(1, round(1.0 / (base.dt * args.video_fps)))
    human_name = args.human or base.default_human
    label = f"{args.env}_{human_name.replace('/', '-')}_seed{args.seed}" + ("_filter" if args.filter else "")
    out = args.out / label
    out.mkdir(parents=True, exist_ok=True)
    mode = f"safety filter, predictor {args.predictor}" if args.filter else "no safety filter"
    print(f"running {env_id} with human {human_name!r}, seed {args.seed} ({mode})...")
    start = time.perf_counter()
    record = run_episode(env, policy, seed=args.seed, max_steps=steps, render_every=every)
    wall = time.perf_counter() - start
    env.close()
    csv_path = record.write_csv(out / "distances.csv")
    plot_path = plot_distances(record, out / "distances.png", title=f"{env_id}, human {human_name}, seed {args.seed}, {mode}")
    summary = record.summary
    assert summary is not None
    sim = record.rows[-1]["time"]
    print(f"simulated {sim:.1f} s in {wall:.1f} s wall time")
    print("region  min distance [m]  safe distance [m]  time inside [s]  time > 2 cm inside [s]")
    for r in REGIONS:
        print(
            f"{r:6s}  {summary.min_distance[r]:16.3f}  {base.d_safe[r]:17.2f}  {summary.time_unsafe[r]:15.2f}"
            f"  {summary.time_unsafe_deep[r]:22.2f}"
        )
    print(f"steps with robot-human contact: {summary.collision_steps}")
    if "places" in record.rows[-1]:
        print(f"picks {int(record.rows[-1]['picks'])}, places {int(record.rows[-1]['places'])}")
    print(f"wrote {csv_path}")
    print(f"wrote {plot_path}")
    if record.frames:
        video = write_video(record.frames, out / "episode.mp4", fps=1.0 / (base.dt * every))
        print(f"wrote {video}")
    return 0


def _wrap_filter(env: gym.Env, args: argparse.Namespace) -> gym.Env:
    from hri_gym.safety import SafetyFilter

    predictor = make_predictor(args.predictor)
    return SafetyFilter(
        env, predictor=predictor, k_sigma=args.k_sigma, eta_d=args.eta_d,
        jacobians=args.jacobians, entities=tuple(args.entities), use_zeta=args.use_zeta,
        on_infeasible=args.on_infeasible, solver=args.solver,
    )


def _cmd_scenarios() -> int:
    from hri_gym.humans.scripted import SCENARIOS

    for name, scenario in SCENARIOS.items():
        doc = (getattr(scenario, "description", None) or "").strip().splitlines()
        print(f"{name:22s} {doc[0] if doc else ''}")
    return 0


def _cmd_data(args: argparse.Namespace) -> int:
    from hri_gym.humans import datasets

    if args.data_command == "list":
        clips = datasets.list_clips(args.root, dataset=args.dataset)
        for clip in clips:
            print(clip)
        print(f"{len(clips)} clips in {datasets.data_root(args.root)}", file=sys.stderr)
        return 0
    names = ["buetepage", "thumm"] if args.dataset == "all" else [args.dataset]
    for name in names:
        path = datasets.download(name, args.dest, progress=lambda msg: print(msg, file=sys.stderr))
        print(f"{name}: {path}")
    return 0


COMMANDS = ("run", "scenarios", "data")
#: Commands whose arguments belong to another module's own parser: name -> (module, function,
#: what to install when the import fails).
DELEGATED = {
    "bench": ("benchmarks.suite", "main", 'pip install "hri-gym[bench]"'),
    "live": ("hri_gym.humans.live.app", "main", 'pip install "hri-gym[live]"'),
    "predictor-train": ("hri_gym.humans.prediction.train", "main", 'pip install "hri-gym[predict]"'),
    "predictor-evaluate": ("hri_gym.humans.prediction.evaluate", "main", 'pip install "hri-gym[predict]"'),
    "train-agent": ("baselines.train", "main", 'pip install "hri-gym[rl]"'),
}


def bundled(module: str) -> str:
    """The import name of ``module`` of the ``benchmarks`` or ``baselines`` package that ships with
    hri-gym: ``hri_gym.<module>`` in an installed wheel (which claims no generic top-level
    names), ``<module>`` itself in a checkout (the repository's top-level folders)."""
    import importlib.util

    package = module.partition(".")[0]
    if package in ("benchmarks", "baselines") and importlib.util.find_spec(f"hri_gym.{package}") is not None:
        return f"hri_gym.{module}"
    return module


def _delegate(command: str, argv: list[str]) -> int:
    import importlib

    module_name, function, install = DELEGATED[command]
    try:
        module = importlib.import_module(bundled(module_name))
    except ImportError as err:
        print(f"hri-gym {command}: {err}; it needs the optional dependencies: {install}", file=sys.stderr)
        return 2
    result = getattr(module, function)(argv)
    return int(result or 0)


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] in DELEGATED:
        return _delegate(argv[0], argv[1:])
    # No command, or options only: the main job, `run`.
    if not argv or (argv[0] not in COMMANDS and argv[0] not in ("-h", "--help")):
        argv = ["run", *argv]
    args = _parser().parse_args(argv)
    try:
        if args.command == "run":
            return _cmd_run(args)
        if args.command == "scenarios":
            return _cmd_scenarios()
        if args.command == "data":
            return _cmd_data(args)
    except (ValueError, FileNotFoundError, RuntimeError) as err:
        print(f"hri-gym: error: {err}", file=sys.stderr)
        return 2
    return 1


if __name__ == "__main__":
    raise SystemExit(main())
