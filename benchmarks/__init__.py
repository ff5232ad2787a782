"""The benchmark suite (`hri-gym bench`) and performance benchmarks of hri-gym.

:func:`load_results` reads a run folder's episodes as a pandas DataFrame (the ``bench`` extra).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from benchmarks.storage import load_results

__all__ = ["load_results"]


def __getattr__(name: str) -> Any:
    # Lazy, so that `import benchmarks.<module>` stays light.
    if name == "load_results":
        from benchmarks.storage import load_results

        return load_results
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
