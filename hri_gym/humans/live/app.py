"""The ``hri-gym live`` command: the camera view with the 9-point skeleton, checks and forecast.

Shows each processed frame with the skeleton drawn on it (green: accepted; red: rejected, with
the reason), the frame rate, the check counts and, with ``--predictor``, the forecast motion of
the head and hands. The view goes to an OpenCV window when a display exists; otherwise (or with
``--show folder``) to a video ``live.mp4`` (or PNG frames with ``--png``) in ``--out``.

``--record FILE`` saves the skeleton stream (see :mod:`hri_gym.humans.live.recording`); any
recorded source replays it (``SkeletonStreamHuman``, or an env's ``human="<FILE>"`` when it
ends in ``.skeleton.csv``). ``--publish ADDRESS`` publishes the ``human_pose``,
``camera_covered`` and ``predicted_poses`` topics over ZeroMQ for an env in another process;
``--subscribe ADDRESS`` watches such a stream as an env would take it in (no camera): one line a
second with the good, malformed and flooded counts (see :mod:`hri_gym.humans.live.stream`).

Examples::

    hri-gym live                                   # a connected RealSense, default camera pose
    hri-gym live --camera session.db3 --calibration cam.json --record person.skeleton.csv
    hri-gym live --publish tcp://127.0.0.1:5556 --predictor zero
    hri-gym live --subscribe tcp://127.0.0.1:5556 --seconds 10
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from collections import deque
from pathlib import Path
from typing import Any

import numpy as np

from hri_gym.humans.live.camera import (
    CalibrationError,
    CameraError,
    CameraPose,
    Intrinsics,
    default_camera_pose,
    load_calibration,
    open_camera,
)
from hri_gym.humans.live.pose import (
    DEPTH_MODES,
    REASONS,
    LivePipeline,
    PoseConfig,
    SkeletonFrame,
    make_detector,
)
from hri_gym.humans.skeleton import HEAD, L_HAND, R_HAND, SEGMENTS, TORSO_TRIANGLE, HumanPose

__all__ = ["draw_overlay", "has_display", "main"]

_GREEN = (40, 220, 60)
_RED = (230, 40, 40)
_YELLOW = (250, 220, 40)
_CYAN = (40, 200, 230)


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="hri-gym live",
        description="Live 9-point skeletons from a RealSense camera (or a recorded session / frame "
        "folder) with MediaPipe: view, record, publish.",
    )
    p.add_argument("--camera", default=None,
                   help="'realsense' (default), 'realsense:<serial>', a session file (.db3/.bag) or a frame folder")
    p.add_argument("--calibration", type=Path, default=None,
                   help="JSON file with the camera's pose in the world frame (default: 1.3 m above the floor at the robot base, looking along +x)")
    p.add_argument("--floor-z", type=float, default=0.0,
                   help="without --calibration: the floor's height in the world frame (m), for the default camera pose")
    p.add_argument("--detector", default="mediapipe", help="'mediapipe' (legacy pose, offline) or 'tasks:<model.task>'")
    p.add_argument("--predictor", choices=["none", "zero", "constant"], default="none",
                   help="draw (and publish) the forecast motion")
    p.add_argument("--record", type=Path, default=None, help="save the skeleton stream to this file (.skeleton.csv)")
    p.add_argument("--publish", default=None, metavar="ADDRESS", help="publish the topics over ZeroMQ, e.g. tcp://127.0.0.1:5556")
    p.add_argument("--subscribe", default=None, metavar="ADDRESS",
                   help="watch a published stream instead (no camera): its message, malformed and flood counts")
    p.add_argument("--show", choices=["auto", "window", "folder", "none"], default="auto",
                   help="where the view goes (auto: a window when a display exists, else --out)")
    p.add_argument("--out", type=Path, default=Path("hri_gym_live"), help="folder for the video / PNG frames")
    p.add_argument("--png", action="store_true", help="with the folder view: PNG frames instead of live.mp4")
    p.add_argument("--every", type=int, default=1, help="with the folder view: keep every N-th frame")
    p.add_argument("--max-frames", type=int, default=None, help="stop after this many frames")
    p.add_argument("--seconds", type=float, default=None, help="stop after this many seconds")
    p.add_argument("--min-visibility", type=float, default=None, help="landmark visibility needed for a joint (default 0.3)")
    p.add_argument("--scale-range", type=float, nargs=2, default=None, metavar=("LOW", "HIGH"),
                   help="accepted scale factor range (default 0.5 2)")
    p.add_argument("--max-jump-mse", type=float, default=None, help="jump check threshold, m^2 (default 0.01)")
    p.add_argument("--depth-mode", choices=DEPTH_MODES, default=None,
                   help="per_joint (default: each joint from its own depth sample) or anchor (the thesis)")
    p.add_argument("--quiet", action="store_true", help="no per-second status line")
    return p


def has_display() -> bool:
    """Whether an OpenCV window can be shown."""
    if sys.platform in ("darwin", "win32"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def _import_cv2() -> Any:
    try:
        import cv2
    except ImportError as err:
        raise RuntimeError(f"OpenCV is needed to draw the view ({err}); install the live extra") from None
    return cv2


def _point(p: np.ndarray) -> tuple[int, int]:
    return round(float(p[0])), round(float(p[1]))


def draw_overlay(
    image: np.ndarray,
    frame: SkeletonFrame,
    *,
    intrinsics: Intrinsics | None = None,
    camera_pose: CameraPose | None = None,
    forecast: np.ndarray | None = None,
    lines: tuple[str, ...] = (),
) -> np.ndarray:
    """A copy of the RGB ``image`` with ``frame``'s skeleton, an optional ``forecast``
    (``(H, 9, 3)`` world frame: the paths of the head and hands seen in this frame) and text
    ``lines`` drawn on it."""
    cv2 = _import_cv2()
    out = np.ascontiguousarray(image).copy()
    px = frame.pixels
    color = _GREEN if frame.accepted else _RED
    shown = frame.valid if frame.accepted else np.isfinite(px).all(axis=1)
    edges = (*SEGMENTS, (TORSO_TRIANGLE[0], TORSO_TRIANGLE[2]), (TORSO_TRIANGLE[1], TORSO_TRIANGLE[2]))
    for a, b in edges:
        if shown[a] and shown[b]:
            cv2.line(out, _point(px[a]), _point(px[b]), color, 2, cv2.LINE_AA)
    for i in np.flatnonzero(shown):
        cv2.circle(out, _point(px[i]), 5, color, -1, cv2.LINE_AA)
    if forecast is not None and intrinsics is not None and camera_pose is not None:
        cam = camera_pose.to_camera(forecast)
        uv = intrinsics.project(cam)
        for joint in (HEAD, L_HAND, R_HAND):
            if not frame.valid[joint]:
                continue  # no forecast drawn for a joint not seen now
            track = uv[:, joint]
            track = track[np.isfinite(track).all(axis=1)]
            if len(track) >= 2:
                pts = np.round(track).astype(np.int32).reshape(-1, 1, 2)
                cv2.polylines(out, [pts], False, _CYAN, 2, cv2.LINE_AA)
                cv2.circle(out, _point(track[-1]), 4, _CYAN, -1, cv2.LINE_AA)
    if frame.covered:
        h, w = out.shape[:2]
        cv2.putText(out, "CAMERA COVERED", (w // 8, h // 2), cv2.FONT_HERSHEY_SIMPLEX, 1.4, _RED, 3, cv2.LINE_AA)
    for row, text in enumerate(lines):
        y = 20 + 20 * row
        cv2.putText(out, text, (8, y), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 3, cv2.LINE_AA)
        cv2.putText(out, text, (8, y), cv2.FONT_HERSHEY_SIMPLEX, 0.5, _YELLOW, 1, cv2.LINE_AA)
    return out


class _View:
    """Where the drawn frames go."""

    def __init__(self, mode: str, out: Path, png: bool, every: int) -> None:
        if mode == "auto":
            mode = "window" if has_display() else "folder"
        self.mode = mode
        self.out = out
        self.png = png
        self.every = max(int(every), 1)
        self._writer: Any = None
        self._n = 0
        self.closed_by_user = False
        self.written: list[Path] = []

    def show(self, image: np.ndarray) -> None:
        self._n += 1
        if self.mode == "none":
            return
        if self.mode == "window":
            cv2 = _import_cv2()
            try:
                cv2.imshow("hri-gym live", cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
                key = cv2.waitKey(1) & 0xFF
            except Exception as err:  # an OpenCV build without GUI support
                print(f"hri-gym live: no window ({err}); writing to {self.out}", file=sys.stderr)
                self.mode = "folder"
                return self.show(image)
            if key in (ord("q"), 27):
                self.closed_by_user = True
            return
        if (self._n - 1) % self.every:
            return
        self.out.mkdir(parents=True, exist_ok=True)
        if self.png:
            import imageio.v3 as iio

            path = self.out / f"frame_{self._n - 1:06d}.png"
            iio.imwrite(path, image)
            self.written.append(path)
            return
        if self._writer is None:
            import imageio.v2 as imageio

            path = self.out / "live.mp4"
            self._writer = imageio.get_writer(str(path), fps=30 / self.every, macro_block_size=1)
            self.written.append(path)
        self._writer.append_data(image)

    def close(self) -> None:
        if self._writer is not None:
            self._writer.close()
            self._writer = None
        if self.mode == "window":
            try:
                _import_cv2().destroyAllWindows()
            except Exception:
                pass


def _make_predictor(name: str) -> Any:
    if name == "none":
        return None
    from hri_gym.humans.prediction import ConstantVelocityPredictor, ZeroVelocityPredictor

    return ZeroVelocityPredictor() if name == "zero" else ConstantVelocityPredictor()


def _config(args: argparse.Namespace) -> PoseConfig:
    kwargs: dict[str, Any] = {}
    if args.min_visibility is not None:
        kwargs["min_visibility"] = args.min_visibility
    if args.scale_range is not None:
        kwargs["scale_range"] = tuple(args.scale_range)
    if args.max_jump_mse is not None:
        kwargs["max_jump_mse"] = args.max_jump_mse
    if args.depth_mode is not None:
        kwargs["depth_mode"] = args.depth_mode
    return PoseConfig(**kwargs)


def _watch(args: argparse.Namespace) -> int:
    """``--subscribe``: poll the stream as an env's control loop does, report once a second.
    Returns 1 when a flood or malformed messages were seen, else 0."""
    from hri_gym.humans.live.stream import PoseSubscriber

    with PoseSubscriber(args.subscribe) as sub:
        print(f"hri-gym live: watching {sub.address}")
        start = last = time.perf_counter()
        while args.seconds is None or time.perf_counter() - start < args.seconds:
            sub.poll(0.001)
            now = time.perf_counter()
            if now - last >= 1.0:
                last = now
                if not args.quiet:
                    state = "flooded" if sub.flooding else ("stale" if sub.stale() else "ok")
                    print(f"{state:8s} {sub.summary()}")
        print(f"hri-gym live: {sub.summary()} in {time.perf_counter() - start:.1f} s")
        return 1 if sub.flooded_polls or sub.bad_messages else 0


def run(args: argparse.Namespace) -> int:
    """The command's loop (start-up errors raise; see :func:`main`)."""
    if args.subscribe:
        return _watch(args)
    config = _config(args)
    camera_pose = default_camera_pose(args.floor_z) if args.calibration is None else load_calibration(args.calibration)
    if args.calibration is None:
        print("hri-gym live: no --calibration; using the default camera pose (1.3 m above the floor at the "
              "robot base, looking along +x)", file=sys.stderr)
    camera = open_camera(args.camera)
    resources: list[Any] = [camera]
    try:
        detector = make_detector(args.detector)
        resources.append(detector)
        pipeline = LivePipeline(camera, detector, camera_pose, config)
        publisher = None
        if args.publish:
            from hri_gym.humans.live.stream import PosePublisher

            publisher = PosePublisher(args.publish)
            resources.append(publisher)
            print(f"hri-gym live: publishing on {publisher.address}")
        writer = None
        if args.record is not None:
            from hri_gym.humans.live.recording import SkeletonStreamWriter

            writer = SkeletonStreamWriter(args.record, rate_hz=camera.rate_hz)
            resources.append(writer)
        predictor = _make_predictor(args.predictor)
        history = None
        if predictor is not None:
            from hri_gym.humans.prediction import PoseHistory

            history = PoseHistory(predictor.history_length, predictor.rate_hz)
        view = _View(args.show, args.out, args.png, args.every)
        resources.append(view)
        return _loop(args, pipeline, camera_pose, publisher, writer, predictor, history, view)
    finally:
        for r in reversed(resources):
            try:
                r.close()
            except Exception:
                pass


def _loop(args: argparse.Namespace, pipeline: LivePipeline, camera_pose: CameraPose, publisher: Any,
          writer: Any, predictor: Any, history: Any, view: _View) -> int:
    camera = pipeline.camera
    start = time.perf_counter()
    stamps: deque[float] = deque(maxlen=30)
    n = 0
    first_time: float | None = None
    last_status = start
    failures = 0
    while True:
        if args.max_frames is not None and n >= args.max_frames:
            break
        if args.seconds is not None and time.perf_counter() - start >= args.seconds:
            break
        try:
            frame = pipeline.step(timeout_s=1.0)
        except CameraError as err:
            print(f"hri-gym live: camera stopped: {err}", file=sys.stderr)
            failures += 1
            break
        if frame is None:
            if camera.ended:
                break
            print("hri-gym live: no frame for 1 s (camera covered or unplugged?)", file=sys.stderr)
            continue
        n += 1
        now = time.perf_counter()
        stamps.append(now)
        fps = (len(stamps) - 1) / (stamps[-1] - stamps[0]) if len(stamps) > 1 else math.nan
        if first_time is None:
            first_time = frame.time
        forecast = None
        if predictor is not None and history is not None:
            history.push(HumanPose(frame.positions, frame.valid, time=frame.time - first_time,
                                   camera_covered=frame.covered))
            try:
                prediction = predictor.predict(history.array, history.mask, made_at=frame.time - first_time)
                forecast = prediction.mean
                if publisher is not None:
                    publisher.publish_prediction(prediction, made_at=time.time())
            except ValueError:
                forecast = None  # a joint not yet seen: no forecast
        if publisher is not None:
            publisher.publish_pose(time.time(), frame.positions, frame.valid, frame.covered, frame.reason)
        if writer is not None:
            writer.write(frame.time, frame.positions, frame.valid, frame.covered, frame.reason)
        counts = pipeline.counts
        lines = (
            f"{fps:5.1f} fps  frame {n}",
            frame.summary(),
            "  ".join(f"{r} {counts[r]}" for r in REASONS if counts.get(r)),
        )
        image = pipeline.last_image.color if pipeline.last_image is not None else None
        if view.mode != "none" and image is not None:
            view.show(draw_overlay(image, frame, intrinsics=camera.intrinsics, camera_pose=camera_pose,
                                   forecast=forecast, lines=lines))
            if view.closed_by_user:
                break
        if not args.quiet and now - last_status >= 1.0:
            print(" | ".join(lines))
            last_status = now
    elapsed = time.perf_counter() - start
    counts = pipeline.counts
    print(f"hri-gym live: {n} frames in {elapsed:.1f} s ({n / elapsed if elapsed > 0 else 0:.1f} fps)")
    for reason in REASONS:
        if counts.get(reason):
            print(f"  {reason:<20} {counts[reason]}")
    if writer is not None:
        print(f"hri-gym live: skeleton stream written to {writer.path} ({writer.n_frames} frames)")
    if view.written:
        print(f"hri-gym live: view written to {view.written[0].parent}")
    return 0 if failures == 0 else 1


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``hri-gym live``; returns the exit code (2: could not start)."""
    args = _parser().parse_args(sys.argv[1:] if argv is None else argv)
    try:
        return run(args)
    except (CameraError, CalibrationError, FileNotFoundError, RuntimeError, ValueError) as err:
        print(f"hri-gym live: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
