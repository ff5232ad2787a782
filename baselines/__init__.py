"""Baselines the VFI filter is compared with: classic reactive methods and RL agents."""

from baselines.methods import METHODS, check_method, wrap
from baselines.no_filter import NoFilter, PassThrough
from baselines.potential_field import (
    PotentialField,
    PotentialFieldConfig,
    PotentialFieldController,
    repulsion,
)
from baselines.reactive import ReactiveController
from baselines.separation_monitoring import (
    SeparationConfig,
    SeparationMonitor,
    SpeedSeparationMonitoring,
)
from hri_gym.safety.reasons import PROTECTIVE_STOP

__all__ = [
    "METHODS",
    "PROTECTIVE_STOP",
    "NoFilter",
    "PassThrough",
    "PotentialField",
    "PotentialFieldConfig",
    "PotentialFieldController",
    "ReactiveController",
    "SeparationConfig",
    "SeparationMonitor",
    "SpeedSeparationMonitoring",
    "check_method",
    "repulsion",
    "wrap",
]
