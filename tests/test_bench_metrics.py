"""Benchmark metrics on hand-made trajectories with known answers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from benchmarks.episode_metrics import (
    DEEP,
    ENGAGED,
    Trajectory,
    compute,
    jerk_rms,
    region_changes_per_s,
)


def _traj(head: list[float], dt: float = 0.1, **kwargs) -> Trajectory:
    """One entity; arms and torso far away; the head distance as given."""
    n = len(head)
    dist = np.full((n, 1, 3), 5.0)
    dist[:, 0, 2] = head
    return Trajectory(
        time=np.arange(n) * dt,
        distance=dist,
        d_safe={"arms": 0.0, "torso": 0.0, "head": 1.0},
        **kwargs,
    )


def test_intrusion_time_events_depth_and_recovery() -> None:
    # 0.1 s samples; inside 1.0 m at samples 2-4 (3 samples, 2 of them deep) and 7-8 (deep).
    head = [1.5, 1.2, 0.99, 0.9, 0.95, 1.1, 1.3, 0.8, 0.7, 1.2, 1.4]
    m = compute(_traj(head))
    assert m["duration_s"] == pytest.approx(1.0)
    assert m["min_distance_head"] == pytest.approx(0.7)
    assert m["time_inside_head"] == pytest.approx(0.5)
    assert m["frac_inside_head"] == pytest.approx(5 / 11)
    # Deep (> 2 cm inside): samples 3, 4, 7, 8 -> two events of 0.2 s each.
    assert m["time_deep_head"] == pytest.approx(0.4)
    assert m["events_head"] == 2
    assert m["recover_mean_head"] == pytest.approx(0.2)
    assert m["recover_max_head"] == pytest.approx(0.2)
    assert m["deepest_head"] == pytest.approx(0.3)
    assert m["min_margin"] == pytest.approx(-0.3)
    assert m["time_inside_any"] == pytest.approx(0.5)
    assert m["events_any"] == 2
    # Inactive regions report a distance but no intrusion terms.
    assert m["min_distance_arms"] == 5.0
    assert "time_inside_arms" not in m


def test_never_inside() -> None:
    m = compute(_traj([1.5, 1.4, 1.3, 1.2]))
    assert m["time_inside_head"] == 0.0
    assert m["events_head"] == 0
    assert m["deepest_head"] == 0.0
    assert math.isnan(m["recover_mean_head"])
    assert m["min_margin"] == pytest.approx(0.2)


def test_start_inside_counts_as_event_and_boundary_hugging_is_not_an_event() -> None:
    m = compute(_traj([0.5, 0.5, 1.2, 1.0 - DEEP / 2, 1.0 - DEEP / 2]))
    assert m["events_head"] == 1
    assert m["recover_max_head"] == pytest.approx(0.2)
    assert m["time_inside_head"] == pytest.approx(0.4)


def test_per_entity_distances() -> None:
    dist = np.full((3, 2, 3), 5.0)
    dist[:, 0, 2] = [1.2, 1.1, 1.3]  # ee
    dist[:, 1, 2] = [1.2, 0.9, 0.8]  # joint6
    t = Trajectory(
        time=[0, 0.1, 0.2], distance=dist, d_safe={"head": 1.0}, entities=("ee", "joint6")
    )
    m = compute(t)
    assert m["min_distance_ee_head"] == pytest.approx(1.1)
    assert m["min_distance_joint6_head"] == pytest.approx(0.8)
    assert m["time_inside_ee_head"] == 0.0
    assert m["time_inside_joint6_head"] == pytest.approx(0.2)
    assert m["min_distance_head"] == pytest.approx(0.8)


def test_jerk_of_a_cubic_is_constant() -> None:
    dt = 0.02
    t = np.arange(50) * dt
    ee = np.stack([t**3, np.zeros_like(t), np.zeros_like(t)], axis=1)  # x''' = 6
    assert jerk_rms(ee, dt) == pytest.approx(6.0, rel=1e-6)
    line = np.stack([0.3 * t, 0.1 * t, np.zeros_like(t)], axis=1)
    assert jerk_rms(line, dt) == pytest.approx(0.0, abs=1e-6)


def test_region_changes_only_while_engaged() -> None:
    # Two regions close (margins below ENGAGED), alternating critical region every sample.
    d_safe = {"arms": 0.4, "torso": 0.0, "head": 0.6}
    n = 11
    dist = np.full((n, 1, 3), 5.0)
    dist[:, 0, 0] = [0.42 if k % 2 else 0.45 for k in range(n)]  # arms margin 0.02 / 0.05
    dist[:, 0, 2] = [0.64 if k % 2 else 0.61 for k in range(n)]  # head margin 0.04 / 0.01
    assert region_changes_per_s(dist, d_safe, 1.0) == pytest.approx(10.0)
    far = dist + ENGAGED + 0.05  # the same alternation, far from both: no jitter
    assert region_changes_per_s(far, d_safe, 1.0) == 0.0
    # One active region: no changes possible.
    assert region_changes_per_s(dist, {"head": 0.6}, 1.0) == 0.0


def test_stops_collisions_and_task_terms() -> None:
    n = 11
    ee = np.zeros((n, 3))
    ee[:, 0] = [0.0, 0.1, 0.2, 0.3, 0.3, 0.3, 0.3, 0.4, 0.5, 0.6, 0.7]  # 1 m/s, paused 4 samples
    stopped = np.array([0, 0, 0, 20, 20, 0, 0, 0, 5, 0, 0])
    ticks = np.array([0] + [20] * 10)
    places = np.array([0, 0, 0, 1, 1, 1, 1, 1, 1, 2, 2])
    err = np.array([0.3] * n)
    t = _traj(
        [2.0] * n,
        ee=ee,
        stopped_ticks=stopped,
        ticks=ticks,
        places=places,
        target_error=err,
        collision=np.array([0, 1, 1, 0, 0, 0, 1, 0, 0, 0, 0], dtype=bool),
        reasons=[[]] * 3 + [["qp_infeasible"]] * 2 + [[]] * 3 + [["human_stale"]] + [[]] * 2,
    )
    m = compute(t)
    assert m["stop_fraction"] == pytest.approx(45 / 200)
    assert m["stop_events"] == 2
    assert m["stop_time"] == pytest.approx(45 * 0.005)  # 200 ticks in 1 s
    assert m["stop_reasons"] == "human_stale:1;qp_infeasible:2"
    assert m["collision_steps"] == 3
    assert m["collision_events"] == 2
    assert m["path_length"] == pytest.approx(0.7)
    assert m["waiting_time"] == pytest.approx(0.3)  # samples 4, 5, 6 at rest, 0.3 m from target
    assert m["cycles"] == 2
    assert m["cycle_time"] == pytest.approx(0.45)  # second place at 0.9 s
    assert m["target_error_mean"] == pytest.approx(0.3)


def test_bad_shapes_raise() -> None:
    with pytest.raises(ValueError, match="shape"):
        Trajectory(time=[0, 1], distance=np.zeros((3, 1, 3)), d_safe={"head": 1.0})
    with pytest.raises(ValueError, match="unknown regions"):
        Trajectory(time=[0], distance=np.zeros((1, 1, 3)), d_safe={"nose": 1.0})


def test_success_and_mean_speed() -> None:
    ee = np.zeros((11, 3))
    ee[:, 0] = np.linspace(0.0, 0.5, 11)  # 0.5 m in 1 s
    err = np.linspace(0.3, 0.04, 11)
    m = compute(_traj([2.0] * 11, ee=ee, target_error=err))
    assert m["mean_speed"] == pytest.approx(0.5)
    assert m["success"] == 1.0  # ends 4 cm from the target (within 5 cm)
    m = compute(_traj([2.0] * 11, ee=ee, target_error=err + 0.02))
    assert m["success"] == 0.0
    # Pick-and-place: success is a cube placed; none placed is a failure.
    places = np.array([0, 0, 0, 1, 1, 1, 1, 1, 1, 1, 1], dtype=float)
    assert compute(_traj([2.0] * 11, ee=ee, target_error=err, places=places))["success"] == 1.0
    assert compute(_traj([2.0] * 11, ee=ee, target_error=err, places=np.zeros(11)))["success"] == 0.0
