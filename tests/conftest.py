"""Shared test set-up: offscreen rendering and small human fixtures, and the skips for what a
machine may lack (the recorded data, an offscreen GL context)."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # before anything imports mujoco's renderer

import numpy as np
import pytest
from people import STANDING


@pytest.fixture
def standing() -> np.ndarray:
    return STANDING.copy()


@pytest.fixture(scope="session")
def recorded_clips() -> set[str]:
    """The recorded clips in the data folder (``HRI_GYM_DATA``); skips where there are none
    (CI sets the variable whether or not the folder is there)."""
    from hri_gym.humans.datasets import list_clips

    try:
        return set(list_clips())
    except FileNotFoundError:
        pytest.skip("no recorded human-motion data here (set HRI_GYM_DATA to a folder with it)")


@pytest.fixture(scope="session")
def offscreen_rendering() -> None:
    """Skips where MuJoCo cannot open an offscreen context (no EGL library, no GPU driver)."""
    import mujoco

    try:
        renderer = mujoco.Renderer(mujoco.MjModel.from_xml_string("<mujoco/>"), 8, 8)
    except Exception as err:  # the GL back end's own error types differ
        pytest.skip(f"no offscreen rendering here ({type(err).__name__}: {err}); "
                    "MUJOCO_GL=egl needs libEGL (Debian: libegl1)")
    renderer.close()
