"""Shared parts of the classic reactive baselines: their guarded controller and wrapper."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np

from hri_gym.geometry import CriticalPoints
from hri_gym.robot.model import RobotModel
from hri_gym.safety.constraints import JointBounds
from hri_gym.safety.guard import GuardedController, TickState
from hri_gym.safety.wrapper import ActionFilterWrapper


class ReactiveController(GuardedController):
    """Base of the per-tick baselines. The shared guard
    (:class:`~hri_gym.safety.guard.GuardedController`, the same checks as the VFI filter)
    checks the robot state, the nominal command and the person (the current camera frame, no
    prediction), finds the person's closest places to the robot points, and then
    :meth:`command` decides. Whatever cannot be decided stops the robot, with the reason in
    :attr:`report`.

    Args:
        robot: kinematics of the robot.
        d_safe: safe distance per region (m); a region at 0 is ignored.
        entities: robot points watched (as :class:`~hri_gym.safety.FilterConfig`).
        dt: control period (s).
    """

    def __init__(
        self, robot: RobotModel, d_safe: dict[str, float], entities: tuple[str, ...] = ("ee",),
        dt: float = 0.001,
    ) -> None:
        super().__init__(robot, d_safe, entities, dt)

    @property
    def entity_jacobians(self) -> np.ndarray:
        """``(E, 3, 7)`` the entities' translation Jacobians at this tick."""
        return self.state.entity_jacobians

    def decide(self, state: TickState) -> np.ndarray:
        return self.command(state.time, state.q, state.nominal, state.critical, state.full)

    def command(
        self, time: float, q: np.ndarray, nominal: np.ndarray, critical: CriticalPoints,
        bounds: JointBounds,
    ) -> np.ndarray:
        """The joint velocity (rad/s) for this tick; :meth:`stop` to stop."""
        raise NotImplementedError


def dls_inverse(jacobian: np.ndarray, velocity: np.ndarray, damping: float = 0.05) -> np.ndarray:
    """Joint velocity ``J^T (J J^T + damping^2 I)^-1 v`` for a ``(3, 7)`` Jacobian (rad/s)."""
    a = jacobian @ jacobian.T + damping**2 * np.eye(3)
    return jacobian.T @ np.linalg.solve(a, velocity)


class ReactiveWrapper(ActionFilterWrapper):
    """Base of the baselines' wrappers: builds ``controller_class`` with a ``config_class``
    made from the keyword options, for the env's robot, safe distances and control period.

    Args:
        env: the environment (any wrapper of an hri-gym env).
        d_safe: safe distance per region (m); default the env's own.
        entities: robot points watched (default the end-effector).
        **options: fields of ``config_class``.
    """

    controller_class: ClassVar[Callable[..., ReactiveController]]
    config_class: ClassVar[type]

    def __init__(
        self, env: gym.Env, d_safe: Mapping[str, float] | None = None,
        entities: tuple[str, ...] = ("ee",), **options: Any,
    ) -> None:
        base: Any = env.unwrapped
        if not hasattr(base, "robot"):
            raise ValueError(f"{type(self).__name__} wraps hri_gym environments; got {type(base).__name__}")
        self.config = self.config_class(**options)
        controller = self.controller_class(
            base.robot, {**base.d_safe, **(d_safe or {})}, tuple(entities), base.control_dt,
            config=self.config,
        )
        super().__init__(env, controller)


#: The old name of :class:`ReactiveWrapper` (a wrapper, as every ``*Wrapper``; controllers are ``*Controller``).
ReactiveFilter = ReactiveWrapper
