"""The safety methods a benchmark can put between a policy and the robot, by name."""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from hri_gym.safety.wrapper import ActionFilterWrapper, SafetyFilter
from hri_gym.validation import did_you_mean

from .no_filter import NoFilter
from .potential_field import PotentialField
from .separation_monitoring import SpeedSeparationMonitoring

#: name -> wrapper class; each takes ``(env, **options)`` and reports ``info["safety_filter"]``.
METHODS: dict[str, type[ActionFilterWrapper]] = {
    "none": NoFilter,
    "vfi": SafetyFilter,
    "potential_field": PotentialField,
    "separation_monitoring": SpeedSeparationMonitoring,
}


def check_method(name: str) -> str:
    """``name`` if it is a known method, else a ValueError that lists them."""
    if name not in METHODS:
        hint = did_you_mean(name, METHODS)
        raise ValueError(f"unknown safety method {name!r}{hint}; choose from: {', '.join(METHODS)}")
    return name


def wrap(env: gym.Env, method: str, **options: Any) -> ActionFilterWrapper:
    """``env`` behind the safety method ``method`` (``"none"``, ``"vfi"``, ``"potential_field"``,
    ``"separation_monitoring"``); ``options`` go to its wrapper (for ``"vfi"`` those of
    :class:`~hri_gym.safety.SafetyFilter`, e.g. ``predictor``; the classic methods take
    ``d_safe``, ``entities`` and their config fields)."""
    return METHODS[check_method(method)](env, **options)
