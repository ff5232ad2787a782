"""Speed and separation monitoring (ISO/TS 15066): slow down, then stop, as the person nears."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hri_gym.geometry import CriticalPoints
from hri_gym.robot.model import RobotModel
from hri_gym.safety.constraints import JointBounds
from hri_gym.safety.reasons import PROTECTIVE_STOP
from hri_gym.validation import positive

from .reactive import ReactiveController, ReactiveWrapper


@dataclass(frozen=True)
class SeparationConfig:
    """The protective separation distance of ISO/TS 15066 (5.5.4), with the regions' safe
    distances as the intrusion term ``C``:

    ``S_p(v_r) = v_h (T_r + T_s) + v_r T_r + B_s + Z``, ``T_s = v_r / a``, ``B_s = v_r^2 / (2 a)``

    (human approach during reaction and stopping, robot travel during reaction, robot braking
    distance, position uncertainty). The separation is ``s = min(distance_r - d_safe_r)`` over
    the watched robot points and active regions. Each tick the robot's fastest watched point
    is slowed (the whole joint velocity scaled, so the path is kept) to the largest ``v_r``
    with ``S_p(v_r) <= s``; when ``s <= S_p(0)`` it makes a protective stop and stays stopped
    until ``s > S_p(0) + resume_margin``.

    Attributes:
        human_speed: ``v_h`` (m/s): 1.6 m/s, the walking speed ISO 13855 assumes.
        reaction_time: ``T_r`` (s): camera frame, pose estimation and the controller's latency.
        deceleration: ``a`` (m/s^2): braking deceleration of the robot's points. The simulated
            Panda, braking each joint at its acceleration limit from 0.5 m/s near the
            static target, stops within 0.012-0.071 m (1.76-10.2 m/s^2 equivalent, slowest
            along +x): 1.5 m/s^2 is on the safe side of that.
        uncertainty: ``Z = Z_d + Z_r`` (m): the camera's and the robot's position uncertainty.
        resume_margin: hysteresis before resuming (m).
    """

    human_speed: float = 1.6
    reaction_time: float = 0.1
    deceleration: float = 1.5
    uncertainty: float = 0.05
    resume_margin: float = 0.05

    def __post_init__(self) -> None:
        for name in ("human_speed", "reaction_time", "uncertainty", "resume_margin"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"SeparationConfig.{name} must be finite and >= 0; got {value!r}")
        positive(self.deceleration, "SeparationConfig.deceleration", "m/s^2")

    def protective_distance(self, robot_speed: float) -> float:
        """``S_p`` (m) beyond the safe distance for a robot moving at ``robot_speed`` (m/s)."""
        v, a = robot_speed, self.deceleration
        return (
            self.human_speed * (self.reaction_time + v / a)
            + v * self.reaction_time
            + v * v / (2.0 * a)
            + self.uncertainty
        )

    def allowed_speed(self, separation: float) -> float:
        """The largest robot speed (m/s) with ``S_p(v) <= separation`` (0 when none)."""
        a = self.deceleration
        qa = 1.0 / (2.0 * a)
        qb = self.human_speed / a + self.reaction_time
        qc = self.human_speed * self.reaction_time + self.uncertainty - separation
        if qc >= 0.0:
            return 0.0
        return (-qb + math.sqrt(qb * qb - 4.0 * qa * qc)) / (2.0 * qa)


class SeparationMonitoringController(ReactiveController):
    """Per-tick speed and separation monitor (see :class:`SeparationConfig`)."""

    def __init__(
        self, robot: RobotModel, d_safe: dict[str, float], entities: tuple[str, ...] = ("ee",),
        dt: float = 0.001, config: SeparationConfig | None = None,
    ) -> None:
        self.config = config or SeparationConfig()
        super().__init__(robot, d_safe, entities, dt)

    def reset(self) -> None:
        super().reset()
        self.holding = False
        self.speed_scale = 1.0

    def command(
        self, time: float, q: np.ndarray, nominal: np.ndarray, critical: CriticalPoints,
        bounds: JointBounds,
    ) -> np.ndarray:
        cfg = self.config
        separation = float(np.min(critical.margin[:, self.active]))
        stop_at = cfg.protective_distance(0.0)
        if self.holding and separation > stop_at + cfg.resume_margin:
            self.holding = False
        elif not self.holding and separation <= stop_at:
            self.holding = True
        if self.holding:
            self.speed_scale = 0.0
            return self.stop(bounds, f"{PROTECTIVE_STOP}: separation {separation:.3f} m")
        speed = max(float(np.linalg.norm(j @ nominal)) for j in self.entity_jacobians)
        allowed = cfg.allowed_speed(separation)
        self.speed_scale = 1.0 if speed <= allowed else allowed / speed
        return self.speed_scale * nominal


class SpeedSeparationMonitoring(ReactiveWrapper):
    """Wraps an hri-gym env with a speed and separation monitor that runs every control tick
    (same interface and ``info["safety_filter"]`` as :class:`~hri_gym.safety.SafetyFilter`;
    its protective stops are reported as stops with reason ``"protective_stop"``).

    Args:
        env: the environment.
        d_safe: safe distance per region (m), the intrusion term ``C``; default the env's own.
        entities: robot points watched (default the end-effector).
        **options: fields of :class:`SeparationConfig`.
    """

    controller_class = SeparationMonitoringController
    config_class = SeparationConfig


#: The old name of :class:`SeparationMonitoringController`.
SeparationMonitor = SeparationMonitoringController
