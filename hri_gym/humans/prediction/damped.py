"""Damped constant velocity: the physics prior of the motion MLP, and a baseline of its own.

Each joint keeps moving with its last-frame velocity ``v`` (m/frame), but the velocity decays
with time constant ``tau`` (frames): ``x_k = x + v * tau * (1 - exp(-k / tau))``, so the joint
drifts at most ``v * tau`` from where it was last seen. People reaching for something slow down
and stop; a constant velocity overshoots, zero velocity lags. numpy only.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from hri_gym.humans.prediction.base import (
    DEFAULT_HISTORY_LENGTH,
    DEFAULT_HORIZON,
    DEFAULT_RATE_HZ,
    Prediction,
    _check_count,
    _check_rate,
    prepare_history,
)
from hri_gym.validation import positive

__all__ = ["DEFAULT_TAU_FRAMES", "TAU_GRID", "DampedVelocityPredictor", "damped_gain", "fit_tau"]

#: Decay time constant (frames at 30 Hz) used when none is fitted.
DEFAULT_TAU_FRAMES = 10.0
#: Time constants (frames) :func:`fit_tau` chooses from.
TAU_GRID: tuple[float, ...] = (1.0, 2.0, 3.0, 4.0, 6.0, 8.0, 10.0, 13.0, 16.0, 20.0, 25.0, 35.0, 50.0)


def damped_gain(horizon: int, tau: float) -> np.ndarray:
    """``(horizon,)`` ``tau * (1 - exp(-k / tau))`` for ``k = 1 .. horizon`` (frames of travel
    per unit last-frame velocity); ``tau = 0`` gives zeros (zero velocity)."""
    k = np.arange(1, horizon + 1, dtype=float)
    if tau <= 0:
        return np.zeros(horizon)
    out: np.ndarray = tau * (1.0 - np.exp(-k / tau))
    return out


def fit_tau(history: np.ndarray, future: np.ndarray, observed: np.ndarray) -> float:
    """The :data:`TAU_GRID` entry with the least mean per-joint error on training windows.

    Args:
        history: ``(N, L, 9, 3)`` filled histories (only the last two frames are used).
        future: ``(N, H, 9, 3)`` true future positions (any value where unobserved).
        observed: ``(N, H, 9)`` bool, True where the future position is known.
    """
    last = history[:, -1]
    v = last - history[:, -2]
    w = observed.astype(float)
    best, best_tau = math.inf, DEFAULT_TAU_FRAMES
    for tau in TAU_GRID:
        g = damped_gain(future.shape[1], tau)
        err = np.linalg.norm(last[:, None] + g[None, :, None, None] * v[:, None] - future, axis=-1)
        e = float((np.nan_to_num(err) * w).sum() / max(w.sum(), 1.0))
        if e < best:
            best, best_tau = e, tau
    return float(best_tau)


class DampedVelocityPredictor:
    """Every joint moves on with its last-frame velocity, decaying with time constant ``tau_frames``.

    A joint not observed in the last two frames is held (zero velocity). No uncertainty model:
    ``sigma`` is zero.

    Args:
        tau_frames: decay time constant, frames (> 0).
        horizon: frames to forecast.
        rate_hz: stream and forecast rate, Hz.
        history_length: frames of history :meth:`predict` takes.
    """

    def __init__(
        self,
        tau_frames: float = DEFAULT_TAU_FRAMES,
        horizon: int = DEFAULT_HORIZON,
        rate_hz: float = DEFAULT_RATE_HZ,
        *,
        history_length: int = DEFAULT_HISTORY_LENGTH,
    ) -> None:
        tau = positive(tau_frames, "tau_frames", "frames")
        self.tau_frames = tau
        self.horizon = _check_count(horizon, "horizon")
        self.rate_hz = _check_rate(rate_hz)
        self.history_length = _check_count(history_length, "history_length", minimum=2)
        self._gain = damped_gain(self.horizon, tau)

    def predict(
        self, history: npt.ArrayLike, mask: npt.ArrayLike | None = None, *, made_at: float = 0.0
    ) -> Prediction:
        """Forecast ``horizon`` frames; see :meth:`hri_gym.humans.prediction.Predictor.predict`."""
        t = float(made_at)
        if not math.isfinite(t):
            raise ValueError(f"made_at must be a finite capture time (s); got {made_at!r}")
        prepared = prepare_history(history, mask, self.history_length)
        pos, valid = prepared.positions, prepared.mask
        v = pos[-1] - pos[-2]
        v[~(valid[-1] & valid[-2])] = 0.0  # a velocity needs two fresh observations
        mean = pos[-1][None] + self._gain[:, None, None] * v[None]
        return Prediction(mean, np.zeros_like(mean), self.rate_hz, t)

    def __repr__(self) -> str:
        return f"DampedVelocityPredictor(tau_frames={self.tau_frames}, horizon={self.horizon})"
