"""Run an episode with a policy and keep what it measured: per-step rows, frames, a summary.

:func:`run_episode` is the project's one episode loop: the ``hri-gym`` command and the benchmark
suite (``benchmarks.episode``, with its own per-step row) both run it.
"""

from __future__ import annotations

import csv
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from hri_gym.humans.skeleton import REGIONS
from hri_gym.metrics import EpisodeSummary

Policy = Callable[[np.ndarray, Mapping[str, Any]], np.ndarray]


def step_row(info: Mapping[str, Any]) -> dict[str, float]:
    """Flatten one step's ``info`` into a CSV row (metres, seconds)."""
    row: dict[str, float] = {"time": float(info["time"])}
    for r in REGIONS:
        row[f"distance_{r}"] = float(info["distance"][r])
    for r in REGIONS:
        row[f"d_safe_{r}"] = float(info["d_safe"][r])
    row["cost"] = float(info["cost"])
    for r in REGIONS:
        row[f"cost_{r}"] = float(info[f"cost_{r}"])
    row["collision"] = float(info["collision"])
    for axis, value in zip("xyz", info["ee_position"], strict=True):
        row[f"ee_{axis}"] = float(value)
    for axis, value in zip("xyz", info["target"], strict=True):
        row[f"target_{axis}"] = float(value)
    row["target_error"] = float(info.get("target_error", np.nan))
    for key in ("picks", "places"):
        if key in info:
            row[key] = float(info[key])
    return row


@dataclass
class EpisodeRecord:
    """What one episode measured.

    Attributes:
        rows: one row per step (:func:`step_row`, or the ``row`` given to :func:`run_episode`),
            the reset first.
        frames: rendered RGB frames (when recording).
        summary: safety summary from the env's metrics.
        phases: the scripted person's named phases ``(name, start s, end s)``, if any.
        step_wall: wall-clock seconds spent in ``env.step`` (the policy not counted).
    """

    rows: list[dict[str, Any]] = field(default_factory=list)
    frames: list[np.ndarray] = field(default_factory=list)
    summary: EpisodeSummary | None = None
    phases: list[tuple[str, float, float]] = field(default_factory=list)
    step_wall: float = 0.0

    def column(self, name: str) -> np.ndarray:
        return np.array([row.get(name, np.nan) for row in self.rows])

    def write_csv(self, path: str | Path) -> Path:
        path = Path(path)
        keys = list(self.rows[0]) if self.rows else []
        for row in self.rows:
            keys += [k for k in row if k not in keys]
        with path.open("w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=keys)
            writer.writeheader()
            writer.writerows(self.rows)
        return path


def run_episode(
    env: gym.Env,
    policy: Policy,
    seed: int | None = None,
    max_steps: int | None = None,
    render_every: int = 0,
    row: Callable[[Mapping[str, Any]], dict[str, Any]] = step_row,
    summarize: bool = True,
) -> EpisodeRecord:
    """Roll ``policy`` out in ``env`` until termination, truncation or ``max_steps``.

    Args:
        render_every: keep a frame every this many steps (0: no frames; needs
            ``render_mode="rgb_array"``).
        row: what to keep of each step's ``info`` (default :func:`step_row`).
        summarize: fill :attr:`EpisodeRecord.summary` from the env's metrics at the end.
    """
    record = EpisodeRecord()
    obs, info = env.reset(seed=seed)
    if hasattr(policy, "reset"):
        policy.reset()
    record.rows.append(row(info))
    human = getattr(env.unwrapped, "human", None)
    source = getattr(human, "source", human)
    record.phases = list(getattr(source, "phases", []) or [])
    if render_every:
        record.frames.append(_frame(env))
    steps = 0
    while max_steps is None or steps < max_steps:
        action = policy(obs, info)
        t0 = time.perf_counter()
        obs, _, terminated, truncated, info = env.step(action)
        record.step_wall += time.perf_counter() - t0
        steps += 1
        record.rows.append(row(info))
        if render_every and steps % render_every == 0:
            record.frames.append(_frame(env))
        if terminated or truncated:
            break
    if summarize:
        record.summary = env.unwrapped.metrics.summary()  # type: ignore[attr-defined]
    return record


def _frame(env: gym.Env) -> np.ndarray:
    frame = env.render()
    if not isinstance(frame, np.ndarray):
        raise ValueError("recording frames needs an env made with render_mode='rgb_array'")
    return frame
