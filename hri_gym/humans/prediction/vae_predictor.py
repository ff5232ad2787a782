"""`VAEPredictor`: the thesis's VAE pair as a :class:`~hri_gym.humans.prediction.Predictor`.

One update (thesis 4.2-4.3): check and fill the history, estimate the person's limb lengths and
heading from it, encode (:mod:`~hri_gym.humans.prediction.representation`), run the limb VAE
(torso static) and the torso VAE, decode to the world frame, subtract the faded offset
(eq. 4.9-4.10) and build the world-frame sigma.

The sigma accounts for the limb model's own per-coordinate sigma, the torso (whose VAE has no
sigma: a torso sigma that grows with the person's recent torso motion, fitted on validation
residuals, is added to every joint; see :class:`SigmaCalibration`) and everything else
(the faded offset, the normalisation, sensor noise): a per-joint, per-frame scale calibrated on
held-out validation recordings so that the 3-D 95 % region ``sum(((x - mean) / sigma)^2) <= 7.81``
holds 95 % of the true positions. The scale grows with the joint's recent speed
(:func:`joint_speed`): the model's own sigma under-reacts to a lively person, so a constant scale
fitted on calm people would not hold for lively ones. Where the VAE can't run (limb lengths or heading not
estimable yet, a joint unobserved for too long) the predictor falls back to zero velocity with
its own calibrated sigma and says so in the result (:class:`VAEPrediction`).

Importing this module needs ``torch`` (the ``predict`` extra).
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
import torch

from hri_gym.humans.prediction import representation as rep
from hri_gym.humans.prediction.base import (
    DEFAULT_RATE_HZ,
    Prediction,
    _check_rate,
    prepare_history,
)
from hri_gym.humans.prediction.vae import PoseVAE, VAEConfig, WeightsError, load_weights, run_layers
from hri_gym.humans.skeleton import JOINT_NAMES, N_JOINTS, TORSO

__all__ = [
    "CHI2_3_95",
    "RECORD_NAME",
    "WEIGHTS_PACKAGE_DIR",
    "BatchForecast",
    "SigmaCalibration",
    "VAEPrediction",
    "VAEPredictor",
    "joint_speed",
    "torso_motion",
]

#: 95 % quantile of the chi-squared distribution with 3 degrees of freedom: the squared
#: Mahalanobis radius of a 3-D Gaussian's 95 % region.
CHI2_3_95 = 7.814727903251178
#: Folder of the shipped weights inside the ``hri_gym`` package.
WEIGHTS_PACKAGE_DIR = "data/vae"
RECORD_NAME = "vae_record.json"
_LIMBS_FILE = "limbs.pt"
_TORSO_FILE = "torso.pt"


@dataclass(frozen=True)
class VAEPrediction(Prediction):
    """A :class:`Prediction` that says whether the VAE made it.

    Attributes:
        fallback: True when the forecast is zero velocity because the VAE could not run.
        fallback_reason: why ("" when ``fallback`` is False).
    """

    fallback: bool = False
    fallback_reason: str = ""


#: Frames over which the torso's recent speed is measured (a feature of the torso sigma).
TORSO_SPEED_FRAMES = 5
#: Added to the torso motion features (m/s, m) before their logarithm.
TORSO_FEATURE_FLOOR = 0.02


def torso_motion(positions: np.ndarray) -> np.ndarray:
    """``(B, 3)`` features of filled histories ``(B, L, 9, 3)`` for the torso sigma: 1, the log of
    the torso's recent speed (m/s, over the last :data:`TORSO_SPEED_FRAMES` frames at 30 Hz) and
    the log of its range (m: the largest distance of a history frame's torso from the last one),
    each plus :data:`TORSO_FEATURE_FLOOR`."""
    torso = positions[:, :, TORSO]
    k = TORSO_SPEED_FRAMES
    speed = np.linalg.norm(torso[:, -1] - torso[:, -1 - k], axis=-1) * (DEFAULT_RATE_HZ / k)
    reach = np.linalg.norm(torso - torso[:, -1:], axis=-1).max(axis=1)
    floor = TORSO_FEATURE_FLOOR
    return np.stack([np.ones_like(speed), np.log(speed + floor), np.log(reach + floor)], axis=-1)


#: Frames over which each joint's recent speed is measured (the feature of the limb scale).
JOINT_SPEED_FRAMES = 5
#: Added to the joint speeds (m/s) before their logarithm: below it, speed differences are noise.
JOINT_SPEED_FLOOR = 0.05
#: Joint speed (m/s) at which the speed-dependent scale equals ``SigmaCalibration.scale``.
JOINT_SPEED_REF = 0.3
#: Version of the calibration's dict form; 1 (no ``version`` key): no speed-dependent scale.
CALIBRATION_VERSION = 2


def joint_speed(positions: np.ndarray) -> np.ndarray:
    """``(B, 9)`` feature of filled histories ``(B, L, 9, 3)`` for the limb scale: the log of each
    joint's mean speed over the last :data:`JOINT_SPEED_FRAMES` frames (m/s at 30 Hz), plus
    :data:`JOINT_SPEED_FLOOR`, relative to :data:`JOINT_SPEED_REF` (0 at that speed)."""
    k = JOINT_SPEED_FRAMES
    step = np.linalg.norm(np.diff(positions[:, -1 - k :], axis=1), axis=-1)  # (B, k, 9)
    speed = step.mean(axis=1) * DEFAULT_RATE_HZ
    floor = JOINT_SPEED_FLOOR
    out: np.ndarray = np.log((speed + floor) / (JOINT_SPEED_REF + floor))
    return out


@dataclass(frozen=True)
class SigmaCalibration:
    """The parts of the world-frame sigma measured on validation recordings.

    The torso model (discrete, as in the thesis) has no sigma of its own; the log-variance of its
    error per forecast frame and body-frame axis is modelled as linear in the features of
    :func:`torso_motion` (a person who has been walking is less predictable than one standing),
    fitted by maximum likelihood, and added to every joint's variance.

    Each joint's variance, per forecast frame and body-frame axis, is
    ``s^2 * (limb_var + torso_scale^2 * torso_var)``: ``limb_var`` the limb model's own
    (normalised units times the point's chain of limb lengths, squared; none for the torso
    point), ``torso_var`` the torso error's; then rotated to the world axes. The factor
    ``s = scale * exp(speed_slope * joint_speed)`` grows with the joint's recent speed
    (:func:`joint_speed`, 0 at :data:`JOINT_SPEED_REF`).

    Attributes:
        scale: ``(H, 9)`` factor on the combined sigma of each joint and forecast frame, at the
            reference speed.
        torso_log_var: ``(H, 3, 3)`` weights of the torso error's log-variance: frame, body-frame
            axis (forward, left, up), feature.
        zero_velocity_sigma: ``(H, 9)`` per-axis sigma (m) of the zero-velocity fallback, such
            that its 3-D 95 % region holds 95 % of the validation positions.
        torso_scale: ``(H, 9)`` weight of the torso's variance in each joint's (None: 1).
        speed_slope: ``(H, 9)`` slope of the log of each joint's factor in :func:`joint_speed`
            (None: 0, a constant factor, as calibrations of version 1 have).
    """

    scale: np.ndarray
    torso_log_var: np.ndarray
    zero_velocity_sigma: np.ndarray
    torso_scale: np.ndarray | None = None
    speed_slope: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.torso_scale is None:
            object.__setattr__(self, "torso_scale", np.ones(np.shape(self.scale)))
        if self.speed_slope is None:
            object.__setattr__(self, "speed_slope", np.zeros(np.shape(self.scale)))
        for name in ("scale", "torso_log_var", "zero_velocity_sigma", "torso_scale", "speed_slope"):
            arr = np.array(getattr(self, name), dtype=float)
            if not np.isfinite(arr).all() or (name not in ("torso_log_var", "speed_slope") and (arr < 0).any()):
                raise ValueError(f"SigmaCalibration.{name} must be finite (and >= 0 for sigmas and scales)")
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        h = self.scale.shape[0] if self.scale.ndim else 0
        shapes = {"scale": (h, N_JOINTS), "torso_log_var": (h, 3, 3), "zero_velocity_sigma": (h, N_JOINTS),
                  "torso_scale": (h, N_JOINTS), "speed_slope": (h, N_JOINTS)}
        got = {k: getattr(self, k).shape for k in shapes}
        if got != shapes:
            raise ValueError(f"SigmaCalibration shapes must be {shapes} for H = {h} frames; got {got}")

    @classmethod
    def uncalibrated(cls, horizon: int) -> SigmaCalibration:
        """Scale 1, no torso sigma (a negligible one), no fallback sigma: the limb model's sigma only."""
        log_var = np.zeros((horizon, 3, 3))
        log_var[..., 0] = -40.0
        return cls(np.ones((horizon, N_JOINTS)), log_var, np.zeros((horizon, N_JOINTS)))

    def torso_variance(self, motion: np.ndarray) -> np.ndarray:
        """``(B, H, 3)`` torso error variance (m^2) for :func:`torso_motion` features ``(B, 3)``."""
        return np.exp(np.tensordot(motion, self.torso_log_var, axes=([1], [2])))

    def joint_scale(self, speed: np.ndarray) -> np.ndarray:
        """``(B, H, 9)`` factor on each joint's sigma for :func:`joint_speed` features ``(B, 9)``."""
        assert self.speed_slope is not None
        if not self.speed_slope.any():  # version 1: skip the exponential
            return np.broadcast_to(self.scale, (speed.shape[0], *self.scale.shape))
        out: np.ndarray = self.scale * np.exp(self.speed_slope * speed[:, None, :])
        return out

    def to_dict(self) -> dict[str, Any]:
        assert self.torso_scale is not None and self.speed_slope is not None
        return {
            "version": CALIBRATION_VERSION,
            "scale": np.round(self.scale, 5).tolist(),
            "speed_slope": np.round(self.speed_slope, 5).tolist(),
            "torso_scale": np.round(self.torso_scale, 5).tolist(),
            "torso_log_var": np.round(self.torso_log_var, 5).tolist(),
            "zero_velocity_sigma": np.round(self.zero_velocity_sigma, 6).tolist(),
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> SigmaCalibration:
        """Read :meth:`to_dict`'s form, of this version or an older one (missing parts default)."""
        version = data.get("version", 1)
        if not isinstance(version, int) or not 1 <= version <= CALIBRATION_VERSION:
            raise WeightsError(
                f"bad sigma calibration in the record: version {version!r} (this hri_gym reads 1 to "
                f"{CALIBRATION_VERSION})"
            )
        try:
            return cls(
                np.asarray(data["scale"], dtype=float),
                np.asarray(data["torso_log_var"], dtype=float),
                np.asarray(data["zero_velocity_sigma"], dtype=float),
                np.asarray(data["torso_scale"], dtype=float) if "torso_scale" in data else None,
                np.asarray(data["speed_slope"], dtype=float) if "speed_slope" in data else None,
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise WeightsError(f"bad sigma calibration in the record: {exc}") from exc


class BatchForecast(NamedTuple):
    """Forecasts of a batch of windows (:meth:`VAEPredictor.forecast_batch`), world frame, metres."""

    #: ``(B, H, 9, 3)`` with the faded offset (what :meth:`VAEPredictor.predict` returns).
    mean: np.ndarray
    #: ``(B, H, 9, 3)`` the VAEs' forecast without the faded offset.
    raw_mean: np.ndarray
    #: ``(B, H, 9, 3)`` calibrated per-axis sigma.
    sigma: np.ndarray
    #: ``(B, H, 9, 3)`` the uncalibrated sigma (model sigma + torso sigma, world axes).
    raw_sigma: np.ndarray
    #: ``(B, H, 8, 3)`` the limb model's sigma in its own normalised units (thesis Table 4.1).
    limb_sigma: np.ndarray
    #: ``(B,)`` True where the VAE ran (False: zero-velocity fallback).
    ok: np.ndarray
    #: ``(B, 9, 3)`` the last observed pose (each joint at its last observation).
    last: np.ndarray


def _package_dir() -> Any:
    return resources.files("hri_gym").joinpath(WEIGHTS_PACKAGE_DIR)


def _read(source: Any) -> bytes:
    with source.open("rb") as fh:
        data: bytes = fh.read()
        return data


class VAEPredictor:
    """Forecasts the next 50 frames of a person with the thesis's VAE pair (see the module doc).

    Args:
        limbs: the limb model (torso static), continuous.
        torso: the torso model.
        calibration: the sigma calibration (None: the models' own sigma, unscaled, and no
            torso sigma: for training and tests only).
        fade_alpha: ``alpha`` of thesis eq. 4.9 (0 turns the faded offset off).
        fade_rate: ``f_r`` of eq. 4.9, the per-frame decay of the offset.
        rate_hz: stream and forecast rate, Hz.
        max_stale_frames: fall back to zero velocity when a joint hasn't been observed in the
            last this many frames.
        min_limb_frames: frames of the window that must observe both ends of every limb for
            its length to count as estimated.
        num_threads: torch intra-op threads to use (process-wide; 1 is fastest for this size);
            None leaves torch's setting alone.
        record: the weights' record (:attr:`record`), kept for reference.

    Raises:
        ValueError: when the two models' frame counts disagree, or the limb model is discrete.
    """

    def __init__(
        self,
        limbs: PoseVAE,
        torso: PoseVAE,
        calibration: SigmaCalibration | None = None,
        *,
        fade_alpha: float = 0.95,
        fade_rate: float = 0.95,
        rate_hz: float = DEFAULT_RATE_HZ,
        max_stale_frames: int = 15,
        min_limb_frames: int = 3,
        num_threads: int | None = 1,
        record: dict[str, Any] | None = None,
    ) -> None:
        lc, tc = limbs.config, torso.config
        if lc.points != rep.N_LIMB_POINTS or tc.points != 1:
            raise ValueError(
                f"the limb model must take {rep.N_LIMB_POINTS} points and the torso model 1; got "
                f"{lc.points} and {tc.points}"
            )
        if (lc.frames_in, lc.frames_out) != (tc.frames_in, tc.frames_out):
            raise ValueError(
                f"the limb and torso models must use the same frames; got {lc.frames_in}/{lc.frames_out} "
                f"and {tc.frames_in}/{tc.frames_out}"
            )
        if not lc.continuous:
            raise ValueError("the limb model must be continuous (it provides the sigma)")
        self.limbs = limbs.eval()
        self.torso = torso.eval()
        # The networks' mean paths as plain matrix products (weights copied now).
        self._limb_layers = limbs.inference_layers()
        self._torso_layers = torso.inference_layers()
        self.history_length = lc.frames_in
        self.horizon = lc.frames_out
        self.rate_hz = _check_rate(rate_hz)
        self.calibration = calibration or SigmaCalibration.uncalibrated(self.horizon)
        if self.calibration.scale.shape[0] != self.horizon:
            raise ValueError(
                f"the calibration is for {self.calibration.scale.shape[0]} frames; the models forecast {self.horizon}"
            )
        if not (0.0 <= fade_alpha <= 1.0 and 0.0 <= fade_rate <= 1.0):
            raise ValueError(f"fade_alpha and fade_rate must be in [0, 1]; got {fade_alpha}, {fade_rate}")
        self.fade_alpha = float(fade_alpha)
        self.fade_rate = float(fade_rate)
        self.max_stale_frames = int(max_stale_frames)
        self.min_limb_frames = int(min_limb_frames)
        self.record = dict(record or {})
        if num_threads is not None:
            torch.set_num_threads(int(num_threads))
        #: (H,) weights of the faded offset: alpha * f_r^k.
        self._fade = self.fade_alpha * self.fade_rate ** np.arange(self.horizon)

    # -- loading ------------------------------------------------------------------------------

    @classmethod
    def load(
        cls,
        limbs: str | os.PathLike[str] | IO[bytes] | bytes,
        torso: str | os.PathLike[str] | IO[bytes] | bytes,
        record: dict[str, Any] | str | os.PathLike[str] | None = None,
        **options: Any,
    ) -> VAEPredictor:
        """Load weights written by the training command.

        Args:
            limbs, torso: the two weights files (paths, open binary files or bytes).
            record: the record (a dict or the path of ``vae_record.json``) holding the sigma
                calibration; None: uncalibrated.
            **options: the constructor's keyword options.

        Raises:
            WeightsError: a file that is unreadable or doesn't match the thesis's model shapes.
        """
        lm, _ = load_weights(limbs, expect=VAEConfig.limbs(), name="limb weights")
        tm, _ = load_weights(torso, expect=VAEConfig.torso(), name="torso weights")
        rec: dict[str, Any] = {}
        if isinstance(record, dict):
            rec = record
        elif record is not None:
            try:
                rec = json.loads(Path(record).read_text(encoding="utf-8"))
            except (OSError, ValueError) as exc:
                raise WeightsError(f"cannot read the weights record {record}: {exc}") from exc
        calibration = SigmaCalibration.from_dict(rec["calibration"]) if "calibration" in rec else None
        return cls(lm, tm, calibration, record=rec, **options)

    @classmethod
    def from_dir(cls, folder: str | os.PathLike[str], **options: Any) -> VAEPredictor:
        """Load ``limbs.pt``, ``torso.pt`` and ``vae_record.json`` from a folder (the training output)."""
        d = Path(folder)
        for f in (_LIMBS_FILE, _TORSO_FILE, RECORD_NAME):
            if not (d / f).is_file():
                raise FileNotFoundError(f"{d / f} not found: a VAE weights folder holds {_LIMBS_FILE}, {_TORSO_FILE} and {RECORD_NAME}")
        return cls.load(d / _LIMBS_FILE, d / _TORSO_FILE, d / RECORD_NAME, **options)

    @classmethod
    def pretrained(cls, **options: Any) -> VAEPredictor:
        """The weights shipped in the package (``hri_gym/data/vae``; see its ``vae_record.json``).

        Raises:
            FileNotFoundError: when the package holds no weights.
            WeightsError: when they don't match the model's shapes.
        """
        folder = _package_dir()
        files = {f: folder.joinpath(f) for f in (_LIMBS_FILE, _TORSO_FILE, RECORD_NAME)}
        missing = [f for f, p in files.items() if not p.is_file()]
        if missing:
            raise FileNotFoundError(
                f"the package has no shipped VAE weights ({', '.join(missing)} missing in "
                f"hri_gym/{WEIGHTS_PACKAGE_DIR}); train them with `hri-gym predictor train`"
            )
        record = json.loads(_read(files[RECORD_NAME]).decode("utf-8"))
        return cls.load(_read(files[_LIMBS_FILE]), _read(files[_TORSO_FILE]), record, **options)

    # -- forecasting --------------------------------------------------------------------------

    def _run_models(self, limbs_in: np.ndarray, torso_in: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Model inputs ``(B, L, 8, 3)``, ``(B, L, 3)`` -> limb change, limb sigma, torso change."""
        b, h = limbs_in.shape[0], self.horizon
        lc, tc = self.limbs.config, self.torso.config
        n = lc.out_dim
        with torch.inference_mode():
            x = torch.from_numpy(np.ascontiguousarray(limbs_in.reshape(b, -1), dtype=np.float32))
            out = run_layers(self._limb_layers, x if lc.scale == 1.0 else x / lc.scale).numpy()
            xt = torch.from_numpy(np.ascontiguousarray(torso_in.reshape(b, -1), dtype=np.float32))
            dt = run_layers(self._torso_layers, xt / tc.scale).numpy()
        mean = out[:, :n].astype(float) * lc.scale
        sigma = np.exp(np.clip(out[:, n:].astype(float), lc.log_sigma_min, lc.log_sigma_max)) * lc.scale
        return (
            mean.reshape(b, h, rep.N_LIMB_POINTS, 3),
            sigma.reshape(b, h, rep.N_LIMB_POINTS, 3),
            (dt.astype(float) * tc.scale).reshape(b, h, 3),
        )

    def forecast_batch(
        self, positions: npt.ArrayLike, valid: npt.ArrayLike | None = None, *, max_batch: int = 1024
    ) -> BatchForecast:
        """Forecast a batch of *filled* windows (as :func:`prepare_history` leaves them).

        Args:
            positions: ``(B, L, 9, 3)`` world-frame histories with gaps filled (no NaN).
            valid: ``(B, L, 9)`` bool observed mask (None: all observed).
            max_batch: windows per model call.

        Returns:
            A :class:`BatchForecast`; windows with ``ok`` False hold the zero-velocity fallback.
        """
        pos = np.asarray(positions, dtype=float)
        if pos.ndim != 4 or pos.shape[1:] != (self.history_length, N_JOINTS, 3):
            raise ValueError(f"positions must have shape (B, {self.history_length}, {N_JOINTS}, 3); got {pos.shape}")
        val = np.ones(pos.shape[:3], dtype=bool) if valid is None else np.asarray(valid, dtype=bool)
        if val.shape != pos.shape[:3]:
            raise ValueError(f"valid must have shape {pos.shape[:3]}; got {val.shape}")
        b, h = pos.shape[0], self.horizon
        last = pos[:, -1]
        frame, ok, _ = rep.body_frame(pos, val, min_limb_frames=self.min_limb_frames)
        ok = ok & (self._staleness(val) <= self.max_stale_frames) & np.isfinite(pos).all(axis=(1, 2, 3))
        if ok.all() and b <= max_batch:
            m, rm, s, rs, ls = self._vae(pos, frame)
            return BatchForecast(m, rm, s, rs, ls, ok, last)
        zv_mean = np.broadcast_to(last[:, None], (b, h, N_JOINTS, 3))
        mean = np.array(zv_mean)
        raw_mean = np.array(zv_mean)
        sigma = self._zero_velocity_sigma(val)
        raw_sigma = sigma.copy()
        limb_sigma = np.zeros((b, h, rep.N_LIMB_POINTS, 3))
        idx = np.flatnonzero(ok)
        for start in range(0, len(idx), max_batch):
            sel = idx[start : start + max_batch]
            f = rep.BodyFrame(frame.origin[sel], frame.yaw[sel], frame.lengths[sel])
            m, rm, s, rs, ls = self._vae(pos[sel], f)
            mean[sel], raw_mean[sel], sigma[sel], raw_sigma[sel], limb_sigma[sel] = m, rm, s, rs, ls
        return BatchForecast(mean, raw_mean, sigma, raw_sigma, limb_sigma, ok, last)

    def _vae(
        self, pos: np.ndarray, frame: rep.BodyFrame
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        limbs_in, torso_in = rep.encode(pos, frame)
        dl, sl, dt = self._run_models(limbs_in, torso_in)
        limbs_out = limbs_in[:, -1:] + dl  # (b, H, 8, 3)
        torso_out = torso_in[:, -1:] + dt  # (b, H, 3)
        raw_mean = rep.decode(limbs_out, torso_out, frame)
        last = pos[:, -1]
        gap = raw_mean[:, 0] - last  # (b, 9, 3)
        mean = raw_mean - self._fade[None, :, None, None] * gap[:, None]
        # Sigma in the body frame: the limb model's (in metres through each point's chain of
        # limb lengths) and the torso's, in quadrature; then rotated to world axes and calibrated.
        unit = rep.chain_length(frame.lengths)  # (b, 8)
        var = np.empty((pos.shape[0], self.horizon, N_JOINTS, 3))
        torso_var = self.calibration.torso_variance(torso_motion(pos))  # (b, H, 3)
        var[:, :, TORSO] = 0.0
        var[:, :, 1:] = (unit[:, None, :, None] * sl) ** 2
        assert self.calibration.torso_scale is not None
        var += (self.calibration.torso_scale[None, :, :, None] ** 2) * torso_var[:, :, None]
        c = np.cos(frame.yaw)[:, None, None]
        s = np.sin(frame.yaw)[:, None, None]
        vx, vy = var[..., 0], var[..., 1]
        world_var = np.stack([c * c * vx + s * s * vy, s * s * vx + c * c * vy, var[..., 2]], axis=-1)
        raw_sigma = np.sqrt(world_var)
        sigma = raw_sigma * self.calibration.joint_scale(joint_speed(pos))[..., None]
        return mean, raw_mean, sigma, raw_sigma, sl

    def _staleness(self, valid: np.ndarray) -> np.ndarray:
        """``(B,)`` frames since the least recently observed joint's last observation."""
        n = valid.shape[-2]
        seen_back = np.argmax(valid[:, ::-1], axis=1)  # (B, 9) frames back to the last observation
        seen_back = np.where(valid.any(axis=1), seen_back, n)
        out: np.ndarray = seen_back.max(axis=-1)
        return out

    def _zero_velocity_sigma(self, valid: np.ndarray) -> np.ndarray:
        """``(B, H, 9, 3)`` the fallback's sigma, shifted by each joint's staleness."""
        zv = self.calibration.zero_velocity_sigma  # (H, 9)
        h = self.horizon
        back = np.argmax(valid[:, ::-1], axis=1)  # (B, 9)
        k = np.minimum(np.arange(h)[None, :, None] + back[:, None, :], h - 1)  # (B, H, 9)
        s = np.take_along_axis(np.broadcast_to(zv[None], k.shape), k, axis=1)
        # Beyond the horizon the sigma keeps growing at its last rate.
        over = np.arange(h)[None, :, None] + back[:, None, :] - (h - 1)
        if (over > 0).any():
            rate = max(float(np.max(zv[-1] - zv[-2])) if h > 1 else 0.0, 0.0)
            s = s + np.maximum(over, 0) * rate
        return np.repeat(s[..., None], 3, axis=-1)

    def predict(
        self,
        history: npt.ArrayLike,
        mask: npt.ArrayLike | None = None,
        *,
        made_at: float = 0.0,
    ) -> VAEPrediction:
        """Forecast the next :attr:`horizon` frames (see :meth:`hri_gym.humans.prediction.Predictor.predict`).

        Missing joints (mask False) are filled with their last observation. When the VAE can't
        run (limb lengths or heading can't be estimated from the window, or a joint unobserved in
        the last ``max_stale_frames`` frames), the result is zero velocity with ``fallback`` True
        and the reason in ``fallback_reason``.

        Raises:
            ValueError: on a wrong shape, a NaN or infinite entry marked valid, a joint never
                observed in the window, or a non-finite ``made_at``.
        """
        t = float(made_at)
        if not math.isfinite(t):
            raise ValueError(f"made_at must be a finite capture time (s); got {made_at!r}")
        prepared = prepare_history(history, mask, self.history_length)
        pos, val = prepared.positions[None], prepared.mask[None]
        fc = self.forecast_batch(pos, val)
        reason = ""
        if not fc.ok[0]:
            reason = self.fallback_reason(pos[0], val[0])
        return VAEPrediction(
            fc.mean[0], fc.sigma[0], self.rate_hz, t, fallback=not bool(fc.ok[0]), fallback_reason=reason
        )

    def fallback_reason(self, positions: np.ndarray, valid: np.ndarray) -> str:
        """Why the VAE can't run on one filled window ``(L, 9, 3)`` ("" when it can)."""
        _, ok, reason = rep.body_frame(positions, valid, min_limb_frames=self.min_limb_frames)
        if not ok:
            return reason
        stale = int(self._staleness(valid[None])[0])
        if stale > self.max_stale_frames:
            back = np.argmax(valid[::-1], axis=0)
            j = int(np.argmax(back))
            return (
                f"joint {JOINT_NAMES[j]!r} not observed in the last {stale} frames (more than "
                f"max_stale_frames={self.max_stale_frames})"
            )
        return ""

    def __repr__(self) -> str:
        return (
            f"VAEPredictor(history_length={self.history_length}, horizon={self.horizon}, "
            f"rate_hz={self.rate_hz}, fade_alpha={self.fade_alpha}, fade_rate={self.fade_rate})"
        )
