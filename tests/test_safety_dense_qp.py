"""The compiled Goldfarb-Idnani solver (hri_gym/safety/dense_qp.py) against daqp, on random
QPs, degenerate ones and the filter's own, and its reports of what it could not solve."""

from __future__ import annotations

import numpy as np
import pytest

from hri_gym.safety.qp import FilterProblem, QPSolver

daqp = pytest.importorskip("daqp", reason="daqp is not installed")


def _random_problem(rng: np.random.Generator, n: int, m: int, feasible: bool) -> FilterProblem:
    a = rng.normal(size=(n, n))
    p = a @ a.T + 0.1 * np.eye(n)
    c = rng.normal(size=n) * 3
    g = rng.normal(size=(m, n))
    if rng.random() < 0.3 and m >= 2:  # a duplicated row and a scaled copy: dependent normals
        g[1] = g[0]
        g[-1] = 2.5 * g[0]
    inside = rng.uniform(-0.5, 0.5, n)
    h = g @ inside + (np.abs(rng.normal(size=m)) if feasible else -np.abs(rng.normal(size=m)))
    if not feasible and m >= 2:  # two rows that cannot hold together
        g[1], h[1] = -g[0], -h[0] - 1.0
    lower, upper = -np.ones(n), np.ones(n)
    if rng.random() < 0.2:
        lower[0] = upper[0] = inside[0]  # a joint held at one value
    return FilterProblem(P=p, c=c, G=g, h=h, lower=lower, upper=upper)


@pytest.mark.parametrize("seed", range(4))
def test_random_problems_match_daqp(seed: int) -> None:
    rng = np.random.default_rng(seed)
    solved = infeasible = 0
    for k in range(150):
        n, m = int(rng.integers(2, 10)), int(rng.integers(0, 14))
        problem = _random_problem(rng, n, m, feasible=k % 5 != 0)
        ours, ref = QPSolver("goldfarb_idnani").solve(problem), QPSolver("daqp").solve(problem)
        assert ours.status == ref.status, (k, ours.raw_status, ref.raw_status)
        if ref.found:
            solved += 1
            np.testing.assert_allclose(ours.x, ref.x, atol=1e-8)
            assert ours.violation <= 1e-9
        else:
            infeasible += 1
            assert np.isnan(ours.x).all()
    assert solved > 80 and infeasible > 10, (solved, infeasible)


def test_a_satisfied_problem_returns_the_unconstrained_minimum() -> None:
    p, c = np.diag([2.0, 4.0]), np.array([-2.0, 4.0])
    problem = FilterProblem(P=p, c=c, G=np.array([[1.0, 1.0]]), h=np.array([10.0]),
                            lower=np.full(2, -5.0), upper=np.full(2, 5.0))
    solution = QPSolver("goldfarb_idnani").solve(problem)
    np.testing.assert_allclose(solution.x, [1.0, -1.0], atol=1e-15)
    assert solution.status == "solved" and solution.iterations == 0


def test_a_violated_row_pushes_back_to_its_boundary() -> None:
    # min |x - (1, 1)|^2 with x0 + x1 <= 1: the projection (0.5, 0.5), row active
    problem = FilterProblem(P=2 * np.eye(2), c=np.array([-2.0, -2.0]), G=np.array([[1.0, 1.0]]), h=np.array([1.0]),
                            lower=np.full(2, -5.0), upper=np.full(2, 5.0))
    solution = QPSolver("goldfarb_idnani").solve(problem)
    np.testing.assert_allclose(solution.x, [0.5, 0.5], atol=1e-14)
    assert problem.n_active(solution.x) == 1


def test_what_it_cannot_solve_is_reported_not_guessed() -> None:
    box = dict(lower=np.full(2, -1.0), upper=np.full(2, 1.0))
    not_convex = FilterProblem(P=np.diag([1.0, -1.0]), c=np.zeros(2), G=np.zeros((0, 2)), h=np.zeros(0), **box)
    solution = QPSolver("goldfarb_idnani").solve(not_convex)
    assert not solution.found and solution.status == "failed" and solution.raw_status == "NOT_CONVEX"
    crowded = FilterProblem(P=np.eye(2), c=np.array([-10.0, -10.0]), G=np.array([[1.0, 2.0], [2.0, 1.0]]),
                            h=np.array([0.1, 0.1]), **box)
    capped = QPSolver("goldfarb_idnani", max_iter=1).solve(crowded)
    assert not capped.found and capped.status == "max_iter" and np.isnan(capped.x).all()
    assert QPSolver("goldfarb_idnani").solve(crowded).found


@pytest.mark.parametrize("seed", range(3))
def test_more_active_rows_than_variables_at_a_degenerate_vertex(seed: int) -> None:
    """Many rows through one vertex, the unconstrained minimum beyond it: more constraints hold
    with equality than there are variables (each one past n is in the span of the others)."""
    rng = np.random.default_rng(100 + seed)
    for _ in range(100):
        n = int(rng.integers(2, 8))
        vertex = rng.uniform(-0.5, 0.5, n)
        g = np.abs(rng.normal(size=(n + int(rng.integers(1, 6)), n)))  # all facing the minimum
        problem = FilterProblem(P=np.eye(n), c=-10.0 * np.ones(n), G=g, h=g @ vertex,
                                lower=-np.ones(n), upper=np.ones(n))
        ours, ref = QPSolver("goldfarb_idnani").solve(problem), QPSolver("daqp").solve(problem)
        assert ours.status == ref.status == "solved", (ours.raw_status, ref.raw_status)
        np.testing.assert_allclose(ours.x, ref.x, atol=1e-8)


def test_the_filter_in_closed_loop_runs_as_with_daqp() -> None:
    """StaticTarget with a person approaching, the filter relaxing most ticks: the joint
    trajectory with the compiled solver is daqp's (both exact; piqp's differs at its tolerance)."""
    import gymnasium as gym

    import hri_gym  # noqa: F401
    from hri_gym.humans.prediction import ConstantVelocityPredictor
    from hri_gym.policies import GoToTarget
    from hri_gym.safety import SafetyFilter

    runs, relaxed = {}, {}
    for backend in ("daqp", "goldfarb_idnani"):
        env = SafetyFilter(gym.make("hri_gym/StaticTarget-v0", human="approach_stay_leave"),
                           predictor=ConstantVelocityPredictor(sigma_rate=0.1), k_sigma=0.2, solver=backend)
        obs, info = env.reset(seed=0)
        policy, qs, relaxed[backend] = GoToTarget(), [], 0
        for _ in range(150):  # 7.5 s: the person comes close after about 5 s
            obs, _, _, _, info = env.step(policy(obs, info))
            qs.append(obs[:7].copy())
            relaxed[backend] += info["safety_filter"]["relaxed_ticks"]
        runs[backend] = np.array(qs)
        env.close()
    assert relaxed["daqp"] == relaxed["goldfarb_idnani"] > 0
    np.testing.assert_allclose(runs["goldfarb_idnani"], runs["daqp"], atol=1e-8)


def test_nearly_parallel_rows_are_not_taken_for_dependent_ones() -> None:
    # Two rows 9e-6 rad apart: the second is independent of the first and decides x1.
    problem = FilterProblem(P=np.eye(2), c=np.array([-10.0, -3.0]), G=np.array([[1.0, 0.0], [1.0, 9e-6]]),
                            h=np.array([1.0, 1.0 + 1e-5]), lower=np.full(2, -1e4), upper=np.full(2, 1e4))
    ours, ref = QPSolver("goldfarb_idnani").solve(problem), QPSolver("daqp").solve(problem)
    np.testing.assert_allclose(ours.x, ref.x, atol=1e-12)
    rng = np.random.default_rng(11)
    for _ in range(300):
        n = int(rng.integers(2, 6))
        g = rng.normal(size=(3, n))
        g[1] = g[0] + 10.0 ** rng.uniform(-7, -4) * rng.normal(size=n)  # a nearly parallel pair
        near = FilterProblem(P=np.eye(n), c=-5.0 * rng.normal(size=n), G=g, h=np.abs(rng.normal(size=3)),
                             lower=-10 * np.ones(n), upper=10 * np.ones(n))
        ours, ref = QPSolver("goldfarb_idnani").solve(near), QPSolver("daqp").solve(near)
        assert ours.status == ref.status == "solved"
        np.testing.assert_allclose(ours.x, ref.x, atol=1e-7)


def test_impossible_and_open_bounds() -> None:
    one = dict(P=np.eye(1), c=np.zeros(1), G=np.ones((1, 1)))
    box = dict(lower=-np.ones(1), upper=np.ones(1))
    never = FilterProblem(h=np.array([-np.inf]), **one, **box)  # x <= -inf
    assert QPSolver("goldfarb_idnani").solve(never).status == "infeasible" == QPSolver("daqp").solve(never).status
    open_row = FilterProblem(h=np.array([np.inf]), **one, lower=np.array([-np.inf]), upper=np.array([2.0]))
    solution = QPSolver("goldfarb_idnani").solve(open_row)
    assert solution.found and solution.x[0] == 0.0
    nan = FilterProblem(h=np.array([np.nan]), **one, **box)
    assert QPSolver("goldfarb_idnani").solve(nan).raw_status == "NOT_FINITE"
