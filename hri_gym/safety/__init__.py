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
from hri_gym.safety.wrapper import ActionFilterWrapper, SafetyFilter, TickController

__all__ = [
    "ActionFilterWrapper",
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
    "TickController",
    "TickReport",
    "VFIFilter",
    "stop_command",
]
