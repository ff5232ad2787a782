"""Recorded human-motion data sets (Bütepage depth-sensor skeletons, Thumm Vicon trackers): finding,
loading, resampling to 30 Hz and downloading them.

- :mod:`.recording`: the :class:`Recording` type and resampling;
- :mod:`.buetepage`, :mod:`.vicon`: the two parsers;
- :mod:`.catalogue`: the data root, clip names, :func:`list_clips` and :func:`load_clip`;
- :mod:`.download`: fetching the originals into the user cache.
"""

from __future__ import annotations

from hri_gym.humans.datasets.buetepage import (
    load_buetepage as load_buetepage,
)
from hri_gym.humans.datasets.catalogue import ENV_VAR as ENV_VAR
from hri_gym.humans.datasets.catalogue import UnknownClipError as UnknownClipError
from hri_gym.humans.datasets.catalogue import data_root as data_root
from hri_gym.humans.datasets.catalogue import default_cache_dir as default_cache_dir
from hri_gym.humans.datasets.catalogue import list_clips as list_clips
from hri_gym.humans.datasets.catalogue import load_clip as load_clip
from hri_gym.humans.datasets.download import GITHUB_API as GITHUB_API
from hri_gym.humans.datasets.download import GITHUB_RAW as GITHUB_RAW
from hri_gym.humans.datasets.download import DataDownloadError as DataDownloadError
from hri_gym.humans.datasets.download import ProgressCallback as ProgressCallback
from hri_gym.humans.datasets.download import download as download
from hri_gym.humans.datasets.recording import DATASET_FOLDERS as DATASET_FOLDERS
from hri_gym.humans.datasets.recording import DATASETS as DATASETS
from hri_gym.humans.datasets.recording import DEFAULT_RATE_HZ as DEFAULT_RATE_HZ
from hri_gym.humans.datasets.recording import Recording as Recording
from hri_gym.humans.datasets.vicon import (
    load_vicon as load_vicon,
)

__all__ = [
    "DATASETS",
    "DATASET_FOLDERS",
    "DataDownloadError",
    "Recording",
    "UnknownClipError",
    "data_root",
    "default_cache_dir",
    "download",
    "list_clips",
    "load_buetepage",
    "load_clip",
    "load_vicon",
]

