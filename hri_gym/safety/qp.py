"""The filter's quadratic program: its data, a reusable piqp solver, and the typed solution."""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class FilterProblem:
    """``min 1/2 x^T P x + c^T x`` s.t. ``G x <= h``, ``lower <= x <= upper`` (x = qd, rad/s).

    Attributes:
        P: ``(n, n)`` positive definite cost matrix.
        c: ``(n,)`` cost vector.
        G: ``(m, n)`` inequality rows (VFI rows; the joint limits are the box).
        h: ``(m,)``.
        lower, upper: ``(n,)`` joint velocity bounds (velocity, range and acceleration limits).
        row_names: ``(m,)`` what each row is (``"human:<entity>:<region>"``, ``"floor:<entity>"``).

    ``P`` is symmetric, so its C-ordered array is also the column-major one the solver reads.
    """

    P: np.ndarray
    c: np.ndarray
    G: np.ndarray
    h: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    row_names: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        n = self.c.shape[0]
        if self.P.shape != (n, n) or self.G.shape[1:] != (n,) or self.h.shape != self.G.shape[:1]:
            raise ValueError(
                f"inconsistent QP shapes: P {self.P.shape}, c {self.c.shape}, G {self.G.shape}, h {self.h.shape}"
            )
        if self.lower.shape != (n,) or self.upper.shape != (n,):
            raise ValueError("lower and upper must match the number of variables")

    def violation(self, x: np.ndarray) -> float:
        """Largest constraint violation of ``x`` (0 when feasible)."""
        worst = max((self.G @ x - self.h).max(initial=0.0), (self.lower - x).max(), (x - self.upper).max())
        return max(float(worst), 0.0)

    def active(self, x: np.ndarray, tol: float = 1e-6) -> np.ndarray:
        """``(m,)`` True for rows that hold with equality at ``x``."""
        return np.abs(self.G @ x - self.h) <= tol * (1.0 + np.abs(self.h))


@dataclass(frozen=True)
class QPSolution:
    """What a solve gave.

    Attributes:
        found: True when the solver reports a solution and it satisfies every constraint
            within ``tolerance``.
        x: ``(n,)`` the solution (NaN when not found: never use garbage from a failed solve).
        status: the solver's status name.
        solve_time: wall time of the solve (s).
        iterations: solver iterations.
        violation: largest constraint violation of the returned point (m/s-scale units).
    """

    found: bool
    x: np.ndarray
    status: str
    solve_time: float
    iterations: int
    violation: float


class QPSolver:
    """One piqp dense solver reused across ticks: set up on the first problem (or when the
    number of rows changes), updated in place afterwards.

    Args:
        tolerance: feasibility accepted on the returned point.
        max_iter: iteration limit; reaching it counts as a failed (timed-out) solve.
    """

    def __init__(self, tolerance: float = 1e-6, max_iter: int = 40) -> None:
        self.tolerance = float(tolerance)
        self.max_iter = int(max_iter)
        self._solver = None
        self._shape: tuple[int, int] | None = None

    def _setup(self, problem: FilterProblem) -> None:
        import piqp

        solver = piqp.DenseSolver()
        solver.settings.max_iter = self.max_iter
        solver.settings.eps_abs = 1e-8
        solver.settings.eps_rel = 1e-9
        solver.settings.preconditioner_reuse_on_update = True
        solver.settings.verbose = False
        self._h_l = np.full(problem.h.shape, -np.inf)
        solver.setup(
            problem.P, problem.c, None, None, np.asfortranarray(problem.G),
            self._h_l, problem.h, problem.lower, problem.upper,
        )
        self._solver = solver
        self._solved_status = piqp.PIQP_SOLVED
        self._shape = problem.G.shape

    def solve(self, problem: FilterProblem) -> QPSolution:
        start = time.perf_counter()
        if self._solver is None or self._shape != problem.G.shape:
            self._setup(problem)
        else:
            self._solver.update(
                P=problem.P, c=problem.c, G=np.asfortranarray(problem.G),
                h_u=problem.h, x_l=problem.lower, x_u=problem.upper,
            )
        assert self._solver is not None
        status = self._solver.solve()
        elapsed = time.perf_counter() - start
        result = self._solver.result
        x = np.array(result.x, dtype=float)
        if status == self._solved_status and np.isfinite(x).all():
            violation = problem.violation(x)
        else:
            violation = float("inf")
        found = violation <= self.tolerance
        return QPSolution(
            found=found,
            x=x if found else np.full_like(x, np.nan),
            status=status.name,
            solve_time=elapsed,
            iterations=int(result.info.iter),
            violation=violation,
        )


def stop_command(bounds_lower: np.ndarray, bounds_upper: np.ndarray) -> np.ndarray:
    """The stop problem (thesis 5.3.2): ``min ||qd||^2`` within the joint bounds.

    The bounds are separable, so its solution is the projection of zero onto the box: each
    joint decelerates as fast as its acceleration limit allows, and a joint past a range limit
    moves back. The caller passes consistent bounds (``VFIFilter.bounds`` clips the range
    interval into the velocity and acceleration box).
    """
    return np.minimum(np.maximum(0.0, bounds_lower), bounds_upper)
