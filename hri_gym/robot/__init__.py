"""The Franka Panda: its MJCF (``PANDA_XML``), limits and kinematics (``RobotModel``)."""

from hri_gym.robot.model import PANDA_XML, RobotLimits, RobotModel

__all__ = ["PANDA_XML", "RobotLimits", "RobotModel"]
