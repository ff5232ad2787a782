"""Colour + aligned depth frames, camera intrinsics and the camera's pose in the world frame.

Frame sources (all give :class:`CameraFrame`: RGB ``uint8`` colour and depth in metres, aligned
pixel for pixel, with a capture time):

* :class:`~hri_gym.humans.live.camera.realsense.RealSenseCamera`: a connected Intel RealSense camera,
  or a recorded session file (``.bag`` or ``.db3``, as the RealSense Viewer, ``rs-record`` or
  :func:`~hri_gym.humans.live.camera.realsense.record_session` write them) played back through
  pyrealsense2's pipeline;
* :class:`FolderCamera`: a folder of colour images (or one video file) with a depth array per
  frame, for users without a RealSense (format below);
* :class:`ArrayCamera`: frames already in memory (tests, benchmarks).

:func:`open_camera` picks one from a string (``"realsense"``, ``"realsense:<serial>"``, a session
file, a folder).

Frames. The camera frame is the optical frame of the colour camera (RealSense and OpenCV
convention): x to the image's right, y down, z along the optical axis, metres.
:class:`CameraPose` is the camera's pose in the robot's world frame (``p_world = R p_cam + t``),
read from a calibration file by :func:`load_calibration`:

.. code-block:: json

    {"format": "hri-gym camera calibration v1",
     "T_world_camera": [[r00, r01, r02, tx], [r10, r11, r12, ty], [r20, r21, r22, tz], [0, 0, 0, 1]]}

or ``{"position": [x, y, z], "quaternion_wxyz": [w, x, y, z]}`` instead of the matrix, or
``{"position": [x, y, z], "look_at": [x, y, z]}`` (a level camera looking at a point).

Folder format (:class:`FolderCamera`)::

    <folder>/intrinsics.json    {"width": W, "height": H, "fx": .., "fy": .., "cx": .., "cy": ..,
                                 "rate_hz": 30 (optional), "depth_scale": 0.001 (optional)}
    <folder>/color_000000.png   colour images (png/jpg, RGB), sorted by name ...
    <folder>/color.mp4          ... or one video file (mp4/avi/mkv/mov)
    <folder>/depth_000000.npy   depth per frame: float (metres) or integer (depth units of
                                depth_scale metres, default 1 mm), or a 16-bit PNG
                                depth_000000.png ...
    <folder>/depth.npy          ... or all frames in one (T, H, W) array
    <folder>/times.txt          optional: one capture time (s) per line

Depth 0 (or NaN) means "no depth at this pixel".
"""


from __future__ import annotations

from hri_gym.humans.live.camera.calibration import DEFAULT_CAMERA_HEIGHT as DEFAULT_CAMERA_HEIGHT
from hri_gym.humans.live.camera.calibration import DEFAULT_CAMERA_POSE as DEFAULT_CAMERA_POSE
from hri_gym.humans.live.camera.calibration import CameraPose as CameraPose
from hri_gym.humans.live.camera.calibration import default_camera_pose as default_camera_pose
from hri_gym.humans.live.camera.calibration import load_calibration as load_calibration
from hri_gym.humans.live.camera.calibration import look_at as look_at
from hri_gym.humans.live.camera.calibration import save_calibration as save_calibration
from hri_gym.humans.live.camera.intrinsics import CALIBRATION_FORMAT as CALIBRATION_FORMAT
from hri_gym.humans.live.camera.intrinsics import IMAGE_SUFFIXES as IMAGE_SUFFIXES
from hri_gym.humans.live.camera.intrinsics import LIVE_INSTALL_HINT as LIVE_INSTALL_HINT
from hri_gym.humans.live.camera.intrinsics import MAX_CAMERA_DISTANCE as MAX_CAMERA_DISTANCE
from hri_gym.humans.live.camera.intrinsics import MAX_FRAME_GAP_S as MAX_FRAME_GAP_S
from hri_gym.humans.live.camera.intrinsics import RATE_RANGE_HZ as RATE_RANGE_HZ
from hri_gym.humans.live.camera.intrinsics import SESSION_SUFFIXES as SESSION_SUFFIXES
from hri_gym.humans.live.camera.intrinsics import VIDEO_SUFFIXES as VIDEO_SUFFIXES
from hri_gym.humans.live.camera.intrinsics import CalibrationError as CalibrationError
from hri_gym.humans.live.camera.intrinsics import CameraError as CameraError
from hri_gym.humans.live.camera.intrinsics import CameraFrame as CameraFrame
from hri_gym.humans.live.camera.intrinsics import Intrinsics as Intrinsics
from hri_gym.humans.live.camera.intrinsics import depth_to_metres as depth_to_metres
from hri_gym.humans.live.camera.realsense import RealSenseCamera, import_realsense, record_session
from hri_gym.humans.live.camera.sources import ArrayCamera as ArrayCamera
from hri_gym.humans.live.camera.sources import FolderCamera as FolderCamera
from hri_gym.humans.live.camera.sources import FrameSource as FrameSource
from hri_gym.humans.live.camera.sources import open_camera as open_camera
from hri_gym.humans.live.camera.sources import read_times as read_times
from hri_gym.humans.live.camera.sources import write_folder as write_folder

__all__ = [
    "DEFAULT_CAMERA_HEIGHT",
    "DEFAULT_CAMERA_POSE",
    "ArrayCamera",
    "CalibrationError",
    "CameraError",
    "CameraFrame",
    "CameraPose",
    "FolderCamera",
    "FrameSource",
    "Intrinsics",
    "RealSenseCamera",
    "default_camera_pose",
    "import_realsense",
    "load_calibration",
    "look_at",
    "open_camera",
    "record_session",
    "save_calibration",
    "write_folder",
]
