"""Human motion prediction: the predictor interface, the stream buffer and baseline predictors.

A predictor takes the last ``history_length`` (50) camera frames at 30 Hz and forecasts the next
``horizon`` (50) poses with a per-point sigma (:class:`Prediction`); see :class:`Predictor`.
"""

from hri_gym.humans.prediction.base import (
    DEFAULT_HISTORY_LENGTH,
    DEFAULT_HORIZON,
    DEFAULT_RATE_HZ,
    PoseHistory,
    Prediction,
    Predictor,
    PreparedHistory,
    prepare_history,
)
from hri_gym.humans.prediction.baselines import ConstantVelocityPredictor, ZeroVelocityPredictor

__all__ = [
    "DEFAULT_HISTORY_LENGTH",
    "DEFAULT_HORIZON",
    "DEFAULT_RATE_HZ",
    "ConstantVelocityPredictor",
    "PoseHistory",
    "Prediction",
    "Predictor",
    "PreparedHistory",
    "ZeroVelocityPredictor",
    "prepare_history",
]
