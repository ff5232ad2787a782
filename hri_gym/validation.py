"""Small argument checks shared across the package: positive numbers, finite vectors,
safe distances, robot entities, sort keys and "did you mean" hints.

Each raises ``ValueError`` with a message naming the argument and what it got.
"""

from __future__ import annotations

import difflib
import math
import re
from collections.abc import Iterable, Mapping
from typing import Any

import numba
import numpy as np
import numpy.typing as npt

from hri_gym.constants import ENTITY_NAMES, REGIONS

__all__ = ["check_d_safe", "check_entities", "did_you_mean", "finite_vector", "natural_key", "positive"]


def positive(value: Any, name: str, unit: str = "") -> float:
    """``value`` as a positive, finite float, or ``ValueError`` naming ``name`` (and ``unit``)."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number; got {value!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise ValueError(f"{name} must be positive and finite{f' ({unit})' if unit else ''}; got {value!r}")
    return v


def natural_key(text: str) -> list[int | str]:
    """Sort key that orders embedded numbers by value: ``"rec_2" < "rec_10"``."""
    return [int(s) if s.isdigit() else s for s in re.split(r"(\d+)", text)]


def did_you_mean(name: str, options: Iterable[str], *, n: int = 1, cutoff: float = 0.6,
                 parens: bool = True) -> str:
    """A hint for a mistyped ``name``: ``" (did you mean 'x'?)"`` (``parens``) or
    ``"; did you mean 'x', 'y'?"``, or ``""`` when nothing in ``options`` is close."""
    close = difflib.get_close_matches(str(name), list(options), n=n, cutoff=cutoff)
    if not close:
        return ""
    text = f"did you mean {', '.join(repr(c) for c in close)}?"
    return f" ({text})" if parens else f"; {text}"


#: Up to this many values :func:`all_finite` checks in plain floats; above, in one compiled pass.
_SMALL = 32


def all_finite(values: np.ndarray, nonnegative: bool = False) -> bool:
    """Every entry of a float array is finite (and, with ``nonnegative``, >= 0):
    ``np.isfinite(values).all()`` without its per-call cost: a few values (the 7 of a joint
    vector, which the control tick checks several times) in plain floats, more (a forecast's
    ``(50, 9, 3)``) in one compiled pass."""
    if values.size <= _SMALL or values.dtype != np.float64:
        flat = values.ravel().tolist()
        return all(map(math.isfinite, flat)) and not (nonnegative and any(v < 0 for v in flat))
    return bool(_finite_kernel(values, nonnegative))


@numba.njit(cache=True, nogil=True)
def _finite_kernel(values, nonnegative):  # pragma: no cover - compiled; all_finite's large arrays
    for x in values.flat:
        if not math.isfinite(x) or (nonnegative and x < 0):
            return False
    return True


def finite_vector(value: npt.ArrayLike, shape: tuple[int, ...], name: str) -> np.ndarray:
    """``value`` as a float array of ``shape`` with only finite entries, or ``ValueError``."""
    arr = np.asarray(value, dtype=float)
    if arr.shape != shape:
        raise ValueError(f"{name} must have shape {shape}; got {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"{name} contains NaN or infinite values: {arr!r}")
    return arr


def check_d_safe(d_safe: Mapping[str, float] | None, defaults: Mapping[str, float]) -> dict[str, float]:
    """Validated safe distances per region (metres); regions left out keep ``defaults``.

    Raises:
        ValueError: for an unknown region or a negative or non-finite distance.
    """
    out = {r: float(defaults[r]) for r in REGIONS}
    if d_safe is None:
        return out
    if not isinstance(d_safe, Mapping):
        raise ValueError(f"d_safe must be a dict region -> metres with regions {REGIONS}; got {d_safe!r}")
    for region, value in d_safe.items():
        if region not in REGIONS:
            raise ValueError(f"d_safe has unknown region {region!r}; the regions are {REGIONS}")
        try:
            v = float(value)
        except (TypeError, ValueError):
            raise ValueError(f"d_safe[{region!r}] must be a number of metres; got {value!r}") from None
        if not math.isfinite(v) or v < 0:
            raise ValueError(f"d_safe[{region!r}] must be finite and >= 0 metres; got {value!r}")
        out[region] = v
    return out


def check_entities(entities: tuple[str, ...] | list[str]) -> tuple[str, ...]:
    """Validated robot entity names: :data:`~hri_gym.constants.ENTITY_NAMES` or a body of the Panda MJCF
    (``"panda_<...>"``, e.g. ``"panda_link4"``); at least one, no repeats."""
    ents = tuple(entities)
    if not ents:
        raise ValueError(f"entities must name at least one robot point of {ENTITY_NAMES}")
    for e in ents:
        if not isinstance(e, str) or not (e in ENTITY_NAMES or e.startswith("panda_")):
            raise ValueError(
                f"unknown robot entity {e!r}; choose from {ENTITY_NAMES} or a Panda body such as 'panda_link4'"
            )
    if len(set(ents)) != len(ents):
        raise ValueError(f"entities must not repeat; got {ents}")
    return ents
