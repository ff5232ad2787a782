"""Finding the data root, listing and loading clips by name."""

from __future__ import annotations

import os
import re
from pathlib import Path

from hri_gym.humans.datasets.buetepage import load_buetepage
from hri_gym.humans.datasets.recording import (
    DATASET_FOLDERS,
    DATASETS,
    DEFAULT_RATE_HZ,
    Recording,
    _clip_name,
)
from hri_gym.humans.datasets.vicon import load_vicon
from hri_gym.validation import did_you_mean, natural_key

ENV_VAR = "HRI_GYM_DATA"
_HOW_TO = (
    f"set the environment variable {ENV_VAR} to a folder that holds buetepage_data4/ and/or "
    "thumm_vicon/, pass the folder as an argument, or run `hri-gym data download` to fetch the "
    "originals into the user cache"
)

# --------------------------------------------------------------------------------------------
# Finding clips
# --------------------------------------------------------------------------------------------


class UnknownClipError(KeyError, ValueError):
    """No clip of that name under the data root (both a ``KeyError`` and a ``ValueError``)."""

    def __str__(self) -> str:
        return str(self.args[0]) if self.args else ""


def default_cache_dir() -> Path:
    """The user cache for downloads: ``$XDG_CACHE_HOME/hri_gym/human_motion`` (default ``~/.cache``)."""
    base = os.environ.get("XDG_CACHE_HOME") or ""
    root = Path(base).expanduser() if base else Path.home() / ".cache"
    return root / "hri_gym" / "human_motion"


def data_root(path: str | os.PathLike[str] | None = None) -> Path:
    """The folder holding the human-motion data sets (``buetepage_data4/``, ``thumm_vicon/``).

    The first of: ``path``; the environment variable ``HRI_GYM_DATA``; the user cache
    :func:`default_cache_dir` (where ``hri-gym data download`` puts the originals).

    Raises:
        FileNotFoundError: when that folder does not exist, or holds neither data set folder.
    """
    if path is not None:
        root, origin = Path(path).expanduser(), "the path argument"
    elif os.environ.get(ENV_VAR):
        root, origin = Path(os.environ[ENV_VAR]).expanduser(), f"${ENV_VAR}"
    else:
        root, origin = default_cache_dir(), "the default user cache"
    if not root.is_dir():
        raise FileNotFoundError(
            f"human-motion data folder {root} (from {origin}) does not exist; {_HOW_TO}"
        )
    if not any((root / folder).is_dir() for folder in DATASET_FOLDERS.values()):
        hint = ""
        if root.name in DATASET_FOLDERS.values():
            hint = f" (it looks like a data set folder itself: point at its parent {root.parent})"
        raise FileNotFoundError(
            f"human-motion data folder {root} (from {origin}) holds none of "
            f"{', '.join(f + '/' for f in DATASET_FOLDERS.values())}{hint}; {_HOW_TO}"
        )
    return root


_BUETEPAGE_FILE = re.compile(r"pair_\d+_rec_\d+_user_\d+\.txt")


def _clip_files(root: Path, dataset: str) -> dict[str, Path]:
    folder = root / DATASET_FOLDERS[dataset]
    if not folder.is_dir():
        return {}
    if dataset == "buetepage":
        files = [f for f in folder.glob("*/*.txt") if _BUETEPAGE_FILE.fullmatch(f.name)]
    else:
        files = [f for f in folder.glob("*/*") if f.suffix.lower() == ".csv" and f.is_file()]
    return {_clip_name(dataset, f): f for f in files}


def _check_dataset(dataset: str | None) -> tuple[str, ...]:
    if dataset is None:
        return DATASETS
    key = dataset.strip().lower()
    for name, folder in DATASET_FOLDERS.items():
        if key in (name, folder):
            return (name,)
    raise ValueError(f"unknown data set {dataset!r}; choose one of {', '.join(DATASETS)}")


def list_clips(root: str | os.PathLike[str] | None = None, dataset: str | None = None) -> list[str]:
    """Names of the clips found under the data root, naturally sorted.

    Args:
        root: the data root (see :func:`data_root` for the default).
        dataset: ``"buetepage"`` or ``"thumm"``; None lists both.

    Raises:
        FileNotFoundError: when the root is missing, or no clip file is found in it.
        ValueError: on an unknown data set.
    """
    base = data_root(root)
    wanted = _check_dataset(dataset)
    clips: dict[str, Path] = {}
    for ds in wanted:
        clips.update(_clip_files(base, ds))
    if not clips:
        folders = ", ".join(str(base / DATASET_FOLDERS[ds]) for ds in wanted)
        raise FileNotFoundError(
            f"no recognisable clip files in {folders} (Bütepage: <action>/pair_<P>_rec_<R>_user_<U>.txt "
            f"in buetepage_data4/, Vicon: <Task>/<n>.csv in thumm_vicon/); {_HOW_TO}"
        )
    return sorted(clips, key=natural_key)


def load_clip(
    name: str, root: str | os.PathLike[str] | None = None, rate_hz: float = DEFAULT_RATE_HZ
) -> Recording:
    """Load a clip by name (``"buetepage/waving/pair_1_rec_0_user_1"``, ``"thumm/ObjectInspection/3"``).

    Raises:
        UnknownClipError: (a ``KeyError`` and ``ValueError``) for an unknown clip name; the
            message suggests close matches.
        FileNotFoundError: when the data root is missing.
    """
    base = data_root(root)
    dataset = name.split("/", 1)[0].lower()
    if dataset in DATASET_FOLDERS:
        path = _clip_files(base, dataset).get(name)
        if path is not None:
            loader = load_buetepage if dataset == "buetepage" else load_vicon
            return loader(path, rate_hz=rate_hz)
    known: dict[str, Path] = {}
    for ds in DATASETS:
        known.update(_clip_files(base, ds))
    hint = did_you_mean(name, known, n=3, parens=False)
    raise UnknownClipError(
        f"unknown clip {name!r} under {base} (names look like "
        f"'buetepage/<action>/pair_<P>_rec_<R>_user_<U>' or 'thumm/<Task>/<n>'; "
        f"{len(known)} clips found, list them with list_clips()){hint}"
    )


