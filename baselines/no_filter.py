"""The floor of every comparison: the policy's command passed through unchanged."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from hri_gym.safety.tick import TickReport
from hri_gym.safety.wrapper import ActionFilterWrapper


class PassThroughController:
    """A tick controller that sends the nominal joint velocity as it is (never stops)."""

    def __init__(self) -> None:
        self.report = TickReport()

    def reset(self) -> None:
        self.report.clear()

    def __call__(self, tick: Any) -> np.ndarray:
        return np.asarray(tick.qd_nominal, dtype=float)


class NoFilter(ActionFilterWrapper):
    """Wraps an hri-gym env without changing any command, with the same
    ``info["safety_filter"]`` keys as the filters (nothing stopped, margins NaN)."""

    def __init__(self, env: gym.Env, **_: Any) -> None:
        super().__init__(env, PassThroughController())


#: The old name of :class:`PassThroughController`.
PassThrough = PassThroughController
