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
