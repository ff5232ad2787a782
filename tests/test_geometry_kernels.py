"""SkeletonObstacle's compiled set-up agrees with its numpy reference (bitwise here)."""

from __future__ import annotations

import copy

import numpy as np

from hri_gym.geometry import SkeletonObstacle
from hri_gym.geometry.kernels import _slots_reference
from hri_gym.geometry.primitives import _TORSO_REGION


def _inputs(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    pos = rng.normal(0.0, 0.4, (n, 9, 3))
    ok = rng.random((n, 9)) > 0.1
    pos[rng.random(n) < 0.2, 4] = pos[0, 3]  # some degenerate torso triangles
    pos[rng.random(n) < 0.2, 2] = pos[0, 1]  # and zero-length neck-head segments
    region_ds = np.abs(rng.normal(0.5, 0.1, 3))
    joint_ds = np.abs(rng.normal(0.0, 0.05, (n, 9)))
    return pos, ok, region_ds, joint_ds


def test_slots_kernel_matches_reference() -> None:
    rng = np.random.default_rng(0)
    for n in (1, 2, 7, 51):
        for _ in range(20):
            pos, ok, region_ds, joint_ds = _inputs(rng, n)
            clean = np.where(ok[..., None], pos, 0.0)
            obstacle = SkeletonObstacle(pos, ok, region_ds, joint_ds)
            a, u, inv_uu, zero_len, ds_a, ds_slope, missing = _slots_reference(clean, ok, region_ds, joint_ds)
            np.testing.assert_array_equal(obstacle._a, a)
            np.testing.assert_array_equal(obstacle._u, u)
            np.testing.assert_array_equal(obstacle._inv_uu, inv_uu)
            np.testing.assert_array_equal(obstacle._zero_len, zero_len)
            np.testing.assert_array_equal(obstacle._ds_a, ds_a)
            np.testing.assert_array_equal(obstacle._ds_slope, ds_slope)
            np.testing.assert_array_equal(obstacle.missing, missing)


def test_triangle_kernel_matches_reference() -> None:
    rng = np.random.default_rng(1)
    for n in (1, 3, 51):
        for with_velocity in (False, True):
            pos, ok, region_ds, joint_ds = _inputs(rng, n)
            vel = rng.normal(size=(n, 9, 3)) if with_velocity else None
            clean = np.where(ok[..., None], pos, 0.0)
            obstacle = SkeletonObstacle(pos, ok, region_ds, joint_ds, velocities=vel)
            reference = copy.copy(obstacle)
            reference._prepare_triangle_reference(clean, ok, region_ds[_TORSO_REGION], joint_ds, vel)
            for name in ("_tri_p0", "_tri_n", "_tri_m1", "_tri_m2", "_tri_ds", "_tri_pose"):
                np.testing.assert_array_equal(getattr(obstacle, name), getattr(reference, name), err_msg=name)
            if with_velocity:
                np.testing.assert_array_equal(obstacle._tri_v, reference._tri_v)
            points = rng.normal(0.0, 0.5, (4, 3))
            got, expected = obstacle.query(points), reference.query(points)
            np.testing.assert_array_equal(got.distance, expected.distance)
            np.testing.assert_array_equal(got.case, expected.case)


def test_valid_joints_kernel_matches_numpy() -> None:
    """The constructor's joint checks (one compiled pass) are numpy's: finite and masked joints,
    every mask shape it takes, and the per-joint safe distance checked only where valid."""
    from hri_gym.geometry.kernels import _valid_joints

    rng = np.random.default_rng(3)
    for n in (1, 4, 51):
        pos, ok, _, joint_ds = _inputs(rng, n)
        pos[rng.random((n, 9)) < 0.05] = np.nan
        joint_ds[rng.random((n, 9)) < 0.05] = np.inf
        for mask in (ok, np.ones((1, 9), bool), ok[:1]):
            out = np.empty((n, 9), bool)
            every, ds_finite = _valid_joints(pos, mask, joint_ds, out)
            expected = np.isfinite(pos).all(axis=-1) & np.broadcast_to(mask, (n, 9))
            np.testing.assert_array_equal(out, expected)
            assert every == expected.all()
            assert ds_finite == np.isfinite(joint_ds[expected]).all()


def test_obstacle_rejects_a_non_finite_safe_distance_at_a_valid_joint_only() -> None:
    pos = np.random.default_rng(4).normal(0.0, 0.4, (2, 9, 3))
    joint_ds = np.zeros((2, 9))
    joint_ds[1, 3] = np.nan
    valid = np.ones((2, 9), bool)
    try:
        SkeletonObstacle(pos, valid, None, joint_ds)
    except ValueError as err:
        assert "d_safe_joint" in str(err)
    else:
        raise AssertionError("a NaN safe distance at a valid joint must be refused")
    valid[1, 3] = False
    assert SkeletonObstacle(pos, valid, None, joint_ds).missing.shape == (3,)
