"""The recording type every loader returns, and resampling to the stream rate."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hri_gym.constants import SKELETON_RATE_HZ
from hri_gym.humans.skeleton import (
    N_JOINTS,
    check_positions,
    masked_readonly,
)
from hri_gym.humans.timeline import check_frames, check_rate
from hri_gym.validation import positive

#: Data set keys (the first part of a clip name) and the folder each lives in under the data root.
DATASET_FOLDERS: dict[str, str] = {"buetepage": "buetepage_data4", "thumm": "thumm_vicon"}
DATASETS: tuple[str, ...] = tuple(DATASET_FOLDERS)

#: Stream rate every loader resamples to: :data:`hri_gym.constants.SKELETON_RATE_HZ` (the old name).
DEFAULT_RATE_HZ = SKELETON_RATE_HZ


# --------------------------------------------------------------------------------------------
# The recording type
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Recording:
    """One person's recorded motion on a uniform clock, in the 9-point skeleton.

    Attributes:
        name: clip name, ``"buetepage/<action>/pair_<P>_rec_<R>_user_<U>"`` or
            ``"thumm/<Task>/<n>"`` (files loaded by path get the same form from their folder).
        positions: ``(T, 9, 3)`` joint positions in metres, ``JOINT_NAMES`` order, in a
            right-handed z-up frame of the recording (not the robot's world frame: see
            :class:`hri_gym.humans.recorded.RecordedHuman` for placing a person). NaN where a
            joint is missing.
        valid: ``(T, 9)`` bool, True where the joint was observed.
        rate_hz: frame rate of ``positions`` in Hz (30.0 after the loaders' resampling); frame
            ``k`` was captured at ``k / rate_hz`` seconds after the first one.
        path: the file the recording came from (None when built in memory).
        skipped_lines: number of malformed or truncated data lines the loader skipped.
        dataset: ``"buetepage"``, ``"thumm"`` or a caller's own label.
    """

    name: str
    positions: np.ndarray
    valid: np.ndarray
    rate_hz: float = DEFAULT_RATE_HZ
    path: Path | None = None
    skipped_lines: int = 0
    dataset: str = ""

    def __post_init__(self) -> None:
        pos = check_positions(self.positions, "Recording.positions")
        if pos.ndim != 3 or pos.shape[0] < 1:
            raise ValueError(
                f"Recording.positions must have shape (T, {N_JOINTS}, 3) with T >= 1; got {pos.shape}"
            )
        valid = np.asarray(self.valid)
        if valid.shape != pos.shape[:2]:
            raise ValueError(f"Recording.valid must have shape {pos.shape[:2]}; got {valid.shape}")
        if valid.dtype != bool:
            raise ValueError(f"Recording.valid must be boolean; got dtype {valid.dtype}")
        positive(self.rate_hz, "Recording.rate_hz", "Hz")
        if int(self.skipped_lines) < 0:
            raise ValueError(f"Recording.skipped_lines must be >= 0; got {self.skipped_lines}")
        pos, valid = masked_readonly(pos, valid)
        object.__setattr__(self, "positions", pos)
        object.__setattr__(self, "valid", valid)
        object.__setattr__(self, "rate_hz", float(self.rate_hz))
        object.__setattr__(self, "skipped_lines", int(self.skipped_lines))
        if self.path is not None:
            object.__setattr__(self, "path", Path(self.path))

    @property
    def n_frames(self) -> int:
        return int(self.positions.shape[0])

    @property
    def duration(self) -> float:
        """Seconds from the first to the last frame."""
        return (self.n_frames - 1) / self.rate_hz

    @property
    def times(self) -> np.ndarray:
        """``(T,)`` capture times in seconds, starting at 0."""
        return np.arange(self.n_frames) / self.rate_hz


# --------------------------------------------------------------------------------------------
# Resampling
# --------------------------------------------------------------------------------------------


def _resample(
    times: np.ndarray, positions: np.ndarray, valid: np.ndarray, rate_hz: float,
    where: str | os.PathLike[str] = "recording",
) -> tuple[np.ndarray, np.ndarray]:
    """Linearly interpolate samples at strictly increasing ``times`` (s) onto ``k / rate_hz``.

    ``positions`` is ``(N, J, 3)``, ``valid`` ``(N, J)``. The output clock starts at ``times[0]``
    and ends at or before ``times[-1]``. An output sample is valid only if the source samples it
    interpolates between are valid (only the one it falls on, when it falls on a source sample).
    Raises ValueError (naming ``where``) for a rate outside 1-1000 Hz or more than
    :data:`~hri_gym.humans.timeline.MAX_FRAMES` output frames, before allocating them.
    """
    rate_hz = check_rate(rate_hz, f"{where}: rate_hz")
    t = times - times[0]
    n_out = check_frames(where, float(t[-1]), rate_hz)
    grid = np.arange(n_out) / rate_hz
    if len(t) == 1:
        return positions[:1].copy(), valid[:1].copy()
    i = np.clip(np.searchsorted(t, grid, side="right") - 1, 0, len(t) - 2)
    span = t[i + 1] - t[i]
    w = np.clip((grid - t[i]) / span, 0.0, 1.0)
    # Snap to a source sample when the output time falls on it (within a microsecond).
    w = np.where((grid - t[i]) < 1e-6, 0.0, w)
    w = np.where((t[i + 1] - grid) < 1e-6, 1.0, w)
    a, b = positions[i], positions[i + 1]
    va, vb = valid[i], valid[i + 1]
    wa = (1.0 - w)[:, None]
    wb = w[:, None]
    out_valid = (va | (wa == 0.0)) & (vb | (wb == 0.0))
    a = np.where(va[..., None], a, 0.0)
    b = np.where(vb[..., None], b, 0.0)
    out = wa[..., None] * a + wb[..., None] * b
    out[~out_valid] = np.nan
    return out, out_valid


def _clip_name(dataset: str, path: Path) -> str:
    return f"{dataset}/{path.parent.name}/{path.stem}"
