"""Generalisation folds: leave one Vicon task and one Bütepage pair out; time-scaled recordings.

Fold ``k`` (0-7) holds out Thumm task ``TASKS[k]`` and Bütepage pair ``PAIRS[k % 5]`` as its
test set; its validation set (early stopping, sigma calibration) is the next task and pair,
``TASKS[k + 1]`` and ``PAIRS[k + 1]``; everything else is trained on. So a fold's model has
seen neither the task nor the pair it is scored on, and the Bütepage pairs are each held out
once in folds 0-4. numpy only.
"""

from __future__ import annotations

import numpy as np

from hri_gym.humans.datasets import Recording
from hri_gym.humans.prediction import representation as rep
from hri_gym.humans.prediction.motion_data import Windows

__all__ = ["N_FOLDS", "PAIRS", "SHIP_VAL", "TASKS", "fold_groups", "group_of", "split_recordings", "time_scaled", "window_targets"]

#: The Thumm Vicon tasks (clip names ``thumm/<task>/<take>``).
TASKS: tuple[str, ...] = (
    "CollaborativeHammering", "CollaborativeStacking", "HumanRobotHandover", "ObjectInspection",
    "PickPlaceCloseHuman", "PickPlacePointingHuman", "RobotHandball", "RobotHumanHandover",
)
#: The Bütepage pairs (clip names ``buetepage/<action>/pair_<P>_rec_<R>_user_<U>``).
PAIRS: tuple[str, ...] = ("pair_0", "pair_1", "pair_2", "pair_3", "pair_4")
N_FOLDS = len(TASKS)
#: Validation groups of the shipped model (trained on everything else).
SHIP_VAL: tuple[str, ...] = ("thumm/" + TASKS[1], "buetepage/" + PAIRS[1])


def group_of(name: str) -> str:
    """``"thumm/<task>"`` or ``"buetepage/<pair>"`` of a clip name (the unit held out)."""
    parts = name.split("/")
    if parts[0] == "thumm" and len(parts) >= 2:
        return f"thumm/{parts[1]}"
    if parts[0] == "buetepage" and len(parts) >= 3:
        return "buetepage/" + "_".join(parts[2].split("_")[:2])
    raise ValueError(f"clip {name!r} is neither thumm/<task>/<take> nor buetepage/<action>/pair_<P>_...")


def fold_groups(k: int) -> dict[str, tuple[str, ...]]:
    """``{"test": (task, pair), "val": (task, pair)}`` groups of fold ``k``."""
    if not 0 <= k < N_FOLDS:
        raise ValueError(f"fold must be in 0..{N_FOLDS - 1}; got {k}")
    nxt = (k + 1) % N_FOLDS
    return {
        "test": (f"thumm/{TASKS[k]}", f"buetepage/{PAIRS[k % len(PAIRS)]}"),
        "val": (f"thumm/{TASKS[nxt]}", f"buetepage/{PAIRS[nxt % len(PAIRS)]}"),
    }


def split_recordings(recordings: list[Recording], test: tuple[str, ...], val: tuple[str, ...]) -> dict[str, list[Recording]]:
    """Recordings by role: a recording whose group is in ``test`` is test, else in ``val`` is val."""
    out: dict[str, list[Recording]] = {"train": [], "val": [], "test": []}
    for r in recordings:
        g = group_of(r.name)
        out["test" if g in test else "val" if g in val else "train"].append(r)
    return out


def time_scaled(rec: Recording, factor: float) -> Recording:
    """The recording played ``factor`` times as fast (linear interpolation between frames; a
    frame is observed where both frames it lies between are). Augmentation for training."""
    if not factor > 0:
        raise ValueError(f"time factor must be > 0; got {factor}")
    t = np.arange(0.0, rec.n_frames - 1, factor)
    i = np.minimum(np.floor(t).astype(int), rec.n_frames - 2)
    a = (t - i)[:, None, None]
    p0, p1 = rec.positions[i], rec.positions[i + 1]
    valid = rec.valid[i] & rec.valid[i + 1]
    pos = np.where(valid[..., None], (1 - a) * np.nan_to_num(p0) + a * np.nan_to_num(p1), np.nan)
    return Recording(f"{rec.name}@x{factor:g}", pos, valid, rec.rate_hz, dataset=rec.dataset)


def window_targets(windows: Windows) -> dict[str, np.ndarray]:
    """Filled histories and futures of ``windows`` for fitting and scoring (world frame).

    Returns ``history`` ``(N, L, 9, 3)`` filled, ``hist_valid`` ``(N, L, 9)``, ``future``
    ``(N, H, 9, 3)`` (0 where unobserved), ``observed`` ``(N, H, 9)`` and ``group`` ``(N,)``.
    """
    L = windows.history
    pos = windows.positions.astype(float)
    hist = rep.fill_gaps(pos[:, :L], windows.valid[:, :L])
    groups = np.array([group_of(n.split("@")[0]) for n in windows.names])
    return {
        "history": hist,
        "hist_valid": windows.valid[:, :L],
        "future": np.nan_to_num(pos[:, L:]),
        "observed": windows.valid[:, L:].copy(),
        "group": groups[windows.clip] if len(windows) else np.zeros(0, str),
    }
