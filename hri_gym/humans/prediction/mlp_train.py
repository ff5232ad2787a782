"""Train the motion MLP (:mod:`mlp_net`) on one generalisation fold, or the shipped model.

``python -m hri_gym.humans.prediction.mlp_train --fold K --out DIR`` trains on everything but
fold ``K``'s test and validation groups (:mod:`~hri_gym.humans.prediction.folds`), stops early
and calibrates the sigma on the validation groups, and never reads the test groups;
``--ship`` trains the shipped model (validation :data:`~folds.SHIP_VAL`, no test). Steps:
windows of 50 + 50 frames of both data sets (plus time-scaled copies of the training
recordings, 0.8-1.25x), AdamW on the mean per-joint error plus a Gaussian likelihood of the
sigma head (on the detached error), dropout, random left-right mirroring and rotation about z
of each batch, the best epoch on validation kept; then the calibration; the folder gets
``motion_mlp.npz`` (float32) and ``motion_mlp_record.json``. With ``--prior`` the network learns
a correction to a damped constant velocity whose time constant is fitted on the training
windows (a candidate that did worse on the validation groups: see the shipped record).

Needs torch (the ``predict`` extra); the trained model runs without it.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import itertools
import json
import shlex
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from hri_gym.humans.datasets import Recording
from hri_gym.humans.prediction import folds as fl
from hri_gym.humans.prediction import representation as rep
from hri_gym.humans.prediction.damped import damped_gain, fit_tau
from hri_gym.humans.prediction.evaluate import _worst_group_scale
from hri_gym.humans.prediction.mlp_net import (
    HISTORY_DCT,
    LOG_SIGMA_RANGE,
    MEAN_DCT,
    SIGMA_DCT,
    UNIT_M,
    MLPWeights,
    body_inputs,
    dct_basis,
)
from hri_gym.humans.prediction.mlp_predictor import (
    RECORD_NAME,
    WEIGHTS_NAME,
    MLPCalibration,
    MotionMLPPredictor,
)
from hri_gym.humans.prediction.motion_data import load_split, make_windows
from hri_gym.humans.skeleton import JOINT_NAMES, N_JOINTS, TORSO

__all__ = ["MLPTrainOptions", "TorchMLP", "augment", "calibrate", "main", "prepare", "train"]

_C = N_JOINTS * 3


@dataclass
class MLPTrainOptions:
    """Options of :func:`train` (the command's flags)."""

    out: str = "runs/motion_mlp"
    fold: int | None = 0
    data: str | None = None
    datasets: tuple[str, ...] = ("buetepage", "thumm")
    hidden: int = 256
    depth: int = 2
    history_dct: int = HISTORY_DCT
    dropout: float = 0.3
    prior: bool = False
    mirror: bool = True
    rotate: float = 0.3
    body_scale: float = 0.0
    time_factors: tuple[float, ...] = (0.8, 0.9, 1.1, 1.25)
    stride: int = 2
    aug_stride: int = 5
    val_stride: int = 3
    epochs: int = 30
    batch_size: int = 256
    lr: float = 1e-3
    weight_decay: float = 0.01
    patience: int = 5
    nll_weight: float = 0.1
    max_minutes: float = 6.0
    seed: int = 0
    threads: int = 1


class TorchMLP(nn.Module):
    """The network of :class:`~hri_gym.humans.prediction.mlp_net.MLPWeights` in torch (for training)."""

    mean: torch.Tensor
    std: torch.Tensor
    gain: torch.Tensor
    bm: torch.Tensor
    bs: torch.Tensor

    def __init__(self, hidden: int, depth: int, mean: np.ndarray, std: np.ndarray, tau: float, horizon: int = 50,
                 history_dct: int = HISTORY_DCT, dropout: float = 0.0) -> None:
        super().__init__()
        self.history_dct = history_dct
        self.drop = nn.Dropout(dropout)
        f = mean.size
        sizes = [f] + [hidden] * depth + [(MEAN_DCT + SIGMA_DCT) * _C]
        self.linears = [nn.Linear(a, b) for a, b in itertools.pairwise(sizes)]
        self.layers = nn.ModuleList(self.linears)
        with torch.no_grad():  # start near the prior (zero velocity without one), sigma of one unit
            self.linears[-1].weight.mul_(0.1)
            self.linears[-1].bias.zero_()
        self.register_buffer("mean", torch.tensor(mean, dtype=torch.float32))
        self.register_buffer("std", torch.tensor(std, dtype=torch.float32))
        self.register_buffer("gain", torch.tensor(damped_gain(horizon, tau), dtype=torch.float32))
        self.register_buffer("bm", torch.tensor(dct_basis(horizon, MEAN_DCT), dtype=torch.float32))
        self.register_buffer("bs", torch.tensor(dct_basis(horizon, SIGMA_DCT), dtype=torch.float32))
        self.tau, self.horizon = float(tau), horizon

    def coefficients(self, inputs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        h = (inputs.reshape(inputs.shape[0], -1) - self.mean) / self.std
        for i, layer in enumerate(self.linears):
            h = layer(h)
            if i < len(self.linears) - 1:
                h = self.drop(nn.functional.silu(h))
        m = MEAN_DCT * _C
        return h[:, :m].reshape(-1, MEAN_DCT, _C), h[:, m:].reshape(-1, SIGMA_DCT, _C)

    def forward(self, inputs: torch.Tensor, velocity: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(B, 15, 9, 3)``, ``(B, 9, 3)`` -> body-frame displacement from the last pose and log
        sigma (units of UNIT_M), both ``(B, H, 9, 3)``."""
        coef, lcoef = self.coefficients(inputs)
        b = inputs.shape[0]
        corr = torch.einsum("hk,bkc->bhc", self.bm, coef).reshape(b, self.horizon, N_JOINTS, 3)
        disp = self.gain[None, :, None, None] * velocity[:, None] + UNIT_M * corr
        log_s = torch.einsum("hk,bkc->bhc", self.bs, lcoef).clamp(*LOG_SIGMA_RANGE)
        return disp, log_s.reshape(b, self.horizon, N_JOINTS, 3)

    def export(self, options: dict[str, Any] | None = None) -> MLPWeights:
        layers = tuple((lay.weight.detach().numpy().T.copy(), lay.bias.detach().numpy().copy()) for lay in self.linears)
        return MLPWeights(layers, self.mean.numpy(), self.std.numpy(), self.tau, 50, self.horizon,
                          self.history_dct, options or {})


# --------------------------------------------------------------------------------------------
# Data
# --------------------------------------------------------------------------------------------


def prepare(recordings: list[Recording], stride: int, history_dct: int = HISTORY_DCT,
            max_stale_frames: int = 15) -> dict[str, np.ndarray]:
    """Body-frame inputs and targets of every usable window of ``recordings`` (float32).

    Keys: ``inputs`` ``(N, 15, 9, 3)``, ``velocity`` ``(N, 9, 3)``, ``target`` ``(N, H, 9, 3)``
    (displacement from the last pose, body frame, 0 where unobserved), ``mask`` ``(N, H, 9)``,
    and the world-frame ``history``, ``hist_valid``, ``future``, ``observed``, ``group``.
    """
    w = fl.window_targets(make_windows(recordings, 50, 50, stride))
    hist, hv = w["history"], w["hist_valid"]
    yaw, ok = rep.estimate_heading(hist, hv)
    back = np.where(hv.any(axis=1), np.argmax(hv[:, ::-1], axis=1), hv.shape[1]).max(axis=1)
    ok &= (back <= max_stale_frames) & np.isfinite(hist).all(axis=(1, 2, 3))
    w = {k: v[ok] for k, v in w.items()}
    yaw = yaw[ok]
    inputs, vel, last = body_inputs(w["history"], yaw, history_dct)
    origin = w["history"][:, -1, TORSO]
    target = rep.rotate_z(w["future"] - origin[:, None, None], -yaw) - last[:, None]
    target = np.where(w["observed"][..., None], target, 0.0)
    w.update(inputs=inputs.astype(np.float32), velocity=vel.astype(np.float32),
             target=target.astype(np.float32), mask=w["observed"])
    return w


def augment(inputs: torch.Tensor, velocity: torch.Tensor, target: torch.Tensor, mask: torch.Tensor,
            gen: torch.Generator, mirror: bool, rotate: float, body_scale: float = 0.0) -> tuple[torch.Tensor, ...]:
    """Mirror half the batch left-right (in the body frame), rotate each window about z by up to
    ``rotate`` rad (as a heading error would) and scale it by up to ``1 +- body_scale`` (a
    larger or smaller person moving alike), the same for inputs and targets."""
    b = inputs.shape[0]
    if mirror:
        perm = list(rep.MIRROR)
        flip = torch.tensor([1.0, -1.0, 1.0])
        m = torch.rand(b, generator=gen) < 0.5

        def mir(x: torch.Tensor) -> torch.Tensor:
            sel = m.reshape(b, *([1] * (x.dim() - 1)))
            return torch.where(sel, x[..., perm, :] * flip, x)

        inputs, velocity, target = mir(inputs), mir(velocity), mir(target)
        mask = torch.where(m[:, None, None], mask[..., perm], mask)
    if rotate > 0:
        a = (torch.rand(b, generator=gen) * 2 - 1) * rotate
        c, s = torch.cos(a), torch.sin(a)

        def rot(x: torch.Tensor) -> torch.Tensor:
            sh = (b, *([1] * (x.dim() - 2)))
            cc, ss = c.reshape(sh), s.reshape(sh)
            return torch.stack([cc * x[..., 0] - ss * x[..., 1], ss * x[..., 0] + cc * x[..., 1], x[..., 2]], dim=-1)

        inputs, velocity, target = rot(inputs), rot(velocity), rot(target)
    if body_scale > 0:
        f = 1 + (torch.rand(b, generator=gen) * 2 - 1) * body_scale
        inputs, velocity = inputs * f[:, None, None, None], velocity * f[:, None, None]
        target = target * f[:, None, None, None]
    return inputs, velocity, target, mask


def loss_terms(model: TorchMLP, inputs: torch.Tensor, velocity: torch.Tensor, target: torch.Tensor,
               mask: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Mean per-joint error (m) and the sigma head's Gaussian negative log-likelihood per axis."""
    disp, log_s = model(inputs, velocity)
    m = mask.float()
    n = m.sum().clamp(min=1.0)
    err = torch.sqrt(((disp - target) ** 2).sum(-1) + 1e-10)
    r2 = ((disp.detach() - target) / UNIT_M) ** 2
    nll = (log_s + 0.5 * r2 * torch.exp(-2 * log_s)).sum(-1)
    return (err * m).sum() / n, (nll * m).sum() / n


def _tensors(d: dict[str, np.ndarray]) -> list[torch.Tensor]:
    return [torch.from_numpy(np.ascontiguousarray(d[k])) for k in ("inputs", "velocity", "target", "mask")]


def _val_error(model: TorchMLP, val: list[torch.Tensor]) -> float:
    with torch.no_grad():
        tot, n = 0.0, 0.0
        for i in range(0, val[0].shape[0], 2048):
            e, _ = loss_terms(model, *(t[i : i + 2048] for t in val))
            k = float(val[3][i : i + 2048].sum())
            tot, n = tot + float(e) * k, n + k
    return tot / max(n, 1.0)


def calibrate(pred: MotionMLPPredictor, val: dict[str, np.ndarray]) -> tuple[MLPCalibration, dict[str, Any]]:
    """The sigma factors that put 95 % of each validation group's positions inside the 95 % region."""
    pred.calibration = MLPCalibration.uncalibrated(pred.horizon)
    fc = pred.forecast_batch(val["history"], val["hist_valid"])
    ok, obs, grp = fc.ok, val["observed"], val["group"]
    r = val["future"] - fc.mean
    m2 = ((r / np.maximum(fc.raw_sigma, 1e-9)) ** 2).sum(-1)
    scale = _worst_group_scale(np.log(np.maximum(m2[ok], 1e-30)), obs[ok], grp[ok])
    r0 = ((val["future"] - fc.last[:, None]) ** 2).sum(-1)
    zv = _worst_group_scale(np.log(np.maximum(r0, 1e-30)), obs, grp)
    cal = MLPCalibration(scale, zv)
    pred.calibration = cal
    figures = {"windows": len(ok), "scale_mean_per_joint": dict(zip(JOINT_NAMES, np.round(scale.mean(0), 3).tolist(), strict=True)),
               "groups": sorted(set(grp.tolist()))}
    return cal, figures


# --------------------------------------------------------------------------------------------
# Training
# --------------------------------------------------------------------------------------------


def _load(opt: MLPTrainOptions) -> dict[str, list[Recording]]:
    recs = [r for r in load_split(opt.data, datasets=opt.datasets, test=(), val=())["train"]]
    if opt.fold is None:
        groups = {"test": (), "val": fl.SHIP_VAL}
    else:
        groups = fl.fold_groups(opt.fold)
    return fl.split_recordings(recs, groups["test"], groups["val"])


def fit(model: TorchMLP, train: dict[str, np.ndarray], val: dict[str, np.ndarray], opt: MLPTrainOptions,
        log: Any = sys.stdout) -> list[dict[str, float]]:
    """Adam with early stopping on the validation error; leaves the best state in ``model``."""
    gen = torch.Generator().manual_seed(opt.seed)
    tr, va = _tensors(train), _tensors(val)
    optim = torch.optim.AdamW(model.parameters(), lr=opt.lr, weight_decay=opt.weight_decay)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(optim, T_max=max(opt.epochs, 1))
    best, best_state, bad, history = np.inf, None, 0, []
    t0 = time.monotonic()
    n = tr[0].shape[0]
    for epoch in range(opt.epochs):
        model.train()
        perm = torch.randperm(n, generator=gen)
        tot = 0.0
        for i in range(0, n, opt.batch_size):
            idx = perm[i : i + opt.batch_size]
            xi, xv, xt, xm = (t[idx] for t in tr)
            batch = augment(xi, xv, xt, xm, gen, mirror=opt.mirror, rotate=opt.rotate, body_scale=opt.body_scale)
            err, nll = loss_terms(model, *batch)
            loss = err / UNIT_M + opt.nll_weight * nll
            optim.zero_grad()
            loss.backward()
            optim.step()
            tot += float(err.detach()) * len(idx)
        sched.step()
        model.eval()
        v = _val_error(model, va)
        history.append({"epoch": epoch + 1, "train_mm": 1000 * tot / n, "val_mm": 1000 * v, "s": time.monotonic() - t0})
        print(f"epoch {epoch + 1}: train {1000 * tot / n:.1f} mm, val {1000 * v:.1f} mm, {time.monotonic() - t0:.0f} s", file=log, flush=True)
        if v < best - 1e-5:
            best, bad = v, 0
            best_state = {k: t.clone() for k, t in model.state_dict().items()}
        else:
            bad += 1
        if bad >= opt.patience or time.monotonic() - t0 > 60 * opt.max_minutes:
            break
    if best_state is not None:
        model.load_state_dict(best_state)
    return history


def train(opt: MLPTrainOptions, command: str = "", log: Any = sys.stdout) -> MotionMLPPredictor:
    """Train, calibrate and write one model (see the module doc); returns it."""
    torch.manual_seed(opt.seed)
    torch.set_num_threads(opt.threads)
    split = _load(opt)
    train_recs = split["train"]
    if not train_recs or not split["val"]:
        raise ValueError(f"fold {opt.fold} leaves no training or validation recording of {opt.datasets}")
    train_d = prepare(train_recs, opt.stride, opt.history_dct)
    tau = fit_tau(train_d["history"], train_d["future"], train_d["observed"]) if opt.prior else 0.0
    parts = [train_d]
    for f in opt.time_factors:
        parts.append(prepare([fl.time_scaled(r, f) for r in train_recs], opt.aug_stride, opt.history_dct))
    keys = ("inputs", "velocity", "target", "mask")
    tr = {k: np.concatenate([p[k] for p in parts]) for k in keys}
    val = prepare(split["val"], opt.val_stride, opt.history_dct)
    flat = train_d["inputs"].reshape(len(train_d["inputs"]), -1)
    mean, std = flat.mean(0), np.maximum(flat.std(0), 1e-3)
    print(f"fold {opt.fold}: {len(tr['inputs'])} training windows ({len(train_d['inputs'])} unscaled), "
          f"{len(val['inputs'])} validation; tau {tau:g} frames", file=log, flush=True)
    model = TorchMLP(opt.hidden, opt.depth, mean, std, tau, history_dct=opt.history_dct, dropout=opt.dropout)
    history = fit(model, tr, val, opt, log)
    pred = MotionMLPPredictor(model.eval().export(asdict(opt)))
    cal, figures = calibrate(pred, val)
    out = Path(opt.out)
    out.mkdir(parents=True, exist_ok=True)
    pred.weights.save(out / WEIGHTS_NAME, {"scale": cal.scale, "zero_velocity_sigma": cal.zero_velocity_sigma})
    groups = fl.fold_groups(opt.fold) if opt.fold is not None else {"test": (), "val": fl.SHIP_VAL}
    record = {
        "format": "hri_gym.motion_mlp_record/1",
        "created": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "command": command,
        "options": asdict(opt),
        "fold": opt.fold,
        "groups": {k: list(v) for k, v in groups.items()},
        "train_recordings": [r.name for r in train_recs],
        "val_recordings": [r.name for r in split["val"]],
        "tau_frames": tau,
        "windows": {"train": len(tr["inputs"]), "train_unscaled": len(train_d["inputs"]), "val": len(val["inputs"])},
        "history": history,
        "calibration": figures,
        "torch": torch.__version__,
    }
    (out / RECORD_NAME).write_text(json.dumps(record, indent=1), encoding="utf-8")
    pred.record = record
    return pred


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m hri_gym.humans.prediction.mlp_train", description=__doc__.splitlines()[0])
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--fold", type=int, help=f"train fold 0-{fl.N_FOLDS - 1} (its test groups are never read)")
    g.add_argument("--ship", action="store_true", help=f"train the shipped model (validation groups: {', '.join(fl.SHIP_VAL)})")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--data", default=None, help="data root (default: $HRI_GYM_DATA)")
    p.add_argument("--datasets", default="buetepage,thumm", help="comma-separated data sets to train on")
    p.add_argument("--prior", action="store_true", help="learn a correction to the damped constant velocity (default: "
                   "the displacement itself, which did better on the validation groups)")
    p.add_argument("--no-augment", action="store_true", help="no mirroring, rotation or time scaling")
    for name, typ in (("hidden", int), ("depth", int), ("epochs", int), ("lr", float), ("max-minutes", float),
                      ("seed", int), ("nll-weight", float), ("stride", int), ("weight-decay", float),
                      ("history-dct", int), ("dropout", float), ("body-scale", float)):
        p.add_argument(f"--{name}", type=typ, default=None)
    a = p.parse_args(argv)
    opt = MLPTrainOptions(out=a.out, fold=None if a.ship else a.fold, data=a.data,
                          datasets=tuple(s for s in a.datasets.split(",") if s), prior=a.prior)
    if a.no_augment:
        opt.mirror, opt.rotate, opt.time_factors, opt.body_scale = False, 0.0, (), 0.0
    for name in ("hidden", "depth", "epochs", "lr", "max_minutes", "seed", "nll_weight", "stride", "weight_decay",
                 "history_dct", "dropout", "body_scale"):
        if getattr(a, name) is not None:
            setattr(opt, name, getattr(a, name))
    try:
        train(opt, command=" ".join(["python -m hri_gym.humans.prediction.mlp_train", *map(shlex.quote, argv or sys.argv[1:])]))
    except (FileNotFoundError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
