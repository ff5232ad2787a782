"""The relaxed problem: what the filter sends when the hard QP has no solution.

The robot's own limits (the box: velocity, acceleration and range) stay hard; the inequality
rows (person and floor), scaled to m/s by their ``row_scale`` (``r_i(x) = (G_i x - h_i) /
scale_i``, how much faster the entity approaches a zone's boundary than its row allows), get
slacks. Two stages, the worst violation first:

1. ``min t`` s.t. ``r_i(x) <= t`` and ``r_i(x) <= c_i`` for every row, ``t >= 0``, x in the
   box; ``c_i = max(0, r_i(x_stop))`` with ``x_stop`` the stop command. The cap makes the
   command approach no zone faster than stopping would, row by row (so it is never closer to
   the person after the tick than the stop would leave it), and keeps ``x_stop`` feasible:
   the stage always has a solution.
2. ``min 1/2 x^T P x + c^T x + rho sum s_i^2`` s.t. ``r_i(x) <= s_i``,
   ``0 <= s_i <= min(t*, c_i) + tol``, x in the box: the closest command to the nominal
   (the hard problem's own cost) that keeps every violation within the first stage's.

When ``t*`` is within ``tol`` of 0 the hard problem was feasible (the solver had failed on
it) and the second stage's solution is a solution of the hard problem.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hri_gym.constants import DEFAULT_BACKEND
from hri_gym.safety.qp import FilterProblem, QPSolver, stop_command

#: Weight of the squared slacks (per (m/s)^2) against the nominal-tracking cost.
SLACK_WEIGHT = 1e4
#: Weight of the cost in stage 1, which only picks among the minimisers of the worst violation.
STAGE1_COST_WEIGHT = 1e-4
#: Slack (m/s) below which a row counts as kept.
SLACK_TOLERANCE = 1e-6


@dataclass(frozen=True)
class RelaxedSolution:
    """What the relaxed problem gave.

    Attributes:
        found: both stages solved (or stage 1 did and its point is used).
        x: ``(n,)`` the command (NaN when not found).
        slack: ``(m,)`` each row's violation at ``x`` (m/s, >= 0).
        worst: the smallest worst violation ``t*`` (m/s).
        feasible: ``worst <= SLACK_TOLERANCE``: the hard problem had a solution after all.
        solve_time: wall time of both stages (s).
    """

    found: bool
    x: np.ndarray
    slack: np.ndarray
    worst: float
    feasible: bool
    solve_time: float


class Relaxation:
    """Solves the relaxed problem of a :class:`~hri_gym.safety.qp.FilterProblem`.

    Args:
        backend: the QP backend for both stages (see :class:`~hri_gym.safety.qp.QPSolver`).
    """

    def __init__(self, backend: str = DEFAULT_BACKEND) -> None:
        self.backend = backend
        self.reset()

    def reset(self) -> None:
        """Fresh solvers (a new episode must not depend on the last one's solver state)."""
        self._worst = QPSolver(self.backend, max_iter=200)
        self._closest = QPSolver(self.backend, max_iter=200)

    def solve(self, problem: FilterProblem) -> RelaxedSolution:
        n, m = problem.c.shape[0], problem.h.shape[0]
        g = problem.G / problem.row_scale[:, None]
        h = problem.h / problem.row_scale
        x_stop = stop_command(problem.lower, problem.upper)
        cap = np.maximum(g @ x_stop - h, 0.0)
        t_max = float(cap.max(initial=0.0))
        # Stage 1: z = (x, t).
        p1 = np.zeros((n + 1, n + 1))
        p1[:n, :n] = STAGE1_COST_WEIGHT * problem.P
        p1[n, n] = STAGE1_COST_WEIGHT
        c1 = np.concatenate((STAGE1_COST_WEIGHT * problem.c, [1.0]))
        g1 = np.block([[g, -np.ones((m, 1))], [g, np.zeros((m, 1))]])
        h1 = np.concatenate((h, h + cap))
        stage1 = FilterProblem(
            P=p1, c=c1, G=g1, h=h1,
            lower=np.append(problem.lower, 0.0), upper=np.append(problem.upper, t_max + 1.0),
        )
        first = self._worst.solve(stage1)
        elapsed = first.solve_time
        if not first.found:
            return RelaxedSolution(False, np.full(n, np.nan), np.full(m, np.nan), np.nan, False, elapsed)
        x1 = first.x[:n]
        worst = float(max(first.x[n], (g @ x1 - h).max(initial=0.0), 0.0))
        # Stage 2: z = (x, s).
        p2 = np.zeros((n + m, n + m))
        p2[:n, :n] = problem.P
        p2[n:, n:] = 2.0 * SLACK_WEIGHT * np.eye(m)
        c2 = np.concatenate((problem.c, np.zeros(m)))
        g2 = np.hstack((g, -np.eye(m)))
        s_max = np.minimum(worst, cap) + SLACK_TOLERANCE
        stage2 = FilterProblem(
            P=p2, c=c2, G=g2, h=h,
            lower=np.concatenate((problem.lower, np.zeros(m))),
            upper=np.concatenate((problem.upper, s_max)),
        )
        second = self._closest.solve(stage2)
        elapsed += second.solve_time
        x = second.x[:n] if second.found else x1
        slack = np.maximum(g @ x - h, 0.0)
        return RelaxedSolution(True, x, slack, worst, worst <= SLACK_TOLERANCE, elapsed)
