"""Sane limits on a recorded file's clock, checked before a loader allocates; skipped lines.

A recorded file (a Bütepage text file, a Vicon CSV, a skeleton stream) is resampled onto a
uniform clock, so its memory is set by its duration times the rate, not by its size: one bad
timestamp (``1e5`` s on the last line of a 3 s file) or one bad rate (``rate_hz: 1e7``) would ask
for gigabytes. Every loader therefore checks, line by line and before allocating, that

* a rate lies within :data:`MIN_RATE_HZ`-:data:`MAX_RATE_HZ`;
* no gap between consecutive frames exceeds :data:`MAX_GAP_S`;
* the resampled recording holds at most :data:`MAX_FRAMES` frames;

and fails with a :class:`ValueError` naming the file and the line otherwise. Lines a loader
skips (malformed, out of order, cut short) are counted in :class:`SkippedLines` and reported
in one :class:`SkippedLinesWarning` per file, with the first line numbers and why.
"""

from __future__ import annotations

import math
import os
import warnings

__all__ = [
    "MAX_FRAMES",
    "MAX_GAP_S",
    "MAX_RATE_HZ",
    "MIN_RATE_HZ",
    "SkippedLines",
    "SkippedLinesWarning",
    "check_frames",
    "check_gap",
    "check_rate",
]

#: Frame rates (Hz) a file or a caller may ask for: a slow tracker to a fast motion-capture rig.
MIN_RATE_HZ = 1.0
MAX_RATE_HZ = 1000.0
#: Longest gap (s) between two consecutive frames of one recording: a camera that stalls for a
#: moment, not a clock error or two recordings joined into one file.
MAX_GAP_S = 5.0
#: Most frames of a resampled recording: 9.3 h at 30 Hz, 216 MB of float64 positions.
MAX_FRAMES = 1_000_000
#: Skipped lines named in the warning.
LINES_SHOWN = 5

_SPLIT = "split the file at the gap, or fix its clock"


class SkippedLinesWarning(UserWarning):
    """A loader skipped lines of a recorded file (see :class:`SkippedLines`)."""


def check_rate(rate_hz: float | str, where: str) -> float:
    """``rate_hz`` as a float, or a ValueError naming ``where`` (a file and line, or an argument)."""
    try:
        rate = float(rate_hz)
    except (TypeError, ValueError):
        rate = math.nan
    if not (math.isfinite(rate) and MIN_RATE_HZ <= rate <= MAX_RATE_HZ):
        raise ValueError(
            f"{where}: frame rate {rate_hz!r} Hz is outside {MIN_RATE_HZ:g}-{MAX_RATE_HZ:g} Hz"
        )
    return rate


def check_gap(path: str | os.PathLike[str], line: int, gap_s: float, previous_line: int) -> None:
    """A ValueError when frame ``line`` of ``path`` comes more than :data:`MAX_GAP_S` after the
    frame on ``previous_line``."""
    if gap_s > MAX_GAP_S:
        raise ValueError(
            f"{path}, line {line}: the frame comes {gap_s:.6g} s after the one on line "
            f"{previous_line}, more than the {MAX_GAP_S:g} s a recording may skip; {_SPLIT}"
        )


def check_frames(path: str | os.PathLike[str], duration_s: float, rate_hz: float) -> int:
    """Frames of ``duration_s`` resampled at ``rate_hz``, or a ValueError when over
    :data:`MAX_FRAMES` (checked before allocating them)."""
    n = math.floor(duration_s * rate_hz + 1e-6) + 1
    if not n <= MAX_FRAMES:
        raise ValueError(
            f"{path}: {duration_s:.6g} s at {rate_hz:g} Hz is {n} frames, more than the "
            f"{MAX_FRAMES} a recording may hold; split the file, or load it at a lower rate"
        )
    return n


class SkippedLines:
    """The lines a loader skipped in one file: a count and the first few with why."""

    def __init__(self) -> None:
        self.count = 0
        self.first: list[tuple[int, str]] = []

    def skip(self, line: int, why: str) -> None:
        """Line ``line`` (1-based) was skipped because ``why``."""
        self.count += 1
        if len(self.first) < LINES_SHOWN:
            self.first.append((line, why))

    def message(self, path: str | os.PathLike[str], total: int) -> str:
        shown = "; ".join(f"line {n}: {why}" for n, why in self.first)
        more = ", ..." if self.count > len(self.first) else ""
        return f"{path}: skipped {self.count} of {total} data lines ({shown}{more})"

    def warn(self, path: str | os.PathLike[str], total: int) -> None:
        """One :class:`SkippedLinesWarning` when any line was skipped (``total`` data lines)."""
        if self.count:
            warnings.warn(self.message(path, total), SkippedLinesWarning, stacklevel=3)
