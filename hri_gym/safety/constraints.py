"""Safety constraints, each a small class behind one method, ``compute(state)``.

The robot's own limits answer :class:`JointBounds` (they are the QP's box, and stay hard in
every mode); the distance constraints answer :class:`Rows` ``G qd <= h`` (they may be relaxed
when the problem has no solution). ``state`` is the guard's
:class:`~hri_gym.safety.guard.TickState`: ``q``, ``qd_previous``, the entities' ``positions``
and ``entity_jacobians`` and the person's ``critical`` places.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numba
import numpy as np
import numpy.typing as npt

from hri_gym.geometry import PLANE, CriticalPoints
from hri_gym.humans.skeleton import REGIONS
from hri_gym.robot.model import RobotLimits

if TYPE_CHECKING:
    from hri_gym.safety.guard import TickState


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

    def compute(self, state: TickState) -> JointBounds:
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

    def compute(self, state: TickState) -> JointBounds:
        return self.compute_bounds(state.q)


class JointAccelerationLimit:
    """The rate of change of the command per tick: ``|qd - qd_previous| <= qdd_max dt``.

    The real Panda rejects commands that break it (the thesis did not model it).
    """

    def __init__(self, limits: RobotLimits, dt: float) -> None:
        self.step = np.asarray(limits.qdd_max) * float(dt)

    def compute_bounds(self, qd_previous: np.ndarray) -> JointBounds:
        return JointBounds(qd_previous - self.step, qd_previous + self.step)

    def compute(self, state: TickState) -> JointBounds:
        return self.compute_bounds(state.qd_previous)


@dataclass(frozen=True)
class Rows:
    """Inequality rows ``G qd <= h`` of one constraint.

    Attributes:
        G: ``(k, 7)``; h: ``(k,)``.
        names: ``(k,)`` what each row is: ``"human:<entity>:<region>"``, ``"floor:<entity>"``.
        scale: ``(k,)`` > 0: ``row / scale`` is in m/s (how fast the entity approaches the
            zone's boundary, against how fast it may), the unit the relaxed problem's slacks
            are measured in.
        pose: ``(k,)`` the person's pose the row comes from (0 the current one, ``i`` the
            ``i``-th predicted frame; -1 for rows not about the person).
    """

    G: np.ndarray
    h: np.ndarray
    names: tuple[str, ...]
    scale: np.ndarray
    pose: np.ndarray

    def __post_init__(self) -> None:
        k = self.h.shape[0]
        if self.G.ndim != 2 or self.G.shape[0] != k or len(self.names) != k:
            raise ValueError(f"Rows: G {self.G.shape}, h {self.h.shape} and {len(self.names)} names disagree")
        if self.scale.shape != (k,) or self.pose.shape != (k,):
            raise ValueError(f"Rows: scale {self.scale.shape} and pose {self.pose.shape} must be ({k},)")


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

    #: Smallest distance (m) used to scale a squared-distance row to m/s.
    MIN_SCALE_DISTANCE = 1e-3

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
        self.active_regions = np.flatnonzero(self.regions)  # the indices of the regions with rows
        self._region_rows: np.ndarray | None = None
        self._names: dict[tuple[str, ...], tuple[np.ndarray, tuple[str, ...]]] = {}

    def n_rows(self, n_entities: int) -> int:
        return n_entities if self.one_jacobian else n_entities * self.active_regions.shape[0]

    def compute_rows(self, critical: CriticalPoints, entity_jacobians: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Rows for entity translation Jacobians ``(E, 3, 7)``.

        Returns:
            ``G`` ``(k, 7)``, ``h`` ``(k,)``, and the region index of each row ``(k,)``.
        """
        g, h, region, _, _ = self._kernel_rows(critical, entity_jacobians)
        return g, h, region

    def _kernel_rows(
        self, critical: CriticalPoints, entity_jacobians: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``G``, ``h``, region, scale and pose of every row in one compiled pass
        (:meth:`compute_rows_reference` is the numpy version)."""
        n_e = entity_jacobians.shape[0]
        k = self.n_rows(n_e)
        grad, h, scale = np.empty((k, 3)), np.empty(k), np.empty(k)
        region, pose = np.empty(k, dtype=np.int64), np.empty(k, dtype=np.int64)
        human_rows_kernel(
            critical.distance, critical.d_safe, critical.margin, critical.direction, critical.case,
            critical.velocity, critical.pose, self.active_regions, self.eta_d, self.one_jacobian, self.use_zeta,
            self.MIN_SCALE_DISTANCE, grad, h, scale, region, pose,
        )
        # The Jacobian product in numpy, as the reference does: the same rounding, to the bit.
        g = -jacobian_product(grad, entity_jacobians)
        return g, h, region, scale, pose

    def compute_rows_reference(
        self, critical: CriticalPoints, entity_jacobians: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`compute_rows` in numpy (the plain version the tests hold the kernel to)."""
        active = self.active_regions
        n_e = entity_jacobians.shape[0]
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
        g = -np.matmul(grad, entity_jacobians).reshape(-1, entity_jacobians.shape[-1])
        h = self.eta_d * np.where(plane, d - ds, d * d - ds * ds)
        if self.use_zeta:
            h = h - (grad * vel).sum(axis=-1)  # dD/dt = -grad . v_closest
        return g, h.reshape(-1), region

    def compute(self, state: TickState) -> Rows:
        """The rows for the guard's state, named, scaled to m/s and with their pose."""
        g, h, region, scale, pose = self._kernel_rows(state.critical, state.entity_jacobians)
        return Rows(g, h, self.row_names(state.entities, region), scale, pose)

    def compute_reference(self, state: TickState) -> Rows:
        """:meth:`compute` in numpy."""
        critical, entities = state.critical, state.entities
        g, h, region = self.compute_rows_reference(critical, state.entity_jacobians)
        entity = np.repeat(np.arange(len(entities)), g.shape[0] // len(entities))
        d = critical.distance[entity, region]
        plane = critical.case[entity, region] == PLANE
        scale = np.where(plane, 1.0, 2.0 * np.maximum(d, self.MIN_SCALE_DISTANCE))
        return Rows(g, h, self.row_names(entities, region), scale, critical.pose[entity, region].astype(int))

    def row_names(self, entities: tuple[str, ...], region: np.ndarray) -> tuple[str, ...]:
        """``"human:<entity>:<region>"`` per row; fixed with three Jacobians, so built once."""
        cached = self._names.get(entities)
        if cached is None:
            table = np.array([[f"human:{e}:{r}" for r in REGIONS] for e in entities], dtype=object)
            cached = self._names[entities] = (table, tuple(table[:, self.active_regions].ravel().tolist()))
        table, fixed = cached
        if not self.one_jacobian:
            return fixed
        return tuple(table[np.arange(len(entities)), region].tolist())

    def _tiled(self, n_entities: int) -> np.ndarray:
        if self._region_rows is None or self._region_rows.shape[0] != n_entities * self.active_regions.size:
            self._region_rows = np.tile(self.active_regions, n_entities)
        return self._region_rows


def jacobian_product(grad: np.ndarray, jac: np.ndarray) -> np.ndarray:
    """``(k, 7)``: each row's gradient ``grad`` ``(k, 3)`` (rows grouped by entity, in entity
    order) times its entity's translation Jacobian ``jac`` ``(E, 3, 7)``. numpy's product, as
    the reference computes it: the same rounding, to the bit."""
    n_e, k = jac.shape[0], grad.shape[0]
    return np.matmul(grad.reshape(n_e, k // n_e, 3), jac).reshape(k, jac.shape[-1])


@numba.njit(cache=True, nogil=True)
def human_rows_kernel(  # pragma: no cover - compiled; held to compute_rows_reference by the tests
    distance, d_safe, margin, direction, case, velocity, pose, active, eta, one_jacobian,
    use_zeta, min_scale, grad, h, scale, region_out, pose_out,
):
    """Per row of :meth:`HumanDistanceConstraint.compute_rows_reference`: the gradient of
    ``D`` w.r.t. the robot point (the row is ``-grad J``), ``h``, the scale and the pose, for
    every entity and active region (or each entity's most critical one)."""
    n_e = distance.shape[0]
    row = 0
    for e in range(n_e):
        n_rows = 1 if one_jacobian else active.shape[0]
        for i in range(n_rows):
            if one_jacobian:  # the active region of smallest margin (np.nanargmin: first of ties)
                r, best = -1, np.inf
                for a in active:
                    m = margin[e, a]
                    if not np.isnan(m) and (r < 0 or m < best):
                        r, best = a, m
                if r < 0:
                    raise ValueError("All-NaN slice encountered")
            else:
                r = active[i]
            d, ds = distance[e, r], d_safe[e, r]
            plane = case[e, r] == 2  # PLANE
            # Gradient of D w.r.t. the robot point: 2 (p - c) = 2 d u squared, u for the plane.
            f = 1.0 if plane else 2.0 * d
            gx, gy, gz = f * direction[e, r, 0], f * direction[e, r, 1], f * direction[e, r, 2]
            grad[row, 0], grad[row, 1], grad[row, 2] = gx, gy, gz
            hh = eta * ((d - ds) if plane else (d * d - ds * ds))
            if use_zeta:  # dD/dt = -grad . v_closest
                hh = hh - (gx * velocity[e, r, 0] + gy * velocity[e, r, 1] + gz * velocity[e, r, 2])
            h[row] = hh
            scale[row] = 1.0 if plane else 2.0 * max(d, min_scale)
            region_out[row] = r
            pose_out[row] = pose[e, r]
            row += 1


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
        self._names: dict[tuple[str, ...], tuple[tuple[str, ...], np.ndarray, np.ndarray]] = {}

    def compute_rows(self, positions: np.ndarray, entity_jacobians: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Rows for entity positions ``(E, 3)`` and translation Jacobians ``(E, 3, 7)``."""
        return -entity_jacobians[:, 2, :], self.eta * (positions[:, 2] - self.height)

    def names(self, entities: tuple[str, ...]) -> tuple[str, ...]:
        """``"floor:<entity>"`` per row."""
        return self._cached(entities)[0]

    def compute(self, state: TickState) -> Rows:
        g, h = self.compute_rows(state.positions, state.entity_jacobians)
        names, ones, no_pose = self._cached(state.entities)
        return Rows(g, h, names, ones, no_pose)

    def _cached(self, entities: tuple[str, ...]) -> tuple[tuple[str, ...], np.ndarray, np.ndarray]:
        """The names, scales and poses of the rows, the same every tick: built once."""
        cached = self._names.get(entities)
        if cached is None:
            n = len(entities)
            ones, no_pose = np.ones(n), np.full(n, -1)
            ones.setflags(write=False)
            no_pose.setflags(write=False)
            cached = self._names[entities] = (tuple(f"floor:{e}" for e in entities), ones, no_pose)
        return cached
