"""Bütepage et al.'s depth-sensor skeletons (8 joints, about 30 Hz) to the 9 points."""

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


