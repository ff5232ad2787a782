"""`hri_gym/PickPlace-v0`: the end-effector shuttles a cube between two points past a person."""

from __future__ import annotations

import math
from typing import Any

import mujoco
import numpy as np
import numpy.typing as npt

from hri_gym.envs.base import HRIEnv
from hri_gym.envs.scene import PickPlaceProps, build_scene

#: Gripper opening (m per finger) at action -1 (open) ; +1 closes completely.
FINGER_OPEN = 0.04
#: The gripper points away from the base and this far below horizontal (rad).
GRIPPER_TILT = math.radians(45.0)


def gripper_rotation(point: npt.ArrayLike, tilt: float = GRIPPER_TILT, out: np.ndarray | None = None) -> np.ndarray:
    """Gripper attitude ``(3, 3)`` for a grasp at ``point``: its approach axis (z) points away
    from the robot base's vertical axis and ``tilt`` below horizontal, its fingers close
    horizontally (y).

    The thesis's pick point, 0.78 m out at 0.4 m height, is out of the Panda's reach with a
    gripper pointing down, and a fixed horizontal attitude drives the wrist into its limits on
    the way to the place point; a radial, tilted grasp reaches the whole path.
    """
    x, y = np.asarray(point, dtype=float)[:2].tolist()
    r = math.hypot(x, y)
    c, s = (x / r, y / r) if r > 1e-9 else (1.0, 0.0)
    ct, st = math.cos(tilt), math.sin(tilt)
    rot = np.empty((3, 3)) if out is None else out
    # Columns: x = y_axis cross z_axis, y = (s, -c, 0), z = (ct c, ct s, -st).
    rot[:] = ((st * c, s, ct * c), (st * s, -c, ct * s), (ct, 0.0, -st))
    return rot


def approach_direction(point: npt.ArrayLike, tilt: float = GRIPPER_TILT) -> np.ndarray:
    """Unit ``(3,)`` direction the gripper moves along to grasp at ``point``."""
    return gripper_rotation(point, tilt)[:, 2].copy()


class PickPlaceEnv(HRIEnv):
    """Carry a cube back and forth between a pick and a place point (thesis experiment 4, 6.3.4).

    The cube starts on a pedestal at ``pick``; once it has been carried to ``place`` and
    released there, the two points swap roles, so the task shuttles the cube for the whole
    episode. A person stands near the path (scenario ``beside_path`` by default). In Cartesian
    mode the controller keeps the gripper pointing away from the base, 45 degrees below
    horizontal (:func:`gripper_rotation`), the attitude from which the Panda reaches both of
    the thesis's points; :func:`approach_direction` gives the direction to grasp along.

    **Action** (``action_mode="ee_velocity"``, default): ``Box((4,))``, indices 0-2 bounded by
    ``max_ee_speed``, index 3 by 1

    ===== ========================================================= ======
    Index Meaning                                                   Unit
    ===== ========================================================= ======
    0-2   end-effector linear velocity (x, y, z), world             m/s
    3     gripper: -1 fully open (4 cm per finger) ... +1 closed    --
    ===== ========================================================= ======

    With ``action_mode="joint_velocity"`` indices 0-6 are joint velocities (rad/s) and index 7
    the gripper. Limits and rates as in :class:`StaticTargetEnv`.

    **Observation**: ``Box(-inf, inf, (65,), float64)``

    ====== ============================================================ ======
    Index  Meaning                                                      Unit
    ====== ============================================================ ======
    0-6    joint positions q1..q7                                       rad
    7-13   joint velocities                                             rad/s
    14-16  end-effector position (world)                                m
    17-19  current target - end-effector                                m
    20     finger opening (per finger)                                  m
    21-23  cube position (world)                                        m
    24     1 when the gripper holds the cube, else 0                    --
    25-27  destination point - cube                                     m
    28-54  latest camera frame of the 9 joints, x y z each (0 if lost)  m
    55-63  joint valid mask of that frame                               --
    64     age of that frame                                            s
    ====== ============================================================ ======

    The current target is the cube while it is not being carried and the destination point
    while it is.

    **Reward**: ``progress_gain`` (10 per metre) times the step's progress of the end-effector
    towards the current target (``||target - ee_before|| - ||target - ee_after||``, both to the
    target at the step's end), + 5 per pick, + 10 per place, - ``drop_penalty`` (10) when the
    cube falls. The shaping is a difference of distances, so ending an episode early (by
    dropping the cube) never pays.

    **Info**: as in :class:`StaticTargetEnv`, plus ``picks``, ``places``, ``holding``,
    ``carrying``, ``cube_position``, ``destination`` and ``cube_dropped``.

    **Episode**: terminates if the cube falls off to the floor; truncated by the time limit set
    at registration (2000 steps, 40 s at 50 Hz).

    Args:
        pick: cube centre at the pick point (m), default ``(0.6, 0.5, 0.4)`` (thesis).
        place: cube centre at the place point (m), default ``(0.4, -0.5, 0.4)`` (thesis).
        **kwargs: see :class:`~hri_gym.envs.base.HRIEnv`.
    """

    default_human = "beside_path"
    default_pick = (0.6, 0.5, 0.4)
    default_place = (0.4, -0.5, 0.4)
    #: The gripper starts this far back from the cube along its approach direction, ready to
    #: grasp (not over the middle of the path, where the scenarios put the person).
    start_back = 0.1
    #: Reward per metre of progress towards the current target.
    progress_gain = 10.0
    #: Reward lost when the cube falls (the episode ends).
    drop_penalty = 10.0
    #: Closest the pick and place points may be (m): their pedestals must not touch, and a
    #: task that does not move the cube is no task.
    min_pick_place_distance = 0.1

    def __init__(
        self, pick: npt.ArrayLike | None = None, place: npt.ArrayLike | None = None, **kwargs: Any
    ) -> None:
        self.props = PickPlaceProps(
            np.asarray(self.default_pick if pick is None else pick, dtype=float),
            np.asarray(self.default_place if place is None else place, dtype=float),
        )
        self._points = (self.props.pick, self.props.place)
        super().__init__(**kwargs)
        m = self.model
        self._gripper_act = m.actuator("act_gripper").id
        self._cube_body = m.body("cube").id
        self._cube_geom = m.geom("cube").id
        self._cube_qpos = m.jnt_qposadr[m.joint("cube_free").id]
        self._pedestals = (m.geom("pick_pedestal").id, m.geom("place_pedestal").id)
        self._floor = m.geom("floor").id
        fingers = [i for i in range(m.ngeom) if "finger" in (m.geom(i).name or "")]
        bodies = sorted({int(m.geom_bodyid[g]) for g in fingers})
        if len(bodies) != 2:
            raise RuntimeError(f"expected two finger bodies in the Panda model; found {bodies}")
        self._finger_geoms = [np.array([g for g in fingers if m.geom_bodyid[g] == b]) for b in bodies]
        self._finger_qpos = np.array(
            [m.jnt_qposadr[j] for j in range(m.njnt) if "finger" in (m.joint(j).name or "")]
        )
        start = self.props.pick - self.start_back * approach_direction(self.props.pick)
        self._q_start = self.ik(start, rotation=gripper_rotation(self.props.pick))
        self._check_place()
        self._rot_goal = np.empty((3, 3))

    def _check_place(self) -> None:
        """``place`` is checked as ``pick`` is (its approach point reachable with the gripper's
        attitude), and it is not the pick point."""
        pick, place = self.props.pick, self.props.place
        gap = float(np.linalg.norm(place - pick))
        if gap < self.min_pick_place_distance:
            raise ValueError(
                f"place {place.tolist()} is {gap:.3f} m from pick {pick.tolist()}; they must be at "
                f"least {self.min_pick_place_distance} m apart"
            )
        point = place - self.start_back * approach_direction(place)
        try:
            # 300 iterations reach 1 mm wherever the default 3000 do (they polish far below it).
            self.ik(point, rotation=gripper_rotation(place), iters=300)
        except ValueError as err:
            raise ValueError(f"place {place.tolist()}: {err}") from None

    @property
    def n_extra_actions(self) -> int:
        return 1

    def _build_model(self) -> mujoco.MjModel:
        return build_scene(target=self.props.pick, props=self.props, table_height=self.table_height).compile()

    def _initial_configuration(self) -> np.ndarray:
        return self._q_start

    #: The attitude goal follows the gripper at every tick (so Cartesian ticks run in Python).
    attitude_goal_per_step = False

    def _attitude_goal(self) -> np.ndarray:
        # The attitude follows the gripper around the base (see gripper_rotation).
        return gripper_rotation(self._ee_xpos, out=self._rot_goal)

    def _apply_gripper(self, action: np.ndarray) -> None:
        self.data.ctrl[self._gripper_act] = 0.5 * FINGER_OPEN * (1.0 - action[-1])

    # -- task state -----------------------------------------------------------------------------

    def _task_reset(self) -> None:
        self._source = 0  # index into self._points of where the cube waits
        self._carrying = False
        self.picks = 0
        self.places = 0
        self._holding = False
        self._dropped = False
        d = self.data
        d.qpos[self._cube_qpos : self._cube_qpos + 3] = self.props.pick
        d.qpos[self._cube_qpos + 3 : self._cube_qpos + 7] = (1.0, 0.0, 0.0, 0.0)
        d.qpos[self._finger_qpos] = FINGER_OPEN
        d.ctrl[self._gripper_act] = FINGER_OPEN
        mujoco.mj_kinematics(self.model, d)
        self._ee_before = d.site_xpos[self._ee_site].copy()

    def _cube_touches(self) -> tuple[set[int], np.ndarray]:
        d = self.data
        touching: set[int] = set()
        for i in range(d.ncon):
            g1, g2 = int(d.contact.geom1[i]), int(d.contact.geom2[i])
            if g1 == self._cube_geom:
                touching.add(g2)
            elif g2 == self._cube_geom:
                touching.add(g1)
        return touching, d.xpos[self._cube_body].copy()

    @property
    def destination(self) -> np.ndarray:
        return self._points[1 - self._source]

    def current_target(self) -> np.ndarray:
        if self._carrying:
            return self.destination
        return self.data.xpos[self._cube_body] if hasattr(self, "_cube_body") else self.props.pick

    def _task_update(self) -> tuple[float, bool, dict[str, Any]]:
        touching, cube = self._cube_touches()
        self._holding = all(any(int(g) in touching for g in f) for f in self._finger_geoms)
        reward = 0.0
        on_source = self._pedestals[self._source] in touching
        on_dest = self._pedestals[1 - self._source] in touching
        if not self._carrying and self._holding and not on_source:
            self._carrying = True
            self.picks += 1
            reward += 5.0
        elif self._carrying and not self._holding and on_dest:
            if np.linalg.norm((cube - self.destination)[:2]) < 0.04:
                self._carrying = False
                self._source = 1 - self._source
                self.places += 1
                reward += 10.0
        elif self._carrying and not self._holding and on_source:
            self._carrying = False  # put back where it came from
        # A Python bool: `terminated` must be one (stable-baselines3's check_env rejects numpy.bool).
        self._dropped = bool(self._floor in touching or cube[2] < 0.1)
        target = self.current_target()
        # Progress towards the current target, both distances to the same (possibly just
        # switched) target: a potential-based shaping, so a drop that ends the episode early
        # gains nothing (a per-step cost would reward ending it), and the drop itself costs.
        ee = self._ee_xpos
        before = float(np.linalg.norm(target - self._ee_before))
        reward += self.progress_gain * (before - float(np.linalg.norm(target - ee)))
        self._ee_before = ee.copy()
        if self._dropped:
            reward -= self.drop_penalty
        self.data.mocap_pos[self.model.body("target").mocapid[0]] = target
        info = {
            "picks": self.picks,
            "places": self.places,
            "holding": self._holding,
            "carrying": self._carrying,
            "cube_position": cube,
            "destination": self.destination.copy(),
            "cube_dropped": self._dropped,
            "target_error": float(np.linalg.norm(target - self._ee_xpos)),
        }
        return reward, self._dropped, info

    def _task_observation_size(self) -> int:
        return 8

    def _task_observation(self) -> np.ndarray:
        cube = self.data.xpos[self._cube_body]
        opening = float(self.data.qpos[self._finger_qpos].mean())
        return np.concatenate(((opening,), cube, (float(self._holding),), self.destination - cube))
