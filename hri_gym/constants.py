"""The numbers every layer shares, defined once (DESIGN.md, "Conventions").

Plain data only: every part of the package (humans, robot, safety, envs, metrics, benchmarks)
may import it without pulling in anything else.
"""

from __future__ import annotations

from types import MappingProxyType
from typing import Final

__all__ = ["DEEP", "DEFAULT_BACKEND", "DEFAULT_D_SAFE", "ENTITY_NAMES", "N_ARM", "REGIONS", "SKELETON_RATE_HZ"]

#: Joints of the Panda's arm (the fingers not counted): the size of a joint-velocity command.
N_ARM: Final = 7

#: The three safety regions of the human body, each with its own safe distance, in the order
#: every per-region array uses.
REGIONS: Final[tuple[str, ...]] = ("arms", "torso", "head")

#: Robot points the metrics (and the safety filter) can measure by name; each is a site
#: ``<name>_site`` of the Panda MJCF (any other entity names one of its bodies).
ENTITY_NAMES: Final[tuple[str, ...]] = ("ee", "hand", "joint7", "joint6", "joint5")

#: The safety filter's QP backend unless told otherwise (``hri_gym.safety.qp.BACKENDS``):
#: exact where piqp stops at its tolerance, about four times as fast on the filter's problems,
#: and the one the compiled tick calls (``hri-gym bench perf`` measures all three; issue 16).
DEFAULT_BACKEND: Final = "goldfarb_idnani"

#: Default safe distance (m) per region: the thesis's test 8 (arms 0.4, torso 0.5, head 0.6).
DEFAULT_D_SAFE: Final = MappingProxyType({"arms": 0.4, "torso": 0.5, "head": 0.6})

#: Rate (Hz) of the human skeleton stream: the thesis's camera; every loader resamples to it
#: and every scripted person is rendered at it.
SKELETON_RATE_HZ: Final = 30.0

#: Depth (m) inside a safe distance from which time counts as "deep" (an intrusion).
DEEP: Final = 0.02

#: Distance (m) from the target within which a static-target episode counts as a success
#: (the benchmark's metric and the baselines' evaluation).
SUCCESS_DISTANCE: Final = 0.05
