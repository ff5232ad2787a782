"""Live human skeletons from an RGB-D camera (thesis chapter 3), testable without the camera.

The flow, one module per stage:

* :mod:`~hri_gym.humans.live.camera`: colour + aligned depth frames from a RealSense camera, a
  recorded RealSense session file, a folder of images with depth arrays, or arrays in memory;
  the camera intrinsics and the camera's pose in the robot's world frame (calibration file).
* :mod:`~hri_gym.humans.live.camera.realsense`: RealSense cameras and session files (``.bag``,
  ``.db3``) through pyrealsense2's pipeline, deterministic frame-by-frame playback.
* :mod:`~hri_gym.humans.live.pose`: MediaPipe's 33 landmarks -> the 9-point skeleton (thesis
  Table 3.1), anchored in 3D by the depth image (3.4), scaled by eq. 3.1, each joint placed by
  its own depth sample where it is consistent (:mod:`~hri_gym.humans.live.depth`, beyond the
  thesis), checked (3.5) and moved to the world frame.
* :mod:`~hri_gym.humans.live.synthetic` and :mod:`~hri_gym.humans.live.accuracy`: rendered
  bodies with known answers, and the per-joint accuracy table of both depth modes.
* :mod:`~hri_gym.humans.live.stream`: the ``human_pose`` / ``predicted_poses`` /
  ``camera_covered`` topics over ZeroMQ, with a timeout that counts as a covered camera.
* :mod:`~hri_gym.humans.live.source`: :class:`LiveHuman`, the :class:`HumanSource` the
  environments and the safety filter use (in-process or subscribed).
* :mod:`~hri_gym.humans.live.recording`: the skeleton stream file ``hri-gym live --record``
  writes, and the source that replays it (numpy only).
* :mod:`~hri_gym.humans.live.app`: the ``hri-gym live`` command.

Importing this package is light: pyrealsense2, mediapipe, OpenCV and pyzmq (the ``live`` extra)
are imported only where they are used.
"""

from hri_gym.humans.live.camera import (
    CalibrationError,
    CameraError,
    CameraPose,
    Intrinsics,
    default_camera_pose,
    load_calibration,
    look_at,
    open_camera,
)
from hri_gym.humans.live.pose import LivePipeline, PoseConfig, SkeletonBuilder, SkeletonFrame
from hri_gym.humans.live.recording import (
    SKELETON_STREAM_SUFFIX,
    SkeletonStreamHuman,
    SkeletonStreamWriter,
    load_skeleton_stream,
)
from hri_gym.humans.live.source import LiveHuman, is_live_name, make_live_human

__all__ = [
    "SKELETON_STREAM_SUFFIX",
    "CalibrationError",
    "CameraError",
    "CameraPose",
    "Intrinsics",
    "LiveHuman",
    "LivePipeline",
    "PoseConfig",
    "SkeletonBuilder",
    "SkeletonFrame",
    "SkeletonStreamHuman",
    "SkeletonStreamWriter",
    "default_camera_pose",
    "is_live_name",
    "load_calibration",
    "load_skeleton_stream",
    "look_at",
    "make_live_human",
    "open_camera",
]
