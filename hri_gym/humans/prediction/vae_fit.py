"""Training one model of the VAE pair: options, tensors, mirroring, evaluation and the epoch loop with early stopping (:func:`fit_model`).

Needs ``torch`` (the ``predict`` extra).
"""

from __future__ import annotations

import math
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import numpy as np
import torch

from hri_gym.humans.prediction import representation as rep
from hri_gym.humans.prediction.motion_data import (
    DEFAULT_TEST,
    DEFAULT_VAL,
    EncodedWindows,
)
from hri_gym.humans.prediction.vae import PoseVAE, vae_loss


@dataclass
class TrainOptions:
    """Options of :func:`train` (the command's flags)."""

    data: str | None = None
    datasets: tuple[str, ...] = ("buetepage", "thumm")
    test: tuple[str, ...] = DEFAULT_TEST
    val: tuple[str, ...] = DEFAULT_VAL
    out: str = "runs/vae"
    checkpoints: str | None = None
    seed: int = 0
    epochs: int = 60
    torso_epochs: int = 60
    batch_size: int = 256
    lr: float = 5e-4
    torso_lr: float = 1e-3
    weight_decay: float = 1e-5
    patience: int = 8
    kl_weight: float = 1.0
    torso_kl_weight: float = 0.1
    kl_warmup: int = 3
    nll_beta: float = 0.0
    mean_loss: str = "point"
    point_scale: float = 0.05
    dropout: float = 0.1
    static_fraction: float = 0.1
    stride: int = 1
    val_stride: int = 2
    mirror: bool = True
    balance: bool = True
    threads: int = 2
    max_minutes: float = 45.0
    resume: bool = False
    progress: bool = True
    limit_windows: int | None = None
    command: str = ""
    extra_record: dict[str, Any] = field(default_factory=dict)


# --------------------------------------------------------------------------------------------
# Progress
# --------------------------------------------------------------------------------------------


class _Progress:
    """A one-line progress bar on a terminal; a line every tenth of an epoch otherwise."""

    def __init__(self, stream: TextIO, enabled: bool) -> None:
        self.stream = stream
        self.enabled = enabled
        self.tty = bool(getattr(stream, "isatty", lambda: False)())
        self._last_tenth = -1

    def update(self, label: str, done: int, total: int, info: str) -> None:
        if not self.enabled:
            return
        frac = done / max(total, 1)
        if self.tty:
            n = int(28 * frac)
            self.stream.write(f"\r{label} [{'#' * n}{'.' * (28 - n)}] {done}/{total} {info}   ")
            self.stream.flush()
        else:
            tenth = int(10 * frac)
            if tenth != self._last_tenth:
                self._last_tenth = tenth
                self.stream.write(f"{label} {100 * frac:3.0f}% {done}/{total} {info}\n")
                self.stream.flush()

    def end(self, line: str) -> None:
        self._last_tenth = -1
        if self.enabled and self.tty:
            self.stream.write("\r" + " " * 100 + "\r")
        self.stream.write(line + "\n")
        self.stream.flush()


def _log(msg: str, stream: TextIO = sys.stderr) -> None:
    stream.write(msg + "\n")
    stream.flush()


# --------------------------------------------------------------------------------------------
# Tensors and mirroring
# --------------------------------------------------------------------------------------------


@dataclass
class _Set:
    x: torch.Tensor  # (N, in_dim)
    y: torch.Tensor  # (N, out_dim)
    m: torch.Tensor  # (N, out_dim) 0/1
    group: np.ndarray  # (N,) int: the window's data set

    def __len__(self) -> int:
        return int(self.x.shape[0])


def _tensors(enc: EncodedWindows, group: np.ndarray, which: str) -> _Set:
    if which == "limbs":
        x, y, m = enc.limbs_in, enc.limbs_target, enc.limbs_mask
    else:
        x, y, m = enc.torso_in[:, :, None], enc.torso_target[:, :, None], enc.torso_mask[:, :, None]
    n = x.shape[0]
    mask = np.repeat(m[..., None], 3, axis=-1).astype(np.float32)
    return _Set(
        torch.from_numpy(np.ascontiguousarray(x.reshape(n, -1), dtype=np.float32)),
        torch.from_numpy(np.ascontiguousarray(y.reshape(n, -1), dtype=np.float32)),
        torch.from_numpy(np.ascontiguousarray(mask.reshape(n, -1))),
        np.asarray(group, dtype=int),
    )


def _mirror_maps(frames: int, points: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Index and sign of the flattened ``(frames, points, 3)`` left-right mirror image."""
    perm = [m - 1 for m in rep.MIRROR[1:]] if points == rep.N_LIMB_POINTS else list(range(points))
    idx = np.arange(frames * points * 3).reshape(frames, points, 3)[:, perm, :].reshape(-1)
    sign = np.tile(np.array([1.0, -1.0, 1.0], np.float32), frames * points)
    return torch.from_numpy(idx), torch.from_numpy(sign)


# --------------------------------------------------------------------------------------------
# One model
# --------------------------------------------------------------------------------------------


def _evaluate(model: PoseVAE, data: _Set, kl_weight: float, batch: int = 2048) -> dict[str, Any]:
    """Validation figures with the latents at their means: loss and mean point error (data
    units) per data set, and ``error``: their mean (each data set counts the same)."""
    model.eval()
    cfg = model.config
    tot = n = 0.0
    groups = sorted(set(data.group.tolist()))
    err_sum = dict.fromkeys(groups, 0.0)
    cnt = dict.fromkeys(groups, 0.0)
    g_all = torch.from_numpy(data.group)
    with torch.no_grad():
        for s in range(0, len(data), batch):
            x, y, m = data.x[s : s + batch], data.y[s : s + batch], data.m[s : s + batch]
            out = model(x, sample=False)
            loss = vae_loss(out, y, m, kl_weight=kl_weight, scale=cfg.scale)
            tot += float(loss.total) * len(x)
            n += len(x)
            d = (out.mean * cfg.scale - y).reshape(len(x), -1, 3)
            mp = m.reshape(len(x), -1, 3)[..., 0]
            e = (d.norm(dim=-1) * mp).sum(-1)
            c = mp.sum(-1)
            g = g_all[s : s + batch]
            for k in groups:
                sel = g == k
                err_sum[k] += float(e[sel].sum())
                cnt[k] += float(c[sel].sum())
    per = [err_sum[k] / max(cnt[k], 1) for k in groups]
    return {"loss": tot / max(n, 1), "error": float(np.mean(per)), "per_group": per}


def _save_atomic(obj: Any, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    torch.save(obj, tmp)
    os.replace(tmp, path)


def fit_model(
    name: str,
    model: PoseVAE,
    train_set: _Set,
    val_set: _Set,
    *,
    epochs: int,
    lr: float,
    kl_weight: float,
    opts: TrainOptions,
    checkpoint: Path | None,
    deadline: float,
    progress: _Progress,
) -> dict[str, Any]:
    """Train one model with early stopping on the validation error; returns its history.

    The model ends holding the best validation state. With ``opts.resume`` and an existing
    ``checkpoint`` training continues from it (or ends at once when it had finished).
    """
    cfg = model.config
    gen = torch.Generator().manual_seed(opts.seed)
    opt = torch.optim.Adam(model.parameters(), lr=lr, weight_decay=opts.weight_decay)
    sched = torch.optim.lr_scheduler.ReduceLROnPlateau(opt, factor=0.5, patience=max(opts.patience // 3, 1))
    mi_in, ms_in = _mirror_maps(cfg.frames_in, cfg.points)
    mi_out, ms_out = _mirror_maps(cfg.frames_out, cfg.points)
    history: list[dict[str, float]] = []
    best = math.inf
    best_epoch = -1
    best_state: dict[str, torch.Tensor] | None = None
    bad = 0
    start_epoch = 0
    wall = 0.0
    finished = False
    if opts.resume and checkpoint is not None and checkpoint.is_file():
        ck = torch.load(checkpoint, map_location="cpu", weights_only=False)
        if ck.get("config") != cfg.to_dict():
            raise ValueError(f"{checkpoint}: the checkpoint is for another model config; delete it or change --checkpoints")
        model.load_state_dict(ck["model"])
        opt.load_state_dict(ck["optimizer"])
        sched.load_state_dict(ck["scheduler"])
        gen.set_state(ck["generator"])
        history, best, best_epoch, best_state = ck["history"], ck["best"], ck["best_epoch"], ck["best_state"]
        bad, start_epoch, wall, finished = ck["bad"], ck["epoch"] + 1, ck["wall"], ck["finished"]
        _log(f"[{name}] resumed from {checkpoint} after epoch {start_epoch} (best {best:.5f} at {best_epoch + 1})")
    n = len(train_set)
    steps = max(math.ceil(n / opts.batch_size), 1)
    yv = val_set.y.reshape(len(val_set), -1, 3)
    mv = val_set.m.reshape(len(val_set), -1, 3)[..., 0]
    zero_per = []
    for k in sorted(set(val_set.group.tolist())):
        sel = torch.from_numpy(val_set.group == k)
        zero_per.append(float((yv[sel].norm(dim=-1) * mv[sel]).sum() / mv[sel].sum().clamp_min(1.0)))
    zero_error = float(np.mean(zero_per))
    # Each epoch draws at most as many windows of each data set as the smallest one has.
    tgroups = [np.flatnonzero(train_set.group == k) for k in sorted(set(train_set.group.tolist()))]
    per_epoch = min(len(g) for g in tgroups) if opts.balance else None
    n_epoch = sum(min(len(g), per_epoch) for g in tgroups) if per_epoch else n
    steps = max(math.ceil(n_epoch / opts.batch_size), 1)
    _log(f"[{name}] {n} training windows ({n_epoch} per epoch), {len(val_set)} validation windows; "
         f"validation error of 'no change' (zero velocity): {zero_error:.5f} (per data set "
         f"{', '.join(f'{z:.5f}' for z in zero_per)})")
    stop_reason = "finished earlier" if finished else "max epochs"
    for epoch in range(start_epoch, epochs if not finished else start_epoch):
        if time.time() > deadline:
            stop_reason = "time limit"
            break
        t0 = time.time()
        model.train()
        warm = min(1.0, (epoch + 1) / max(opts.kl_warmup, 1))
        if per_epoch:
            seed = int(torch.randint(0, 2**31 - 1, (1,), generator=gen))
            r = np.random.default_rng(seed)
            pick = np.concatenate([r.choice(g, size=min(len(g), per_epoch), replace=False) for g in tgroups])
            perm = torch.from_numpy(pick)[torch.randperm(len(pick), generator=gen)]
        else:
            perm = torch.randperm(n, generator=gen)
        run = {"loss": 0.0, "rec": 0.0, "kl": 0.0}
        for step in range(steps):
            idx = perm[step * opts.batch_size : (step + 1) * opts.batch_size]
            x, y, m = train_set.x[idx], train_set.y[idx], train_set.m[idx]
            if opts.mirror:
                flip = torch.rand(len(idx), generator=gen) < 0.5
                if flip.any():
                    x, y, m = x.clone(), y.clone(), m.clone()
                    x[flip] = x[flip][:, mi_in] * ms_in
                    y[flip] = y[flip][:, mi_out] * ms_out
                    m[flip] = m[flip][:, mi_out]
            out = model(x)
            loss = vae_loss(out, y, m, kl_weight=kl_weight * warm, scale=cfg.scale, nll_beta=opts.nll_beta,
                            mean_loss=opts.mean_loss, point_scale=opts.point_scale)
            opt.zero_grad(set_to_none=True)
            loss.total.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), 100.0)
            opt.step()
            for k, v in (("loss", loss.total), ("rec", loss.reconstruction), ("kl", loss.kl)):
                run[k] += float(v.detach())
            progress.update(f"[{name}] epoch {epoch + 1}/{epochs}", step + 1, steps,
                            f"loss {run['loss'] / (step + 1):9.3f}")
        val = _evaluate(model, val_set, kl_weight)
        sched.step(val["error"])
        dt = time.time() - t0
        wall += dt
        row = {"epoch": epoch + 1, "train_loss": run["loss"] / steps, "train_rec": run["rec"] / steps,
               "train_kl": run["kl"] / steps, "val_loss": val["loss"], "val_error": val["error"],
               "val_error_per_dataset": val["per_group"],
               "lr": opt.param_groups[0]["lr"], "seconds": dt}
        history.append(row)
        improved = val["error"] < best - 1e-6
        if improved:
            best, best_epoch, bad = val["error"], epoch, 0
            best_state = {k: v.detach().clone() for k, v in model.state_dict().items()}
        else:
            bad += 1
        progress.end(
            f"[{name}] epoch {epoch + 1}: train loss {row['train_loss']:.3f} (kl {row['train_kl']:.2f}), "
            f"val loss {val['loss']:.3f}, val error {val['error']:.5f}{' *' if improved else ''} "
            f"({', '.join(f'{v:.5f}' for v in val['per_group'])}), "
            f"lr {row['lr']:.1e}, {dt:.1f} s"
        )
        finished = bad >= opts.patience
        if checkpoint is not None:
            _save_atomic(
                {"config": cfg.to_dict(), "model": model.state_dict(), "optimizer": opt.state_dict(),
                 "scheduler": sched.state_dict(), "generator": gen.get_state(), "history": history,
                 "best": best, "best_epoch": best_epoch, "best_state": best_state, "bad": bad,
                 "epoch": epoch, "wall": wall, "finished": finished},
                checkpoint,
            )
        if finished:
            stop_reason = f"early stop (no improvement in {opts.patience} epochs)"
            break
    if best_state is not None:
        model.load_state_dict(best_state)
    model.eval()
    return {"epochs_run": len(history), "best_epoch": best_epoch + 1, "best_val_error": best,
            "val_error_zero_change": zero_error, "val_error_zero_change_per_dataset": zero_per,
            "stop": stop_reason, "seconds": wall, "history": history}


