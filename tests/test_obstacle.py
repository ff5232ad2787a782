"""SkeletonObstacle (the control loop's and the metrics' obstacle) against the reference geometry.

The reference is the primitive-level code of ``tests/geometry_reference.py`` (``point_point``,
``point_segment``, ``point_triangle``, ``skeleton_distances``, ``region_min``); the obstacle is
the numba kernel that treats every region as bounded segments plus the torso triangle's interior.
"""

from functools import cache

import geometry_reference as gref
import numpy as np
import pytest
from people import STANDING

from hri_gym import geometry as geo
from hri_gym.humans import skeleton as sk
from hri_gym.humans.scripted import ScriptedHuman

N_RANDOM = 30  # seeded random cases per test
ARMS, TORSO_R, HEAD_R = (sk.REGIONS.index(name) for name in ("arms", "torso", "head"))


@cache
def _frames(seed: int) -> np.ndarray:
    return np.asarray(ScriptedHuman("approach_stay_leave", seed=seed, floor_z=-0.8).frames)


def random_case(seed: int, lost: float = 0.15, n_points: int = 12):
    """``(poses (P, 9, 3), valid (P, 9), points (E, 3), rng)``: 1-51 consecutive scripted poses
    plus noise, joints lost with probability ``lost``, robot points around the person."""
    rng = np.random.default_rng(seed)
    frames = _frames(int(rng.integers(3)))
    n = int(rng.integers(1, 52))
    start = int(rng.integers(0, frames.shape[0] - n))
    poses = frames[start : start + n] + rng.normal(scale=0.02, size=(n, 9, 3))
    valid = rng.random((n, 9)) >= lost
    centre = poses[0].mean(axis=0)
    points = centre + rng.normal(scale=0.35, size=(n_points, 3))
    return poses, valid, points, rng


def brute_margin(points, poses, valid, ds_joint, ds_region):
    """``(E, 3)`` the obstacle's definition, from the reference primitives: per region the
    smallest ``d - d_safe`` over its points, its segments, the torso triangle's edges each as its
    own segment (safe distance linear along it) and the triangle's interior (barycentric)."""
    n_e = points.shape[0]
    out = np.full((n_e, 3), np.inf)
    p = points[:, None, :]
    for i in range(poses.shape[0]):
        x, ok, ds = poses[i], valid[i], ds_joint[i]

        def take(r, dist, safe, mask):
            if mask:
                out[:, r] = np.minimum(out[:, r], dist - safe)

        for r, name in enumerate(sk.REGIONS):
            base = ds_region[r]
            for j in sk.REGION_POINTS[name]:
                res = gref.point_point(p[:, 0], x[j])
                take(r, res.distance, base + ds[j], ok[j])
            edges = [sk.SEGMENTS[s] for s in sk.REGION_SEGMENTS[name]]
            tri_ok = bool(ok[list(sk.TORSO_TRIANGLE)].all())
            for ja, jb in edges:
                res = gref.point_segment(p[:, 0], x[ja], x[jb])
                take(r, res.distance, base + ds[ja] + res.t * (ds[jb] - ds[ja]), ok[ja] and ok[jb])
            if sk.REGION_HAS_TRIANGLE[name] and tri_ok:
                for ja, jb in geo.TRIANGLE_EDGES:
                    res = gref.point_segment(p[:, 0], x[ja], x[jb])
                    take(r, res.distance, base + ds[ja] + res.t * (ds[jb] - ds[ja]), True)
                tri = gref.point_triangle(p[:, 0], *(x[j] for j in sk.TORSO_TRIANGLE))
                inside = tri.case == geo.PLANE
                safe = base + tri.weights @ ds[list(sk.TORSO_TRIANGLE)]
                take(r, np.where(inside, tri.distance, np.inf), safe, True)
    return np.where(np.isinf(out), np.nan, out)


def assert_same_nan(a, b, atol):
    a, b = np.asarray(a), np.asarray(b)
    np.testing.assert_array_equal(np.isnan(a), np.isnan(b))
    np.testing.assert_allclose(a[~np.isnan(a)], b[~np.isnan(b)], rtol=0, atol=atol)


# ---------------------------------------------------------------------------------------------
# Against the reference on seeded random cases
# ---------------------------------------------------------------------------------------------
def test_uniform_safe_distance_matches_reference():
    worst = 0.0
    for seed in range(N_RANDOM):
        poses, valid, points, rng = random_case(seed)
        ds_region = rng.uniform(0.0, 0.3, 3)
        obs = geo.SkeletonObstacle(poses, valid, d_safe_region=ds_region)
        crit = obs.query(points)
        ref_d = gref.region_distances(points, poses, valid)
        sd = gref.skeleton_distances(points, poses, valid)
        ref = gref.region_min(sd, d_safe_region=ds_region)
        assert_same_nan(crit.distance, ref_d, 1e-12)
        assert_same_nan(crit.distance, ref.distance, 1e-12)
        assert_same_nan(crit.margin, ref.margin, 1e-12)
        assert_same_nan(crit.d_safe, ref.d_safe, 1e-12)
        np.testing.assert_array_equal(crit.missing, sd.missing_regions)
        np.testing.assert_array_equal(obs.region_distances(points), crit.distance)
        ok = ~np.isnan(ref_d)
        worst = max(worst, float(np.abs(crit.distance[ok] - ref_d[ok]).max(initial=0.0)))
    assert worst <= 1e-12


def test_lost_triangle_vertex_drops_its_edges():
    """A triangle edge belongs to the triangle: with a vertex lost, the edge between the two
    others is no primitive (the reference drops the whole triangle)."""
    valid = np.ones(9, dtype=bool)
    valid[sk.L_SHOULDER] = False
    p = np.array([[-0.05, 0.10, 1.275]])  # beside the right shoulder -> torso edge
    obs = geo.SkeletonObstacle(STANDING, valid).region_distances(p)
    ref = gref.region_distances(p, STANDING, valid)
    np.testing.assert_allclose(obs, ref, rtol=0, atol=1e-12)
    assert obs[0, TORSO_R] > 0.13  # the edge (0.112 m away) would be closer


def test_per_joint_safe_distance_is_at_least_as_conservative():
    worst_gap = 0.0
    for seed in range(N_RANDOM):
        poses, valid, points, rng = random_case(seed)
        ds_region = rng.uniform(0.0, 0.3, 3)
        ds_joint = rng.uniform(0.0, 0.25, valid.shape)
        crit = geo.SkeletonObstacle(poses, valid, ds_region, ds_joint).query(points)
        ref = gref.region_min(gref.skeleton_distances(points, poses, valid), ds_joint, ds_region)
        # Exactly the obstacle's own definition, from the reference primitives.
        assert_same_nan(crit.margin, brute_margin(points, poses, valid, ds_joint, ds_region), 1e-12)
        np.testing.assert_array_equal(np.isnan(crit.margin), np.isnan(ref.margin))
        ok = ~np.isnan(ref.margin)
        gap = ref.margin[ok] - crit.margin[ok]
        assert (gap >= -1e-12).all(), gap.min()
        worst_gap = max(worst_gap, float(gap.max(initial=0.0)))
        np.testing.assert_allclose(crit.margin, crit.distance - crit.d_safe, rtol=0, atol=1e-15)
    # The gap comes only from the triangle's edges and it does occur on these cases.
    assert worst_gap > 0.0


# ---------------------------------------------------------------------------------------------
# Case codes, closest place, direction on constructed cases
# ---------------------------------------------------------------------------------------------
BENT = STANDING.copy()
BENT[sk.L_HAND] = BENT[sk.L_ELBOW] + [-0.28, 0.0, 0.0]  # left forearm forward (the person faces -x)
NORMAL = np.array([-1.0, 0.0, 0.0])  # the torso triangle's normal: out of the chest


@pytest.mark.parametrize(
    ("point", "region", "case", "closest", "direction"),
    [
        ([-0.30, 0.02, 1.30], TORSO_R, geo.PLANE, [0.0, 0.02, 1.30], NORMAL),
        ([0.25, -0.03, 1.25], TORSO_R, geo.PLANE, [0.0, -0.03, 1.25], -NORMAL),
        ([0.10, -0.23, 1.04], ARMS, geo.POINT, BENT[sk.L_ELBOW], None),  # beyond the elbow
        ([-0.38, -0.18, 1.14], ARMS, geo.POINT, BENT[sk.L_HAND], [-1.0, 0.0, 0.0]),  # beyond the hand
        ([-0.14, -0.33, 1.14], ARMS, geo.SEGMENT, [-0.14, -0.18, 1.14], [0.0, -1.0, 0.0]),
        ([0.0, 0.0, 1.82], HEAD_R, geo.POINT, BENT[sk.HEAD], [0.0, 0.0, 1.0]),
        ([-0.15, 0.0, 1.50], HEAD_R, geo.SEGMENT, [0.0, 0.0, 1.50], [-1.0, 0.0, 0.0]),
        ([0.0, 0.0, 0.95], TORSO_R, geo.POINT, BENT[sk.TORSO], [0.0, 0.0, -1.0]),  # triangle vertex
    ],
)
def test_case_codes(point, region, case, closest, direction):
    crit = geo.SkeletonObstacle(BENT).query(point)
    assert crit.case[0, region] == case
    np.testing.assert_allclose(crit.closest[0, region], closest, atol=1e-12)
    p = np.asarray(point, dtype=float)
    expected = (p - np.asarray(closest)) / np.linalg.norm(p - np.asarray(closest))
    if direction is not None:
        np.testing.assert_allclose(expected, direction, atol=1e-12)
    np.testing.assert_allclose(crit.direction[0, region], expected, atol=1e-12)
    assert crit.pose[0, region] == 0


def test_triangle_edge_is_a_segment_case():
    a, b = BENT[sk.R_SHOULDER], BENT[sk.TORSO]
    mid = 0.5 * (a + b)
    edge = (b - a) / np.linalg.norm(b - a)
    out = np.cross(edge, NORMAL)  # in the plane, perpendicular to the edge
    out *= np.sign(out @ (mid - BENT[sk.L_SHOULDER]))  # away from the third vertex
    p = mid + 0.1 * out + 0.05 * NORMAL
    crit = geo.SkeletonObstacle(BENT).query(p)
    assert crit.case[0, TORSO_R] == geo.SEGMENT
    np.testing.assert_allclose(crit.closest[0, TORSO_R], mid, atol=1e-12)
    np.testing.assert_allclose(crit.distance[0, TORSO_R], np.hypot(0.1, 0.05), atol=1e-12)


def test_closest_lies_on_the_person_and_direction_points_to_the_robot():
    for seed in range(N_RANDOM):
        poses, valid, points, _ = random_case(seed, lost=0.1)
        crit = geo.SkeletonObstacle(poses, valid, d_safe_joint=0.0).query(points)
        for e, r in zip(*np.nonzero(~np.isnan(crit.distance)), strict=True):
            c, d, u = crit.closest[e, r], crit.distance[e, r], crit.direction[e, r]
            assert abs(np.linalg.norm(points[e] - c) - d) <= 1e-12
            np.testing.assert_allclose(u, (points[e] - c) / d, rtol=0, atol=1e-12)
            k = crit.pose[e, r]
            on = gref.region_distances(c, poses[k], valid[k])[0, r]
            assert on <= 1e-9, (seed, e, r, on)
            if crit.case[e, r] == geo.PLANE:
                normal = np.cross(*(poses[k, j] - poses[k, sk.TORSO_TRIANGLE[0]] for j in sk.TORSO_TRIANGLE[1:]))
                assert abs(abs(u @ normal) - np.linalg.norm(normal)) <= 1e-9 * np.linalg.norm(normal)


# ---------------------------------------------------------------------------------------------
# Velocities, missing regions, batches
# ---------------------------------------------------------------------------------------------
def test_rigid_translation_gives_that_velocity():
    for seed in range(10):
        poses, valid, points, rng = random_case(seed, lost=0.1)
        v = rng.normal(size=3)
        crit = geo.SkeletonObstacle(poses, valid, velocities=np.broadcast_to(v, poses.shape)).query(points)
        ok = ~np.isnan(crit.distance)
        np.testing.assert_allclose(crit.velocity[ok], np.broadcast_to(v, crit.velocity[ok].shape), rtol=0, atol=1e-12)
        assert np.isnan(crit.velocity[~ok]).all()
    # all three cases were hit (the plane case from in front of the chest)
    crit = geo.SkeletonObstacle(BENT, velocities=np.broadcast_to(v, BENT.shape)).query([-0.3, 0.0, 1.3])
    assert crit.case[0, TORSO_R] == geo.PLANE
    np.testing.assert_allclose(crit.velocity[0], np.broadcast_to(v, (3, 3)), atol=1e-12)


def test_velocity_of_the_closest_place_follows_its_weights():
    """With independent joint velocities the closest place moves as its weights on the joints
    say (reference ``region_min`` weights): ``sum_i w_i v_i``."""
    worst = 0.0
    for seed in range(N_RANDOM):
        poses, valid, points, rng = random_case(seed, lost=0.1)
        vel = rng.normal(size=poses.shape)
        crit = geo.SkeletonObstacle(poses, valid, velocities=vel).query(points)
        ref = gref.region_min(gref.skeleton_distances(points, poses, valid))
        ok = ~ref.missing
        joints = np.where(ref.joints < 0, 0, ref.joints)[:, ok]
        w = np.nan_to_num(ref.weights[:, ok])
        expected = (w[..., None] * vel[ref.pose[:, ok][..., None], joints]).sum(axis=-2)
        np.testing.assert_array_equal(crit.pose[:, ok], ref.pose[:, ok])
        diff = np.abs(crit.velocity[:, ok] - expected)
        worst = max(worst, float(diff.max(initial=0.0)))
    assert worst <= 1e-12


@pytest.mark.parametrize(
    ("lost", "region"),
    [
        ((sk.HEAD,), HEAD_R),
        ((sk.L_ELBOW, sk.R_ELBOW, sk.L_HAND, sk.R_HAND), ARMS),
        ((sk.TORSO, sk.NECK, sk.L_SHOULDER, sk.R_SHOULDER), TORSO_R),
    ],
)
def test_missing_region(lost, region):
    poses, _, points, _ = random_case(3, n_points=5)
    valid = np.ones(poses.shape[:2], dtype=bool)
    valid[:, list(lost)] = False
    obs = geo.SkeletonObstacle(poses, valid, d_safe_region=[0.1, 0.2, 0.3], velocities=np.ones(poses.shape))
    crit = obs.query(points)
    assert crit.missing[region] and crit.missing.sum() == 1
    for name in ("distance", "d_safe", "margin", "closest", "direction", "velocity"):
        field = getattr(crit, name)[:, region]
        assert np.isnan(field).all(), name
        assert np.isfinite(np.delete(getattr(crit, name), region, axis=1)).all(), name
    assert (crit.case[:, region] == geo.MISSING).all()
    assert (crit.pose[:, region] == -1).all()
    np.testing.assert_array_equal(crit.missing, gref.skeleton_distances(points, poses, valid).missing_regions)
    # Lost in all poses but one: not missing, and the answer comes from that pose.
    if poses.shape[0] > 1:
        valid[-1] = True
        crit = geo.SkeletonObstacle(poses, valid).query(points)
        assert not crit.missing.any()
        assert (crit.pose[:, region] == poses.shape[0] - 1).all()
        ref = gref.region_distances(points, poses[-1])[:, region]
        np.testing.assert_allclose(crit.distance[:, region], ref, rtol=0, atol=1e-12)


def test_batch_query_equals_single_queries():
    for seed in range(5):
        poses, valid, points, rng = random_case(seed, lost=0.2)
        obs = geo.SkeletonObstacle(
            poses, valid, rng.uniform(0, 0.2, 3), rng.uniform(0, 0.1, valid.shape), rng.normal(size=poses.shape)
        )
        batch = obs.query(points)
        for e in range(points.shape[0]):
            one = obs.query(points[e])
            for name in ("distance", "d_safe", "margin", "closest", "direction", "velocity", "case", "pose"):
                np.testing.assert_array_equal(getattr(one, name)[0], getattr(batch, name)[e], err_msg=name)
