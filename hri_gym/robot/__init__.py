"""The Franka Panda: its MJCF (``PANDA_XML``), limits and kinematics (``RobotModel``), and the
simulated arm's inverse kinematics and Cartesian resolution (:mod:`hri_gym.robot.control`)."""

from hri_gym.robot.model import PANDA_XML, RobotLimits, RobotModel

__all__ = ["PANDA_XML", "RobotLimits", "RobotModel"]
