"""Small synthetic people for tests (world frame, metres)."""

import numpy as np

STANDING = np.array(
    [
        [0.0, 0.0, 1.15],  # torso
        [0.0, 0.0, 1.40],  # neck
        [0.0, 0.0, 1.62],  # head
        [0.0, -0.16, 1.40],  # left shoulder (the person faces -x: their left is -y)
        [0.0, 0.16, 1.40],  # right shoulder
        [0.0, -0.18, 1.14],  # left elbow
        [0.0, 0.18, 1.14],  # right elbow
        [0.0, -0.19, 0.86],  # left hand
        [0.0, 0.19, 0.86],  # right hand
    ]
)


def walking_person(start_x: float, end_x: float, seconds: float, rate_hz: float = 30.0) -> np.ndarray:
    """A rigid standing person translated along x at constant speed, ``(T, 9, 3)``."""
    n = round(seconds * rate_hz) + 1
    xs = np.linspace(start_x, end_x, n)
    return STANDING[None] + np.stack([xs, np.zeros(n), np.zeros(n)], axis=1)[:, None, :]
