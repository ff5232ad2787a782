"""Time profiles (minimum jerk, walking with ramps, reach weights) and idle standing sway."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

#: Side signs of the arms: the person's left is ``+left`` in the body frame.


# --------------------------------------------------------------------------------------------
# Time profiles

Profile = Callable[[np.ndarray], np.ndarray]


def min_jerk(u: npt.ArrayLike) -> np.ndarray:
    """Minimum-jerk progress ``10u^3 - 15u^4 + 6u^5`` for ``u`` clipped to [0, 1]."""
    s = np.clip(np.asarray(u, dtype=float), 0.0, 1.0)
    return s * s * s * (10.0 + s * (-15.0 + 6.0 * s))


def walk_profile(distance: float, speed: float, ramp: float = 0.8) -> tuple[Profile, float]:
    """Progress profile of a walk: smooth (raised-cosine) speed-up, cruise, slow-down.

    Args:
        distance: path length (m), > 0.
        speed: cruise speed (m/s), > 0; a walk shorter than ``speed * ramp`` never reaches it.
        ramp: seconds to speed up (and to slow down).

    Returns:
        ``(profile, duration)``: ``profile`` maps normalised time ``u`` in [0, 1] to the
        fraction of the distance covered (zero speed and acceleration at both ends).
    """
    if not (distance > 0 and speed > 0 and ramp > 0):
        raise ValueError(
            f"distance, speed and ramp must be positive; got {distance}, {speed}, {ramp}"
        )
    v = min(speed, distance / ramp)
    duration = distance / v + ramp

    def covered(tau: np.ndarray) -> np.ndarray:
        tau = np.clip(tau, 0.0, duration)
        ramp_part = (
            0.5
            * v
            * (
                np.minimum(tau, ramp)
                - ramp / math.pi * np.sin(math.pi * np.minimum(tau, ramp) / ramp)
            )
        )
        cruise = v * np.clip(tau - ramp, 0.0, duration - 2 * ramp)
        # Slow-down: speed v (1 + cos(pi b / ramp)) / 2 over the last ramp seconds.
        back = np.clip(tau - (duration - ramp), 0.0, ramp)
        slow = 0.5 * v * (back + ramp / math.pi * np.sin(math.pi * back / ramp))
        return ramp_part + cruise + slow

    def profile(u: np.ndarray) -> np.ndarray:
        return np.clip(covered(np.asarray(u, dtype=float) * duration) / distance, 0.0, 1.0)

    return profile, duration


def reach_weight(
    t: npt.ArrayLike, start: float, move: float, hold: float, back: float
) -> np.ndarray:
    """0 -> 1 -> 0 blend of a reach: minimum-jerk out over ``move``, ``hold``, back over ``back``."""
    tt = np.asarray(t, dtype=float)
    out = min_jerk((tt - start) / move)
    ret = min_jerk((tt - start - move - hold) / back)
    return out - ret


# --------------------------------------------------------------------------------------------
# Idle sway


@dataclass(frozen=True, eq=False)
class IdleSway:
    """Low-amplitude standing motion: postural sway, breathing, small head and arm motion.

    Sums of sinusoids with random frequencies and phases (:meth:`sample`); ``amplitude`` scales
    all of it (0: perfectly still).
    """

    amplitude: float
    freqs: np.ndarray  # (K,) Hz
    phases: np.ndarray  # (K,) rad

    # Channels and their nominal amplitudes (m or rad), two sinusoids each.
    CHANNELS = (
        ("x", 0.012),
        ("y", 0.010),
        ("z", 0.004),
        ("heading", 0.05),
        ("lean", 0.015),
        ("head_pitch", 0.05),
        ("l_flex", 0.04),
        ("r_flex", 0.04),
        ("l_abd", 0.02),
        ("r_abd", 0.02),
        ("l_elbow", 0.06),
        ("r_elbow", 0.06),
    )

    @classmethod
    def sample(cls, rng: np.random.Generator, amplitude: float = 1.0) -> IdleSway:
        if not (math.isfinite(amplitude) and amplitude >= 0):
            raise ValueError(f"idle amplitude must be >= 0; got {amplitude!r}")
        k = 2 * len(cls.CHANNELS)
        slow = rng.uniform(0.08, 0.22, size=k // 2)  # postural sway, breathing
        fast = rng.uniform(0.25, 0.45, size=k // 2)
        freqs = np.stack([slow, fast], axis=1).ravel()
        phases = rng.uniform(0.0, 2 * math.pi, size=k)
        return cls(float(amplitude), freqs, phases)

    def __call__(self, t: npt.ArrayLike) -> dict[str, np.ndarray]:
        tt = np.asarray(t, dtype=float)
        out = {}
        for i, (name, amp) in enumerate(self.CHANNELS):
            w = np.sin(2 * math.pi * self.freqs[2 * i] * tt + self.phases[2 * i])
            w = w + 0.5 * np.sin(2 * math.pi * self.freqs[2 * i + 1] * tt + self.phases[2 * i + 1])
            out[name] = (self.amplitude * amp / 1.5) * w
        return out


