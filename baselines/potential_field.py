"""Artificial potential field (Khatib 1986, thesis 2.2.1): repulsion from the person's skeleton."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hri_gym.geometry import CriticalPoints
from hri_gym.robot.model import RobotModel
from hri_gym.safety.constraints import JointBounds
from hri_gym.validation import positive

from .reactive import ReactiveController, ReactiveWrapper, dls_inverse


@dataclass(frozen=True)
class PotentialFieldConfig:
    """Settings of the repulsive field.

    Each active region ``r`` (``d_safe[r] > 0``) repels each robot point with Khatib's FIRAS
    law at velocity level: ``v = k_r (1/rho - 1/rho0_r) / rho^2 * n`` for ``rho < rho0_r``,
    ``rho`` the distance to the region's closest primitive (m) and ``n`` the unit vector from
    it to the robot point; ``rho0_r = d_safe[r] + influence``. ``k_r`` is chosen so that the
    repulsion equals ``balance_speed`` at ``rho = d_safe[r]``: a nominal at that speed straight
    at the person stops on the boundary, a slower one before it. The repulsions of all regions
    are summed, capped at ``max_speed`` per point and mapped to joints by damped least
    squares, then added to the nominal joint velocity.

    Attributes:
        influence: how far beyond the safe distance the field reaches (m).
        balance_speed: repulsion at the safe distance (m/s); the envs' action bound is 0.5.
        max_speed: cap of one point's repulsive velocity (m/s).
        damping: damping of the least-squares inverse (m).
    """

    influence: float = 0.25
    balance_speed: float = 0.5
    max_speed: float = 1.5
    damping: float = 0.05

    def __post_init__(self) -> None:
        for name in ("influence", "balance_speed", "max_speed", "damping"):
            value = getattr(self, name)
            positive(value, f"PotentialFieldConfig.{name}")


def repulsion(
    distance: float, direction: np.ndarray, d_safe: float, config: PotentialFieldConfig
) -> np.ndarray:
    """FIRAS repulsive velocity ``(3,)`` (m/s) of one region at ``distance`` (m)."""
    rho0 = d_safe + config.influence
    if distance >= rho0:
        return np.zeros(3)
    rho = max(distance, 1e-3)
    gain = config.balance_speed * d_safe**2 / (1.0 / d_safe - 1.0 / rho0)
    speed = min(gain * (1.0 / rho - 1.0 / rho0) / rho**2, config.max_speed)
    return speed * np.asarray(direction, dtype=float)


class PotentialFieldController(ReactiveController):
    """Per-tick potential-field controller (see :class:`PotentialFieldConfig`); the person is
    the current camera frame (no prediction), as in the classic method."""

    def __init__(
        self, robot: RobotModel, d_safe: dict[str, float], entities: tuple[str, ...] = ("ee",),
        dt: float = 0.001, config: PotentialFieldConfig | None = None,
    ) -> None:
        self.config = config or PotentialFieldConfig()
        super().__init__(robot, d_safe, entities, dt)

    def command(
        self, time: float, q: np.ndarray, nominal: np.ndarray, critical: CriticalPoints,
        bounds: JointBounds,
    ) -> np.ndarray:
        qd = nominal.copy()
        cfg = self.config
        for e in range(len(self.entities)):
            v = np.zeros(3)
            for r in np.flatnonzero(self.active):
                v += repulsion(float(critical.distance[e, r]), critical.direction[e, r], float(self.region_ds[r]), cfg)
            speed = float(np.linalg.norm(v))
            if speed == 0.0:
                continue
            if speed > cfg.max_speed:
                v *= cfg.max_speed / speed
            qd += dls_inverse(self.entity_jacobians[e], v, cfg.damping)
        return qd


class PotentialField(ReactiveWrapper):
    """Wraps an hri-gym env so that every control tick adds the potential field's repulsion to
    the policy's command (same interface and ``info["safety_filter"]`` as
    :class:`~hri_gym.safety.SafetyFilter`; ``stopped`` only for bad input).

    Args:
        env: the environment.
        d_safe: safe distance per region (m); default the env's own.
        entities: robot points repelled (default the end-effector).
        **options: fields of :class:`PotentialFieldConfig`.
    """

    controller_class = PotentialFieldController
    config_class = PotentialFieldConfig


__all__ = ["PotentialField", "PotentialFieldConfig", "PotentialFieldController", "repulsion"]
