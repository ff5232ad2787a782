"""Drop the package's numba caches when its sources changed since they were made.

numba keys a compiled function's cache on that function's own file only: a kernel that calls
one from another file keeps the callee's old machine code after that file is edited or pulled
(a changed array layout then reads garbage, with no error). :func:`drop_stale` runs at import,
before any kernel is compiled or loaded: a stamp of the package's source files (path, size,
modification time) kept beside the caches says whether they were made from these sources; where
it does not match, every cache of the package goes and numba compiles afresh. An install that
cannot be written to is left as it is (its files only change by a reinstall, which numba sees).
"""

from __future__ import annotations

import hashlib
from pathlib import Path

_PACKAGE = Path(__file__).resolve().parent
_STAMP = _PACKAGE / "__pycache__" / "numba-sources.stamp"


def sources_stamp() -> str:
    """A digest of every source file of the package: its path, size and modification time."""
    digest = hashlib.sha256()
    for path in sorted(_PACKAGE.rglob("*.py")):
        info = path.stat()
        digest.update(f"{path.relative_to(_PACKAGE)}:{info.st_size}:{info.st_mtime_ns}\n".encode())
    return digest.hexdigest()


def drop_stale() -> bool:
    """Delete the package's numba caches (``*.nbi``, ``*.nbc``) unless they were made from the
    sources as they are; True when it deleted them."""
    try:
        stamp = sources_stamp()
        if _STAMP.is_file() and _STAMP.read_text() == stamp:
            return False
        for cached in [*_PACKAGE.rglob("*.nbi"), *_PACKAGE.rglob("*.nbc")]:
            cached.unlink(missing_ok=True)
        _STAMP.parent.mkdir(exist_ok=True)
        _STAMP.write_text(stamp)
    except OSError:  # a read-only install, or a race with another process doing the same
        return False
    return True
