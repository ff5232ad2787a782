"""Small argument checks shared across the package: positive numbers, finite vectors, sort keys and "did you mean" hints.

Each raises ``ValueError`` with a message naming the argument and what it got.
"""

from __future__ import annotations

import difflib
import math
import re
from collections.abc import Iterable
from typing import Any

import numpy as np
import numpy.typing as npt

__all__ = ["did_you_mean", "finite_vector", "natural_key", "positive"]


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


def finite_vector(value: npt.ArrayLike, shape: tuple[int, ...], name: str) -> np.ndarray:
    """``value`` as a float array of ``shape`` with only finite entries, or ``ValueError``."""
    arr = np.asarray(value, dtype=float)
    if arr.shape != shape:
        raise ValueError(f"{name} must have shape {shape}; got {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"{name} contains NaN or infinite values: {arr!r}")
    return arr
