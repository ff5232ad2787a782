"""Time of one safety-filter tick: current pose + 50 predicted poses, three regions.

Run: ``python benchmarks/bench_filter.py [--ticks 3000]``. Issue 3's targets on this machine:
median <= 150 us and p99 <= 1 ms with one robot entity, median <= 300 us with three. The person
is a scripted approach; the prediction is refreshed every 33 ticks (30 Hz camera at 1 kHz), as
in the environment. Closed loop: the filter's command is integrated into the joint positions,
the nominal drives the arm along a slow joint-space oscillation, so every tick's problem differs;
the share of ticks that ended in a stop (no solve) is printed beside the times.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from hri_gym.constants import DEFAULT_D_SAFE
from hri_gym.humans.prediction import ConstantVelocityPredictor
from hri_gym.humans.scripted import ScriptedHuman
from hri_gym.robot.model import RobotModel
from hri_gym.safety import FilterConfig, VFIController
from hri_gym.safety.tick import ControlTick


def run(
    entities: tuple[str, ...], ticks: int, jacobians: int = 3, horizon: int = 50
) -> tuple[np.ndarray, float]:
    """Tick times (us) and the share of ticks that stopped; ``horizon`` predicted frames (0:
    the current pose only)."""
    robot = RobotModel.panda()
    config = FilterConfig(
        d_safe=DEFAULT_D_SAFE, k_sigma=0.2, entities=entities, jacobians=jacobians
    )
    predictor = ConstantVelocityPredictor(horizon=horizon, sigma_rate=0.1) if horizon else None
    filt = VFIController(robot, config, predictor, dt=0.001)
    human = ScriptedHuman("approach_stay_leave", seed=0, floor_z=-0.8)
    tick = ControlTick(0.001)
    q = np.array(robot.q_home)
    qd = np.zeros(7)
    times = np.empty(ticks)
    stopped = 0
    start_t = 4.0  # the person is close
    for k in range(ticks):
        t = start_t + k * 0.001
        tick.time = t
        tick.q = q
        tick.qd = qd
        tick.qd_nominal = 0.3 * np.cos(np.arange(7) + 2.0 * t)
        tick.v_nominal = None
        tick.qd_previous = qd
        if tick.human is None or int(t * 30 + 1e-9) != int(tick.human.time * 30 + 1e-9):
            tick.human = human.observe(t)  # a new camera frame, as the env delivers them
        t0 = time.perf_counter()
        qd = filt(tick)
        times[k] = time.perf_counter() - t0
        stopped += filt.report.stopped
        q = q + qd * 0.001
    return times * 1e6, stopped / ticks


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ticks", type=int, default=3000)
    args = parser.parse_args()
    print(f"{'entities':>22} {'rows':>5} {'median us':>10} {'p99 us':>8} {'max us':>8} {'stopped':>8}")
    for entities, jac in ((("ee",), 3), (("ee",), 1), (("ee", "joint6", "joint5"), 3)):
        times, stopped = run(entities, args.ticks, jac)
        times = times[100:]  # after warm-up
        rows = len(entities) * (3 if jac == 3 else 1)
        print(f"{'+'.join(entities) + f' ({jac}J)':>22} {rows:>5} {np.median(times):10.1f} "
              f"{np.percentile(times, 99):8.1f} {times.max():8.1f} {stopped:8.1%}")
    print("targets: median <= 150 us, p99 <= 1000 us (1 entity); median <= 300 us (3 entities)")


if __name__ == "__main__":
    main()
