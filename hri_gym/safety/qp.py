"""The filter's quadratic program: its data, three interchangeable solvers, the typed solution.

Backends (``QPSolver(backend=...)``): ``"piqp"`` (interior point, one dense solver reused
across ticks with ``update()``), ``"daqp"`` (dual active set, exact on small dense problems)
and ``"goldfarb_idnani"`` (dual active set in compiled code, :mod:`hri_gym.safety.dense_qp`:
no library call, and compiled code can call it; the default,
:data:`~hri_gym.constants.DEFAULT_BACKEND`). All report the same way:
:attr:`QPSolution.status` is one of ``"solved"``, ``"infeasible"``, ``"max_iter"`` or
``"failed"``, the backend's own status in ``raw_status``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import ClassVar

import numba
import numpy as np

from hri_gym.constants import DEFAULT_BACKEND
from hri_gym.safety import dense_qp

#: The QP backends :class:`QPSolver` can use.
BACKENDS = ("piqp", "daqp", "goldfarb_idnani")

SOLVED = "solved"
INFEASIBLE = "infeasible"
MAX_ITER = "max_iter"
FAILED = "failed"


@dataclass(frozen=True)
class FilterProblem:
    """The QP of one control tick (thesis eq. 5.13), with x = qd (rad/s)::

        minimise    1/2 x^T P x + c^T x
        subject to  G x <= h                 (VFI rows: person and floor)
                    lower <= x <= upper      (velocity, acceleration and range limits)

    Attributes:
        P: ``(n, n)`` positive definite cost matrix.
        c: ``(n,)`` cost vector.
        G: ``(m, n)`` inequality rows.
        h: ``(m,)``.
        lower, upper: ``(n,)`` joint velocity bounds.
        row_names: ``(m,)`` what each row is (``"human:<entity>:<region>"``, ``"floor:<entity>"``).
        row_scale: ``(m,)`` > 0, ``row / row_scale`` is in m/s (see
            :class:`~hri_gym.safety.constraints.Rows`); ones by default.
        row_pose: ``(m,)`` the person's pose each row comes from (-1: not the person).

    ``P`` is symmetric, so its C-ordered array is also the column-major one the solver reads.
    """

    P: np.ndarray
    c: np.ndarray
    G: np.ndarray
    h: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    row_names: tuple[str, ...] = ()
    row_scale: np.ndarray = field(default_factory=lambda: np.ones(0))
    row_pose: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))

    def __post_init__(self) -> None:
        n, m = self.c.shape[0], self.h.shape[0]
        if self.P.shape != (n, n) or self.G.shape[1:] != (n,) or self.h.shape != self.G.shape[:1]:
            raise ValueError(
                f"inconsistent QP shapes: P {self.P.shape}, c {self.c.shape}, G {self.G.shape}, h {self.h.shape}"
            )
        if self.lower.shape != (n,) or self.upper.shape != (n,):
            raise ValueError("lower and upper must match the number of variables")
        if self.row_scale.shape != (m,):
            object.__setattr__(self, "row_scale", np.ones(m))
        if self.row_pose.shape != (m,):
            object.__setattr__(self, "row_pose", np.full(m, -1))

    def violation(self, x: np.ndarray) -> float:
        """Largest constraint violation of ``x`` (0 when feasible; NaN when ``x`` or the
        problem has a NaN), in one compiled pass (:meth:`violation_reference` in numpy)."""
        return float(_violation(self.G, self.h, self.lower, self.upper, self._point(x)))

    def violation_reference(self, x: np.ndarray) -> float:
        """:meth:`violation` in numpy (the tests hold the compiled pass to it)."""
        return float(np.concatenate((self.G @ x - self.h, self.lower - x, x - self.upper)).max(initial=0.0))

    def active(self, x: np.ndarray, tol: float = 1e-6) -> np.ndarray:
        """``(m,)`` True for rows that hold with equality at ``x``."""
        return np.abs(self.G @ x - self.h) <= tol * (1.0 + np.abs(self.h))

    def n_active(self, x: np.ndarray, tol: float = 1e-6) -> int:
        """How many rows hold with equality at ``x`` (``active(x).sum()`` in one compiled pass)."""
        return int(_n_active(self.G, self.h, self._point(x), tol))

    def _point(self, x: np.ndarray) -> np.ndarray:
        """``x`` as the compiled passes read it (they do not check bounds: this does)."""
        point = np.asarray(x, dtype=float)
        if point.shape != self.c.shape:
            raise ValueError(f"x must have shape {self.c.shape} (one value per variable); got {point.shape}")
        return point


@numba.njit(cache=True, nogil=True)
def _violation(g, h, lower, upper, x):  # pragma: no cover - compiled; held to violation_reference
    worst = 0.0
    for i in range(g.shape[0]):
        s = 0.0
        for j in range(x.shape[0]):
            s += g[i, j] * x[j]
        d = s - h[i]
        if np.isnan(d):
            return np.nan
        worst = max(worst, d)
    for j in range(x.shape[0]):
        below, above = lower[j] - x[j], x[j] - upper[j]
        if np.isnan(below) or np.isnan(above):
            return np.nan
        worst = max(worst, below, above)
    return worst


@numba.njit(cache=True, nogil=True)
def _n_active(g, h, x, tol):  # pragma: no cover - compiled; held to active().sum()
    n = 0
    for i in range(g.shape[0]):
        s = 0.0
        for j in range(x.shape[0]):
            s += g[i, j] * x[j]
        if abs(s - h[i]) <= tol * (1.0 + abs(h[i])):
            n += 1
    return n


@dataclass(frozen=True)
class QPSolution:
    """What a solve gave.

    Attributes:
        found: True when the solver reports a solution and it satisfies every constraint
            within the solver's ``tolerance``.
        x: ``(n,)`` the solution (NaN when not found: never use garbage from a failed solve).
        status: ``"solved"``, ``"infeasible"``, ``"max_iter"`` or ``"failed"``, the same
            for every backend.
        raw_status: the backend's own status name.
        solve_time: wall time of the solve (s).
        iterations: solver iterations.
        violation: largest constraint violation of the returned point (units of the rows).
    """

    found: bool
    x: np.ndarray
    status: str
    raw_status: str
    solve_time: float
    iterations: int
    violation: float


class _Piqp:
    """piqp's dense interior-point solver, set up on the first problem (or when the number of
    rows changes) and updated in place afterwards."""

    def __init__(self, max_iter: int) -> None:
        self.max_iter = max_iter
        self._solver = None
        self._shape: tuple[int, int] | None = None

    def _setup(self, p: np.ndarray, c: np.ndarray, g: np.ndarray, h: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> None:
        import piqp

        solver = piqp.DenseSolver()
        solver.settings.max_iter = self.max_iter
        solver.settings.eps_abs = 1e-8
        solver.settings.eps_rel = 1e-9
        solver.settings.preconditioner_reuse_on_update = True
        solver.settings.verbose = False
        solver.setup(p, c, None, None, np.asfortranarray(g), np.full(h.shape, -np.inf), h, lower, upper)
        self._solver = solver
        self._shape = g.shape
        self._statuses = {
            piqp.PIQP_SOLVED: SOLVED, piqp.PIQP_PRIMAL_INFEASIBLE: INFEASIBLE,
            piqp.PIQP_DUAL_INFEASIBLE: INFEASIBLE, piqp.PIQP_MAX_ITER_REACHED: MAX_ITER,
        }

    def solve(
        self, p: np.ndarray, c: np.ndarray, g: np.ndarray, h: np.ndarray, lower: np.ndarray, upper: np.ndarray,
    ) -> tuple[np.ndarray, str, str, int]:
        if self._solver is None or self._shape != g.shape:
            self._setup(p, c, g, h, lower, upper)
        else:
            self._solver.update(P=p, c=c, G=np.asfortranarray(g), h_u=h, x_l=lower, x_u=upper)
        assert self._solver is not None
        status = self._solver.solve()
        result = self._solver.result
        return np.array(result.x, dtype=float), self._statuses.get(status, FAILED), status.name, int(result.info.iter)


class _Daqp:
    """daqp's dual active-set solver (exact on small dense problems; no state across ticks)."""

    # daqp's exit flags (see its documentation).
    _FLAGS: ClassVar[dict[int, str]] = {1: SOLVED, 2: SOLVED, -1: INFEASIBLE, -3: MAX_ITER}
    _NAMES: ClassVar[dict[int, str]] = {
        1: "OPTIMAL", 2: "SOFT_OPTIMAL", -1: "INFEASIBLE", -2: "CYCLING", -3: "ITERLIMIT",
        -4: "NONCONVEX", -5: "OVERDETERMINED_INITIAL",
    }

    def __init__(self, max_iter: int) -> None:
        import daqp

        self.max_iter = max_iter
        self._daqp = daqp

    def solve(
        self, p: np.ndarray, c: np.ndarray, g: np.ndarray, h: np.ndarray, lower: np.ndarray, upper: np.ndarray,
    ) -> tuple[np.ndarray, str, str, int]:
        n, m = c.shape[0], h.shape[0]
        x, _, flag, info = self._daqp.solve(
            np.ascontiguousarray(p), c, np.ascontiguousarray(g), np.concatenate((upper, h)),
            np.concatenate((lower, np.full(m, -1e30))), np.zeros(n + m, dtype=np.int32),
            iter_limit=self.max_iter,  # a fresh sense: daqp may mark it
        )
        return (
            np.asarray(x, dtype=float), self._FLAGS.get(flag, FAILED), self._NAMES.get(flag, f"FLAG_{flag}"),
            int(info["iterations"]),
        )


class QPSolver:
    """Solves :class:`FilterProblem` with one backend.

    Args:
        backend: ``"piqp"``, ``"daqp"`` or ``"goldfarb_idnani"`` (:data:`~hri_gym.constants.DEFAULT_BACKEND`).
        tolerance: largest constraint violation accepted on the returned point.
        max_iter: iteration limit; ``None`` for the backend's own (piqp 40, the active-set
            ones 1000).
            Reaching it is status ``"max_iter"``.

    A solver keeps the backend's state between calls (piqp's factorisation), so make one per
    problem stream and a new one for a new episode: results then never depend on what was
    solved before.
    """

    def __init__(self, backend: str = DEFAULT_BACKEND, tolerance: float = 1e-6, max_iter: int | None = None) -> None:
        if backend not in BACKENDS:
            raise ValueError(f"unknown QP backend {backend!r}; choose from {', '.join(BACKENDS)}")
        self.backend = backend
        self.tolerance = float(tolerance)
        self.max_iter = int(max_iter if max_iter is not None else (40 if backend == "piqp" else 1000))
        self._impl: _Piqp | _Daqp | _GoldfarbIdnani = (
            _Piqp(self.max_iter) if backend == "piqp"
            else _Daqp(self.max_iter) if backend == "daqp" else _GoldfarbIdnani(self.max_iter)
        )

    def solve(self, problem: FilterProblem) -> QPSolution:
        return self.solve_arrays(problem.P, problem.c, problem.G, problem.h, problem.lower, problem.upper)

    def solve_arrays(
        self, p: np.ndarray, c: np.ndarray, g: np.ndarray, h: np.ndarray, lower: np.ndarray, upper: np.ndarray,
    ) -> QPSolution:
        """:meth:`solve` on the problem's arrays (as :class:`FilterProblem` names and shapes
        them, unchecked: a control tick that built them skips the problem object)."""
        start = time.perf_counter()
        x, status, raw, iterations = self._impl.solve(p, c, g, h, lower, upper)
        elapsed = time.perf_counter() - start
        # The compiled pass is NaN for a point that is not finite (and inf for an infinite one).
        violation = float(_violation(g, h, lower, upper, x)) if status == SOLVED else math.inf
        if math.isnan(violation):
            violation = math.inf
        found = violation <= self.tolerance
        if status == SOLVED and not found:
            status = FAILED
        return QPSolution(
            found=found,
            x=x if found else np.full_like(x, np.nan),
            status=status,
            raw_status=raw,
            solve_time=elapsed,
            iterations=iterations,
            violation=violation,
        )


class _GoldfarbIdnani:
    """The compiled dual active-set solver of :mod:`hri_gym.safety.dense_qp` (exact on small
    dense problems; no state across ticks)."""

    # The solver's own statuses as this module's; every other one is a failure.
    _STATUSES: ClassVar[dict[int, str]] = {
        dense_qp.SOLVED: SOLVED, dense_qp.INFEASIBLE: INFEASIBLE, dense_qp.MAX_ITER: MAX_ITER,
    }

    def __init__(self, max_iter: int) -> None:
        self.max_iter = max_iter

    def solve(
        self, p: np.ndarray, c: np.ndarray, g: np.ndarray, h: np.ndarray, lower: np.ndarray, upper: np.ndarray,
    ) -> tuple[np.ndarray, str, str, int]:
        x = np.empty(c.shape[0])
        code, iterations = dense_qp.solve_dense(p, c, g, h, lower, upper, self.max_iter, x)
        return x, self._STATUSES.get(int(code), FAILED), dense_qp.NAMES[int(code)], int(iterations)


def stop_command(bounds_lower: np.ndarray, bounds_upper: np.ndarray) -> np.ndarray:
    """The stop problem (thesis 5.3.2): ``min ||qd||^2`` within the joint bounds.

    The bounds are separable, so its solution is the projection of zero onto the box: each
    joint decelerates as fast as its acceleration limit allows, and a joint past a range limit
    moves back. The caller passes consistent bounds (``GuardedController.bounds`` clips the
    range interval into the velocity and acceleration box).
    """
    return np.minimum(np.maximum(0.0, bounds_lower), bounds_upper)
