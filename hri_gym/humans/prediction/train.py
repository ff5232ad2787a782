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
import os
import platform
import shlex
import sys
import time
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any, TextIO

import numpy as np
import torch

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
from hri_gym.humans.prediction.vae import PoseVAE, VAEConfig, save_weights
from hri_gym.humans.prediction.vae_fit import (
    TrainOptions,
    _log,
    _Progress,
    _tensors,
    fit_model,
)

__all__ = ["TrainOptions", "fit_model", "main", "recalibrate", "train"]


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
