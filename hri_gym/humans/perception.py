"""Camera effects on a human stream: joint noise, lost joints, dropped frames, a covered camera."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from hri_gym.humans.skeleton import N_JOINTS, HumanPose
from hri_gym.humans.source import HumanSource


@dataclass(frozen=True)
class PerceptionModel:
    """What the camera does to the true stream.

    Attributes:
        noise_std: standard deviation (m) of independent Gaussian noise on each coordinate.
        joint_loss_rate: probability that a joint is missing in a frame (mask False).
        drop_rate: probability that a whole frame is not delivered (the consumer keeps the
            previous frame, whose ``time`` shows how stale it is).
        covered: ``(start, end)`` intervals in seconds during which the camera is covered:
            no joint is valid and ``camera_covered`` is True.
    """

    noise_std: float = 0.0
    joint_loss_rate: float = 0.0
    drop_rate: float = 0.0
    covered: tuple[tuple[float, float], ...] = ()

    def __post_init__(self) -> None:
        if not (math.isfinite(self.noise_std) and self.noise_std >= 0):
            raise ValueError(f"noise_std must be a finite number >= 0 (metres); got {self.noise_std!r}")
        for name in ("joint_loss_rate", "drop_rate"):
            value = getattr(self, name)
            if not (math.isfinite(value) and 0.0 <= value < 1.0):
                raise ValueError(f"{name} must be a probability in [0, 1); got {value!r}")
        intervals: list[tuple[float, float]] = []
        for item in self.covered:
            if len(item) != 2:
                raise ValueError(f"covered intervals must be (start, end) pairs in seconds; got {item!r}")
            start, end = float(item[0]), float(item[1])
            if not (math.isfinite(start) and math.isfinite(end) and end > start):
                raise ValueError(f"covered interval needs finite start < end; got {item!r}")
            intervals.append((start, end))
        object.__setattr__(self, "covered", tuple(intervals))

    def is_covered(self, t: float) -> bool:
        return any(start <= t < end for start, end in self.covered)


class PerceivedHuman(HumanSource):
    """Wraps a source so that :meth:`observe` shows camera effects; :meth:`pose` stays the truth.

    The effects are drawn per frame from ``(seed, frame index)``, so a seeded episode sees the
    same noise whatever the order of queries.
    """

    def __init__(
        self,
        source: HumanSource,
        model: PerceptionModel | None = None,
        *,
        noise_std: float = 0.0,
        joint_loss_rate: float = 0.0,
        drop_rate: float = 0.0,
        covered: Sequence[tuple[float, float]] = (),
    ) -> None:
        self.source = source
        self.model = model or PerceptionModel(
            noise_std, joint_loss_rate, drop_rate, tuple(tuple(c) for c in covered)  # type: ignore[misc]
        )
        self.rate_hz = source.rate_hz
        self._seed = 0

    @property
    def duration(self) -> float | None:
        return self.source.duration

    def reset(self, seed: int | None = None) -> None:
        self.source.reset(seed)
        self._seed = 0 if seed is None else int(seed)

    def pose(self, t: float) -> HumanPose:
        return self.source.pose(t)

    def positions_at(self, t: float) -> np.ndarray:
        return self.source.positions_at(t)

    def keyframes(self, t: float) -> tuple[int, np.ndarray, np.ndarray, float] | None:
        return self.source.keyframes(t)

    def _rng(self, k: int) -> np.random.Generator:
        # Keyed on the frame, so effects do not depend on how often observe() is called.
        return np.random.default_rng([self._seed & 0xFFFFFFFF, 0x5EED, k])

    def _delivered(self, k: int) -> bool:
        return k == 0 or self._rng(k).random() >= self.model.drop_rate

    def observe(self, t: float) -> HumanPose:
        k = max(math.floor(float(t) * self.rate_hz + 1e-9), 0)
        # Walk back to the latest delivered frame (frame 0 always arrives).
        while not self._delivered(k):
            k -= 1
        t_frame = k / self.rate_hz
        if self.model.is_covered(t_frame):
            return HumanPose(
                np.full((N_JOINTS, 3), np.nan),
                np.zeros(N_JOINTS, dtype=bool),
                time=t_frame,
                camera_covered=True,
            )
        frame = self.source.observe(t_frame)
        rng = self._rng(k)
        rng.random()  # the draw _delivered used
        positions = frame.positions + rng.normal(0.0, self.model.noise_std, (N_JOINTS, 3))
        lost = rng.random(N_JOINTS) < self.model.joint_loss_rate
        return HumanPose(positions, frame.valid & ~lost, time=frame.time, camera_covered=frame.camera_covered)
