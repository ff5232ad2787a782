"""Human skeletons: types and regions, sources (array, recorded, scripted), perception effects."""

from hri_gym.humans.datasets import (
    DataDownloadError,
    Recording,
    UnknownClipError,
    data_root,
    download,
    list_clips,
    load_clip,
)
from hri_gym.humans.perception import PerceivedHuman, PerceptionModel
from hri_gym.humans.procedural import BodyShape
from hri_gym.humans.recorded import RecordedHuman
from hri_gym.humans.registry import make_human
from hri_gym.humans.scripted import SCENARIOS, ScriptedHuman, list_scenarios
from hri_gym.humans.skeleton import JOINT_NAMES, REGIONS, HumanPose
from hri_gym.humans.source import ArrayHuman, HumanSource

__all__ = [
    "JOINT_NAMES",
    "REGIONS",
    "SCENARIOS",
    "ArrayHuman",
    "BodyShape",
    "DataDownloadError",
    "HumanPose",
    "HumanSource",
    "PerceivedHuman",
    "PerceptionModel",
    "RecordedHuman",
    "Recording",
    "ScriptedHuman",
    "UnknownClipError",
    "data_root",
    "download",
    "list_clips",
    "list_scenarios",
    "load_clip",
    "make_human",
]
