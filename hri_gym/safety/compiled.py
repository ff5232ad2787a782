"""The VFI filter's control tick inside the env's fused loop (issue 16).

:class:`CompiledTick` runs :class:`~hri_gym.safety.vfi.VFIController`'s tick for the default
problem (the person's and the floor's rows, the compiled QP backend) in compiled code, between
the env's command and its physics (:func:`hri_gym.envs.kernels.tick_command` and
:func:`~hri_gym.envs.kernels.tick_physics`): many control ticks in one call, as the env's
fused loop runs them without a filter. It does what the Python tick does, in the same order:
the guard's checks, the joint bounds, the entities' kinematics, the person's closest places,
the rows, the nominal's check, the solve and the clip into the bounds. Two things differ:

- the kinematics are MuJoCo's (``mj_kinematics``, ``mj_comPos``, ``mj_jacSite`` at the tick's
  joint positions, on the filter's own robot model, ``RobotModel.mj_model``, and a data of its
  own: the env's is never touched, even by a tick left to the Python tick; the robot alone,
  without the person's bodies, its sites and Jacobians are the env model's to the bit, for a
  quarter less time) where the Python tick asks Pinocchio, and the products are plain loops
  where it calls numpy: the numbers agree to rounding (~1e-15), not to the bit
  (``tests/test_safety_compiled.py`` holds the two together along closed-loop episodes);
- the state it leaves is the report and the wrapper's counts, not :attr:`GuardedController.state`;
- its ``solve_time`` is the compiled solve's alone (the Python tick's also covers the call into
  it), so the two paths' solve times are not comparable.

It reads the filter's solver and the rows' settings at every run (a solver put in later, with
another backend or iteration limit, is respected: another backend hands every tick to Python).

Whatever the compiled tick cannot decide it leaves to the Python tick, which then runs that
tick in full: a new camera frame (the tracker, the predictor and the obstacle are Python), a
tick earlier than the last (a new episode), a stale frame or forecast, a failed check of the
robot's state or the nominal, and a hard problem without a solution (the relaxed problem and
the stop are Python). A tick it runs is therefore one the Python tick would have solved or
passed unchanged.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from typing import Any

import mujoco
import numba
import numpy as np

from hri_gym.constants import ENTITY_NAMES, N_ARM
from hri_gym.envs import kernels, native
from hri_gym.humans.skeleton import HumanPose
from hri_gym.safety import dense_qp
from hri_gym.safety.assembly import _finish_pass, _located_rows
from hri_gym.safety.guard import RANGE_TOLERANCE, _guard_kernel
from hri_gym.safety.qp import _n_active, _violation
from hri_gym.safety.vfi import VFIController

__all__ = ["CompiledTick"]

_CLOCK_MONOTONIC = 1  # Linux's id; time.perf_counter reads the same clock
_NULL = np.uint64(0)  # no rotation Jacobian
_BACKEND = "goldfarb_idnani"  # the QP backend the compiled tick calls (hri_gym.safety.dense_qp)

# The stats array: what the Python side reads back after a run.
(_LAST_TIME, _TICKS, _SOLVE_SUM, _SOLVE_MAX, _N_ROWS, _ACTIVE, _SOLVE_TIME, _SOLVED) = range(8)
_MARGIN_MIN, _MARGIN = 8, 11  # (3,) each: the run's smallest margin per region, the last tick's
_N_STATS = 14


def unsupported(controller: VFIController) -> str:
    """Why ``controller``'s tick cannot run compiled ("" when it can)."""
    cfg = controller.config
    if sys.platform != "linux" or not native.available():
        return "the compiled tick needs MuJoCo's library visible to compiled code and Linux's clock"
    if type(controller) is not VFIController or controller._tick_rows is None:
        return "only VFIController's own tick without the person's velocity (use_zeta=False) is compiled"
    if cfg.solver != _BACKEND:
        return f"the compiled tick solves with {_BACKEND}; this filter's backend is {cfg.solver!r}"
    if cfg.solve_timeout is not None:
        return "a wall-clock solve timeout is checked by the Python tick only"
    if any(e not in ENTITY_NAMES for e in cfg.entities):
        return f"the compiled tick's entities are the named sites {ENTITY_NAMES}"
    return ""


class CompiledTick:
    """:class:`VFIController`'s tick compiled for an env's fused loop (see the module).

    Args:
        controller: the filter (:func:`unsupported` says which it can run).
        absorb: called by :meth:`finish` with the ticks run since the last call, the smallest
            margin per region over them (m, ``(3,)``, NaN where none), and their total and
            largest solve time (s).

    The env calls :meth:`run` for each stretch of compiled ticks (they end at camera frames)
    and :meth:`finish` before a Python tick and at the end of its step: the controller's report
    and clock, and the counts, are handed over once for the stretches between.
    """

    def __init__(self, controller: VFIController, absorb: Callable[[int, np.ndarray, float, float], None]) -> None:
        why = unsupported(controller)
        if why:
            raise ValueError(f"the compiled tick cannot run this filter: {why}")
        self.controller, self.absorb = controller, absorb
        # The kinematics' own model and data (see the module): its sites <entity>_site are the entities.
        self._kin_model = controller.robot.mj_model
        self._kin = mujoco.MjData(self._kin_model)
        self.stats = np.zeros(_N_STATS)
        self._pending = False  # ticks run since the last finish()
        self._person: tuple[Any, Any, Any] = (None, None, None)  # person()'s last answer and its inputs
        self._built: tuple[Any, ...] = ()
        self._static: tuple[Any, ...] = ()

    def _settings(self) -> tuple[Any, ...]:
        """What the compiled tick copies from the filter (its data, solver and rows' settings):
        a change (a replaced solver, an edited gain, a deep copy's own data) rebuilds it."""
        ctl = self.controller
        rows, solver = ctl._tick_rows, ctl.solver
        assert rows is not None
        return (
            self._kin_model._address, self._kin._address, id(solver), solver.backend, solver.max_iter, solver.tolerance,
            ctl.range_limit.gain, rows.human.eta_d, rows.human.one_jacobian, rows.floor.height, rows.floor.eta,
        )

    def _build(self) -> tuple[Any, ...]:
        """The arguments of :func:`_filter_tick` that stay between runs, in the order it
        unpacks them."""
        ctl, model = self.controller, self._kin_model
        cfg, rows = ctl.config, ctl._tick_rows
        assert rows is not None
        entities = cfg.entities
        n_e, k = len(entities), rows.k
        m = k + n_e
        human = rows.human
        return (
            model._address, self._kin._address, self._kin.qpos, self._kin.site_xpos,
            np.array([model.site(f"{e}_site").id for e in entities], dtype=np.int32), int(model.site("ee_site").id),
            entities.index("ee") if entities[0] == "ee" else -1, np.zeros((3, model.nv)),
            np.zeros((n_e, 3)), np.zeros((n_e, 3, N_ARM)), np.zeros((3, N_ARM)),
            ctl._qd_max, ctl._qdd_step, ctl._q_min, ctl._q_max, float(ctl.range_limit.gain), np.zeros((4, N_ARM)),
            rows._floats, rows._ints, rows._zero, ctl.active, np.zeros(3),
            human.active_regions, float(human.eta_d), bool(human.one_jacobian), human.MIN_SCALE_DISTANCE,
            float(rows.floor.height), float(rows.floor.eta), cfg.on_infeasible == "stop",
            (np.zeros((k, 3)), np.zeros(m), np.zeros(m), np.zeros(k, dtype=np.int64), np.zeros(m, dtype=np.int64),
             np.zeros((k, N_ARM)), np.zeros((m, N_ARM))),  # the rows: grad, h, scale, region, pose, product, G
            cfg.objective == "thesis", float(cfg.damping), np.zeros((N_ARM, N_ARM)), np.zeros(N_ARM),
            np.zeros(N_ARM), int(ctl.solver.max_iter), float(ctl.solver.tolerance), np.zeros(2, dtype=np.int64),
        )

    def person(self) -> tuple[Any, ...] | None:
        """The tracker's state for the next ticks, or None where the Python tick must run
        (no trusted person, a region's joints missing, a replaced problem)."""
        ctl = self.controller
        obstacle, fresh, rows = ctl.person.obstacle, ctl.person.freshness(), ctl._tick_rows
        if ctl.frame_error is not None or obstacle is None or fresh is None or obstacle.has_velocities:
            return None
        if rows is None or not ctl._default_problem(rows):
            return None
        last_obstacle, last_fresh, last = self._person
        if obstacle is last_obstacle and fresh == last_fresh:  # no new frame since the last run
            return last
        if ctl.guarded_region_missing(obstacle):
            return None
        person = (*fresh, *obstacle.kernel_arrays)
        self._person = (obstacle, fresh, person)
        return person

    def run(self, n: int, data: mujoco.MjData, frame: HumanPose | None, args: tuple[Any, ...]) -> tuple[int, int]:
        """Up to ``n`` ticks of the env's fused loop (``args``: what
        :func:`~hri_gym.envs.kernels.run_ticks` takes after ``n``, up to ``human_geoms``) with the filter, the
        person's camera frame ``frame`` taken in first (as the Python tick takes it in);
        ``(ticks done, why)`` as it returns them (0 ticks and ``TICKS_PYTHON`` where the
        Python tick must run the next one)."""
        self.controller.observe(frame)
        settings = self._settings()
        if settings != self._built:
            self._static, self._built = self._build(), settings
        person = self.person()
        if person is None or self.controller.solver.backend != _BACKEND:  # another solver put in since: Python
            return 0, kernels.TICKS_PYTHON
        stats = self.stats
        if not self._pending:  # the first stretch since the hand-over: from the controller's clock
            stats[_LAST_TIME] = self.controller._last_tick_time
            stats[_TICKS] = stats[_SOLVE_SUM] = stats[_SOLVE_MAX] = 0.0
            stats[_MARGIN_MIN:_MARGIN_MIN + 3] = np.nan
        before = stats[_TICKS]
        try:
            ticks, why = _run(n, *args, data.qpos, self._static, person, stats)  # type: ignore[call-arg]
        except Exception:  # the control loop must not raise: the Python tick runs this tick, and stops
            ticks, why = int(stats[_TICKS] - before), kernels.TICKS_PYTHON  # the ticks done before it
        self._pending = self._pending or ticks > 0
        return int(ticks), int(why)

    def finish(self) -> None:
        """Hand the ticks run since the last call to the controller (its report and clock, as
        the last of them left them) and to ``absorb``."""
        if not self._pending:
            return
        self._pending = False
        stats = self.stats
        self._report()
        margin = stats[_MARGIN_MIN:_MARGIN_MIN + 3].copy()
        self.absorb(int(stats[_TICKS]), margin, float(stats[_SOLVE_SUM]), float(stats[_SOLVE_MAX]))

    def _report(self) -> None:
        """The controller's report and clock as the run's last tick left them."""
        ctl, stats = self.controller, self.stats
        ctl._last_tick_time = float(stats[_LAST_TIME])
        report = ctl.report
        report.clear()
        report.n_rows = int(stats[_N_ROWS])
        report.active_rows = int(stats[_ACTIVE])
        report.margin[:] = stats[_MARGIN:_MARGIN + 3]
        solved = bool(stats[_SOLVED])
        report.solve_time = float(stats[_SOLVE_TIME])
        report.solver_status = dense_qp.NAMES[dense_qp.SOLVED] if solved else ""


@numba.njit(cache=True)
def _run(  # pragma: no cover - compiled; held to the Python tick by the tests
    n, m_ptr, d_ptr, time, ncon, contact, contact_geom, contact_size, pair,
    key_frame, key_rate, seen_frame, seen_rate,
    pos_a, pos_d, quat_a, quat_d, mocap_pos, mocap_quat, first, torso,
    cartesian, motion, site, site_xmat, goal, gain, jacp, jacr, jac, rot_err, twist, jjt, damping_eye, sol,
    qd_nominal, previous, qd_max, dqd_max, ctrl, robot_geoms, human_geoms, qpos, static, person, stats,
):
    """``kernels.run_ticks`` with :func:`_filter_tick` between the nominal and the limits."""
    v_nominal = motion if cartesian else motion[:0]
    qd = np.empty(qd_nominal.shape[0])
    for i in range(n):
        if not kernels.tick_command(
            m_ptr, d_ptr, time, key_frame, key_rate, seen_frame, seen_rate, pos_a, pos_d, quat_a, quat_d,
            mocap_pos, mocap_quat, first, torso, cartesian, motion, site, site_xmat, goal, gain, jacp, jacr, jac,
            rot_err, twist, jjt, damping_eye, sol, qd_nominal,
        ):
            return i, kernels.TICKS_PYTHON
        if not _filter_tick(time[0], qpos, qd_nominal, v_nominal, previous, static, person, stats, qd):
            return i, kernels.TICKS_PYTHON
        if kernels.tick_physics(
            m_ptr, d_ptr, ncon, contact, contact_geom, contact_size, pair, qd, previous, qd_max, dqd_max, ctrl,
            robot_geoms, human_geoms,
        ):
            return i + 1, kernels.TICKS_CONTACT
    return n, kernels.TICKS_DONE


@numba.njit(cache=True)
def _now(ts):  # pragma: no cover - compiled
    native.clock_gettime(_CLOCK_MONOTONIC, ts.ctypes.data)
    return ts[0] + 1e-9 * ts[1]


@numba.njit(cache=True)
def _filter_tick(  # pragma: no cover - compiled; VFIController.__call__ for the default problem
    t, qpos, nominal, v_nominal, previous, static, person, stats, qd,
):
    """The filter's command for this tick into ``qd``; False where the Python tick must run it."""
    (km_ptr, k_ptr, k_qpos, site_xpos, sites, ee_site, ee_entity, jacp, positions, jac, j_t, qd_max, qdd_step, q_min, q_max, range_gain, bounds,
     floats, ints, zero, region_active, margin, active_regions, eta, one_jacobian, min_scale, floor_height,
     floor_eta, cap, rows, thesis, damping, p, c, x, max_iter, tolerance, ts) = static
    grad, h, scale, region, pose, product, g = rows
    (accepted_time, max_age, made_at, horizon, a, u, inv_uu, zero_len, ds_a, ds_slope, slot_pose, tri_p0, tri_n,
     tri_m1, tri_m2, tri_ds, tri_pose) = person
    n_arm = qd.shape[0]
    # The guard: the clock, the person's freshness, the previous command, the robot's state.
    if t < stats[_LAST_TIME] or t - accepted_time > max_age or t - made_at > horizon:
        return False
    for j in range(n_arm):
        if not np.isfinite(previous[j]):
            return False
    q = qpos[:n_arm]
    if _guard_kernel(q, previous, nominal, v_nominal, qd_max, qdd_step, q_min, q_max, range_gain, RANGE_TOLERANCE,
                     bounds) != 0:
        return False
    lower, upper = bounds[2], bounds[3]
    # The entities' kinematics at q, on the kinematics' own data (only the arm's joints matter).
    k_qpos[:n_arm] = q
    native.mj_kinematics(km_ptr, k_ptr)
    native.mj_comPos(km_ptr, k_ptr)
    for e in range(sites.shape[0]):
        native.mj_jacSite(km_ptr, k_ptr, jacp.ctypes.data, _NULL, sites[e])
        for r in range(3):
            positions[e, r] = site_xpos[sites[e], r]
            for j in range(n_arm):
                jac[e, r, j] = jacp[r, j]
    if ee_entity >= 0:
        j_t[:] = jac[ee_entity]
    else:
        native.mj_jacSite(km_ptr, k_ptr, jacp.ctypes.data, _NULL, ee_site)
        j_t[:] = jacp[:, :n_arm]
    # The person's closest places, the report's margin and the rows (TickRows, in one pass).
    _located_rows(
        positions, a, u, inv_uu, zero_len, ds_a, ds_slope, slot_pose, tri_p0, tri_n, tri_m1, tri_m2, tri_ds, tri_pose,
        floats, ints, zero, region_active, margin, active_regions, eta, one_jacobian, min_scale, floor_height,
        floor_eta, grad, h, scale, region, pose,
    )
    per = grad.shape[0] // sites.shape[0]
    for i in range(grad.shape[0]):
        e = i // per
        for j in range(n_arm):
            product[i, j] = grad[i, 0] * jac[e, 0, j] + grad[i, 1] * jac[e, 1, j] + grad[i, 2] * jac[e, 2, j]
    _finish_pass(product, jac, lower, upper, cap, g, h)
    cartesian = v_nominal.shape[0] > 0
    if (not thesis or not cartesian) and _violation(g, h, lower, upper, nominal) <= 1e-12:
        src, solve_time, solved = nominal, 0.0, 0.0  # a safe nominal passes unchanged
    else:
        _objective(j_t, damping, thesis, cartesian, nominal, v_nominal, p, c)
        start = _now(ts)
        code, _ = dense_qp.solve_dense(p, c, g, h, lower, upper, max_iter, x)
        solve_time = _now(ts) - start
        if code != dense_qp.SOLVED or not _violation(g, h, lower, upper, x) <= tolerance:
            return False  # relax or stop: the Python tick
        src, solved = x, 1.0
    for j in range(n_arm):
        qd[j] = min(max(src[j], lower[j]), upper[j])
    _record(stats, t, g.shape[0], _n_active(g, h, src, 1e-6), solve_time, solved, margin)
    return True


@numba.njit(cache=True)
def _objective(j_t, damping, thesis, cartesian, nominal, v_nominal, p, c):  # pragma: no cover - compiled
    """``VFIController._objective`` into ``p`` and ``c``."""
    n = p.shape[0]
    for r in range(n):
        for k in range(n):
            if cartesian:
                p[r, k] = j_t[0, r] * j_t[0, k] + j_t[1, r] * j_t[1, k] + j_t[2, r] * j_t[2, k]
                if r == k:
                    p[r, k] += damping
            else:
                p[r, k] = 1.0 if r == k else 0.0
    for r in range(n):
        s = 0.0
        if thesis and cartesian:
            s = j_t[0, r] * v_nominal[0] + j_t[1, r] * v_nominal[1] + j_t[2, r] * v_nominal[2]
        else:
            for k in range(n):
                s += p[r, k] * nominal[k]
        c[r] = -2.0 * s
    for r in range(n):
        for k in range(n):
            p[r, k] *= 2.0


@numba.njit(cache=True)
def _record(stats, t, n_rows, active, solve_time, solved, margin):  # pragma: no cover - compiled
    stats[_LAST_TIME] = t
    stats[_TICKS] += 1.0
    stats[_SOLVE_SUM] += solve_time
    stats[_SOLVE_MAX] = max(stats[_SOLVE_MAX], solve_time)
    stats[_N_ROWS], stats[_ACTIVE], stats[_SOLVE_TIME], stats[_SOLVED] = n_rows, active, solve_time, solved
    for r in range(3):
        low = stats[_MARGIN_MIN + r]
        m = margin[r]
        # np.fmin, as the wrapper keeps its margins: NaN only where both are.
        stats[_MARGIN_MIN + r] = m if np.isnan(low) or m < low else low
        stats[_MARGIN + r] = m
