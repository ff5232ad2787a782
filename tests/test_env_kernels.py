"""The env's compiled per-tick kernels give exactly what their plain references give."""

from __future__ import annotations

import copy

import gymnasium as gym
import mujoco
import numpy as np
import pytest

import hri_gym  # noqa: F401
from hri_gym.envs import kernels
from hri_gym.geometry import SkeletonObstacle, pose_region_distances


def test_limit_command_matches_reference() -> None:
    rng = np.random.default_rng(0)
    qd_max = np.array([2.1, 2.1, 2.1, 2.1, 2.6, 2.6, 2.6])
    dqd_max = 0.001 * np.array([15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0])
    for _ in range(500):
        nominal = rng.normal(0.0, 2.0, 7)
        previous = rng.normal(0.0, 1.0, 7)
        out, ctrl = np.empty(7), np.zeros(9)
        kernels.limit_command(nominal, previous, qd_max, dqd_max, out, ctrl)
        expected = kernels.limit_command_reference(nominal, previous, qd_max, dqd_max)
        np.testing.assert_array_equal(out, expected)
        np.testing.assert_array_equal(ctrl[:7], expected)
        assert not ctrl[7:].any()


def test_body_blend_matches_reference() -> None:
    env = gym.make("hri_gym/StaticTarget-v0")
    base = env.unwrapped
    env.reset(seed=0)
    m, d = base.model, base.data
    other = mujoco.MjData(m)
    human = base.human
    for t in np.linspace(0.0, 5.0, 37):
        keys = human.keyframes(float(t))
        assert keys is not None
        _, a, b, w = keys
        base.body.set_keyframes(m, a, b)
        base.body.blend(d, w)
        base.body.blend_reference(other, w)
        np.testing.assert_array_equal(d.mocap_pos, other.mocap_pos)  # bitwise: it feeds the physics
        np.testing.assert_array_equal(d.mocap_quat, other.mocap_quat)
    env.close()


def test_pose_region_distances_match_skeleton_obstacle() -> None:
    rng = np.random.default_rng(2)
    for i in range(1000):
        pose = rng.normal(0.0, 0.4, (9, 3))
        points = rng.normal(0.0, 0.6, (3, 3))
        if i % 5 == 0:  # a degenerate torso triangle: no plane
            pose[4] = pose[3]
        if i % 7 == 0:  # a robot point just in front of the torso triangle: the plane case
            points[0] = pose[[0, 3, 4]].mean(axis=0) + 1e-3 * rng.normal(size=3)
        if i % 11 == 0:  # a zero-length segment
            pose[2] = pose[1]
        expected = SkeletonObstacle(pose).region_distances(points)
        np.testing.assert_array_equal(pose_region_distances(points, pose), expected)


def test_pose_region_distances_non_finite_pose_falls_back() -> None:
    rng = np.random.default_rng(3)
    pose = rng.normal(0.0, 0.4, (9, 3))
    pose[2] = np.nan  # the head is lost: its region is missing
    points = rng.normal(0.0, 0.6, (2, 3))
    got = pose_region_distances(points, pose)
    np.testing.assert_array_equal(got, SkeletonObstacle(pose).region_distances(points))
    assert np.isnan(got[:, 2]).all()


def test_part_states_match_reference() -> None:
    env = gym.make("hri_gym/StaticTarget-v0")
    body = env.unwrapped.body
    rng = np.random.default_rng(4)
    for i in range(3000):
        pose = rng.normal(0.0, 0.5, (9, 3)) * (1e-6, 1.0, 10.0)[i % 3]
        if i % 7 == 0:  # a zero-length segment
            pose[1] = pose[0]
        if i % 11 == 0:  # a segment pointing straight down
            pose[2] = pose[1] - (0.0, 0.0, 0.3)
        if i % 13 == 0:  # no shoulder line: the torso box's default axes
            pose[4] = pose[3]
        for got, expected in zip(body.part_states(pose), body.part_states_reference(pose), strict=True):
            np.testing.assert_array_equal(got, expected)  # bitwise: the sizes and poses feed the physics
    env.close()


def test_set_keyframes_matches_reference() -> None:
    """The compiled key-frame set-up gives the reference's blend arrays and geom sizes, bit for
    bit, on the usual step to the next frame (a reuses the last b) and on a jump."""
    env = gym.make("hri_gym/StaticTarget-v0")
    m = env.unwrapped.model
    body = env.unwrapped.body
    ref_model = copy.deepcopy(m)  # the reference writes its own model's sizes
    ref_body = copy.deepcopy(body)
    rng = np.random.default_rng(5)
    frames = rng.normal(0.0, 0.4, (60, 9, 3))
    frames[7, 1] = frames[7, 0]  # a zero-length segment
    frames[9, 2] = frames[9, 1] - (0.0, 0.0, 0.3)  # pointing straight down
    frames[11] = -frames[10]  # far from its neighbour: flipped quaternions
    for k in range(len(frames) - 1):
        j = k + 1 if k % 9 else int(rng.integers(0, len(frames)))  # mostly the next frame, sometimes a jump
        a, b = frames[k], frames[j]
        body.set_keyframes(m, a, b)
        ref_body.set_keyframes_reference(ref_model, a, b)
        for got, expected in zip(body.keyframe_arrays, ref_body.keyframe_arrays, strict=True):
            np.testing.assert_array_equal(got, expected)  # bitwise: they feed the physics
        for name in ("geom_size", "geom_rbound", "geom_aabb"):
            np.testing.assert_array_equal(getattr(m, name), getattr(ref_model, name))
    env.close()


def test_observation_matches_reference() -> None:
    for env_id in ("hri_gym/StaticTarget-v0", "hri_gym/PickPlace-v0"):
        env = gym.make(env_id)
        base = env.unwrapped
        obs, _ = env.reset(seed=1)
        rng = np.random.default_rng(1)
        for _ in range(40):
            np.testing.assert_array_equal(obs, base._observation_reference())
            assert obs.shape == env.observation_space.shape and obs.dtype == env.observation_space.dtype
            obs, *_ = env.step(rng.uniform(-1.0, 1.0, env.action_space.shape) * env.action_space.high)
        env.close()


def test_compiled_cartesian_resolve_matches_the_resolver() -> None:
    """kernels._resolve (the plain tick's and the fused tick's) gives CartesianResolver.resolve's
    joint velocity bit for bit: the same MuJoCo calls in the same order."""
    from hri_gym.envs import native

    if not native.available():
        pytest.skip("MuJoCo's library is not visible to compiled code here")
    for env_id in ("hri_gym/StaticTarget-v0", "hri_gym/PickPlace-v0"):
        env = gym.make(env_id, action_mode="ee_velocity")
        base = env.unwrapped
        env.reset(seed=2)
        rng = np.random.default_rng(2)
        for _ in range(30):
            base.data.qpos[:7] = base.robot.q_home + rng.normal(0.0, 0.3, 7)
            mujoco.mj_forward(base.model, base.data)
            v = rng.normal(0.0, 0.2, 3)
            expected = base._cartesian.resolve(
                base.model, base.data, base._ee_site, base._ee_xmat, v, base._attitude_goal(), base.orientation_gain
            )
            np.testing.assert_array_equal(base._resolve_cartesian(v), expected)
        env.close()
