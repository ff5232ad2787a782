"""Speed of one VAE predictor update (both VAEs, normalisation, faded offset, sigma) on one thread.

Run ``python -m benchmarks.bench_vae [--repeats 2000] [--weights DIR]``. Prints the median and
the 90th percentile of the wall time of ``VAEPredictor.predict`` on a complete 50-frame history,
on one with a joint missing in its last frames, of the two networks alone, and of a
``PoseHistory.push`` + ``predict`` as the safety filter does at each camera frame. The thesis's
source reported 5 ms per frame; the bar here is a median of at most 2 ms. Needs torch.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

import numpy as np


def times_ms(fn: Callable[[], object], repeats: int, warmup: int = 100) -> np.ndarray:
    """Wall time (ms) of ``repeats`` calls of ``fn`` after ``warmup`` untimed ones."""
    for _ in range(warmup):
        fn()
    out = np.empty(repeats)
    for i in range(repeats):
        t0 = time.perf_counter()
        fn()
        out[i] = time.perf_counter() - t0
    return 1000.0 * out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=2000, help="calls per timing")
    parser.add_argument("--weights", default=None, help="weights folder (default: the shipped weights)")
    parser.add_argument("--threads", type=int, default=1, help="torch threads")
    args = parser.parse_args(argv)

    import torch

    from hri_gym.humans.prediction import PoseHistory, VAEPredictor
    from hri_gym.humans.skeleton import L_HAND, N_JOINTS, HumanPose

    torch.set_num_threads(args.threads)
    pred = (
        VAEPredictor.from_dir(args.weights, num_threads=args.threads)
        if args.weights
        else VAEPredictor.pretrained(num_threads=args.threads)
    )
    rng = np.random.default_rng(0)
    base = np.array([[0.0, 0.0, 1.15], [0.0, 0.0, 1.40], [0.0, 0.0, 1.62], [0.0, -0.16, 1.40],
                     [0.0, 0.16, 1.40], [0.0, -0.18, 1.14], [0.0, 0.18, 1.14], [0.0, -0.19, 0.86],
                     [0.0, 0.19, 0.86]]) + np.array([1.0, 0.3, -0.8])
    history = base[None] + 0.01 * rng.standard_normal((50, N_JOINTS, 3)).cumsum(axis=0) / 5
    mask = np.ones((50, N_JOINTS), dtype=bool)
    mask[-5:, L_HAND] = False

    limbs_in = np.zeros((1, 50, 8, 3))
    torso_in = np.zeros((1, 50, 3))

    def networks() -> None:
        pred._run_models(limbs_in, torso_in)  # what predict() runs: both mean paths, no latent noise

    hist = PoseHistory()
    frames = [HumanPose(history[k % 50], time=k / 30.0) for k in range(args.repeats + 200)]
    it = iter(frames)

    def push_predict() -> None:
        hist.push(next(it))
        pred.predict(hist.array, hist.mask, made_at=hist.last_time or 0.0)

    rows = {
        "predict, complete history": times_ms(lambda: pred.predict(history, made_at=1.0), args.repeats),
        "predict, a hand missing in the last 5 frames": times_ms(
            lambda: pred.predict(history, mask, made_at=1.0), args.repeats
        ),
        "the two networks alone": times_ms(networks, args.repeats),
        "PoseHistory.push + predict": times_ms(push_predict, args.repeats),
    }
    print(f"VAE predictor update, torch {torch.__version__}, {torch.get_num_threads()} thread(s), "
          f"{args.repeats} calls each")
    width = max(len(k) for k in rows)
    print(f"{'':<{width}} {'median ms':>10} {'p90 ms':>8}")
    for name, t in rows.items():
        print(f"{name:<{width}} {np.median(t):10.3f} {np.percentile(t, 90):8.3f}")
    med = float(np.median(rows["predict, complete history"]))
    print(f"bar: median <= 2 ms per update: {'met' if med <= 2.0 else 'NOT met'} ({med:.3f} ms)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
