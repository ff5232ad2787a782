"""Where the VAE predictor's error is on the validation split, and what cheap fixes would gain.

Run ``python -m benchmarks.vae_error_analysis [--weights DIR] [--data DIR]``. Reads only the
training and validation splits of the weights' record, never the test split: the fixes here are
chosen on validation, and a test figure read while choosing them would no longer be held out.

Per data set it prints the mean per-joint error (mm) of the VAE (with the faded offset) and of zero
velocity per forecast frame and per joint, then the ratio to zero velocity of:

* shrinkage of the VAE's displacement towards the last pose, ``last + w_k (vae - last)``, ``w_k``
  by least squares per forecast frame (and per frame and joint): a forecast combination of the VAE
  and zero velocity;
* a linear autoregression of each coordinate's future displacement on its own past displacements
  (one filter per joint, shared by the three axes, body frame, fitted on the data set's training
  recordings): a low-capacity learned model, less prone to over-fitting a few people than the VAE;
* the autoregression and the VAE combined per forecast frame by least squares.

Weights fitted on validation windows are *cross-fitted*: fitted on the other recordings' windows
(Bütepage: the other take and person; Thumm: the other tasks) and applied to the held-out ones,
so that the figure is not an in-sample one.

Findings with the shipped weights (validation, ratios to zero velocity; see the module's
``FINDINGS``): on Bütepage the VAE is worse than zero velocity at every forecast
frame (worst at 1 s) and for every joint but the right hand; nothing tried here reaches the 0.85
bar there (best: about 0.93).
"""

from __future__ import annotations

import argparse
import os
from typing import Any

import numpy as np

#: Validation figures measured with the shipped weights: ratio to zero velocity, (Bütepage,
#: Thumm). The last four came from one-off scripts, not this module: a VAE pair trained by the
#: training command with ``--datasets buetepage`` (same options as the shipped one); the
#: history's last stretch repeated at the lag (8-42 frames) that best matches it; and a ridge
#: regression on the body-frame history of the person and of the partner's torso and hands.
FINDINGS = {
    "vae (shipped)": (1.038, 0.724),
    "shrinkage per frame (cross-fitted)": (0.985, 0.720),
    "shrinkage per frame and joint (cross-fitted)": (0.973, 0.722),
    "autoregression per joint (the data set's training recordings)": (0.942, 0.838),
    "autoregression + vae per frame (cross-fitted)": (0.936, 0.730),
    "vae trained on Bütepage only": (0.996, None),
    "periodic continuation of the history": (1.106, 0.899),
    "ridge on the person's history": (0.945, None),
    "ridge on the person's and the partner's history": (0.957, None),
}

#: Past frames (before the last) whose displacement to the last pose the autoregression uses.
AR_LAGS = (-2, -3, -5, -8, -12, -20, -30, -50)
#: Ridge penalty of the autoregression (squared metres): keeps it from chasing a few people.
AR_RIDGE = 10.0


def _error_mm(pred: np.ndarray, truth: np.ndarray, observed: np.ndarray, axis: Any = None) -> Any:
    e = np.linalg.norm(pred - truth, axis=-1)
    o = observed.astype(float)
    return 1000.0 * (e * o).sum(axis=axis) / np.maximum(o.sum(axis=axis), 1.0)


def _fold(name: str) -> str:
    """The cross-fitting fold of a clip: Bütepage take and person, Thumm task."""
    parts = name.split("/")
    if parts[0] == "buetepage":
        return parts[2].split("_rec_")[1]
    return parts[1]


def _combine(parts: list[np.ndarray], target: np.ndarray, observed: np.ndarray,
             per_joint: bool = False) -> np.ndarray:
    """Least-squares weights ``(H, [9,] P)`` of the displacement forecasts ``parts`` (each
    ``(n, H, 9, 3)``) for the true displacement ``target``, per forecast frame (and joint)."""
    o = observed[..., None].astype(float)
    x = np.stack(parts, axis=-1) * o[..., None]  # (n, H, 9, 3, P)
    y = target * o
    keep = "hj" if per_joint else "h"
    xtx = np.einsum(f"nhjcp,nhjcq->{keep}pq", x, x)
    xty = np.einsum(f"nhjcp,nhjc->{keep}p", x, y)
    eye = 1e-9 * np.eye(len(parts))
    return np.linalg.solve(xtx + eye, xty[..., None])[..., 0]


def _apply(w: np.ndarray, parts: list[np.ndarray], per_joint: bool = False) -> np.ndarray:
    x = np.stack(parts, axis=-1)
    ww = w[None, :, :, None, :] if per_joint else w[None, :, None, None, :]
    return (x * ww).sum(-1)


def _cross_fitted(parts: list[np.ndarray], target: np.ndarray, observed: np.ndarray,
                  folds: np.ndarray, per_joint: bool = False) -> np.ndarray:
    out = np.zeros_like(target)
    for f in np.unique(folds):
        held = folds == f
        w = _combine([p[~held] for p in parts], target[~held], observed[~held], per_joint)
        out[held] = _apply(w, [p[held] for p in parts], per_joint)
    return out


class _BodyWindows:
    """Windows in the body frame of their last pose (origin the last torso, heading the yaw)."""

    def __init__(self, windows: Any) -> None:
        from hri_gym.humans.prediction import representation as rep

        n_hist = windows.history
        pos = windows.positions.astype(float)
        hist = rep.fill_gaps(pos[:, :n_hist], windows.valid[:, :n_hist])
        frame, _, _ = rep.body_frame(hist, windows.valid[:, :n_hist])
        self.yaw = frame.yaw
        self.last = hist[:, -1]
        rot = -self.yaw
        self.past = rep.rotate_z(hist[:, list(AR_LAGS)] - self.last[:, None], rot)  # (n, f, 9, 3)
        truth = np.nan_to_num(pos[:, n_hist:])
        self.future = rep.rotate_z(truth - self.last[:, None], rot)  # (n, H, 9, 3)
        self.observed = windows.valid[:, n_hist:]

    def to_world(self, displacement: np.ndarray) -> np.ndarray:
        from hri_gym.humans.prediction import representation as rep

        return rep.rotate_z(displacement, self.yaw) + self.last[:, None]


def _fit_autoregression(train: _BodyWindows) -> np.ndarray:
    """``(9, f + 1, H)`` ridge filter per joint (the three axes share it), with an intercept."""
    f = train.past.shape[1]
    h = train.future.shape[1]
    out = np.zeros((train.past.shape[2], f + 1, h))
    for j in range(out.shape[0]):
        x = np.moveaxis(train.past[:, :, j], 1, -1).reshape(-1, f)  # rows: (window, axis)
        x = np.concatenate([x, np.ones((len(x), 1))], axis=1)
        y = np.moveaxis(train.future[:, :, j], 1, -1).reshape(-1, h)
        o = np.repeat(train.observed[:, :, j].all(axis=1), 3)  # whole future seen
        x, y = x[o], y[o]
        out[j] = np.linalg.solve(x.T @ x + AR_RIDGE * np.eye(f + 1), x.T @ y)
    return out


def _autoregression(filt: np.ndarray, body: _BodyWindows) -> np.ndarray:
    x = np.moveaxis(body.past, 1, -1)  # (n, 9, 3, f)
    x = np.concatenate([x, np.ones((*x.shape[:-1], 1))], axis=-1)
    disp = np.einsum("njcf,jfh->nhjc", x, filt)
    return body.to_world(disp)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.vae_error_analysis", description=__doc__.split("\n")[0])
    parser.add_argument("--weights", default=None, help="weights folder (default: the shipped weights)")
    parser.add_argument("--data", default=None, help="data root (default: $HRI_GYM_DATA)")
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args(argv)

    import torch

    from hri_gym.humans.prediction.evaluate import forecast_windows
    from hri_gym.humans.prediction.motion_data import (
        DEFAULT_TEST,
        DEFAULT_VAL,
        load_split,
        make_windows,
    )
    from hri_gym.humans.prediction.vae_predictor import VAEPredictor
    from hri_gym.humans.skeleton import JOINT_NAMES

    torch.set_num_threads(args.threads)
    predictor = VAEPredictor.from_dir(args.weights) if args.weights else VAEPredictor.pretrained()
    rec = predictor.record.get("split", {})
    parts = load_split(args.data or os.environ.get("HRI_GYM_DATA"),
                       test=tuple(rec.get("test_patterns", DEFAULT_TEST)),
                       val=tuple(rec.get("val_patterns", DEFAULT_VAL)))
    hist, hor = predictor.history_length, predictor.horizon
    val = make_windows(parts["val"], hist, hor, 1)
    res = forecast_windows(predictor, val)
    clip_names = np.asarray(val.names)[val.clip]
    folds = np.array([_fold(c) for c in clip_names])
    body = _BodyWindows(val)
    truth, obs, last = res.truth, res.observed, res.last[:, None]
    zero = np.broadcast_to(last, truth.shape)

    for ds in sorted(set(res.dataset.tolist())):
        sel = res.dataset == ds
        t, o, z = truth[sel], obs[sel], zero[sel]
        base = _error_mm(z, t, o)
        vae = res.mean[sel]
        print(f"\n=== {ds}: {int(sel.sum())} validation windows; zero velocity {base:.1f} mm ===")
        pf_v, pf_z = _error_mm(vae, t, o, (0, 2)), _error_mm(z, t, o, (0, 2))
        print("per forecast frame, mm (VAE / zero velocity):")
        print("  " + "  ".join(f"{k + 1}: {pf_v[k]:.1f}/{pf_z[k]:.1f}" for k in (0, 4, 9, 19, 29, 39, 49)))
        pj_v, pj_z = _error_mm(vae, t, o, (0, 1)), _error_mm(z, t, o, (0, 1))
        print("per joint, mm (VAE / zero velocity):")
        print("  " + "  ".join(f"{n} {a:.1f}/{b:.1f}" for n, a, b in zip(JOINT_NAMES, pj_v, pj_z, strict=True)))

        def ratio(pred: np.ndarray, t: np.ndarray = t, o: np.ndarray = o, base: float = base) -> str:
            return f"{_error_mm(pred, t, o) / base:.3f}"

        d_vae, target = vae - z, t - z
        print("ratio to zero velocity:")
        print(f"  {'VAE (faded offset)':<46} {ratio(vae)}")
        for pj in (False, True):
            shrunk = z + _cross_fitted([d_vae], target, o, folds[sel], pj)
            label = "per frame and joint" if pj else "per frame"
            print(f"  {'shrinkage ' + label + ' (cross-fitted)':<46} {ratio(shrunk)}")
        train = make_windows([r for r in parts["train"] if r.name.startswith(ds + "/")], hist, hor, 2)
        if len(train):
            filt = _fit_autoregression(_BodyWindows(train))
            ar = _autoregression(filt, body)[sel]
            print(f"  {'autoregression per joint (' + ds + ' training)':<46} {ratio(ar)}")
            both = z + _cross_fitted([ar - z, d_vae], target, o, folds[sel])
            print(f"  {'autoregression + VAE per frame (cross-fitted)':<46} {ratio(both)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
