"""Safety constraints, each a small class contributing rows ``G qd <= h`` or joint bounds."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from hri_gym.geometry import PLANE, CriticalPoints
from hri_gym.robot.model import RobotLimits


@dataclass(frozen=True)
class JointBounds:
    """Per-joint bounds ``lower <= qd <= upper`` (rad/s), each ``(7,)``."""

    lower: np.ndarray
    upper: np.ndarray

    def intersect(self, other: JointBounds) -> JointBounds:
        return JointBounds(np.maximum(self.lower, other.lower), np.minimum(self.upper, other.upper))

    @property
    def empty(self) -> np.ndarray:
        """``(7,)`` True where no velocity satisfies both bounds."""
        return self.lower > self.upper


class JointVelocityLimit:
    """Thesis 5.3.1.1: ``-qd_max <= qd <= qd_max``."""

    def __init__(self, limits: RobotLimits) -> None:
        self.bounds = JointBounds(-np.asarray(limits.qd_max), np.asarray(limits.qd_max))

    def compute_bounds(self) -> JointBounds:
        return self.bounds


class JointRangeLimit:
    """Thesis 5.3.1.2 (eq. 5.33): ``eta (q_min - q) <= qd <= eta (q_max - q)``.

    Args:
        gain: ``eta_JRL`` in 1/s. Keep ``gain * qd_max <= qdd_max`` so that the joint
            acceleration limit can always follow the bound as a joint nears its limit.
    """

    def __init__(self, limits: RobotLimits, gain: float = 1.0) -> None:
        if not (np.isfinite(gain) and gain > 0):
            raise ValueError(f"the joint range gain must be positive (1/s); got {gain!r}")
        self.q_min = np.asarray(limits.q_min)
        self.q_max = np.asarray(limits.q_max)
        self.gain = float(gain)

    def compute_bounds(self, q: np.ndarray) -> JointBounds:
        return JointBounds(self.gain * (self.q_min - q), self.gain * (self.q_max - q))


class JointAccelerationLimit:
    """The rate of change of the command per tick: ``|qd - qd_previous| <= qdd_max dt``.

    The real Panda rejects commands that break it (the thesis did not model it).
    """

    def __init__(self, limits: RobotLimits, dt: float) -> None:
        self.step = np.asarray(limits.qdd_max) * float(dt)

    def compute_bounds(self, qd_previous: np.ndarray) -> JointBounds:
        return JointBounds(qd_previous - self.step, qd_previous + self.step)


@dataclass(frozen=True)
class Rows:
    """Inequality rows ``G qd <= h``: ``G`` ``(k, 7)``, ``h`` ``(k,)``, and their names."""

    G: np.ndarray
    h: np.ndarray
    names: tuple[str, ...]


class HumanDistanceConstraint:
    """VFI keep-out rows between robot entities and the person's regions (thesis 5.1.2, 5.2).

    One row per (entity, region) ("three Jacobians") or per entity for the most critical
    region ("one Jacobian"), from the exact closest place of :class:`~hri_gym.geometry.CriticalPoints`:

    * point or segment case: ``D = d^2``, ``J_D = 2 (p - c)^T J_p``, ``D_safe = d_safe^2``;
    * plane case (inside the torso triangle): ``D = d`` (the plane distance on the robot's
      side), ``J_D = n^T J_p``, ``D_safe = d_safe``.

    Row: ``-J_D qd <= eta_d (D - D_safe) + zeta`` with ``zeta = dD/dt`` from the velocity of
    the closest place (negative while the person approaches), or 0 (the thesis's static-obstacle
    assumption) when ``use_zeta`` is False.

    Args:
        eta_d: VFI gain in 1/s.
        regions: ``(3,)`` booleans, which regions get rows (a region with safe distance 0 is off).
        one_jacobian: one row per entity for its most critical region.
        use_zeta: include the person's velocity.
    """

    def __init__(
        self, eta_d: float = 1.0, regions: npt.ArrayLike = (True, True, True),
        one_jacobian: bool = False, use_zeta: bool = False,
    ) -> None:
        if not (np.isfinite(eta_d) and eta_d > 0):
            raise ValueError(f"eta_d must be positive (1/s); got {eta_d!r}")
        self.eta_d = float(eta_d)
        self.regions = np.asarray(regions, dtype=bool)
        if self.regions.shape != (3,):
            raise ValueError(f"regions must be 3 booleans (arms, torso, head); got {self.regions!r}")
        self.one_jacobian = bool(one_jacobian)
        self.use_zeta = bool(use_zeta)
        self._active = np.flatnonzero(self.regions)
        self._region_rows: np.ndarray | None = None

    def n_rows(self, n_entities: int) -> int:
        return n_entities if self.one_jacobian else n_entities * int(self.regions.sum())

    def compute_rows(self, critical: CriticalPoints, jacobians: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Rows for entity translation Jacobians ``(E, 3, 7)``.

        Returns:
            ``G`` ``(k, 7)``, ``h`` ``(k,)``, and the region index of each row ``(k,)``.
        """
        active = self._active
        n_e = jacobians.shape[0]
        if self.one_jacobian:
            rows = np.arange(n_e)
            region = active[np.nanargmin(critical.margin[:, active], axis=1)]
            d = critical.distance[rows, region][:, None]
            ds = critical.d_safe[rows, region][:, None]
            direction = critical.direction[rows, region][:, None]
            plane = (critical.case[rows, region] == PLANE)[:, None]
            vel = critical.velocity[rows, region][:, None]
        else:
            region = self._tiled(n_e)
            d = critical.distance[:, active]  # (E, R')
            ds = critical.d_safe[:, active]
            direction = critical.direction[:, active]  # (E, R', 3)
            plane = critical.case[:, active] == PLANE
            vel = critical.velocity[:, active]
        # Gradient of D w.r.t. the robot point: 2 (p - c) = 2 d u for squared rows, u for the plane.
        grad = np.where(plane, 1.0, 2.0 * d)[..., None] * direction  # (E, R', 3)
        g = -np.matmul(grad, jacobians).reshape(-1, jacobians.shape[-1])
        h = self.eta_d * np.where(plane, d - ds, d * d - ds * ds)
        if self.use_zeta:
            h = h - (grad * vel).sum(axis=-1)  # dD/dt = -grad . v_closest
        return g, h.reshape(-1), region

    def _tiled(self, n_entities: int) -> np.ndarray:
        if self._region_rows is None or self._region_rows.shape[0] != n_entities * self._active.size:
            self._region_rows = np.tile(self._active, n_entities)
        return self._region_rows


class FloorConstraint:
    """VFI keeping robot entities above a horizontal plane (thesis 5.3.1.3): ``-J_z qd <=
    eta (z - z_min)``.

    Args:
        height: ``z_min`` in metres, world frame (the table top the robot stands on is z = 0).
        eta: gain in 1/s.
    """

    def __init__(self, height: float = 0.02, eta: float = 1.0) -> None:
        self.height = float(height)
        self.eta = float(eta)

    def compute_rows(self, positions: np.ndarray, jacobians: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Rows for entity positions ``(E, 3)`` and translation Jacobians ``(E, 3, 7)``."""
        return -jacobians[:, 2, :], self.eta * (positions[:, 2] - self.height)
