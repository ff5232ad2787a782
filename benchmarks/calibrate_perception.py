"""Calibrate the perception model (:class:`hri_gym.humans.perception.PerceptionModel`) on real data.

Usage::

    pip download --no-deps pose2sim -d /tmp/pose2sim        # once: the videos (BSD-3-Clause)
    nice -n 10 python -m benchmarks.calibrate_perception [--wheel /tmp/pose2sim/...whl] [--frames 150]

What it measures, and where each number of ``hri_gym/data/perception.json`` comes from:

- **Landmark jitter and dropouts**: the live pipeline's detection stage
  (:class:`hri_gym.humans.live.pose.MediaPipePose`, tracking mode, the "full" model) on the real
  60 fps videos of one person that the PyPI wheel of ``pose2sim`` ships
  (``Pose2Sim/Demo_SinglePerson/videos/cam01.mp4`` to ``cam04.mp4``, 100 frames each, four
  views of the same 1.7 s), read from the wheel at run time, never copied into the project.
  Each of the 9 skeleton joints (thesis Table 3.1 mapping) is a
  time series of MediaPipe's metric "world" landmarks; its jitter is the residual from a
  centred quadratic fit over :data:`WINDOW` frames (a person's motion is smooth at that scale),
  divided by ``sqrt(1 - h)``, ``h`` the fit's leverage at the centre, so white noise of std
  sigma gives sigma back. ``noise_std`` is the RMS over joints and axes; ``anchor_std`` the
  same for the left shoulder's pixel position (the anchor: it places the skeleton laterally),
  turned into metres at the person by the frame's shoulder width in metres (world landmarks)
  over its width in pixels.
  ``drop_rate`` is the fraction of frames without a detection, ``joint_loss_rate`` the fraction
  of joints not observed (:meth:`SkeletonBuilder.observed`) in frames with one.
- **Depth noise**: Intel's published depth RMS error model for the D4xx stereo cameras
  (Intel RealSense "Tuning depth cameras for best performance" white paper, and the D400
  datasheet): ``RMS(Z) = Z^2 * subpixel / (f * B)``, with ``subpixel`` = 0.08 (Intel's typical
  value), ``B`` = 50 mm (D435 baseline) and ``f`` = 390.4 px, the depth focal length stored in a
  real D435 recording at 640x480 (``/work/shared/data/camera/d435_office_640x480.bag``, SOURCE.md
  there). ``depth_rms_1m = 0.08 / (390.4 * 0.050) = 4.10 mm``: 16.4 mm at 2 m.
- **Latency, capture to skeleton**: the median wall time of the detection stage per frame here,
  plus one frame of the 30 Hz camera (the frame is read out after its exposure), rounded.

The values in ``hri_gym/data/perception.json`` (this script on 2026-12-17, 400 frames, on the
shared 2-core machine while other jobs ran; rerunning rewrites the file):

- ``noise_std`` 0.0331 m (per axis x/y/z 0.039 / 0.033 / 0.025 m; per joint, torso to hands:
  0.003, 0.006, 0.024 (head), 0.015, 0.014 (shoulders), 0.036, 0.033 (elbows), 0.058, 0.056 m
  (hands), over 346 frames with every joint observed);
- ``anchor_std`` 0.0165 m; ``joint_loss_rate`` 0.0083; ``drop_rate`` 0 (every frame had a
  detection: one person, well lit, in view);
- ``depth_rms_1m`` 0.0041 m;
- ``latency`` 0.101 s (detection median 67.6 ms, 95th percentile 171 ms, plus 33 ms; it depends
  on the machine and its load: 54.6 ms median in an earlier run here).
"""

from __future__ import annotations

import argparse
import glob
import json
import os
import tempfile
import time
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

#: Frames of the centred quadratic fit the jitter is measured against (at 60 fps: 0.1 s).
WINDOW = 7
VIDEOS = tuple(f"Pose2Sim/Demo_SinglePerson/videos/cam0{i}.mp4" for i in (1, 2, 3, 4))
VIDEO_RATE_HZ = 60.0
#: Intel's depth RMS model for a D435 (see the module docstring).
SUBPIXEL = 0.08
BASELINE_M = 0.050
DEPTH_FOCAL_PX = 390.4
CAMERA_RATE_HZ = 30.0
OUT = Path(__file__).resolve().parent.parent / "hri_gym" / "data" / "perception.json"


def find_wheel(given: str | None) -> Path:
    """The pose2sim wheel: ``given`` or the newest under /tmp/pose2sim; a clear error otherwise."""
    if given:
        path = Path(given)
    else:
        found = sorted(glob.glob("/tmp/pose2sim/pose2sim-*.whl"))
        if not found:
            raise SystemExit(
                "no pose2sim wheel in /tmp/pose2sim; get it with "
                "`pip download --no-deps pose2sim -d /tmp/pose2sim` or pass --wheel"
            )
        path = Path(found[-1])
    if not path.is_file():
        raise SystemExit(f"pose2sim wheel {path} does not exist")
    return path


def jitter(series: np.ndarray, window: int = WINDOW) -> np.ndarray:
    """Per-sample residuals ``(N - window + 1, ...)`` of ``series (N, ...)`` from a centred
    quadratic fit, scaled so white noise of std sigma has residual std sigma."""
    t = np.arange(window, dtype=float) - (window - 1) / 2
    a = np.stack([np.ones_like(t), t, t**2], axis=1)
    hat = a @ np.linalg.pinv(a)  # (W, W) projection onto quadratics
    c = (window - 1) // 2
    weights = np.eye(window)[c] - hat[c]  # residual at the centre
    leverage = hat[c, c]
    n = len(series)
    out = np.stack([np.tensordot(weights, series[i : i + window], axes=1) for i in range(n - window + 1)])
    return out / np.sqrt(1.0 - leverage)


def measure_video(path: str, frames: int) -> dict[str, Any]:
    """Run the detection stage on the first ``frames`` frames of one video."""
    import cv2

    from hri_gym.humans.live.camera import Intrinsics
    from hri_gym.humans.live.pose import MediaPipePose, SkeletonBuilder, map_landmarks

    cap = cv2.VideoCapture(path)
    if not cap.isOpened():
        raise SystemExit(f"cannot open video {path}")
    width, height = int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT))
    builder = SkeletonBuilder(Intrinsics.from_fov(width, height, 60.0))
    detector = MediaPipePose()
    world: list[np.ndarray] = []
    pixels: list[np.ndarray] = []
    observed: list[np.ndarray] = []
    detected: list[bool] = []
    times: list[float] = []
    while len(detected) < frames:
        ok, bgr = cap.read()
        if not ok:
            break
        rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
        t0 = time.perf_counter()
        lm = detector.detect(rgb, len(detected) / VIDEO_RATE_HZ)
        times.append(time.perf_counter() - t0)
        detected.append(lm is not None)
        if lm is None:
            world.append(np.full((9, 3), np.nan))
            pixels.append(np.full((9, 2), np.nan))
            observed.append(np.zeros(9, dtype=bool))
            continue
        world.append(map_landmarks(lm.world))
        pixels.append(map_landmarks(lm.pixels))
        observed.append(builder.observed(lm))
    detector.close()
    cap.release()
    return {
        "size": (width, height),
        "world": np.array(world),
        "pixels": np.array(pixels),
        "observed": np.array(observed),
        "detected": np.array(detected),
        "detect_s": np.array(times),
    }


def summarise(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """The calibration from the per-video measurements."""
    from hri_gym.humans.skeleton import L_SHOULDER, R_SHOULDER

    res_world, res_px = [], []
    for r in runs:
        ok = r["detected"] & r["observed"].all(axis=1)
        # Jitter only over runs of frames with every joint observed, long enough for a fit.
        idx = np.flatnonzero(ok)
        splits = np.split(idx, np.flatnonzero(np.diff(idx) > 1) + 1)
        for run in splits:
            if len(run) >= WINDOW + 2:
                res_world.append(jitter(r["world"][run]))  # (n, 9, 3)
                px, w = r["pixels"][run], r["world"][run]
                m_per_px = np.linalg.norm(w[:, L_SHOULDER] - w[:, R_SHOULDER], axis=1) / np.linalg.norm(
                    px[:, L_SHOULDER] - px[:, R_SHOULDER], axis=1
                )
                c = (WINDOW - 1) // 2
                res_px.append(jitter(px[:, L_SHOULDER]) * m_per_px[c : len(run) - c, None])
    if not res_world:
        raise SystemExit("no run of frames with every joint observed: nothing to measure jitter on")
    rw, rp = np.concatenate(res_world), np.concatenate(res_px)
    detected = np.concatenate([r["detected"] for r in runs])
    observed = np.concatenate([r["observed"][r["detected"]] for r in runs])
    detect_s = np.concatenate([r["detect_s"] for r in runs])
    per_joint = np.sqrt(np.mean(rw**2, axis=(0, 2)))
    latency = float(np.median(detect_s)) + 1.0 / CAMERA_RATE_HZ
    return {
        "noise_std": round(float(np.sqrt(np.mean(rw**2))), 5),
        "noise_std_per_joint": [round(float(v), 5) for v in per_joint],
        "anchor_std": round(float(np.sqrt(np.mean(rp**2))), 5),
        "joint_loss_rate": round(float(1.0 - observed.mean()), 4) if len(observed) else 0.0,
        "drop_rate": round(float(1.0 - detected.mean()), 4),
        "depth_rms_1m": round(SUBPIXEL / (DEPTH_FOCAL_PX * BASELINE_M), 6),
        "latency": round(latency, 3),
        "measured": {
            "frames": len(detected),
            "videos": [os.path.basename(v) for v in VIDEOS],
            "video_size": list(runs[0]["size"]),
            "jitter_frames": len(rw),
            "noise_std_per_axis": [round(float(v), 5) for v in np.sqrt(np.mean(rw**2, axis=(0, 1)))],
            "detect_ms_median": round(1e3 * float(np.median(detect_s)), 1),
            "detect_ms_p95": round(1e3 * float(np.percentile(detect_s, 95)), 1),
            "method": "benchmarks/calibrate_perception.py (MediaPipePose on the 60 fps pose2sim "
            "Demo_SinglePerson videos; Intel D4xx depth RMS model; detect time + 1 camera frame)",
        },
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--wheel", default=None, help="the pose2sim wheel (default: /tmp/pose2sim/pose2sim-*.whl)")
    p.add_argument("--frames", type=int, default=100, help="frames per video (each has 100)")
    p.add_argument("--out", type=Path, default=OUT, help=f"where to write the calibration (default {OUT})")
    args = p.parse_args(argv)
    wheel = find_wheel(args.wheel)
    runs = []
    with zipfile.ZipFile(wheel) as z, tempfile.TemporaryDirectory() as tmp:
        for name in VIDEOS:
            path = Path(tmp) / Path(name).name
            path.write_bytes(z.read(name))
            runs.append(measure_video(str(path), args.frames))
            path.unlink()
    cal = summarise(runs)
    args.out.write_text(json.dumps(cal, indent=1) + "\n")
    print(json.dumps(cal, indent=1))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
