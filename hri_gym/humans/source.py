"""The `HumanSource` interface and the array-backed sources every recorded or scripted person uses."""

from __future__ import annotations

import math
from abc import ABC, abstractmethod

import numba
import numpy as np
import numpy.typing as npt

from hri_gym.constants import SKELETON_RATE_HZ
from hri_gym.humans.skeleton import (
    JOINT_NAMES,
    N_JOINTS,
    HumanPose,
    check_mask,
    check_positions,
    masked_readonly,
)
from hri_gym.validation import positive


class HumanSource(ABC):
    """A person beside the robot, streamed as 9-point skeletons.

    Two views of the same person:

    * :meth:`pose` is the true body at any time ``t`` (interpolated between stream frames); the
      simulated body and the safety metrics use it. It is always complete.
    * :meth:`observe` is what a camera running at :attr:`rate_hz` reports at time ``t``: the latest
      frame delivered at or before ``t``, with a valid mask for lost joints and the camera-covered
      flag. Predictors and safety filters must only use this view.
    """

    #: Stream rate in Hz (the thesis's camera: 30 Hz).
    rate_hz: float = SKELETON_RATE_HZ

    @abstractmethod
    def reset(self, seed: int | None = None) -> None:
        """Restart the person's motion at ``t = 0``; ``seed`` fixes every random choice."""

    @abstractmethod
    def pose(self, t: float) -> HumanPose:
        """True pose at ``t`` seconds since reset (complete, world frame, metres)."""

    @abstractmethod
    def observe(self, t: float) -> HumanPose:
        """Sensor view at ``t``: latest delivered frame (its ``time`` is the capture time).

        What it returns depends on ``t`` only, not on how often or at which times before it
        was asked (the env asks at every camera frame or once per policy step, as its tick
        needs; a live source's frames are the clock's)."""

    @property
    def duration(self) -> float | None:
        """Seconds of motion before the person holds still, or None when endless."""
        return None

    def positions_at(self, t: float) -> np.ndarray:
        """The true ``(9, 3)`` joint positions at ``t``, without building a :class:`HumanPose`.

        The simulation calls this every control tick; sources override it with a fast path.
        """
        return self.pose(t).positions

    def keyframes(self, t: float) -> tuple[int, np.ndarray, np.ndarray, float] | None:
        """``(k, frame_k, frame_k+1, w)`` when the true pose at ``t`` is the linear blend
        ``frame_k + w (frame_k+1 - frame_k)`` of two stream frames ``(9, 3)``, else None.

        Lets the simulation pose the body once per stream frame and blend in between.
        """
        return None

    def keyframe_table(self) -> tuple[np.ndarray, float, bool] | None:
        """``(frames, rate_hz, loop)`` where :meth:`keyframes` is :class:`ArrayHuman`'s rule
        over ``(T, 9, 3)`` frames (``k = int(max(t, 0) * rate_hz)``, frames ``k`` and ``k + 1``,
        modulo ``T`` when they ``loop``, held at the last without), else None.

        Lets the simulation set the next key frame up in compiled code.
        """
        return None

    def close(self) -> None:  # noqa: B027 - optional hook, most sources hold nothing
        """Release devices or files (live sources)."""


def fill_gaps(positions: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Fill invalid joint samples by linear interpolation in time (holding at the ends).

    Args:
        positions: ``(T, 9, 3)`` array, entries of invalid samples are ignored.
        valid: ``(T, 9)`` boolean mask.

    Returns:
        A complete ``(T, 9, 3)`` array.

    Raises:
        ValueError: if a joint is never valid, so there is nothing to fill from.
    """
    out = positions.copy()
    frames = np.arange(positions.shape[0])
    for j in range(N_JOINTS):
        ok = valid[:, j]
        if ok.all():
            continue
        if not ok.any():
            raise ValueError(
                f"joint {JOINT_NAMES[j]!r} is missing in every frame; a body cannot be built without "
                "it (supply at least one valid sample of each of the 9 joints)"
            )
        for axis in range(3):
            out[:, j, axis] = np.interp(frames, frames[ok], positions[ok, j, axis])
    return out


class ArrayHuman(HumanSource):
    """Replays a ``(T, 9, 3)`` world-frame skeleton array as a stream.

    Args:
        poses: ``(T, 9, 3)`` joint positions in metres, world frame, ``JOINT_NAMES`` order.
            NaN or infinite entries count as missing joints.
        rate_hz: frame rate of ``poses`` in Hz.
        mask: optional ``(T, 9)`` boolean mask, True where a joint was observed.
        loop: replay from the start after the last frame instead of holding it.

    Missing joints are interpolated in time for the true body (:meth:`pose`) and reported as
    invalid by :meth:`observe`.
    """

    def __init__(
        self,
        poses: npt.ArrayLike,
        rate_hz: float = SKELETON_RATE_HZ,
        mask: npt.ArrayLike | None = None,
        loop: bool = False,
    ) -> None:
        self._set_frames(poses, mask)
        positive(rate_hz, "rate_hz", "Hz")
        self.rate_hz = float(rate_hz)
        self.loop = bool(loop)

    def _set_frames(self, poses: npt.ArrayLike, mask: npt.ArrayLike | None) -> None:
        arr = check_positions(poses, "poses")
        if arr.ndim != 3 or arr.shape[0] < 1:
            raise ValueError(f"poses must have shape (T, 9, 3) with T >= 1; got {arr.shape}")
        valid = check_mask(mask, arr.shape[:2], "mask") & np.isfinite(arr).all(axis=-1)
        self._truth = fill_gaps(arr, valid)
        self._valid = valid
        self._truth.setflags(write=False)
        self._valid.setflags(write=False)
        # What observe() reports, masked once here rather than per camera frame.
        self._seen, self._seen_valid = masked_readonly(self._truth, self._valid)
        self._last_seen: tuple[int, HumanPose] | None = None  # observe()'s last frame

    def __setstate__(self, state: dict[str, object]) -> None:
        # A copy or unpickled source gets writeable arrays: make its frames read-only again,
        # and forget the cached pose (its arrays are copies too).
        self.__dict__.update(state)
        if "_seen" not in state:  # pickled before the observed frames were kept
            self._seen, self._seen_valid = masked_readonly(self._truth, self._valid)
        for frames in (self._truth, self._valid, self._seen, self._seen_valid):
            frames.setflags(write=False)
        self._last_seen = None

    @property
    def n_frames(self) -> int:
        return int(self._truth.shape[0])

    @property
    def frames(self) -> np.ndarray:
        """The complete ``(T, 9, 3)`` true frames (read-only)."""
        return self._truth

    @property
    def valid(self) -> np.ndarray:
        """The ``(T, 9)`` observed-joint mask (read-only)."""
        return self._valid

    @property
    def duration(self) -> float | None:
        return None if self.loop else (self.n_frames - 1) / self.rate_hz

    def reset(self, seed: int | None = None) -> None:
        """Array replay has no randomness; subclasses that generate frames override this."""

    def _index(self, k: int) -> int:
        if self.loop:
            return k % self.n_frames
        return min(max(k, 0), self.n_frames - 1)

    def keyframes(self, t: float) -> tuple[int, np.ndarray, np.ndarray, float] | None:
        s = max(t, 0.0) * self.rate_hz
        k = int(s)
        n = self._truth.shape[0]
        if self.loop:
            return k, self._truth[k % n], self._truth[(k + 1) % n], s - k
        if k + 1 < n:
            return k, self._truth[k], self._truth[k + 1], s - k
        return n - 1, self._truth[n - 1], self._truth[n - 1], 0.0

    def keyframe_table(self) -> tuple[np.ndarray, float, bool] | None:
        # Not for a subclass (or an instance) with a key-frame rule of its own.
        if getattr(self.keyframes, "__func__", None) is not ArrayHuman.keyframes:
            return None
        return self._truth, self.rate_hz, self.loop

    def positions_at(self, t: float) -> np.ndarray:
        # One compiled call (the env asks at every step); positions_at_reference is the numpy.
        t = float(t)
        if not math.isfinite(t):  # the compiled index would be garbage, not an error
            raise ValueError(f"t must be a finite time (s); got {t!r}")
        # The new array made here, not in the compiled call (numba's boxing of an array it
        # made costs a Python call to numba's unpickler, each time).
        out = np.empty((self._truth.shape[1], 3))
        _blend_frames(self._truth, t, self.rate_hz, self.loop, out)
        return out

    def positions_at_reference(self, t: float) -> np.ndarray:
        """:meth:`positions_at` in numpy."""
        s = max(t, 0.0) * self.rate_hz
        k = int(s)
        w = s - k
        a = self._truth[self._index(k)]
        b = self._truth[self._index(k + 1)]
        return a + w * (b - a)

    def pose(self, t: float) -> HumanPose:
        return HumanPose(self.positions_at(t), time=t)

    def frame_index(self, t: float) -> int:
        """Index of the latest frame captured at or before ``t`` (unwrapped)."""
        # The small epsilon keeps t = k / rate on frame k despite rounding.
        return max(math.floor(float(t) * self.rate_hz + 1e-9), 0)

    def observe(self, t: float) -> HumanPose:
        k = self.frame_index(t)
        last = self._last_seen
        if last is not None and last[0] == k:  # the same capture (poses are immutable)
            return last[1]
        i = self._index(k)
        pose = HumanPose.from_masked(self._seen[i], self._seen_valid[i], time=k / self.rate_hz)
        self._last_seen = (k, pose)
        return pose


@numba.njit(cache=True, nogil=True, inline="always")
def frame_pair(k, n, loop):  # pragma: no cover - compiled; ArrayHuman._index of k and k + 1
    """The indices of frames ``k`` and ``k + 1`` of ``n``: wrapped with ``loop``, else held at
    the ends (the compiled callers' copy of :meth:`ArrayHuman._index`)."""
    if loop:
        return k % n, (k + 1) % n
    return min(max(k, 0), n - 1), min(max(k + 1, 0), n - 1)


@numba.njit(cache=True, nogil=True)
def _blend_frames(frames, t, rate_hz, loop, out):  # pragma: no cover - compiled; ArrayHuman.positions_at_reference
    """The ``(9, 3)`` pose at ``t`` (s) between the two ``(T, 9, 3)`` frames around it, held at
    the ends (or wrapped, with ``loop``): ``a + w (b - a)``, into ``out``."""
    s = max(t, 0.0) * rate_hz
    k = int(s)
    w = s - k
    i, j = frame_pair(k, frames.shape[0], loop)
    for p in range(frames.shape[1]):
        for c in range(3):
            a = frames[i, p, c]
            out[p, c] = a + w * (frames[j, p, c] - a)
