"""SafetyMetrics' episode summary: the fields a rollout's record carries."""

import numpy as np
from people import STANDING

from hri_gym.constants import DEFAULT_D_SAFE, REGIONS
from hri_gym.metrics import SafetyMetrics


def test_the_summary_counts_violations_and_cost() -> None:
    metrics = SafetyMetrics(entities=("ee",), d_safe=DEFAULT_D_SAFE)
    metrics.reset()
    far = STANDING[0] + np.array([3.0, 0.0, 0.0])
    near = STANDING[0] + np.array([0.3, 0.0, 0.0])  # 0.3 m from the torso: inside its 0.5 m
    for k, point in enumerate((far, near, far, far)):
        metrics.update(point[None], STANDING, collision=False, time=0.02 * k)
    s = metrics.summary()
    assert s.steps == 4
    assert s.cost_rate == 0.25
    assert s.collision_steps == 0
    assert set(s.max_violation) == set(REGIONS)
    assert 0.15 < s.max_violation["torso"] <= 0.2 + 1e-12
    assert s.time_unsafe["torso"] > 0 and s.time_unsafe_deep["torso"] > 0


def test_accumulate_matches_reference() -> None:
    from hri_gym.constants import DEEP
    from hri_gym.metrics import _accumulate, _accumulate_reference

    rng = np.random.default_rng(5)
    d_safe = np.array([0.3, 0.2, 0.0])
    state_a = [np.full(3, np.inf), np.zeros(3, dtype=int), np.zeros(3, dtype=int), np.zeros(3)]
    state_b = [x.copy() for x in state_a]
    for i in range(2000):
        per_entity = rng.uniform(-0.1, 0.6, (1 + i % 3, 3))
        if i % 17 == 0:
            per_entity[0, i % 3] = np.nan  # a missing region
        dist, unsafe = np.empty(3), np.empty(3)
        any_unsafe = _accumulate(per_entity, d_safe, DEEP, dist, unsafe, *state_a)
        ref_dist, ref_unsafe = _accumulate_reference(per_entity, d_safe, DEEP, *state_b)
        np.testing.assert_array_equal(dist, ref_dist)
        np.testing.assert_array_equal(unsafe, ref_unsafe)
        assert any_unsafe == bool(ref_unsafe.any())
        for a, b in zip(state_a, state_b, strict=True):
            np.testing.assert_array_equal(a, b)


def test_measure_matches_reference() -> None:
    """The compiled step (distances, the robot's own motion, bookkeeping) gives the numpy
    reference's numbers bit for bit: they are the benchmark's columns."""
    from hri_gym.constants import DEEP
    from hri_gym.metrics import _measure, _measure_reference

    rng = np.random.default_rng(6)
    d_safe = np.array([0.3, 0.2, 0.0])
    state_a = [np.full(3, np.inf), np.zeros(3, dtype=int), np.zeros(3, dtype=int), np.zeros(3)]
    state_b = [x.copy() for x in state_a]
    prev = None
    for i in range(1500):
        n = 1 + i % 3
        pts = rng.normal(0.3, 0.4, (n, 3))
        human = STANDING + rng.normal(0.0, 0.05, (9, 3))
        moved = prev is not None and len(prev) == n and i % 5 != 0
        dt = 0.02 * (1 + i % 4)
        out = [np.empty((n, 3)), np.empty(n), np.empty((n, 3)), np.empty(3), np.empty(3)]
        prev_in = prev if moved else pts
        any_unsafe = _measure(
            pts, prev_in, moved, dt if moved else 1.0, human, d_safe, DEEP, out[0], np.empty((n, 3)),
            out[1], out[2], out[3], out[4], *state_a,
        )
        expected = _measure_reference(pts, prev_in, 0.0, dt, moved, human, d_safe, DEEP, *state_b)
        for got, ref in zip(out, expected, strict=True):
            np.testing.assert_array_equal(got, ref)
        assert any_unsafe == int(expected[4].any())
        for a, b in zip(state_a, state_b, strict=True):
            np.testing.assert_array_equal(a, b)
        prev = pts


def test_update_rejects_inputs_of_the_wrong_shape_and_keeps_its_state() -> None:
    import pytest

    metrics = SafetyMetrics(entities=("ee", "hand"), d_safe=DEFAULT_D_SAFE)
    metrics.update(np.zeros((2, 3)), STANDING, collision=False, time=0.0)
    with pytest.raises(ValueError, match=r"points must have shape \(2, 3\)"):
        metrics.update(np.zeros((3, 3)), STANDING, collision=False, time=0.02)
    with pytest.raises(ValueError, match=r"human must have shape \(9, 3\)"):
        metrics.update(np.full((2, 3), 0.5), STANDING[:5], collision=False, time=0.02)
    info = metrics.update(np.full((2, 3), 0.1), STANDING, collision=False, time=0.04)
    assert info["entity_speed"]["ee"] == pytest.approx(np.sqrt(3 * 0.01) / 0.04)  # from the step before the error


def test_measure_declines_a_pose_with_a_lost_joint() -> None:
    from hri_gym.constants import DEEP
    from hri_gym.metrics import _measure

    human = STANDING.copy()
    human[2] = np.nan
    state = [np.full(3, np.inf), np.zeros(3, dtype=int), np.zeros(3, dtype=int), np.zeros(3)]
    pts = np.zeros((1, 3))
    out = [np.zeros((1, 3)), np.zeros((1, 3)), np.zeros(1), np.zeros((1, 3)), np.zeros(3), np.zeros(3)]
    assert _measure(pts, pts, False, 1.0, human, np.full(3, 0.3), DEEP, *out, *state) == -1
    assert np.isinf(state[0]).all() and not any(o.any() for o in out)  # nothing written
    metrics = SafetyMetrics(entities=("ee",), d_safe=DEFAULT_D_SAFE)
    info = metrics.update(pts, human, collision=False, time=0.0)  # the update falls back: head missing
    assert np.isnan(info["distance"]["head"]) and np.isfinite(info["distance"]["torso"])
