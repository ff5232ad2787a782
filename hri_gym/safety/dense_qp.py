"""A small dense QP solver in compiled code: Goldfarb and Idnani's dual active-set method.

Solves, with ``P`` positive definite::

    minimise    1/2 x^T P x + c^T x
    subject to  G x <= h,   lower <= x <= upper

The filter's problems are tiny (7 or 8 variables, 14 box bounds and a few rows), so a general
solver's per-call cost outweighs its arithmetic; this one is one compiled call, and compiled
code can call :func:`solve_dense` itself.

The method (D. Goldfarb and A. Idnani, "A numerically stable dual method for solving strictly
convex quadratic programs", Math. Programming 27, 1983): start at the unconstrained minimum
``-P^-1 c``; take the most violated constraint, step along the primal direction that keeps the
active constraints and the dual direction of their multipliers, and drop an active constraint
whose multiplier would turn negative before the new one holds. Each addition raises the dual
objective, so no active set repeats after a step that moves (``max_iter`` bounds the rest).
The active normals stay linearly independent (a constraint whose normal lies in their span is
added only after one is dropped), so every step solves with a positive definite matrix of at
most ``n`` by ``n`` (Cholesky). A violated constraint that no step can satisfy means the
problem is infeasible.

Statuses: :data:`SOLVED`, :data:`INFEASIBLE`, :data:`MAX_ITER`, :data:`NOT_CONVEX` (``P`` not
positive definite), :data:`NUMERICAL` (the active normals lost their independence in
rounding; not seen on the filter's problems) and :data:`NOT_FINITE` (a NaN or an infinite
cost). ``tests/test_safety_dense_qp.py`` holds the answers to daqp's. A constraint holds to
:data:`VIOLATION_TOL` (relative), where daqp accepts about 1e-6, so on rows scaled to 1e-8 the
two can report differently; on the filter's problems they report the same.
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["INFEASIBLE", "MAX_ITER", "NAMES", "NOT_CONVEX", "NOT_FINITE", "NUMERICAL", "SOLVED", "solve_dense"]

SOLVED, INFEASIBLE, MAX_ITER, NOT_CONVEX, NUMERICAL, NOT_FINITE = 0, 1, 2, 3, 4, 5
#: Each status's name (what ``QPSolution.raw_status`` reports).
NAMES = {SOLVED: "SOLVED", INFEASIBLE: "INFEASIBLE", MAX_ITER: "MAX_ITER", NOT_CONVEX: "NOT_CONVEX",
         NUMERICAL: "NUMERICAL", NOT_FINITE: "NOT_FINITE"}
#: A constraint counts as violated below ``-VIOLATION_TOL (1 + |b|)``; a direction as zero when
#: its curvature along the constraint is below ``ZERO_CURVATURE`` of the unconstrained one.
VIOLATION_TOL, ZERO_CURVATURE = 1e-11, 1e-12


@numba.njit(cache=True, nogil=True)
def _cholesky(a, out):  # pragma: no cover - compiled
    """Lower ``out`` with ``out out^T = a``; False when ``a`` is not positive definite."""
    n = a.shape[0]
    for i in range(n):
        for j in range(i + 1):
            s = a[i, j]
            for k in range(j):
                s -= out[i, k] * out[j, k]
            if i == j:
                if not s > 0.0:
                    return False
                out[i, i] = np.sqrt(s)
            else:
                out[i, j] = s / out[j, j]
        for j in range(i + 1, n):
            out[i, j] = 0.0
    return True


@numba.njit(cache=True, nogil=True)
def _chol_solve(low, b, out):  # pragma: no cover - compiled
    """``out = (low low^T)^-1 b``."""
    n = low.shape[0]
    for i in range(n):
        s = b[i]
        for k in range(i):
            s -= low[i, k] * out[k]
        out[i] = s / low[i, i]
    for i in range(n - 1, -1, -1):
        s = out[i]
        for k in range(i + 1, n):
            s -= low[k, i] * out[k]
        out[i] = s / low[i, i]


@numba.njit(cache=True, nogil=True)
def solve_dense(p, c, g, h, lower, upper, max_iter, x):  # pragma: no cover - compiled
    """The QP above into ``x``; returns ``(status, iterations)``.

    Shapes (not checked here, where a wrong one reads or writes out of bounds:
    :class:`~hri_gym.safety.qp.FilterProblem` checks them): ``p`` ``(n, n)``, ``c``, ``lower``,
    ``upper`` and ``x`` ``(n,)``, ``g`` ``(m, n)``, ``h`` ``(m,)``, all float64. ``P`` must be
    well conditioned (the start ``-P^-1 c`` loses what rounding cancels; the filter's has
    damping). Constraints are taken as ``a_i^T x >= b_i``: ``-G x >= -h``, ``x >= lower``,
    ``-x >= -upper``; ``b = -inf`` (an open side) is no constraint, ``b = +inf`` one that
    nothing satisfies, and a value that is not a number is :data:`NOT_FINITE`.
    """
    n, m = c.shape[0], h.shape[0]
    if not (np.isfinite(p).all() and np.isfinite(c).all() and np.isfinite(g).all()
            and not np.isnan(h).any() and not np.isnan(lower).any() and not np.isnan(upper).any()):
        return NOT_FINITE, 0
    n_con = m + 2 * n
    a = np.zeros((n_con, n))
    b = np.empty(n_con)
    for i in range(m):
        for j in range(n):
            a[i, j] = -g[i, j]
        b[i] = -h[i]
    for j in range(n):
        a[m + j, j], b[m + j] = 1.0, lower[j]
        a[m + n + j, j], b[m + n + j] = -1.0, -upper[j]
    low = np.empty((n, n))
    if not _cholesky(p, low):
        return NOT_CONVEX, 0
    p_inv = np.empty((n, n))  # columns: P^-1 e_j
    e, col = np.zeros(n), np.empty(n)
    for j in range(n):
        e[:] = 0.0
        e[j] = 1.0
        _chol_solve(low, e, col)
        p_inv[:, j] = col
    for i in range(n):
        s = 0.0
        for j in range(n):
            s -= p_inv[i, j] * c[j]
        x[i] = s
    active = np.empty(n, dtype=np.int64)  # indices into a, b
    u = np.empty(n + 1)  # their multipliers (u[q]: the constraint being added)
    is_active = np.zeros(n_con, dtype=np.bool_)
    v, z, y, r = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    mat, mat_low = np.empty((n, n)), np.empty((n, n))
    pn = np.empty((n, n))  # P^-1 a_j of the active constraints, as columns
    q = 0
    it = 0
    while True:
        # The most violated constraint (scaled by its size, so rows in m^2/s and m/s compare).
        worst, k_add = 0.0, -1
        for i in range(n_con):
            if is_active[i] or b[i] == -np.inf:
                continue
            if b[i] == np.inf:
                return INFEASIBLE, it
            s = -b[i]
            for j in range(n):
                s += a[i, j] * x[j]
            if s < -VIOLATION_TOL * (1.0 + abs(b[i])) and s / (1.0 + abs(b[i])) < worst:
                worst, k_add = s / (1.0 + abs(b[i])), i
        if k_add < 0:
            return SOLVED, it
        u[q] = 0.0
        while True:
            if it >= max_iter:
                return MAX_ITER, it
            it += 1
            for i in range(n):  # v = P^-1 a_p
                s = 0.0
                for j in range(n):
                    s += p_inv[i, j] * a[k_add, j]
                v[i] = s
            for i in range(n):
                z[i] = v[i]
            if q > 0:  # r = (N^T P^-1 N)^-1 N^T P^-1 a_p, z = v - P^-1 N r
                for i in range(q):
                    for j in range(q):
                        s = 0.0
                        for k in range(n):
                            s += a[active[i], k] * pn[k, j]
                        mat[i, j] = s
                    s = 0.0
                    for k in range(n):
                        s += a[active[i], k] * v[k]
                    y[i] = s
                if not _cholesky(mat[:q, :q], mat_low[:q, :q]):
                    return NUMERICAL, it  # dependent normals: cannot happen in exact arithmetic
                _chol_solve(mat_low[:q, :q], y[:q], r[:q])
                for k in range(n):
                    s = 0.0
                    for i in range(q):
                        s += pn[k, i] * r[i]
                    z[k] -= s
            curvature = 0.0
            full = 0.0
            for k in range(n):
                curvature += z[k] * a[k_add, k]
                full += v[k] * a[k_add, k]
            slack = -b[k_add]
            for k in range(n):
                slack += a[k_add, k] * x[k]
            # The partial step: the first active multiplier to reach zero.
            t1, drop = np.inf, -1
            for i in range(q):
                if r[i] > 0.0 and u[i] / r[i] < t1:
                    t1, drop = u[i] / r[i], i
            # With n normals active any other is in their span (only rounding says otherwise).
            independent = q < n and curvature > ZERO_CURVATURE * full
            t2 = -slack / curvature if independent else np.inf
            t = min(t1, t2)
            if t == np.inf:
                return INFEASIBLE, it
            for i in range(q):
                u[i] -= t * r[i]
            u[q] += t
            if t2 < np.inf:
                for k in range(n):
                    x[k] += t * z[k]
            if t == t2:  # the new constraint holds: it joins the active set
                active[q] = k_add
                is_active[k_add] = True
                for k in range(n):
                    pn[k, q] = v[k]
                q += 1
                break
            # Drop the active constraint whose multiplier reached zero (keep the order).
            is_active[active[drop]] = False
            for i in range(drop, q - 1):
                active[i] = active[i + 1]
                u[i] = u[i + 1]
                for k in range(n):
                    pn[k, i] = pn[k, i + 1]
            u[q - 1] = u[q]
            q -= 1
