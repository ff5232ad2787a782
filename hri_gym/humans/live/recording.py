"""The skeleton stream file (``hri-gym live --record``) and the source that replays it.

Format "hri-gym skeleton stream v1": a CSV text file, one camera frame per line, written as the
frames arrive (a crash loses at most the last lines)::

    # hri-gym skeleton stream v1
    # frame: world (robot base at the origin, z up); units: m, s; rate_hz: 30
    time,covered,reason,torso_x,torso_y,torso_z,neck_x,...,right_hand_z
    0.000000,0,ok,1.2031,0.0112,1.1520,...
    0.033367,0,no_person,,,,...
    0.066700,1,camera_covered,,,,...

* ``time``: capture time in seconds since the first frame (increasing);
* ``covered``: 1 when the camera was covered, else 0;
* ``reason``: the frame's outcome (``ok`` or why it was rejected, see
  :data:`hri_gym.humans.live.pose.REASONS`; free text for other writers);
* 27 coordinates, the 9 joints in :data:`~hri_gym.humans.skeleton.JOINT_NAMES` order, in metres
  in the robot's world frame; an empty field (or ``nan``) marks a joint that was not observed.

Lines starting with ``#`` are comments. :func:`load_skeleton_stream` reads a file (skipping,
counting and reporting malformed lines; refusing a clock or rate out of bounds); :meth:`SkeletonStream.to_recording` puts it on a uniform clock as a
:class:`~hri_gym.humans.datasets.Recording` any recorded source can replay;
:class:`SkeletonStreamHuman` replays it in the world frame it was recorded in, covered frames
included. Only numpy is needed.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import TextIO

import numpy as np
import numpy.typing as npt

from hri_gym.constants import SKELETON_RATE_HZ
from hri_gym.humans.datasets import Recording
from hri_gym.humans.skeleton import JOINT_NAMES, N_JOINTS, HumanPose
from hri_gym.humans.source import ArrayHuman
from hri_gym.humans.timeline import SkippedLines, check_frames, check_gap, check_rate

__all__ = [
    "FORMAT_LINE",
    "SKELETON_STREAM_SUFFIX",
    "SkeletonStream",
    "SkeletonStreamHuman",
    "SkeletonStreamWriter",
    "load_skeleton_stream",
]

FORMAT_LINE = "# hri-gym skeleton stream v1"
#: The suffix ``hri-gym live --record`` gives its files (any name is read).
SKELETON_STREAM_SUFFIX = ".skeleton.csv"
COLUMNS: tuple[str, ...] = (
    "time", "covered", "reason", *(f"{j}_{a}" for j in JOINT_NAMES for a in "xyz"),
)


class SkeletonStreamWriter:
    """Writes a skeleton stream file line by line.

    Args:
        path: the file (its folder is created).
        rate_hz: the nominal camera rate, noted in the header.
        flush_every: lines between flushes to disk.
    """

    def __init__(self, path: str | os.PathLike[str], rate_hz: float = SKELETON_RATE_HZ, flush_every: int = 30) -> None:
        rate_hz = check_rate(rate_hz, "rate_hz")  # what the loader would refuse
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file: TextIO | None = self.path.open("w", encoding="utf-8")
        self._file.write(
            f"{FORMAT_LINE}\n# frame: world (robot base at the origin, z up); units: m, s; "
            f"rate_hz: {float(rate_hz):g}\n{','.join(COLUMNS)}\n"
        )
        self._t0: float | None = None
        self._last = -math.inf
        self.n_frames = 0
        self.flush_every = max(int(flush_every), 1)

    def write(self, time: float, positions: npt.ArrayLike, valid: npt.ArrayLike,
              covered: bool = False, reason: str = "ok") -> bool:
        """Append one frame; ``time`` on any clock (stored relative to the first frame).
        Returns False (and writes nothing) for a frame not newer than the last one."""
        if self._file is None:
            raise ValueError(f"{self.path} is closed")
        t = float(time)
        if not math.isfinite(t) or t <= self._last:
            return False
        if self._t0 is None:
            self._t0 = t
        self._last = t
        pos = np.asarray(positions, dtype=float).reshape(N_JOINTS, 3)
        ok = np.asarray(valid, dtype=bool).reshape(N_JOINTS) & np.isfinite(pos).all(axis=1)
        fields = [f"{t - self._t0:.6f}", "1" if covered else "0", str(reason).replace(",", ";") or "ok"]
        for j in range(N_JOINTS):
            if ok[j]:
                fields.extend(f"{v:.5f}" for v in pos[j])
            else:
                fields.extend(("", "", ""))
        self._file.write(",".join(fields) + "\n")
        self.n_frames += 1
        if self.n_frames % self.flush_every == 0:
            self._file.flush()
        return True

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None

    def __enter__(self) -> SkeletonStreamWriter:
        return self

    def __exit__(self, kind: type[BaseException] | None, value: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()


@dataclass(frozen=True)
class SkeletonStream:
    """A skeleton stream file as recorded (irregular capture times).

    Attributes:
        times: ``(N,)`` capture times (s) since the first frame, increasing.
        positions: ``(N, 9, 3)`` world-frame joints (NaN where not observed).
        valid: ``(N, 9)`` bool.
        covered: ``(N,)`` bool, camera covered.
        reasons: the frames' outcomes.
        rate_hz: the rate noted in the header (30 when absent).
        path: the file.
        skipped_lines: malformed lines skipped.
    """

    times: np.ndarray
    positions: np.ndarray
    valid: np.ndarray
    covered: np.ndarray
    reasons: tuple[str, ...]
    rate_hz: float
    path: Path | None = None
    skipped_lines: int = 0

    @property
    def n_frames(self) -> int:
        return int(self.times.shape[0])

    def resample(self, rate_hz: float | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(positions (T, 9, 3), valid (T, 9), covered (T,))`` on the clock ``k / rate_hz``:
        each slot takes the nearest recorded frame within half a period; a slot without one
        (dropped frames) has no valid joint."""
        rate = self.rate_hz if rate_hz is None else check_rate(rate_hz, "rate_hz")
        n = check_frames(self.path or "skeleton stream", float(self.times[-1]), rate)
        grid = np.arange(n) / rate
        idx = np.clip(np.searchsorted(self.times, grid), 0, self.n_frames - 1)
        prev = np.clip(idx - 1, 0, self.n_frames - 1)
        nearer_prev = np.abs(self.times[prev] - grid) < np.abs(self.times[idx] - grid)
        idx = np.where(nearer_prev, prev, idx)
        close = np.abs(self.times[idx] - grid) <= 0.5 / rate + 1e-9
        valid = self.valid[idx] & close[:, None]
        covered = self.covered[idx] & close
        return self.positions[idx], valid, covered

    def to_recording(self, rate_hz: float | None = None, name: str | None = None) -> Recording:
        """As a :class:`Recording` on a uniform clock (covered frames: no valid joint)."""
        pos, valid, _ = self.resample(rate_hz)
        label = name or (f"live/{self.path.name}" if self.path else "live/stream")
        return Recording(label, pos, valid, self.rate_hz if rate_hz is None else float(rate_hz),
                         self.path, self.skipped_lines, "live")


def _rate_line(text: str, where: str) -> float:
    """The ``rate_hz:`` value of a header comment line."""
    value = text.split("rate_hz:", 1)[1].split(";")[0].strip()
    return check_rate(value, f"{where} (the header's rate_hz)")


def _frame(parts: list[str]) -> tuple[float, bool, np.ndarray]:
    """``(time, covered, positions (9, 3))`` of a frame line's fields, or ValueError(why)."""
    if len(parts) != len(COLUMNS):
        raise ValueError(f"{len(parts)} fields, not {len(COLUMNS)}")
    t = float(parts[0])
    if not math.isfinite(t):
        raise ValueError(f"time {parts[0]!r} is not finite")
    flag = parts[1].strip()
    if flag not in ("0", "1"):
        raise ValueError(f"covered must be 0 or 1, not {flag!r}")
    values = np.array([float(x) if x.strip() else np.nan for x in parts[3:]], dtype=float)
    if np.isinf(values).any():
        raise ValueError("an infinite coordinate")
    return t, flag == "1", values.reshape(N_JOINTS, 3)


def load_skeleton_stream(path: str | os.PathLike[str]) -> SkeletonStream:
    """Read a skeleton stream file.

    Lines are read one at a time, and the clock is checked before anything is allocated (see
    :mod:`hri_gym.humans.timeline`): the header's rate must lie within 1-1000 Hz, and no frame
    may come more than :data:`~hri_gym.humans.timeline.MAX_GAP_S` after the one before.
    Malformed lines (a wrong field count, a number that does not parse, ``covered`` other than
    0 or 1), lines whose time is not after the last frame's, and a last line without a line end
    (cut short by a crash while writing) are skipped, counted in ``skipped_lines`` and reported
    in a :class:`~hri_gym.humans.timeline.SkippedLinesWarning` with their line numbers.

    Raises:
        FileNotFoundError: no such file. ValueError: not a skeleton stream file (the first line
            is not :data:`FORMAT_LINE`), no valid frame line in it, a rate outside 1-1000 Hz or
            a gap over ``MAX_GAP_S`` (the message names the file and the line).
    """
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"skeleton stream file {p} does not exist")
    rate = SKELETON_RATE_HZ
    times: list[float] = []
    rows: list[np.ndarray] = []
    covered: list[bool] = []
    reasons: list[str] = []
    skipped = SkippedLines()
    n_data = 0
    last_line = 0
    with p.open(encoding="utf-8", errors="replace", newline="") as f:
        first = f.readline()
        if first.strip() != FORMAT_LINE:
            raise ValueError(f"{p} is not a skeleton stream file (its first line must be {FORMAT_LINE!r})")
        for number, line in enumerate(f, start=2):
            text = line.strip()
            if not text:
                continue
            if text.startswith("#"):
                if "rate_hz:" in text:
                    rate = _rate_line(text, f"{p}, line {number}")
                continue
            if text.startswith("time,"):
                continue
            n_data += 1
            try:
                if not line.endswith("\n"):
                    raise ValueError("cut short (no line end)")
                t, is_covered, values = _frame(text.split(","))
                if times and t <= times[-1]:
                    raise ValueError(f"time {t:g} s is not after the last frame's {times[-1]:g} s")
            except ValueError as why:
                skipped.skip(number, str(why) or "malformed")
                continue
            if times:
                check_gap(p, number, t - times[-1], last_line)
            last_line = number
            times.append(t)
            rows.append(values)
            covered.append(is_covered)
            reasons.append(text.split(",")[2].strip())
    if not times:
        raise ValueError(f"{p} holds no frame lines ({skipped.count} malformed lines skipped)")
    skipped.warn(p, n_data)
    positions = np.stack(rows)
    valid = np.isfinite(positions).all(axis=-1)
    cov = np.array(covered, dtype=bool)
    valid &= ~cov[:, None]
    positions[~valid] = np.nan
    t0 = times[0]
    return SkeletonStream(np.array(times) - t0, positions, valid, cov, tuple(reasons), rate, p,
                          skipped.count)


class SkeletonStreamHuman(ArrayHuman):
    """Replays a skeleton stream file in the world frame it was recorded in.

    :meth:`observe` reports the recorded mask and covered-camera flags; :meth:`pose` fills the
    gaps in time (see :class:`~hri_gym.humans.source.ArrayHuman`).

    Args:
        stream: a file path or a loaded :class:`SkeletonStream`.
        rate_hz: replay clock (default: the file's).
        loop: replay from the start after the last frame.

    Raises:
        ValueError: when a joint is never observed in the whole file (a body cannot be built).
    """

    def __init__(self, stream: str | os.PathLike[str] | SkeletonStream, rate_hz: float | None = None,
                 loop: bool = False) -> None:
        data = stream if isinstance(stream, SkeletonStream) else load_skeleton_stream(stream)
        self.stream = data
        pos, valid, covered = data.resample(rate_hz)
        try:
            super().__init__(pos, rate_hz=data.rate_hz if rate_hz is None else rate_hz, mask=valid, loop=loop)
        except ValueError as err:
            raise ValueError(f"{data.path or 'skeleton stream'}: {err}") from None
        self._covered = covered
        self._covered.setflags(write=False)

    def observe(self, t: float) -> HumanPose:
        k = self.frame_index(t)
        i = self._index(k)
        if self._covered[i]:
            return HumanPose(np.full((N_JOINTS, 3), np.nan), np.zeros(N_JOINTS, dtype=bool),
                             time=k / self.rate_hz, camera_covered=True)
        return HumanPose(self._truth[i], self._valid[i], time=k / self.rate_hz)
