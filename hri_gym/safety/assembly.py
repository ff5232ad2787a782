"""The tick's inequality rows ``G qd <= h`` in two compiled passes around one product.

:meth:`~hri_gym.safety.vfi.VFIController.build_problem` runs this for its default
constraints, the person's (:class:`~hri_gym.safety.constraints.HumanDistanceConstraint`) and
the floor's (:class:`~hri_gym.safety.constraints.FloorConstraint`), in that order, each row cut
to what the joint box reaches in ``on_infeasible="stop"`` mode (as the reference does after
assembling the problem). Per tick the
constraint classes, one by one, cost more in Python objects than in arithmetic;
:meth:`~hri_gym.safety.vfi.VFIController.build_problem_reference` still runs them, and
``tests/test_safety_kernels.py`` holds the two to the bit.

The person's rows' Jacobian product stays numpy's ``matmul`` between the passes: a compiled
loop rounds differently (numpy's product may fuse multiply and add), and these numbers reach
the solver and then the physics.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numba
import numpy as np

from hri_gym.geometry import CriticalPoints, SkeletonObstacle
from hri_gym.geometry.kernels import FLOAT_FIELDS, INT_FIELDS, critical_into, region_margin
from hri_gym.geometry.obstacle import critical_points
from hri_gym.humans.skeleton import REGIONS
from hri_gym.safety.constraints import (
    FloorConstraint,
    HumanDistanceConstraint,
    human_rows_kernel,
    jacobian_product,
)
from hri_gym.safety.qp import _n_active, _violation

if TYPE_CHECKING:
    from hri_gym.safety.guard import TickState

__all__ = ["TickRows", "default_rows"]

#: How far above what the box reaches a cut row's ``h`` is set (in the row's own units): the
#: best vertex of the box then holds the row despite the rounding of the product.
CAP_MARGIN = 1e-9


def default_rows(
    human: HumanDistanceConstraint, floor: FloorConstraint, state: TickState,
    lower: np.ndarray, upper: np.ndarray, cap: bool,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``G`` ``(m, 7)``, ``h``, ``scale``, ``pose`` ``(m,)`` (as :class:`Rows` defines them)
    and the region of each of the person's rows, for ``human`` then ``floor`` at ``state``;
    ``cap``: each row cut to the joint box ``[lower, upper]`` (rad/s)."""
    critical, jac = state.critical, state.entity_jacobians
    n_e, n_j = jac.shape[0], jac.shape[-1]
    k = human.n_rows(n_e)
    m = k + n_e
    grad, h, scale = np.empty((k, 3)), np.empty(m), np.empty(m)
    region, pose = np.empty(k, dtype=np.int64), np.empty(m, dtype=np.int64)
    _rows_pass(
        critical.distance, critical.d_safe, critical.margin, critical.direction, critical.case,
        critical.velocity, critical.pose, human.active_regions, human.eta_d, human.one_jacobian, human.use_zeta,
        human.MIN_SCALE_DISTANCE, state.positions, floor.height, floor.eta, grad, h, scale, region, pose,
    )
    product = jacobian_product(grad, jac)
    g = np.empty((m, n_j))
    _finish_pass(product, jac, lower, upper, cap, g, h)
    return g, h, scale, pose, region


@numba.njit(cache=True, nogil=True)
def _rows_pass(  # pragma: no cover - compiled; held to build_problem_reference by the tests
    distance, d_safe, margin, direction, case, velocity, pose, active, eta, one_jacobian, use_zeta,
    min_scale, positions, floor_height, floor_eta, grad, h, scale, region, pose_out,
):
    """The person's rows' gradients, ``h``, scale and pose (:func:`human_rows_kernel`) in
    the first ``k``, then the floor's ``h`` (scale 1, no pose) per entity."""
    k = grad.shape[0]
    human_rows_kernel(
        distance, d_safe, margin, direction, case, velocity, pose, active, eta, one_jacobian,
        use_zeta, min_scale, grad, h[:k], scale[:k], region, pose_out[:k],
    )
    for e in range(positions.shape[0]):
        h[k + e] = floor_eta * (positions[e, 2] - floor_height)
        scale[k + e] = 1.0
        pose_out[k + e] = -1


@numba.njit(cache=True, nogil=True)
def _finish_pass(product, jac, lower, upper, cap, g, h):  # pragma: no cover - compiled
    """``g``: the person's rows ``-product``, then the floor's ``-J_z``; with ``cap``, each
    ``h`` below what the box reaches (``sum_j min(g_j lower_j, g_j upper_j)``, summed from 0
    in order: numpy's order for fewer than 8 joints, as the Panda's 7) raised to it plus
    :data:`CAP_MARGIN`."""
    k, n_j = product.shape
    for i in range(k):
        for j in range(n_j):
            g[i, j] = -product[i, j]
    for e in range(jac.shape[0]):
        for j in range(n_j):
            g[k + e, j] = -jac[e, 2, j]
    if not cap:
        return
    for i in range(g.shape[0]):
        reach = 0.0
        for j in range(n_j):
            reach += min(g[i, j] * lower[j], g[i, j] * upper[j])
        if h[i] < reach:
            h[i] = reach + CAP_MARGIN


class TickRows:
    """:func:`default_rows` assembled with the person's query: one compiled pass from the
    robot points to the rows' gradients (query, report margin, rows), numpy's product, one
    compiled pass to ``G``, ``h`` and the nominal's violation. The same numbers as
    :meth:`~hri_gym.safety.guard.GuardedController._query` then :func:`default_rows`, to the
    bit (``tests/test_safety_kernels.py``), for an obstacle without velocities.

    The query's outputs live in buffers of this object: the :class:`CriticalPoints` it returns
    is refreshed at every tick, as the guard's state is.
    """

    def __init__(self, human: HumanDistanceConstraint, floor: FloorConstraint, n_entities: int) -> None:
        self.human, self.floor = human, floor
        self.n_entities = n_entities
        self.k = human.n_rows(n_entities)
        self._floats = np.empty((n_entities, len(REGIONS), FLOAT_FIELDS))
        self._ints = np.empty((n_entities, len(REGIONS), INT_FIELDS), dtype=np.int64)
        self._zero = np.zeros((n_entities, len(REGIONS), 3))  # the closest places' velocity
        self._zero.setflags(write=False)
        self._critical: CriticalPoints | None = None
        self._missing: np.ndarray | None = None
        self.ready = False  # rows assembled for the guard's current state, not yet used

    def locate(self, obstacle: SkeletonObstacle, positions: np.ndarray, active: np.ndarray, margin: np.ndarray) -> CriticalPoints:
        """The query at ``positions`` ``(E, 3)`` (``margin`` ``(3,)``: the report's, per region
        over ``active`` ones) and the rows' first pass."""
        human, floor, k = self.human, self.floor, self.k
        m = k + self.n_entities
        self.grad, self.h, self.scale = np.empty((k, 3)), np.empty(m), np.empty(m)
        self.region, self.pose = np.empty(k, dtype=np.int64), np.empty(m, dtype=np.int64)
        _located_rows(
            positions, *obstacle.kernel_arrays, self._floats, self._ints, self._zero, active, margin,
            human.active_regions, human.eta_d, human.one_jacobian, human.MIN_SCALE_DISTANCE, floor.height,
            floor.eta, self.grad, self.h, self.scale, self.region, self.pose,
        )
        if self._critical is None or self._missing is not obstacle.missing:
            self._critical = critical_points(self._floats, self._ints, self._zero, obstacle.missing)
            self._missing = obstacle.missing
        self.ready = True
        return self._critical

    def finish(
        self, jac: np.ndarray, lower: np.ndarray, upper: np.ndarray, cap: bool, nominal: np.ndarray,
    ) -> tuple[float, int]:
        """``G`` (into :attr:`g`) and the final ``h`` for entity Jacobians ``jac`` ``(E, 3, 7)``
        and the joint box; the nominal's largest violation (as :meth:`FilterProblem.violation`)
        and its rows at their bound (as :meth:`FilterProblem.n_active`)."""
        n_e, k = self.n_entities, self.k
        product = jacobian_product(self.grad, jac)
        self.g = np.empty((k + n_e, jac.shape[-1]))
        violation, active = _finished_rows(product, jac, lower, upper, cap, self.g, self.h, nominal)
        return float(violation), int(active)


@numba.njit(cache=True, nogil=True)
def _located_rows(  # pragma: no cover - compiled; held to the guard's query and default_rows
    points, a, u, inv_uu, zero_len, ds_a, ds_slope, slot_pose, tri_p0, tri_n, tri_m1, tri_m2, tri_ds, tri_pose,
    floats, ints, zero, region_active, margin_out, active, eta, one_jacobian, min_scale, floor_height,
    floor_eta, grad, h, scale, region, pose,
):
    """``critical_into``, ``region_margin`` and ``_rows_pass`` (no person velocity) in one call."""
    critical_into(
        points, a, u, inv_uu, zero_len, ds_a, ds_slope, slot_pose, tri_p0, tri_n, tri_m1, tri_m2, tri_ds,
        tri_pose, floats, ints,
    )
    region_margin(floats[..., 0], region_active, margin_out)
    _rows_pass(
        floats[..., 1], floats[..., 2], floats[..., 0], floats[..., 7:10], ints[..., 0], zero, ints[..., 1],
        active, eta, one_jacobian, False, min_scale, points, floor_height, floor_eta, grad, h, scale, region, pose,
    )


@numba.njit(cache=True, nogil=True)
def _finished_rows(product, jac, lower, upper, cap, g, h, nominal):  # pragma: no cover - compiled
    """``_finish_pass``, then ``_violation`` and ``_n_active`` (tolerance 1e-6) of ``nominal``."""
    _finish_pass(product, jac, lower, upper, cap, g, h)
    return _violation(g, h, lower, upper, nominal), _n_active(g, h, nominal, 1e-6)
