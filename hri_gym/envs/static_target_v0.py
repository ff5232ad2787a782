"""`hri_gym/StaticTarget-v0`: the end-effector holds a target while a person moves beside it."""

from __future__ import annotations

import math
from typing import Any

import mujoco
import numpy as np
import numpy.typing as npt

from hri_gym.envs.base import HRIEnv
from hri_gym.envs.scene import build_scene
from hri_gym.validation import finite_vector

#: The task's (empty) observation terms: one read-only array, not a new one each step.
_NO_TERMS = np.zeros(0)
_NO_TERMS.setflags(write=False)


class StaticTargetEnv(HRIEnv):
    """Hold the end-effector at a fixed target (thesis experiments 1-3, sections 6.3.1-6.3.3).

    The robot starts at rest with its end-effector on the target; a person (scripted scenario,
    recorded clip or any :class:`~hri_gym.humans.HumanSource`) comes close. Without a safety
    filter nothing keeps the robot away: ``info["cost"]`` shows when the person is inside a
    safe distance. Wrap the env with a safety filter to make the robot give way.

    **Action** (``action_mode="ee_velocity"``, default): ``Box(-max_ee_speed, max_ee_speed, (3,))``

    ===== ============================================ ======
    Index Meaning                                      Unit
    ===== ============================================ ======
    0-2   end-effector linear velocity (x, y, z), world m/s
    ===== ============================================ ======

    The gripper's attitude is held by the controller; with ``action_mode="joint_velocity"``
    the action is the 7 joint velocities (rad/s), bounded by the Panda's velocity limits.
    Each action is held for ``dt = 1 / policy_hz`` seconds while the controller runs at
    ``control_hz``; the command always respects the joint velocity and acceleration limits.

    **Observation**: ``Box(-inf, inf, (57,), float64)``

    ====== ============================================================ ======
    Index  Meaning                                                      Unit
    ====== ============================================================ ======
    0-6    joint positions q1..q7                                       rad
    7-13   joint velocities                                             rad/s
    14-16  end-effector position (world)                                m
    17-19  target - end-effector                                        m
    20-46  latest camera frame of the 9 joints, x y z each (0 if lost)  m
    47-55  joint valid mask of that frame (1 valid, 0 lost)             --
    56     age of that frame                                            s
    ====== ============================================================ ======

    **Reward**: ``-||target - end-effector||`` (m). Safety is not in the reward: it is the cost
    ``info["cost"]`` (1 when any region is inside its safe distance or on contact), with
    ``cost_arms``, ``cost_torso``, ``cost_head`` terms.

    **Info** (reset and step): ``distance`` and ``d_safe`` (region -> m), ``distance_per_entity``,
    ``cost`` and ``cost_<region>``, ``collision`` and ``contacts`` (robot geom, human part,
    penetration m), ``ee_position``, ``target``, ``target_error`` (m), ``time`` (s),
    ``human_observed_time``, ``camera_covered``.

    **Episode**: never terminates; truncated by the time limit set at registration
    (1250 steps, 25 s at the default 50 Hz).

    Args:
        target: ``(x, y, z)`` in metres, world frame (default ``(0.5, 0.0, 0.5)``).
        **kwargs: see :class:`~hri_gym.envs.base.HRIEnv`.
    """

    default_target = (0.5, 0.0, 0.5)

    def __init__(self, target: npt.ArrayLike | None = None, **kwargs: Any) -> None:
        self.target = finite_vector(self.default_target if target is None else target, (3,), "target")
        self._q_start: np.ndarray | None = None
        super().__init__(**kwargs)
        self._q_start = self.ik(self.target)

    def _build_model(self) -> mujoco.MjModel:
        return build_scene(target=self.target, table_height=self.table_height).compile()

    def _initial_configuration(self) -> np.ndarray:
        assert self._q_start is not None
        return self._q_start

    def current_target(self) -> np.ndarray:
        return self.target

    def _task_observation_size(self) -> int:
        return 0

    def _task_observation(self) -> np.ndarray:
        return _NO_TERMS

    def _task_reset(self) -> None:
        pass

    def _task_update(self) -> tuple[float, bool, dict[str, Any]]:
        e = self.target - self._ee_xpos
        error = math.sqrt(e.dot(e))  # np.linalg.norm's own arithmetic, without its overhead
        return -error, False, {"target_error": error}
