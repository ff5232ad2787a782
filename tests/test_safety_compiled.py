"""The VFI filter's compiled tick (CompiledTick) against its Python tick: the same command at
every tick it runs, from the same state; the ticks it leaves to the Python tick; the report and
the wrapper's counts it leaves behind."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
import pytest

import hri_gym  # noqa: F401
from hri_gym.envs import kernels
from hri_gym.humans.prediction import ConstantVelocityPredictor
from hri_gym.policies import GoToTarget
from hri_gym.safety import SafetyFilter, reasons
from hri_gym.safety.compiled import unsupported
from tests.plain_ticks import count_plain_ticks

pytestmark = pytest.mark.skipif(
    unsupported(SafetyFilter(gym.make("hri_gym/StaticTarget-v0")).filter) != "",
    reason="the compiled tick is not available here",
)


def _filtered(human: str = "approach_stay_leave", env_options: dict[str, Any] | None = None, **options: Any) -> Any:
    env = gym.make("hri_gym/StaticTarget-v0", human=human, **(env_options or {}))
    options = {"predictor": ConstantVelocityPredictor(sigma_rate=0.1), "k_sigma": 0.2, "compiled_tick": True} | options
    return SafetyFilter(env, **options)


def _tick_pairs(env: Any, steps: int, seed: int = 0) -> dict[str, Any]:
    """Each tick run compiled (one at a time), then again by the Python tick from the same
    state; the episode goes on from the Python tick's."""
    base, filt = env.unwrapped, env.filter
    run_ticks, saved = base._run_ticks, mujoco.MjData(base.model)
    out: dict[str, Any] = {"worst": 0.0, "compiled": 0, "python": 0, "statuses": set()}

    def paired(motion: np.ndarray, n: int) -> tuple[int, int]:
        mujoco.mj_copyData(saved, base.model, base.data)
        previous, last = base._qd_cmd.copy(), filt._last_tick_time
        ticks, why = run_ticks(motion, 1)
        base.compiled_tick.finish()  # the report of the compiled tick, as the env hands it over
        if not ticks:
            out["python"] += 1
            return ticks, why
        out["compiled"] += 1
        qd, report, solver_status = base._qd_cmd.copy(), filt.report.summary(), filt.report.solver_status
        mujoco.mj_copyData(base.data, base.model, saved)
        base._qd_cmd, filt._last_tick_time = previous, last
        contact = base._control_tick(motion)  # the Python tick from the same state
        again = filt.report.summary()
        out["statuses"].add(again["status"])
        out["worst"] = max(out["worst"], float(np.abs(qd - base._qd_cmd).max()))
        assert report["status"] == again["status"] == "ok"
        assert report["n_rows"] == again["n_rows"] and report["active_rows"] == again["active_rows"]
        assert solver_status == filt.report.solver_status and report["solve_time"] >= 0
        np.testing.assert_allclose(list(report["margin"].values()), list(again["margin"].values()), atol=1e-12)
        return 1, kernels.TICKS_CONTACT if contact else kernels.TICKS_PYTHON

    base._run_ticks = paired
    policy = GoToTarget()
    obs, info = env.reset(seed=seed)
    for _ in range(steps):
        obs, _, _, _, info = env.step(policy(obs, info))
        out["statuses"].add(info["safety_filter"]["status"])
    return out


def test_every_compiled_tick_commands_what_the_python_tick_does() -> None:
    """The person walks up to the robot and stays (every kind of tick: nominal passed,
    solved, relaxed; new frames): where the compiled tick runs, its command is the Python
    tick's to rounding; the others (relaxed, new frames) it leaves to the Python tick."""
    out = _tick_pairs(_filtered(), 200)
    assert out["worst"] < 1e-9
    assert out["statuses"] >= {"ok", "relaxed"}
    assert out["compiled"] > 0.9 * (out["compiled"] + out["python"])
    assert out["python"] > 0


@pytest.mark.parametrize("options", [
    {"entities": ("ee", "joint6", "joint5"), "on_infeasible": "stop"},
    {"jacobians": 1, "objective": "thesis"},
    {"predictor": None, "d_safe": {"arms": 0.0}},
])
def test_other_settings_command_what_the_python_tick_does(options: dict[str, Any]) -> None:
    out = _tick_pairs(_filtered(**options), 150)
    assert out["worst"] < 1e-9
    assert out["compiled"] > 0.5 * (out["compiled"] + out["python"])


def test_a_lossy_camera_hands_every_stale_tick_to_python() -> None:
    """Dropped, late and covered frames with a short frame age: the compiled tick runs only
    the ticks the Python tick solves or passes, never one it stops (stale person, covered
    camera, lost joints)."""
    from hri_gym.humans.perception import PerceptionModel

    camera = PerceptionModel(drop_rate=0.6, joint_loss_rate=0.005, covered=((1.0, 1.3),), latency=0.1, noise_std=0.005)
    out = _tick_pairs(_filtered(env_options={"perception": camera}, max_frame_age=0.15), 150)
    assert out["worst"] < 1e-9
    assert "stopped" in out["statuses"] and out["compiled"] > 0 and out["python"] > 0


def test_a_solver_put_in_after_construction_is_respected() -> None:
    """The compiled tick reads the filter's solver at each run: another backend hands every
    tick to the Python tick; another iteration limit is the one it solves with."""
    from hri_gym.safety.qp import QPSolver

    env = _filtered()
    base = env.unwrapped
    python_ticks = count_plain_ticks(env)
    policy = GoToTarget()
    obs, info = env.reset(seed=0)
    env.filter.solver = QPSolver("daqp")
    for _ in range(30):
        obs, _, _, _, info = env.step(policy(obs, info))
    assert python_ticks() == 30 * base.n_substeps
    env.filter.solver = QPSolver("goldfarb_idnani", max_iter=7)
    env.step(policy(obs, info))
    assert python_ticks() < 31 * base.n_substeps
    assert base.compiled_tick._static[-3] == 7  # _filter_tick's iteration limit


def test_a_compiled_step_reports_like_a_python_step() -> None:
    """One step of 20 ticks near the person: the same info, counts and margins (to rounding)."""
    runs = []
    for compiled in (True, False):
        env = _filtered(compiled_tick=compiled)
        policy = GoToTarget()
        obs, info = env.reset(seed=0)
        for _ in range(121):  # the person close, the nominal unsafe: the filter solves
            obs, _, _, _, info = env.step(policy(obs, info))
        runs.append((obs, info["safety_filter"]))
    (obs_a, a), (obs_b, b) = runs
    np.testing.assert_allclose(obs_a, obs_b, atol=1e-8)
    for key in ("status", "reason", "n_rows", "active_rows", "ticks", "stopped_ticks", "relaxed_ticks", "reasons"):
        assert a[key] == b[key], key
    np.testing.assert_allclose(list(a["margin"].values()), list(b["margin"].values()), atol=1e-8)
    assert a["solve_time_max"] > 0 and b["solve_time_max"] > 0  # solved ticks in the step


def test_the_env_runs_most_ticks_compiled_and_counts_them() -> None:
    env = _filtered()
    base = env.unwrapped
    python_ticks = count_plain_ticks(env)
    policy = GoToTarget()
    obs, info = env.reset(seed=0)
    ticks = 0
    for _ in range(150):
        obs, _, _, _, info = env.step(policy(obs, info))
        ticks += info["safety_filter"]["ticks"]
    assert ticks == 150 * base.n_substeps
    assert python_ticks() < 0.1 * ticks  # new camera frames are taken in, then run compiled


def test_a_frame_that_fails_stops_the_next_tick() -> None:
    """A camera frame taken in between ticks that raises stops the tick it belongs to, with
    the error, as inside the Python tick (the env takes each new frame in before the compiled
    tick runs)."""
    env = _filtered()
    filt = env.filter
    policy = GoToTarget()
    obs, info = env.reset(seed=0)
    for _ in range(20):
        obs, _, _, _, info = env.step(policy(obs, info))
    def broken(frame: Any) -> None:
        raise RuntimeError("camera gone")

    filt.person.see = broken  # type: ignore[method-assign]
    obs, _, _, _, info = env.step(policy(obs, info))
    sf = info["safety_filter"]
    assert sf["stopped_ticks"] == sf["ticks"] > 0 and sf["reasons"] == [reasons.FILTER_ERROR]
    assert "camera gone" in sf["reason"]


def test_unsupported_settings_are_refused_with_the_reason() -> None:
    with pytest.raises(ValueError, match="goldfarb_idnani"):
        SafetyFilter(gym.make("hri_gym/StaticTarget-v0"), solver="daqp", compiled_tick=True)
    with pytest.raises(ValueError, match="use_zeta"):
        SafetyFilter(gym.make("hri_gym/StaticTarget-v0"), use_zeta=True, compiled_tick=True)
    with pytest.raises(ValueError, match="timeout"):
        SafetyFilter(gym.make("hri_gym/StaticTarget-v0"), solve_timeout=0.01, compiled_tick=True)


def test_a_deep_copy_runs_on_its_own_data() -> None:
    import copy

    env = _filtered()
    policy = GoToTarget()
    obs, info = env.reset(seed=0)
    for _ in range(110):  # the person close: the filter solves and relaxes
        obs, _, _, _, info = env.step(policy(obs, info))
    twin = copy.deepcopy(env)
    assert twin.unwrapped.compiled_tick._kin is not env.unwrapped.compiled_tick._kin
    for _ in range(30):
        action = policy(obs, info)
        obs, _, _, _, info = env.step(action)
        obs_twin, _, _, _, _ = twin.step(action)
        np.testing.assert_array_equal(obs, obs_twin)


def test_an_error_in_the_compiled_tick_leaves_the_tick_to_python(monkeypatch: pytest.MonkeyPatch) -> None:
    """Whatever the compiled tick raises, env.step does not: the ticks it finished count, and
    the Python tick runs the rest."""
    from hri_gym.safety import compiled

    env = _filtered()
    policy = GoToTarget()
    obs, info = env.reset(seed=0)
    for _ in range(5):
        obs, _, _, _, info = env.step(policy(obs, info))

    def broken(*args: Any) -> tuple[int, int]:
        raise ZeroDivisionError("inside the kernel")

    monkeypatch.setattr(compiled, "_run", broken)
    obs, _, _, _, info = env.step(policy(obs, info))
    assert info["safety_filter"]["ticks"] == env.unwrapped.n_substeps
