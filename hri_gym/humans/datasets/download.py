"""Downloading the original recordings from GitHub into the user cache, atomically."""

from __future__ import annotations

import http.client
import json
import os
import re
import tempfile
import urllib.error
import urllib.parse
import urllib.request
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from hri_gym.humans.datasets.catalogue import ENV_VAR, _check_dataset, default_cache_dir
from hri_gym.humans.datasets.recording import DATASET_FOLDERS, DATASETS


def _select_buetepage(path: str) -> str | None:
    # data4/<action>/pair_*.txt and data4/annotation.txt
    if path.startswith("data4/") and path.endswith(".txt"):
        return path[len("data4/") :]
    return None


def _select_thumm(path: str) -> str | None:
    # <Task>/<n>.csv (the raw Vicon exports) and the licence
    parts = path.split("/")
    if path == "LICENSE" or (len(parts) == 2 and parts[1].lower().endswith(".csv")):
        return path
    return None


@dataclass(frozen=True)
class _Origin:
    repo: str  # owner/name on GitHub
    commit: str  # full or abbreviated commit id; abbreviated ones are resolved through the API
    folder: str  # folder under the data root
    select: Callable[[str], str | None]  # repository path -> path under ``folder``, or None


_ORIGINS: dict[str, _Origin] = {
    "buetepage": _Origin(
        repo="jbutepage/human_robot_interaction_data",
        # data4/ was removed in the next commit, so the download must name this one.
        commit="70412ac6eb23163a5191443a7fe8ea07349e510f",
        folder=DATASET_FOLDERS["buetepage"],
        select=_select_buetepage,
    ),
    "thumm": _Origin(
        repo="JakobThumm/human-robot-animations",
        commit="4a177d1",
        folder=DATASET_FOLDERS["thumm"],
        select=_select_thumm,
    ),
}

# --------------------------------------------------------------------------------------------
# Download
# --------------------------------------------------------------------------------------------

GITHUB_API = "https://api.github.com"
GITHUB_RAW = "https://raw.githubusercontent.com"

#: ``progress(message)``: called once per file with a line such as
#: ``"[3/72] buetepage_data4/waving/pair_1_rec_0_user_1.txt: downloaded (95 kB)"`` or
#: ``"...: already present"``.
ProgressCallback = Callable[[str], None]


class DataDownloadError(RuntimeError):
    """A download failed: offline, refused by the server, or an incomplete file."""


def _fetch(url: str, timeout: float) -> bytes:
    req = urllib.request.Request(url, headers={"User-Agent": "hri-gym"})
    try:
        with urllib.request.urlopen(req, timeout=timeout) as resp:
            data: bytes = resp.read()
            return data
    except urllib.error.HTTPError as exc:
        extra = ""
        if exc.code in (403, 429):
            extra = " (GitHub's API allows 60 unauthenticated requests an hour; try again later)"
        raise DataDownloadError(f"GET {url} failed: HTTP {exc.code} {exc.reason}{extra}") from exc
    except (urllib.error.URLError, OSError) as exc:
        reason = getattr(exc, "reason", exc)
        raise DataDownloadError(
            f"could not reach {url}: {reason}. Are you offline? Copy the data by other means and "
            f"set {ENV_VAR} to its folder instead."
        ) from exc


def _fetch_json(url: str, timeout: float) -> dict:
    raw = _fetch(url, timeout)
    try:
        data = json.loads(raw)
    except ValueError as exc:
        raise DataDownloadError(f"GET {url} did not return JSON") from exc
    if not isinstance(data, dict):
        raise DataDownloadError(f"GET {url} returned unexpected JSON (not an object)")
    return data


def _download_file(url: str, target: Path, size: int | None, timeout: float) -> None:
    """Stream ``url`` to a temporary file beside ``target`` and rename it into place when complete.

    Complete means: as many bytes as the ``Content-Length`` header and as ``size`` (the listing's
    blob size) say. On any failure the temporary file is removed and ``target`` is untouched.
    """
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".part", dir=target.parent)
    tmp = Path(tmp_name)
    try:
        req = urllib.request.Request(url, headers={"User-Agent": "hri-gym"})
        written = 0
        announced: int | None = None
        with os.fdopen(fd, "wb") as out:
            try:
                with urllib.request.urlopen(req, timeout=timeout) as resp:
                    length = resp.headers.get("Content-Length")
                    announced = int(length) if length and length.isdigit() else None
                    while chunk := resp.read(1 << 16):
                        out.write(chunk)
                        written += len(chunk)
            except urllib.error.HTTPError as exc:
                raise DataDownloadError(f"GET {url} failed: HTTP {exc.code} {exc.reason}") from exc
            except (urllib.error.URLError, OSError, http.client.HTTPException) as exc:
                raise DataDownloadError(
                    f"download of {url} failed or was interrupted: {getattr(exc, 'reason', exc)!r}"
                ) from exc
        for expected, what in ((announced, "Content-Length"), (size, "the file listing")):
            if expected is not None and written != expected:
                raise DataDownloadError(
                    f"download of {url} is incomplete: got {written} bytes, {what} says {expected}"
                )
        os.replace(tmp, target)
    finally:
        if tmp.exists():
            tmp.unlink()


def _resolve_commit(api_url: str, repo: str, ref: str, timeout: float) -> str:
    if re.fullmatch(r"[0-9a-fA-F]{40}", ref):
        return ref.lower()
    data = _fetch_json(f"{api_url}/repos/{repo}/commits/{urllib.parse.quote(ref)}", timeout)
    sha = data.get("sha")
    if not isinstance(sha, str) or not re.fullmatch(r"[0-9a-fA-F]{40}", sha):
        raise DataDownloadError(
            f"could not resolve commit {ref!r} of {repo}: no 'sha' in the reply"
        )
    return sha.lower()


def download(
    dataset: str = "all",
    dest: str | os.PathLike[str] | None = None,
    *,
    api_url: str = GITHUB_API,
    raw_url: str = GITHUB_RAW,
    progress: ProgressCallback | None = None,
    timeout: float = 60.0,
) -> Path:
    """Fetch a data set's original files from GitHub into ``dest`` (default: the user cache).

    Bütepage: ``data4/`` of ``jbutepage/human_robot_interaction_data`` at commit
    ``70412ac6eb23163a5191443a7fe8ea07349e510f`` into ``<dest>/buetepage_data4/`` (no licence:
    for reading, not redistribution). Thumm: every ``<Task>/<n>.csv`` and ``LICENSE`` (MIT) of
    ``JakobThumm/human-robot-animations`` at commit ``4a177d1`` into ``<dest>/thumm_vicon/``.
    The files are listed with GitHub's git-trees API and fetched from the raw-file host.

    Each file is written to a temporary file beside its target and renamed into place once
    complete (its size checked against the listing), so an interrupted download never leaves a
    truncated file. Files already present with the listed size are skipped. Needs only the
    standard library.

    Args:
        dataset: ``"buetepage"``, ``"thumm"`` or ``"all"``.
        dest: data root to fill (default :func:`default_cache_dir`; point ``HRI_GYM_DATA`` at
            any other ``dest`` to load from it).
        api_url: base URL of the GitHub REST API (tests use a local server).
        raw_url: base URL of the raw-file host, ``<raw_url>/<owner>/<repo>/<commit>/<path>``.
        progress: optional callback, called with one line of text per file
            (:data:`ProgressCallback`).
        timeout: seconds to wait on each connection.

    Returns:
        The data root ``dest`` (pass it to :func:`data_root`, or set ``HRI_GYM_DATA`` to it).

    Raises:
        DataDownloadError: when a server cannot be reached, refuses, or a file arrives incomplete.
        ValueError: on an unknown data set.
    """
    names = DATASETS if dataset.strip().lower() == "all" else _check_dataset(dataset)
    root = Path(dest).expanduser() if dest is not None else default_cache_dir()
    api_url, raw_url = api_url.rstrip("/"), raw_url.rstrip("/")
    jobs: list[tuple[str, Path, int | None]] = []
    for ds in names:
        origin = _ORIGINS[ds]
        sha = _resolve_commit(api_url, origin.repo, origin.commit, timeout)
        tree = _fetch_json(f"{api_url}/repos/{origin.repo}/git/trees/{sha}?recursive=1", timeout)
        if tree.get("truncated"):
            raise DataDownloadError(
                f"the file listing of {origin.repo} at {sha} is truncated by the API; "
                "cannot tell which files to fetch"
            )
        entries = tree.get("tree")
        if not isinstance(entries, list):
            raise DataDownloadError(f"the file listing of {origin.repo} at {sha} has no 'tree'")
        found = 0
        for entry in entries:
            if not isinstance(entry, dict) or entry.get("type") != "blob":
                continue
            repo_path = str(entry.get("path", ""))
            local = origin.select(repo_path)
            if local is None or ".." in Path(local).parts or Path(local).is_absolute():
                continue
            size = entry.get("size")
            url = f"{raw_url}/{origin.repo}/{sha}/{urllib.parse.quote(repo_path)}"
            jobs.append(
                (url, root / origin.folder / local, size if isinstance(size, int) else None)
            )
            found += 1
        if not found:
            raise DataDownloadError(f"no {ds} files found in {origin.repo} at commit {sha}")
    total = len(jobs)
    for done, (url, target, size) in enumerate(jobs, start=1):
        rel = target.relative_to(root).as_posix()
        if target.is_file() and (size is None or target.stat().st_size == size):
            status = "already present"
        else:
            _download_file(url, target, size, timeout)
            status = f"downloaded ({target.stat().st_size / 1000:.0f} kB)"
        if progress is not None:
            progress(f"[{done}/{total}] {rel}: {status}")
    return root
