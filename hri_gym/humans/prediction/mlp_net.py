"""The motion MLP's representation and network, in plain numpy (float32): no torch at run time.

A window is described in its *body frame* (origin: the torso at the last history frame; x axis:
the person's facing direction from the shoulder line, about world z). The network sees

* the displacement of every joint from its last position over the last :data:`RECENT_FRAMES`
  frames (raw) and over the whole 50-frame history (its first :data:`HISTORY_DCT` DCT
  coefficients, as in "Back to MLP", siMLPe), and the last pose relative to the torso;

and returns, for each of the 27 coordinates, :data:`MEAN_DCT` DCT coefficients of the joint's
displacement from its last position over the 50 forecast frames (with ``tau_frames > 0``: of a
*correction* to the damped constant velocity prior, :mod:`~hri_gym.humans.prediction.damped`),
and :data:`SIGMA_DCT` DCT coefficients of the log of its per-axis sigma. The
training code (:mod:`~hri_gym.humans.prediction.mlp_train`) builds the same function in torch;
a test checks the two agree to 1e-5.
"""

from __future__ import annotations

import functools
import io
import itertools
import json
import os
from dataclasses import dataclass, field
from typing import IO, Any

import numpy as np

from hri_gym.humans.prediction import representation as rep
from hri_gym.humans.prediction.damped import damped_gain
from hri_gym.humans.skeleton import N_JOINTS, TORSO

__all__ = [
    "HISTORY_DCT",
    "LOG_SIGMA_RANGE",
    "MEAN_DCT",
    "RECENT_FRAMES",
    "SIGMA_DCT",
    "UNIT_M",
    "MLPWeights",
    "body_inputs",
    "dct_basis",
    "history_projection",
    "mirror_points",
    "n_inputs",
]

#: Frames before the last whose raw displacement the network sees.
RECENT_FRAMES = 8
#: DCT coefficients of the whole history's displacement the network sees.
HISTORY_DCT = 6
#: DCT coefficients per coordinate of the forecast's correction to the prior.
MEAN_DCT = 12
#: DCT coefficients per coordinate of the forecast's log sigma.
SIGMA_DCT = 4
#: Metres per network output unit (the correction and the sigma).
UNIT_M = 0.1
#: Bounds of the network's log sigma (natural log of metres / UNIT_M).
LOG_SIGMA_RANGE = (-8.0, 3.0)
_COORDS = N_JOINTS * 3
_FORMAT = "hri_gym.motion_mlp/1"


def dct_basis(n: int, k: int) -> np.ndarray:
    """``(n, k)`` the first ``k`` orthonormal DCT-II basis vectors over ``n`` frames (columns)."""
    t = np.arange(n)[:, None] + 0.5
    i = np.arange(k)[None, :]
    b = np.sqrt(2.0 / n) * np.cos(np.pi * t * i / n)
    b[:, 0] = np.sqrt(1.0 / n)
    return b


@functools.lru_cache(maxsize=8)
def history_projection(length: int, n_dct: int = HISTORY_DCT) -> np.ndarray:
    """``(RECENT_FRAMES + n_dct, length)``: rows pick frames ``-2 .. -(RECENT_FRAMES + 1)`` of
    the history, then project it on its first ``n_dct`` DCT basis vectors (read-only, cached:
    it is used at every update)."""
    p = np.zeros((RECENT_FRAMES + n_dct, length))
    for r in range(RECENT_FRAMES):
        p[r, length - 2 - r] = 1.0
    p[RECENT_FRAMES:] = dct_basis(length, n_dct).T
    p.setflags(write=False)
    return p


def n_inputs(n_dct: int = HISTORY_DCT) -> int:
    """Length of the flattened network input for ``n_dct`` history DCT coefficients."""
    return (RECENT_FRAMES + n_dct + 1) * _COORDS


def mirror_points(points: np.ndarray) -> np.ndarray:
    """Left-right mirror image of ``(..., 9, 3)`` body-frame points: left and right joints swap
    and the lateral (y) axis flips. Its own inverse."""
    out = points[..., list(rep.MIRROR), :].copy()
    out[..., 1] *= -1.0
    return out


def body_inputs(positions: np.ndarray, yaw: np.ndarray, n_dct: int = HISTORY_DCT) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Network inputs of filled world-frame histories ``(B, L, 9, 3)`` with headings ``(B,)``.

    Returns:
        ``inputs`` ``(B, RECENT_FRAMES + n_dct + 1, 9, 3)`` (the projected displacements,
        then the last pose relative to the torso; body frame, metres), ``velocity`` ``(B, 9, 3)``
        the last-frame velocity (m/frame, body frame) and ``last`` ``(B, 9, 3)`` the last pose in
        the body frame.
    """
    origin = positions[:, -1, TORSO]
    local = rep.rotate_z(positions - origin[:, None, None, :], -yaw)
    last = local[:, -1]
    disp = local - last[:, None]
    proj = np.einsum("tl,bljc->btjc", history_projection(positions.shape[1], n_dct), disp)
    inputs = np.concatenate([proj, last[:, None]], axis=1)
    return inputs, last - local[:, -2], last


@dataclass(frozen=True)
class MLPWeights:
    """The network: standardisation, layers, the prior's time constant, and its shapes.

    Attributes:
        layers: ``[(W (in, out), b (out,)), ...]`` float32; SiLU between layers.
        input_mean, input_std: ``(F,)`` standardisation of the flattened inputs.
        tau_frames: the damped prior's time constant (frames; 0: no prior, zero velocity).
        history_length, horizon: frames in and out.
        history_dct: DCT coefficients of the history in the input.
        options: how it was trained (kept in the file; not used at run time).
    """

    layers: tuple[tuple[np.ndarray, np.ndarray], ...]
    input_mean: np.ndarray
    input_std: np.ndarray
    tau_frames: float
    history_length: int = 50
    horizon: int = 50
    history_dct: int = HISTORY_DCT
    options: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        f = n_inputs(self.history_dct)
        out = (MEAN_DCT + SIGMA_DCT) * _COORDS
        layers = tuple((np.ascontiguousarray(w, np.float32), np.ascontiguousarray(b, np.float32)) for w, b in self.layers)
        if not layers or layers[0][0].shape[0] != f or layers[-1][0].shape[1] != out:
            raise ValueError(f"MLPWeights: the first layer must take {f} inputs and the last give {out} outputs; "
                             f"got {[w.shape for w, _ in layers]}")
        for (w, b), (w2, _) in itertools.pairwise(layers):
            if b.shape != (w.shape[1],) or w2.shape[0] != w.shape[1]:
                raise ValueError(f"MLPWeights: layer shapes don't chain: {[w.shape for w, _ in layers]}")
        if layers[-1][1].shape != (out,):
            raise ValueError("MLPWeights: the last bias has the wrong shape")
        mean = np.asarray(self.input_mean, np.float32).reshape(-1)
        std = np.asarray(self.input_std, np.float32).reshape(-1)
        if mean.shape != (f,) or std.shape != (f,) or not (std > 0).all():
            raise ValueError(f"MLPWeights: input_mean and input_std must be ({f},), the std > 0")
        if not all(np.isfinite(a).all() for lay in layers for a in lay):
            raise ValueError("MLPWeights: the layers hold a NaN or infinite weight")
        object.__setattr__(self, "layers", layers)
        object.__setattr__(self, "input_mean", mean)
        object.__setattr__(self, "input_std", std)
        object.__setattr__(self, "tau_frames", float(self.tau_frames))

    def run(self, inputs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Inputs ``(B, RECENT_FRAMES + history_dct + 1, 9, 3)`` -> the correction's and the log
        sigma's DCT coefficients, ``(B, MEAN_DCT, 27)`` and ``(B, SIGMA_DCT, 27)``, float32."""
        h = (inputs.reshape(inputs.shape[0], -1).astype(np.float32) - self.input_mean) / self.input_std
        n = len(self.layers)
        for i, (w, b) in enumerate(self.layers):
            h = h @ w + b
            if i < n - 1:
                h = h / (np.float32(1.0) + np.exp(np.minimum(-h, np.float32(80.0))))  # SiLU
        m = MEAN_DCT * _COORDS
        return h[:, :m].reshape(-1, MEAN_DCT, _COORDS), h[:, m:].reshape(-1, SIGMA_DCT, _COORDS)

    def decode_basis(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(H,)`` prior gain, ``(H, MEAN_DCT)`` and ``(H, SIGMA_DCT)`` DCT bases of the outputs."""
        return (damped_gain(self.horizon, self.tau_frames), dct_basis(self.horizon, MEAN_DCT),
                dct_basis(self.horizon, SIGMA_DCT))

    # -- files --------------------------------------------------------------------------------

    def save(self, target: str | os.PathLike[str] | IO[bytes], extra: dict[str, np.ndarray] | None = None) -> None:
        """Write an ``.npz`` (float32 arrays, a JSON header); ``extra`` arrays go along."""
        arrays: dict[str, Any] = {"input_mean": self.input_mean, "input_std": self.input_std}
        for i, (w, b) in enumerate(self.layers):
            arrays[f"w{i}"], arrays[f"b{i}"] = w, b
        head = {"format": _FORMAT, "layers": len(self.layers), "tau_frames": self.tau_frames,
                "history_length": self.history_length, "horizon": self.horizon, "history_dct": self.history_dct,
                "options": self.options}
        arrays["header"] = np.frombuffer(json.dumps(head).encode("utf-8"), dtype=np.uint8)
        for k, v in (extra or {}).items():
            arrays[f"extra_{k}"] = np.asarray(v, np.float32)
        np.savez_compressed(target, **arrays)

    @classmethod
    def load(cls, source: str | os.PathLike[str] | IO[bytes] | bytes) -> tuple[MLPWeights, dict[str, np.ndarray]]:
        """Read :meth:`save`'s file; returns the weights and the ``extra`` arrays.

        Raises:
            ValueError: a file that is not a motion-MLP weights file or has the wrong shapes.
        """
        src = io.BytesIO(source) if isinstance(source, bytes) else source
        try:
            with np.load(src, allow_pickle=False) as z:
                data = {k: z[k] for k in z.files}
            head = json.loads(bytes(data["header"]).decode("utf-8"))
        except (OSError, ValueError, KeyError) as exc:
            raise ValueError(f"not a motion-MLP weights file ({exc}); write one with "
                             "`python -m hri_gym.humans.prediction.mlp_train`") from exc
        if head.get("format") != _FORMAT:
            raise ValueError(f"motion-MLP weights of format {head.get('format')!r}; this hri_gym reads {_FORMAT!r}")
        layers = tuple((data[f"w{i}"], data[f"b{i}"]) for i in range(int(head["layers"])))
        extra = {k[6:]: v for k, v in data.items() if k.startswith("extra_")}
        w = cls(layers, data["input_mean"], data["input_std"], head["tau_frames"],
                int(head["history_length"]), int(head["horizon"]), int(head["history_dct"]), head.get("options", {}))
        return w, extra
