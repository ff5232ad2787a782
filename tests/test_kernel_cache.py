"""The package drops its numba caches when its sources changed (hri_gym._kernel_cache)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from hri_gym import _kernel_cache


def test_caches_go_when_a_source_changes_and_stay_otherwise(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    package = tmp_path / "pkg"
    (package / "__pycache__").mkdir(parents=True)
    source = package / "kernels.py"
    source.write_text("x = 1\n")
    monkeypatch.setattr(_kernel_cache, "_PACKAGE", package)
    monkeypatch.setattr(_kernel_cache, "_STAMP", package / "__pycache__" / "numba-sources.stamp")

    def cache() -> list[Path]:
        made = [package / "__pycache__" / "kernels.f-1.py311.nbi", package / "__pycache__" / "kernels.f-1.py311.1.nbc"]
        for path in made:
            path.write_bytes(b"machine code")
        return made

    made = cache()
    assert _kernel_cache.drop_stale()  # no stamp yet: made from unknown sources
    assert not any(path.exists() for path in made)
    made = cache()
    assert not _kernel_cache.drop_stale()  # the same sources: kept
    assert all(path.exists() for path in made)
    source.write_text("x = 2\n")
    stat = source.stat()
    os.utime(source, ns=(stat.st_atime_ns, stat.st_mtime_ns + 1_000_000))
    assert _kernel_cache.drop_stale()  # an edited source: gone
    assert not any(path.exists() for path in made)


def test_a_read_only_install_is_left_alone(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(_kernel_cache, "_PACKAGE", tmp_path)
    monkeypatch.setattr(_kernel_cache, "_STAMP", tmp_path / "no-such-dir" / "deeper" / "stamp")

    def refuse(*args: object, **kwargs: object) -> None:
        raise PermissionError("read-only")

    monkeypatch.setattr(Path, "mkdir", refuse)
    assert not _kernel_cache.drop_stale()
