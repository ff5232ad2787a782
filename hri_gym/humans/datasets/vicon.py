"""Thumm et al.'s Vicon tracker exports (100 Hz CSV) to the 9 points."""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from hri_gym.humans.datasets.recording import DEFAULT_RATE_HZ, Recording, _clip_name, _resample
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
)
from hri_gym.humans.timeline import SkippedLines, check_gap, check_rate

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


