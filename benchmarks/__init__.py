"""The benchmark suite (`hri-gym bench`) and performance benchmarks of hri-gym.

:func:`load_results` reads a run folder's episodes as a pandas DataFrame (the ``bench`` extra).

In a checkout this is the top-level ``benchmarks`` folder; the wheel ships it as
``hri_gym.benchmarks`` (and ``baselines`` as ``hri_gym.baselines``), so an install claims no
generic top-level names. Modules here import each other relatively and reach the baselines
through :func:`baselines_module`, which works in both layouts.
"""

from __future__ import annotations

import importlib
from types import ModuleType
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from .storage import load_results

__all__ = ["baselines_module", "load_results"]


def baselines_module(name: str) -> ModuleType:
    """The module ``baselines.<name>`` beside this package: the checkout's top-level
    ``baselines`` folder, or ``hri_gym.baselines`` in an installed wheel."""
    parent = __name__.rpartition(".")[0]
    return importlib.import_module(f"{parent}.baselines.{name}" if parent else f"baselines.{name}")


def __getattr__(name: str) -> Any:
    # Lazy, so that `import benchmarks.<module>` stays light.
    if name == "load_results":
        from .storage import load_results

        return load_results
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
