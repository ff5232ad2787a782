"""Speed of one update of the default predictor (the motion MLP) on one thread, next to the VAE pair.

Run ``python -m benchmarks.bench_predictor [--repeats 2000] [--weights DIR] [--no-vae]``.
Prints the median and 90th percentile wall time of ``predict`` (prepare the history, heading,
body frame, network, prior, faded offset, calibrated sigma) on a complete 50-frame history, on
one with a hand missing in its last 5 frames, of the network alone, and of a
``PoseHistory.push`` + ``predict`` as the safety filter does at each camera frame; then the same
``predict`` of the thesis's VAE pair in the same run (needs torch), for the ratio. The bar is a
median of at most 1 ms per update. numpy is limited to one thread (set before it is imported).
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")  # one thread, as in the control loop

import argparse  # noqa: E402

import numpy as np  # noqa: E402

from .bench_vae import times_ms  # noqa: E402

#: Median wall time (ms) one update may take.
BAR_MS = 1.0


def _history(rng: np.random.Generator) -> np.ndarray:
    base = np.array([[0.0, 0.0, 1.15], [0.0, 0.0, 1.40], [0.0, 0.0, 1.62], [0.0, -0.16, 1.40],
                     [0.0, 0.16, 1.40], [0.0, -0.18, 1.14], [0.0, 0.18, 1.14], [0.0, -0.19, 0.86],
                     [0.0, 0.19, 0.86]]) + np.array([1.0, 0.3, -0.8])
    return base[None] + 0.01 * rng.standard_normal((50, 9, 3)).cumsum(axis=0) / 5


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=2000, help="calls per timing")
    parser.add_argument("--weights", default=None, help="motion-MLP folder (default: the shipped weights)")
    parser.add_argument("--no-vae", action="store_true", help="skip the VAE pair (no torch needed)")
    args = parser.parse_args(argv)

    from hri_gym.humans.prediction import MotionMLPPredictor, PoseHistory, pretrained
    from hri_gym.humans.skeleton import L_HAND, N_JOINTS, HumanPose

    pred = MotionMLPPredictor.from_dir(args.weights) if args.weights else pretrained()
    history = _history(np.random.default_rng(0))
    mask = np.ones((50, N_JOINTS), dtype=bool)
    mask[-5:, L_HAND] = False
    inputs = np.zeros((1, pred.weights.layers[0][0].shape[0] // 27, 9, 3))

    hist = PoseHistory()
    frames = iter([HumanPose(history[k % 50], time=k / 30.0) for k in range(args.repeats + 200)])

    def push_predict() -> None:
        hist.push(next(frames))
        pred.predict(hist.array, hist.mask, made_at=hist.last_time or 0.0)

    rows = {
        "motion MLP: predict, complete history": times_ms(lambda: pred.predict(history, made_at=1.0), args.repeats),
        "motion MLP: predict, a hand missing in the last 5 frames": times_ms(
            lambda: pred.predict(history, mask, made_at=1.0), args.repeats),
        "motion MLP: the network alone": times_ms(lambda: pred.weights.run(inputs), args.repeats),
        "motion MLP: PoseHistory.push + predict": times_ms(push_predict, args.repeats),
    }
    if not args.no_vae:
        import torch

        from hri_gym.humans.prediction import VAEPredictor

        torch.set_num_threads(1)
        vae = VAEPredictor.pretrained(num_threads=1)
        rows["VAE pair: predict, complete history"] = times_ms(lambda: vae.predict(history, made_at=1.0), args.repeats)
    print(f"predictor update, numpy {np.__version__}, one thread, {args.repeats} calls each")
    width = max(len(k) for k in rows)
    print(f"{'':<{width}} {'median ms':>10} {'p90 ms':>8}")
    for name, t in rows.items():
        print(f"{name:<{width}} {np.median(t):10.3f} {np.percentile(t, 90):8.3f}")
    med = float(np.median(rows["motion MLP: predict, complete history"]))
    print(f"bar: median <= {BAR_MS:g} ms per update: {'met' if med <= BAR_MS else 'NOT met'} ({med:.3f} ms)")
    if "VAE pair: predict, complete history" in rows:
        print(f"ratio VAE / motion MLP (median): {np.median(rows['VAE pair: predict, complete history']) / med:.1f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
