"""Figures of an episode: distance to each region over time with its safe distance."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hri_gym.humans.skeleton import REGIONS
from hri_gym.rollout import EpisodeRecord

REGION_COLOURS = {"arms": "tab:blue", "torso": "tab:orange", "head": "tab:red"}


def plot_distances(record: EpisodeRecord, path: str | Path, title: str = "") -> Path:
    """Write a PNG of distance per region over time (solid), safe distances (dashed), the
    scripted phases shaded, and steps with robot-human contact marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = record.column("time")
    fig, ax = plt.subplots(figsize=(9, 4.8), dpi=110)
    shades = ("#f2f2f2", "#e4e4e4")
    for i, (name, start, end) in enumerate(record.phases):
        start, end = max(start, t[0]), min(end, t[-1])
        if end <= start:
            continue
        ax.axvspan(start, end, color=shades[i % 2], zorder=0)
        ax.text(0.5 * (start + end), 0.99, name, transform=ax.get_xaxis_transform(), ha="center",
                va="top", fontsize=7, color="0.35", clip_on=True)
    for r in REGIONS:
        colour = REGION_COLOURS[r]
        ax.plot(t, record.column(f"distance_{r}"), color=colour, lw=1.6, label=f"{r} distance")
        d_safe = record.column(f"d_safe_{r}")
        if np.nanmax(d_safe) > 0:
            ax.plot(t, d_safe, color=colour, lw=1.0, ls="--", label=f"{r} safe distance")
    hits = record.column("collision") > 0
    if hits.any():
        ax.plot(t[hits], np.zeros(hits.sum()), "kx", ms=5, label="contact")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("distance to end-effector [m]")
    ax.set_ylim(bottom=0.0)
    ax.set_xlim(t[0], t[-1])
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=3, loc="upper center", bbox_to_anchor=(0.5, -0.14), frameon=False)
    if title:
        ax.set_title(title, fontsize=10)
    fig.subplots_adjust(left=0.08, right=0.98, top=0.92, bottom=0.24)
    path = Path(path)
    fig.savefig(path)
    plt.close(fig)
    return path


def write_video(frames: list[np.ndarray], path: str | Path, fps: float) -> Path:
    """Write RGB frames to an MP4 (H.264 through imageio-ffmpeg)."""
    import imageio.v2 as imageio

    path = Path(path)
    with imageio.get_writer(path, fps=fps, codec="libx264", quality=6, macro_block_size=8) as writer:
        for frame in frames:
            writer.append_data(frame)  # type: ignore[attr-defined]
    return path
