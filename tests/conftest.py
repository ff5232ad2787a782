"""Shared test set-up: offscreen rendering and small human fixtures, and the skips for what a
machine may lack (the recorded data, an offscreen GL context)."""

import hashlib
import os
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")  # before anything imports mujoco's renderer

import numpy as np
import pytest
from people import STANDING

_PACKAGE = Path(__file__).resolve().parent.parent / "hri_gym"


def _drop_stale_numba_caches() -> None:
    """Delete the package's numba caches when any of its sources changed since they were made.

    numba keys a function's cache on its own file only: a kernel that calls one from another
    file keeps the callee's old machine code after that file is edited (a changed array layout
    then reads garbage). Tests must run what the sources say, so a changed source drops them all.
    """
    sources = sorted(_PACKAGE.rglob("*.py"))
    stamp = hashlib.sha256()
    for path in sources:
        info = path.stat()
        stamp.update(f"{path}:{info.st_mtime_ns}:{info.st_size}\n".encode())
    record = _PACKAGE / "__pycache__" / "numba-sources.stamp"
    if record.is_file() and record.read_text() == stamp.hexdigest():
        return
    for cached in [*_PACKAGE.rglob("*.nbi"), *_PACKAGE.rglob("*.nbc")]:
        cached.unlink(missing_ok=True)
    record.parent.mkdir(exist_ok=True)
    record.write_text(stamp.hexdigest())


_drop_stale_numba_caches()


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
