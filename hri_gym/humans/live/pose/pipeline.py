"""A frame source, a detector and a builder joined: :class:`LivePipeline`."""

from __future__ import annotations

import time
from collections import Counter
from dataclasses import dataclass, field

from hri_gym.humans.live.camera import (
    DEFAULT_CAMERA_POSE,
    CameraFrame,
    CameraPose,
    FrameSource,
)
from hri_gym.humans.live.pose.builder import PoseConfig, SkeletonBuilder, SkeletonFrame
from hri_gym.humans.live.pose.detectors import MediaPipePose, PoseDetector

# --------------------------------------------------------------------------------------------
# The pipeline
# --------------------------------------------------------------------------------------------


@dataclass
class StageTimes:
    """Seconds spent per stage, summed over the frames processed."""

    read: float = 0.0
    detect: float = 0.0
    build: float = 0.0
    frames: int = 0
    per_frame: list[tuple[float, float, float]] = field(default_factory=list)


class LivePipeline:
    """Camera -> detector -> :class:`SkeletonBuilder`.

    Args:
        camera: the frame source.
        detector: finds the landmarks (default: :class:`MediaPipePose`).
        camera_pose: the camera's pose in the world frame (default
            :data:`~hri_gym.humans.live.camera.DEFAULT_CAMERA_POSE`).
        config: the checks' settings.
        keep_timings: record each frame's stage times in :attr:`times.per_frame`.
    """

    def __init__(
        self,
        camera: FrameSource,
        detector: PoseDetector | None = None,
        camera_pose: CameraPose | None = None,
        config: PoseConfig | None = None,
        keep_timings: bool = False,
    ) -> None:
        self.camera = camera
        self.detector = detector if detector is not None else MediaPipePose()
        self.builder = SkeletonBuilder(camera.intrinsics, camera_pose or DEFAULT_CAMERA_POSE, config)
        self.times = StageTimes()
        self.keep_timings = keep_timings
        self.last_image: CameraFrame | None = None

    @property
    def counts(self) -> Counter[str]:
        return self.builder.counts

    def process(self, frame: CameraFrame) -> SkeletonFrame:
        """Detect and build one frame's skeleton."""
        t0 = time.perf_counter()
        landmarks = self.detector.detect(frame.color, frame.time)
        t1 = time.perf_counter()
        out = self.builder.build(landmarks, frame.depth, frame.time)
        t2 = time.perf_counter()
        self.times.detect += t1 - t0
        self.times.build += t2 - t1
        self.times.frames += 1
        self.last_image = frame
        return out

    def step(self, timeout_s: float = 1.0) -> SkeletonFrame | None:
        """Read and process the next frame; None when the source gave none (end or timeout)."""
        t0 = time.perf_counter()
        frame = self.camera.read(timeout_s)
        read = time.perf_counter() - t0
        self.times.read += read
        if frame is None:
            return None
        d0, b0 = self.times.detect, self.times.build
        out = self.process(frame)
        if self.keep_timings:
            self.times.per_frame.append((read, self.times.detect - d0, self.times.build - b0))
        return out

    def reset(self) -> None:
        """Start again: the recording from its first frame, a new track, zero counts."""
        self.camera.restart()
        self.detector.reset()
        self.builder.reset()
        self.times = StageTimes()

    def close(self) -> None:
        self.camera.close()
        self.detector.close()
