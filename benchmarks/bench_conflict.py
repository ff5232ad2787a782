"""The conflicting-constraints scene of issue 11: a person walks up to a robot holding a target.

StaticTarget-v0, target (0.5, 0, 0.5), head zone 1.2 m (arms and torso off), constant-velocity
prediction, the go-to-target nominal ``v = 2 (target - ee)``. A standing adult (head 0.75 m
above the robot base) walks from x = 2.6 m to x = 1.45 m in 2.5 s and stays; 7.5 s in all.
For each entity set and each ``on_infeasible`` mode it prints the stopped ticks, the time more
than 2 cm inside the zone, contacts, and the ticks solved by the relaxed problem.

    python -m benchmarks.bench_conflict [--seconds 7.5] [--modes relax stop]
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np

import hri_gym  # noqa: F401  (registers the environments)
from hri_gym.constants import DEEP  # m inside the zone that counts as "deep"
from hri_gym.humans import ArrayHuman
from hri_gym.humans.prediction import ConstantVelocityPredictor
from hri_gym.policies import GoToTarget
from hri_gym.safety import SafetyFilter

#: A standing adult facing -x (their left is -y), world frame with the robot base at z = 0.
STANDING = np.array(
    [
        [0.0, 0.0, 0.28], [0.0, 0.0, 0.53], [0.0, 0.0, 0.75],
        [0.0, -0.16, 0.53], [0.0, 0.16, 0.53], [0.0, -0.18, 0.27],
        [0.0, 0.18, 0.27], [0.0, -0.19, -0.01], [0.0, 0.19, -0.01],
    ]
)
ENTITY_SETS = (("ee",), ("ee", "joint6"), ("ee", "joint6", "panda_link4"))


def approaching_person(seconds: float, rate_hz: float = 30.0) -> np.ndarray:
    """``(T, 9, 3)``: walks from x = 2.6 to x = 1.45 m in 2.5 s, then stands."""
    t = np.arange(round(seconds * rate_hz) + 1) / rate_hz
    x = 2.6 + (1.45 - 2.6) * np.clip(t / 2.5, 0.0, 1.0)
    return STANDING[None] + np.stack([x, 0 * x, 0 * x], axis=1)[:, None, :]


def run(entities: tuple[str, ...], mode: str, seconds: float = 7.5) -> dict[str, float]:
    env = SafetyFilter(
        gym.make(
            "hri_gym/StaticTarget-v0", human=ArrayHuman(approaching_person(seconds + 1.0)),
            target=(0.5, 0.0, 0.5), d_safe={"arms": 0.0, "torso": 0.0, "head": 1.2},
            entities=entities, max_episode_steps=None,
        ),
        predictor=ConstantVelocityPredictor(), entities=entities, on_infeasible=mode,
    )
    law = GoToTarget(eta=2.0, max_speed=np.inf)
    obs, info = env.reset(seed=0)
    dt = env.unwrapped.dt
    ticks = stopped = relaxed = contacts = 0
    deep = 0.0
    for _ in range(round(seconds / dt)):
        obs, _, _, _, info = env.step(law(obs, info))
        sf = info["safety_filter"]
        ticks += sf["ticks"]
        stopped += sf["stopped_ticks"]
        relaxed += sf.get("relaxed_ticks", 0)
        contacts += bool(info["collision"])
        if info["distance"]["head"] < info["d_safe"]["head"] - DEEP:
            deep += dt
    env.close()
    return {"stopped": stopped / ticks, "relaxed": relaxed / ticks, "deep_s": deep, "contact_steps": contacts}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seconds", type=float, default=7.5)
    parser.add_argument("--modes", nargs="+", default=["relax", "stop"], choices=["relax", "stop"])
    args = parser.parse_args(argv)
    print(f"| entities | mode | stopped ticks | relaxed ticks | time > {DEEP * 100:.0f} cm inside | contact steps |")
    print("|---|---|---|---|---|---|")
    for mode in args.modes:
        for entities in ENTITY_SETS:
            r = run(entities, mode, args.seconds)
            print(
                f"| {' + '.join(entities)} | {mode} | {r['stopped']:.1%} | {r['relaxed']:.1%} | "
                f"{r['deep_s']:.2f} s | {r['contact_steps']} |"
            )


if __name__ == "__main__":
    main()
