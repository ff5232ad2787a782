
"""The registered environments: API compliance, determinism, control, metrics, contacts, errors."""

import warnings

import gymnasium as gym
import numpy as np
import pytest
from geometry_reference import region_distances
from gymnasium.utils.env_checker import check_env
from people import walking_person

import hri_gym  # noqa: F401
from hri_gym.envs.pick_place_v0 import PickPlaceEnv
from hri_gym.envs.static_target_v0 import StaticTargetEnv
from hri_gym.humans import ArrayHuman
from hri_gym.humans.perception import PerceptionModel
from hri_gym.humans.skeleton import REGIONS
from hri_gym.policies import GoToTarget, PickPlaceSequencer

ENV_IDS = ["hri_gym/StaticTarget-v0", "hri_gym/PickPlace-v0"]


def far_person() -> ArrayHuman:
    return ArrayHuman(walking_person(2.5, 2.5, 2.0))


#: Every registered hri-gym environment (the registry, so a new version is checked too).
REGISTERED = sorted(k for k in gym.registry if k.startswith("hri_gym/"))


def test_the_registry_holds_the_known_envs():
    assert set(ENV_IDS) <= set(REGISTERED)


@pytest.mark.parametrize("env_id", REGISTERED)
def test_registered_env_passes_gymnasium_env_checker(env_id):
    env = gym.make(env_id)
    check_env(env.unwrapped, skip_render_check=True)
    env.close()


@pytest.mark.parametrize("env_id", REGISTERED)
def test_registered_env_passes_stable_baselines3_env_checker(env_id):
    sb3_env_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    env = gym.make(env_id)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sb3_env_checker.check_env(env, warn=True, skip_render_check=True)  # raises on an API error
    env.close()
    # SB3 also warns about what may train badly; the one advice left is its general tip to
    # scale actions to [-1, 1] (the envs take joint velocities in rad/s, the filter's units).
    advice = [str(w.message) for w in caught if "symmetric and normalized Box action space" not in str(w.message)]
    assert not advice, advice


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_time_limit_is_set_at_registration(env_id):
    spec = gym.spec(env_id)
    assert spec.max_episode_steps is not None and spec.max_episode_steps > 0
    env = gym.make(env_id)
    assert env.unwrapped.dt == pytest.approx(0.02)
    env.close()


def rollout(env_id, seed, steps=40, **kwargs):
    env = gym.make(env_id, **kwargs)
    rng = np.random.default_rng(123)
    obs, info = env.reset(seed=seed)
    traj = [obs]
    dists = [info["distance"]["head"]]
    for _ in range(steps):
        obs, _reward, _term, _trunc, info = env.step(rng.uniform(env.action_space.low, env.action_space.high))
        traj.append(obs)
        dists.append(info["distance"]["head"])
    env.close()
    return np.array(traj), np.array(dists)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_same_seed_same_trajectory(env_id):
    a, da = rollout(env_id, seed=7)
    b, db = rollout(env_id, seed=7)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(da, db)


def test_different_seeds_give_different_people():
    _, da = rollout("hri_gym/StaticTarget-v0", seed=1, steps=5)
    _, db = rollout("hri_gym/StaticTarget-v0", seed=2, steps=5)
    assert not np.allclose(da, db)


def test_robot_starts_on_target_and_holds_it():
    env = StaticTargetEnv(human=far_person(), target=(0.45, 0.1, 0.45))
    obs, info = env.reset(seed=0)
    np.testing.assert_allclose(info["ee_position"], (0.45, 0.1, 0.45), atol=1e-3)
    policy = GoToTarget()
    for _ in range(50):
        obs, reward, *_ , info = env.step(policy(obs, info))
    assert info["target_error"] < 1e-3
    assert reward == pytest.approx(-info["target_error"])


def test_cartesian_action_moves_end_effector_at_commanded_velocity():
    env = StaticTargetEnv(human=far_person())
    _, info = env.reset(seed=0)
    start = info["ee_position"]
    rot0 = env.data.site_xmat[env._ee_site].copy()
    v = np.array([0.0, 0.1, 0.05])
    for _ in range(25):  # 0.5 s
        _, _, _, _, info = env.step(v)
    moved = info["ee_position"] - start
    np.testing.assert_allclose(moved, v * 0.5, atol=0.01)
    # The controller holds the gripper's attitude.
    np.testing.assert_allclose(env.data.site_xmat[env._ee_site], rot0, atol=0.02)


def test_joint_velocity_mode_respects_velocity_and_acceleration_limits():
    env = StaticTargetEnv(human=far_person(), action_mode="joint_velocity")
    env.reset(seed=0)
    lim = env.limits
    assert env.action_space.shape == (7,)
    np.testing.assert_allclose(env.action_space.high, lim.qd_max, rtol=1e-6)
    commands = []
    env.set_tick_controller(lambda tick: commands.append(tick.qd_previous.copy()) or tick.qd_nominal * 10.0)
    env.step(lim.qd_max * np.array([1, -1, 1, 1, -1, 1, -1]))
    env.step(np.zeros(7))
    cmd = np.array([*commands, env._qd_cmd])
    assert (np.abs(cmd) <= lim.qd_max + 1e-12).all()
    assert (np.abs(np.diff(cmd, axis=0)) <= lim.qdd_max * env.control_dt + 1e-12).all()


def test_action_filter_runs_every_control_tick_with_camera_view_only():
    env = StaticTargetEnv(human=far_person(), control_hz=500.0, policy_hz=25.0)
    env.reset(seed=0)
    ticks = []

    def spy(tick):
        ticks.append((tick.time, tick.human.time))
        return np.zeros(7)

    env.set_tick_controller(spy)
    env.step(np.array([0.1, 0.0, 0.0]))
    assert len(ticks) == 20
    times = np.array(ticks)
    np.testing.assert_allclose(np.diff(times[:, 0]), 0.002)
    # The filter sees 30 Hz camera frames, never newer than the tick.
    assert (times[:, 1] <= times[:, 0] + 1e-12).all()
    assert len(np.unique(times[:, 1])) == 2


def test_info_distances_are_the_exact_geometry_of_the_true_pose():
    human = ArrayHuman(walking_person(2.0, 1.0, 3.0))
    env = StaticTargetEnv(human=human, d_safe={"arms": 1.0, "torso": 1.1, "head": 0.0})
    _, info = env.reset(seed=0)
    for _ in range(60):
        _, _, _, _, info = env.step(np.zeros(3))
    expected = region_distances(env.ee_position[None], human.positions_at(info["time"]))[0]
    for i, region in enumerate(REGIONS):
        assert info["distance"][region] == pytest.approx(expected[i], abs=1e-12)
        unsafe = info["distance"][region] < info["d_safe"][region]
        assert info[f"cost_{region}"] == float(unsafe)
    assert info["cost_head"] == 0.0  # d_safe 0: never a cost
    assert info["cost"] == float(info["cost_arms"] or info["cost_torso"] or info["collision"])


def test_person_walking_into_robot_is_reported_as_contact():
    poses = walking_person(1.5, 0.3, 3.0)
    poses[..., 2] -= 0.75  # chest at the end-effector's height
    env = StaticTargetEnv(human=ArrayHuman(poses))
    _, info = env.reset(seed=0)
    assert not info["collision"]
    collided = []
    for _ in range(150):
        _, _, _, _, info = env.step(np.zeros(3))
        collided.append(info["collision"])
        if info["collision"]:
            assert info["contacts"], "a collision must name the touching parts"
            robot_geom, human_part, _depth = info["contacts"][0]
            assert robot_geom.startswith("panda_") and human_part.startswith("human_")
            assert info["cost"] == 1.0
    assert any(collided)


def test_human_body_follows_the_skeleton():
    human = ArrayHuman(walking_person(2.0, 1.5, 1.0))
    env = StaticTargetEnv(human=human)
    env.reset(seed=0)
    for _ in range(7):
        env.step(np.zeros(3))
    # The body was posed at the last tick's time (one control period before env.time).
    t = env.time - env.control_dt
    p = human.positions_at(t)
    head = env.data.mocap_pos[env.body._head]
    np.testing.assert_allclose(head, p[2], atol=1e-9)
    # Each segment capsule's axis ends at its joints.
    import mujoco

    mujoco.mj_kinematics(env.model, env.data)
    from hri_gym.humans.skeleton import SEGMENTS

    for i, (a, b) in enumerate(SEGMENTS):
        g = int(env.body.geom_ids[i])
        centre = env.data.geom_xpos[g]
        axis = env.data.geom_xmat[g].reshape(3, 3)[:, 2]
        half = env.model.geom_size[g, 1]
        ends = sorted([centre + half * axis, centre - half * axis], key=lambda e: np.linalg.norm(e - p[a]))
        np.testing.assert_allclose(ends[0], p[a], atol=2e-3)
        np.testing.assert_allclose(ends[1], p[b], atol=2e-3)


def test_perception_effects_reach_the_observation_not_the_metrics():
    model = PerceptionModel(joint_loss_rate=0.5, covered=((0.5, 1.0),))
    env = StaticTargetEnv(human=far_person(), perception=model)
    obs, info = env.reset(seed=3)
    lost = []
    covered = []
    for _ in range(60):
        obs, _, _, _, info = env.step(np.zeros(3))
        mask = obs[47:56]
        lost.append(mask.sum() < 9)
        covered.append(info["camera_covered"])
        # Metrics use the true pose: never NaN.
        assert all(np.isfinite(v) for v in info["distance"].values())
        if info["camera_covered"]:
            assert mask.sum() == 0 and np.all(obs[20:47] == 0.0)
    assert any(lost) and any(covered)


@pytest.mark.parametrize("bad", [{"head": -0.1}, {"torso": float("nan")}, {"legs": 0.3}, {"arms": float("inf")}])
def test_bad_safe_distances_are_rejected(bad):
    with pytest.raises(ValueError, match="d_safe"):
        StaticTargetEnv(human=far_person(), d_safe=bad)


@pytest.mark.parametrize("bad", [[np.nan, 0.0, 0.0], [0.0, np.inf, 0.0]])
def test_non_finite_actions_are_rejected_without_moving(bad):
    env = StaticTargetEnv(human=far_person())
    env.reset(seed=0)
    q = env.q
    with pytest.raises(ValueError, match="NaN or infinite"):
        env.step(np.array(bad))
    np.testing.assert_array_equal(env.q, q)


def test_unknown_scenario_and_bad_settings_are_rejected():
    with pytest.raises(ValueError, match="scenario"):
        StaticTargetEnv(human="approach_stay_leeve")
    with pytest.raises(ValueError, match="multiple"):
        StaticTargetEnv(human=far_person(), control_hz=1000.0, policy_hz=30.0)
    with pytest.raises(ValueError, match="reach"):
        StaticTargetEnv(human=far_person(), target=(2.0, 0.0, 0.5))
    with pytest.raises(ValueError, match="entity"):
        StaticTargetEnv(human=far_person(), entities=("elbow",))


def test_extra_robot_entities_are_measured():
    env = StaticTargetEnv(human=far_person(), entities=("ee", "joint6", "joint5"))
    _, info = env.reset(seed=0)
    per = info["distance_per_entity"]
    assert set(per) == {"ee", "joint6", "joint5"}
    for region in REGIONS:
        assert info["distance"][region] == pytest.approx(min(per[e][region] for e in per))


@pytest.mark.usefixtures("offscreen_rendering")
def test_render_rgb_array():
    env = StaticTargetEnv(human=far_person(), render_mode="rgb_array", width=160, height=120)
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (120, 160, 3) and frame.dtype == np.uint8
    assert frame.std() > 5  # not a blank image
    env.close()


def test_pick_and_place_sequencer_shuttles_the_cube():
    env = PickPlaceEnv(human=far_person())
    policy = PickPlaceSequencer()
    obs, info = env.reset(seed=0)
    assert info["picks"] == 0 and not info["holding"]
    np.testing.assert_allclose(info["target"], env.props.pick, atol=1e-3)
    for _ in range(1500):
        obs, _reward, terminated, _truncated, info = env.step(policy(obs, info))
        assert not terminated, "the cube fell"
        if info["places"] >= 2:
            break
    assert info["picks"] >= 2 and info["places"] >= 2
    # After the second place the cube is back at the pick point.
    np.testing.assert_allclose(info["cube_position"], env.props.pick, atol=0.03)


@pytest.mark.parametrize("clip", ["thumm/HumanRobotHandover/3", "buetepage/shaking/pair_0_rec_1_user_1"])
def test_recorded_people_stand_on_the_floor_beside_the_table(clip, recorded_clips):
    if clip not in recorded_clips:
        pytest.skip(f"{clip} is not in the data folder")
    env = gym.make("hri_gym/StaticTarget-v0", human=clip)
    _, info = env.reset(seed=0)
    for _ in range(20):
        _, _, _, _, info = env.step(np.zeros(3))
    body = env.unwrapped.human.positions_at(info["time"])
    floor = -env.unwrapped.table_height
    assert 0.8 < body[0, 2] - floor < 1.5  # torso height above the floor
    assert all(np.isfinite(v) for v in info["distance"].values())
    env.close()


def test_pick_place_reward_is_progress_plus_bonuses_and_a_drop_costs():
    env = PickPlaceEnv(human=far_person(), control_hz=500)
    obs, info = env.reset(seed=0)
    law = GoToTarget(eta=2.0, max_speed=0.2)
    rewards = []
    for _ in range(10):  # towards the cube: no pick yet, the reward is the progress alone
        ee_before = info["ee_position"]
        obs, reward, terminated, _, info = env.step(np.concatenate((law(obs, info), (-1.0,))))
        target = info["target"]  # the cube: both distances to where it is now
        progress = np.linalg.norm(target - ee_before) - np.linalg.norm(target - info["ee_position"])
        assert reward == pytest.approx(env.progress_gain * progress, abs=1e-9)
        assert not terminated
        rewards.append(reward)
    assert sum(rewards) > 0.05  # 10 per metre of approach
    # Standing still earns nothing, so ending the episode early can never pay.
    for _ in range(15):  # (after braking)
        _, reward, *_ = env.step(np.array([0.0, 0.0, 0.0, -1.0]))
    assert abs(reward) < 1e-3
    # Knock the cube to the floor: the episode ends and the drop costs.
    cube = env._cube_qpos
    env.data.qpos[cube : cube + 3] = (0.6, 0.9, -0.75)
    _, reward, terminated, _, info = env.step(np.array([0.0, 0.0, 0.0, -1.0]))
    assert terminated and info["cube_dropped"]
    assert reward < -env.drop_penalty + 1.0
