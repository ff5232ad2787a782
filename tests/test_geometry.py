"""Tests of hri_gym.geometry against brute force: primitives, cases, skeleton regions, gradients."""

import geometry_reference as gref
import numpy as np
import pytest

from hri_gym import geometry as geo
from hri_gym.humans import skeleton as sk

RNG_SEED = 20240611

# An upright person facing +x (their left is +y), metres.
UPRIGHT = np.array(
    [
        [0.60, 0.00, 1.15],  # torso
        [0.60, 0.00, 1.40],  # neck
        [0.60, 0.00, 1.62],  # head
        [0.60, 0.16, 1.40],  # left shoulder
        [0.60, -0.16, 1.40],  # right shoulder
        [0.62, 0.20, 1.14],  # left elbow
        [0.62, -0.20, 1.14],  # right elbow
        [0.75, 0.22, 0.95],  # left hand
        [0.70, -0.21, 0.88],  # right hand
    ]
)


# ---------------------------------------------------------------------------------------------
# Brute-force references
# ---------------------------------------------------------------------------------------------
def dense_segment(a, b, n=4001):
    t = np.linspace(0.0, 1.0, n)[:, None]
    return a + t * (b - a)


def dense_triangle(a, b, c, n=200):
    i, j = np.meshgrid(np.arange(n + 1), np.arange(n + 1), indexing="ij")
    keep = i + j <= n
    u = (i[keep] / n)[:, None]
    v = (j[keep] / n)[:, None]
    return a + u * (b - a) + v * (c - a)


def brute_min(p, samples):
    """Minimum distance from each of ``p`` (N, 3) to the sample cloud (M, 3)."""
    p = np.atleast_2d(p)
    d2 = ((p[:, None, :] - samples[None]) ** 2).sum(-1)
    return np.sqrt(d2.min(axis=1))


def random_triangle(rng):
    while True:
        a, b, c = rng.normal(size=(3, 3)) * 0.3
        n = np.cross(b - a, c - a)
        if np.linalg.norm(n) > 0.02:  # well away from degenerate
            return a, b, c


def random_poses(rng, n):
    """Plausible, jittered upper bodies (n, 9, 3)."""
    return UPRIGHT[None] + rng.normal(scale=0.05, size=(n, 9, 3))


def dense_body(pose, n_seg=400, n_tri=80):
    """(M, 3) samples of every primitive of one pose and (M,) their region index."""
    pts: list[np.ndarray] = []
    reg: list[int] = []
    for r, name in enumerate(sk.REGIONS):
        for j in sk.REGION_POINTS[name]:
            pts.append(pose[j][None])
        for s in sk.REGION_SEGMENTS[name]:
            a, b = sk.SEGMENTS[s]
            pts.append(dense_segment(pose[a], pose[b], n_seg))
        if sk.REGION_HAS_TRIANGLE[name]:
            a, b, c = sk.TORSO_TRIANGLE
            pts.append(dense_triangle(pose[a], pose[b], pose[c], n_tri))
        reg.extend([r] * (sum(len(x) for x in pts) - len(reg)))
    return np.concatenate(pts), np.array(reg)


def finite_diff_grad(f, p, h=1e-6):
    g = np.zeros(3)
    for i in range(3):
        dp = np.zeros(3)
        dp[i] = h
        g[i] = (f(p + dp) - f(p - dp)) / (2 * h)
    return g


# ---------------------------------------------------------------------------------------------
# Primitives
# ---------------------------------------------------------------------------------------------
def test_point_point_basic_and_direction():
    r = gref.point_point([1.0, 2.0, 2.0], [0.0, 0.0, 0.0])
    assert r.distance == pytest.approx(3.0)
    np.testing.assert_allclose(r.closest, [0.0, 0.0, 0.0])
    np.testing.assert_allclose(r.direction, [1 / 3, 2 / 3, 2 / 3])
    same = gref.point_point([0.5, 0.5, 0.5], [0.5, 0.5, 0.5])
    assert same.distance == 0.0
    np.testing.assert_array_equal(same.direction, 0.0)


def test_point_segment_against_dense_sampling():
    rng = np.random.default_rng(RNG_SEED)
    for _ in range(40):
        a, b = rng.normal(size=(2, 3)) * 0.4
        ab = b - a
        p = np.concatenate(
            [
                rng.normal(size=(4, 3)),  # anywhere
                a - rng.uniform(0.05, 0.5, (3, 1)) * ab + rng.normal(scale=0.1, size=(3, 3)),
                b + rng.uniform(0.05, 0.5, (3, 1)) * ab + rng.normal(scale=0.1, size=(3, 3)),
            ]
        )
        r = gref.point_segment(p, a, b)
        samples = dense_segment(a, b)
        ref = brute_min(p, samples)
        spacing = np.linalg.norm(ab) / (len(samples) - 1)
        assert np.all(r.distance <= ref + 1e-12)
        assert np.all(ref - r.distance <= spacing)
        # The closest point is on the segment and realises the distance.
        np.testing.assert_allclose(r.closest, a + r.t[:, None] * ab, atol=1e-14)
        np.testing.assert_allclose(np.linalg.norm(p - r.closest, axis=1), r.distance, atol=1e-14)
        assert np.all((r.t >= 0) & (r.t <= 1))


def test_point_segment_cases():
    a, b = np.array([0.0, 0.0, 0.0]), np.array([1.0, 0.0, 0.0])
    p = np.array([[0.3, 0.4, 0.0], [-0.5, 0.1, 0.2], [1.7, -0.3, 0.0]])
    r = gref.point_segment(p, a, b)
    np.testing.assert_array_equal(r.case, [geo.SEGMENT, geo.POINT, geo.POINT])
    np.testing.assert_array_equal(r.vertex, [-1, 0, 1])
    np.testing.assert_allclose(r.t, [0.3, 0.0, 1.0])
    np.testing.assert_allclose(
        r.distance, [0.4, np.hypot(0.5, np.hypot(0.1, 0.2)), np.hypot(0.7, 0.3)]
    )


def test_point_segment_degenerate():
    a = np.array([0.2, -0.1, 0.5])
    for b in (a, a + 1e-14):
        r = gref.point_segment([[1.0, 1.0, 1.0], [0.2, -0.1, 0.5]], a, b)
        assert r.degenerate.all()
        np.testing.assert_array_equal(r.case, geo.POINT)
        np.testing.assert_array_equal(r.t, 0.0)
        np.testing.assert_allclose(
            r.distance, [float(np.linalg.norm([0.8, 1.1, 0.5])), 0.0], atol=1e-13
        )
        assert np.isfinite(r.closest).all()


def _triangle_queries(rng, a, b, c):
    """Constructed queries with their expected (case, feature)."""
    n = np.cross(b - a, c - a)
    n /= np.linalg.norm(n)
    verts = (a, b, c)
    out = []
    for _ in range(4):  # above / below the interior
        w = rng.dirichlet([2, 2, 2])
        h = rng.uniform(-0.5, 0.5)
        out.append((w[0] * a + w[1] * b + w[2] * c + h * n, geo.PLANE, -1))
    for k in range(3):  # beyond edge k, foot inside the edge
        s, e, o = verts[k], verts[(k + 1) % 3], verts[(k + 2) % 3]
        d = e - s
        out_dir = np.cross(d, n)
        if np.dot(out_dir, o - s) > 0:
            out_dir = -out_dir
        out_dir /= np.linalg.norm(out_dir)
        foot = s + rng.uniform(0.2, 0.8) * d
        out.append(
            (foot + rng.uniform(0.05, 0.4) * out_dir + rng.uniform(-0.3, 0.3) * n, geo.SEGMENT, k)
        )
    for k in range(3):  # beyond vertex k: (p - v).e1 < 0 and (p - v).e2 < 0
        v = verts[k]
        e1 = verts[(k + 1) % 3] - v
        e2 = verts[(k + 2) % 3] - v
        away = -(e1 / np.linalg.norm(e1) + e2 / np.linalg.norm(e2))
        out.append((v + rng.uniform(0.05, 0.4) * away + rng.uniform(-0.3, 0.3) * n, geo.POINT, k))
    return out


def test_point_triangle_against_dense_sampling_and_cases():
    rng = np.random.default_rng(RNG_SEED + 1)
    for _ in range(15):
        a, b, c = random_triangle(rng)
        queries = _triangle_queries(rng, a, b, c)
        p = np.array([q[0] for q in queries] + list(rng.normal(size=(4, 3)) * 0.5))
        r = gref.point_triangle(p, a, b, c)
        n_grid = 200
        ref = brute_min(p, dense_triangle(a, b, c, n_grid))
        cell = max(np.linalg.norm(b - a), np.linalg.norm(c - a), np.linalg.norm(c - b)) / n_grid
        assert np.all(r.distance <= ref + 1e-12)
        assert np.all(ref - r.distance <= cell)
        for i, (_, case, feature) in enumerate(queries):
            assert r.case[i] == case
            if case == geo.SEGMENT:
                assert r.edge[i] == feature and r.vertex[i] == -1
            elif case == geo.POINT:
                assert r.vertex[i] == feature and r.edge[i] == -1
            else:
                assert r.edge[i] == -1 and r.vertex[i] == -1
        plane = r.case == geo.PLANE
        np.testing.assert_allclose(r.distance[plane], np.abs(r.signed_distance[plane]), atol=1e-14)


def test_point_triangle_closest_lies_on_triangle():
    rng = np.random.default_rng(RNG_SEED + 2)
    for _ in range(10):
        a, b, c = random_triangle(rng)
        p = rng.normal(size=(50, 3)) * 0.6
        r = gref.point_triangle(p, a, b, c)
        w = r.weights
        assert np.all(w >= -1e-12)
        np.testing.assert_allclose(w.sum(axis=1), 1.0, atol=1e-12)
        np.testing.assert_allclose(w @ np.stack([a, b, c]), r.closest, atol=1e-12)
        np.testing.assert_allclose((r.closest - a) @ r.normal[0], 0.0, atol=1e-12)
        np.testing.assert_allclose(np.linalg.norm(p - r.closest, axis=1), r.distance, atol=1e-12)
        # The vertex and edge cases put their weight on the right vertices.
        for i in np.flatnonzero(r.case == geo.POINT):
            assert w[i, r.vertex[i]] == pytest.approx(1.0)
        for i in np.flatnonzero(r.case == geo.SEGMENT):
            k = r.edge[i]
            assert w[i, k] + w[i, (k + 1) % 3] == pytest.approx(1.0)
            assert 0.0 < w[i, k] < 1.0


def test_triangle_normal_orientation_and_signed_distance_flip():
    a, b, c = np.eye(3)  # right-hand rule: normal along (1, 1, 1)
    r = gref.point_triangle([1.0, 1.0, 1.0], a, b, c)
    np.testing.assert_allclose(r.normal, np.ones(3) / np.sqrt(3))
    rng = np.random.default_rng(RNG_SEED + 3)
    for _ in range(20):
        a, b, c = random_triangle(rng)
        w = rng.dirichlet([2, 2, 2])
        q = w @ np.stack([a, b, c])
        n = np.cross(b - a, c - a)
        n /= np.linalg.norm(n)
        h = rng.uniform(0.01, 0.5)
        up = gref.point_triangle(q + h * n, a, b, c)
        down = gref.point_triangle(q - h * n, a, b, c)
        assert up.case == down.case == geo.PLANE
        assert up.signed_distance == pytest.approx(h)
        assert down.signed_distance == pytest.approx(-h)
        np.testing.assert_allclose(up.closest, q, atol=1e-12)
        np.testing.assert_allclose(down.closest, q, atol=1e-12)
        # Swapping two vertices flips the orientation.
        swapped = gref.point_triangle(q + h * n, b, a, c)
        assert swapped.signed_distance == pytest.approx(-h)


def test_torso_normal_points_the_way_the_person_faces():
    a, b, c = (UPRIGHT[j] for j in sk.TORSO_TRIANGLE)
    r = gref.point_triangle(UPRIGHT[sk.TORSO] + np.array([1.0, 0.0, 0.1]), a, b, c)
    assert r.normal[0] > 0.99  # the person faces +x
    assert r.signed_distance > 0 and r.case == geo.PLANE


@pytest.mark.parametrize(
    "tri",
    [
        "collinear",
        "two_equal",
        "all_equal",
    ],
)
def test_point_triangle_degenerate(tri):
    rng = np.random.default_rng(RNG_SEED + 4)
    a, b = rng.normal(size=(2, 3)) * 0.4
    if tri == "collinear":
        c = a + 0.3 * (b - a)
        samples = dense_segment(a, b)
    elif tri == "two_equal":
        b, c = a.copy(), b
        samples = dense_segment(a, c)
    else:
        b, c = a.copy(), a.copy()
        samples = a[None]
    p = rng.normal(size=(30, 3)) * 0.6
    r = gref.point_triangle(p, a, b, c)
    assert r.degenerate.all()
    assert not (r.case == geo.PLANE).any()
    assert np.isnan(r.signed_distance).all() and np.isnan(r.normal).all()
    ref = brute_min(p, samples)
    spacing = np.linalg.norm(samples[-1] - samples[0]) / max(len(samples) - 1, 1)
    assert np.all(r.distance <= ref + 1e-12)
    assert np.all(ref - r.distance <= spacing + 1e-12)
    np.testing.assert_allclose(np.linalg.norm(p - r.closest, axis=1), r.distance, atol=1e-12)


def test_vectorised_primitives_equal_single_calls():
    rng = np.random.default_rng(RNG_SEED + 5)
    p = rng.normal(size=(12, 3))
    a, b, c = (rng.normal(size=(12, 3)) for _ in range(3))
    vec = {
        "pp": gref.point_point(p, a),
        "ps": gref.point_segment(p, a, b),
        "pt": gref.point_triangle(p, a, b, c),
    }
    for i in range(len(p)):
        single = {
            "pp": gref.point_point(p[i], a[i]),
            "ps": gref.point_segment(p[i], a[i], b[i]),
            "pt": gref.point_triangle(p[i], a[i], b[i], c[i]),
        }
        for key, res in single.items():
            for name, value in vars(res).items():
                np.testing.assert_allclose(
                    getattr(vec[key], name)[i], value, atol=1e-15, err_msg=name
                )
                assert np.shape(value) == np.shape(getattr(vec[key], name)[i])
    # Broadcasting: (N, 1, 3) points against (M, 3) triangles.
    tri = gref.point_triangle(p[:, None], a[None, :4], b[None, :4], c[None, :4])
    assert tri.distance.shape == (12, 4) and tri.closest.shape == (12, 4, 3)
    assert tri.distance[3, 2] == pytest.approx(gref.point_triangle(p[3], a[2], b[2], c[2]).distance)


def test_primitive_input_errors():
    with pytest.raises(ValueError, match=r"\(\.\.\., 3\)"):
        gref.point_segment([1.0, 2.0], [0.0, 0.0, 0.0], [1.0, 0.0, 0.0])


# ---------------------------------------------------------------------------------------------
# Gradients used by the VFI Jacobians
# ---------------------------------------------------------------------------------------------
def test_squared_distance_gradient_is_two_p_minus_closest():
    rng = np.random.default_rng(RNG_SEED + 6)
    a, b, c = random_triangle(rng)
    seen = set()
    for q, _case, _ in _triangle_queries(rng, a, b, c):
        r = gref.point_triangle(q, a, b, c)
        grad = finite_diff_grad(lambda x: gref.point_triangle(x, a, b, c).distance ** 2, q)
        np.testing.assert_allclose(grad, 2 * (q - r.closest), atol=1e-7)
        seen.add(int(r.case))
    assert seen == {geo.POINT, geo.SEGMENT, geo.PLANE}
    for p in (rng.normal(size=3), a - 0.3 * (b - a) + 0.1):  # interior and endpoint segment cases
        rs = gref.point_segment(p, a, b)
        grad = finite_diff_grad(lambda x: gref.point_segment(x, a, b).distance ** 2, p)
        np.testing.assert_allclose(grad, 2 * (p - rs.closest), atol=1e-7)
    p = rng.normal(size=3)
    grad = finite_diff_grad(lambda x: gref.point_point(x, a).distance ** 2, p)
    np.testing.assert_allclose(grad, 2 * (p - a), atol=1e-7)


def test_signed_plane_distance_gradient_is_the_normal():
    rng = np.random.default_rng(RNG_SEED + 7)
    for _ in range(5):
        a, b, c = random_triangle(rng)
        p = rng.normal(size=3)
        grad = finite_diff_grad(
            lambda x, a=a, b=b, c=c: gref.point_triangle(x, a, b, c).signed_distance, p
        )
        np.testing.assert_allclose(grad, gref.point_triangle(p, a, b, c).normal, atol=1e-8)


def test_skeleton_gradient_of_critical_rows():
    rng = np.random.default_rng(RNG_SEED + 8)
    poses = random_poses(rng, 3)
    for p in rng.normal(size=(6, 3)) * 0.3 + UPRIGHT[sk.TORSO] + np.array([0.35, 0.0, 0.1]):
        rm = gref.skeleton_distances(p, poses).region_min()
        for g in range(3):
            pose, prim = rm.pose[0, g], rm.primitive[0, g]

            def f(x, pose=pose, prim=prim):
                return gref.skeleton_distances(x, poses).distance[0, pose, prim]

            if rm.case[0, g] == geo.PLANE:
                np.testing.assert_allclose(
                    rm.signed_distance[0, g], np.sign(rm.signed_distance[0, g]) * rm.distance[0, g]
                )
                grad_signed = np.sign(rm.signed_distance[0, g]) * rm.normal[0, g]
                np.testing.assert_allclose(finite_diff_grad(f, p), grad_signed, atol=1e-7)
            else:
                grad = finite_diff_grad(lambda x, f=f: f(x) ** 2, p)
                np.testing.assert_allclose(grad, 2 * (p - rm.closest[0, g]), atol=1e-7)


# ---------------------------------------------------------------------------------------------
# Skeleton level
# ---------------------------------------------------------------------------------------------
def test_primitive_tables_follow_the_skeleton():
    assert geo.N_PRIMITIVES == 17 and geo.PRIMITIVE_NAMES[-1] == "torso_triangle"
    assert geo.REGION_MASK.shape == (3, 17)
    assert (geo.REGION_MASK.sum(axis=0) == 1).all()
    head = sk.REGIONS.index("head")
    assert set(np.flatnonzero(geo.REGION_MASK[head])) == {sk.HEAD, sk.N_JOINTS + 0}
    torso = sk.REGIONS.index("torso")
    assert geo.REGION_MASK[torso, geo.TRIANGLE_INDEX]
    assert geo.EDGES[:7] == sk.SEGMENTS and len(geo.EDGES) == 10


def test_skeleton_distances_equal_primitive_calls():
    rng = np.random.default_rng(RNG_SEED + 9)
    poses = random_poses(rng, 4)
    pts = rng.normal(size=(3, 3)) * 0.4 + UPRIGHT[sk.TORSO] + np.array([0.3, 0.0, 0.0])
    pts[0] = poses[0, list(sk.TORSO_TRIANGLE)].mean(axis=0) + np.array(
        [0.2, 0.0, 0.0]
    )  # in front of the chest
    sd = gref.skeleton_distances(pts, poses)
    assert sd.distance.shape == (3, 4, 17) and sd.closest.shape == (3, 4, 17, 3)
    for e, p in enumerate(pts):
        for q, pose in enumerate(poses):
            for j in range(sk.N_JOINTS):
                rp = gref.point_point(p, pose[j])
                assert sd.distance[e, q, j] == pytest.approx(float(rp.distance), abs=1e-14)
                assert sd.case[e, q, j] == geo.POINT and sd.joint[e, q, j] == j
                np.testing.assert_allclose(sd.closest[e, q, j], pose[j])
            for s, (ja, jb) in enumerate(sk.SEGMENTS):
                k = sk.N_JOINTS + s
                rs = gref.point_segment(p, pose[ja], pose[jb])
                assert sd.distance[e, q, k] == pytest.approx(float(rs.distance), abs=1e-14)
                assert sd.case[e, q, k] == rs.case
                np.testing.assert_allclose(sd.closest[e, q, k], rs.closest, atol=1e-14)
                np.testing.assert_allclose(
                    sd.weights[e, q, k], np.array([1 - rs.t, rs.t, 0.0]), atol=1e-14
                )
                if rs.case == geo.POINT:
                    assert sd.joint[e, q, k] == (ja, jb)[int(rs.vertex)]
                else:
                    assert sd.edge[e, q, k] == s
            ta, tb, tc = (pose[j] for j in sk.TORSO_TRIANGLE)
            rt = gref.point_triangle(p, ta, tb, tc)
            k = geo.TRIANGLE_INDEX
            assert sd.distance[e, q, k] == pytest.approx(float(rt.distance), abs=1e-14)
            assert sd.case[e, q, k] == rt.case
            np.testing.assert_allclose(sd.closest[e, q, k], rt.closest, atol=1e-14)
            np.testing.assert_allclose(sd.weights[e, q, k], rt.weights, atol=1e-12)
            assert sd.triangle_signed_distance[e, q] == pytest.approx(float(rt.signed_distance))
            np.testing.assert_allclose(sd.triangle_normal[q], rt.normal)
            if rt.case == geo.POINT:
                assert sd.joint[e, q, k] == sk.TORSO_TRIANGLE[int(rt.vertex)]
            elif rt.case == geo.SEGMENT:
                assert geo.EDGES[sd.edge[e, q, k]] == geo.TRIANGLE_EDGES[int(rt.edge)]
    assert sd.case[0, 0, geo.TRIANGLE_INDEX] == geo.PLANE
    seen = set(sd.case[:, :, sk.N_JOINTS :].ravel().tolist())
    assert seen == {geo.POINT, geo.SEGMENT, geo.PLANE}
    # Closest points are the weighted sums of the primitives' joints.
    joints = sd.poses[:, np.maximum(geo.PRIMITIVE_JOINTS, 0)]  # (P, 17, 3, 3)
    np.testing.assert_allclose(
        np.einsum("epkc,pkcx->epkx", sd.weights, joints), sd.closest, atol=1e-12
    )


def test_prepared_primitives_and_single_pose_shapes():
    rng = np.random.default_rng(RNG_SEED + 10)
    poses = random_poses(rng, 5)
    pts = rng.normal(size=(2, 3))
    raw = gref.skeleton_distances(pts, poses)
    prepared = gref.skeleton_distances(pts, gref.human_primitives(poses))
    np.testing.assert_array_equal(raw.distance, prepared.distance)
    one = gref.skeleton_distances(pts[0], poses[2])
    assert one.distance.shape == (1, 1, 17)
    np.testing.assert_allclose(one.distance[0, 0], raw.distance[0, 2])
    with pytest.raises(ValueError, match="valid"):
        gref.skeleton_distances(pts, gref.human_primitives(poses), valid=np.ones(9, bool))


def test_region_min_equals_dense_body_brute_force():
    rng = np.random.default_rng(RNG_SEED + 11)
    poses = random_poses(rng, 3)
    pts = rng.normal(size=(8, 3)) * 0.35 + UPRIGHT[sk.TORSO] + np.array([0.3, 0.0, 0.1])
    rm = gref.skeleton_distances(pts, poses).region_min()
    om = gref.overall_min(gref.skeleton_distances(pts, poses))
    assert rm.distance.shape == (8, 3) and rm.closest.shape == (8, 3, 3)
    ref = np.full((8, 3), np.inf)
    ref_pose = np.zeros((8, 3), dtype=int)
    for q, pose in enumerate(poses):
        samples, region = dense_body(pose)
        d = np.sqrt(((pts[:, None] - samples[None]) ** 2).sum(-1))  # (8, M)
        for r in range(3):
            dr = d[:, region == r].min(axis=1)
            better = dr < ref[:, r]
            ref[better, r] = dr[better]
            ref_pose[better, r] = q
    assert np.all(rm.distance <= ref + 1e-12)
    assert np.all(ref - rm.distance <= 2e-3)  # the triangle grid's cell size
    np.testing.assert_allclose(om.distance, rm.distance.min(axis=1))
    np.testing.assert_allclose(gref.region_distances(pts, poses), rm.distance)
    # The reported primitive, pose and closest point are consistent.
    for e in range(8):
        for g in range(3):
            assert geo.REGION_MASK[g, rm.primitive[e, g]]
            assert np.linalg.norm(pts[e] - rm.closest[e, g]) == pytest.approx(rm.distance[e, g])
    assert not rm.missing.any() and not om.missing


def test_region_min_reports_honest_cases():
    pose = UPRIGHT.copy()
    # In front of the chest (plane), beside the upper arm (segment), beyond the hand (point).
    chest = pose[sk.TORSO] + np.array([0.3, 0.0, 0.12])
    rm = gref.skeleton_distances(chest, pose).region_min()
    torso = sk.REGIONS.index("torso")
    assert rm.case[0, torso] == geo.PLANE and rm.primitive[0, torso] == geo.TRIANGLE_INDEX
    assert rm.signed_distance[0, torso] == pytest.approx(rm.distance[0, torso])
    assert rm.normal[0, torso, 0] > 0.99
    arm_mid = 0.5 * (pose[sk.L_SHOULDER] + pose[sk.L_ELBOW]) + np.array([0.0, 0.2, 0.0])
    rm = gref.skeleton_distances(arm_mid, pose).region_min()
    arms = sk.REGIONS.index("arms")
    assert rm.case[0, arms] == geo.SEGMENT
    assert geo.EDGES[rm.edge[0, arms]] == (sk.L_SHOULDER, sk.L_ELBOW)
    assert np.isnan(rm.signed_distance[0, arms])
    beyond_hand = pose[sk.R_HAND] + 0.3 * (pose[sk.R_HAND] - pose[sk.R_ELBOW])
    rm = gref.skeleton_distances(beyond_hand, pose).region_min()
    assert rm.case[0, arms] == geo.POINT and rm.joint[0, arms] == sk.R_HAND
    # A segment whose closest point is its endpoint reports the point case too.
    sd = gref.skeleton_distances(beyond_hand, pose)
    forearm = sk.N_JOINTS + sk.SEGMENT_NAMES.index("right_forearm")
    assert sd.case[0, 0, forearm] == geo.POINT and sd.joint[0, 0, forearm] == sk.R_HAND


def test_d_safe_aware_argmin_picks_smallest_margin():
    rng = np.random.default_rng(RNG_SEED + 12)
    poses = random_poses(rng, 6)
    pts = rng.normal(size=(5, 3)) * 0.3 + UPRIGHT[sk.TORSO] + np.array([0.4, 0.0, 0.0])
    d_safe = rng.uniform(0.0, 0.3, size=(6, 9))
    region_safe = np.array([0.05, 0.15, 0.25])
    sd = gref.skeleton_distances(pts, poses)
    rm = sd.region_min(d_safe=d_safe, d_safe_region=region_safe)
    # Brute force: safe distance interpolated with the closest point's weights.
    ds_joint = d_safe[:, np.maximum(geo.PRIMITIVE_JOINTS, 0)]  # (P, 17, 3)
    ds = (sd.weights * ds_joint[None]).sum(-1) + region_safe[geo.PRIMITIVE_REGION]
    margin = sd.distance - ds
    for e in range(5):
        for g in range(3):
            m = np.where(geo.REGION_MASK[g][None], margin[e], np.inf)
            q, k = np.unravel_index(np.argmin(m), m.shape)
            assert (rm.pose[e, g], rm.primitive[e, g]) == (q, k)
            assert rm.margin[e, g] == pytest.approx(m[q, k])
            assert rm.d_safe[e, g] == pytest.approx(ds[e, q, k])
    om = sd.overall_min(d_safe=d_safe, d_safe_region=region_safe)
    np.testing.assert_allclose(om.margin, rm.margin.min(axis=1))
    # The safe distances matter: some choices differ from the purely geometric ones.
    plain = sd.region_min()
    assert (plain.primitive != rm.primitive).any() or (plain.pose != rm.pose).any()


def test_d_safe_changes_the_critical_pose_and_interpolates():
    near = UPRIGHT.copy()
    far = UPRIGHT + np.array([0.05, 0.0, 0.0])  # 5 cm closer to a robot in front
    p = UPRIGHT[sk.HEAD] + np.array([0.5, 0.0, 0.0])
    poses = np.stack([near, far])
    head = sk.REGIONS.index("head")
    sd = gref.skeleton_distances(p, poses)
    assert sd.region_min().pose[0, head] == 1  # geometrically closest
    d_safe = np.zeros((2, 9))
    d_safe[0, sk.HEAD] = 0.2  # an uncertain head in pose 0 is more critical
    rm = sd.region_min(d_safe=d_safe)
    assert rm.pose[0, head] == 0 and rm.d_safe[0, head] == pytest.approx(0.2)
    # On a segment the safe distance is interpolated at the closest point's parameter.
    seg_pose = UPRIGHT.copy()
    a, b = seg_pose[sk.L_SHOULDER], seg_pose[sk.L_ELBOW]
    q = a + 0.25 * (b - a) + np.array([0.0, 0.3, 0.0])
    sd = gref.skeleton_distances(q, seg_pose)
    k = sk.N_JOINTS + sk.SEGMENT_NAMES.index("left_upper_arm")
    t = sd.weights[0, 0, k, 1]
    ds = np.zeros(9)
    ds[sk.L_SHOULDER], ds[sk.L_ELBOW] = 0.1, 0.3
    full = gref._safe_distances(sd, ds, None)
    assert full is not None
    assert 0.0 < t < 1.0
    assert full[0, 0, k] == pytest.approx((1 - t) * 0.1 + t * 0.3)
    # Inside the torso triangle it is the barycentric combination.
    a, b, c = (seg_pose[j] for j in sk.TORSO_TRIANGLE)
    front = (0.5 * a + 0.3 * b + 0.2 * c) + np.array([0.25, 0.0, 0.0])
    tri = gref.point_triangle(front, a, b, c)
    assert tri.case == geo.PLANE
    ds = np.zeros(9)
    ds[list(sk.TORSO_TRIANGLE)] = [0.1, 0.2, 0.4]
    full = gref._safe_distances(gref.skeleton_distances(front, seg_pose), ds, None)
    assert full is not None
    assert full[0, 0, geo.TRIANGLE_INDEX] == pytest.approx(float(tri.weights @ [0.1, 0.2, 0.4]))
    np.testing.assert_allclose(tri.weights, [0.5, 0.3, 0.2], atol=1e-12)


def test_invalid_joints_are_excluded_and_flagged():
    pose = UPRIGHT.copy()
    p = pose[sk.L_HAND] + np.array([0.02, 0.0, 0.0])  # right next to the left hand
    valid = np.ones(9, bool)
    valid[sk.L_HAND] = False
    sd = gref.skeleton_distances(p, pose, valid)
    hand, forearm = sk.L_HAND, sk.N_JOINTS + sk.SEGMENT_NAMES.index("left_forearm")
    assert np.isnan(sd.distance[0, 0, [hand, forearm]]).all()
    assert (sd.case[0, 0, [hand, forearm]] == geo.MISSING).all()
    assert np.isnan(sd.closest[0, 0, hand]).all()
    assert not sd.primitive_valid[0, [hand, forearm]].any()
    assert np.isfinite(sd.distance[0, 0, sk.L_ELBOW])
    rm = sd.region_min()
    arms = sk.REGIONS.index("arms")
    assert not rm.missing.any()  # the rest of the arm is still there
    assert rm.primitive[0, arms] not in (hand, forearm)
    # The same through a NaN position instead of the mask.
    nan_pose = pose.copy()
    nan_pose[sk.L_HAND] = np.nan
    np.testing.assert_array_equal(
        np.isnan(gref.skeleton_distances(p, nan_pose).distance), np.isnan(sd.distance)
    )
    # A whole region lost: NaN distance and the flag, never "far away".
    lost = np.ones(9, bool)
    lost[[sk.HEAD]] = False
    sd = gref.skeleton_distances(p, pose, lost)
    head = sk.REGIONS.index("head")
    rm = sd.region_min(d_safe_region=[0.1, 0.2, 0.3])
    assert rm.missing[head] and sd.missing_regions[head]
    assert np.isnan(rm.distance[0, head]) and np.isnan(rm.margin[0, head])
    assert (
        rm.primitive[0, head] == -1 and rm.pose[0, head] == -1 and rm.case[0, head] == geo.MISSING
    )
    assert np.isnan(gref.region_distances(p, pose, lost)[0, head])
    assert np.isfinite(rm.distance[0, [0, 1]]).all()
    # Lost in the current pose but present in a predicted one: that one is used.
    poses = np.stack([pose, pose + np.array([0.0, 0.0, 0.01])])
    valid2 = np.ones((2, 9), bool)
    valid2[0, sk.HEAD] = False
    sd = gref.skeleton_distances(p, poses, valid2)
    assert sd.region_missing[0, head] and not sd.missing_regions[head]
    assert sd.region_min().pose[0, head] == 1
    # Nothing valid at all.
    none = gref.skeleton_distances(p, pose, np.zeros(9, bool))
    assert none.missing_regions.all() and none.overall_min().missing
    assert np.isnan(none.overall_min().distance).all()


def test_d_safe_must_be_finite_at_valid_joints():
    sd = gref.skeleton_distances([1.0, 0.0, 1.0], UPRIGHT)
    bad = np.zeros(9)
    bad[3] = np.nan
    with pytest.raises(ValueError, match="finite"):
        sd.region_min(d_safe=bad)
    valid = np.ones(9, bool)
    valid[3] = False
    sd = gref.skeleton_distances([1.0, 0.0, 1.0], UPRIGHT, valid)
    assert np.isfinite(sd.region_min(d_safe=bad).margin).all()  # NaN at an invalid joint is fine


def test_skeleton_input_errors():
    with pytest.raises(ValueError, match="finite"):
        gref.skeleton_distances([np.nan, 0.0, 0.0], UPRIGHT)
    with pytest.raises(ValueError, match="points"):
        gref.skeleton_distances(np.zeros((2, 2)), UPRIGHT)
    with pytest.raises(ValueError, match="poses"):
        gref.skeleton_distances(np.zeros(3), np.zeros((8, 3)))
    with pytest.raises(ValueError, match="boolean"):
        gref.skeleton_distances(np.zeros(3), UPRIGHT, np.ones(9))
    with pytest.raises(ValueError, match="shape"):
        gref.skeleton_distances(np.zeros(3), UPRIGHT, np.ones(8, bool))
    with pytest.raises(ValueError, match="d_safe_region"):
        gref.skeleton_distances(np.zeros(3), UPRIGHT).region_min(d_safe_region=[0.1, 0.2])


def test_single_queries_return_arrays():
    results = (
        gref.point_point([1.0, 2.0, 3.0], [0.0, 0.0, 0.0]),
        gref.point_segment([1.0, 2.0, 3.0], [0.0, 0.0, 0.0], [1.0, 0.0, 0.0]),
        gref.point_triangle([1.0, 2.0, 3.0], [0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]),
    )
    for res in results:
        for name, value in vars(res).items():
            assert isinstance(value, np.ndarray), name
        assert res.distance.shape == () and res.closest.shape == (3,)
