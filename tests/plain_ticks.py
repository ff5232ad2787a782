"""Counting the ticks an env runs in its plain Python tick (the rest run in its fused loop)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np


def count_plain_ticks(env: Any) -> Callable[[], int]:
    """Wrap ``env``'s plain tick to count its calls; returns the function that reads the count."""
    base = env.unwrapped
    plain = base._control_tick
    count = 0

    def counted(motion: np.ndarray) -> bool:
        nonlocal count
        count += 1
        return bool(plain(motion))

    base._control_tick = counted
    return lambda: count
