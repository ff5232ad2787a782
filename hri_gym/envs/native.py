"""MuJoCo's C API inside compiled code: the functions the fused control tick calls, and where
an ``mjData`` keeps the few scalars it reads.

The env's tick (:func:`hri_gym.envs.kernels.run_ticks`) runs many control periods in one
compiled call. It calls MuJoCo's own C functions (``mj_step``, ``mj_jacSite`` and the small
dense routines the Cartesian resolve uses) from the library the Python bindings loaded, so
every number is the one the bindings would have produced, bit for bit.

Three scalars of ``mjData`` have no array view in the bindings: ``time``, ``ncon`` and the
``contact`` pointer. :func:`data_fields` finds their byte offsets by probing (setting values
through the bindings and finding them in the struct's bytes) rather than from a copy of the
header's layout, so a MuJoCo release that reorders the struct is found, not misread; where
the probe is ambiguous the fused tick is off and the env runs its plain Python tick.
"""

from __future__ import annotations

import ctypes
import functools
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
from llvmlite import binding
from numba import types

__all__ = ["DataFields", "available", "data_fields", "data_views"]

# Pointers pass as 64-bit integers: the C calling conventions of the 64-bit platforms MuJoCo
# ships for pass both in the same integer registers.
_P, _I = types.uint64, types.int32
mj_step: Any = types.ExternalFunction("mj_step", types.void(_P, _P))
mj_jacSite: Any = types.ExternalFunction("mj_jacSite", types.void(_P, _P, _P, _P, _I))
mju_mulMatMatT: Any = types.ExternalFunction("mju_mulMatMatT", types.void(_P, _P, _P, _I, _I, _I))
mju_mulMatTVec: Any = types.ExternalFunction("mju_mulMatTVec", types.void(_P, _P, _P, _I, _I))
mju_cholFactor: Any = types.ExternalFunction("mju_cholFactor", types.int32(_P, _I, types.float64))
mju_cholSolve: Any = types.ExternalFunction("mju_cholSolve", types.void(_P, _P, _P, _I))
mju_mat2Quat: Any = types.ExternalFunction("mju_mat2Quat", types.void(_P, _P))
memcpy: Any = types.ExternalFunction("memcpy", types.void(_P, _P, types.uint64))
mj_kinematics: Any = types.ExternalFunction("mj_kinematics", types.void(_P, _P))
mj_comPos: Any = types.ExternalFunction("mj_comPos", types.void(_P, _P))
#: libc's ``clock_gettime(clock, struct timespec *)`` (Linux: two int64, seconds and nanoseconds).
clock_gettime: Any = types.ExternalFunction("clock_gettime", types.int32(_I, _P))


@functools.cache
def _library() -> Path | None:
    """The MuJoCo library the bindings loaded, made visible to compiled code (None if absent)."""
    folder = Path(mujoco.__file__).parent
    names = sorted(folder.glob("libmujoco.so*")) + sorted(folder.glob("libmujoco*.dylib"))
    names += sorted(folder.glob("mujoco.dll"))
    if not names or ctypes.sizeof(ctypes.c_void_p) != 8:
        return None
    try:
        binding.load_library_permanently(str(names[0]))
    except RuntimeError:
        return None
    return names[0]


@dataclass(frozen=True)
class DataFields:
    """Byte offsets in ``mjData`` of ``time`` (double), ``ncon`` (int) and ``contact``
    (``mjContact*``), and of ``geom[2]`` in one ``mjContact`` of ``contact_size`` bytes."""

    time: int
    ncon: int
    contact: int
    contact_geom: int
    contact_size: int


_PROBE_XML = """
<mujoco>
  <worldbody>
    <geom name="floor" type="plane" size="2 2 0.1"/>
    <body pos="0 0 0.05"><freejoint/>{spheres}</body>
  </worldbody>
</mujoco>
"""
_PROBE_SPHERES = 12


def _read(address: int, size: int) -> bytes:
    return ctypes.string_at(address, size)


def _find(d: mujoco.MjData, value: np.generic, start: int, limit: int = 1 << 20) -> list[int]:
    """Aligned offsets at or after ``start`` (aligned itself) where ``d``'s struct holds
    ``value``; read in 512-byte steps, stopping at the first step with a match, so never
    far past the struct's end."""
    step = 512
    for lo in range(start, limit, step):
        chunk = np.frombuffer(_read(d._address + lo, step), dtype=value.dtype)
        hits = np.flatnonzero(chunk == value)
        if hits.size:
            return [lo + value.nbytes * int(i) for i in hits]
    return []


@functools.cache
def data_fields() -> DataFields | None:
    """The offsets, probed once per process on a small model (None where the probe fails)."""
    if _library() is None:
        return None
    try:
        return _probe()
    except Exception:  # any failure leaves the plain tick, which needs none of this
        return None


def _probe() -> DataFields | None:
    spheres = "".join(f'<geom size="0.1" pos="{0.25 * i} 0 0" condim="3"/>' for i in range(_PROBE_SPHERES))
    m = mujoco.MjModel.from_xml_string(_PROBE_XML.format(spheres=spheres))
    d = mujoco.MjData(m)
    d.time = 8191.0078125  # exact in binary and unlike anything else in a fresh mjData
    times = _find(d, np.float64(d.time), 0)
    if len(times) != 1:
        return None
    time = times[0]
    # ncon: the int before time that follows the contact count (12, 9 and 5 touching spheres,
    # one body and one island, so that no other count equals it in all three).
    header = time - 512 if time >= 512 else 0
    candidates: set[int] | None = None
    contact_ptr, geom_off, size = -1, -1, -1
    sphere0 = m.ngeom - _PROBE_SPHERES
    for k in (12, 9, 5):
        touching = [1] * k + [0] * (_PROBE_SPHERES - k)
        m.geom_contype[sphere0:] = touching
        m.geom_conaffinity[sphere0:] = touching
        mujoco.mj_forward(m, d)
        if d.ncon != k:
            return None
        raw = np.frombuffer(_read(d._address + header, time - header), dtype=np.int32)
        found = {header + 4 * int(i) for i in np.flatnonzero(raw == k)}
        candidates = found if candidates is None else candidates & found
        geom_view = d.contact.geom
        address = int(d.contact.dist.ctypes.data)  # dist is the struct's first field
        # The first field after the header that holds the contacts' address in every state. In
        # MuJoCo 3-4 that is the arena's own pointer (the contacts open the arena), which the
        # read stops at, well inside the struct; ``contact`` itself comes ~1.2 KB later.
        hits = _find(d, np.uint64(address), time)
        if not hits or (contact_ptr >= 0 and hits[0] != contact_ptr):
            return None
        contact_ptr = hits[0]
        geom_off, size = int(geom_view.ctypes.data) - address, int(geom_view.strides[0])
    if candidates is None or len(candidates) != 1:
        return None
    return DataFields(time, candidates.pop(), contact_ptr, geom_off, size)


def available() -> bool:
    """Whether the fused tick can run here (the library is visible and the probe succeeded)."""
    return data_fields() is not None


def data_views(d: mujoco.MjData) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(time (1,) float64, ncon (1,) int32, contact pointer (1,) uint64)``: live views into
    ``d``'s struct (valid while ``d`` lives; the caller keeps ``d``)."""
    f = data_fields()
    if f is None:
        raise RuntimeError("the fused tick is not available here (see hri_gym.envs.native.available)")
    base = d._address
    time = np.ctypeslib.as_array((ctypes.c_double * 1).from_address(base + f.time))
    ncon = np.ctypeslib.as_array((ctypes.c_int32 * 1).from_address(base + f.ncon))
    contact = np.ctypeslib.as_array((ctypes.c_uint64 * 1).from_address(base + f.contact))
    return time, ncon, contact
