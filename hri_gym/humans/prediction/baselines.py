"""Baseline predictors: zero velocity (hold the last pose) and constant velocity (extrapolate).

Zero velocity is the bar a learned predictor must beat (DESIGN.md gives its errors on the
Bütepage data; ``python -m benchmarks.bench_predictors`` measures them). Constant velocity
extrapolates a short line fit and does much worse than zero velocity on noisy depth-sensor
data; it is here as the second classic reference.

Neither has a real uncertainty model: ``sigma`` grows linearly with the time since each joint
was last observed, at ``sigma_rate`` m/s per axis, and is all zero by default
(``sigma_rate=0``), in which case ``K_sigma`` of thesis eq. 5.31 has no effect.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from hri_gym.humans.prediction import kernels
from hri_gym.humans.prediction.base import (
    DEFAULT_HISTORY_LENGTH,
    DEFAULT_HORIZON,
    DEFAULT_RATE_HZ,
    Prediction,
    PreparedHistory,
    _check_count,
    _check_rate,
    prepare_history,
)
from hri_gym.humans.skeleton import N_JOINTS

__all__ = ["ConstantVelocityPredictor", "ZeroVelocityPredictor"]


def _check_nonneg(value: float, name: str, unit: str, allow_inf: bool = False) -> float:
    v = float(value)
    if not (v >= 0 and (allow_inf or math.isfinite(v))):
        kind = "a number >= 0" if allow_inf else "a finite number >= 0"
        raise ValueError(f"{name} must be {kind} ({unit}); got {value!r}")
    return v


def _check_made_at(made_at: float) -> float:
    t = float(made_at)
    if not math.isfinite(t):
        raise ValueError(f"made_at must be a finite capture time (s); got {made_at!r}")
    return t


class _Baseline:
    """Parameters and the sigma model the two baselines share."""

    def __init__(
        self, horizon: int, rate_hz: float, sigma_rate: float, history_length: int
    ) -> None:
        self.horizon = _check_count(horizon, "horizon")
        self.rate_hz = _check_rate(rate_hz)
        self.sigma_rate = _check_nonneg(sigma_rate, "sigma_rate", "m/s per axis")
        self.history_length = _check_count(history_length, "history_length")
        #: (H,) frames ahead of the last history frame: 1, 2, ..., H.
        self._ahead = np.arange(1, self.horizon + 1, dtype=float)

    def _sigma(self, prepared: PreparedHistory) -> np.ndarray:
        """``(H, 9, 3)``: ``sigma_rate`` times the seconds since each joint's last observation
        (compiled: :meth:`_sigma_reference` is the numpy version)."""
        sigma = np.zeros((self.horizon, N_JOINTS, 3))
        if self.sigma_rate != 0.0:
            stale = (self.history_length - 1) - prepared.last_valid  # (9,) frames since observed
            kernels.growing_sigma(self.sigma_rate, self.rate_hz, self._ahead, stale, sigma)
        return sigma

    def _sigma_reference(self, prepared: PreparedHistory) -> np.ndarray:
        if self.sigma_rate == 0.0:
            return np.zeros((self.horizon, N_JOINTS, 3))
        stale = (self.history_length - 1) - prepared.last_valid
        seconds = (self._ahead[:, None] + stale[None, :]) / self.rate_hz  # (H, 9)
        return np.repeat((self.sigma_rate * seconds)[:, :, None], 3, axis=2)

    def __repr__(self) -> str:
        fields = ", ".join(f"{k}={v!r}" for k, v in vars(self).items() if not k.startswith("_"))
        return f"{type(self).__name__}({fields})"


class ZeroVelocityPredictor(_Baseline):
    """Every future frame is the last observed pose (each joint at its last valid position).

    Args:
        horizon: frames to forecast.
        rate_hz: stream and forecast rate, Hz.
        sigma_rate: growth of the per-axis sigma, m/s: ``sigma = sigma_rate * (seconds since the
            joint was last observed)``. 0 (the default) means no uncertainty model: sigma is
            zero and ``K_sigma`` in ``d_safe = d_safe_region + K_sigma * sigma`` has no effect.
        history_length: frames of history :meth:`predict` takes.
    """

    def __init__(
        self,
        horizon: int = DEFAULT_HORIZON,
        rate_hz: float = DEFAULT_RATE_HZ,
        sigma_rate: float = 0.0,
        *,
        history_length: int = DEFAULT_HISTORY_LENGTH,
    ) -> None:
        super().__init__(horizon, rate_hz, sigma_rate, history_length)

    def predict(
        self,
        history: npt.ArrayLike,
        mask: npt.ArrayLike | None = None,
        *,
        made_at: float = 0.0,
    ) -> Prediction:
        """Forecast ``horizon`` frames; see :meth:`hri_gym.humans.prediction.Predictor.predict`."""
        t = _check_made_at(made_at)
        prepared = prepare_history(history, mask, self.history_length)
        last = prepared.positions[-1]  # gaps are filled with the last observed value
        mean = np.broadcast_to(last, (self.horizon, N_JOINTS, 3))
        return Prediction(mean, self._sigma(prepared), self.rate_hz, t)


class ConstantVelocityPredictor(_Baseline):
    """Extrapolates each joint along a least-squares line through its last observations.

    Per joint, a line ``p(t) = p0 + v t`` is fitted to the last ``window`` frames in which the
    joint was observed (at their frame times, so gaps are respected), its speed ``|v|`` is
    clipped to ``max_speed`` and the line is followed from the fitted position at the joint's
    last observation. A joint observed only once in the window is held (zero velocity).

    Args:
        horizon: frames to forecast.
        rate_hz: stream and forecast rate, Hz.
        window: observed frames per line fit (>= 2, <= ``history_length``). 2 is the last
            finite difference; larger windows average the sensor noise.
        sigma_rate: growth of the per-axis sigma, m/s, as for :class:`ZeroVelocityPredictor`
            (0 by default: no uncertainty model, ``K_sigma`` has no effect).
        max_speed: bound on each joint's speed, m/s (noisy data gives spurious fast motion;
            ``math.inf`` for none).
        history_length: frames of history :meth:`predict` takes.
    """

    def __init__(
        self,
        horizon: int = DEFAULT_HORIZON,
        rate_hz: float = DEFAULT_RATE_HZ,
        window: int = 3,
        sigma_rate: float = 0.0,
        max_speed: float = 3.0,
        *,
        history_length: int = DEFAULT_HISTORY_LENGTH,
    ) -> None:
        super().__init__(horizon, rate_hz, sigma_rate, history_length)
        self.window = _check_count(window, "window", minimum=2)
        if self.window > self.history_length:
            raise ValueError(
                f"window ({self.window}) must not exceed history_length ({self.history_length})"
            )
        self.max_speed = _check_nonneg(max_speed, "max_speed", "m/s", allow_inf=True)
        # Least-squares weights of the contiguous fast path: v = sum(w_k p_k) over the window.
        tc = np.arange(self.window, dtype=float) - (self.window - 1) / 2.0
        self._w_vel = tc / float(tc @ tc)  # per frame -> velocity in m/frame
        # Fitted position at the last window frame: mean + v * (last - mean time).
        self._w_end = 1.0 / self.window + self._w_vel * tc[-1]

    def _fit(self, prepared: PreparedHistory, compiled: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """``(9, 3)`` fitted position at each joint's last observation, ``(9, 3)`` m/frame
        velocity (``compiled`` False: the gap-free window's sums in numpy)."""
        pos, valid, w = prepared.positions, prepared.mask, self.window
        recent = pos[-w:]
        # Joints observed in each of the last `window` frames: fixed least-squares weights.
        if compiled:
            anchor, vel = np.empty((N_JOINTS, 3)), np.empty((N_JOINTS, 3))
            kernels.line_fit(recent, self._w_end, self._w_vel, anchor, vel)
        else:
            anchor = np.einsum("k,kjc->jc", self._w_end, recent)
            vel = np.einsum("k,kjc->jc", self._w_vel, recent)
        window_valid = valid[-w:]
        if window_valid.all():
            return anchor, vel
        for j in np.flatnonzero(~window_valid.all(axis=0)):
            frames = np.flatnonzero(valid[:, j])[-w:]
            p = pos[frames, j]
            if len(frames) < 2:
                anchor[j] = p[-1]
                vel[j] = 0.0
                continue
            tc = frames - frames.mean()
            mean_p = p.mean(axis=0)
            v = tc @ (p - mean_p) / float(tc @ tc)
            vel[j] = v
            anchor[j] = mean_p + v * tc[-1]
        return anchor, vel

    def predict(
        self,
        history: npt.ArrayLike,
        mask: npt.ArrayLike | None = None,
        *,
        made_at: float = 0.0,
    ) -> Prediction:
        """Forecast ``horizon`` frames; see :meth:`hri_gym.humans.prediction.Predictor.predict`."""
        t = _check_made_at(made_at)
        prepared = prepare_history(history, mask, self.history_length)
        anchor, vel = self._fit(prepared)
        stale = (self.history_length - 1) - prepared.last_valid  # (9,) frames since observed
        mean = np.empty((self.horizon, N_JOINTS, 3))
        kernels.extrapolate(anchor, vel, self.max_speed / self.rate_hz, self._ahead, stale, mean)
        return Prediction(mean, self._sigma(prepared), self.rate_hz, t)

    def predict_reference(
        self, history: npt.ArrayLike, mask: npt.ArrayLike | None = None, *, made_at: float = 0.0
    ) -> Prediction:
        """:meth:`predict` in numpy."""
        t = _check_made_at(made_at)
        prepared = prepare_history(history, mask, self.history_length)
        anchor, vel = self._fit(prepared, compiled=False)
        max_step = self.max_speed / self.rate_hz  # m/frame
        speed = np.linalg.norm(vel, axis=-1)
        fast = speed > max_step
        if fast.any():
            vel[fast] *= (max_step / speed[fast])[:, None]
        # Frames from each joint's last observation to each forecast frame.
        stale = (self.history_length - 1) - prepared.last_valid  # (9,)
        steps = self._ahead[:, None] + stale[None, :]  # (H, 9)
        mean = anchor[None] + steps[:, :, None] * vel[None]
        return Prediction(mean, self._sigma_reference(prepared), self.rate_hz, t)
