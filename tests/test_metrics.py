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
