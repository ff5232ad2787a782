"""Camera effects on a human stream: joint noise, depth noise, latency, lost joints, dropped
frames, a covered camera; and the calibration measured on real footage (:func:`calibrated`).
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache
from importlib import resources
from typing import Any

import numpy as np

from hri_gym.humans.skeleton import N_JOINTS, HumanPose
from hri_gym.humans.source import ArrayHuman, HumanSource


@dataclass(frozen=True)
class PerceptionModel:
    """What the camera does to the true stream.

    Attributes:
        noise_std: standard deviation (m) of independent Gaussian noise on each coordinate of
            each joint (the detector's landmark jitter).
        joint_loss_rate: probability that a joint is missing in a frame (mask False).
        drop_rate: probability that a whole frame is not delivered (the consumer keeps the
            previous frame, whose ``time`` shows how stale it is).
        covered: ``(start, end)`` intervals in seconds during which the camera is covered:
            no joint is valid and ``camera_covered`` is True.
        latency: seconds from capture to skeleton: at ``t`` the consumer gets the latest frame
            captured at or before ``t - latency`` (its ``time`` is the capture time). The envs
            read the camera on its 30 Hz grid, so a latency between grid points acts as the next
            one up.
        depth_rms_1m: RMS depth error (m) at 1 m of a stereo depth camera; it grows with the
            square of the distance (Intel's D4xx model, ``RMS(Z) = depth_rms_1m * Z^2``). Each
            frame the whole skeleton moves by one draw along the ray from ``camera_position`` to
            the torso (the live pipeline places the skeleton by one anchor's depth).
        anchor_std: std (m) per axis across the ray of the whole skeleton's lateral shift (the
            anchor joint's image jitter, in metres at the person).
        camera_position: ``(3,)`` world position (m) of the camera for the two terms above.
    """

    noise_std: float = 0.0
    joint_loss_rate: float = 0.0
    drop_rate: float = 0.0
    covered: tuple[tuple[float, float], ...] = ()
    latency: float = 0.0
    depth_rms_1m: float = 0.0
    anchor_std: float = 0.0
    camera_position: tuple[float, float, float] = (0.0, 0.0, 0.5)

    def __post_init__(self) -> None:
        for name, unit in (("noise_std", "metres"), ("latency", "seconds"), ("depth_rms_1m", "metres"),
                           ("anchor_std", "metres")):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be a finite number >= 0 ({unit}); got {value!r}")
        cam = tuple(float(c) for c in self.camera_position)
        if len(cam) != 3 or not all(math.isfinite(c) for c in cam):
            raise ValueError(f"camera_position must be 3 finite coordinates (m); got {self.camera_position!r}")
        object.__setattr__(self, "camera_position", cam)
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

    def scaled(self, noise: float = 1.0) -> PerceptionModel:
        """This model with every noise term (landmark, depth, anchor) times ``noise``."""
        if not (math.isfinite(noise) and noise >= 0):
            raise ValueError(f"noise scale must be a finite number >= 0; got {noise!r}")
        return dataclasses.replace(
            self, noise_std=self.noise_std * noise, depth_rms_1m=self.depth_rms_1m * noise,
            anchor_std=self.anchor_std * noise,
        )

    def offset_std(self, distance: float) -> tuple[float, float]:
        """``(along, across)``: std (m) of the whole-skeleton shift along the camera ray and per
        axis across it, for a person ``distance`` m from the camera."""
        return self.depth_rms_1m * distance**2, self.anchor_std


#: The calibration file (written by ``python -m benchmarks.calibrate_perception``).
CALIBRATION_FILE = "data/perception.json"
#: Fields of the file that are :class:`PerceptionModel` fields.
_MODEL_FIELDS = ("noise_std", "joint_loss_rate", "drop_rate", "latency", "depth_rms_1m", "anchor_std")


@lru_cache(maxsize=1)
def calibration() -> dict[str, Any]:
    """The measured calibration (``hri_gym/data/perception.json``: values and how they were
    measured; see ``benchmarks/calibrate_perception.py``)."""
    text = resources.files("hri_gym").joinpath(CALIBRATION_FILE).read_text()
    data: dict[str, Any] = json.loads(text)
    missing = [k for k in _MODEL_FIELDS if k not in data]
    if missing:
        raise ValueError(f"hri_gym/{CALIBRATION_FILE} lacks {missing}; rerun python -m benchmarks.calibrate_perception")
    return data


def calibrated(camera_position: Sequence[float] = (0.0, 0.0, 0.5), **overrides: Any) -> PerceptionModel:
    """The perception model measured on real footage (:func:`calibration`), camera at
    ``camera_position`` (default: 1.3 m above a floor 0.8 m below the robot base, the envs'
    table, at the base's xy: the live pipeline's default pose), with ``overrides`` of any field."""
    cal = calibration()
    fields: dict[str, Any] = {k: float(cal[k]) for k in _MODEL_FIELDS}
    fields["camera_position"] = tuple(float(c) for c in camera_position)
    fields.update(overrides)
    return PerceptionModel(**fields)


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
        # observe() is a function of the capture index for a replayed source: keep the last.
        self._replayed = isinstance(source, ArrayHuman)
        self._last_seen: tuple[int, HumanPose] | None = None

    @property
    def duration(self) -> float | None:
        return self.source.duration

    def reset(self, seed: int | None = None) -> None:
        self.source.reset(seed)
        self._seed = 0 if seed is None else int(seed)
        self._last_seen = None

    def pose(self, t: float) -> HumanPose:
        return self.source.pose(t)

    def positions_at(self, t: float) -> np.ndarray:
        return self.source.positions_at(t)

    def keyframes(self, t: float) -> tuple[int, np.ndarray, np.ndarray, float] | None:
        return self.source.keyframes(t)

    def keyframe_table(self) -> tuple[np.ndarray, float, bool] | None:
        # The source's, while keyframes() is the source's too (not overridden here).
        if getattr(self.keyframes, "__func__", None) is not PerceivedHuman.keyframes:
            return None
        return self.source.keyframe_table()

    def _rng(self, k: int) -> np.random.Generator:
        # Keyed on the frame, so effects do not depend on how often observe() is called.
        return np.random.default_rng([self._seed & 0xFFFFFFFF, 0x5EED, k])

    def _offset(self, frame: HumanPose, rng: np.random.Generator) -> np.ndarray:
        """``(3,)`` the frame's whole-skeleton shift from depth and anchor-pixel noise (m)."""
        m = self.model
        if m.depth_rms_1m == 0 and m.anchor_std == 0:
            return np.zeros(3)
        seen = frame.positions[frame.valid]
        if not len(seen):
            return np.zeros(3)
        ray = seen.mean(axis=0) - np.asarray(m.camera_position)
        dist = float(np.linalg.norm(ray))
        if dist < 1e-6:
            return np.zeros(3)
        along, across = m.offset_std(dist)
        u = ray / dist
        shift = rng.normal(0.0, across, 3)
        shift -= u * float(shift @ u)  # across the ray only
        return shift + u * rng.normal(0.0, along)

    def _delivered(self, k: int) -> bool:
        return k == 0 or self._rng(k).random() >= self.model.drop_rate

    def observe(self, t: float) -> HumanPose:
        k = max(math.floor((float(t) - self.model.latency) * self.rate_hz + 1e-9), 0)
        last = self._last_seen
        if last is not None and last[0] == k:
            return last[1]
        pose = self._observe_capture(k)
        if self._replayed:
            self._last_seen = (k, pose)
        return pose

    def _observe_capture(self, k: int) -> HumanPose:
        """What the camera delivers at capture ``k`` (the latest delivered frame)."""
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
        positions = positions + self._offset(frame, rng)
        return HumanPose(positions, frame.valid & ~lost, time=frame.time, camera_covered=frame.camera_covered)
