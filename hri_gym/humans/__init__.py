"""Human skeletons: types and regions, sources (array, recorded, scripted), perception effects."""

from hri_gym.humans.skeleton import JOINT_NAMES, REGIONS, HumanPose
from hri_gym.humans.source import ArrayHuman, HumanSource

__all__ = ["JOINT_NAMES", "REGIONS", "ArrayHuman", "HumanPose", "HumanSource"]
