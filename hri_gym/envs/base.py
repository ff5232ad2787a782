"""The shared environment: Panda and person in MuJoCo, the control loop, safety metrics in `info`."""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
import numpy.typing as npt

from hri_gym.constants import DEFAULT_D_SAFE, ENTITY_NAMES, N_ARM
from hri_gym.envs import kernels, native
from hri_gym.envs.fused import FusedLoop
from hri_gym.envs.scene import HumanBody, human_geom_mask, robot_geom_mask
from hri_gym.humans.perception import PerceivedHuman, PerceptionModel
from hri_gym.humans.registry import make_human
from hri_gym.humans.skeleton import N_JOINTS
from hri_gym.humans.source import HumanSource
from hri_gym.metrics import SafetyMetrics
from hri_gym.robot.control import CartesianResolver, solve_ik
from hri_gym.robot.model import RobotLimits, RobotModel
from hri_gym.safety.tick import ControlTick, TickController
from hri_gym.validation import all_finite, check_d_safe, finite_vector

ACTION_MODES = ("ee_velocity", "joint_velocity")
CAMERAS = ("overview", "side", "top")


class HRIEnv(FusedLoop, gym.Env[np.ndarray, np.ndarray], ABC):
    """Base class of the hri-gym environments (see the registered subclasses for the tables).

    Args:
        human: a scripted scenario name, a recorded clip name (``"buetepage/..."``,
            ``"thumm/..."``), or any :class:`~hri_gym.humans.HumanSource`.
        d_safe: safe distance per region in metres, ``{"arms": ..., "torso": ..., "head": ...}``;
            regions left out keep their defaults.
        perception: camera effects applied to what policies and filters see.
        action_mode: ``"ee_velocity"`` (Cartesian end-effector velocity, m/s) or
            ``"joint_velocity"`` (rad/s).
        policy_hz: policy rate; ``dt = 1 / policy_hz`` is one ``step``.
        control_hz: control (and physics) rate; the tick controller runs at this rate.
        max_ee_speed: bound of the Cartesian action in m/s.
        entities: robot points whose distance to the person is measured (``"ee"``, ``"hand"``,
            ``"joint5"``, ``"joint6"``, ``"joint7"``).
        render_mode: ``"rgb_array"`` or None.
        camera: scene camera used for rendering (``"overview"``, ``"side"``, ``"top"``).
        table_height: the robot stands on a table this high (m), as in the thesis's lab; the
            floor, where named people stand, is at ``z = -table_height``. 0 puts the base on
            the floor (then scripted people crouch to bring their heads near the targets).
    """

    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 25}  # noqa: RUF012

    default_d_safe: Mapping[str, float] = DEFAULT_D_SAFE
    default_human = "approach_stay_leave"
    #: Gain (1/s) of the orientation servo that keeps the gripper's attitude in Cartesian mode.
    orientation_gain = 5.0
    #: Damping (m) of the damped least-squares resolution of Cartesian velocities.
    dls_damping = 0.05
    #: Whether :meth:`_attitude_goal` stays the same through a policy step (then the ticks
    #: without a tick controller run fused, in one compiled call; see :meth:`_run_ticks`).
    attitude_goal_per_step = True
    #: Run ticks without a tick controller fused (set False on an env, or the class, for the
    #: plain Python tick throughout; the two give the same numbers, bit for bit).
    fused_ticks = True

    def __init__(
        self,
        human: str | HumanSource | None = None,
        d_safe: Mapping[str, float] | None = None,
        perception: PerceptionModel | None = None,
        action_mode: str = "ee_velocity",
        policy_hz: float = 50.0,
        control_hz: float = 1000.0,
        max_ee_speed: float = 0.5,
        entities: tuple[str, ...] = ("ee",),
        render_mode: str | None = None,
        camera: str = "overview",
        width: int = 480,
        height: int = 360,
        table_height: float = 0.8,
    ) -> None:
        if action_mode not in ACTION_MODES:
            raise ValueError(f"action_mode must be one of {ACTION_MODES}; got {action_mode!r}")
        if render_mode == "human":
            raise ValueError(
                "render_mode='human' (a window) is not supported: use render_mode='rgb_array' and "
                "show the frames env.render() returns, or run `hri-gym run`, which writes a video"
            )
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"render_mode must be None or 'rgb_array'; got {render_mode!r}")
        if camera not in CAMERAS:
            raise ValueError(f"camera must be one of {CAMERAS}; got {camera!r}")
        for name, rate in (("policy_hz", policy_hz), ("control_hz", control_hz)):
            if not (math.isfinite(rate) and rate > 0):
                raise ValueError(f"{name} must be a positive frequency in Hz; got {rate!r}")
        ratio = control_hz / policy_hz
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise ValueError(
                f"control_hz ({control_hz}) must be a whole multiple of policy_hz ({policy_hz})"
            )
        if not (math.isfinite(max_ee_speed) and max_ee_speed > 0):
            raise ValueError(f"max_ee_speed must be positive (m/s); got {max_ee_speed!r}")

        self.action_mode = action_mode
        self.control_dt = 1.0 / control_hz
        self.n_substeps = round(ratio)
        self.dt = self.n_substeps * self.control_dt
        self.max_ee_speed = float(max_ee_speed)
        self.render_mode = render_mode
        self.camera = camera
        self.width, self.height = int(width), int(height)
        self.metadata = {**self.metadata, "render_fps": round(policy_hz)}

        if not (math.isfinite(table_height) and table_height >= 0):
            raise ValueError(f"table_height must be finite and >= 0 metres; got {table_height!r}")
        self.table_height = float(table_height)
        source = make_human(self.default_human if human is None else human, floor_z=-self.table_height)
        self.human: HumanSource = PerceivedHuman(source, perception) if perception else source
        self.d_safe = check_d_safe(d_safe, self.default_d_safe)

        self.robot = RobotModel.panda()
        self.limits: RobotLimits = self.robot.limits
        self.model = self._build_model()
        self.model.opt.timestep = self.control_dt
        self.data = mujoco.MjData(self.model)
        self._scratch = mujoco.MjData(self.model)
        self.metrics = SafetyMetrics(entities=entities, d_safe=self.d_safe)
        self.entities = self.metrics.entities
        self._index_model()

        self.tick_controller: TickController | None = None
        self.compiled_tick: Any = None
        self._tick = ControlTick(self.control_dt)
        self._renderer: mujoco.Renderer | None = None
        self._set_spaces()

    # -- subclass hooks -------------------------------------------------------------------------

    @abstractmethod
    def _build_model(self) -> mujoco.MjModel: ...

    @abstractmethod
    def _task_observation(self) -> np.ndarray: ...

    @abstractmethod
    def _task_observation_size(self) -> int: ...

    @abstractmethod
    def _task_reset(self) -> None: ...

    @abstractmethod
    def _task_update(self) -> tuple[float, bool, dict[str, Any]]:
        """Advance the task after a policy step: (reward, terminated, task info)."""

    @abstractmethod
    def _initial_configuration(self) -> np.ndarray: ...

    @abstractmethod
    def current_target(self) -> np.ndarray: ...

    def _apply_gripper(self, action: np.ndarray) -> None:
        """Tasks with a gripper read their part of the action here (once per policy step)."""

    def _attitude_goal(self) -> np.ndarray:
        """``(3, 3)`` world attitude the Cartesian controller holds the gripper at (the start's)."""
        return self._ee_rot0

    @property
    def n_extra_actions(self) -> int:
        return 0

    # -- set-up ---------------------------------------------------------------------------------

    def _index_model(self) -> None:
        m = self.model
        joint_ids = [m.joint(f"joint{i}").id for i in range(1, N_ARM + 1)]
        self._qpos_idx = np.array([m.jnt_qposadr[j] for j in joint_ids])
        self._qvel_idx = np.array([m.jnt_dofadr[j] for j in joint_ids])
        self._act_idx = np.array([m.actuator(f"act_joint{i}").id for i in range(1, N_ARM + 1)])
        self._ee_site = m.site("ee_site").id
        # Entities are sites (ee, hand, joint5-7) or, for any other name, MJCF bodies.
        try:
            self._entity_sites = np.array([m.site(f"{e}_site").id for e in self.entities if e in ENTITY_NAMES], dtype=int)
            self._entity_bodies = np.array([m.body(e).id for e in self.entities if e not in ENTITY_NAMES], dtype=int)
        except KeyError as err:
            raise ValueError(f"unknown robot entity: {err}; bodies are named like 'panda_link4'") from None
        named = [e for e in self.entities if e in ENTITY_NAMES] + [e for e in self.entities if e not in ENTITY_NAMES]
        self._entity_order = np.array([named.index(e) for e in self.entities])
        # The arm's joints, dofs and actuators come first and in order: index them by one slice.
        for idx in (self._qpos_idx, self._qvel_idx, self._act_idx):
            if not np.array_equal(idx, np.arange(N_ARM)):
                raise RuntimeError("the Panda's arm joints and actuators must come first in the model")
        self._arm = slice(0, N_ARM)
        self._cartesian = CartesianResolver(m.nv, self.dls_damping)
        self._qd_max = self.limits.qd_max.copy()
        self._dqd_max = self.limits.qdd_max * self.control_dt
        self._robot_geoms = robot_geom_mask(m)
        self._human_geoms = human_geom_mask(m)
        self.body = HumanBody(m)
        self._bind_data()

    def _bind_data(self) -> None:
        """Views into ``self.data``'s buffers (an attribute read makes a new array object each
        time) and the fused tick's pointers into it; bound again when the data is another
        (a deep copy of the env), so that a copy never steps its original's memory."""
        d = self.data
        self._data_address = d._address
        self._ctrl_view = d.ctrl
        self._q_arm, self._qd_arm = d.qpos[self._arm], d.qvel[self._arm]
        self._ee_xmat = d.site_xmat[self._ee_site]
        # Every step reads these (an MjData attribute makes a new array object each time).
        self._qpos, self._qvel, self._site_xpos, self._xpos = d.qpos, d.qvel, d.site_xpos, d.xpos
        self._ee_xpos = d.site_xpos[self._ee_site]
        self._fused_args = self._fused_arguments() if native.available() else None

    def _ensure_bound(self) -> None:
        """Bind the views again where ``self.data`` is another (a deep copy: its views were copied
        as arrays of their own)."""
        if self.data._address != self._data_address:
            self._bind_data()

    def _set_spaces(self) -> None:
        if self.action_mode == "ee_velocity":
            low = np.full(3, -self.max_ee_speed)
        else:
            low = -self.limits.qd_max.copy()
        if self.n_extra_actions:
            low = np.concatenate([low, -np.ones(self.n_extra_actions)])
        self.action_space = gym.spaces.Box(low.astype(np.float32), -low.astype(np.float32))
        n_obs = 7 + 7 + 3 + 3 + self._task_observation_size() + N_JOINTS * 3 + N_JOINTS + 1
        self._observation_size = n_obs
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (n_obs,), dtype=np.float64)
        self._clipped_space: gym.spaces.Space[Any] | None = None  # _bounded_action's bounds are its

    # -- state accessors ------------------------------------------------------------------------

    @property
    def q(self) -> np.ndarray:
        return self.data.qpos[self._qpos_idx].copy()

    @property
    def qd(self) -> np.ndarray:
        return self.data.qvel[self._qvel_idx].copy()

    @property
    def ee_position(self) -> np.ndarray:
        return self.data.site_xpos[self._ee_site].copy()

    @property
    def time(self) -> float:
        return float(self.data.time)

    # -- Gymnasium API --------------------------------------------------------------------------

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self._ensure_bound()
        self.human.reset(int(self.np_random.integers(2**31 - 1)))
        mujoco.mj_resetData(self.model, self.data)
        q0 = self._initial_configuration()
        self.data.qpos[self._qpos_idx] = q0
        self.data.ctrl[self._act_idx] = 0.0
        self._task_reset()
        mujoco.mj_forward(self.model, self.data)
        self._ee_rot0 = self.data.site_xmat[self._ee_site].reshape(3, 3).copy()
        self._qd_cmd = np.zeros(N_ARM)
        self._human_frame_index = -1
        self._body_frame = -1
        self._body_clock_ok = True
        self._body_held = False
        self._contacts: list[tuple[str, str, float]] = []
        self._update_human(0.0)
        mujoco.mj_forward(self.model, self.data)
        self._refresh_observed_human()
        self.metrics.reset()
        _, _, task_info = self._task_update()
        info = self._info(task_info, collision=False)
        return self._observation(), info

    def step(self, action: npt.ArrayLike) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        act = self._bounded_action(action)
        self._ensure_bound()
        self._apply_gripper(act)
        motion = act[: act.shape[0] - self.n_extra_actions]
        collision, contacts = self._step_ticks(motion)
        self._contacts = contacts
        self._refresh_observed_human()
        reward, terminated, task_info = self._task_update()
        info = self._info(task_info, collision=collision)
        return self._observation(), reward, terminated, False, info

    def _bounded_action(self, action: npt.ArrayLike) -> np.ndarray:
        """``action`` as a new float64 array within the action space's bounds, or ValueError
        naming what is wrong (the robot not moved). The bounds are read once per action space
        object: assign a new ``action_space`` to change them, not its arrays in place."""
        if np.iscomplexobj(action):  # float() would silently drop the imaginary part
            raise ValueError(
                f"action must be real numbers; got the complex {np.asarray(action)!r}; the robot "
                "was not moved (check the policy's output)"
            )
        act = np.asarray(action, dtype=float)
        space = self.action_space
        if act.shape != space.shape:
            raise ValueError(f"action must have shape {space.shape}; got {act.shape}")
        if not all_finite(act):
            raise ValueError(
                f"action contains NaN or infinite values: {act!r}; the robot was not moved "
                "(check the policy's output)"
            )
        if space is not self._clipped_space:  # its bounds in float64, once: a float32 clip costs 2x
            assert isinstance(space, gym.spaces.Box)
            self._clipped_space, self._action_low, self._action_high = space, space.low.astype(float), space.high.astype(float)
        return np.minimum(np.maximum(act, self._action_low), self._action_high)  # np.clip, without its overhead

    # -- the control loop -----------------------------------------------------------------------

    def _step_ticks(self, motion: np.ndarray) -> tuple[bool, list[tuple[str, str, float]]]:
        """The step's control ticks, fused where they can be, else plain, then the kinematics
        brought up to date (``mj_step`` leaves them one integration behind): whether the robot
        touched the person, and the contacts of the last tick that did."""
        collision = False
        contacts: list[tuple[str, str, float]] = []
        compiled = self.compiled_tick if self.tick_controller is not None else None
        # The compiled controller's hand-over (an object without one has nothing to hand over).
        finish = getattr(compiled, "finish", None) if compiled is not None else None
        fused = self.fused_ticks and self._fused_args is not None and (self.tick_controller is None or compiled)
        if fused and self.action_mode == "ee_velocity" and not self.attitude_goal_per_step:
            fused = False
        done, prepared, settled = 0, False, False
        try:
            while done < self.n_substeps:
                if fused:
                    self._settled = False  # _run_ticks sets it where its kernel settled the kinematics
                    ticks, why = self._run_ticks(motion, self.n_substeps - done)
                    done += ticks
                    settled = self._settled
                    if why == kernels.TICKS_CONTACT:
                        collision = True
                        contacts = self._human_contacts()
                        continue
                    if done == self.n_substeps:
                        break
                    # The person's new frame set up, the kernel runs the tick; where it returns
                    # again at once (a compiled controller that cannot decide), the plain tick.
                    if (ticks or not prepared) and self._prepare_fused_tick(self.data.time):
                        prepared = True
                        continue
                prepared = False
                # The plain tick: with a tick controller (it is Python), where the fused one is
                # off, or where the person's frames do not follow the clock; it reads the
                # controller's report and clock as the compiled ticks before it left them.
                if finish is not None:
                    finish()
                if self._control_tick(motion):
                    collision = True
                    contacts = self._human_contacts()
                done += 1
        finally:  # the compiled ticks' report and counts handed over, whatever happened
            if finish is not None:
                finish()
        if not settled:
            mujoco.mj_kinematics(self.model, self.data)
        return collision, contacts

    def _control_tick(self, motion: np.ndarray) -> bool:
        """One control period: command, limits, physics. Returns True on robot-human contact."""
        m, d = self.model, self.data
        t = d.time
        self._update_human(t)
        if int(t * self.human.rate_hz + 1e-9) != self._human_frame_index:
            self._refresh_observed_human()
        if self.action_mode == "ee_velocity":
            qd_nom = self._resolve_cartesian(motion)
            v_nom: np.ndarray | None = motion
        else:
            qd_nom = motion
            v_nom = None
        if self.tick_controller is not None:
            qd_nom = self._controlled(t, qd_nom, v_nom)
        # The robot's own interface: velocity and acceleration limits on the command, written
        # to the actuators (kernels.limit_command_reference is the plain version).
        qd_cmd = np.empty(N_ARM)
        kernels.limit_command(qd_nom, self._qd_cmd, self._qd_max, self._dqd_max, qd_cmd, self._ctrl_view)
        self._qd_cmd = qd_cmd
        mujoco.mj_step(m, d)
        if d.ncon:
            geoms = d.contact.geom[: d.ncon]
            robot = self._robot_geoms[geoms]
            human = self._human_geoms[geoms]
            return bool(((robot[:, 0] & human[:, 1]) | (robot[:, 1] & human[:, 0])).any())
        return False

    def _controlled(self, t: float, qd_nom: np.ndarray, v_nom: np.ndarray | None) -> np.ndarray:
        """The tick controller's command for this tick (rad/s, ``(7,)``), checked."""
        assert self.tick_controller is not None
        tick = self._tick
        tick.time = t
        tick.q = self._q_arm  # live views of the state, as d.qpos[:7] is
        tick.qd = self._qd_arm
        tick.qd_nominal = qd_nom
        tick.v_nominal = v_nom
        tick.qd_previous = self._qd_cmd
        qd = np.asarray(self.tick_controller(tick), dtype=float)
        if qd.shape != (N_ARM,) or not all_finite(qd):
            raise ValueError(
                f"the tick controller returned {qd!r}; it must return 7 finite joint velocities (rad/s)"
            )
        return qd

    def _resolve_cartesian(self, v: np.ndarray) -> np.ndarray:
        """The joint velocity for the end-effector velocity ``v`` (:class:`CartesianResolver`;
        compiled where MuJoCo's library is visible to compiled code: the same calls in the
        same order, which the fused-tick tests hold to the bit)."""
        if self._fused_args is None:
            return self._cartesian.resolve(
                self.model, self.data, self._ee_site, self._ee_xmat, v, self._attitude_goal(), self.orientation_gain
            )
        mj, _, scratch = self._fused_args
        qd = np.empty(N_ARM)
        kernels._resolve(  # type: ignore[call-arg]  # numba dispatcher
            mj[0], mj[1], np.asarray(v, dtype=float), self._ee_site, self._ee_xmat, self._attitude_goal(),
            self.orientation_gain, *scratch, qd,
        )
        return qd

    def _update_human(self, t: float) -> None:
        """Pose the person's body for time ``t`` (every control tick)."""
        w = self._set_body_keys(t)
        if w is None:
            self.body.update(self.model, self.data, self.human.positions_at(t))
        else:
            self.body.blend(self.data, w)

    def _refresh_observed_human(self) -> None:
        t = self.data.time
        self._human_frame_index = int(t * self.human.rate_hz + 1e-9)
        self._observed = self.human.observe(t)
        self._tick.human = self._observed

    def _human_contacts(self) -> list[tuple[str, str, float]]:
        d = self.data
        out = []
        for i in range(d.ncon):
            g1, g2 = int(d.contact.geom1[i]), int(d.contact.geom2[i])
            if self._robot_geoms[g1] and self._human_geoms[g2]:
                out.append((self.model.geom(g1).name, self.model.geom(g2).name, float(d.contact.dist[i])))
            elif self._robot_geoms[g2] and self._human_geoms[g1]:
                out.append((self.model.geom(g2).name, self.model.geom(g1).name, float(d.contact.dist[i])))
        return out

    # -- observation and info -------------------------------------------------------------------

    def _observation(self) -> np.ndarray:
        """The observation in one compiled call (:meth:`_observation_reference` is the plain version)."""
        seen = self._observed
        # The new array made here, not in the compiled call (numba's boxing of an array it
        # made costs a Python call to numba's unpickler, each time).
        obs = np.empty(self._observation_size)
        task = np.asarray(self._task_observation(), dtype=float)
        target = np.asarray(self.current_target(), dtype=float)
        if not kernels.observation(
            self._qpos, self._qpos_idx, self._qvel, self._qvel_idx, self._ee_xpos, target, task, seen.positions,
            seen.valid, self.data.time - seen.time, obs,
        ):
            raise RuntimeError(
                f"the task's observation terms have shape {task.shape} (_task_observation_size() says "
                f"{self._task_observation_size()}) and its target {target.shape} (3 expected): make them agree"
            )
        return obs

    def _observation_reference(self) -> np.ndarray:
        """:meth:`_observation` in numpy."""
        d = self.data
        ee = d.site_xpos[self._ee_site]
        seen = self._observed
        return np.concatenate(
            (
                d.qpos[self._qpos_idx],
                d.qvel[self._qvel_idx],
                ee,
                self.current_target() - ee,
                self._task_observation(),
                np.where(seen.valid[:, None], seen.positions, 0.0).ravel(),
                seen.valid.astype(float),
                (d.time - seen.time,),
            )
        )

    def _info(self, task_info: dict[str, Any], collision: bool) -> dict[str, Any]:
        t = self.data.time
        # take(), not a fancy index: one on MjData's arrays costs ~2 us, take() ~0.4. Either
        # way a new (E, 3) array, which the metrics keep as the next step's previous points.
        if self._entity_bodies.size:
            points = np.concatenate(
                (self._site_xpos.take(self._entity_sites, axis=0), self._xpos.take(self._entity_bodies, axis=0))
            ).take(self._entity_order, axis=0)
        else:  # sites only, in the entities' order
            points = self._site_xpos.take(self._entity_sites, axis=0)
        seen = self._observed
        return {
            "time": t,
            **self.metrics.update_owned(points, self.human.positions_at(t), collision=collision, time=t),
            "contacts": list(self._contacts),
            "ee_position": self._ee_xpos.copy(),
            "target": self.current_target().copy(),
            "human_observed_time": seen.time,
            "camera_covered": seen.camera_covered,
            **task_info,
        }

    # -- user hooks -----------------------------------------------------------------------------

    def set_tick_controller(self, controller: TickController | None, compiled: Any = None) -> None:
        """Install ``controller`` to run at every control tick (None removes it).

        The env only calls it (``controller(tick)`` -> 7 joint velocities, rad/s), so any
        callable on a :class:`~hri_gym.safety.ControlTick` will do. ``compiled``: the same
        controller for the fused loop, e.g. :class:`~hri_gym.safety.compiled.CompiledTick`:
        an object with ``run(n, data, frame, args) -> (ticks, why)``, which runs up to ``n``
        ticks of :func:`kernels.run_ticks` with ``args``, the person's camera frame ``frame``,
        and leaves the ticks it cannot decide to ``controller``; and, where it has one,
        ``finish()``, which the env calls before a tick of ``controller`` and at the end of each
        step (where the compiled ticks hand over what ``controller`` would have recorded).
        """
        self.tick_controller = controller
        self.compiled_tick = compiled if controller is not None else None

    #: The hook's name before issue 17.
    set_action_filter = set_tick_controller

    @property
    def action_filter(self) -> TickController | None:
        """The installed tick controller (its name before issue 17)."""
        return self.tick_controller

    @action_filter.setter
    def action_filter(self, controller: TickController | None) -> None:
        self.tick_controller = controller

    def ik(
        self,
        target: npt.ArrayLike,
        rotation: npt.ArrayLike | None = None,
        q_start: npt.ArrayLike | None = None,
        iters: int = 3000,
    ) -> np.ndarray:
        """Joint positions placing the end-effector at ``target`` (m) with attitude ``rotation``
        (``(3, 3)`` world-frame matrix of the ee_site; default: the start pose's attitude).

        Raises:
            ValueError: if the pose is out of reach (residual above 1 mm).
        """
        goal = finite_vector(target, (3,), "target")
        rot_goal = None if rotation is None else finite_vector(rotation, (3, 3), "rotation")
        q0 = self.robot.q_home if q_start is None else np.asarray(q_start)
        return solve_ik(
            self.model, self._scratch, self._ee_site, self._qpos_idx, self._qvel_idx, self.limits, q0, goal,
            rot_goal, iters,
        )

    # -- rendering ------------------------------------------------------------------------------

    def render(self) -> np.ndarray | None:
        if self.render_mode != "rgb_array":
            return None
        if self._renderer is None:
            self._renderer = mujoco.Renderer(self.model, self.height, self.width)
        self._renderer.update_scene(self.data, camera=self.camera)
        return self._renderer.render()

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        self.human.close()

