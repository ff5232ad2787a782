"""`BorrowedSigmaPredictor`: one predictor's point forecast with another's sigma.

The control that separates forecast from margin (issue 13): the VAE rows of the benchmark carry
``K_sigma * sigma``, a margin that grows with the horizon, while the zero- and constant-velocity
baselines have sigma 0. ``BorrowedSigmaPredictor(ZeroVelocityPredictor(), vae)`` forecasts
exactly what zero velocity forecasts, with exactly the sigma the VAE gives for the same history
(its calibrated sigma, or its zero-velocity fallback's where it can't run): a row that beats the
VAE row with it says the VAE's advantage is its margin, not its forecast.
"""

from __future__ import annotations

import numpy.typing as npt

from hri_gym.humans.prediction.base import Prediction, Predictor

__all__ = ["BorrowedSigmaPredictor"]


class BorrowedSigmaPredictor:
    """``mean`` from ``point``, ``sigma`` from ``sigma_from``, both on the same history.

    Args:
        point: the predictor whose point forecast (``mean``) is used.
        sigma_from: the predictor whose ``sigma`` is used (e.g. the VAE).

    Raises:
        ValueError: when the two disagree on ``history_length``, ``horizon`` or ``rate_hz``
            (their forecasts would not line up frame by frame).
    """

    def __init__(self, point: Predictor, sigma_from: Predictor) -> None:
        for name in ("history_length", "horizon", "rate_hz"):
            a, b = getattr(point, name), getattr(sigma_from, name)
            if a != b:
                raise ValueError(
                    f"BorrowedSigmaPredictor: the point predictor has {name}={a!r} but the sigma "
                    f"source has {b!r}; build both with the same value"
                )
        self.point = point
        self.sigma_from = sigma_from
        self.history_length = point.history_length
        self.horizon = point.horizon
        self.rate_hz = point.rate_hz

    def reset(self) -> None:
        for p in (self.point, self.sigma_from):
            if hasattr(p, "reset"):
                p.reset()

    def predict(
        self, history: npt.ArrayLike, mask: npt.ArrayLike | None = None, *, made_at: float = 0.0
    ) -> Prediction:
        """See :meth:`hri_gym.humans.prediction.Predictor.predict`."""
        mean = self.point.predict(history, mask, made_at=made_at)
        sigma = self.sigma_from.predict(history, mask, made_at=made_at)
        return Prediction(mean.mean, sigma.sigma, self.rate_hz, mean.made_at)

    def __repr__(self) -> str:
        return f"BorrowedSigmaPredictor(point={self.point!r}, sigma_from={type(self.sigma_from).__name__})"
