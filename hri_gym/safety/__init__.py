"""The VFI safety filter: the per-tick guard, constraints, the QP and its relaxation, the
safe stop, and the `SafetyFilter` wrapper."""

from hri_gym.safety.constraints import (
    FloorConstraint,
    HumanDistanceConstraint,
    JointAccelerationLimit,
    JointBounds,
    JointRangeLimit,
    JointVelocityLimit,
    Rows,
)
from hri_gym.safety.guard import GuardedController, TickState
from hri_gym.safety.person import PersonTracker
from hri_gym.safety.qp import BACKENDS, FilterProblem, QPSolution, QPSolver, stop_command
from hri_gym.safety.relax import Relaxation, RelaxedSolution
from hri_gym.safety.tick import ActionFilter, ControlTick, TickController, TickReport
from hri_gym.safety.vfi import ON_INFEASIBLE, FilterConfig, VFIController, VFIFilter
from hri_gym.safety.wrapper import ActionFilterWrapper, SafetyFilter

__all__ = [
    "BACKENDS",
    "ON_INFEASIBLE",
    "ActionFilter",
    "ActionFilterWrapper",
    "ControlTick",
    "FilterConfig",
    "FilterProblem",
    "FloorConstraint",
    "GuardedController",
    "HumanDistanceConstraint",
    "JointAccelerationLimit",
    "JointBounds",
    "JointRangeLimit",
    "JointVelocityLimit",
    "PersonTracker",
    "QPSolution",
    "QPSolver",
    "Relaxation",
    "RelaxedSolution",
    "Rows",
    "SafetyFilter",
    "TickController",
    "TickReport",
    "TickState",
    "VFIController",
    "VFIFilter",
    "stop_command",
]
