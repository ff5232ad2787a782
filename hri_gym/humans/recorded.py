"""`RecordedHuman`: a recorded clip replayed as a person standing in front of the robot."""

from __future__ import annotations

import math
import os
from collections.abc import Sequence

import numpy as np

from hri_gym.humans.datasets import Recording, load_clip
from hri_gym.humans.skeleton import L_SHOULDER, R_SHOULDER, TORSO
from hri_gym.humans.source import ArrayHuman

#: Torso height (m above the floor) given to Bütepage clips, whose sensor frame has no floor.
#: Their torso point (the tracker's spine joint) lies a median 0.17 m below the shoulder
#: midpoint, so 1.15 m puts the shoulders near 1.32 m and the head centre near 1.53 m: an adult
#: of about 1.65-1.70 m standing relaxed.
DEFAULT_TORSO_HEIGHT = 1.15


def facing_yaw(positions: np.ndarray, valid: np.ndarray) -> float:
    """Yaw (rad, from +x about z) of the direction a recorded person faces on average.

    The facing direction is ``f = l x z`` for the mean shoulder line ``l`` (right shoulder to left
    shoulder) over the frames where both shoulders are valid: a person facing ``f`` with up ``z``
    has their left at ``z x f``, i.e. along ``l``.

    Args:
        positions: ``(T, 9, 3)`` joint positions, metres, z up.
        valid: ``(T, 9)`` bool mask.

    Raises:
        ValueError: when no frame has both shoulders, or the shoulder line is vertical.
    """
    both = valid[:, L_SHOULDER] & valid[:, R_SHOULDER]
    if not both.any():
        raise ValueError("cannot find the facing direction: no frame has both shoulders valid")
    line = (positions[both, L_SHOULDER] - positions[both, R_SHOULDER]).mean(axis=0)
    fx, fy = line[1], -line[0]  # (l x z) = (l_y, -l_x, 0)
    if math.hypot(fx, fy) < 1e-9:
        raise ValueError("cannot find the facing direction: the mean shoulder line is vertical")
    return math.atan2(fy, fx)


class RecordedHuman(ArrayHuman):
    """A recorded clip replayed at 30 Hz as a person standing in front of the robot.

    The world frame is the robot's (DESIGN.md): base at the origin on the floor, z up, x towards
    the human's usual side. The clip is placed by a rotation about z and a translation:

    * the mean shoulder line is turned so the person faces ``facing`` (default: towards the robot
      base, which from the default ``position = (1.2, 0)`` is -x); their left is then
      ``z x facing`` (-y for a person facing -x);
    * the median torso xy is moved to ``position``;
    * heights: the median torso is set ``torso_height`` above the floor at ``floor_z``
      (default :data:`DEFAULT_TORSO_HEIGHT`, 1.15 m, for every data set). Bütepage clips have no
      floor at all, and the Vicon lab's origin is not the floor either: its head trackers (on
      top of the head) sit a median 0.75-0.94 m and the hip trackers 0.10-0.28 m above it, about
      0.9 m lower than for a standing adult (it looks like a table top). Pass
      ``torso_height=None`` to keep a clip's recorded z.

    Missing joints of the recording stay invalid in :meth:`observe`; :meth:`pose` interpolates
    them in time (see :class:`ArrayHuman`).

    Args:
        clip: a clip name (``"buetepage/waving/pair_1_rec_0_user_1"``, ``"thumm/ObjectInspection/3"``)
            or a :class:`Recording`.
        data_dir: data root for clip names (default: see :func:`hri_gym.humans.datasets.data_root`).
        position: ``(x, y)`` world position of the median torso, metres.
        facing: where the person faces: None (towards the robot base at the world origin: -x
            from the default position, and -x too when ``position`` is the origin), a yaw angle
            in radians from +x, or an ``(x, y)`` direction.
        torso_height: median torso height above the floor in metres, or None to keep the
            recorded z.
        floor_z: world height of the floor the person stands on (m); the envs mount the robot
            on a table, so their floor is below the robot's base.
        start: seconds into the clip where the replay begins.
        duration: seconds of the clip to replay (None: to its end).
        loop: replay from ``start`` again after the last frame instead of holding it.

    Attributes:
        recording: the full recording as loaded (recording frame, before cropping).
        yaw: rotation applied about z, radians.
        offset: ``(3,)`` translation applied after the rotation, metres.
    """

    def __init__(
        self,
        clip: str | Recording,
        data_dir: str | os.PathLike[str] | None = None,
        position: Sequence[float] = (1.2, 0.0),
        facing: float | Sequence[float] | None = None,
        torso_height: float | None = DEFAULT_TORSO_HEIGHT,
        start: float = 0.0,
        duration: float | None = None,
        loop: bool = False,
        floor_z: float = 0.0,
    ) -> None:
        rec = clip if isinstance(clip, Recording) else load_clip(clip, root=data_dir)
        self.recording = rec
        self.clip = rec.name
        pos, valid = _crop(rec, start, duration)
        if len(position) != 2 or not all(math.isfinite(float(v)) for v in position):
            raise ValueError(f"position must be a finite (x, y) pair; got {position!r}")
        target_xy = np.asarray(position, dtype=float)
        target_yaw = _target_yaw(facing, target_xy)

        torso_ok = valid[:, TORSO]
        if not torso_ok.any():
            raise ValueError(
                f"{rec.name}: the torso is missing in every frame of the replayed span"
            )
        yaw = target_yaw - facing_yaw(pos, valid)
        c, s = math.cos(yaw), math.sin(yaw)
        rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        rotated = pos @ rot.T
        # Per-axis median of the torso after the rotation (a median does not commute with it).
        torso = np.median(rotated[torso_ok, TORSO], axis=0)
        if not math.isfinite(float(floor_z)):
            raise ValueError(f"floor_z must be a finite height in metres; got {floor_z!r}")
        z = torso[2] if torso_height is None else float(floor_z) + float(torso_height)
        offset = np.array([target_xy[0], target_xy[1], z]) - torso
        placed = rotated + offset
        self.yaw = float(yaw)
        self.offset = offset
        self.offset.setflags(write=False)
        try:
            super().__init__(placed, rate_hz=rec.rate_hz, mask=valid, loop=loop)
        except ValueError as exc:
            raise ValueError(f"{rec.name}: {exc}") from exc

    @classmethod
    def from_recording(
        cls,
        rec: Recording,
        position: Sequence[float] = (1.2, 0.0),
        facing: float | Sequence[float] | None = None,
        torso_height: float | None = DEFAULT_TORSO_HEIGHT,
        start: float = 0.0,
        duration: float | None = None,
        loop: bool = False,
        floor_z: float = 0.0,
    ) -> RecordedHuman:
        """Place an already loaded :class:`Recording` (same placement as the constructor)."""
        return cls(
            rec,
            position=position,
            facing=facing,
            torso_height=torso_height,
            start=start,
            duration=duration,
            loop=loop,
            floor_z=floor_z,
        )


def _crop(rec: Recording, start: float, duration: float | None) -> tuple[np.ndarray, np.ndarray]:
    if not (math.isfinite(start) and 0.0 <= start <= rec.duration + 1e-9):
        raise ValueError(
            f"{rec.name}: start must lie in [0, {rec.duration:.3f}] s (the clip's length); "
            f"got {start!r}"
        )
    first = round(start * rec.rate_hz)
    if duration is None:
        last = rec.n_frames - 1
    else:
        if not (math.isfinite(duration) and duration >= 0.0):
            raise ValueError(f"duration must be a finite number >= 0 or None; got {duration!r}")
        last = min(round((start + duration) * rec.rate_hz), rec.n_frames - 1)
    return rec.positions[first : last + 1], rec.valid[first : last + 1]


def _target_yaw(facing: float | Sequence[float] | None, position: np.ndarray) -> float:
    if facing is None:
        if math.hypot(position[0], position[1]) < 1e-9:
            return math.pi  # at the origin: face -x
        return math.atan2(-position[1], -position[0])
    if isinstance(facing, (int, float)):
        if not math.isfinite(facing):
            raise ValueError(f"facing must be finite; got {facing!r}")
        return float(facing)
    d = [float(v) for v in facing]
    if len(d) != 2 or not all(math.isfinite(v) for v in d) or math.hypot(*d) < 1e-9:
        raise ValueError(
            f"facing must be None, a yaw in radians or a nonzero (x, y); got {facing!r}"
        )
    return math.atan2(d[1], d[0])
