"""Forecast error and speed of the baseline predictors (zero and constant velocity).

Run ``python -m benchmarks.bench_predictors [--pairs 1,2,3,4] [--stride 1]`` with
``HRI_GYM_DATA`` pointing at a folder holding ``buetepage_data4/``. Every window of 50 frames
in, 50 frames out (stride ``--stride``) of the chosen Bütepage pairs is forecast; the table
gives the mean per-joint error (mm, Euclidean, over the 9 points, world frame) at 33 ms,
200 ms, 500 ms and 1.67 s ahead (forecast frames 1, 6, 15 and 50) and over the whole horizon.
The baselines learn nothing, so every recording is held out for them; pass the pairs a learned
predictor was not trained on to compare it on the same windows. Without the data, only the
timings are printed.

Timings: mean microseconds per ``predict()`` call on a complete 50-frame history and on one
with a joint missing in its last frames, and per ``PoseHistory.push()``.
"""

from __future__ import annotations

import argparse
import os
import re
import time
from collections.abc import Callable

import numpy as np

from hri_gym.humans.prediction import (
    ConstantVelocityPredictor,
    PoseHistory,
    Predictor,
    ZeroVelocityPredictor,
)
from hri_gym.humans.skeleton import L_HAND, N_JOINTS, HumanPose

#: (label, forecast frame index) of the table's columns, at 30 Hz.
HORIZONS: tuple[tuple[str, int], ...] = (("33ms", 0), ("200ms", 5), ("500ms", 14), ("1.67s", 49))


def _predictors(windows: list[int]) -> dict[str, Predictor]:
    preds: dict[str, Predictor] = {"zero velocity": ZeroVelocityPredictor()}
    for w in windows:
        preds[f"constant velocity (window {w})"] = ConstantVelocityPredictor(window=w)
    return preds


def _load(pairs: list[int]) -> tuple[list[str], list[np.ndarray]]:
    from hri_gym.humans.datasets import list_clips, load_clip

    wanted = re.compile(rf"/pair_({'|'.join(str(p) for p in pairs)})_rec_\d+_user_\d+$")
    names = [n for n in list_clips(dataset="buetepage") if wanted.search(n)]
    return names, [load_clip(n).positions for n in names]


def errors(pred: Predictor, clips: list[np.ndarray], stride: int) -> np.ndarray:
    """``(N, H)`` mean per-joint error (mm) of every window's forecast frames."""
    L, H = pred.history_length, pred.horizon
    out = []
    for pos in clips:
        for s in range(L, len(pos) - H + 1, stride):
            fc = pred.predict(pos[s - L : s])
            out.append(np.linalg.norm(fc.mean - pos[s : s + H], axis=-1).mean(axis=-1))
    return 1000.0 * np.asarray(out).reshape(-1, H)


def _mean_us(fn: Callable[[], object], repeats: int) -> float:
    for _ in range(min(200, repeats)):
        fn()
    start = time.perf_counter()
    for _ in range(repeats):
        fn()
    return (time.perf_counter() - start) / repeats * 1e6


def timings(preds: dict[str, Predictor], repeats: int) -> dict[str, tuple[float, float]]:
    rng = np.random.default_rng(0)
    history = 0.6 + 0.05 * rng.standard_normal((50, N_JOINTS, 3)).cumsum(axis=0) / 10
    mask = np.ones((50, N_JOINTS), dtype=bool)
    mask[-5:, L_HAND] = False
    return {
        name: (
            _mean_us(lambda p=p: p.predict(history, made_at=1.0), repeats),  # type: ignore[misc]
            _mean_us(lambda p=p: p.predict(history, mask, made_at=1.0), repeats),  # type: ignore[misc]
        )
        for name, p in preds.items()
    }


def push_us(repeats: int) -> float:
    hist = PoseHistory()
    frames = [HumanPose(np.full((N_JOINTS, 3), 0.01 * k), time=k / 30.0) for k in range(repeats)]
    it = iter(frames)
    start = time.perf_counter()
    for _ in range(repeats):
        hist.push(next(it))
    return (time.perf_counter() - start) / repeats * 1e6


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pairs", default="1,2,3,4", help="Bütepage pairs to evaluate on")
    parser.add_argument("--stride", type=int, default=1, help="frames between windows")
    parser.add_argument(
        "--windows", default="3", help="constant-velocity fit windows (frames), comma-separated"
    )
    parser.add_argument("--repeats", type=int, default=3000, help="calls per timing")
    args = parser.parse_args(argv)
    preds = _predictors([int(w) for w in args.windows.split(",")])
    width = max(len(n) for n in preds)

    if os.environ.get("HRI_GYM_DATA"):
        pairs = [int(p) for p in args.pairs.split(",")]
        names, clips = _load(pairs)
        print(
            f"Bütepage pairs {args.pairs}: {len(names)} person-streams, 50 frames in / 50 out, "
            f"stride {args.stride}"
        )
        cols = [label for label, _ in HORIZONS] + ["mean"]
        header = f"{'predictor':<{width}} {'windows':>7} " + " ".join(f"{c:>7}" for c in cols)
        print("mean per-joint error, mm")
        print(header)
        print("-" * len(header))
        for name, pred in preds.items():
            err = errors(pred, clips, args.stride)
            per_frame = err.mean(axis=0)
            cells = [per_frame[k] for _, k in HORIZONS] + [err.mean()]
            print(f"{name:<{width}} {len(err):>7} " + " ".join(f"{c:7.1f}" for c in cells))
    else:
        print(
            "HRI_GYM_DATA is not set: no forecast errors (point it at a folder with buetepage_data4/)"
        )

    print()
    print("microseconds per call")
    print(f"{'predictor':<{width}} {'complete':>9} {'missing':>9}")
    for name, (full, missing) in timings(preds, args.repeats).items():
        print(f"{name:<{width}} {full:9.1f} {missing:9.1f}")
    print(f"{'PoseHistory.push':<{width}} {push_us(args.repeats):9.1f}")


if __name__ == "__main__":
    main()
