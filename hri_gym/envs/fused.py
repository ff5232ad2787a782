"""The env's fused control loop: many control ticks in one compiled call
(:func:`hri_gym.envs.kernels.run_ticks`), or with a compiled tick controller
(``HRIEnv.set_tick_controller(..., compiled=...)``), and the person's key frames it blends by."""

from __future__ import annotations

from typing import Any

import numpy as np

from hri_gym.constants import N_ARM
from hri_gym.envs import kernels, native

#: No key frames for the kernel to set up (read-only, as a source's frames are: one compiled type).
_NO_FRAMES = np.zeros((0, 9, 3))
_NO_FRAMES.setflags(write=False)


class FusedLoop:
    """:class:`~hri_gym.envs.base.HRIEnv`'s fused-loop methods (a mixin: they read the env's
    model, data, person and command state)."""

    # What the loop reads of the env (HRIEnv sets them; typed here for the type checker).
    model: Any
    data: Any
    body: Any
    human: Any
    tick_controller: Any
    compiled_tick: Any
    action_mode: str
    orientation_gain: float
    _fused_args: Any
    _cartesian: Any
    _observed: Any
    _body_clock_ok: bool
    _body_frame: int
    _body_held: bool
    _settled: bool
    _human_frame_index: int
    _ee_site: int
    _ee_xmat: np.ndarray
    _ee_rot0: np.ndarray
    _qd_cmd: np.ndarray
    _qd_max: np.ndarray
    _dqd_max: np.ndarray
    _ctrl_view: np.ndarray
    _robot_geoms: np.ndarray
    _human_geoms: np.ndarray

    def _attitude_goal(self) -> np.ndarray:
        raise NotImplementedError  # HRIEnv's

    def _refresh_observed_human(self) -> None:
        raise NotImplementedError  # HRIEnv's

    def _fused_arguments(self) -> tuple[Any, ...]:
        """What :func:`kernels.run_ticks` takes that stays the same for the env's life."""
        d = self.data
        time, ncon, contact = native.data_views(d)
        fields = native.data_fields()
        assert fields is not None
        self._pair = np.zeros(2, dtype=np.int32)
        self._qd_nominal = np.zeros(N_ARM)
        self._key_out = np.zeros(1, dtype=np.int64)  # the key frame the kernel set up last
        self._advance_args: tuple[Any, ...] | None = None  # HumanBody.advance_arguments, once set up
        return (
            self.model._address, d._address, time, ncon, contact, fields.contact_geom, fields.contact_size,
            self._pair,
        ), (d.mocap_pos, d.mocap_quat, self.body.first, self.body.torso), self._cartesian.scratch

    def _run_ticks(self, motion: np.ndarray, n: int) -> tuple[int, int]:
        """Up to ``n`` ticks of :meth:`_control_tick` in one compiled call: of
        :func:`kernels.run_ticks`, or of the compiled tick controller's (which say when they
        return early and why). ``n`` is the rest of the step: without a tick controller, all
        ``n`` done, the kernel brings the kinematics up to date, as the step's end does, and
        ``_settled`` says so."""
        assert self._fused_args is not None
        mj, body, scratch = self._fused_args
        if not self._body_clock_ok or self._body_frame < 0:
            return 0, kernels.TICKS_PYTHON
        b = self.body
        cartesian = self.action_mode == "ee_velocity"
        goal = self._attitude_goal() if cartesian else self._ee_rot0
        # A held last frame blends at weight 0 whatever the clock says (key rate 0: frame 0).
        key_frame, key_rate = (0, 0.0) if self._body_held else (self._body_frame, self.human.rate_hz)
        # The camera frame matters in the ticks only to a tick controller (without one, the
        # step's end takes the latest): rate 0 and frame 0 and the kernel never stops for one.
        seen_frame, seen_rate = 0, 0.0
        if self.tick_controller is not None:
            seen_frame, seen_rate = self._human_frame_index, self.human.rate_hz
            # The controller's state may hold the last command: the kernel writes a new one.
            self._qd_cmd = self._qd_cmd.copy()
        args = (
            *mj, key_frame, key_rate, seen_frame, seen_rate,
            *b.keyframe_arrays, *body, cartesian, motion, self._ee_site, self._ee_xmat, goal,
            self.orientation_gain, *scratch, self._qd_nominal, self._qd_cmd, self._qd_max, self._dqd_max,
            self._ctrl_view, self._robot_geoms, self._human_geoms,
        )
        if self.tick_controller is not None:
            ticks, why = self.compiled_tick.run(n, self.data, self._observed, args)
            return int(ticks), int(why)
        # Key frames of ArrayHuman's rule the kernel sets up itself (not past the end of a clip,
        # which the hold in Python handles): no return to Python at each of the person's frames.
        frames, loop, advance = _NO_FRAMES, False, False
        table = None if self._body_held else self.human.keyframe_table()
        if table is not None and table[1] == key_rate:
            (frames, _, loop), advance = table, True
        if self._advance_args is None:  # the body's arrays, set up by its first set_keyframes
            self._advance_args = self.body.advance_arguments(self.model)
            if self._advance_args is None:
                raise RuntimeError("the fused tick ran before the person's first key frames were set up")
        ticks, why = kernels.run_ticks(n, *args, frames, loop, self._key_out, True, *self._advance_args)
        if advance:
            self._body_frame = int(self._key_out[0])
        self._settled = why == kernels.TICKS_DONE  # the kernel settled the kinematics (settle: True)
        return int(ticks), int(why)

    def _set_body_keys(self, t: float) -> float | None:
        """Set the body's key frames for time ``t`` where they change; the blend weight, or
        None for a source without key frames."""
        keys = self.human.keyframes(t)
        if keys is None:
            return None
        k, a, b, w = keys
        s = max(t, 0.0) * self.human.rate_hz
        # Past the end of its motion (HumanSource.duration) the source holds its last frame:
        # the blend no longer moves, whatever the clock. A hold before the end is not one: the
        # source may come back to the clock within a camera frame.
        self._body_held = (
            k != int(s) and w == 0.0 and (end := self.human.duration) is not None and t >= end
            and np.array_equal(a, b)
        )
        if k != self._body_frame:
            self.body.set_keyframes(self.model, a, b)
            self._body_frame = k
            # The fused tick blends by the clock (HumanSource.keyframes' contract): a source
            # whose frames follow another clock keeps the plain tick for the episode.
            if not self._body_held and (k != int(s) or not (w == s - k or np.array_equal(a, b))):
                self._body_clock_ok = False
        return w

    def _prepare_fused_tick(self, t: float) -> bool:
        """What the plain tick does first at ``t`` outside the physics: the person's new key
        frames and, for a tick controller, camera frame. Whether the fused tick can then run
        the tick (False: the plain tick must, e.g. past the end of a clip, where the key frame
        stops following the clock)."""
        if self._set_body_keys(t) is None or not self._body_clock_ok:
            return False
        # A new camera frame for the tick controller (without one, the step's end reads the
        # latest: a source's frame depends on the time it is asked for, not on the asking).
        if self.tick_controller is not None and int(t * self.human.rate_hz + 1e-9) != self._human_frame_index:
            self._refresh_observed_human()
        return self._body_held or self._body_frame == int(max(t, 0.0) * self.human.rate_hz)
