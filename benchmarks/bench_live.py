"""Frame rate of the live skeleton pipeline (MediaPipe + depth + checks) at 640 x 480 on the CPU.

Run ``python -m benchmarks.bench_live [--frames 150]`` with the live extra and
scikit-image installed. The frames are scikit-image's astronaut photograph on a 640 x 480
canvas, moving a few pixels per frame so MediaPipe tracks (its video mode), with a synthetic
depth image (the person at 1.6 m before a wall at 3 m). Rows:

* ``detect``: MediaPipe's pose landmarks alone (tracking);
* ``depth + checks``: the skeleton builder alone (Table 3.1 mapping, per-joint depth, scale,
  checks of thesis 3.5, world transform), and ``(anchor)``: the same with the thesis's
  ``depth_mode="anchor"``;
* ``pipeline (memory)``: frames from memory through detector and builder;
* ``pipeline (session file)``: the same frames recorded to a RealSense ``.db3`` session and
  played back through pyrealsense2 (decoding included);
* ``nobody in view``: a blank scene, where MediaPipe runs its person detector on every frame
  and the covered-camera check looks at the depth image.

The target is 15 Hz (the thesis ran 30 Hz on an 8-thread i7).

Two measurements besides the speed:

* ``--accuracy N``: the per-joint 3D accuracy table of both depth modes on N rendered scenes per
  family (:mod:`hri_gym.humans.live.accuracy`; numpy only, no MediaPipe);
* ``--pose2sim WHEEL``: both depth modes on the four real, calibrated demo videos in the
  pose2sim wheel (``pip download --no-deps pose2sim -d /tmp/pose2sim``; read from the wheel,
  never copied into the project): frame outcomes, and accuracy against a multi-view reference
  (:mod:`benchmarks.live_pose2sim` says how, and what that reference is not).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

TARGET_HZ = 15.0


def _frames(n: int) -> tuple[list[np.ndarray], np.ndarray]:
    from skimage import data

    from hri_gym.humans.live.synthetic import paste_image

    photo = data.astronaut()
    shifts = np.round(30 * np.sin(np.arange(n) / 15)).astype(int)
    colors = [paste_image(photo, 640, 480, shift=(int(s), 0)) for s in shifts]
    depth = np.full((480, 640), 3.0, dtype=np.float32)
    depth[:, 80:560] = 1.6
    return colors, depth


def _row(name: str, seconds: list[float]) -> str:
    s = np.asarray(seconds) * 1000
    mean = float(s.mean())
    hz = 1000.0 / mean
    return f"{name:<26} {len(s):>6} {mean:8.1f} {np.percentile(s, 50):8.1f} {np.percentile(s, 95):8.1f} {hz:8.1f}  {'yes' if hz >= TARGET_HZ else 'NO'}"


def _timed_pipeline(pipe, n: int) -> list[float]:
    out = []
    for _ in range(n):
        t0 = time.perf_counter()
        frame = pipe.step()
        out.append(time.perf_counter() - t0)
        if frame is None:
            break
    return out


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=150, help="frames per row (after 10 warm-up frames)")
    parser.add_argument("--no-session", action="store_true", help="skip the RealSense session row")
    parser.add_argument("--accuracy", type=int, metavar="N", help="print the accuracy table (N scenes per family)")
    parser.add_argument("--pose2sim", metavar="WHEEL", help="print frame outcomes on the pose2sim wheel's videos")
    args = parser.parse_args(argv)
    if args.accuracy or args.pose2sim:
        if args.accuracy:
            from hri_gym.humans.live.accuracy import format_table, measure_accuracy

            print(f"rendered scenes, {args.accuracy} per family, detector error model and depth noise:")
            print(format_table(measure_accuracy(args.accuracy)))
            print("\nthe same scenes, perfect detector and noise-free depth:")
            print(format_table(measure_accuracy(args.accuracy, noise=False)))
        if args.pose2sim:
            from .live_pose2sim import report

            print(report(args.pose2sim))
        return
    from hri_gym.humans.live.camera import ArrayCamera, Intrinsics
    from hri_gym.humans.live.pose import LivePipeline, MediaPipePose, PoseConfig, SkeletonBuilder

    n, warm = args.frames, 10
    colors, depth = _frames(n + warm)
    intr = Intrinsics.from_fov(640, 480, 45.0)
    rows: list[str] = []

    det = MediaPipePose()
    detect_s, landmarks = [], []
    for k, img in enumerate(colors):
        t0 = time.perf_counter()
        lm = det.detect(img, k / 30)
        if k >= warm:
            detect_s.append(time.perf_counter() - t0)
            landmarks.append(lm)
    found = sum(lm is not None for lm in landmarks)
    rows.append(_row("detect (MediaPipe)", detect_s))

    accepted = 0
    for mode, label in (("per_joint", "depth + checks"), ("anchor", "depth + checks (anchor)")):
        builder = SkeletonBuilder(intr, config=PoseConfig(depth_mode=mode))
        build_s = []
        for k, lm in enumerate(landmarks):
            t0 = time.perf_counter()
            f = builder.build(lm, depth, k / 30)
            build_s.append(time.perf_counter() - t0)
            accepted += f.accepted if mode == "per_joint" else 0
        rows.append(_row(label, build_s))

    det.reset()
    pipe = LivePipeline(ArrayCamera(colors, depth, intr), det)
    _timed_pipeline(pipe, warm)
    mem_s = _timed_pipeline(pipe, n)
    rows.append(_row("pipeline (memory)", mem_s))

    if not args.no_session:
        try:
            from hri_gym.humans.live.camera import RealSenseCamera, record_session

            with tempfile.TemporaryDirectory() as tmp:
                path = record_session(Path(tmp) / "bench.db3", [(c, depth) for c in colors], intr)
                det.reset()
                pipe = LivePipeline(RealSenseCamera(path), det)
                _timed_pipeline(pipe, warm)
                rows.append(_row("pipeline (session file)", _timed_pipeline(pipe, n)))
                pipe.camera.close()
        except Exception as err:  # pyrealsense2 missing: say so, keep the other rows
            print(f"(session file row skipped: {err})", file=sys.stderr)

    det.reset()
    blank = [np.full((480, 640, 3), 110, dtype=np.uint8)] * (n + warm)
    pipe = LivePipeline(ArrayCamera(blank, np.full((480, 640), 3.0, np.float32), intr), det)
    _timed_pipeline(pipe, warm)
    rows.append(_row("nobody in view", _timed_pipeline(pipe, n)))
    det.close()

    print(f"live pipeline at 640x480, {os.cpu_count()} CPU threads, MediaPipe legacy pose (full model), "
          f"{n} frames per row")
    print(f"person found in {found}/{len(landmarks)} frames, accepted {accepted}/{len(landmarks)}")
    header = f"{'stage':<26} {'frames':>6} {'mean ms':>8} {'p50 ms':>8} {'p95 ms':>8} {'Hz':>8}  >= {TARGET_HZ:g} Hz"
    print(header)
    print("-" * len(header))
    for r in rows:
        print(r)


if __name__ == "__main__":
    main()
