"""`MotionMLPPredictor`: a small MLP over DCT coefficients of the motion (siMLPe-like), in plain numpy.

One update: check and fill the history (:func:`prepare_history`), estimate the heading from the
shoulders, describe the window in its body frame, run the network (:mod:`mlp_net`), decode its
displacement (plus the damped constant velocity prior, for weights trained with one), rotate
back to the world frame, subtract the
faded offset (thesis eq. 4.9-4.10, so frame 1 starts at the last observed pose) and scale the
network's own per-axis sigma by a per-joint, per-frame factor calibrated on validation
recordings (:class:`MLPCalibration`), so that the 3-D 95 % region holds 95 % of true positions.

Where the network can't run (the heading can't be estimated, a joint unobserved for more than
``max_stale_frames``) it falls back to zero velocity with its own calibrated sigma and says so
(:attr:`MotionPrediction.fallback`). Needs numpy only; the weights are ``hri_gym/data/motion_mlp``.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import IO, Any, NamedTuple

import numpy as np
import numpy.typing as npt

from hri_gym.humans.prediction import kernels
from hri_gym.humans.prediction import representation as rep
from hri_gym.humans.prediction.base import DEFAULT_RATE_HZ, Prediction, _check_rate, prepare_history
from hri_gym.humans.prediction.mlp_net import (
    LOG_SIGMA_RANGE,
    UNIT_M,
    MLPWeights,
    body_inputs,
    history_projection,
)
from hri_gym.humans.skeleton import JOINT_NAMES, L_SHOULDER, N_JOINTS, R_SHOULDER, TORSO

__all__ = ["MLP_PACKAGE_DIR", "MLPCalibration", "MLPForecast", "MotionMLPPredictor", "MotionPrediction"]

#: Folder of the shipped weights inside the ``hri_gym`` package.
MLP_PACKAGE_DIR = "data/motion_mlp"
WEIGHTS_NAME = "motion_mlp.npz"
RECORD_NAME = "motion_mlp_record.json"


@dataclass(frozen=True)
class MotionPrediction(Prediction):
    """A :class:`Prediction` that says whether the network made it (False: zero velocity)."""

    fallback: bool = False
    fallback_reason: str = ""


@dataclass(frozen=True)
class MLPCalibration:
    """Sigma factors measured on validation recordings.

    Attributes:
        scale: ``(H, 9)`` factor on the network's per-axis sigma of each frame and joint.
        zero_velocity_sigma: ``(H, 9)`` per-axis sigma (m) of the zero-velocity fallback.
    """

    scale: np.ndarray
    zero_velocity_sigma: np.ndarray

    def __post_init__(self) -> None:
        for name in ("scale", "zero_velocity_sigma"):
            a = np.array(getattr(self, name), dtype=float)
            if a.ndim != 2 or a.shape[1] != N_JOINTS or not np.isfinite(a).all() or (a < 0).any():
                raise ValueError(f"MLPCalibration.{name} must be a finite (H, {N_JOINTS}) array >= 0; got shape {a.shape}")
            a.setflags(write=False)
            object.__setattr__(self, name, a)
        if self.scale.shape != self.zero_velocity_sigma.shape:
            raise ValueError("MLPCalibration.scale and zero_velocity_sigma must have the same shape")

    @classmethod
    def uncalibrated(cls, horizon: int) -> MLPCalibration:
        """Scale 1 (the network's own sigma), no fallback sigma: for training and tests only."""
        return cls(np.ones((horizon, N_JOINTS)), np.zeros((horizon, N_JOINTS)))


class MLPForecast(NamedTuple):
    """Forecasts of a batch of windows (:meth:`MotionMLPPredictor.forecast_batch`), world frame."""

    mean: np.ndarray  #: ``(B, H, 9, 3)`` with the faded offset (what ``predict`` returns)
    raw_mean: np.ndarray  #: ``(B, H, 9, 3)`` without it
    sigma: np.ndarray  #: ``(B, H, 9, 3)`` calibrated per-axis sigma
    raw_sigma: np.ndarray  #: ``(B, H, 9, 3)`` the network's own sigma, world axes
    ok: np.ndarray  #: ``(B,)`` True where the network ran (False: zero-velocity fallback)
    last: np.ndarray  #: ``(B, 9, 3)`` the last observed pose


class MotionMLPPredictor:
    """Forecasts the next 50 frames of a person (see the module doc).

    Args:
        weights: the network.
        calibration: sigma factors (None: the network's own sigma; for training and tests).
        fade_alpha, fade_rate: the faded offset ``alpha * f_r^k`` (thesis eq. 4.9).
        rate_hz: stream and forecast rate, Hz.
        max_stale_frames: fall back when a joint hasn't been observed in this many frames.
        record: the weights' record, kept for reference.
    """

    def __init__(
        self,
        weights: MLPWeights,
        calibration: MLPCalibration | None = None,
        *,
        fade_alpha: float = 0.95,
        fade_rate: float = 0.95,
        rate_hz: float = DEFAULT_RATE_HZ,
        max_stale_frames: int = 15,
        record: dict[str, Any] | None = None,
    ) -> None:
        self.weights = weights
        self.history_length = weights.history_length
        self.horizon = weights.horizon
        self.rate_hz = _check_rate(rate_hz)
        self.calibration = calibration or MLPCalibration.uncalibrated(self.horizon)
        if self.calibration.scale.shape[0] != self.horizon:
            raise ValueError(f"the calibration is for {self.calibration.scale.shape[0]} frames; the network forecasts {self.horizon}")
        if not (0.0 <= fade_alpha <= 1.0 and 0.0 <= fade_rate <= 1.0):
            raise ValueError(f"fade_alpha and fade_rate must be in [0, 1]; got {fade_alpha}, {fade_rate}")
        self.fade_alpha, self.fade_rate = float(fade_alpha), float(fade_rate)
        self.max_stale_frames = int(max_stale_frames)
        self.record = dict(record or {})
        self._fade = self.fade_alpha * self.fade_rate ** np.arange(self.horizon)
        self._gain, self._mean_basis, self._sigma_basis = weights.decode_basis()

    # -- loading ------------------------------------------------------------------------------

    @classmethod
    def load(cls, weights: str | os.PathLike[str] | IO[bytes] | bytes, record: dict[str, Any] | None = None,
             **options: Any) -> MotionMLPPredictor:
        """Load a weights file written by the training command (its calibration inside it)."""
        w, extra = MLPWeights.load(weights)
        cal = None
        if "scale" in extra and "zero_velocity_sigma" in extra:
            cal = MLPCalibration(extra["scale"].astype(float), extra["zero_velocity_sigma"].astype(float))
        return cls(w, cal, record=record, **options)

    @classmethod
    def from_dir(cls, folder: str | os.PathLike[str], **options: Any) -> MotionMLPPredictor:
        """Load ``motion_mlp.npz`` (and ``motion_mlp_record.json`` when present) from a folder."""
        d = Path(folder)
        if not (d / WEIGHTS_NAME).is_file():
            raise FileNotFoundError(f"{d / WEIGHTS_NAME} not found: a motion-MLP folder holds {WEIGHTS_NAME}")
        rec = json.loads((d / RECORD_NAME).read_text(encoding="utf-8")) if (d / RECORD_NAME).is_file() else None
        return cls.load(d / WEIGHTS_NAME, rec, **options)

    @classmethod
    def pretrained(cls, **options: Any) -> MotionMLPPredictor:
        """The weights shipped in the package (``hri_gym/data/motion_mlp``; see its record)."""
        folder = resources.files("hri_gym").joinpath(MLP_PACKAGE_DIR)
        wf, rf = folder.joinpath(WEIGHTS_NAME), folder.joinpath(RECORD_NAME)
        if not wf.is_file():
            raise FileNotFoundError(f"the package has no shipped motion-MLP weights (hri_gym/{MLP_PACKAGE_DIR}/"
                                    f"{WEIGHTS_NAME}); train them with `python -m hri_gym.humans.prediction.mlp_train`")
        record = json.loads(rf.read_text(encoding="utf-8")) if rf.is_file() else None
        return cls.load(wf.read_bytes(), record, **options)

    # -- forecasting --------------------------------------------------------------------------

    def _staleness(self, valid: np.ndarray) -> np.ndarray:
        """``(B, 9)`` frames since each joint's last observation (the window length if never)."""
        back = np.argmax(valid[:, ::-1], axis=1)
        return np.where(valid.any(axis=1), back, valid.shape[1])

    def forecast_batch(
        self, positions: npt.ArrayLike, valid: npt.ArrayLike | None = None, *, compiled: bool = True
    ) -> MLPForecast:
        """Forecast *filled* windows ``(B, L, 9, 3)`` (as :func:`prepare_history` leaves them)
        with their observed masks ``(B, L, 9)`` (None: all observed). ``compiled`` False: the
        elementwise work in numpy, as :mod:`~hri_gym.humans.prediction.kernels` must match it."""
        pos = np.asarray(positions, dtype=float)
        if pos.ndim != 4 or pos.shape[1:] != (self.history_length, N_JOINTS, 3):
            raise ValueError(f"positions must have shape (B, {self.history_length}, {N_JOINTS}, 3); got {pos.shape}")
        val = np.ones(pos.shape[:3], bool) if valid is None else np.asarray(valid, dtype=bool)
        if val.shape != pos.shape[:3]:
            raise ValueError(f"valid must have shape {pos.shape[:3]}; got {val.shape}")
        h = self.horizon
        last = pos[:, -1]
        if compiled:
            yaw, ok, stale = np.empty(len(pos)), np.ones(len(pos), bool), np.empty((len(pos), N_JOINTS), np.int64)
            kernels.heading(pos, val, L_SHOULDER, R_SHOULDER, rep.HEADING_FRAMES, rep.MIN_SHOULDER_WIDTH, yaw, ok)
            kernels.window_checks(pos, val, self.max_stale_frames, stale, ok)
        else:
            yaw, ok = rep.estimate_heading(pos, val)
            stale = self._staleness(val)
            ok = ok & (stale.max(axis=1) <= self.max_stale_frames) & np.isfinite(pos).all(axis=(1, 2, 3))
        network = self._network if compiled else self._network_reference
        if ok.all():  # the usual case: no fallback arrays to build
            mean, raw_mean, sigma, raw_sigma = network(pos, yaw, last)
            return MLPForecast(mean, raw_mean, sigma, raw_sigma, ok, last)
        mean = np.repeat(last[:, None], h, axis=1)
        raw_mean = mean.copy()
        sigma = self._zero_velocity_sigma(stale)
        raw_sigma = sigma.copy()
        idx = np.flatnonzero(ok)
        if len(idx):
            mean[idx], raw_mean[idx], sigma[idx], raw_sigma[idx] = network(pos[idx], yaw[idx], last[idx])
        return MLPForecast(mean, raw_mean, sigma, raw_sigma, ok, last)

    def _network(self, pos: np.ndarray, yaw: np.ndarray, last: np.ndarray) -> np.ndarray:
        """``(mean, raw_mean, sigma, raw_sigma)``, each ``(b, H, 9, 3)`` in the world frame, of
        windows the network runs on, their last poses ``last`` ``(b, 9, 3)``: the network in
        numpy, the elementwise work around it compiled (:meth:`_network_reference` in numpy)."""
        b = pos.shape[0]
        disp, body_last, velocity = np.empty(pos.shape), np.empty((b, N_JOINTS, 3)), np.empty((b, N_JOINTS, 3))
        kernels.body_window(pos, TORSO, np.cos(-yaw), np.sin(-yaw), disp, body_last, velocity)
        proj = np.einsum("tl,bljc->btjc", history_projection(pos.shape[1], self.weights.history_dct), disp)
        coef, log_coef = self.weights.run(np.concatenate([proj, body_last[:, None]], axis=1))
        shape = (b, self.horizon, N_JOINTS, 3)
        corr = (self._mean_basis @ coef.astype(float)).reshape(shape)
        spread = np.exp(np.clip(self._sigma_basis @ log_coef.astype(float), *LOG_SIGMA_RANGE)).reshape(shape)
        out = np.empty((4, *shape))
        kernels.decode(body_last, self._gain, velocity, corr, UNIT_M, spread, np.cos(yaw), np.sin(yaw), pos[:, -1, TORSO],
                       last, self._fade, self.calibration.scale, *out)
        return out

    def _network_reference(self, pos: np.ndarray, yaw: np.ndarray, last: np.ndarray) -> np.ndarray:
        """:meth:`_network` in numpy."""
        inputs, velocity, body_last = body_inputs(pos, yaw, self.weights.history_dct)
        coef, log_coef = self.weights.run(inputs)
        b, h = pos.shape[0], self.horizon
        corr = (self._mean_basis @ coef.astype(float)).reshape(b, h, N_JOINTS, 3)
        body = body_last[:, None] + self._gain[None, :, None, None] * velocity[:, None] + UNIT_M * corr
        log_s = np.clip(self._sigma_basis @ log_coef.astype(float), *LOG_SIGMA_RANGE)
        var = (UNIT_M * np.exp(log_s)).reshape(b, h, N_JOINTS, 3) ** 2
        raw_mean = rep.rotate_z(body, yaw) + pos[:, -1, TORSO][:, None, None, :]
        c, s = np.cos(yaw)[:, None, None], np.sin(yaw)[:, None, None]
        vx, vy = var[..., 0], var[..., 1]
        raw_sigma = np.sqrt(np.stack([c * c * vx + s * s * vy, s * s * vx + c * c * vy, var[..., 2]], axis=-1))
        mean = raw_mean - self._fade[None, :, None, None] * (raw_mean[:, :1] - last[:, None])
        return np.stack([mean, raw_mean, raw_sigma * self.calibration.scale[None, :, :, None], raw_sigma])

    def _zero_velocity_sigma(self, stale: np.ndarray) -> np.ndarray:
        """``(B, H, 9, 3)`` the fallback's sigma, each joint's frames shifted by its staleness."""
        zv = self.calibration.zero_velocity_sigma
        h = self.horizon
        k = np.arange(h)[None, :, None] + stale[:, None, :]
        s = np.take_along_axis(np.broadcast_to(zv[None], k.shape), np.minimum(k, h - 1), axis=1)
        rate = max(float(np.max(zv[-1] - zv[-2])), 0.0) if h > 1 else 0.0
        s = s + np.maximum(k - (h - 1), 0) * rate  # beyond the horizon: growing at its last rate
        return np.repeat(s[..., None], 3, axis=-1)

    def predict(self, history: npt.ArrayLike, mask: npt.ArrayLike | None = None, *,
                made_at: float = 0.0) -> MotionPrediction:
        """Forecast the next :attr:`horizon` frames (see :meth:`hri_gym.humans.prediction.Predictor.predict`).

        Missing joints (mask False) are filled with their last observation. When the network
        can't run, the result is zero velocity with ``fallback`` True and the reason given.
        """
        t = float(made_at)
        if not math.isfinite(t):
            raise ValueError(f"made_at must be a finite capture time (s); got {made_at!r}")
        prepared = prepare_history(history, mask, self.history_length)
        fc = self.forecast_batch(prepared.positions[None], prepared.mask[None])
        ok = bool(fc.ok[0])
        reason = "" if ok else self.fallback_reason(prepared.positions, prepared.mask)
        return MotionPrediction(fc.mean[0], fc.sigma[0], self.rate_hz, t, fallback=not ok, fallback_reason=reason)

    def fallback_reason(self, positions: np.ndarray, valid: np.ndarray) -> str:
        """Why the network can't run on one filled window ``(L, 9, 3)`` ("" when it can)."""
        _, ok = rep.estimate_heading(positions, valid)
        if not ok:
            return "heading can't be estimated (no recent frame with both shoulders at least 5 cm apart)"
        stale = self._staleness(valid[None])[0]
        if stale.max() > self.max_stale_frames:
            j = int(np.argmax(stale))
            return (f"joint {JOINT_NAMES[j]!r} not observed in the last {int(stale[j])} frames (more than "
                    f"max_stale_frames={self.max_stale_frames})")
        return ""

    def __repr__(self) -> str:
        return (f"MotionMLPPredictor(history_length={self.history_length}, horizon={self.horizon}, "
                f"tau_frames={self.weights.tau_frames}, fade_alpha={self.fade_alpha})")
