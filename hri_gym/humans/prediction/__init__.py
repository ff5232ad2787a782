"""Human motion prediction: the predictor interface, the stream buffer and the predictors.

A predictor takes the last ``history_length`` (50) camera frames at 30 Hz and forecasts the next
``horizon`` (50) poses with a per-point sigma (:class:`Prediction`); see :class:`Predictor`.
The default, :func:`pretrained`, is the motion MLP (:class:`MotionMLPPredictor`: a small network
correcting a damped constant velocity, numpy only at run time), chosen on held-out tasks and
pairs (:mod:`~hri_gym.humans.prediction.generalisation`). The baselines
(:class:`ZeroVelocityPredictor`, :class:`ConstantVelocityPredictor`,
:class:`DampedVelocityPredictor`) need numpy only; the thesis's VAE pair (:class:`VAEPredictor`,
``VAEPredictor.pretrained()``), kept as the reference, needs torch (the ``predict`` extra) and is
imported on first use.
"""

from typing import Any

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
from hri_gym.humans.prediction.damped import DampedVelocityPredictor
from hri_gym.humans.prediction.mlp_predictor import MotionMLPPredictor, MotionPrediction

__all__ = [
    "DEFAULT_HISTORY_LENGTH",
    "DEFAULT_HORIZON",
    "DEFAULT_RATE_HZ",
    "ConstantVelocityPredictor",
    "DampedVelocityPredictor",
    "MotionMLPPredictor",
    "MotionPrediction",
    "PoseHistory",
    "Prediction",
    "Predictor",
    "PreparedHistory",
    "ZeroVelocityPredictor",
    "prepare_history",
    "pretrained",
]


def pretrained(**options: Any) -> MotionMLPPredictor:
    """The default predictor: the shipped motion MLP (``hri_gym/data/motion_mlp``, numpy only).

    ``options`` go to :class:`MotionMLPPredictor` (``fade_alpha``, ``max_stale_frames``, ...).
    The thesis's VAE pair stays available as ``VAEPredictor.pretrained()``.
    """
    return MotionMLPPredictor.pretrained(**options)

# Names whose modules import torch: loaded lazily on attribute access, so `import hri_gym` (and
# `from hri_gym.humans.prediction import *`, which leaves them out) works without it.
_LAZY = {
    "VAEPredictor": "hri_gym.humans.prediction.vae_predictor",
    "VAEPrediction": "hri_gym.humans.prediction.vae_predictor",
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        import importlib

        try:
            module = importlib.import_module(_LAZY[name])
        except ModuleNotFoundError as exc:
            if exc.name == "torch":
                raise ImportError(
                    f"{name} needs PyTorch: install the 'predict' extra (pip install 'hri-gym[predict]')"
                ) from exc
            raise
        value = getattr(module, name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
