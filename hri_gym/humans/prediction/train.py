"""Train the VAE pair on the recorded human motion; ``main(argv)`` is ``hri-gym predictor train``.

Steps: load both data sets (resampled to 30 Hz by the loaders) and split them by recording
(:mod:`~hri_gym.humans.prediction.motion_data`; the test split is never read here); cut windows
of 50 + 50 frames and add static-person windows; encode them as the predictor does; train the
torso model and the limb model (Adam, mini-batches, random left-right mirroring, KL warm-up,
learning-rate halving on plateaus, early stopping on the validation split, a checkpoint after
every epoch so ``--resume`` continues an interrupted run); write the best weights (float16) and
calibrate the sigma on the validation split; write ``vae_record.json`` (data, split, command,
options, validation figures, calibration).

Needs ``torch`` (the ``predict`` extra).
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import math
import os
import platform
import shlex
import sys
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, TextIO

import numpy as np
import torch

from hri_gym.humans.prediction import representation as rep
from hri_gym.humans.prediction.motion_data import (
    DEFAULT_TEST,
    DEFAULT_VAL,
    EncodedWindows,
    Windows,
    encode_windows,
    load_split,
    make_windows,
    static_windows,
)
from hri_gym.humans.prediction.vae import PoseVAE, VAEConfig, save_weights, vae_loss

__all__ = ["TrainOptions", "fit_model", "main", "recalibrate", "train"]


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


# --------------------------------------------------------------------------------------------
# The whole run
# --------------------------------------------------------------------------------------------


_Encoded = tuple[EncodedWindows, np.ndarray]


def _prepare(opts: TrainOptions, rng: np.random.Generator) -> tuple[dict[str, Any], _Encoded, _Encoded, Windows]:
    t0 = time.time()
    split = load_split(opts.data, opts.datasets, opts.test, opts.val)
    if not split["train"]:
        raise ValueError("no training recordings: every clip matched the test or validation patterns")
    if not split["val"]:
        raise ValueError("no validation recordings: no clip matched the validation patterns")
    L = H = 50
    train_w = make_windows(split["train"], L, H, opts.stride)
    val_w = make_windows(split["val"], L, H, opts.val_stride)
    if len(train_w) == 0:
        raise ValueError(f"nothing to train on: no training recording has {L + H} frames")
    if len(val_w) == 0:
        raise ValueError(f"no validation window: no validation recording has {L + H} frames")
    if opts.limit_windows:
        train_w = train_w.subset(rng.permutation(len(train_w))[: opts.limit_windows])
        val_w = val_w.subset(rng.permutation(len(val_w))[: max(opts.limit_windows // 4, 1)])
    n_static = round(opts.static_fraction * len(train_w))
    static = static_windows(train_w, n_static, rng)
    train_all = Windows.concat([train_w, static]) if n_static else train_w
    enc_train = encode_windows(train_all)
    enc_val = encode_windows(val_w)
    groups = sorted({nm.split("/", 1)[0] for nm in train_all.names})
    def group_of(w: Windows, keep: np.ndarray) -> np.ndarray:
        ds = np.array([groups.index(nm.split("/", 1)[0]) if nm.split("/", 1)[0] in groups else len(groups)
                       for nm in w.names])
        return ds[w.clip[keep]]
    enc_train_group = group_of(train_all, enc_train.keep)
    enc_val_group = group_of(val_w, enc_val.keep)
    info = {
        "datasets": list(opts.datasets),
        "recordings": {k: [r.name for r in v] for k, v in split.items()},
        "frames": {k: int(sum(r.n_frames for r in v)) for k, v in split.items()},
        "windows": {"train_real": len(train_w), "train_static": n_static, "train_used": len(enc_train),
                    "val": len(val_w), "val_used": len(enc_val)},
        "groups": groups,
        "seconds": time.time() - t0,
    }
    return info, (enc_train, enc_train_group), (enc_val, enc_val_group), val_w


def _versions() -> dict[str, str]:
    return {"python": platform.python_version(), "torch": torch.__version__, "numpy": np.__version__}


def _calibrate(out: Path, val_w: Windows, stream: TextIO) -> tuple[Any, dict[str, Any], dict[str, Any]]:
    """Calibrate the weights in ``out`` on ``val_w``; returns the calibration, its figures and
    the validation figures."""
    from hri_gym.humans.prediction.evaluate import calibrate_sigma, evaluate_windows
    from hri_gym.humans.prediction.vae_predictor import VAEPredictor

    _log("calibrating the sigma on the validation split ...", stream)
    predictor = VAEPredictor.load(out / "limbs.pt", out / "torso.pt", None, num_threads=None)
    calibration, cal_fig = calibrate_sigma(predictor, val_w)
    _, val_groups = evaluate_windows(predictor, val_w)
    slim = {g: {k: s[k] for k in ("windows", "fallback_fraction", "mean_error_mm", "first_frame_error_mm",
                                  "first_frame_gap_mm", "coverage_95", "coverage_95_per_joint")}
            for g, s in val_groups.items()}
    for g, s in slim.items():
        me = s["mean_error_mm"]
        _log(f"  validation {g}: VAE {me['vae_faded']:.1f} mm vs zero velocity {me['zero velocity']:.1f} mm "
             f"({me['vae_faded'] / me['zero velocity']:.3f} x), coverage {100 * s['coverage_95']:.1f} %", stream)
    return calibration, cal_fig, slim


def recalibrate(out: str | os.PathLike[str], data: str | None = None, command: str = "",
                stream: TextIO = sys.stderr) -> dict[str, Any]:
    """Re-fit the sigma calibration of the weights in ``out`` on the validation split their
    record names (same windows as in training) and rewrite the record's calibration and
    validation figures. Returns the record."""
    from hri_gym.humans.prediction.vae_predictor import RECORD_NAME

    folder = Path(out)
    path = folder / RECORD_NAME
    try:
        record = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise FileNotFoundError(f"no readable weights record {path}: {exc}") from exc
    split = record["split"]
    opts = record.get("options", {})
    recs = load_split(data, tuple(opts.get("datasets", ("buetepage", "thumm"))),
                      tuple(split["test_patterns"]), tuple(split["val_patterns"]))
    if [r.name for r in recs["val"]] != split["val"]:
        raise ValueError("the validation recordings found differ from the record's; is it the same data?")
    val_w = make_windows(recs["val"], 50, 50, int(opts.get("val_stride", 2)))
    calibration, cal_fig, slim = _calibrate(folder, val_w, stream)
    record.update({"validation": slim, "calibration_figures": cal_fig, "calibration": calibration.to_dict()})
    record.setdefault("recalibrated", []).append({
        "created": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "command": command,
    })
    path.write_text(json.dumps(record, indent=1), encoding="utf-8")
    _log(f"rewrote the calibration in {path}", stream)
    return record


def train(opts: TrainOptions, stream: TextIO = sys.stderr) -> dict[str, Any]:
    """Train, calibrate and write the weights and their record to ``opts.out``; returns the record.

    Raises:
        FileNotFoundError: no data found.
        ValueError: nothing to train on, or no validation data.
    """
    from hri_gym.humans.prediction.vae_predictor import RECORD_NAME

    started = time.time()
    deadline = started + 60.0 * opts.max_minutes
    torch.manual_seed(opts.seed)
    rng = np.random.default_rng(opts.seed)
    if opts.threads:
        torch.set_num_threads(opts.threads)
    out = Path(opts.out)
    ckdir = Path(opts.checkpoints) if opts.checkpoints else out / "checkpoints"
    progress = _Progress(stream, opts.progress)

    _log("loading data and cutting windows ...", stream)
    info, enc_train, enc_val, val_w = _prepare(opts, rng)
    _log(f"  {info['frames']['train']} training frames in {len(info['recordings']['train'])} recordings, "
         f"{info['frames']['val']} validation frames in {len(info['recordings']['val'])}; "
         f"windows {info['windows']} ({info['seconds']:.0f} s)", stream)

    configs = {
        "limbs": VAEConfig.limbs(dropout=opts.dropout),
        "torso": VAEConfig.torso(dropout=opts.dropout),
    }
    models: dict[str, PoseVAE] = {}
    results: dict[str, Any] = {}
    for name in ("torso", "limbs"):
        torch.manual_seed(opts.seed + (1 if name == "limbs" else 2))
        models[name] = PoseVAE(configs[name])
        n_params = sum(p.numel() for p in models[name].parameters())
        _log(f"training the {name} model ({n_params / 1e6:.2f} M parameters, {configs[name]})", stream)
        results[name] = fit_model(
            name, models[name], _tensors(*enc_train, which=name), _tensors(*enc_val, which=name),
            epochs=opts.epochs if name == "limbs" else opts.torso_epochs,
            lr=opts.lr if name == "limbs" else opts.torso_lr,
            kl_weight=opts.kl_weight if name == "limbs" else opts.torso_kl_weight,
            opts=opts, checkpoint=ckdir / f"{name}.ckpt.pt", deadline=deadline, progress=progress,
        )
        _log(f"  {name}: best validation error {results[name]['best_val_error']:.5f} at epoch "
             f"{results[name]['best_epoch']} ({results[name]['stop']}, {results[name]['seconds']:.0f} s)", stream)

    out.mkdir(parents=True, exist_ok=True)
    for name, m in models.items():
        save_weights(m, out / f"{name}.pt", extra={"training": {k: v for k, v in results[name].items() if k != "history"}})
    # Calibrate the shipped (float16-rounded) weights on the validation split.
    calibration, cal_fig, slim = _calibrate(out, val_w, stream)
    record = {
        "format": "hri_gym.vae_record/1",
        "created": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "command": opts.command,
        "options": {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(opts).items()
                    if k not in ("command", "extra_record")},
        "data": {k: v for k, v in info.items() if k != "recordings"},
        "split": {
            "by": "recording (both people of a Bütepage take together)",
            "test_patterns": list(opts.test),
            "val_patterns": list(opts.val),
            "test": info["recordings"]["test"],
            "val": info["recordings"]["val"],
            "train": info["recordings"]["train"],
        },
        "models": {k: {"config": configs[k].to_dict(), "file": f"{k}.pt", "dtype": "float16",
                       "parameters": int(sum(p.numel() for p in models[k].parameters())),
                       **{kk: vv for kk, vv in results[k].items()}} for k in models},
        "validation": slim,
        "calibration_figures": cal_fig,
        "calibration": calibration.to_dict(),
        "seconds_total": time.time() - started,
        "versions": _versions(),
        **opts.extra_record,
    }
    (out / RECORD_NAME).write_text(json.dumps(record, indent=1), encoding="utf-8")
    _log(f"wrote {out / 'limbs.pt'}, {out / 'torso.pt'} and {out / RECORD_NAME} "
         f"({(time.time() - started) / 60:.1f} min in all)", stream)
    return record


def _patterns(text: str | None, default: tuple[str, ...]) -> tuple[str, ...]:
    if text is None:
        return default
    return tuple(p.strip() for p in text.split(",") if p.strip())


def main(argv: list[str] | None = None) -> int:
    """``hri-gym predictor train``: train both VAEs and write their weights and record."""
    d = TrainOptions()
    p = argparse.ArgumentParser(
        prog="hri-gym predictor train",
        description="Train the thesis's VAE pair (limbs and torso) on the recorded human motion.",
    )
    p.add_argument("--data", default=None, help="data root with buetepage_data4/ and thumm_vicon/ (default: $HRI_GYM_DATA or the user cache)")
    p.add_argument("--datasets", default=",".join(d.datasets), help="data sets to use, comma-separated")
    p.add_argument("--out", default=d.out, help="folder for limbs.pt, torso.pt and vae_record.json")
    p.add_argument("--checkpoints", default=None, help="folder for the per-epoch checkpoints (default: OUT/checkpoints)")
    p.add_argument("--resume", action="store_true", help="continue from the checkpoints")
    p.add_argument("--seed", type=int, default=d.seed)
    p.add_argument("--epochs", type=int, default=d.epochs, help="most epochs of the limb model")
    p.add_argument("--torso-epochs", type=int, default=d.torso_epochs, help="most epochs of the torso model")
    p.add_argument("--batch-size", type=int, default=d.batch_size)
    p.add_argument("--lr", type=float, default=d.lr, help="learning rate of the limb model")
    p.add_argument("--torso-lr", type=float, default=d.torso_lr)
    p.add_argument("--weight-decay", type=float, default=d.weight_decay)
    p.add_argument("--patience", type=int, default=d.patience, help="epochs without a better validation error before stopping")
    p.add_argument("--kl-weight", type=float, default=d.kl_weight, help="weight of the limb model's KL term (1: the ELBO)")
    p.add_argument("--torso-kl-weight", type=float, default=d.torso_kl_weight)
    p.add_argument("--kl-warmup", type=int, default=d.kl_warmup, help="epochs over which the KL weight ramps up")
    p.add_argument("--nll-beta", type=float, default=d.nll_beta,
                   help="beta-NLL weight of the limb model's likelihood (0: thesis eq. 4.8; 1: the mean learns as with MSE)")
    p.add_argument("--mean-loss", choices=["likelihood", "point"], default=d.mean_loss,
                   help="what trains the forecast mean: the likelihood itself (eq. 4.8 / MSE) or the "
                        "Euclidean point error (the sigma still by eq. 4.8)")
    p.add_argument("--point-scale", type=float, default=d.point_scale,
                   help="error scale of --mean-loss point, model units (normalised limbs; 0.1 m for the torso)")
    p.add_argument("--dropout", type=float, default=d.dropout)
    p.add_argument("--static-fraction", type=float, default=d.static_fraction, help="static-person windows per real training window")
    p.add_argument("--stride", type=int, default=d.stride, help="frames between training windows")
    p.add_argument("--val-stride", type=int, default=d.val_stride, help="frames between validation windows")
    p.add_argument("--no-balance", action="store_true",
                   help="draw every training window each epoch (default: as many of each data set as the smallest has)")
    p.add_argument("--no-mirror", action="store_true", help="no left-right mirror augmentation")
    p.add_argument("--threads", type=int, default=d.threads, help="torch threads for training")
    p.add_argument("--max-minutes", type=float, default=d.max_minutes, help="stop training after this many minutes (keeps the best)")
    p.add_argument("--test", default=None, help="regular expressions of the test clips, comma-separated (never trained or validated on)")
    p.add_argument("--val", default=None, help="regular expressions of the validation clips, comma-separated")
    p.add_argument("--limit-windows", type=int, default=None, help="use at most this many training windows (quick runs)")
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--recalibrate", action="store_true",
                   help="don't train: re-fit the sigma calibration of the weights in OUT on their record's validation split")
    args = p.parse_args(argv)
    command = "hri-gym predictor train " + " ".join(shlex.quote(a) for a in (sys.argv[1:] if argv is None else argv))
    if args.recalibrate:
        try:
            recalibrate(args.out, args.data, command)
        except (FileNotFoundError, ValueError, KeyError) as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        return 0
    if args.stride < 1 or args.val_stride < 1 or args.batch_size < 1 or args.epochs < 0 or args.torso_epochs < 0:
        p.error("strides, batch size and epochs must be positive")
    opts = replace(
        d,
        data=args.data,
        datasets=tuple(s.strip() for s in args.datasets.split(",") if s.strip()),
        test=_patterns(args.test, DEFAULT_TEST),
        val=_patterns(args.val, DEFAULT_VAL),
        out=args.out,
        checkpoints=args.checkpoints,
        seed=args.seed,
        epochs=args.epochs,
        torso_epochs=args.torso_epochs,
        batch_size=args.batch_size,
        lr=args.lr,
        torso_lr=args.torso_lr,
        weight_decay=args.weight_decay,
        patience=args.patience,
        kl_weight=args.kl_weight,
        torso_kl_weight=args.torso_kl_weight,
        kl_warmup=args.kl_warmup,
        nll_beta=args.nll_beta,
        mean_loss=args.mean_loss,
        point_scale=args.point_scale,
        dropout=args.dropout,
        static_fraction=args.static_fraction,
        stride=args.stride,
        val_stride=args.val_stride,
        mirror=not args.no_mirror,
        balance=not args.no_balance,
        threads=args.threads,
        max_minutes=args.max_minutes,
        resume=args.resume,
        limit_windows=args.limit_windows,
        progress=not args.no_progress,
        command=command,
    )
    try:
        train(opts)
    except (FileNotFoundError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
