"""Recorded human-motion data sets (Bütepage depth-sensor skeletons, Thumm Vicon trackers): finding, loading, resampling to 30 Hz and downloading them."""

from __future__ import annotations

import difflib
import http.client
import json
import math
import os
import re
import tempfile
import urllib.error
import urllib.parse
import urllib.request
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hri_gym.humans.skeleton import (
    HEAD,
    L_ELBOW,
    L_HAND,
    L_SHOULDER,
    N_JOINTS,
    NECK,
    R_ELBOW,
    R_HAND,
    R_SHOULDER,
    TORSO,
    check_positions,
    masked_readonly,
)
from hri_gym.humans.timeline import SkippedLines, check_frames, check_gap, check_rate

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

#: Data set keys (the first part of a clip name) and the folder each lives in under the data root.
DATASET_FOLDERS: dict[str, str] = {"buetepage": "buetepage_data4", "thumm": "thumm_vicon"}
DATASETS: tuple[str, ...] = tuple(DATASET_FOLDERS)

#: Stream rate every loader resamples to (the thesis's camera), Hz.
DEFAULT_RATE_HZ = 30.0

ENV_VAR = "HRI_GYM_DATA"
_HOW_TO = (
    f"set the environment variable {ENV_VAR} to a folder that holds buetepage_data4/ and/or "
    "thumm_vicon/, pass the folder as an argument, or run `hri-gym data download` to fetch the "
    "originals into the user cache"
)


def _select_buetepage(path: str) -> str | None:
    # data4/<action>/pair_*.txt and data4/annotation.txt
    if path.startswith("data4/") and path.endswith(".txt"):
        return path[len("data4/") :]
    return None


def _select_thumm(path: str) -> str | None:
    # <Task>/<n>.csv (the raw Vicon exports) and the licence
    parts = path.split("/")
    if path == "LICENSE" or (len(parts) == 2 and parts[1].lower().endswith(".csv")):
        return path
    return None


@dataclass(frozen=True)
class _Origin:
    repo: str  # owner/name on GitHub
    commit: str  # full or abbreviated commit id; abbreviated ones are resolved through the API
    folder: str  # folder under the data root
    select: Callable[[str], str | None]  # repository path -> path under ``folder``, or None


_ORIGINS: dict[str, _Origin] = {
    "buetepage": _Origin(
        repo="jbutepage/human_robot_interaction_data",
        # data4/ was removed in the next commit, so the download must name this one.
        commit="70412ac6eb23163a5191443a7fe8ea07349e510f",
        folder=DATASET_FOLDERS["buetepage"],
        select=_select_buetepage,
    ),
    "thumm": _Origin(
        repo="JakobThumm/human-robot-animations",
        commit="4a177d1",
        folder=DATASET_FOLDERS["thumm"],
        select=_select_thumm,
    ),
}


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
        if not (math.isfinite(self.rate_hz) and self.rate_hz > 0):
            raise ValueError(f"Recording.rate_hz must be positive and finite; got {self.rate_hz!r}")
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

    @property
    def missing_fraction(self) -> float:
        """Fraction of the ``T x 9`` joint samples that are missing."""
        return float(1.0 - self.valid.mean())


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


# --------------------------------------------------------------------------------------------
# Bütepage "data4" text files
# --------------------------------------------------------------------------------------------

_BUETEPAGE_FIELDS = 26  # dt, n, 8 joints x 3
_BUETEPAGE_JOINTS = 8
# Source joint of each of the 9 points (neck is derived: mean of the shoulders).
# Source order: 0 torso, 1 head, 2 right shoulder, 3 left shoulder, 4 right elbow,
# 5 left elbow, 6 right hand, 7 left hand.
_BUETEPAGE_MAP = {
    TORSO: 0,
    HEAD: 1,
    L_SHOULDER: 3,
    R_SHOULDER: 2,
    L_ELBOW: 5,
    R_ELBOW: 4,
    L_HAND: 7,
    R_HAND: 6,
}


def _clip_name(dataset: str, path: Path) -> str:
    return f"{dataset}/{path.parent.name}/{path.stem}"


def _buetepage_problem(parts: list[str], dt_ok: bool) -> str:
    """Why a Bütepage line was skipped (for the warning)."""
    if len(parts) != _BUETEPAGE_FIELDS:
        return f"{len(parts)} numbers, not {_BUETEPAGE_FIELDS}"
    if not dt_ok:
        return f"dt {parts[0]!r} is not a positive number"
    return "a joint count other than 8, or a number that does not parse or is not finite"


def load_buetepage(path: str | os.PathLike[str], rate_hz: float = DEFAULT_RATE_HZ) -> Recording:
    """Load one Bütepage person-stream (``<action>/pair_<P>_rec_<R>_user_<U>.txt``).

    Each line is one frame of 26 space-separated numbers: ``dt n x0 y0 z0 ... x7 y7 z7`` with
    ``dt`` the seconds since the previous frame, ``n = 8`` and 8 joints in millimetres in the
    depth sensor's mirrored (left-handed) frame (x sideways, y up, z depth). The joints are
    mapped to the 9 points (torso = joint 0, head = joint 1, neck = mean of the shoulders),
    converted to metres in the right-handed z-up frame ``X = z, Y = -x, Z = y`` (so the right
    shoulder lies on the person's right) and resampled by linear interpolation from the
    cumulative ``dt`` clock (first frame at t = 0) onto a uniform ``rate_hz`` clock.

    Blank lines are ignored. Malformed lines (wrong count, ``n != 8``, non-numeric or non-finite
    numbers, ``dt <= 0``) are skipped, counted in
    ``skipped_lines`` and reported in a :class:`~hri_gym.humans.timeline.SkippedLinesWarning`;
    when only the joints of a line are unreadable but its ``dt`` is, the clock still advances by
    that ``dt``. A ``dt`` over :data:`~hri_gym.humans.timeline.MAX_GAP_S` is an error (checked
    before anything is allocated), as is a ``rate_hz`` outside 1-1000 Hz.

    Args:
        path: the ``.txt`` file.
        rate_hz: output frame rate in Hz.

    Returns:
        A :class:`Recording` with every joint valid, ``positions`` ``(T, 9, 3)`` metres.

    Raises:
        ValueError: when the file holds no usable frame, or its clock is out of bounds (the
            message names the line).
        OSError: when the file cannot be read.
    """
    p = Path(path)
    rate_hz = check_rate(rate_hz, "rate_hz")
    times: list[float] = []
    frames: list[list[float]] = []
    skipped = SkippedLines()
    n_data = 0
    clock = 0.0
    last_line = 0  # the line of the last frame taken (or of the last readable dt after it)
    with open(p, encoding="utf-8", errors="replace") as fh:
        for number, line in enumerate(fh, start=1):
            parts = line.split()
            if not parts:
                continue
            n_data += 1
            try:
                dt = float(parts[0])
            except ValueError:
                dt = math.nan
            dt_ok = math.isfinite(dt) and dt > 0
            if dt_ok and frames:
                check_gap(p, number, dt, last_line)
            values: list[float] | None = None
            if len(parts) == _BUETEPAGE_FIELDS:
                try:
                    values = [float(x) for x in parts]
                except ValueError:
                    values = None
            if (
                values is None
                or not dt_ok
                or values[1] != _BUETEPAGE_JOINTS
                or not all(math.isfinite(v) for v in values)
            ):
                skipped.skip(number, _buetepage_problem(parts, dt_ok))
                if dt_ok and frames:
                    clock += dt
                    last_line = number
                continue
            if frames:
                clock += dt
            last_line = number
            times.append(clock)
            frames.append(values[2:])
    if not frames:
        raise ValueError(
            f"{p}: no usable frame in the Bütepage file (expected lines of {_BUETEPAGE_FIELDS} "
            f"numbers 'dt n x0 y0 z0 ... x7 y7 z7'; skipped {skipped.count} malformed lines)"
        )
    skipped.warn(p, n_data)
    raw = np.asarray(frames).reshape(-1, _BUETEPAGE_JOINTS, 3) / 1000.0
    # Mirrored sensor frame (x sideways, y up, z depth) -> right-handed z-up: X = z, Y = -x, Z = y.
    world = np.stack([raw[..., 2], -raw[..., 0], raw[..., 1]], axis=-1)
    pos = np.empty((world.shape[0], N_JOINTS, 3))
    for joint, src in _BUETEPAGE_MAP.items():
        pos[:, joint] = world[:, src]
    pos[:, NECK] = 0.5 * (world[:, 2] + world[:, 3])
    valid = np.ones(pos.shape[:2], dtype=bool)
    out, out_valid = _resample(np.asarray(times), pos, valid, rate_hz, p)
    return Recording(
        name=_clip_name("buetepage", p),
        positions=out,
        valid=out_valid,
        rate_hz=rate_hz,
        path=p,
        skipped_lines=skipped.count,
        dataset="buetepage",
    )


# --------------------------------------------------------------------------------------------
# Vicon Tracker CSV exports (Thumm)
# --------------------------------------------------------------------------------------------

_VICON_REQUIRED = (
    "head",
    "left_shoulder",
    "right_shoulder",
    "left_elbow",
    "right_elbow",
    "left_hand",
    "right_hand",
    "hip",
)
_VICON_OPTIONAL = ("collar",)
_VICON_DIRECT = {
    HEAD: "head",
    L_SHOULDER: "left_shoulder",
    R_SHOULDER: "right_shoulder",
    L_ELBOW: "left_elbow",
    R_ELBOW: "right_elbow",
    L_HAND: "left_hand",
    R_HAND: "right_hand",
}


def _object_name(cell: str) -> str:
    """``'Global Angle left_hand:left_hand'`` -> ``'left_hand'`` (the segment after the colon)."""
    name = cell.strip()
    if ":" in name:
        name = name.rsplit(":", 1)[1]
    elif name.lower().startswith("global angle "):
        name = name[len("global angle ") :]
    return name.strip().lower()


def _vicon_columns(
    path: Path, names: list[str], columns: list[str]
) -> dict[str, tuple[int, int, int]]:
    """Column indices of TX, TY, TZ for every object named in the header's object line."""
    starts = [(i, _object_name(c)) for i, c in enumerate(names) if c.strip()]
    cols = [c.strip().upper() for c in columns]
    found: dict[str, tuple[int, int, int]] = {}
    for k, (start, obj) in enumerate(starts):
        stop = starts[k + 1][0] if k + 1 < len(starts) else len(cols)
        block = cols[start:stop]
        try:
            idx = tuple(start + block.index(axis) for axis in ("TX", "TY", "TZ"))
        except ValueError:
            raise ValueError(
                f"{path}: object {obj!r} has no TX, TY, TZ columns in the column-name line "
                f"(line 4); found {block}"
            ) from None
        found[obj] = (idx[0], idx[1], idx[2])
    return found


def load_vicon(path: str | os.PathLike[str], rate_hz: float = DEFAULT_RATE_HZ) -> Recording:
    """Load one Vicon Tracker CSV export (Thumm's ``<Task>/<n>.csv``).

    Format: an optional UTF-8 byte-order mark; line 1 ``Objects``; line 2 the frame rate in Hz;
    line 3 object names (``Global Angle <name>:<name>``, one every 6 columns); line 4 column names
    (``Frame, Sub Frame, RX, RY, RZ, TX, TY, TZ, ...``); line 5 units; then one line per frame with
    positions TX, TY, TZ in millimetres in the lab's right-handed z-up frame. Columns are found by
    object name, not position.

    The 9 points: torso = (left shoulder + right shoulder + 2 hip) / 4, neck = mean of the
    shoulders (the collar tracker when a shoulder is missing), head = head tracker, shoulders,
    elbows and hands one to one. These are trackers on the body surface, not joint centres.

    Empty cells (the object was not seen) and ``NaN`` cells are missing: masked, never zero. A
    derived point is valid only when all its inputs are. Lines with the wrong number of fields,
    a non-numeric or infinite position or frame number, or a frame number that does not increase
    are skipped, counted and reported in a :class:`~hri_gym.humans.timeline.SkippedLinesWarning`.
    A frame rate (line 2, or ``rate_hz``) outside 1-1000 Hz, or two frames more than
    :data:`~hri_gym.humans.timeline.MAX_GAP_S` apart, is an error naming the line. The source clock is ``(Frame - first Frame) / frame rate``; it is
    resampled linearly to ``rate_hz``, and a resampled sample is valid only if the source samples
    it lies between are valid.

    Args:
        path: the ``.csv`` file.
        rate_hz: output frame rate in Hz.

    Returns:
        A :class:`Recording`, ``positions`` ``(T, 9, 3)`` metres in the lab frame (z up from the
        lab's origin), NaN where missing.

    Raises:
        ValueError: on a malformed header, a missing object column (named in the message), or a
            file with no usable frame.
        OSError: when the file cannot be read.
    """
    p = Path(path)
    with open(p, encoding="utf-8-sig", errors="replace") as fh:
        lines = fh.read().splitlines()
    if len(lines) < 5:
        raise ValueError(
            f"{p}: not a Vicon CSV export: expected 5 header lines (Objects, frame rate, object "
            f"names, column names, units); the file has {len(lines)} lines"
        )
    rate_hz = check_rate(rate_hz, "rate_hz")
    try:
        src_rate = float(lines[1].split(",")[0])
    except ValueError:
        src_rate = math.nan
    if not (math.isfinite(src_rate) and src_rate > 0):
        raise ValueError(f"{p}: line 2 must hold the frame rate in Hz; got {lines[1]!r}")
    check_rate(src_rate, f"{p}, line 2")
    names = lines[2].split(",")
    columns = lines[3].split(",")
    n_cols = len(columns)
    objects = _vicon_columns(p, names, columns)
    missing = [o for o in _VICON_REQUIRED if o not in objects]
    if missing:
        raise ValueError(
            f"{p}: no column for object(s) {', '.join(repr(m) for m in missing)} in the object-name "
            f"line (line 3); found objects {sorted(objects)}"
        )
    used = [o for o in (*_VICON_REQUIRED, *_VICON_OPTIONAL) if o in objects]
    upper = [c.strip().upper() for c in columns]
    frame_col = upper.index("FRAME") if "FRAME" in upper else None

    frame_numbers: list[float] = []
    rows: list[list[float]] = []
    skipped = SkippedLines()
    n_data = 0
    last_line = 0
    for number, line in enumerate(lines[5:], start=6):
        if not line.strip():
            continue
        n_data += 1
        cells = line.split(",")
        if len(cells) < n_cols or any(c.strip() for c in cells[n_cols:]):
            skipped.skip(number, f"{len(cells)} fields, not {n_cols}")
            continue
        try:
            values: list[float] = []
            for obj in used:
                for c in objects[obj]:
                    text = cells[c].strip()
                    v = float(text) if text else math.nan
                    if math.isinf(v):
                        raise ValueError(text)
                    values.append(v)
            frame = float(cells[frame_col]) if frame_col is not None else float(len(rows))
        except ValueError as err:
            skipped.skip(number, f"a value that does not parse or is infinite ({err})")
            continue
        if not math.isfinite(frame) or (frame_numbers and frame <= frame_numbers[-1]):
            skipped.skip(number, f"frame number {cells[frame_col] if frame_col is not None else ''!s} "
                         "is not after the last one")
            continue
        if frame_numbers:
            check_gap(p, number, (frame - frame_numbers[-1]) / src_rate, last_line)
        last_line = number
        frame_numbers.append(frame)
        rows.append(values)
    if not rows:
        raise ValueError(
            f"{p}: no usable frame in the Vicon CSV (skipped {skipped.count} malformed lines after the "
            "5 header lines)"
        )
    skipped.warn(p, n_data)
    data = np.asarray(rows).reshape(len(rows), len(used), 3) / 1000.0
    obj_pos = {obj: data[:, k] for k, obj in enumerate(used)}
    obj_ok = {obj: np.isfinite(v).all(axis=-1) for obj, v in obj_pos.items()}

    n = len(rows)
    pos = np.full((n, N_JOINTS, 3), np.nan)
    valid = np.zeros((n, N_JOINTS), dtype=bool)
    for joint, obj in _VICON_DIRECT.items():
        pos[:, joint] = obj_pos[obj]
        valid[:, joint] = obj_ok[obj]
    ls, rs, hip = obj_pos["left_shoulder"], obj_pos["right_shoulder"], obj_pos["hip"]
    ls_ok, rs_ok = obj_ok["left_shoulder"], obj_ok["right_shoulder"]
    valid[:, TORSO] = ls_ok & rs_ok & obj_ok["hip"]
    pos[:, TORSO] = 0.25 * (ls + rs + 2.0 * hip)
    both = ls_ok & rs_ok
    pos[:, NECK] = 0.5 * (ls + rs)
    valid[:, NECK] = both
    if "collar" in obj_pos:
        use_collar = ~both & obj_ok["collar"]
        pos[use_collar, NECK] = obj_pos["collar"][use_collar]
        valid[:, NECK] |= use_collar
    pos[~valid] = np.nan
    t = (np.asarray(frame_numbers) - frame_numbers[0]) / src_rate
    out, out_valid = _resample(t, pos, valid, rate_hz, p)
    return Recording(
        name=_clip_name("thumm", p),
        positions=out,
        valid=out_valid,
        rate_hz=rate_hz,
        path=p,
        skipped_lines=skipped.count,
        dataset="thumm",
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


def _natural_key(name: str) -> list[int | str]:
    return [int(s) if s.isdigit() else s for s in re.split(r"(\d+)", name)]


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
    return sorted(clips, key=_natural_key)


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
    close = difflib.get_close_matches(name, list(known), n=3, cutoff=0.6)
    hint = f"; did you mean {', '.join(repr(c) for c in close)}?" if close else ""
    raise UnknownClipError(
        f"unknown clip {name!r} under {base} (names look like "
        f"'buetepage/<action>/pair_<P>_rec_<R>_user_<U>' or 'thumm/<Task>/<n>'; "
        f"{len(known)} clips found, list them with list_clips()){hint}"
    )


# --------------------------------------------------------------------------------------------
# Download
# --------------------------------------------------------------------------------------------

GITHUB_API = "https://api.github.com"
GITHUB_RAW = "https://raw.githubusercontent.com"

#: ``progress(message)``: called once per file with a line such as
#: ``"[3/72] buetepage_data4/waving/pair_1_rec_0_user_1.txt: downloaded (95 kB)"`` or
#: ``"...: already present"``.
ProgressCallback = Callable[[str], None]


class DataDownloadError(RuntimeError):
    """A download failed: offline, refused by the server, or an incomplete file."""


def _fetch(url: str, timeout: float) -> bytes:
    req = urllib.request.Request(url, headers={"User-Agent": "hri-gym"})
    try:
        with urllib.request.urlopen(req, timeout=timeout) as resp:
            data: bytes = resp.read()
            return data
    except urllib.error.HTTPError as exc:
        extra = ""
        if exc.code in (403, 429):
            extra = " (GitHub's API allows 60 unauthenticated requests an hour; try again later)"
        raise DataDownloadError(f"GET {url} failed: HTTP {exc.code} {exc.reason}{extra}") from exc
    except (urllib.error.URLError, OSError) as exc:
        reason = getattr(exc, "reason", exc)
        raise DataDownloadError(
            f"could not reach {url}: {reason}. Are you offline? Copy the data by other means and "
            f"set {ENV_VAR} to its folder instead."
        ) from exc


def _fetch_json(url: str, timeout: float) -> dict:
    raw = _fetch(url, timeout)
    try:
        data = json.loads(raw)
    except ValueError as exc:
        raise DataDownloadError(f"GET {url} did not return JSON") from exc
    if not isinstance(data, dict):
        raise DataDownloadError(f"GET {url} returned unexpected JSON (not an object)")
    return data


def _download_file(url: str, target: Path, size: int | None, timeout: float) -> None:
    """Stream ``url`` to a temporary file beside ``target`` and rename it into place when complete.

    Complete means: as many bytes as the ``Content-Length`` header and as ``size`` (the listing's
    blob size) say. On any failure the temporary file is removed and ``target`` is untouched.
    """
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".part", dir=target.parent)
    tmp = Path(tmp_name)
    try:
        req = urllib.request.Request(url, headers={"User-Agent": "hri-gym"})
        written = 0
        announced: int | None = None
        with os.fdopen(fd, "wb") as out:
            try:
                with urllib.request.urlopen(req, timeout=timeout) as resp:
                    length = resp.headers.get("Content-Length")
                    announced = int(length) if length and length.isdigit() else None
                    while chunk := resp.read(1 << 16):
                        out.write(chunk)
                        written += len(chunk)
            except urllib.error.HTTPError as exc:
                raise DataDownloadError(f"GET {url} failed: HTTP {exc.code} {exc.reason}") from exc
            except (urllib.error.URLError, OSError, http.client.HTTPException) as exc:
                raise DataDownloadError(
                    f"download of {url} failed or was interrupted: {getattr(exc, 'reason', exc)!r}"
                ) from exc
        for expected, what in ((announced, "Content-Length"), (size, "the file listing")):
            if expected is not None and written != expected:
                raise DataDownloadError(
                    f"download of {url} is incomplete: got {written} bytes, {what} says {expected}"
                )
        os.replace(tmp, target)
    finally:
        if tmp.exists():
            tmp.unlink()


def _resolve_commit(api_url: str, repo: str, ref: str, timeout: float) -> str:
    if re.fullmatch(r"[0-9a-fA-F]{40}", ref):
        return ref.lower()
    data = _fetch_json(f"{api_url}/repos/{repo}/commits/{urllib.parse.quote(ref)}", timeout)
    sha = data.get("sha")
    if not isinstance(sha, str) or not re.fullmatch(r"[0-9a-fA-F]{40}", sha):
        raise DataDownloadError(
            f"could not resolve commit {ref!r} of {repo}: no 'sha' in the reply"
        )
    return sha.lower()


def download(
    dataset: str = "all",
    dest: str | os.PathLike[str] | None = None,
    *,
    api_url: str = GITHUB_API,
    raw_url: str = GITHUB_RAW,
    progress: ProgressCallback | None = None,
    timeout: float = 60.0,
) -> Path:
    """Fetch a data set's original files from GitHub into ``dest`` (default: the user cache).

    Bütepage: ``data4/`` of ``jbutepage/human_robot_interaction_data`` at commit
    ``70412ac6eb23163a5191443a7fe8ea07349e510f`` into ``<dest>/buetepage_data4/`` (no licence:
    for reading, not redistribution). Thumm: every ``<Task>/<n>.csv`` and ``LICENSE`` (MIT) of
    ``JakobThumm/human-robot-animations`` at commit ``4a177d1`` into ``<dest>/thumm_vicon/``.
    The files are listed with GitHub's git-trees API and fetched from the raw-file host.

    Each file is written to a temporary file beside its target and renamed into place once
    complete (its size checked against the listing), so an interrupted download never leaves a
    truncated file. Files already present with the listed size are skipped. Needs only the
    standard library.

    Args:
        dataset: ``"buetepage"``, ``"thumm"`` or ``"all"``.
        dest: data root to fill (default :func:`default_cache_dir`; point ``HRI_GYM_DATA`` at
            any other ``dest`` to load from it).
        api_url: base URL of the GitHub REST API (tests use a local server).
        raw_url: base URL of the raw-file host, ``<raw_url>/<owner>/<repo>/<commit>/<path>``.
        progress: optional callback, called with one line of text per file
            (:data:`ProgressCallback`).
        timeout: seconds to wait on each connection.

    Returns:
        The data root ``dest`` (pass it to :func:`data_root`, or set ``HRI_GYM_DATA`` to it).

    Raises:
        DataDownloadError: when a server cannot be reached, refuses, or a file arrives incomplete.
        ValueError: on an unknown data set.
    """
    names = DATASETS if dataset.strip().lower() == "all" else _check_dataset(dataset)
    root = Path(dest).expanduser() if dest is not None else default_cache_dir()
    api_url, raw_url = api_url.rstrip("/"), raw_url.rstrip("/")
    jobs: list[tuple[str, Path, int | None]] = []
    for ds in names:
        origin = _ORIGINS[ds]
        sha = _resolve_commit(api_url, origin.repo, origin.commit, timeout)
        tree = _fetch_json(f"{api_url}/repos/{origin.repo}/git/trees/{sha}?recursive=1", timeout)
        if tree.get("truncated"):
            raise DataDownloadError(
                f"the file listing of {origin.repo} at {sha} is truncated by the API; "
                "cannot tell which files to fetch"
            )
        entries = tree.get("tree")
        if not isinstance(entries, list):
            raise DataDownloadError(f"the file listing of {origin.repo} at {sha} has no 'tree'")
        found = 0
        for entry in entries:
            if not isinstance(entry, dict) or entry.get("type") != "blob":
                continue
            repo_path = str(entry.get("path", ""))
            local = origin.select(repo_path)
            if local is None or ".." in Path(local).parts or Path(local).is_absolute():
                continue
            size = entry.get("size")
            url = f"{raw_url}/{origin.repo}/{sha}/{urllib.parse.quote(repo_path)}"
            jobs.append(
                (url, root / origin.folder / local, size if isinstance(size, int) else None)
            )
            found += 1
        if not found:
            raise DataDownloadError(f"no {ds} files found in {origin.repo} at commit {sha}")
    total = len(jobs)
    for done, (url, target, size) in enumerate(jobs, start=1):
        rel = target.relative_to(root).as_posix()
        if target.is_file() and (size is None or target.stat().st_size == size):
            status = "already present"
        else:
            _download_file(url, target, size, timeout)
            status = f"downloaded ({target.stat().st_size / 1000:.0f} kB)"
        if progress is not None:
            progress(f"[{done}/{total}] {rel}: {status}")
    return root
