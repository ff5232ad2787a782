"""Predictors by name: the one list the ``hri-gym`` CLI, the benchmark files and the suite share.

============================  =======================================================================
name                          predictor
============================  =======================================================================
``none``                      no forecast (the filter uses the current pose only)
``zero_velocity``             :class:`ZeroVelocityPredictor` (the person stays where they are)
``constant_velocity``         :class:`ConstantVelocityPredictor`
``mlp``                       the shipped motion MLP, :func:`~hri_gym.humans.prediction.pretrained`
``vae``                       the shipped VAE pair (needs torch: the ``predict`` extra)
``zero_vel_sigma``            zero velocity's forecast with the VAE's sigma (a control)
``const_vel_sigma``           constant velocity's forecast with the VAE's sigma (a control)
============================  =======================================================================

The CLI's old spellings ``zero`` and ``constant`` are accepted as aliases (:data:`ALIASES`).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from hri_gym.validation import did_you_mean

__all__ = ["ALIASES", "PREDICTORS", "VAE_PREDICTORS", "canonical_name", "make_predictor"]

PREDICTORS: tuple[str, ...] = (
    "none", "zero_velocity", "constant_velocity", "vae", "mlp", "zero_vel_sigma", "const_vel_sigma",
)
#: Names that load the VAE (and so need torch and its weights).
VAE_PREDICTORS: tuple[str, ...] = ("vae", "zero_vel_sigma", "const_vel_sigma")
#: Old spellings (the CLI's before the names were shared) -> the name.
ALIASES: dict[str, str] = {"zero": "zero_velocity", "constant": "constant_velocity"}


def canonical_name(name: str) -> str:
    """``name`` or the name an alias stands for; ``ValueError`` (with a hint) for anything else."""
    if name in PREDICTORS:
        return name
    if name in ALIASES:
        return ALIASES[name]
    raise ValueError(
        f"unknown predictor {name!r}{did_you_mean(name, PREDICTORS + tuple(ALIASES))}; "
        f"choose from: {', '.join(PREDICTORS)}"
    )


def load_vae() -> Any:
    """The shipped VAE pair (``VAEPredictor.pretrained()``); needs torch."""
    from hri_gym.humans.prediction.vae_predictor import VAEPredictor

    return VAEPredictor.pretrained()


def make_predictor(name: str, vae: Callable[[], Any] = load_vae) -> Any:
    """A fresh predictor called ``name`` (None for ``"none"``); ``vae`` supplies the VAE for the
    names that need it (a caller may pass one that caches it)."""
    from hri_gym.humans.prediction.baselines import ConstantVelocityPredictor, ZeroVelocityPredictor

    name = canonical_name(name)
    if name == "none":
        return None
    if name == "zero_velocity":
        return ZeroVelocityPredictor()
    if name == "constant_velocity":
        return ConstantVelocityPredictor()
    if name == "mlp":  # the default learned predictor (numpy only: no extra needed)
        from hri_gym.humans.prediction import pretrained

        return pretrained()
    if name == "vae":
        return vae()
    from hri_gym.humans.prediction.borrowed import BorrowedSigmaPredictor

    point = ZeroVelocityPredictor() if name == "zero_vel_sigma" else ConstantVelocityPredictor()
    return BorrowedSigmaPredictor(point, vae())
