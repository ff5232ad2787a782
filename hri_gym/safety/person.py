"""`PersonTracker`: the person as a safety controller may use them, from the camera frames."""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from hri_gym.geometry import SkeletonObstacle
from hri_gym.humans.prediction import PoseHistory, Predictor
from hri_gym.humans.skeleton import HumanPose
from hri_gym.safety.frames import FrameGate
from hri_gym.safety.reasons import HUMAN_STALE, NO_HUMAN_DATA, PREDICTION_STALE, PREDICTOR_FAILED
from hri_gym.validation import all_finite


class PersonTracker:
    """Camera frames in, a :class:`~hri_gym.geometry.SkeletonObstacle` and a reason not to
    trust it out.

    Each new frame goes through :class:`~hri_gym.safety.frames.FrameGate`; a trusted one
    becomes the obstacle: the current pose, and with a ``predictor`` also its forecast, the
    forecast's points with safe distance ``d_safe + k_sigma * sigma`` (thesis eq. 5.31). With
    ``use_zeta`` the obstacle carries the person's velocity (from the last two trusted frames
    and along the forecast).

    Args:
        d_safe_region: ``(3,)`` safe distance per region (m).
        predictor: forecasts the person; None keeps the current pose only.
        k_sigma: ``K_sigma`` of eq. 5.31.
        use_zeta: give the obstacle velocities.
        max_frame_age: a trusted frame older than this (s) is stale.
        max_jump, max_rejected_frames: see :class:`~hri_gym.safety.frames.FrameGate`.
    """

    def __init__(
        self, d_safe_region: npt.ArrayLike, predictor: Predictor | None = None,
        k_sigma: float = 0.0, use_zeta: bool = False, max_frame_age: float = 0.2,
        max_jump: float = 0.15, max_rejected_frames: int = 3,
    ) -> None:
        self.d_safe_region = np.asarray(d_safe_region, dtype=float)
        self.predictor = predictor
        self.k_sigma = float(k_sigma)
        self.use_zeta = bool(use_zeta)
        self.max_frame_age = float(max_frame_age)
        self.gate = FrameGate(max_jump, max_rejected_frames)
        self.history = PoseHistory(predictor.history_length) if predictor is not None else None
        self.reset()

    def reset(self) -> None:
        """Forget the person (a new episode)."""
        self.gate.reset()
        self.obstacle: SkeletonObstacle | None = None
        self._problem = NO_HUMAN_DATA
        self._previous: HumanPose | None = None  # the trusted frame before the last, for zeta
        self._prediction_made_at = -math.inf
        self._prediction_horizon = math.inf
        if self.history is not None:
            self.history.reset()

    def see(self, frame: HumanPose | None) -> None:
        """Take in a camera frame once (frames repeat between captures)."""
        verdict = self.gate.check(frame)
        if verdict is None:
            return
        if verdict:
            self._problem = verdict
            return
        assert frame is not None
        self._previous = None if self.gate.new_track else self.gate.accepted
        if self.gate.new_track and self.history is not None:  # no history across the jump
            self.history.reset()
        self.gate.accept(frame)
        self._build(frame)

    def reason(self, time: float) -> str:
        """Why the person cannot be trusted at ``time`` (s); "" when they can."""
        if self._problem:
            return self._problem
        age = time - self.gate.accepted_time
        if age > self.max_frame_age:
            return f"{HUMAN_STALE}: last frame {age:.3f} s old"
        if time - self._prediction_made_at > self._prediction_horizon:
            return PREDICTION_STALE
        return ""

    def freshness(self) -> tuple[float, float, float, float] | None:
        """What :meth:`reason` checks at a time ``t`` once a frame is trusted, for compiled
        code: ``(frame time, max_frame_age, prediction time, prediction horizon)``, stale where
        ``t - frame time > max_frame_age`` or ``t - prediction time > horizon``; None while the
        tracker has a reason not to trust the person whatever the time."""
        if self._problem:
            return None
        return (
            float(self.gate.accepted_time), self.max_frame_age, float(self._prediction_made_at),
            float(self._prediction_horizon),
        )

    def _build(self, frame: HumanPose) -> None:
        current = frame.positions
        velocity = None
        previous = self._previous
        if self.use_zeta and previous is not None and frame.time > previous.time:
            velocity = (current - previous.positions) / (frame.time - previous.time)
        poses, extra = current[None], None
        velocities = None if velocity is None else velocity[None]
        if self.predictor is not None and self.history is not None:
            self.history.push(frame)
            try:
                prediction = self.predictor.predict(self.history.array, self.history.mask, made_at=frame.time)
                mean = np.asarray(prediction.mean, dtype=float)
                sigma = np.asarray(prediction.point_sigma, dtype=float)
                n = len(mean)
                if mean.shape != (n, *current.shape) or sigma.shape != (n, current.shape[0]):
                    raise ValueError(f"the prediction's mean {mean.shape} and point sigma {sigma.shape} are not "
                                     f"(H, {current.shape[0]}, 3) and (H, {current.shape[0]})")
                if not (all_finite(mean) and all_finite(sigma)):
                    raise ValueError("the prediction is not finite")
            except Exception as err:  # any failure of the predictor must stop, not crash
                self._problem = f"{PREDICTOR_FAILED}: {err}"
                self.obstacle = None
                return
            poses, extra = np.empty((n + 1, *current.shape)), np.empty((n + 1, current.shape[0]))
            poses[0], poses[1:] = current, mean
            extra[0] = 0.0
            np.multiply(self.k_sigma, sigma, out=extra[1:])
            self._prediction_made_at = prediction.made_at
            self._prediction_horizon = prediction.horizon_s
            if velocities is not None:
                future = np.diff(poses, axis=0) * prediction.rate_hz
                velocities = np.concatenate((velocities, future))
        self.obstacle = SkeletonObstacle(
            poses, d_safe_region=self.d_safe_region, d_safe_joint=extra, velocities=velocities
        )
        self._problem = ""
