"""Simulated seconds per wall second of `StaticTarget-v0` with a scripted person, no rendering.

Run: ``python benchmarks/bench_env_speed.py [--seconds 25] [--repeats 3]``. The issue's target
is 20x real time on one core at the default 1 kHz control rate; this prints what this machine
measures (pin it to one core with ``taskset -c 0`` to reproduce the one-core figure).
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import gymnasium as gym

import hri_gym  # noqa: F401
from hri_gym.humans.prediction import ConstantVelocityPredictor
from hri_gym.policies import GoToTarget
from hri_gym.safety import SafetyFilter


def measure(
    seconds: float, control_hz: float, human: str, seed: int, filtered: bool = False
) -> tuple[float, float]:
    env = gym.make("hri_gym/StaticTarget-v0", human=human, control_hz=control_hz)
    if filtered:
        env = SafetyFilter(env, predictor=ConstantVelocityPredictor(sigma_rate=0.1), k_sigma=0.2)
    base = env.unwrapped
    policy = GoToTarget()
    obs, info = env.reset(seed=seed)
    steps = round(seconds / base.dt)
    start = time.perf_counter()
    for _ in range(steps):
        obs, _, terminated, truncated, info = env.step(policy(obs, info))
        if terminated or truncated:
            obs, info = env.reset()
    wall = time.perf_counter() - start
    env.close()
    return steps * base.dt, wall


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=25.0, help="simulated seconds per run")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--human", default="approach_stay_leave")
    args = parser.parse_args()
    affinity = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    print(f"machine: {platform.processor() or platform.machine()}, {affinity} core(s) available to this process")
    print(f"human: {args.human}; policy 50 Hz; {args.seconds:.0f} simulated s per run; best of {args.repeats}")
    print(f"{'safety filter':>28}  {'control rate':>12}  {'sim s':>6}  {'wall s':>7}  {'real-time factor':>16}  {'us per tick':>11}")
    for filtered, control_hz in ((False, 1000.0), (False, 500.0), (True, 1000.0)):
        results = [measure(args.seconds, control_hz, args.human, seed, filtered) for seed in range(args.repeats)]
        sim, wall = min(results, key=lambda r: r[1])
        factor = sim / wall
        per_tick = 1e6 * wall / (sim * control_hz)
        label = "VFI + constant velocity" if filtered else "none"
        print(f"{label:>28}  {control_hz:>10.0f}Hz  {sim:6.1f}  {wall:7.3f}  {factor:15.1f}x  {per_tick:11.1f}")
    print("target (issue 2): >= 20x real time at 1000 Hz on one core, without the filter")


if __name__ == "__main__":
    main()
