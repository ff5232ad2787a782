"""Shared test set-up: offscreen rendering and small human fixtures."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # before anything imports mujoco's renderer

import numpy as np
import pytest
from people import STANDING


@pytest.fixture
def standing() -> np.ndarray:
    return STANDING.copy()
