"""The predictor interface: the `Prediction` value, the `Predictor` protocol and `PoseHistory`.

The safety filter keeps a :class:`PoseHistory` of the camera stream, calls
``predictor.predict(history.array, history.mask, made_at=history.last_time)`` once per new
camera frame (30 Hz) and uses the :class:`Prediction` until the next one: ``mean`` gives the
future poses, ``point_sigma`` the per-point uncertainty of thesis eq. 5.31,
``d_safe = d_safe_region + K_sigma * point_sigma``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from typing import NamedTuple, Protocol, runtime_checkable

import numpy as np
import numpy.typing as npt

from hri_gym.constants import SKELETON_RATE_HZ
from hri_gym.humans.prediction import kernels
from hri_gym.humans.skeleton import JOINT_NAMES, N_JOINTS, HumanPose, check_mask
from hri_gym.validation import all_finite, positive

__all__ = [
    "DEFAULT_HISTORY_LENGTH",
    "DEFAULT_HORIZON",
    "DEFAULT_RATE_HZ",
    "PoseHistory",
    "Prediction",
    "Predictor",
    "PreparedHistory",
    "prepare_history",
]

#: Frames of history a predictor sees (the thesis: 50 frames, about 1.67 s at 30 Hz).
DEFAULT_HISTORY_LENGTH = 50
#: Frames a predictor forecasts (the thesis: 50 frames, about 1.67 s at 30 Hz).
DEFAULT_HORIZON = 50
#: Camera stream rate, Hz: :data:`hri_gym.constants.SKELETON_RATE_HZ` (the old name).
DEFAULT_RATE_HZ = SKELETON_RATE_HZ


def _check_rate(rate_hz: float, name: str = "rate_hz") -> float:
    return positive(rate_hz, name, "Hz")


def _check_count(value: int, name: str, minimum: int = 1) -> int:
    if isinstance(value, bool) or int(value) != value or int(value) < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}; got {value!r}")
    return int(value)


def _readonly_copy(value: npt.ArrayLike) -> np.ndarray:
    arr = np.array(value, dtype=float)  # always a copy
    arr.setflags(write=False)
    return arr


# --------------------------------------------------------------------------------------------
# The forecast
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Prediction:
    """A forecast of the next ``H`` camera frames of one person.

    Attributes:
        mean: ``(H, 9, 3)`` predicted joint positions in the world frame, metres,
            ``JOINT_NAMES`` order. Frame ``k`` is ``k + 1`` frames after the last observed one.
        sigma: ``(H, 9, 3)`` per-axis standard deviation of each predicted coordinate, metres
            (finite, >= 0; all zero for a predictor without an uncertainty model).
        rate_hz: frame rate of the forecast, Hz.
        made_at: capture time (s) of the last observed frame the forecast was made from.

    Both arrays are stored as read-only copies.

    Raises:
        ValueError: on a wrong shape, a non-finite entry, a negative sigma, or a bad
            ``rate_hz`` / ``made_at``.
    """

    mean: np.ndarray
    sigma: np.ndarray
    rate_hz: float = DEFAULT_RATE_HZ
    made_at: float = 0.0

    def __post_init__(self) -> None:
        mean = _readonly_copy(self.mean)
        sigma = _readonly_copy(self.sigma)
        if mean.ndim != 3 or mean.shape[1:] != (N_JOINTS, 3) or mean.shape[0] < 1:
            raise ValueError(
                f"Prediction.mean must have shape (H, {N_JOINTS}, 3) with H >= 1 frames; "
                f"got {mean.shape}"
            )
        if sigma.shape != mean.shape:
            raise ValueError(
                f"Prediction.sigma must have the shape of mean {mean.shape}; got {sigma.shape}"
            )
        if not all_finite(mean):
            k, j = np.argwhere(~np.isfinite(mean).all(axis=-1))[0]
            raise ValueError(
                f"Prediction.mean must be finite; frame {k}, joint {JOINT_NAMES[j]!r} is not"
            )
        if not all_finite(sigma, nonnegative=True):
            raise ValueError("Prediction.sigma must be finite and >= 0 (metres)")
        made_at = float(self.made_at)
        if not math.isfinite(made_at):
            raise ValueError(f"Prediction.made_at must be a finite time (s); got {self.made_at!r}")
        object.__setattr__(self, "mean", mean)
        object.__setattr__(self, "sigma", sigma)
        object.__setattr__(self, "rate_hz", _check_rate(self.rate_hz, "Prediction.rate_hz"))
        object.__setattr__(self, "made_at", made_at)

    @property
    def horizon(self) -> int:
        """Number of forecast frames ``H``."""
        return int(self.mean.shape[0])

    @property
    def horizon_s(self) -> float:
        """Seconds from ``made_at`` to the last forecast frame, ``H / rate_hz``."""
        return self.horizon / self.rate_hz

    @cached_property
    def times(self) -> np.ndarray:
        """``(H,)`` absolute times (s) of the forecast frames, ``made_at + (k + 1) / rate_hz``."""
        t = self.made_at + np.arange(1, self.horizon + 1) / self.rate_hz
        t.setflags(write=False)
        return t

    @cached_property
    def point_sigma(self) -> np.ndarray:
        """``(H, 9)`` Euclidean norm of the per-axis sigma of each point, metres.

        The ``sigma`` of thesis eq. 5.31: ``d_safe = d_safe_region + K_sigma * point_sigma``.
        One compiled pass (:meth:`point_sigma_reference` is the numpy version).
        """
        s = np.empty(self.sigma.shape[:2])
        kernels.point_norms(self.sigma, s)
        s.setflags(write=False)
        return s

    def point_sigma_reference(self) -> np.ndarray:
        """:attr:`point_sigma` in numpy: ``sqrt((x^2 + z^2) + y^2)``, the order in which
        ``np.einsum("hjc,hjc->hj", sigma, sigma)`` sums the three on x86-64 (the tests hold
        the two to 1 ulp, to the bit where numpy sums so)."""
        x, y, z = self.sigma[..., 0], self.sigma[..., 1], self.sigma[..., 2]
        return np.sqrt((x * x + z * z) + y * y)


# --------------------------------------------------------------------------------------------
# The predictor protocol and its input checks
# --------------------------------------------------------------------------------------------


@runtime_checkable
class Predictor(Protocol):
    """Anything that forecasts a person's next poses from the recent camera stream.

    Attributes:
        history_length: frames of history :meth:`predict` takes (50).
        horizon: frames it forecasts (50).
        rate_hz: the stream and forecast frame rate, Hz (30.0).

    ``isinstance(obj, Predictor)`` checks only that these names exist, not their types.
    """

    history_length: int
    horizon: int
    rate_hz: float

    def predict(
        self,
        history: npt.ArrayLike,
        mask: npt.ArrayLike | None = None,
        *,
        made_at: float = 0.0,
    ) -> Prediction:
        """Forecast the next :attr:`horizon` frames.

        Args:
            history: ``(history_length, 9, 3)`` the last camera frames at :attr:`rate_hz`, world
                frame, metres, oldest first (:attr:`PoseHistory.array`).
            mask: optional ``(history_length, 9)`` bool, True where a joint was observed
                (None: all observed). Entries of unobserved joints are ignored (may be NaN).
            made_at: capture time (s) of the last history frame, copied into the result.

        Returns:
            A :class:`Prediction` of ``horizon`` frames at ``rate_hz``.

        Raises:
            ValueError: on a wrong shape, a non-finite entry where the mask says valid, a joint
                never valid in the window, or a non-finite ``made_at``.
        """
        ...


class PreparedHistory(NamedTuple):
    """A checked history with its gaps filled (:func:`prepare_history`)."""

    #: ``(L, 9, 3)`` float positions; an unobserved entry holds the joint's last observed
    #: value before it (its first observed value, before the first observation).
    positions: np.ndarray
    #: ``(L, 9)`` bool, True where the joint was observed.
    mask: np.ndarray
    #: ``(9,)`` int, frame index of each joint's last observation.
    last_valid: np.ndarray


def prepare_history(
    history: npt.ArrayLike, mask: npt.ArrayLike | None, length: int
) -> PreparedHistory:
    """Check a predictor's input and fill its unobserved entries (shared by all predictors).

    Args:
        history: ``(length, 9, 3)`` world-frame positions, oldest first.
        mask: ``(length, 9)`` bool valid mask, or None for all valid.
        length: the predictor's ``history_length``.

    Raises:
        ValueError: with a message naming the problem: wrong shape or dtype, a NaN or infinite
            entry marked valid, a joint with no valid frame in the window.
    """
    try:
        arr = np.asarray(history, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(
            f"history must be a numeric array of shape ({length}, 9, 3): {exc}"
        ) from None
    if arr.shape != (length, N_JOINTS, 3):
        raise ValueError(
            f"history must have shape ({length}, {N_JOINTS}, 3) (the last {length} frames, oldest "
            f"first, joints in the order {JOINT_NAMES}); got {arr.shape}"
        )
    valid = check_mask(mask, (length, N_JOINTS), "history mask")
    # The checks in one compiled pass (kernels.history_status); the messages in numpy.
    status = kernels.history_status(arr, valid)
    if status == kernels.HISTORY_BAD_ENTRY:
        bad = valid & ~np.isfinite(arr).all(axis=-1)
        k, j = np.argwhere(bad)[0]
        raise ValueError(
            f"history has a NaN or infinite position marked valid ({int(bad.sum())} entries, the "
            f"first at frame {k}, joint {JOINT_NAMES[j]!r}); mark missing joints False in the mask"
        )
    if status == kernels.HISTORY_UNSEEN_JOINT:
        names = ", ".join(repr(JOINT_NAMES[j]) for j in np.flatnonzero(~valid.any(axis=0)))
        raise ValueError(
            f"joint(s) {names} never valid in the {length}-frame history window; a forecast needs "
            "at least one observation of every joint"
        )
    if status == kernels.HISTORY_COMPLETE:
        return PreparedHistory(arr.copy(), valid, np.full(N_JOINTS, length - 1))
    frames = np.arange(length)[:, None]
    # Index of the last observation at or before each frame (-1 before the first one) ...
    last = np.maximum.accumulate(np.where(valid, frames, -1), axis=0)
    # ... and the first observation for the frames before it.
    src = np.where(last < 0, valid.argmax(axis=0)[None, :], last)
    filled = arr[src, np.arange(N_JOINTS)[None, :]]
    return PreparedHistory(filled, valid, last[-1].copy())


# --------------------------------------------------------------------------------------------
# The stream buffer
# --------------------------------------------------------------------------------------------


class PoseHistory:
    """The last ``length`` camera frames of a stream, on the stream's uniform clock.

    :meth:`push` each frame the camera delivers (pushing the same frame again, or an older one,
    is ignored, so the filter may push ``source.observe(t)`` at every control tick). Slot ``i``
    of :attr:`array` / :attr:`mask` is ``length - 1 - i`` frames before :attr:`last_time`:

    * a joint missing in a frame (or every joint, when the camera is covered) keeps its last
      observed position, with mask False; a joint not yet observed at all is NaN, mask False;
    * a frame that arrives more than one period after the previous one (dropped frames) first
      fills the skipped slots as all-missing frames, so the slots stay ``1 / rate_hz`` apart;
    * at start-up every slot is padded with the first frame (mask True for its valid joints),
      so a predictor can run from the first frame; :attr:`n_real` counts the slots filled
      since then.

    Args:
        length: number of frames kept (a predictor's ``history_length``).
        rate_hz: the stream rate, Hz (used to detect skipped frames).
    """

    def __init__(
        self, length: int = DEFAULT_HISTORY_LENGTH, rate_hz: float = DEFAULT_RATE_HZ
    ) -> None:
        self.length = _check_count(length, "length")
        self.rate_hz = _check_rate(rate_hz)
        # Each frame is written to slot i and i + length, so buf[head : head + length] is always
        # the window in time order, without a copy (a "double" ring buffer).
        self._pos = np.full((2 * self.length, N_JOINTS, 3), np.nan)
        self._valid = np.zeros((2 * self.length, N_JOINTS), dtype=bool)
        self._head = 0  # slot of the oldest frame
        self._last = np.full((N_JOINTS, 3), np.nan)  # last observed position of each joint
        self._last_time: float | None = None
        self._n_real = 0

    def reset(self) -> None:
        """Forget every frame."""
        self._pos.fill(np.nan)
        self._valid.fill(False)
        self._head = 0
        self._last.fill(np.nan)
        self._last_time = None
        self._n_real = 0

    @property
    def last_time(self) -> float | None:
        """Capture time (s) of the newest frame, None before the first push."""
        return self._last_time

    @property
    def n_real(self) -> int:
        """Slots filled since the first frame (at most ``length``); 0 before the first push."""
        return self._n_real

    @property
    def array(self) -> np.ndarray:
        """``(length, 9, 3)`` positions, oldest first (a copy)."""
        return self._pos[self._head : self._head + self.length].copy()

    @property
    def mask(self) -> np.ndarray:
        """``(length, 9)`` bool, True where the joint was observed in that frame (a copy)."""
        return self._valid[self._head : self._head + self.length].copy()

    def _write(self, valid: np.ndarray) -> None:
        """Append one frame holding ``self._last`` with mask ``valid`` (drops the oldest)."""
        n = self.length
        i = self._head
        self._pos[i] = self._last
        self._pos[i + n] = self._last
        self._valid[i] = valid
        self._valid[i + n] = valid
        self._head = (i + 1) % n

    def push(self, pose: HumanPose) -> bool:
        """Add a camera frame; returns False (and changes nothing) when it is not newer.

        Args:
            pose: the frame; its ``time`` is the capture time. A frame with
                ``camera_covered`` counts as all joints missing.
        """
        t = float(pose.time)
        if self._last_time is not None and not t > self._last_time:
            return False
        valid = np.zeros(N_JOINTS, dtype=bool) if pose.camera_covered else pose.valid
        if self._last_time is None:
            self._last[valid] = pose.positions[valid]
            self._pos[:] = self._last
            self._valid[:] = valid
            self._head = 0
            self._n_real = 1
        else:
            steps = max(round((t - self._last_time) * self.rate_hz), 1)
            if steps > 1:
                missing = np.zeros(N_JOINTS, dtype=bool)
                for _ in range(min(steps - 1, self.length - 1)):
                    self._write(missing)  # skipped frames: all joints missing
            np.copyto(self._last, pose.positions, where=valid[:, None])  # the observed joints
            self._write(valid)
            self._n_real = min(self._n_real + steps, self.length)
        self._last_time = t
        return True
