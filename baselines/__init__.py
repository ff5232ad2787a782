"""Baselines the VFI filter is compared with: classic reactive methods and RL agents.

Names: a per-tick controller is a ``*Controller`` (a :class:`~hri_gym.safety.tick.TickController`);
the Gymnasium wrapper that runs it is named after the method (:class:`PotentialField`,
:class:`SpeedSeparationMonitoring`, :class:`NoFilter`; their base :class:`ReactiveWrapper`).
The old names ``PassThrough``, ``SeparationMonitor`` and ``ReactiveFilter`` still import.
"""

from hri_gym.safety.reasons import PROTECTIVE_STOP

from .methods import METHODS, check_method, wrap
from .no_filter import NoFilter, PassThrough, PassThroughController
from .potential_field import (
    PotentialField,
    PotentialFieldConfig,
    PotentialFieldController,
    repulsion,
)
from .reactive import ReactiveController, ReactiveFilter, ReactiveWrapper
from .separation_monitoring import (
    SeparationConfig,
    SeparationMonitor,
    SeparationMonitoringController,
    SpeedSeparationMonitoring,
)

__all__ = [
    "METHODS",
    "PROTECTIVE_STOP",
    "NoFilter",
    "PassThrough",
    "PassThroughController",
    "PotentialField",
    "PotentialFieldConfig",
    "PotentialFieldController",
    "ReactiveController",
    "ReactiveFilter",
    "ReactiveWrapper",
    "SeparationConfig",
    "SeparationMonitor",
    "SeparationMonitoringController",
    "SpeedSeparationMonitoring",
    "check_method",
    "repulsion",
    "wrap",
]
