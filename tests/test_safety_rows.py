"""VFI rows of the safety filter against finite differences (and DQ Robotics where installed).

For a row of robot entity ``e`` and region ``r``, ``D(q)`` is the squared distance (point and
segment cases) or the plane distance (plane case) from the entity at ``q`` to the same closest
primitive of the same pose; ``J_D = -G[row]`` must be its gradient, ``h`` must be
``eta_d (D - D_safe)`` (+ ``dD/dt`` with ``use_zeta``). The human poses are built around the
entity so that each case (thesis 5.2.3) is hit on purpose, and the case code is asserted.
"""

from dataclasses import dataclass
from functools import cache

import numpy as np
import pytest
from people import STANDING

from hri_gym import geometry as geo
from hri_gym.humans import skeleton as sk
from hri_gym.robot.model import RobotModel
from hri_gym.safety.constraints import FloorConstraint, HumanDistanceConstraint

ENTITIES = ("ee", "joint6", "joint5")
N_Q = 4  # random configurations per (entity, case)
STEP = 1e-6  # central differences in q (rad) and in time (s)
RTOL = 1e-6
ARMS, TORSO_R, HEAD_R = (sk.REGIONS.index(name) for name in ("arms", "torso", "head"))

# The person of tests/people.py with the left forearm forward (the person faces -x).
BENT = STANDING.copy()
BENT[sk.L_HAND] = BENT[sk.L_ELBOW] + [-0.28, 0.0, 0.0]


@cache
def robot() -> RobotModel:
    return RobotModel.panda()


def random_q(rng: np.random.Generator) -> np.ndarray:
    lim = robot().limits
    span = lim.q_max - lim.q_min
    return rng.uniform(lim.q_min + 0.05 * span, lim.q_max - 0.05 * span)


def unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def rotation(rng: np.random.Generator, tilt: float = 0.3) -> np.ndarray:
    """A random yaw and a tilt of up to ``tilt`` rad about x and y."""
    def rot(axis: int, angle: float) -> np.ndarray:
        c, s = np.cos(angle), np.sin(angle)
        i, j = [k for k in range(3) if k != axis]
        m = np.eye(3)
        m[i, i], m[i, j], m[j, i], m[j, j] = c, -s, s, c
        return m

    yaw, tx, ty = rng.uniform(-np.pi, np.pi), *rng.uniform(-tilt, tilt, 2)
    return rot(2, yaw) @ rot(1, ty) @ rot(0, tx)


def in_cone(rng: np.random.Generator, axis: np.ndarray, max_angle: float) -> np.ndarray:
    """A unit vector within ``max_angle`` rad of ``axis``."""
    axis = unit(axis)
    other = unit(np.cross(axis, rng.normal(size=3)))
    angle = rng.uniform(0.0, max_angle)
    turn = rng.uniform(-np.pi, np.pi)
    side = np.cos(turn) * other + np.sin(turn) * np.cross(axis, other)
    return np.cos(angle) * axis + np.sin(angle) * side


def triangle_normal(pose: np.ndarray) -> np.ndarray:
    a, b, c = (pose[j] for j in sk.TORSO_TRIANGLE)
    return unit(np.cross(b - a, c - a))


# ---------------------------------------------------------------------------------------------
# Deliberate cases, built in the person's frame: (region, case, primitive joints, anchor on the
# primitive, unit direction from the anchor towards the robot point, distance).
# ---------------------------------------------------------------------------------------------
def case_point_hand(x, rng):
    return ARMS, geo.POINT, (sk.L_HAND,), x[sk.L_HAND], in_cone(rng, x[sk.L_HAND] - x[sk.L_ELBOW], 0.5), rng.uniform(0.08, 0.3)


def case_point_head(x, rng):
    return HEAD_R, geo.POINT, (sk.HEAD,), x[sk.HEAD], in_cone(rng, x[sk.HEAD] - x[sk.NECK], 0.5), rng.uniform(0.08, 0.3)


def case_point_vertex(x, rng):  # the triangle's torso vertex
    return TORSO_R, geo.POINT, (sk.TORSO,), x[sk.TORSO], in_cone(rng, np.array([0.0, 0.0, -1.0]), 0.5), rng.uniform(0.08, 0.3)


def case_segment(x, rng):  # inside the left forearm, beside it, outwards and down
    a, b = x[sk.L_ELBOW], x[sk.L_HAND]
    axis = unit(b - a)
    out = unit(np.cross(axis, [0.0, 0.0, 1.0]))  # horizontal, perpendicular to the forearm
    out *= np.sign(out @ (a - x[sk.TORSO]))  # away from the body
    down = unit(np.cross(out, axis))
    down *= -np.sign(down[2])
    angle = rng.uniform(-0.3, 1.0)  # from outwards (0) to mostly down
    direction = np.cos(angle) * out + np.sin(angle) * down
    return ARMS, geo.SEGMENT, (sk.L_ELBOW, sk.L_HAND), a + rng.uniform(0.4, 0.7) * (b - a), direction, rng.uniform(0.08, 0.15)


def case_edge(x, rng):  # inside the triangle's right shoulder - torso edge, outside the triangle
    a, b = x[sk.R_SHOULDER], x[sk.TORSO]
    n = triangle_normal(x)
    out = unit(np.cross(b - a, n))
    out *= np.sign(out @ (a - x[sk.L_SHOULDER]))  # away from the third vertex
    angle = rng.uniform(-1.0, 1.0)  # towards the front or the back of the plane
    direction = np.cos(angle) * out + np.sin(angle) * n
    return TORSO_R, geo.SEGMENT, (sk.R_SHOULDER, sk.TORSO), a + rng.uniform(0.3, 0.7) * (b - a), direction, rng.uniform(0.08, 0.2)


def case_plane(x, rng):  # in front of (or behind) the torso triangle
    # Well inside, and well below the shoulder line (the neck-shoulder segments of the torso
    # region run along it): weights (left shoulder, right shoulder, torso).
    w_torso, split = rng.uniform(0.35, 0.7), rng.uniform(0.15, 0.85)
    w = np.array([split * (1 - w_torso), (1 - split) * (1 - w_torso), w_torso])
    anchor = w @ x[list(sk.TORSO_TRIANGLE)]
    side = rng.choice([-1.0, 1.0])
    return TORSO_R, geo.PLANE, sk.TORSO_TRIANGLE, anchor, side * triangle_normal(x), rng.uniform(0.08, 0.3)


CASES = {
    "point_hand": case_point_hand,
    "point_head": case_point_head,
    "point_vertex": case_point_vertex,
    "segment": case_segment,
    "triangle_edge": case_edge,
    "plane": case_plane,
}


def place_person(case: str, p: np.ndarray, rng: np.random.Generator):
    """A person (9, 3) placed so that robot point ``p`` meets ``case``; with the case's region,
    code, primitive joints and the closest place (world frame)."""
    local = BENT * rng.uniform(0.9, 1.1) + rng.normal(scale=0.003, size=BENT.shape)
    region, code, joints, anchor, direction, dist = CASES[case](local, rng)
    rot = rotation(rng)
    world = (local - anchor - dist * direction) @ rot.T + p
    return world, region, code, joints, p - dist * (rot @ direction)


def squared_or_plane_distance(p: np.ndarray, pose: np.ndarray, code: int, joints, side: float = 1.0) -> float:
    """``D`` of the row: to the joint, to the segment's line, or signed to the triangle's plane."""
    if code == geo.POINT:
        r = p - pose[joints[0]]
        return float(r @ r)
    if code == geo.SEGMENT:
        a, b = pose[joints[0]], pose[joints[1]]
        u = unit(b - a)
        r = (p - a) - ((p - a) @ u) * u
        return float(r @ r)
    return float(side * (p - pose[joints[0]]) @ triangle_normal(pose))


def gradient_fd(f, x: np.ndarray, step: float = STEP) -> np.ndarray:
    out = np.empty(x.shape[0])
    for i in range(x.shape[0]):
        dx = np.zeros_like(x)
        dx[i] = step
        out[i] = (f(x + dx) - f(x - dx)) / (2 * step)
    return out


@dataclass(frozen=True)
class Setup:
    """One deliberate case: a configuration, the entity there, the person placed around it."""

    rng: np.random.Generator
    q: np.ndarray  # (7,) rad
    p: np.ndarray  # (3,) the entity's position
    jac: np.ndarray  # (3, 7) its translation Jacobian
    pose: np.ndarray  # (9, 3) the person
    region: int
    code: int  # the case code meant: POINT, SEGMENT or PLANE
    joints: tuple[int, ...]  # the primitive's joints
    closest: np.ndarray  # (3,) the closest place on the person
    side: float  # plane case: the sign of the robot's side of the torso plane


def setup_case(entity: str, case: str, seed: int) -> Setup:
    rng = np.random.default_rng(seed)
    model = robot()
    q = random_q(rng)
    p = model.frame_position(entity, q)
    jac = model.frame_jacobian(entity, q)
    pose, region, code, joints, closest = place_person(case, p, rng)
    side = 1.0
    if code == geo.PLANE:
        side = float(np.sign((p - pose[joints[0]]) @ triangle_normal(pose)))
    return Setup(rng, q, p, jac, pose, region, code, joints, closest, side)


# ---------------------------------------------------------------------------------------------
# Jacobians and h per entity and case
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("case", list(CASES))
@pytest.mark.parametrize("entity", ENTITIES)
def test_row_jacobian_matches_finite_differences(entity, case):
    model = robot()
    for k in range(N_Q):
        c = setup_case(entity, case, 1000 * k + 17)
        ds_region = c.rng.uniform(0.02, 0.3, 3)
        eta = c.rng.uniform(0.5, 5.0)
        crit = geo.SkeletonObstacle(c.pose, d_safe_region=ds_region).query(c.p)
        assert crit.case[0, c.region] == c.code, (entity, case, k)
        np.testing.assert_allclose(crit.closest[0, c.region], c.closest, rtol=0, atol=1e-9)
        g, h, regions = HumanDistanceConstraint(eta_d=eta).compute_rows(crit, c.jac[None])
        assert g.shape == (3, 7) and h.shape == (3,)
        np.testing.assert_array_equal(regions, [0, 1, 2])

        def dist_at(qq, c=c):
            return squared_or_plane_distance(model.frame_position(entity, qq), c.pose, c.code, c.joints, c.side)

        d0 = dist_at(c.q)
        assert d0 > 0
        fd = gradient_fd(dist_at, c.q)
        grad_p = 2 * (c.p - c.closest) if c.code != geo.PLANE else c.side * triangle_normal(c.pose)
        scale = np.linalg.norm(grad_p) * np.linalg.norm(c.jac, 2)
        err = np.abs(fd - (-g[c.region])).max() / scale  # J_D = -G row
        assert err <= RTOL, (entity, case, k, err)
        # h = eta_d (D - D_safe), D_safe = d_safe^2 (point, segment) or d_safe (plane)
        d_safe = ds_region[c.region]
        expected_h = eta * ((d0 - d_safe) if c.code == geo.PLANE else (d0 - d_safe**2))
        assert abs(h[c.region] - expected_h) <= 1e-12 * max(1.0, abs(expected_h))


@pytest.mark.parametrize("case", list(CASES))
def test_zeta_is_the_time_derivative_of_d(case):
    for k in range(N_Q):
        c = setup_case(ENTITIES[k % len(ENTITIES)], case, 1000 * k + 29)
        for rigid in (True, False):
            shape = c.pose.shape
            vel = np.broadcast_to(c.rng.normal(size=3), shape) if rigid else c.rng.normal(size=shape)
            crit = geo.SkeletonObstacle(c.pose, d_safe_region=[0.1] * 3, velocities=vel).query(c.p)
            assert crit.case[0, c.region] == c.code
            if rigid:
                np.testing.assert_allclose(crit.velocity[0], np.broadcast_to(vel[0], (3, 3)), atol=1e-12)
            _, h0, _ = HumanDistanceConstraint(eta_d=2.0).compute_rows(crit, c.jac[None])
            _, h1, _ = HumanDistanceConstraint(eta_d=2.0, use_zeta=True).compute_rows(crit, c.jac[None])

            def dist_at(t, c=c, vel=vel):  # the person moved by vel * t
                return squared_or_plane_distance(c.p, c.pose + t * vel, c.code, c.joints, c.side)

            d_dot = (dist_at(STEP) - dist_at(-STEP)) / (2 * STEP)
            grad_scale = 2 * np.linalg.norm(c.p - c.closest) if c.code != geo.PLANE else 1.0
            err = abs((h1 - h0)[c.region] - d_dot) / (grad_scale * np.abs(vel).max())
            assert err <= RTOL, (case, k, rigid, err)


def test_zeta_is_negative_while_the_person_approaches():
    c = setup_case("ee", "plane", 5)
    towards = unit(c.p - c.closest)
    for speed, sign in ((0.5, -1.0), (-0.5, 1.0)):
        vel = np.broadcast_to(speed * towards, c.pose.shape)
        crit = geo.SkeletonObstacle(c.pose, velocities=vel).query(c.p)
        _, h0, _ = HumanDistanceConstraint().compute_rows(crit, c.jac[None])
        _, h1, _ = HumanDistanceConstraint(use_zeta=True).compute_rows(crit, c.jac[None])
        assert np.sign(h1[c.region] - h0[c.region]) == sign
        assert abs(h1[c.region] - h0[c.region] + speed) <= 1e-12  # plane: dD/dt = -n . v


# ---------------------------------------------------------------------------------------------
# Row selection: one Jacobian, regions off
# ---------------------------------------------------------------------------------------------
def random_scene(seed: int):
    """Three entities at a random configuration and a person near them."""
    rng = np.random.default_rng(seed)
    model = robot()
    q = random_q(rng)
    model.forward(q)
    points = np.array([model.frame_position(e) for e in ENTITIES])
    jacs = np.array([model.frame_jacobian(e) for e in ENTITIES])
    rot = rotation(rng)
    centre = points.mean(axis=0) + unit(rng.normal(size=3)) * rng.uniform(0.3, 0.7)
    pose = (BENT - BENT.mean(axis=0)) @ rot.T + centre + rng.normal(scale=0.01, size=BENT.shape)
    obstacle = geo.SkeletonObstacle(
        pose, d_safe_region=rng.uniform(0.05, 0.4, 3), d_safe_joint=rng.uniform(0, 0.05, 9)
    )
    return points, jacs, obstacle.query(points)


def test_one_jacobian_picks_the_region_of_smallest_margin():
    picked = set()
    for seed in range(20):
        _, jacs, crit = random_scene(seed)
        for regions in ((True, True, True), (True, False, True), (False, True, True), (False, False, True)):
            active = np.flatnonzero(regions)
            three = HumanDistanceConstraint(eta_d=1.5, regions=regions)
            one = HumanDistanceConstraint(eta_d=1.5, regions=regions, one_jacobian=True)
            g3, h3, r3 = three.compute_rows(crit, jacs)
            g1, h1, r1 = one.compute_rows(crit, jacs)
            assert g1.shape == (3, 7) and one.n_rows(3) == 3
            expected = active[np.argmin(crit.margin[:, active], axis=1)]
            np.testing.assert_array_equal(r1, expected)
            picked.update(r1.tolist())
            rows = np.arange(3) * active.size + np.searchsorted(active, expected)
            np.testing.assert_array_equal(r3[rows], r1)
            np.testing.assert_allclose(g1, g3[rows], rtol=1e-14, atol=1e-15)
            np.testing.assert_allclose(h1, h3[rows], rtol=1e-14, atol=1e-15)
    assert picked == {0, 1, 2}


def test_regions_switched_off_give_no_rows():
    _, jacs, crit = random_scene(3)
    g_all, h_all, r_all = HumanDistanceConstraint().compute_rows(crit, jacs)
    for bits in range(8):
        regions = tuple(bool(bits >> i & 1) for i in range(3))
        c = HumanDistanceConstraint(regions=regions)
        g, h, r = c.compute_rows(crit, jacs)
        keep = np.tile(np.array(regions), 3)
        assert g.shape == (3 * sum(regions), 7) and h.shape == (c.n_rows(3),)
        np.testing.assert_array_equal(r, r_all[keep])
        np.testing.assert_allclose(g, g_all[keep], rtol=1e-14, atol=1e-15)
        np.testing.assert_allclose(h, h_all[keep], rtol=1e-14, atol=1e-15)


def test_floor_row_matches_finite_differences():
    model = robot()
    names = (*ENTITIES, "hand", "joint7")
    floor = FloorConstraint(height=0.1, eta=3.0)
    for seed in range(5):
        q = random_q(np.random.default_rng(seed))
        model.forward(q)
        pos = np.array([model.frame_position(n) for n in names])
        jacs = np.array([model.frame_jacobian(n) for n in names])
        g, h = floor.compute_rows(pos, jacs)
        np.testing.assert_allclose(h, 3.0 * (pos[:, 2] - 0.1), rtol=0, atol=1e-15)
        for i, name in enumerate(names):
            fd = gradient_fd(lambda qq, name=name: model.frame_position(name, qq)[2], q)
            assert np.abs(fd + g[i]).max() <= RTOL * max(1.0, np.abs(g[i]).max()), name


# ---------------------------------------------------------------------------------------------
# DQ Robotics as an independent oracle (its base is 0.0413 m further along x than ours)
# ---------------------------------------------------------------------------------------------
DQ_BASE_OFFSET = np.array([0.0413, 0.0, 0.0])


@pytest.mark.parametrize("case", ["point_hand", "segment", "triangle_edge", "plane"])
def test_distance_jacobians_agree_with_dqrobotics(case):
    dq = pytest.importorskip("dqrobotics")
    from dqrobotics.robot_modeling import DQ_Kinematics
    from dqrobotics.robots import FrankaEmikaPandaRobot

    kin = FrankaEmikaPandaRobot.kinematics()

    def pure(v):
        return dq.DQ([0.0, *v])

    worst = 0.0
    for k in range(N_Q):
        c = setup_case("hand", case, 1000 * k + 41)
        x = kin.fkm(c.q, 6)  # the flange = our "hand"
        t = dq.translation(x)
        np.testing.assert_allclose(dq.vec3(t), c.p + DQ_BASE_OFFSET, rtol=0, atol=1e-12)
        j_t = DQ_Kinematics.translation_jacobian(kin.pose_jacobian(c.q, 6), x)
        np.testing.assert_allclose(j_t[1:], c.jac, rtol=0, atol=1e-12)
        crit = geo.SkeletonObstacle(c.pose).query(c.p)
        assert crit.case[0, c.region] == c.code
        g, _, _ = HumanDistanceConstraint().compute_rows(crit, c.jac[None])
        shifted = c.pose + DQ_BASE_OFFSET  # the person in DQ Robotics' frame
        if c.code == geo.POINT:
            theirs = DQ_Kinematics.point_to_point_distance_jacobian(j_t, t, pure(shifted[c.joints[0]]))
        elif c.code == geo.SEGMENT:
            a, b = shifted[c.joints[0]], shifted[c.joints[1]]
            u = unit(b - a)
            line = pure(u) + dq.E_ * pure(np.cross(a, u))  # Pluecker line l + eps (a x l)
            theirs = DQ_Kinematics.point_to_line_distance_jacobian(j_t, t, line)
        else:
            n = c.side * triangle_normal(c.pose)
            plane = pure(n) + dq.E_ * float(n @ shifted[c.joints[0]])  # n + eps d
            theirs = DQ_Kinematics.point_to_plane_distance_jacobian(j_t, t, plane)
        worst = max(worst, float(np.abs(np.asarray(theirs).ravel() + g[c.region]).max()))
    assert worst <= 1e-10, worst
