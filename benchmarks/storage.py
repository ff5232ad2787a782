"""Where a benchmark run keeps its episodes: one JSON file per episode, written atomically, and
:func:`load_results`, the episodes of a run folder as a pandas DataFrame."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    import pandas as pd

def check_writable(out: Path) -> None:
    """Create ``out`` and check a file can be written there, or raise with a clear message."""
    try:
        (out / "episodes").mkdir(parents=True, exist_ok=True)
        probe = out / f".write-test-{os.getpid()}"
        probe.write_text("ok")
        probe.unlink()
    except OSError as err:
        raise OSError(
            f"output folder {out} is not writable ({err.strerror or err}); choose another with --out"
        ) from None


def write_result(out: Path, result: dict[str, Any]) -> Path:
    """Write one episode's result atomically (temporary file + rename)."""
    path = out / "episodes" / f"{result['key']}.json"
    tmp = path.with_suffix(f".json.tmp{os.getpid()}")
    tmp.write_text(json.dumps(result, default=_json_default))
    os.replace(tmp, path)
    return path


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    raise TypeError(f"not JSON-able: {type(obj).__name__}")


def load_result(out: Path, key: str) -> dict[str, Any] | None:
    path = out / "episodes" / f"{key}.json"
    if not path.is_file():
        return None
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return None  # unreadable: run it again


def load_results(folder: str | os.PathLike[str]) -> pd.DataFrame:
    """The episodes of the benchmark run in ``folder`` as a pandas DataFrame, one row per episode
    (configuration, status, error and every metric: the columns of ``episodes.csv``).

    Read from ``folder/episodes.csv`` (what the run wrote); a folder without it (a run that was
    interrupted before its tables) is read from its stored episode files instead.

    Raises:
        FileNotFoundError: when ``folder`` holds neither.
    """
    import pandas as pd

    from .report import episode_frame

    root = Path(folder)
    table = root / "episodes.csv"
    if table.is_file():
        return pd.read_csv(table)
    files = sorted((root / "episodes").glob("*.json"))
    if not files:
        raise FileNotFoundError(f"no benchmark results in {root} (no episodes.csv, no episodes/*.json)")
    results = [r for r in (load_result(root, f.stem) for f in files) if r is not None]
    return episode_frame(results)
