"""The fused control tick (one compiled call for the ticks without a tick controller) gives
bit for bit what the plain Python tick gives, and says when it cannot run."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
import pytest

import hri_gym  # noqa: F401
from hri_gym.envs import native
from hri_gym.envs.static_target_v0 import StaticTargetEnv
from hri_gym.humans.perception import PerceivedHuman, PerceptionModel
from hri_gym.humans.source import ArrayHuman
from tests.people import walking_person
from tests.plain_ticks import count_plain_ticks

pytestmark = pytest.mark.skipif(not native.available(), reason="the fused tick is not available here")


def _walk_into_robot() -> ArrayHuman:
    poses = walking_person(1.5, 0.3, 3.0)
    poses[..., 2] -= 0.75  # chest at the end-effector's height
    return ArrayHuman(poses)


def _rollout(env: Any, fused: bool, steps: int, seed: int = 3) -> dict[str, Any]:
    base = env.unwrapped
    base.fused_ticks = fused
    python_ticks = count_plain_ticks(env)
    obs, info = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    observations, contacts, collisions = [obs], [], []
    for _ in range(steps):
        action = rng.uniform(-0.5, 0.5, env.action_space.shape) * env.action_space.high
        obs, _, _, _, info = env.step(action)
        observations.append(obs)
        contacts.append(info["contacts"])
        collisions.append(info["collision"])
    d = base.data
    return {
        "obs": np.array(observations), "contacts": contacts, "collisions": collisions,
        "state": np.concatenate((d.qpos, d.qvel, d.ctrl, d.mocap_pos.ravel(), d.mocap_quat.ravel())),
        "sizes": base.model.geom_size.copy(), "python_ticks": python_ticks(), "ticks": steps * base.n_substeps,
    }


def _same(a: dict[str, Any], b: dict[str, Any]) -> None:
    np.testing.assert_array_equal(a["obs"], b["obs"])  # bitwise: both feed the physics
    np.testing.assert_array_equal(a["state"], b["state"])
    np.testing.assert_array_equal(a["sizes"], b["sizes"])
    assert a["contacts"] == b["contacts"]
    assert a["collisions"] == b["collisions"]


def test_probed_fields_read_what_the_bindings_read() -> None:
    env = StaticTargetEnv(human=_walk_into_robot())
    env.reset(seed=0)
    time, ncon, contact = native.data_views(env.data)
    fields = native.data_fields()
    assert fields is not None
    seen_contact = False
    for _ in range(120):
        env.step(np.zeros(3))
        d = env.data
        assert time[0] == d.time and ncon[0] == d.ncon
        if d.ncon:
            seen_contact = True
            assert int(contact[0]) == d.contact.dist.ctypes.data
            assert fields.contact_size == d.contact.geom.strides[0]
    assert seen_contact


@pytest.mark.parametrize("mode", ["ee_velocity", "joint_velocity"])
def test_fused_tick_matches_plain_tick_through_contacts(mode: str) -> None:
    runs = [_rollout(StaticTargetEnv(human=_walk_into_robot(), action_mode=mode), fused, 120) for fused in (True, False)]
    _same(*runs)
    assert any(runs[0]["collisions"]), "the scene must exercise the contact check"
    # Fused: a plain tick only at the person's new frames (30 Hz against 1 kHz ticks).
    assert runs[0]["python_ticks"] < 0.1 * runs[0]["ticks"]
    assert runs[1]["python_ticks"] == runs[1]["ticks"]


@pytest.mark.parametrize(
    ("env_id", "human", "mode"),
    [
        ("hri_gym/StaticTarget-v0", "thumm/ObjectInspection/7", "ee_velocity"),
        ("hri_gym/PickPlace-v0", None, "joint_velocity"),
        ("hri_gym/PickPlace-v0", None, "ee_velocity"),  # attitude per tick: plain throughout
    ],
)
def test_fused_tick_matches_plain_tick_in_the_registered_envs(env_id: str, human: str | None, mode: str) -> None:
    kwargs = {"action_mode": mode} | ({"human": human} if human else {})
    try:
        runs = [_rollout(gym.make(env_id, **kwargs), fused, 60) for fused in (True, False)]
    except (FileNotFoundError, KeyError, ValueError) as err:  # a recorded clip not on this machine
        pytest.skip(f"clip not available: {err}")
    _same(*runs)
    if env_id.endswith("PickPlace-v0") and mode == "ee_velocity":
        assert runs[0]["python_ticks"] == runs[0]["ticks"]


def test_past_the_end_of_a_clip_the_fused_tick_holds_the_last_frame() -> None:
    clip = walking_person(1.5, 0.6, 0.5)  # 0.5 s: the 60 steps run 0.7 s past its end
    assert len(clip) / 30.0 < 0.5 * 60 * 0.02
    runs = [_rollout(StaticTargetEnv(human=ArrayHuman(clip)), fused, 60) for fused in (True, False)]
    _same(*runs)
    # No plain tick, the held stretch included (the env holds the last frame in Python).
    assert runs[0]["python_ticks"] == 0


class _Stall(ArrayHuman):
    """Holds frame 15 from 0.5 s to 0.713 s, then follows the clock again: a hold before the
    end of the motion, which the fused tick must not treat as the end's."""

    def keyframes(self, t: float) -> tuple[int, np.ndarray, np.ndarray, float] | None:
        if 15 / self.rate_hz <= t < 0.713:
            frame = self._truth[15]
            return 15, frame, frame, 0.0
        return super().keyframes(t)


def test_a_hold_before_the_end_keeps_the_body_where_the_plain_tick_puts_it() -> None:
    bodies = {}
    for fused in (True, False):
        env = StaticTargetEnv(human=_Stall(walking_person(1.5, 0.6, 2.0)))
        env.fused_ticks = fused
        env.reset(seed=3)
        rows = []
        for _ in range(40):
            env.step(np.zeros(3))
            rows.append(env.data.mocap_pos.copy())
        bodies[fused] = np.array(rows)
    np.testing.assert_array_equal(bodies[True], bodies[False])  # after every step, not only the last


class _ShiftedClock(ArrayHuman):
    """Key frames half a frame late: a source that does not follow the default clock."""

    def keyframes(self, t: float) -> tuple[int, np.ndarray, np.ndarray, float] | None:
        return super().keyframes(max(t - 0.5 / self.rate_hz, 0.0))

    def positions_at(self, t: float) -> np.ndarray:
        return super().positions_at(max(t - 0.5 / self.rate_hz, 0.0))


def test_a_source_on_another_clock_keeps_the_plain_tick() -> None:
    runs = [_rollout(StaticTargetEnv(human=_ShiftedClock(walking_person(2.0, 1.0, 2.0))), f, 40) for f in (True, False)]
    _same(*runs)
    assert runs[0]["python_ticks"] > 0.5 * runs[0]["ticks"]


def test_kernel_contact_check_reads_mujoco_contacts() -> None:
    env = StaticTargetEnv(human=_walk_into_robot())
    env.reset(seed=0)
    m, d = env.model, env.data
    checked = 0
    for _ in range(150):
        env.step(np.zeros(3))
        mujoco.mj_forward(m, d)
        if d.ncon:
            fields = native.data_fields()
            assert fields is not None
            from hri_gym.envs.kernels import _human_contact

            _, ncon, contact = native.data_views(d)
            got = _human_contact(
                int(ncon[0]), int(contact[0]), fields.contact_geom, fields.contact_size,
                np.zeros(2, np.int32), env._robot_geoms, env._human_geoms,
            )
            g = d.contact.geom
            expected = bool(((env._robot_geoms[g[:, 0]] & env._human_geoms[g[:, 1]])
                             | (env._robot_geoms[g[:, 1]] & env._human_geoms[g[:, 0]])).any())
            assert got == expected
            checked += 1
    assert checked


def _stepped_and_copied() -> tuple[StaticTargetEnv, StaticTargetEnv, np.ndarray]:
    """An env five steps in, its deep copy, and the original's joint positions at the copy."""
    import copy

    env = StaticTargetEnv(human=_walk_into_robot())
    env.reset(seed=0)
    for _ in range(5):
        env.step(np.full(3, 0.1))
    return env, copy.deepcopy(env), env.data.qpos.copy()


def test_a_deep_copy_steps_its_own_data() -> None:
    env, twin, before = _stepped_and_copied()
    for _ in range(10):
        twin.step(np.full(3, 0.2))
    np.testing.assert_array_equal(env.data.qpos, before)  # the original did not move
    for _ in range(10):
        obs, *_ = env.step(np.full(3, 0.2))
    np.testing.assert_array_equal(twin._observation(), obs)  # and the copy ran the same physics


def test_without_the_native_library_the_env_runs_the_plain_code(monkeypatch: pytest.MonkeyPatch) -> None:
    runs = {}
    for available in (True, False):
        monkeypatch.setattr(native, "available", lambda a=available: a)
        env = StaticTargetEnv(human=_walk_into_robot())
        assert (env._fused_args is not None) == available
        runs[available] = _rollout(env, True, 40)
    _same(runs[True], runs[False])
    assert runs[False]["python_ticks"] == runs[False]["ticks"]


def _calls(env: Any, name: str) -> Callable[[], int]:
    base, method, count = env.unwrapped, getattr(env.unwrapped, name), [0]

    def counted(*args: Any) -> Any:
        count[0] += 1
        return method(*args)

    setattr(base, name, counted)
    return lambda: count[0]


@pytest.mark.parametrize("perceived", [False, True])
def test_the_fused_ticks_set_the_persons_frames_up_themselves(perceived: bool) -> None:
    # A person walking past (no contact), seen through a camera with latency and noise or
    # not: one compiled call per step, none of the person's 30 Hz frames set up in Python,
    # and the plain tick's numbers to the bit.
    perception = PerceptionModel(noise_std=0.01, latency=0.05, drop_rate=0.1) if perceived else None
    runs = []
    for fused in (True, False):
        env = StaticTargetEnv(human=ArrayHuman(walking_person(2.0, 1.0, 3.0)), perception=perception)
        calls, prepares = _calls(env, "_run_ticks"), _calls(env, "_prepare_fused_tick")
        runs.append(_rollout(env, fused, 60))
        if fused:
            assert calls() == 60 and prepares() == 0
            assert runs[-1]["python_ticks"] == 0
    _same(*runs)


def test_a_source_with_its_own_key_frame_rule_has_no_table() -> None:
    clip = walking_person(2.0, 1.0, 1.0)
    frames, rate, loop = ArrayHuman(clip, rate_hz=25.0, loop=True).keyframe_table()  # type: ignore[misc]
    np.testing.assert_array_equal(frames, ArrayHuman(clip).frames)
    assert (rate, loop) == (25.0, True)
    assert _Stall(clip).keyframe_table() is None and _ShiftedClock(clip).keyframe_table() is None
    assert PerceivedHuman(_Stall(clip), PerceptionModel()).keyframe_table() is None
    assert PerceivedHuman(ArrayHuman(clip), PerceptionModel()).keyframe_table() is not None
    patched = ArrayHuman(clip)
    patched.keyframes = _Stall(clip).keyframes  # type: ignore[method-assign]  # an instance's own rule
    assert patched.keyframe_table() is None

    class _OwnRule(PerceivedHuman):
        def keyframes(self, t: float) -> tuple[int, np.ndarray, np.ndarray, float] | None:
            return None

    assert _OwnRule(ArrayHuman(clip), PerceptionModel()).keyframe_table() is None


def test_a_deep_copy_resets_its_own_data() -> None:
    env, twin, before = _stepped_and_copied()
    obs, info = twin.reset(seed=1)
    np.testing.assert_array_equal(env.data.qpos, before)  # the original was not reset
    np.testing.assert_array_equal(info["ee_position"], twin.data.site_xpos[twin._ee_site])
    np.testing.assert_array_equal(obs[:7], twin.data.qpos[:7])


def test_a_task_whose_terms_disagree_with_its_size_gets_a_clear_error() -> None:
    class _Wrong(StaticTargetEnv):
        def _task_observation(self) -> np.ndarray:
            return np.zeros(2)  # _task_observation_size() says 0

    with pytest.raises(RuntimeError, match="_task_observation_size"):
        _Wrong().reset(seed=0)

    class _ShortTarget(StaticTargetEnv):
        def current_target(self) -> np.ndarray:
            return np.zeros(2)

    with pytest.raises(RuntimeError, match=r"target \(2,\) \(3 expected\)"):
        _ShortTarget().reset(seed=0)
