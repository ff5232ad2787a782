"""`FrameGate`: which camera frames of the person a safety component may trust (thesis 3.5)."""

from __future__ import annotations

import math

import numpy as np

from hri_gym.humans.skeleton import JOINT_NAMES, HumanPose
from hri_gym.safety import plausibility
from hri_gym.safety.reasons import CAMERA_COVERED, HUMAN_IMPLAUSIBLE, HUMAN_JOINTS_MISSING


def _mean_distance(here: list[list[float]], there: list[list[float]]) -> float:
    """The mean distance (m) between two skeletons' 9 joints (a ``HumanPose`` has 9), in plain
    floats (on (9, 3) arrays numpy's calls cost more than the arithmetic) with numpy's rounding:
    ``np.linalg.norm(here - there, axis=1).mean()``, whose sum of 9 values is pairwise (eight
    partial sums, then the ninth value)."""
    d = []
    for (ax, ay, az), (bx, by, bz) in zip(here, there, strict=True):
        dx, dy, dz = ax - bx, ay - by, az - bz
        d.append(math.sqrt((dx * dx + dy * dy) + dz * dz))
    return ((((d[0] + d[1]) + (d[2] + d[3])) + ((d[4] + d[5]) + (d[6] + d[7]))) + d[8]) / 9


class FrameGate:
    """Looks at each camera frame once and says whether to trust it.

    A covered camera, a lost joint, or a jump of the whole skeleton by more than ``max_jump``
    (m, mean over the joints) since the last trusted frame are distrusted; after
    ``max_rejected_frames`` jumps in a row the next frame is taken as a new track (a person
    re-detected elsewhere, not a glitch) and :attr:`new_track` says so. Every frame, a new
    track's first included, must also be a possible human body
    (:func:`hri_gym.safety.plausibility.implausibility`: limb lengths, workspace, joint speed).

    Attributes:
        accepted: the last trusted frame (None before the first).
        accepted_time: its capture time (s).
        new_track: the frame :meth:`check` just passed starts a new track.
    """

    def __init__(self, max_jump: float = 0.15, max_rejected_frames: int = 3) -> None:
        self.max_jump = float(max_jump)
        self.max_rejected_frames = int(max_rejected_frames)
        self.reset()

    def reset(self) -> None:
        self._frame_time: float | None = None  # capture time of the last frame looked at
        self._rejected = 0
        self.accepted: HumanPose | None = None
        self.accepted_time = -math.inf
        self.new_track = False

    def check(self, frame: HumanPose | None) -> str | None:
        """None: nothing new (no frame, or the one already looked at); ``""``: trust it (then
        call :meth:`accept`); else the reason not to, e.g. ``"camera_covered"``."""
        if frame is None or frame.time == self._frame_time:
            return None
        self._frame_time = frame.time
        self.new_track = False
        if frame.camera_covered:
            return CAMERA_COVERED
        if not frame.valid.all():
            lost = [JOINT_NAMES[j] for j in np.flatnonzero(~frame.valid)]
            return f"{HUMAN_JOINTS_MISSING}: {', '.join(lost)}"
        if self.accepted is not None:
            jump = _mean_distance(frame.positions.tolist(), self.accepted.positions.tolist())
            if jump > self.max_jump:
                self._rejected += 1
                if self._rejected <= self.max_rejected_frames:
                    return f"{HUMAN_IMPLAUSIBLE}: joints moved {jump:.2f} m on average in one frame"
                self.new_track = True
        # A possible body only; a new track is judged without the frame it broke from.
        previous = None if self.new_track or self.accepted is None else self.accepted
        problem = plausibility.implausibility(
            frame.positions, None if previous is None else previous.positions,
            math.inf if previous is None else frame.time - previous.time)
        if problem:
            self.new_track = False
            return problem
        self._rejected = 0
        return ""

    def accept(self, frame: HumanPose) -> None:
        """Trust ``frame``: jumps are measured from it from now on."""
        self.accepted, self.accepted_time = frame, frame.time
