"""Training and evaluation data for the VAE predictor: splits by recording, windows, static windows.

Every recording (one person's stream of one take) goes to exactly one of the train, validation
and test splits, chosen by name patterns; both people of a Bütepage take go with it (a whole
pair is held out by default). Windows are ``history + horizon`` consecutive frames (50 + 50) of
one recording. numpy only.
"""

from __future__ import annotations

import os
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from hri_gym.humans.datasets import Recording, list_clips, load_clip
from hri_gym.humans.prediction import representation as rep
from hri_gym.humans.skeleton import N_JOINTS, TORSO

__all__ = [
    "DEFAULT_TEST",
    "DEFAULT_VAL",
    "EncodedWindows",
    "Windows",
    "assign_split",
    "chain_mask",
    "encode_windows",
    "load_split",
    "make_windows",
    "static_windows",
]

#: Held-out test recordings (regular expressions searched in clip names): Bütepage pair 1 (all
#: four actions, both people) and one take of six Thumm tasks.
DEFAULT_TEST: tuple[str, ...] = (
    r"^buetepage/[a-z]+/pair_1_",
    r"^thumm/CollaborativeHammering/8$",
    r"^thumm/CollaborativeStacking/7$",
    r"^thumm/HumanRobotHandover/7$",
    r"^thumm/ObjectInspection/7$",
    r"^thumm/PickPlaceCloseHuman/9$",
    r"^thumm/RobotHumanHandover/advanced_5$",
)
#: Validation recordings (early stopping, sigma calibration): Bütepage pair 4 and one other take
#: of the same six Thumm tasks.
DEFAULT_VAL: tuple[str, ...] = (
    r"^buetepage/[a-z]+/pair_4_",
    r"^thumm/CollaborativeHammering/7$",
    r"^thumm/CollaborativeStacking/6$",
    r"^thumm/HumanRobotHandover/6$",
    r"^thumm/ObjectInspection/6$",
    r"^thumm/PickPlaceCloseHuman/8$",
    r"^thumm/RobotHumanHandover/advanced_4$",
)


def assign_split(
    names: Iterable[str], test: Sequence[str] = DEFAULT_TEST, val: Sequence[str] = DEFAULT_VAL
) -> dict[str, list[str]]:
    """``{"train": [...], "val": [...], "test": [...]}``: test patterns win over validation ones."""
    t = [re.compile(p) for p in test]
    v = [re.compile(p) for p in val]
    out: dict[str, list[str]] = {"train": [], "val": [], "test": []}
    for n in names:
        if any(p.search(n) for p in t):
            out["test"].append(n)
        elif any(p.search(n) for p in v):
            out["val"].append(n)
        else:
            out["train"].append(n)
    return out


def load_split(
    root: str | os.PathLike[str] | None = None,
    datasets: Sequence[str] = ("buetepage", "thumm"),
    test: Sequence[str] = DEFAULT_TEST,
    val: Sequence[str] = DEFAULT_VAL,
) -> dict[str, list[Recording]]:
    """Load every clip of ``datasets`` under the data root and split them by recording.

    Raises:
        FileNotFoundError: when the data root is missing or holds no clip of ``datasets``.
    """
    names: list[str] = []
    for ds in datasets:
        try:
            names += list_clips(root, dataset=ds)
        except FileNotFoundError:
            continue
    if not names:
        raise FileNotFoundError(
            f"no clips of {', '.join(datasets)} under the data root (set HRI_GYM_DATA or pass --data)"
        )
    split = assign_split(names, test, val)
    return {k: [load_clip(n, root) for n in v] for k, v in split.items()}


@dataclass
class Windows:
    """Windows of ``history + horizon`` frames, world frame (NaN where unobserved)."""

    positions: np.ndarray  # (N, L + H, 9, 3) float32
    valid: np.ndarray  # (N, L + H, 9) bool
    clip: np.ndarray  # (N,) int index into names
    names: list[str]
    history: int

    def __len__(self) -> int:
        return int(self.positions.shape[0])

    def subset(self, idx: np.ndarray) -> Windows:
        return Windows(self.positions[idx], self.valid[idx], self.clip[idx], self.names, self.history)

    @staticmethod
    def concat(parts: Sequence[Windows]) -> Windows:
        names: list[str] = []
        pos, val, clip = [], [], []
        for w in parts:
            offset = len(names)
            names += w.names
            pos.append(w.positions)
            val.append(w.valid)
            clip.append(w.clip + offset)
        return Windows(np.concatenate(pos), np.concatenate(val), np.concatenate(clip), names, parts[0].history)


def make_windows(
    recordings: Sequence[Recording], history: int = 50, horizon: int = 50, stride: int = 1
) -> Windows:
    """Every window of ``history + horizon`` frames, ``stride`` frames apart, of each recording
    whose history observes every joint at least once (what a predictor needs)."""
    n = history + horizon
    pos, val, clip = [], [], []
    for i, r in enumerate(recordings):
        if r.n_frames < n:
            continue
        starts = np.arange(0, r.n_frames - n + 1, stride)
        idx = starts[:, None] + np.arange(n)[None]
        v = r.valid[idx]
        keep = v[:, :history].any(axis=1).all(axis=-1)
        pos.append(r.positions[idx[keep]].astype(np.float32))
        val.append(v[keep])
        clip.append(np.full(int(keep.sum()), i))
    names = [r.name for r in recordings]
    if not pos:
        return Windows(
            np.zeros((0, n, N_JOINTS, 3), np.float32), np.zeros((0, n, N_JOINTS), bool),
            np.zeros(0, int), names, history,
        )
    return Windows(np.concatenate(pos), np.concatenate(val), np.concatenate(clip), names, history)


def static_windows(
    source: Windows, count: int, rng: np.random.Generator, noise: tuple[float, float] = (0.0, 0.004)
) -> Windows:
    """``count`` windows of a person standing still (the thesis added such data, 4.2.1.4).

    Each holds one completely observed pose of a random ``source`` window for all its frames,
    plus independent Gaussian jitter with a standard deviation drawn from ``noise`` (m).
    """
    n = source.positions.shape[1]
    complete = np.flatnonzero(source.valid.all(axis=(1, 2)))
    if count <= 0 or len(complete) == 0:
        return Windows(
            np.zeros((0, n, N_JOINTS, 3), np.float32), np.zeros((0, n, N_JOINTS), bool),
            np.zeros(0, int), [*source.names], source.history,
        )
    pick = rng.choice(complete, size=count)
    frame = rng.integers(0, n, size=count)
    pose = source.positions[pick, frame].astype(float)  # (count, 9, 3)
    std = rng.uniform(noise[0], noise[1], size=(count, 1, 1, 1))
    pos = pose[:, None] + std * rng.standard_normal((count, n, N_JOINTS, 3))
    return Windows(
        pos.astype(np.float32), np.ones((count, n, N_JOINTS), bool), source.clip[pick],
        [*source.names], source.history,
    )


def chain_mask(valid: np.ndarray) -> np.ndarray:
    """``(..., 8)`` True where a limb point's representation is defined: the torso and every
    joint on its chain observed (``valid`` ``(..., 9)``)."""
    out = np.empty((*valid.shape[:-1], rep.N_LIMB_POINTS), dtype=bool)
    for k in range(rep.N_LIMB_POINTS):
        j = k + 1
        ok = valid[..., TORSO].copy()
        while j > 0:
            ok &= valid[..., j]
            j = rep.PARENT[j]
        out[..., k] = ok
    return out


@dataclass
class EncodedWindows:
    """Model inputs and targets of windows (float32), with masks of the observed targets."""

    limbs_in: np.ndarray  # (N, L, 8, 3) normalised history
    limbs_target: np.ndarray  # (N, H, 8, 3) change from the last history frame (0 where unobserved)
    limbs_mask: np.ndarray  # (N, H, 8) bool
    torso_in: np.ndarray  # (N, L, 3) body frame, metres
    torso_target: np.ndarray  # (N, H, 3) change from the last history frame (metres)
    torso_mask: np.ndarray  # (N, H) bool
    keep: np.ndarray  # (M,) indices of the source windows these are (the others were skipped)

    def __len__(self) -> int:
        return int(self.limbs_in.shape[0])


def encode_windows(
    windows: Windows, *, min_limb_frames: int = 3, max_stale_frames: int = 15, chunk: int = 4096
) -> EncodedWindows:
    """Encode windows as the predictor does, skipping those it would not run the VAE on."""
    L = windows.history
    parts: list[tuple[np.ndarray, ...]] = []
    keep_all: list[np.ndarray] = []
    for start in range(0, len(windows), chunk):
        sl = slice(start, start + chunk)
        pos = windows.positions[sl].astype(float)
        val = windows.valid[sl]
        hist = rep.fill_gaps(pos[:, :L], val[:, :L])
        hv = val[:, :L]
        frame, ok, _ = rep.body_frame(hist, hv, min_limb_frames=min_limb_frames)
        back = np.argmax(hv[:, ::-1], axis=1).max(axis=-1)
        ok &= back <= max_stale_frames
        ok &= np.isfinite(hist).all(axis=(1, 2, 3))
        idx = np.flatnonzero(ok)
        if len(idx) == 0:
            continue
        f = rep.BodyFrame(frame.origin[idx], frame.yaw[idx], frame.lengths[idx])
        li, ti = rep.encode(hist[idx], f)
        fut = pos[idx, L:]
        fv = val[idx, L:]
        lf, tf = rep.encode(np.nan_to_num(fut), f)
        lm = chain_mask(fv)
        tm = fv[..., TORSO]
        lt = np.where(lm[..., None], lf - li[:, -1:], 0.0)
        tt = np.where(tm[..., None], tf - ti[:, -1:], 0.0)
        parts.append((li, lt, lm, ti, tt, tm))
        keep_all.append(idx + start)
    if not parts:
        raise ValueError("no usable window: every window lacks limb lengths, a heading, or observed joints")
    cols = list(zip(*parts, strict=True))
    f32 = [np.concatenate(c).astype(np.float32) if c[0].dtype != bool else np.concatenate(c) for c in cols]
    li, lt, lm, ti, tt, tm = f32
    return EncodedWindows(li, lt, lm, ti, tt, tm, keep=np.concatenate(keep_all))
