"""Tests of the Panda MJCF and RobotModel: MuJoCo vs Pinocchio, cross-checks, dynamics, gripper."""

from __future__ import annotations

import importlib.metadata
import re
import time
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin
import pytest

import hri_gym.robot
from hri_gym.robot import PANDA_XML, RobotLimits, RobotModel
from hri_gym.robot.model import (
    ARM_ACTUATOR_NAMES,
    ARM_JOINT_NAMES,
    FRAME_SITES,
    GRIPPER_ACTUATOR_NAME,
    Q_HOME,
    QDD_MAX,
    add_site_frames,
)

N_CONFIGS = 20

Q_MIN = np.array([-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973])
Q_MAX = np.array([2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973])
QD_MAX = np.array([2.175] * 4 + [2.61] * 3)
TAU_MAX = np.array([87.0] * 4 + [12.0] * 3)


@pytest.fixture(scope="module")
def robot() -> RobotModel:
    return RobotModel.panda()


def random_configs(seed: int, n: int = N_CONFIGS) -> np.ndarray:
    """(n, 7) configurations drawn uniformly within the joint limits."""
    return np.random.default_rng(seed).uniform(Q_MIN, Q_MAX, size=(n, 7))


def mujoco_frames(model: mujoco.MjModel, data: mujoco.MjData, q: np.ndarray) -> dict:
    """MuJoCo's site positions (3,), rotations (3, 3) and translation Jacobians (3, 7) at q."""
    data.qpos[:7] = q
    data.qpos[7:9] = 0.0
    mujoco.mj_kinematics(model, data)
    mujoco.mj_comPos(model, data)  # mj_jacSite needs cdof and subtree_com
    out = {}
    for name, site in FRAME_SITES.items():
        sid = model.site(site).id
        jacp = np.zeros((3, model.nv))
        mujoco.mj_jacSite(model, data, jacp, None, sid)
        out[name] = (
            data.site_xpos[sid].copy(),
            data.site_xmat[sid].reshape(3, 3).copy(),
            jacp[:, :7],
        )
    return out


# ---------------------------------------------------------------------------- model and limits


def test_mjcf_is_package_data_and_self_contained() -> None:
    assert PANDA_XML.is_file()
    assert PANDA_XML.parent == Path(hri_gym.robot.__file__).parent  # package data
    model = mujoco.MjModel.from_xml_path(str(PANDA_XML))
    assert model.opt.timestep == pytest.approx(0.001)
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert model.nlight == 0 and model.ncam == 0
    assert not any(model.geom_type == mujoco.mjtGeom.mjGEOM_PLANE)
    assert [model.joint(i).name for i in range(7)] == list(ARM_JOINT_NAMES)
    assert [model.actuator(i).name for i in range(model.nu)] == [
        *ARM_ACTUATOR_NAMES,
        GRIPPER_ACTUATOR_NAME,
    ]
    for i in range(7):
        assert model.actuator(i).biastype == mujoco.mjtBias.mjBIAS_AFFINE  # velocity servo
    geom_names = [model.geom(i).name for i in range(model.ngeom)]
    assert all(n.startswith("panda_") for n in geom_names)
    # the robot sits on the floor at the origin; arm bodies are gravity compensated
    assert np.allclose(model.body("panda_link0").pos, 0.0)
    for body in [f"panda_link{i}" for i in range(1, 8)] + ["panda_hand"]:
        assert model.body_gravcomp[model.body(body).id] == 1.0


def test_limits_read_from_mjcf(robot: RobotModel) -> None:
    lim = robot.limits
    assert isinstance(lim, RobotLimits)
    np.testing.assert_array_equal(lim.q_min, Q_MIN)
    np.testing.assert_array_equal(lim.q_max, Q_MAX)
    np.testing.assert_array_equal(lim.qd_max, QD_MAX)
    np.testing.assert_array_equal(lim.tau_max, TAU_MAX)
    np.testing.assert_array_equal(lim.qdd_max, [15, 7.5, 10, 12.5, 15, 20, 20])
    np.testing.assert_array_equal(lim.qdd_max, QDD_MAX)
    for arr in (lim.q_min, lim.q_max, lim.qd_max, lim.qdd_max, lim.tau_max):
        assert arr.shape == (7,) and not arr.flags.writeable
    with pytest.raises(AttributeError):
        lim.q_min = np.zeros(7)  # type: ignore[misc]
    # the limits live in the MJCF: ranges, actuator ctrlrange and forcerange
    m = robot.mj_model
    for i in range(7):
        act = m.actuator(ARM_ACTUATOR_NAMES[i])
        assert tuple(act.ctrlrange) == (-QD_MAX[i], QD_MAX[i])
        assert tuple(act.forcerange) == (-TAU_MAX[i], TAU_MAX[i])
    # Pinocchio read the same position ranges from the same file
    np.testing.assert_array_equal(robot.pin_model.lowerPositionLimit, Q_MIN)
    np.testing.assert_array_equal(robot.pin_model.upperPositionLimit, Q_MAX)


def test_limits_validation() -> None:
    ok = {"q_min": -np.ones(7), "q_max": np.ones(7), "qd_max": np.ones(7)}
    ok |= {"qdd_max": np.ones(7), "tau_max": np.ones(7)}
    RobotLimits(**ok)
    with pytest.raises(ValueError, match="shape"):
        RobotLimits(**(ok | {"q_max": np.ones(6)}))
    with pytest.raises(ValueError, match="q_min must be below q_max"):
        RobotLimits(**(ok | {"q_min": np.ones(7)}))
    with pytest.raises(ValueError, match="qd_max must be positive"):
        RobotLimits(**(ok | {"qd_max": np.zeros(7)}))


def test_model_attributes(robot: RobotModel) -> None:
    assert robot.n_joints == 7
    assert robot.pin_model.nq == robot.pin_model.nv == 7
    assert robot.frame_names == ("ee", "hand", "joint5", "joint6", "joint7")
    np.testing.assert_array_equal(robot.q_home, Q_HOME)
    assert not robot.q_home.flags.writeable
    assert np.all(robot.q_home > Q_MIN) and np.all(robot.q_home < Q_MAX)
    # the MJCF's "home" keyframe is the same pose, gripper open
    key = robot.mj_model.key("home")
    np.testing.assert_array_equal(key.qpos, [*Q_HOME, 0.04, 0.04])
    np.testing.assert_array_equal(key.ctrl, [0.0] * 7 + [0.04])
    # the ready pose: hand pointing down, TCP about 0.3 m in front of the base, 0.49 m high
    ee = robot.ee_position(robot.q_home)
    np.testing.assert_allclose(ee, [0.307, 0.0, 0.487], atol=2e-3)
    np.testing.assert_allclose(robot.frame_rotation("ee")[:, 2], [0, 0, -1], atol=1e-3)
    # no self-contact in the ready pose
    data = mujoco.MjData(robot.mj_model)
    data.qpos[:7] = robot.q_home
    mujoco.mj_forward(robot.mj_model, data)
    assert data.ncon == 0


def test_published_kinematics_at_zero(robot: RobotModel) -> None:
    """At q = 0 the DH table puts joints 5/6 at z = 0.333 + 0.316 + 0.384 and the flange below."""
    q = np.zeros(7)
    np.testing.assert_allclose(robot.frame_position("joint5", q), [0, 0, 1.033], atol=1e-12)
    np.testing.assert_allclose(robot.frame_position("joint6", q), [0, 0, 1.033], atol=1e-12)
    np.testing.assert_allclose(robot.frame_position("joint7", q), [0.088, 0, 1.033], atol=1e-12)
    np.testing.assert_allclose(robot.frame_position("hand", q), [0.088, 0, 0.926], atol=1e-12)
    np.testing.assert_allclose(robot.ee_position(q), [0.088, 0, 0.926 - 0.1034], atol=1e-12)
    # hand: flange turned -pi/4 about z (x7 = world x, z7 = world -z at q = 0)
    c = np.sqrt(0.5)
    expected = np.array([[c, c, 0], [c, -c, 0], [0, 0, -1]])
    np.testing.assert_allclose(robot.frame_rotation("hand", q), expected, atol=1e-12)


# ---------------------------------------------------------------------------- MuJoCo vs Pinocchio


def test_pinocchio_matches_mujoco(robot: RobotModel) -> None:
    model = robot.mj_model
    data = mujoco.MjData(model)
    max_pos = max_rot = max_jac = 0.0
    for q in random_configs(seed=1):
        mj = mujoco_frames(model, data, q)
        robot.forward(q)
        for name in robot.frame_names:
            pos, rot, jac = mj[name]
            max_pos = max(max_pos, np.abs(robot.frame_position(name) - pos).max())
            max_rot = max(max_rot, np.abs(robot.frame_rotation(name) - rot).max())
            max_jac = max(max_jac, np.abs(robot.frame_jacobian(name) - jac).max())
    print(f"MuJoCo vs Pinocchio: max |dp| {max_pos:.1e} m, |dR| {max_rot:.1e}, |dJ| {max_jac:.1e}")
    assert max_pos < 1e-9
    assert max_rot < 1e-9
    assert max_jac < 1e-9


def test_site_frames_from_mujoco_match_parsed_sites(robot: RobotModel, tmp_path: Path) -> None:
    """The fallback for parsers without sites builds the same frames as Pinocchio's parse."""
    text = re.sub(r"<site [^>]*/>", "", PANDA_XML.read_text())
    stripped = tmp_path / "panda_nosites.xml"
    stripped.write_text(text)
    full = pin.buildModelFromMJCF(str(stripped))
    sites = tuple(FRAME_SITES.values())
    assert not any(full.existFrame(s) for s in sites)
    add_site_frames(full, robot.mj_model, sites)
    lock = [j for j in range(1, full.njoints) if full.names[j] not in ARM_JOINT_NAMES]
    reduced = pin.buildReducedModel(full, lock, pin.neutral(full))
    rdata = reduced.createData()
    for q in random_configs(seed=2, n=5):
        pin.framesForwardKinematics(reduced, rdata, q)
        for name, site in FRAME_SITES.items():
            placement = rdata.oMf[reduced.getFrameId(site)]
            np.testing.assert_allclose(
                placement.translation, robot.frame_position(name, q), atol=1e-12
            )
            np.testing.assert_allclose(placement.rotation, robot.frame_rotation(name), atol=1e-12)


def test_jacobian_matches_finite_differences(robot: RobotModel) -> None:
    h = 1e-6
    max_err = 0.0
    for q in random_configs(seed=3, n=10):
        for name in robot.frame_names:
            jac = robot.frame_jacobian(name, q)
            fd = np.empty((3, 7))
            for i in range(7):
                dq = np.zeros(7)
                dq[i] = h
                fd[:, i] = (
                    robot.frame_position(name, q + dq) - robot.frame_position(name, q - dq)
                ) / (2 * h)
            max_err = max(max_err, np.abs(jac - fd).max())
    print(f"Jacobian vs central differences: max error {max_err:.1e} m/rad")
    assert max_err < 1e-8


def test_forward_caches_and_q_none(robot: RobotModel) -> None:
    q1, q2 = random_configs(seed=4, n=2)
    p1 = robot.frame_position("joint6", q1)
    j1 = robot.frame_jacobian("joint6", q1)
    np.testing.assert_array_equal(robot.q, q1)
    robot.forward(q2)
    assert not np.allclose(robot.frame_position("joint6"), p1)
    robot.forward(q1)
    np.testing.assert_array_equal(robot.frame_position("joint6"), p1)
    np.testing.assert_array_equal(robot.frame_jacobian("joint6"), j1)
    # results are copies: writing into them does not corrupt the model's state
    p = robot.frame_position("joint6")
    p[:] = 0.0
    robot.frame_jacobian("joint6")[:] = 0.0
    np.testing.assert_array_equal(robot.frame_position("joint6"), p1)
    np.testing.assert_array_equal(robot.frame_jacobian("joint6"), j1)
    # lists are accepted
    np.testing.assert_allclose(robot.ee_position(list(q1)), robot.ee_position(q1))


def test_bad_input_errors(robot: RobotModel) -> None:
    q = robot.q_home
    with pytest.raises(
        ValueError, match=r"unknown robot frame 'elbow'.*ee, hand, joint5, joint6, joint7"
    ):
        robot.frame_position("elbow", q)
    with pytest.raises(ValueError, match="valid names"):
        robot.frame_jacobian("panda_link99")
    with pytest.raises(ValueError, match="valid names"):
        robot.frame_rotation("tcp")
    with pytest.raises(ValueError, match=r"shape \(7,\)"):
        robot.forward(np.zeros(6))
    with pytest.raises(ValueError, match=r"shape \(7,\)"):
        robot.frame_position("ee", np.zeros((1, 7)))
    with pytest.raises(ValueError, match=r"shape \(7,\)"):
        robot.frame_jacobian("ee", np.zeros(9))
    for bad in (np.nan, np.inf, -np.inf):
        qb = q.copy()
        qb[3] = bad
        with pytest.raises(ValueError, match="finite"):
            robot.frame_jacobian("ee", qb)
    with pytest.raises(ValueError, match="q_home"):
        RobotModel(PANDA_XML, q_home=np.zeros(3))
    # a failed call leaves the last valid state in place
    robot.forward(q)
    with pytest.raises(ValueError):
        robot.forward(np.full(7, np.nan))
    np.testing.assert_array_equal(robot.q, q)


def test_kinematics_timing(robot: RobotModel) -> None:
    """Per-call cost of frame_position + frame_jacobian (printed, not asserted)."""
    qs = random_configs(seed=5, n=2000)
    t0 = time.perf_counter()
    for q in qs:
        robot.frame_position("ee", q)
        robot.frame_jacobian("ee", q)
    new_q = (time.perf_counter() - t0) / len(qs)
    t0 = time.perf_counter()
    for _ in qs:
        robot.frame_position("joint6")
        robot.frame_jacobian("joint6")
    cached = (time.perf_counter() - t0) / len(qs)
    print(
        f"frame_position+frame_jacobian: {new_q * 1e6:.1f} us per call with a new q, "
        f"{cached * 1e6:.1f} us on the cached state"
    )


# ---------------------------------------------------------------------------- independent oracles


def _erd_panda() -> pin.Model:
    """The Panda URDF of example-robot-data as a Pinocchio model (skip when not installed).

    example-robot-data <= 4.x ships a Python module with ``load``; 6.x ships only the data
    files (no ``example_robot_data`` module), so the URDF is found in the distribution.
    """
    try:
        import example_robot_data
    except ImportError:
        example_robot_data = None
    if example_robot_data is not None and hasattr(example_robot_data, "load"):
        return example_robot_data.load("panda").model
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        pytest.skip("example-robot-data is not installed")
    for f in dist.files or []:
        if str(f).endswith("panda_description/urdf/panda.urdf"):
            return pin.buildModelFromUrdf(str(f.locate()))
    pytest.skip("example-robot-data has no panda_description/urdf/panda.urdf")


# our frame -> the URDF link frame at the same place (franka_description link frames = DH frames)
URDF_FRAMES = {
    "joint5": "panda_link5",
    "joint6": "panda_link6",
    "joint7": "panda_link7",
    "hand": "panda_hand",  # = panda_link8 (the flange) turned -pi/4 about z
    "ee": "panda_hand_tcp",
}


def test_matches_example_robot_data_urdf(robot: RobotModel) -> None:
    urdf = _erd_panda()
    udata = urdf.createData()
    idx = [urdf.joints[urdf.getJointId(f"panda_joint{i}")].idx_q for i in range(1, 8)]
    # same limits as the URDF (position, velocity, effort)
    np.testing.assert_allclose(urdf.lowerPositionLimit[idx], robot.limits.q_min)
    np.testing.assert_allclose(urdf.upperPositionLimit[idx], robot.limits.q_max)
    np.testing.assert_allclose(urdf.velocityLimit[idx], robot.limits.qd_max)
    np.testing.assert_allclose(urdf.effortLimit[idx], robot.limits.tau_max)
    max_pos = max_rot = 0.0
    for q in random_configs(seed=6):
        qu = pin.neutral(urdf)
        qu[idx] = q
        pin.framesForwardKinematics(urdf, udata, qu)
        robot.forward(q)
        for ours, theirs in URDF_FRAMES.items():
            if not urdf.existFrame(theirs):
                continue
            placement = udata.oMf[urdf.getFrameId(theirs)]
            max_pos = max(max_pos, np.abs(placement.translation - robot.frame_position(ours)).max())
            max_rot = max(max_rot, np.abs(placement.rotation - robot.frame_rotation(ours)).max())
        flange = udata.oMf[urdf.getFrameId("panda_link8")].translation
        max_pos = max(max_pos, np.abs(flange - robot.frame_position("hand")).max())
    print(f"example-robot-data URDF vs ours: max |dp| {max_pos:.1e} m, |dR| {max_rot:.1e}")
    assert max_pos < 1e-6
    assert max_rot < 1e-6


def test_matches_dqrobotics(robot: RobotModel) -> None:
    dqr = pytest.importorskip("dqrobotics")
    robots = pytest.importorskip("dqrobotics.robots")
    panda = robots.FrankaEmikaPandaRobot.kinematics()
    base = np.array([0.0413, 0.0, 0.0])  # DQ Robotics' Panda base sits 0.0413 m along x
    # fkm(q, i) is the pose of DH frame i + 1; the last one includes the effector (the flange)
    dq_frames = {"joint5": 4, "joint6": 5, "hand": 6}
    max_pos = max_jac = 0.0
    for q in random_configs(seed=7):
        robot.forward(q)
        for name, i in dq_frames.items():
            x = panda.fkm(q, i)
            p = dqr.translation(x).vec3() - base
            max_pos = max(max_pos, np.abs(p - robot.frame_position(name)).max())
            jt = panda.translation_jacobian(panda.pose_jacobian(q, i), x)[1:4]
            jac = np.zeros((3, 7))
            jac[:, : jt.shape[1]] = jt
            max_jac = max(max_jac, np.abs(jac - robot.frame_jacobian(name)).max())
    print(f"DQ Robotics vs ours: max |dp| {max_pos:.1e} m, |dJ| {max_jac:.1e}")
    assert max_pos < 1e-6
    assert max_jac < 1e-6


# ---------------------------------------------------------------------------- dynamics


def _sim(robot: RobotModel) -> tuple[mujoco.MjModel, mujoco.MjData]:
    model = robot.mj_model
    data = mujoco.MjData(model)
    data.qpos[:7] = robot.q_home
    data.qpos[7:9] = 0.04
    data.ctrl[7] = 0.04
    mujoco.mj_forward(model, data)
    return model, data


def test_velocity_actuators_track_commands(robot: RobotModel) -> None:
    model, data = _sim(robot)
    assert model.opt.gravity[2] == pytest.approx(-9.81)
    command = np.full(7, 0.3)
    data.ctrl[:7] = command
    worst = 0.0
    for k in range(300):  # 0.3 s at 1 kHz
        mujoco.mj_step(model, data)
        if k >= 50:
            worst = max(worst, np.abs(data.qvel[:7] - command).max() / 0.3)
    print(f"velocity tracking 50-300 ms: max relative error {worst:.2%}")
    assert worst < 0.03
    np.testing.assert_allclose(data.qpos[:7] - robot.q_home, 0.3 * 0.3, atol=0.01)


def test_zero_command_holds_still(robot: RobotModel) -> None:
    model, data = _sim(robot)
    data.ctrl[:7] = 0.0
    for _ in range(1000):  # 1 s with gravity on
        mujoco.mj_step(model, data)
    drift = np.abs(data.qpos[:7] - robot.q_home).max()
    assert drift < 1e-3


def test_fingers_follow_the_gripper_command(robot: RobotModel) -> None:
    model, data = _sim(robot)
    for target in (0.0, 0.02, 0.04):
        data.ctrl[7] = target
        for _ in range(300):
            mujoco.mj_step(model, data)
        np.testing.assert_allclose(data.qpos[7:9], target, atol=1e-3)


def test_gripper_holds_a_cube_while_the_arm_moves(robot: RobotModel) -> None:
    spec = mujoco.MjSpec.from_file(str(PANDA_XML))
    robot.forward(robot.q_home)
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, robot.frame_rotation("ee").ravel())
    cube = spec.worldbody.add_body(name="cube", pos=robot.ee_position(), quat=quat)
    cube.add_freejoint(name="cube_free")
    cube.add_geom(name="cube_geom", type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.025] * 3, mass=0.1)
    model = spec.compile()
    data = mujoco.MjData(model)
    data.qpos[:7] = robot.q_home
    data.qpos[7:9] = 0.04
    mujoco.mj_forward(model, data)
    site = model.site("ee_site").id

    def cube_in_ee() -> np.ndarray:
        rot = data.site_xmat[site].reshape(3, 3)
        return rot.T @ (data.body("cube").xpos - data.site_xpos[site])

    data.ctrl[7] = 0.0  # close
    for _ in range(200):
        mujoco.mj_step(model, data)
    np.testing.assert_allclose(data.qpos[7:9], 0.025, atol=1.5e-3)  # stopped by the cube
    assert np.linalg.norm(cube_in_ee()) < 2e-3
    grasped = cube_in_ee()
    ee_start = data.site_xpos[site].copy()
    amplitude = np.array([0.6, -0.5, 0.4, 0.6, 0.8, -0.8, 1.5])  # rad/s
    worst = travel = 0.0
    for k in range(600):
        data.ctrl[:7] = amplitude * np.sin(2 * np.pi * k / 600)
        mujoco.mj_step(model, data)
        worst = max(worst, float(np.linalg.norm(cube_in_ee() - grasped)))
        travel = max(travel, float(np.linalg.norm(data.site_xpos[site] - ee_start)))
    print(f"grasp: arm moved up to {travel:.3f} m, cube slipped at most {worst * 1e3:.2f} mm")
    assert travel > 0.1
    assert worst < 3e-3


# ---------------------------------------------------------------------------- scene use


def test_attachable_and_collision_bits() -> None:
    """A scene adds its own bodies; default geoms and robot-only (contype 0, conaffinity 2) geoms
    touch the robot, and the robot-only geom ignores the floor."""
    spec = mujoco.MjSpec.from_file(str(PANDA_XML))
    world = spec.worldbody
    world.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[2, 2, 0.1])
    # a "human hand" sphere overlapping the TCP at home and the floor, detecting the robot only
    probe = world.add_body(name="probe", mocap=True, pos=[0.307, 0.0, 0.487])
    probe.add_geom(name="probe_geom", size=[0.6], contype=0, conaffinity=2)
    box = world.add_body(name="box", pos=[0.307, 0.0, 0.429])  # 2 mm into the fingertips
    box.add_freejoint()
    box.add_geom(name="box_geom", type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.05] * 3, mass=0.2)
    model = spec.compile()
    # MuJoCo's defaults untouched for the scene's own geoms
    assert model.geom("floor").contype == 1 and model.geom("floor").conaffinity == 1
    data = mujoco.MjData(model)
    data.qpos[:7] = Q_HOME
    data.qpos[7:9] = 0.04
    mujoco.mj_forward(model, data)
    pairs = {
        frozenset((model.geom(c.geom1).name, model.geom(c.geom2).name))
        for c in data.contact[: data.ncon]
    }
    probe_pairs = {p for p in pairs if "probe_geom" in p}
    assert probe_pairs and all(any(n.startswith("panda_") for n in p) for p in probe_pairs)
    assert frozenset(("probe_geom", "floor")) not in pairs
    assert frozenset(("probe_geom", "box_geom")) not in pairs
    # the box under the hand touches the fingers
    assert any("box_geom" in p and any(n.startswith("panda_") for n in p) for p in pairs)


def test_any_body_of_the_mjcf_is_a_frame(robot: RobotModel) -> None:
    import mujoco

    model = mujoco.MjModel.from_xml_path(str(PANDA_XML))
    data = mujoco.MjData(model)
    rng = np.random.default_rng(4)
    lim = robot.limits
    for _ in range(5):
        q = rng.uniform(lim.q_min, lim.q_max)
        data.qpos[:7] = q
        mujoco.mj_kinematics(model, data)
        for body in ("panda_link4", "panda_link6", "panda_hand"):
            assert robot.has_frame(body)
            np.testing.assert_allclose(robot.frame_position(body, q), data.xpos[model.body(body).id], atol=1e-12)


def test_a_copied_or_unpickled_model_follows_its_own_configuration() -> None:
    """The placements the model reads are references into its Pinocchio data: a copy's must
    be into the copy's (not frozen at the moment of copying)."""
    import copy
    import pickle

    robot = RobotModel.panda()
    q0 = np.array(robot.q_home)
    robot.forward(q0)
    q1 = q0 + 0.3
    expected = RobotModel.panda().frame_position("ee", q1)
    for twin in (copy.deepcopy(robot), pickle.loads(pickle.dumps(robot))):
        positions, jacobians = np.zeros((1, 3)), np.zeros((1, 3, 7))
        twin.frames_into(q1, ("ee",), positions, jacobians)
        np.testing.assert_allclose(positions[0], expected, atol=1e-12)
        np.testing.assert_allclose(twin.frame_position("ee"), expected, atol=1e-12)
    np.testing.assert_allclose(robot.frame_position("ee", q0), RobotModel.panda().frame_position("ee", q0), atol=1e-12)
