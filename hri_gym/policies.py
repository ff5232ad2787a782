"""Scripted nominal policies: the thesis's go-to-target law and a pick-and-place sequencer."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from hri_gym.envs.pick_place_v0 import approach_direction


class GoToTarget:
    """Cartesian go-to-target law of the thesis, ``v = -eta (x - x_d)``, clipped to a speed.

    Works on ``info["ee_position"]`` and ``info["target"]`` of either environment (in
    ``ee_velocity`` mode); in pick-and-place it leaves the gripper as it is.

    Args:
        eta: gain in 1/s.
        max_speed: speed bound in m/s.
    """

    def __init__(self, eta: float = 2.0, max_speed: float = 0.5) -> None:
        self.eta = float(eta)
        self.max_speed = float(max_speed)

    def velocity(self, ee: np.ndarray, target: np.ndarray) -> np.ndarray:
        v = -self.eta * (np.asarray(ee) - np.asarray(target))
        speed = float(np.linalg.norm(v))
        if speed > self.max_speed:
            v *= self.max_speed / speed
        return v

    def reset(self) -> None:
        pass

    def __call__(self, obs: np.ndarray, info: Mapping[str, Any]) -> np.ndarray:
        return self.velocity(info["ee_position"], info["target"])


class PickPlaceSequencer:
    """Scripted pick-and-place for ``PickPlace-v0`` (``ee_velocity`` mode).

    Phases: to a point ``clearance`` before the cube along the gripper's approach direction
    (see :func:`hri_gym.envs.pick_place_v0.approach_direction`), in onto the cube, close until
    held, lift, before the destination, in, open until released, back out; then again for the
    swapped points.
    """

    def __init__(self, clearance: float = 0.08, tolerance: float = 0.006, max_speed: float = 0.4) -> None:
        self.clearance = clearance
        self.tolerance = tolerance
        self.law = GoToTarget(eta=3.0, max_speed=max_speed)
        self.reset()

    def reset(self) -> None:
        self.phase = "above"
        self._wait = 0

    def __call__(self, obs: np.ndarray, info: Mapping[str, Any]) -> np.ndarray:
        ee = np.asarray(info["ee_position"])
        target = np.asarray(info["target"])
        approach = approach_direction(target)
        above = target - self.clearance * approach
        holding = bool(info["holding"])
        carrying = bool(info["carrying"])
        grip = 1.0 if carrying or self.phase in ("grasp", "lift") else -1.0
        goal = above
        if self.phase == "above":
            if np.linalg.norm(ee - above) < 2 * self.tolerance:
                self.phase = "down"
        elif self.phase == "down":
            goal = target
            if np.linalg.norm(ee - target) < self.tolerance:
                self.phase = "grasp" if not carrying else "release"
                self._wait = 0
        elif self.phase == "grasp":
            goal, grip = target, 1.0
            self._wait += 1
            if holding and self._wait > 10:
                self.phase = "lift"
            elif self._wait > 100:  # missed: open and try again from above
                self.phase = "above"
        elif self.phase == "lift":
            goal, grip = target + np.array((0.0, 0.0, 0.03)), 1.0
            if carrying:
                self.phase = "above"
        elif self.phase == "release":
            goal, grip = target, -1.0
            self._wait += 1
            if not carrying and self._wait > 10:
                self.phase = "retreat"
        elif self.phase == "retreat":
            goal, grip = target - self.clearance * approach, -1.0
            self._wait += 1
            if self._wait > 30:
                self.phase = "above"
        v = self.law.velocity(ee, goal)
        return np.concatenate((v, (grip,)))
