"""Kept for old imports: the RealSense source lives in :mod:`hri_gym.humans.live.camera.realsense`."""

from hri_gym.humans.live.camera.realsense import (
    COLOR_FORMATS,
    RealSenseCamera,
    import_realsense,
    record_session,
)

__all__ = ["COLOR_FORMATS", "RealSenseCamera", "import_realsense", "record_session"]
