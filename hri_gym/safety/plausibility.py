"""Is a camera frame of the person a possible human body? Limb lengths, workspace, joint speed.

A tracker glitch, a unit mix-up (millimetres read as metres) or a hostile peer on the network
can deliver a complete, finite skeleton that no person could have: a forearm a billion metres
long, a body kilometres from the robot, a hand that crossed the room in one frame. The frame
gate (:class:`hri_gym.safety.frames.FrameGate`) must not take such a frame as the person, nor
start a new track from it. :func:`implausibility` says why a frame is impossible, or ``""``.

It runs once per camera frame (30 Hz) inside the 1 kHz control loop, so it works on plain floats
(3-6 us on a (9, 3) array) and builds a message only when a check fails.

The limb-length ranges. Segment lengths scale with stature ``H`` (Winter, *Biomechanics and
Motor Control of Human Movement*, 4th ed., 2009, fig. 4.1, after Drillis and Contini 1966):
shoulder width (biacromial) 0.259 H, upper arm 0.186 H, forearm (elbow to wrist) 0.146 H plus
up to a hand (0.108 H) to where a tracker puts the "hand" point, trunk 0.288 H, shoulder height
0.818 H, top of the head 1.0 H. The 9-point skeleton's "neck" is the shoulder midpoint in every
source here, so neck to head is at most 0.182 H (to a tracker on top of the head). The longest
lengths are twice those of a very tall adult (2.2 m), for trackers on the body surface
rather than joint centres (Vicon), depth-sensor joint estimates and camera noise. The shortest
are not a child's (a one-year-old is about 0.75 m tall, WHO growth standards, giving an upper arm
of 0.14 m): see :data:`MIN_SEGMENT` for why. The ranges catch what is not a body; they do not
grade a body's proportions.
"""

from __future__ import annotations

import math

import numpy as np

from hri_gym.humans.skeleton import (
    HEAD,
    JOINT_NAMES,
    L_ELBOW,
    L_HAND,
    L_SHOULDER,
    NECK,
    R_ELBOW,
    R_HAND,
    R_SHOULDER,
    TORSO,
)
from hri_gym.safety.reasons import HUMAN_IMPLAUSIBLE

__all__ = [
    "LIMB_RANGES",
    "MAX_JOINT_SPEED",
    "MIN_SEGMENT",
    "POSITION_TOLERANCE",
    "WORKSPACE_RADIUS",
    "implausibility",
]

_H_MAX = 2.2  # stature (m) of a very tall adult
_WIDEN = 2.0  # measurement margin on the longest lengths (see the module docstring)
#: Shortest length (m) of any segment: two joints on one spot, a collapsed skeleton (all
#: zeros, one point repeated). Anthropometric lower bounds (half a one-year-old's lengths) were
#: tried and rejected 0.75 % of Bütepage's frames, where the Kinect skeleton folds an arm seen
#: end-on to 1-5 cm; such frames are wrong, but they are the recorded person, so the bound is
#: only for what no sensor of a body reports.
MIN_SEGMENT = 0.005


def _longest(fraction_of_stature: float) -> float:
    return round(_WIDEN * fraction_of_stature * _H_MAX, 3)


#: Segment name -> ``(start joint, end joint, min length m, max length m)``. The neck is the
#: shoulder midpoint in every source, so neck-shoulder is half the shoulder width (not checked).
LIMB_RANGES: dict[str, tuple[int, int, float, float]] = {
    "shoulder width": (L_SHOULDER, R_SHOULDER, MIN_SEGMENT, _longest(0.259)),
    "neck-head": (NECK, HEAD, MIN_SEGMENT, _longest(0.182)),
    # The torso point lies from just below the shoulders (Kinect's spine joint) to mid-trunk
    # (Vicon: a quarter of the way from the shoulders to the hips); the trunk is 0.288 H long.
    "torso-neck": (TORSO, NECK, MIN_SEGMENT, _longest(0.288)),
    "left upper arm": (L_SHOULDER, L_ELBOW, MIN_SEGMENT, _longest(0.186)),
    "right upper arm": (R_SHOULDER, R_ELBOW, MIN_SEGMENT, _longest(0.186)),
    "left forearm": (L_ELBOW, L_HAND, MIN_SEGMENT, _longest(0.146 + 0.108)),
    "right forearm": (R_ELBOW, R_HAND, MIN_SEGMENT, _longest(0.146 + 0.108)),
}

#: Every point of the person lies within this distance (m) of the robot base (the world
#: origin). A person farther away cannot reach the robot within a camera frame, and anything
#: beyond a depth camera's range (RealSense D4xx: about 6 m at best) is a calibration or unit
#: error, not a person. 6 m also leaves room for every shipped scenario and recorded clip
#: (at most 3.2 m from the base).
WORKSPACE_RADIUS = 6.0

#: Fastest a tracked point of a person may move (m/s) between two accepted frames. Peak hand
#: speeds of fast deliberate arm motions (punches, strikes) reach about 10 m/s; this also
#: leaves room for depth-sensor joint estimates that jump between two frames of a fast motion
#: (Bütepage's Kinect skeletons: over 14 m/s in 0.1 % of frames, 19 m/s at most).
MAX_JOINT_SPEED = 20.0

#: Slack (m) added to ``MAX_JOINT_SPEED x dt``: per-frame camera noise on each point, so two
#: frames close in time are not judged on their noise alone.
POSITION_TOLERANCE = 0.1

_SEGMENTS = tuple(LIMB_RANGES.values())
_NAMES = tuple(LIMB_RANGES)
_R2 = WORKSPACE_RADIUS**2


def implausibility(
    positions: np.ndarray, previous: np.ndarray | None = None, dt: float = math.inf
) -> str:
    """Why ``positions`` cannot be a person's body, or ``""`` when it can.

    Args:
        positions: ``(9, 3)`` joint positions in the world frame (m), robot base at the origin,
            every joint observed (a NaN or infinite entry is implausible).
        previous: the last accepted frame ``(9, 3)``, or None (a new track: no speed check).
        dt: seconds from ``previous`` to ``positions`` (> 0).

    Returns:
        ``""``, or a reason beginning with ``HUMAN_IMPLAUSIBLE`` that names the failed check,
        e.g. ``"human_implausible: right forearm 1e+09 m long (a person's: 0.005-1.12 m)"``.
    """
    # Plain floats: on a (9, 3) array each numpy call costs more than the arithmetic. Every
    # comparison is written so that NaN fails it.
    p = positions.tolist()
    dist = math.dist
    for a, b, lo, hi in _SEGMENTS:
        if not lo <= dist(p[a], p[b]) <= hi:
            return _reason(positions, previous, dt)
    for x, y, z in p:
        if not x * x + y * y + z * z <= _R2:
            return _reason(positions, previous, dt)
    if previous is not None:
        allowed = MAX_JOINT_SPEED * dt + POSITION_TOLERANCE
        allowed2 = allowed * allowed
        for x, y, z in (positions - previous).tolist():
            if not x * x + y * y + z * z <= allowed2:
                return _reason(positions, previous, dt)
    return ""


def _reason(positions: np.ndarray, previous: np.ndarray | None, dt: float) -> str:
    """The message for a failed frame (the slow path: only when a check failed)."""
    if not np.isfinite(positions).all():
        return f"{HUMAN_IMPLAUSIBLE}: joint positions are not finite"
    for name, (a, b, lo, hi) in zip(_NAMES, _SEGMENTS, strict=True):
        length = float(np.linalg.norm(positions[a] - positions[b]))
        if not lo <= length <= hi:
            return f"{HUMAN_IMPLAUSIBLE}: {name} {length:.3g} m long (a person's: {lo:.3g}-{hi:.3g} m)"
    reach = np.linalg.norm(positions, axis=1)
    j = int(np.argmax(reach))
    if reach[j] > WORKSPACE_RADIUS:
        return (f"{HUMAN_IMPLAUSIBLE}: {JOINT_NAMES[j]} {reach[j]:.3g} m from the robot base "
                f"(beyond the {WORKSPACE_RADIUS:g} m workspace)")
    assert previous is not None
    moved = np.linalg.norm(positions - previous, axis=1)
    j = int(np.argmax(moved))
    return (f"{HUMAN_IMPLAUSIBLE}: {JOINT_NAMES[j]} moved {moved[j]:.3g} m in {dt:.3g} s "
            f"(faster than {MAX_JOINT_SPEED:g} m/s)")
