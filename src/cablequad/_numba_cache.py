"""Point Numba's on-disk cache at a folder keyed by the package's own source.

Numba invalidates a cached function only when *its own* file changes, not when a compiled function it calls
(in another module) does, so a cache could keep stale machine code across an upgrade or an edit. Keying the cache
folder by a hash of every source file of the package that defines compiled code (those that use ``njit``) makes
any change to compiled code start a fresh cache, while edits to pure-Python modules keep it.

The folder is ``$CABLEQUAD_CACHE_DIR`` (default ``~/.cache/cablequad``) ``/numba-<hash>``; this module must be
imported before any compiled function is defined (``cablequad/__init__.py`` imports it first). Folders of other
versions that no process has used for :data:`STALE_DAYS` days are removed (a few MB each; another installed
version that still uses one would only compile again).
"""

from __future__ import annotations

import hashlib
import os
import shutil
import tempfile
import time
from pathlib import Path

STALE_DAYS = 30


def _source_hash() -> str:
    h = hashlib.sha256()
    root = Path(__file__).resolve().parent
    for path in sorted(root.rglob("*.py")):
        text = path.read_bytes()
        if b"njit" in text:
            h.update(str(path.relative_to(root)).encode())
            h.update(text)
    return h.hexdigest()[:16]


def remove_stale(base: str, keep: str, days: float = STALE_DAYS) -> list:
    """Remove the ``numba-*`` folders under ``base`` other than ``keep`` not modified for ``days`` days."""
    removed = []
    cutoff = time.time() - days * 86400.0
    try:
        entries = list(os.scandir(base))
    except OSError:
        return removed
    for entry in entries:
        if entry.name.startswith("numba-") and entry.path != keep and entry.is_dir(follow_symlinks=False):
            try:
                if entry.stat().st_mtime < cutoff:
                    shutil.rmtree(entry.path)
                    removed.append(entry.path)
            except OSError:  # in use or gone meanwhile: leave it
                pass
    return removed


def configure() -> str:
    base = os.environ.get("CABLEQUAD_CACHE_DIR") or os.path.join(os.path.expanduser("~"), ".cache", "cablequad")
    folder = os.path.join(base, f"numba-{_source_hash()}")
    try:
        os.makedirs(folder, exist_ok=True)
        os.utime(folder)  # marks the folder as in use (see remove_stale)
        remove_stale(base, folder)
    except OSError:  # read-only home: a per-user temporary folder still caches across processes
        folder = os.path.join(tempfile.gettempdir(), f"cablequad-numba-{os.getuid()}-{_source_hash()}")
        os.makedirs(folder, exist_ok=True)
    os.environ["NUMBA_CACHE_DIR"] = folder
    from numba.core import config

    config.CACHE_DIR = folder
    return folder


CACHE_DIR = configure()
