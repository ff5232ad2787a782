"""Time the body-model check every camera frame passes (``hri_gym.safety.plausibility``).

Run ``python -m benchmarks.bench_plausibility``. Prints the microseconds per call of
``implausibility`` for a new track (limbs and workspace) and for a continuing one (plus the
joint-speed check), and of a whole ``FrameGate.check`` of a frame that passes. The check runs
once per camera frame (30 Hz) inside the 1 kHz control loop; its budget there is 20 us.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

import numpy as np

from hri_gym.humans.skeleton import HumanPose
from hri_gym.safety.frames import FrameGate
from hri_gym.safety.plausibility import implausibility

# A person standing 1.2 m in front of the robot base, on the envs' floor (z = -0.8 m).
_PERSON = np.array([
    [1.2, 0.0, 0.35], [1.2, 0.0, 0.60], [1.2, 0.0, 0.82], [1.2, -0.16, 0.60], [1.2, 0.16, 0.60],
    [1.2, -0.18, 0.34], [1.2, 0.18, 0.34], [1.2, -0.19, 0.06], [1.2, 0.19, 0.06],
])


def _time(fn: Callable[[], object], n: int) -> float:
    """Best of 5 runs of ``n`` calls, microseconds per call."""
    best = np.inf
    for _ in range(5):
        start = time.perf_counter()
        for _ in range(n):
            fn()
        best = min(best, (time.perf_counter() - start) / n)
    return best * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-n", type=int, default=20000, help="calls per run")
    args = parser.parse_args()
    moved = _PERSON + 0.01
    gate = FrameGate()
    frames = [HumanPose(_PERSON + 0.001 * (k % 2), time=k / 30) for k in range(2)]
    gate.accept(frames[0])
    k = [0]

    def gate_check() -> None:
        k[0] += 1
        frame = frames[k[0] % 2]
        object.__setattr__(frame, "time", k[0] / 30)  # a new frame each call
        gate.check(frame)
        gate.accept(frame)

    rows = (
        ("implausibility, new track", lambda: implausibility(_PERSON)),
        ("implausibility, with speed", lambda: implausibility(moved, _PERSON, 1 / 30)),
        ("FrameGate.check + accept", gate_check),
    )
    for name, fn in rows:
        print(f"{name:28s} {_time(fn, args.n):6.2f} us")


if __name__ == "__main__":
    main()
