"""Evaluate the VAE predictor on held-out recordings, next to zero and constant velocity.

``main(argv)`` is the ``hri-gym predictor evaluate`` command. On every window of 50 frames in,
50 out of the chosen recordings (the test split of the weights' record by default) it prints:

* mean per-joint error (mm, Euclidean over the 9 points, world frame) per forecast frame 1-50 of
  the VAE without and with the faded offset, zero velocity and constant velocity (the thesis's
  Tables 4.2/4.3 in mm), and the mean over the horizon;
* the first frame's gap to the last observed pose, with and without the faded offset;
* the mean log-sigma per joint and axis for forecast frames 1 and 50 (Table 4.1): the limb
  model's own sigma (normalised units, as in the thesis) and the calibrated world sigma (m);
* calibration: the fraction of true future positions inside the predicted 95 % region (the 3-D
  ellipsoid ``sum(((x - mean) / sigma)^2) <= 7.81``) per joint, and per axis inside
  ``mean +- 1.96 sigma``.

:func:`calibrate_sigma` (used by the training command) fits the sigma calibration on windows.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hri_gym.humans.prediction import representation as rep
from hri_gym.humans.prediction.base import Predictor
from hri_gym.humans.prediction.baselines import ConstantVelocityPredictor, ZeroVelocityPredictor
from hri_gym.humans.prediction.motion_data import (
    DEFAULT_TEST,
    DEFAULT_VAL,
    Windows,
    load_split,
    make_windows,
)
from hri_gym.humans.skeleton import JOINT_NAMES, N_JOINTS, TORSO

__all__ = [
    "WindowResults",
    "calibrate_sigma",
    "evaluate_windows",
    "forecast_windows",
    "main",
    "summarise",
]

_CHI2_3_95 = 7.814727903251178
_Z_95 = 1.959963984540054


@dataclass
class WindowResults:
    """Forecasts of a set of windows and their truth (world frame, metres)."""

    truth: np.ndarray  # (N, H, 9, 3) (0 where unobserved)
    observed: np.ndarray  # (N, H, 9) bool
    last: np.ndarray  # (N, 9, 3) last observed pose
    mean: np.ndarray  # (N, H, 9, 3) VAE with the faded offset
    raw_mean: np.ndarray  # (N, H, 9, 3) VAE without it
    sigma: np.ndarray  # (N, H, 9, 3) calibrated
    raw_sigma: np.ndarray
    limb_sigma: np.ndarray  # (N, H, 8, 3) normalised units
    ok: np.ndarray  # (N,) VAE ran (no fallback)
    yaw: np.ndarray  # (N,)
    dataset: np.ndarray  # (N,) str
    baselines: dict[str, np.ndarray]  # name -> (N, H, 9, 3) mean


def forecast_windows(predictor: Any, windows: Windows, baselines: dict[str, Predictor] | None = None) -> WindowResults:
    """Run ``predictor.forecast_batch`` (a :class:`VAEPredictor`) and ``baselines`` on ``windows``."""
    L = windows.history
    pos = windows.positions.astype(float)
    val = windows.valid
    hist = rep.fill_gaps(pos[:, :L], val[:, :L])
    fc = predictor.forecast_batch(hist, val[:, :L])
    frame, _, _ = rep.body_frame(hist, val[:, :L])
    truth = np.nan_to_num(pos[:, L:])
    names = np.array([n.split("/", 1)[0] for n in windows.names])
    base: dict[str, np.ndarray] = {}
    for name, p in (baselines or {}).items():
        out = np.empty_like(truth)
        for i in range(len(windows)):
            out[i] = p.predict(pos[i, :L], val[i, :L]).mean
        base[name] = out
    return WindowResults(
        truth=truth,
        observed=val[:, L:],
        last=fc.last,
        mean=fc.mean,
        raw_mean=fc.raw_mean,
        sigma=fc.sigma,
        raw_sigma=fc.raw_sigma,
        limb_sigma=fc.limb_sigma,
        ok=fc.ok,
        yaw=frame.yaw,
        dataset=names[windows.clip] if len(windows) else np.zeros(0, str),
        baselines=base,
    )


def _quantile_scale(m2: np.ndarray, observed: np.ndarray) -> np.ndarray:
    """``(H, 9)`` factor that puts 95 % of the squared Mahalanobis distances inside CHI2_3_95."""
    h, j = m2.shape[1:]
    out = np.ones((h, j))
    for k in range(h):
        for i in range(j):
            v = m2[:, k, i][observed[:, k, i]]
            if len(v):
                out[k, i] = np.sqrt(max(float(np.quantile(v, 0.95)), 1e-12) / _CHI2_3_95)
    return out


def _fit_log_variance(x: np.ndarray, e: np.ndarray, iterations: int = 50) -> np.ndarray:
    """Weights ``w`` maximising the Gaussian likelihood of errors ``e`` ``(n,)`` with
    ``log var = x @ w`` (``x`` ``(n, f)``, first column ones)."""
    w = np.zeros(x.shape[1])
    if len(e) < x.shape[1] + 1:
        w[0] = np.log(max(float(np.mean(e**2)) if len(e) else 1e-6, 1e-12))
        return w
    e2 = np.maximum(e**2, 1e-14)
    w[0] = np.log(e2.mean())
    for _ in range(iterations):
        r = e2 * np.exp(-(x @ w))
        grad = 0.5 * x.T @ (1.0 - r)
        hess = 0.5 * (x * r[:, None]).T @ x + 1e-6 * np.eye(x.shape[1])
        step = np.linalg.solve(hess, grad)
        w -= np.clip(step, -2.0, 2.0)
        if np.abs(step).max() < 1e-8:
            break
    return w


def _fit_torso_weight(
    r2: np.ndarray, limb_var: np.ndarray, torso_var: np.ndarray, observed: np.ndarray
) -> np.ndarray:
    """``(H, 9)`` weight ``t`` of the torso variance maximising the Gaussian likelihood of the
    squared errors ``r2`` under ``var = a^2 (limb_var + t^2 torso_var)`` (``a`` free), by a grid."""
    grid = np.concatenate([[0.0], np.exp(np.linspace(np.log(0.05), np.log(4.0), 40))])
    h, j = r2.shape[1:3]
    out = np.ones((h, j))
    for k in range(h):
        for i in range(j):
            o = observed[:, k, i]
            if o.sum() < 10:
                continue
            rr, lv, tv = r2[o, k, i], limb_var[o, k, i], torso_var[o, k, i]
            if not lv.any():  # the torso point: its variance is the torso's alone
                continue
            best = -np.inf
            for t in grid:
                v = np.maximum(lv + t * t * tv, 1e-18)
                a2 = float(np.mean(rr / v))
                ll = -0.5 * (np.log(v).sum() + rr.size * np.log(max(a2, 1e-30)))
                if ll > best:
                    best, out[k, i] = ll, t
    return out


#: Slopes tried for the log squared Mahalanobis distance in the joint speed feature (twice the
#: slope of the log scale). Not negative: a livelier joint is never taken as more predictable.
_SPEED_SLOPE_GRID = np.linspace(0.0, 4.0, 41)
#: Forecast frames (either side and the frame itself) whose losses choose one frame's slope.
_SPEED_SLOPE_FRAMES = 2
#: Fewest observations of a joint and frame for a recording group to set its scale.
_MIN_GROUP_OBSERVATIONS = 20


def _pinball(u: np.ndarray, q: float) -> np.ndarray:
    return np.where(u >= 0, q * u, (q - 1) * u)


def _fit_speed_slope(y: np.ndarray, observed: np.ndarray, x: np.ndarray, group: np.ndarray) -> np.ndarray:
    """``(H, 9)`` slope ``b`` of the 95 % quantile of ``y`` (log squared Mahalanobis distances,
    ``(n, H, 9)``) in the joint speed feature ``x`` ``(n, 9)``, by quantile regression with one
    intercept per recording group (``group`` ``(n,)``) and frame: so that the slope comes from
    the speed variation within a group, not from one group being both faster and better covered
    than another. The losses of neighbouring frames are pooled, which steadies the slope."""
    groups = [np.flatnonzero(group == g) for g in np.unique(group)]
    h = y.shape[1]
    loss = np.zeros((len(_SPEED_SLOPE_GRID), *y.shape[1:]))
    for i, b in enumerate(_SPEED_SLOPE_GRID):
        u = np.where(observed, y - b * x[:, None, :], np.nan)
        for idx in groups:
            ug = u[idx]
            q = np.nanquantile(ug, 0.95, axis=0)
            loss[i] += np.nansum(_pinball(ug - q, 0.95), axis=0)
    w = _SPEED_SLOPE_FRAMES
    pooled = np.stack([loss[:, max(k - w, 0) : k + w + 1].sum(axis=1) for k in range(h)], axis=1)
    out: np.ndarray = _SPEED_SLOPE_GRID[np.argmin(pooled, axis=0)]
    return out


def _worst_group_scale(y: np.ndarray, observed: np.ndarray, group: np.ndarray) -> np.ndarray:
    """``(H, 9)`` factor on the sigma such that, in every recording group (with enough
    observations), 95 % of the joint's positions lie inside the 95 % region: the coverage bar
    holds per data set, and a group that needs a larger sigma must not be averaged away by
    calmer ones."""
    h, j = y.shape[1:]
    log_q = np.full((h, j), -np.inf)
    for g in np.unique(group):
        sel = group == g
        u = np.where(observed[sel], y[sel], np.nan)
        enough = observed[sel].sum(axis=0) >= _MIN_GROUP_OBSERVATIONS
        if enough.any():
            q = np.nanquantile(u, 0.95, axis=0)
            log_q = np.where(enough, np.maximum(log_q, q), log_q)
    # Joints and frames no group observed often enough: every observation together.
    rest = ~np.isfinite(log_q)
    if rest.any():
        seen = observed.any(axis=0)
        with np.errstate(all="ignore"):
            q = np.nanquantile(np.where(observed, y, np.nan), 0.95, axis=0)
        log_q = np.where(rest, np.where(seen, q, np.log(_CHI2_3_95)), log_q)
    out: np.ndarray = np.sqrt(np.exp(np.maximum(log_q, np.log(1e-12))) / _CHI2_3_95)
    return out


def calibrate_sigma(predictor: Any, windows: Windows) -> tuple[Any, dict[str, Any]]:
    """Fit a :class:`SigmaCalibration` for ``predictor`` on (validation) ``windows``.

    1. the torso sigma: per forecast frame and body-frame axis, the log-variance of the torso
       forecast's error as a linear function of the torso's recent motion
       (:func:`~hri_gym.humans.prediction.vae_predictor.torso_motion`), maximum likelihood;
    2. the scale: per joint and frame, the factor that makes the 3-D 95 % region of the model
       sigma (with the torso sigma) hold 95 % of the true positions, growing with the joint's
       recent speed (:func:`~hri_gym.humans.prediction.vae_predictor.joint_speed`; the slope by
       quantile regression within recording groups, :func:`_fit_speed_slope`), and set so that
       this holds in each data set of ``windows`` (:func:`_worst_group_scale`);
    3. the zero-velocity fallback's sigma, the same way.

    Returns:
        ``(calibration, figures)``; ``predictor.calibration`` is left as the result.
    """
    from hri_gym.humans.prediction.vae_predictor import SigmaCalibration

    h = predictor.horizon
    predictor.calibration = SigmaCalibration.uncalibrated(h)
    res = forecast_windows(predictor, windows)
    ok = res.ok
    obs = res.observed[ok]
    # 1. torso sigma in the body frame: log-variance linear in the motion features, maximum
    #    likelihood (a convex problem: Newton's method) per forecast frame and axis.
    from hri_gym.humans.prediction.vae_predictor import joint_speed, torso_motion

    err = res.truth[ok, :, TORSO] - res.mean[ok, :, TORSO]  # (n, H, 3)
    err_body = rep.rotate_z(err, -res.yaw[ok])
    hist = rep.fill_gaps(windows.positions[ok, : windows.history].astype(float), windows.valid[ok, : windows.history])
    feats = torso_motion(hist)  # (n, 3)
    log_var = np.zeros((h, 3, feats.shape[1]))
    for k in range(h):
        o = obs[:, k, TORSO]
        for c in range(3):
            log_var[k, c] = _fit_log_variance(feats[o], err_body[o, k, c])
    # 3. zero velocity: all windows.
    r_zv = res.truth - res.last[:, None]
    zv_scale = _quantile_scale((r_zv**2).sum(-1), res.observed)  # sigma such that |r|^2 / s^2 ...
    zero_velocity_sigma = zv_scale  # isotropic per-axis sigma: m2 = |r|^2 / s^2 with s = 1
    # 2. the torso's weight in each joint's variance (maximum likelihood), then the scale that
    #    puts 95 % of the validation positions inside the 95 % region.
    ones = np.ones((h, N_JOINTS))
    predictor.calibration = SigmaCalibration(ones, log_var, zero_velocity_sigma, 0.0 * ones)
    limb_var = forecast_windows(predictor, windows).raw_sigma[ok] ** 2
    predictor.calibration = SigmaCalibration(ones, log_var, zero_velocity_sigma, ones)
    res = forecast_windows(predictor, windows)
    torso_var = np.maximum(res.raw_sigma[ok] ** 2 - limb_var, 0.0)
    r2 = (res.truth[ok] - res.mean[ok]) ** 2
    torso_scale = _fit_torso_weight(r2, limb_var, torso_var, obs)
    var = limb_var + torso_scale[None, :, :, None] ** 2 * torso_var
    m2 = (r2 / np.maximum(var, 1e-18)).sum(-1)
    y = np.log(np.maximum(m2, 1e-30))
    speed = joint_speed(hist)
    group = res.dataset[ok]
    slope = _fit_speed_slope(y, obs, speed, group)
    scale = _worst_group_scale(y - slope[None] * speed[:, None, :], obs, group)
    calibration = SigmaCalibration(scale, log_var, zero_velocity_sigma, torso_scale, slope / 2)
    predictor.calibration = calibration
    figures = {
        "windows": len(windows),
        "vae_windows": int(ok.sum()),
        "torso_log_var_frame_50": np.round(log_var[-1], 3).tolist(),
        "scale_mean_per_joint": dict(zip(JOINT_NAMES, np.round(scale.mean(axis=0), 3).tolist(), strict=True)),
        "torso_scale_mean_per_joint": dict(zip(JOINT_NAMES, np.round(torso_scale.mean(axis=0), 3).tolist(), strict=True)),
        "speed_slope_mean_per_joint": dict(zip(JOINT_NAMES, np.round(slope.mean(axis=0) / 2, 3).tolist(), strict=True)),
        "groups": sorted(set(group.tolist())),
        "method": "scale * exp(speed_slope * joint_speed): slope by within-group quantile regression, "
                  "scale the largest of the groups' 95 % quantiles",
    }
    return calibration, figures


def _masked_mean(x: np.ndarray, m: np.ndarray, axis: Any = None) -> Any:
    return (x * m).sum(axis=axis) / np.maximum(m.sum(axis=axis), 1)


def summarise(res: WindowResults, select: np.ndarray | None = None) -> dict[str, Any]:
    """Figures of a set of windows (see the module doc); ``select`` a boolean window mask."""
    sel = np.ones(len(res.ok), bool) if select is None else select
    obs = res.observed[sel].astype(float)
    truth = res.truth[sel]

    def err(mean: np.ndarray) -> np.ndarray:
        return np.linalg.norm(mean[sel] - truth, axis=-1)  # (n, H, 9)

    models = {"vae": res.raw_mean, "vae_faded": res.mean, **res.baselines}
    per_frame = {k: 1000 * _masked_mean(err(v), obs, axis=(0, 2)) for k, v in models.items()}
    overall = {k: float(1000 * _masked_mean(err(v), obs)) for k, v in models.items()}
    per_joint = {k: (1000 * _masked_mean(err(v), obs, axis=(0, 1))).tolist() for k, v in models.items()}
    last = res.last[sel]
    gap_raw = 1000 * np.linalg.norm(res.raw_mean[sel][:, 0] - last, axis=-1).mean()
    gap_faded = 1000 * np.linalg.norm(res.mean[sel][:, 0] - last, axis=-1).mean()
    r = res.mean[sel] - truth
    sig = np.maximum(res.sigma[sel], 1e-12)
    inside = (((r / sig) ** 2).sum(-1) <= _CHI2_3_95).astype(float)
    axis_in = (np.abs(r) <= _Z_95 * sig).astype(float)
    cov_joint = _masked_mean(inside, obs, axis=(0, 1))
    cov_axis = _masked_mean(axis_in, obs[..., None], axis=(0, 1))  # (9, 3)
    cov_frame = _masked_mean(inside, obs, axis=(0, 2))
    log_sigma = np.log(np.maximum(res.sigma[sel], 1e-12))
    limb_log = np.log(np.maximum(res.limb_sigma[sel][res.ok[sel]], 1e-12))
    out: dict[str, Any] = {
        "windows": int(sel.sum()),
        "fallback_fraction": float(1.0 - res.ok[sel].mean()) if sel.any() else 0.0,
        "mean_error_mm": overall,
        "ratio_to_zero_velocity": {k: v / overall["zero velocity"] for k, v in overall.items()} if "zero velocity" in overall else {},
        "per_frame_error_mm": {k: np.round(v, 2).tolist() for k, v in per_frame.items()},
        "per_joint_error_mm": per_joint,
        "first_frame_error_mm": {k: float(v[0]) for k, v in per_frame.items()},
        "first_frame_gap_mm": {"vae": float(gap_raw), "vae_faded": float(gap_faded)},
        "coverage_95": float(_masked_mean(inside, obs)),
        "coverage_95_per_joint": cov_joint.tolist(),
        "coverage_95_per_axis": cov_axis.tolist(),
        "coverage_95_per_frame": cov_frame.tolist(),
        "coverage_95_axis_all": float(_masked_mean(axis_in, obs[..., None].repeat(3, -1))),
        "log_sigma_world": [log_sigma[:, 0].mean(0).tolist(), log_sigma[:, -1].mean(0).tolist()],
        "log_sigma_limb_model": [limb_log[:, 0].mean(0).tolist(), limb_log[:, -1].mean(0).tolist()] if len(limb_log) else None,
        "mean_point_sigma_mm": [float(1000 * np.linalg.norm(res.sigma[sel][:, 0], axis=-1).mean()),
                                float(1000 * np.linalg.norm(res.sigma[sel][:, -1], axis=-1).mean())],
    }
    return out


def evaluate_windows(predictor: Any, windows: Windows, *, baselines: bool = True) -> tuple[WindowResults, dict[str, Any]]:
    """Forecast ``windows`` and summarise per data set and over all."""
    base: dict[str, Predictor] = {}
    if baselines:
        base = {"zero velocity": ZeroVelocityPredictor(), "constant velocity": ConstantVelocityPredictor()}
    res = forecast_windows(predictor, windows, base)
    groups: dict[str, Any] = {}
    for ds in sorted(set(res.dataset.tolist())):
        groups[ds] = summarise(res, res.dataset == ds)
    if len(groups) > 1:
        groups["all"] = summarise(res)
    return res, groups


# --------------------------------------------------------------------------------------------
# Printing
# --------------------------------------------------------------------------------------------


def _print_group(name: str, s: dict[str, Any], rate_hz: float, out: Any) -> None:
    p = lambda *a: print(*a, file=out)  # noqa: E731
    p(f"\n=== {name}: {s['windows']} windows (50 frames in, 50 out), VAE fallback to zero velocity in "
      f"{100 * s['fallback_fraction']:.1f} % ===")
    me = s["mean_error_mm"]
    zv = me.get("zero velocity")
    p("\nmean per-joint error over the 1.67 s horizon, mm (world frame)")
    for k, v in me.items():
        ratio = f"  {v / zv:5.3f} x zero velocity" if zv else ""
        p(f"  {k:<18} {v:7.1f}{ratio}")
    ff = s["first_frame_error_mm"]
    p("\nfirst forecast frame (33 ms): error to the true pose, mm: " +
      ", ".join(f"{k} {v:.1f}" for k, v in ff.items()))
    g = s["first_frame_gap_mm"]
    p(f"first forecast frame: gap to the last observed pose, mm: VAE {g['vae']:.1f}, "
      f"VAE with faded offset {g['vae_faded']:.1f}")
    pf = s["per_frame_error_mm"]
    keys = list(pf)
    p("\nmean per-joint error per forecast frame, mm")
    p(f"  {'frame':>5} {'ms':>5} " + " ".join(f"{k:>17}" for k in keys))
    for i in range(len(pf[keys[0]])):
        p(f"  {i + 1:>5} {1000 * (i + 1) / rate_hz:5.0f} " + " ".join(f"{pf[k][i]:17.1f}" for k in keys))
    p("\nmean log sigma per joint (Table 4.1), frames 1 and 50, natural log")
    lw = s["log_sigma_world"]
    ll = s["log_sigma_limb_model"]
    p(f"  {'joint':<15} {'world sigma, metres (calibrated)':^43}   {'limb model, normalised units':^43}")
    p(f"  {'':<15} {'x1':>6} {'y1':>6} {'z1':>6}  {'x50':>6} {'y50':>6} {'z50':>6}      "
      f"{'x1':>6} {'y1':>6} {'z1':>6}  {'x50':>6} {'y50':>6} {'z50':>6}")
    for j, jn in enumerate(JOINT_NAMES):
        w = " ".join(f"{v:6.2f}" for v in lw[0][j]) + "  " + " ".join(f"{v:6.2f}" for v in lw[1][j])
        if ll is not None and j > 0:
            m = " ".join(f"{v:6.2f}" for v in ll[0][j - 1]) + "  " + " ".join(f"{v:6.2f}" for v in ll[1][j - 1])
        else:
            m = "     (no sigma: the torso model is discrete)" if j == 0 else "-"
        p(f"  {jn:<15} {w}      {m}")
    ps = s["mean_point_sigma_mm"]
    p(f"  mean point sigma (norm of the per-axis sigma): frame 1 {ps[0]:.1f} mm, frame 50 {ps[1]:.1f} mm")
    p(f"\ncalibration: true future positions inside the predicted 95 % region: {100 * s['coverage_95']:.1f} % "
      f"(per-axis +-1.96 sigma intervals: {100 * s['coverage_95_axis_all']:.1f} %)")
    p(f"  {'joint':<15} {'3-D region':>10} {'x':>6} {'y':>6} {'z':>6}")
    for j, jn in enumerate(JOINT_NAMES):
        ax = s["coverage_95_per_axis"][j]
        p(f"  {jn:<15} {100 * s['coverage_95_per_joint'][j]:9.1f}% " + " ".join(f"{100 * a:5.1f}%" for a in ax))
    cf = s["coverage_95_per_frame"]
    p("  per forecast frame: " + ", ".join(f"{k + 1}: {100 * cf[k]:.1f} %" for k in (0, 5, 14, 29, 49) if k < len(cf)))


def _bars(s: dict[str, Any]) -> list[str]:
    me = s["mean_error_mm"]
    lines = []
    if "zero velocity" in me:
        r = me["vae_faded"] / me["zero velocity"]
        lines.append(f"mean error over the horizon {me['vae_faded']:.1f} mm = {r:.3f} x zero velocity "
                     f"({me['zero velocity']:.1f} mm): {'met' if r <= 0.85 else 'NOT met'} (bar <= 0.85)")
    g = s["first_frame_gap_mm"]["vae_faded"]
    lines.append(f"first frame with the faded offset: gap to the last observed pose {g:.1f} mm "
                 f"({'met' if g < 5 else 'NOT met'}, bar < 5 mm); error to the true next pose "
                 f"{s['first_frame_error_mm']['vae_faded']:.1f} mm (zero velocity "
                 f"{s['first_frame_error_mm'].get('zero velocity', float('nan')):.1f} mm)")
    c = 100 * s["coverage_95"]
    cj = 100 * np.asarray(s["coverage_95_per_joint"])
    lines.append(f"95 % region coverage {c:.1f} % (per joint {cj.min():.1f}-{cj.max():.1f} %): "
                 f"{'met' if 85 <= c <= 99 and cj.min() >= 85 and cj.max() <= 99 else 'NOT met'} (bar 85-99 %)")
    return lines


def main(argv: list[str] | None = None) -> int:
    """``hri-gym predictor evaluate``: print the VAE's error, sigma and calibration tables."""
    parser = argparse.ArgumentParser(
        prog="hri-gym predictor evaluate",
        description="Evaluate the VAE predictor on held-out recordings next to zero and constant velocity.",
    )
    parser.add_argument("--weights", default=None, help="folder with limbs.pt, torso.pt, vae_record.json (default: the shipped weights)")
    parser.add_argument("--data", default=None, help="data root (default: $HRI_GYM_DATA or the user cache)")
    parser.add_argument("--split", choices=["test", "val", "train"], default="test", help="which split of the record to evaluate on")
    parser.add_argument("--clips", default=None, help="regular expression of clip names to evaluate instead of a split")
    parser.add_argument("--stride", type=int, default=1, help="frames between windows")
    parser.add_argument("--no-baselines", action="store_true", help="skip zero and constant velocity")
    parser.add_argument("--json", default=None, help="also write the figures to this JSON file")
    parser.add_argument("--quiet-tables", action="store_true", help="print only the summary and the bars")
    args = parser.parse_args(argv)
    if args.stride < 1:
        parser.error("--stride must be >= 1")

    from hri_gym.humans.prediction.vae_predictor import VAEPredictor

    try:
        predictor = VAEPredictor.from_dir(args.weights) if args.weights else VAEPredictor.pretrained()
    except (FileNotFoundError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    split_rec = predictor.record.get("split", {})
    test = tuple(split_rec.get("test_patterns", DEFAULT_TEST))
    val = tuple(split_rec.get("val_patterns", DEFAULT_VAL))
    try:
        if args.clips:
            pat = re.compile(args.clips)
            parts = load_split(args.data, test=(args.clips,), val=())
            recs = [r for r in parts["test"] if pat.search(r.name)]
            label = f"clips matching {args.clips!r}"
        else:
            recs = load_split(args.data, test=test, val=val)[args.split]
            label = f"the {args.split} split of the weights' record"
    except FileNotFoundError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    windows = make_windows(recs, predictor.history_length, predictor.horizon, args.stride)
    if len(windows) == 0:
        print(f"error: no window of {predictor.history_length + predictor.horizon} frames in {label}", file=sys.stderr)
        return 2
    print(f"VAE predictor evaluation on {label}: {len(recs)} recordings, {len(windows)} windows, stride {args.stride}")
    _, groups = evaluate_windows(predictor, windows, baselines=not args.no_baselines)
    out = sys.stdout
    for name, s in groups.items():
        if args.quiet_tables:
            print(f"\n=== {name}: {s['windows']} windows ===")
        else:
            _print_group(name, s, predictor.rate_hz, out)
        if not args.no_baselines:
            print("\nbars:")
            for line in _bars(s):
                print(f"  {line}")
    if args.json:
        Path(args.json).write_text(json.dumps({"label": label, "stride": args.stride, "groups": groups}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
