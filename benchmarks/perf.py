"""`hri-gym bench perf`: performance benchmarks as one table with the machine noted.

- filter tick time vs number of predicted frames (horizon) and robot entities (our own loop,
  the same closed loop as ``bench_filter.py``);
- predictor update time, environment simulated-time ratio with and without the filter and the
  DQ Robotics side-by-side: the existing scripts (``bench_predictors``, ``bench_env_speed``,
  ``bench_filter_dqrobotics``) run with short settings, their output kept verbatim.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

SCRIPTS = (
    ("predictor update time", "benchmarks.bench_predictors", ["--repeats", "500"]),
    (
        "environment simulated-time ratio",
        "benchmarks.bench_env_speed",
        ["--seconds", "5", "--repeats", "1"],
    ),
    ("DQ Robotics side-by-side", "benchmarks.bench_filter_dqrobotics", ["--ticks", "300"]),
)


def filter_ticks(
    horizon: int, entities: tuple[str, ...], ticks: int = 1500
) -> tuple[float, float, float]:
    """Median and p99 tick time (us) and the stopped share, closed loop near a scripted person."""
    from .bench_filter import run

    times, stopped = run(entities, ticks, horizon=horizon)
    times = times[100:]
    return float(np.median(times)), float(np.percentile(times, 99)), stopped


def run_perf(out: Path) -> int:
    from .report import machine

    lines = [
        "# hri-gym performance benchmarks",
        "",
        f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}; {machine()}",
        "",
        "## Filter tick time vs predicted frames and robot entities (1 kHz, closed loop)",
        "",
        "| predicted frames | entities | median us | p99 us | stopped |",
        "|---|---|---|---|---|",
    ]
    print(lines[2])
    for entities in (("ee",), ("ee", "joint6"), ("ee", "joint6", "panda_link4")):
        for horizon in (0, 10, 25, 50):
            med, p99, stop = filter_ticks(horizon, entities)
            row = f"| {horizon} | {'+'.join(entities)} | {med:.1f} | {p99:.1f} | {stop:.1%} |"
            lines.append(row)
            print(row, flush=True)
    root = Path(__file__).resolve().parent.parent
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join(
            p for p in (str(root), os.environ.get("PYTHONPATH", "")) if p
        ),
    }
    status = 0
    for title, module, argv in SCRIPTS:
        lines += ["", f"## {title} (`python -m {module} {' '.join(argv)}`)", "", "```"]
        try:
            proc = subprocess.run(
                [sys.executable, "-m", module, *argv],
                capture_output=True,
                text=True,
                timeout=300,
                env=env,
                cwd=root,
            )
            text = proc.stdout.strip() or proc.stderr.strip()[-2000:]
            if proc.returncode:
                text += f"\n(exit status {proc.returncode})"
        except subprocess.TimeoutExpired:
            text, status = "(timed out after 300 s)", 1
        lines += [text, "```"]
        print(f"\n{title}:\n{text}", flush=True)
    (out / "perf.md").write_text("\n".join(lines) + "\n")
    print(f"\nwritten {out / 'perf.md'}")
    return status
