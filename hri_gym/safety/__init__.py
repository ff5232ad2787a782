"""The VFI safety filter: constraints, the QP, the safe stop, and the `SafetyFilter` wrapper."""

from hri_gym.safety.constraints import (
    FloorConstraint,
    HumanDistanceConstraint,
    JointAccelerationLimit,
    JointBounds,
    JointRangeLimit,
    JointVelocityLimit,
)
from hri_gym.safety.filter import FilterConfig, TickReport, VFIFilter
from hri_gym.safety.qp import FilterProblem, QPSolution, QPSolver, stop_command
from hri_gym.safety.wrapper import SafetyFilter

__all__ = [
    "FilterConfig",
    "FilterProblem",
    "FloorConstraint",
    "HumanDistanceConstraint",
    "JointAccelerationLimit",
    "JointBounds",
    "JointRangeLimit",
    "JointVelocityLimit",
    "QPSolution",
    "QPSolver",
    "SafetyFilter",
    "TickReport",
    "VFIFilter",
    "stop_command",
]
