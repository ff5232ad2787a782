"""How well predictors forecast motion they have not seen: leave one task / one pair out.

``python -m hri_gym.humans.prediction.generalisation --models runs/mlp/fold{k}`` scores, on each
fold's held-out Thumm task and Bütepage pair (:mod:`~hri_gym.humans.prediction.folds`; folds
0-7 for Thumm, 0-4 for Bütepage, so every task and pair is scored once), the fold's motion MLP
next to zero velocity, constant velocity (:class:`ConstantVelocityPredictor`) and a damped
constant velocity whose time constant is fitted on the fold's training windows (the
``damped_tau_frames`` of each fold's row), and optionally
the shipped VAE pair (``--vae``; it was trained on every task, so its figures here are *not*
held out). ``--on val`` scores the folds' validation groups instead (for development; the test
groups are then never read). Figures: mean per-joint error (mm, world frame) at 0.2, 0.5, 1.0
and 1.66 s and over the 1.66 s horizon, its ratio to zero velocity, the first frame's gap to the
last observed pose, and the fraction of true positions inside the 95 % region per joint.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from hri_gym.humans.prediction import folds as fl
from hri_gym.humans.prediction.baselines import ConstantVelocityPredictor
from hri_gym.humans.prediction.damped import damped_gain, fit_tau
from hri_gym.humans.prediction.mlp_predictor import MotionMLPPredictor
from hri_gym.humans.prediction.motion_data import load_split, make_windows
from hri_gym.humans.skeleton import JOINT_NAMES

__all__ = ["HORIZON_FRAMES", "Tally", "baseline_forecasts", "main", "score_fold"]

#: (label, forecast frame index) of the table's columns at 30 Hz.
HORIZON_FRAMES: tuple[tuple[str, int], ...] = (("0.2s", 5), ("0.5s", 14), ("1.0s", 29), ("1.66s", 49))
_CHI2_3_95 = 7.814727903251178


def baseline_forecasts(history: np.ndarray, valid: np.ndarray, tau: float) -> dict[str, np.ndarray]:
    """``(N, H, 9, 3)`` forecasts of zero, constant and damped constant velocity (H = 50)."""
    last = history[:, -1]
    v = np.where((valid[:, -1] & valid[:, -2])[..., None], last - history[:, -2], 0.0)
    cv = ConstantVelocityPredictor()
    return {
        "zero velocity": np.repeat(last[:, None], 50, axis=1),
        "constant velocity": np.stack([cv.predict(h, m).mean for h, m in zip(history, valid, strict=True)]),
        "damped velocity": last[:, None] + damped_gain(50, tau)[None, :, None, None] * v[:, None],
    }


class Tally:
    """Sums of per-frame errors, gaps and coverage over windows, per data set and predictor."""

    def __init__(self) -> None:
        self.err: dict[tuple[str, str], np.ndarray] = {}
        self.n: dict[str, np.ndarray] = {}
        self.gap: dict[tuple[str, str], list[float]] = {}
        self.cover: dict[tuple[str, str], np.ndarray] = {}
        self.fallback: dict[tuple[str, str], list[float]] = {}
        self.folds: dict[str, list[dict[str, Any]]] = {}

    def add(self, ds: str, truth: np.ndarray, observed: np.ndarray, last: np.ndarray,
            means: dict[str, np.ndarray], sigmas: dict[str, np.ndarray], fallbacks: dict[str, np.ndarray],
            fold: int, tau: float) -> None:
        w = observed.astype(float)
        cnt = w.sum(axis=(0, 2))
        self.n[ds] = self.n.get(ds, 0) + cnt
        row: dict[str, Any] = {"fold": fold, "windows": len(truth), "damped_tau_frames": tau}
        for name, m in means.items():
            e = (np.linalg.norm(m - truth, axis=-1) * w).sum(axis=(0, 2))
            self.err[(ds, name)] = self.err.get((ds, name), 0) + e
            row[name] = float(1000 * e.sum() / cnt.sum())
            self.gap.setdefault((ds, name), []).extend(np.linalg.norm(m[:, 0] - last, axis=-1).mean(-1).tolist())
        for name, s in sigmas.items():
            r = means[name] - truth
            inside = (((r / np.maximum(s, 1e-12)) ** 2).sum(-1) <= _CHI2_3_95) & observed
            c = np.stack([inside.sum(axis=(0, 1)), observed.sum(axis=(0, 1))])
            self.cover[(ds, name)] = self.cover.get((ds, name), 0) + c
            self.fallback.setdefault((ds, name), []).extend(fallbacks[name].astype(float).tolist())
        self.folds.setdefault(ds, []).append(row)

    def summary(self) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for ds, n in self.n.items():
            names = [k[1] for k in self.err if k[0] == ds]
            zv = self.err[(ds, "zero velocity")].sum() / n.sum()
            rows = {}
            for name in names:
                e = self.err[(ds, name)]
                per = 1000 * e / np.maximum(n, 1)
                r: dict[str, Any] = {lab: round(float(per[i]), 1) for lab, i in HORIZON_FRAMES}
                r["mean_mm"] = round(float(1000 * e.sum() / n.sum()), 1)
                r["ratio_to_zero_velocity"] = round(float(e.sum() / n.sum() / zv), 3)
                r["first_frame_gap_mm"] = round(1000 * float(np.mean(self.gap[(ds, name)])), 2)
                if (ds, name) in self.cover:
                    c = self.cover[(ds, name)]
                    r["coverage_95_per_joint"] = dict(zip(JOINT_NAMES, np.round(100 * c[0] / np.maximum(c[1], 1), 1).tolist(), strict=True))
                    r["fallback_fraction"] = round(float(np.mean(self.fallback[(ds, name)])), 4)
                r["per_frame_mm"] = np.round(per, 1).tolist()
                rows[name] = r
            out[ds] = {"windows_frames": int(n[0] / 9), "predictors": rows, "folds": self.folds[ds]}
        return out


def score_fold(k: int, recs: list[Any], model: MotionMLPPredictor | None, tally: Tally, on: str = "test",
               stride: int = 1, vae: Any = None) -> None:
    """Add fold ``k``'s held-out (``on="test"``) or validation groups to ``tally``."""
    groups = fl.fold_groups(k)
    split = fl.split_recordings(recs, groups["test"], groups["val"])
    tr = fl.window_targets(make_windows(split["train"], 50, 50, 2))
    tau = fit_tau(tr["history"], tr["future"], tr["observed"])
    for g in groups[on]:
        ds = g.split("/")[0]
        if ds == "buetepage" and on == "test" and k >= len(fl.PAIRS):
            continue  # each pair is scored once, in folds 0-4
        sel = [r for r in split[on] if fl.group_of(r.name) == g]
        if not sel:
            continue
        w = fl.window_targets(make_windows(sel, 50, 50, stride))
        hist, hv = w["history"], w["hist_valid"]
        means = baseline_forecasts(hist, hv, tau)
        sigmas, fallbacks = {}, {}
        if model is not None:
            fc = model.forecast_batch(hist, hv)
            means["motion MLP"], sigmas["motion MLP"], fallbacks["motion MLP"] = fc.mean, fc.sigma, ~fc.ok
        if vae is not None:
            fv = vae.forecast_batch(hist, hv)
            means["VAE (saw these tasks)"], sigmas["VAE (saw these tasks)"] = fv.mean, fv.sigma
            fallbacks["VAE (saw these tasks)"] = ~fv.ok
        tally.add(ds, w["future"], w["observed"], hist[:, -1], means, sigmas, fallbacks, k, tau)


def format_table(summary: dict[str, Any]) -> str:
    lines = []
    for ds, s in summary.items():
        lines.append(f"\n{ds}: {s['windows_frames']} windows, held-out figures pooled over folds")
        lines.append("| predictor | " + " | ".join(lab for lab, _ in HORIZON_FRAMES) + " | mean | x zero vel. | frame-1 gap | 95 % coverage per joint |")
        lines.append("|---" * (len(HORIZON_FRAMES) + 5) + "|")
        for name, r in s["predictors"].items():
            cov = r.get("coverage_95_per_joint")
            cv = f"{min(cov.values()):.1f}-{max(cov.values()):.1f} %" if cov else "-"
            lines.append(f"| {name} | " + " | ".join(f"{r[lab]:.0f} mm" for lab, _ in HORIZON_FRAMES)
                         + f" | {r['mean_mm']:.1f} mm | {r['ratio_to_zero_velocity']:.3f} | {r['first_frame_gap_mm']:.1f} mm | {cv} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m hri_gym.humans.prediction.generalisation", description=__doc__.splitlines()[0])
    p.add_argument("--models", default=None, help="fold model folders, with {k} for the fold (none: baselines only)")
    p.add_argument("--folds", default=",".join(str(k) for k in range(fl.N_FOLDS)), help="comma-separated folds")
    p.add_argument("--on", choices=["test", "val"], default="test", help="score held-out (test) or validation groups")
    p.add_argument("--stride", type=int, default=1, help="frames between scored windows")
    p.add_argument("--vae", action="store_true", help="also score the shipped VAE pair (needs torch; not held out)")
    p.add_argument("--data", default=None, help="data root (default: $HRI_GYM_DATA)")
    p.add_argument("--json", default=None, help="write the figures to this file")
    p.add_argument("--record", default=None, help="also store the figures under 'generalisation' in this record JSON")
    a = p.parse_args(argv)
    try:
        recs = load_split(a.data, test=(), val=())["train"]
    except FileNotFoundError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    vae = None
    if a.vae:
        from hri_gym.humans.prediction.vae_predictor import VAEPredictor

        vae = VAEPredictor.pretrained()
    tally = Tally()
    for k in (int(s) for s in a.folds.split(",")):
        model = MotionMLPPredictor.from_dir(a.models.format(k=k)) if a.models else None
        score_fold(k, recs, model, tally, a.on, a.stride, vae)
        print(f"fold {k} scored", file=sys.stderr, flush=True)
    summary = tally.summary()
    print(format_table(summary))
    figures = {"command": " ".join(["python -m hri_gym.humans.prediction.generalisation", *(argv or sys.argv[1:])]),
               "on": a.on, "folds": a.folds, "stride": a.stride, "models": a.models,
               "fold_groups": {k: fl.fold_groups(k) for k in range(fl.N_FOLDS)}, "summary": summary}
    if a.json:
        Path(a.json).write_text(json.dumps(figures, indent=1), encoding="utf-8")
    if a.record:
        rec = json.loads(Path(a.record).read_text(encoding="utf-8"))
        rec["generalisation"] = figures
        Path(a.record).write_text(json.dumps(rec, indent=1), encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
