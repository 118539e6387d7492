"""Numba's on-disk cache for cablequad's own compiled functions: a private folder keyed by the package's source.

Numba invalidates a cached function only when *its own* file changes, not when a compiled function it calls
(in another module) does, so a cache could keep stale machine code across an upgrade or an edit. Keying the cache
folder by a hash of every source file of the package that defines compiled code (those that use ``njit``) makes
any change to compiled code start a fresh cache, while edits to pure-Python modules keep it.

Only functions defined in this package's source tree are cached there: a cache locator (:class:`PackageLocator`,
put first in Numba's list of locators) accepts a function only when its file lies under the package folder, and
declines every other function, which Numba then caches as it always does. Importing cablequad therefore changes
no environment variable and no other library's cache. (A user who sets ``NUMBA_CACHE_LOCATOR_CLASSES`` replaces
Numba's list of locators, this one included, and takes over the caching of cablequad's functions too.)

The folder is ``<base>/numba-<hash>``, with ``<base>`` the first of

- ``$CABLEQUAD_CACHE_DIR``;
- ``$NUMBA_CACHE_DIR/cablequad`` when the user set ``NUMBA_CACHE_DIR`` (the user's choice of where Numba caches
  go is kept; the ``cablequad`` subfolder keeps the clean-up below away from the user's other caches);
- ``~/.cache/cablequad``.

When ``<base>`` cannot be written (a read-only home), a per-user temporary folder is used. Folders of other
versions under ``<base>`` that no process has used for :data:`STALE_DAYS` days are removed (a few MB each;
another installed version that still uses one would only compile again). This module must be imported before any
compiled function is defined (``cablequad/__init__.py`` imports it first).

It also raises two thresholds of LLVM's loop vectoriser (:data:`VECTORISER_OPTIONS`), for the process. The batched
engine's structure-of-arrays loops (``simulation/soa.py``, ``control/_soa_geometric.py``) read and write many rows
of one workspace whose row offsets are known only at run time, so each loop needs run-time checks that its rows do
not overlap; past LLVM's default of 8 checks (or 128 in all) the vectoriser leaves the loop scalar (its remark:
"too many memory checks needed"). The checks run once per loop, not per lane, and a loop whose rows did overlap
would take its scalar version: the thresholds change speed only, never a result (no operation is reordered; the
lanes stay equal to the single runs bit for bit, as the tests check). Measured: the closed loop's lane-step 14 %
faster (docs/batch.md). It is process-wide (LLVM has no per-function setting reachable from Numba), so it applies
to the other Numba code of the process too, with the same guarantee; ``CABLEQUAD_LLVM_DEFAULTS=1`` keeps LLVM's
defaults. The options are part of the cache key, so that code compiled under other options is never loaded.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import tempfile
import time
from pathlib import Path

from numba.core import caching

STALE_DAYS = 30
PACKAGE_ROOT = Path(__file__).resolve().parent
# Run-time alias checks the loop vectoriser may emit for one loop (LLVM's defaults: 8, then up to 128 when the
# cost model finds them worth it); 1024 covers the batched engine's widest loop (the attitude half's first one).
VECTORISER_OPTIONS = ("-runtime-memory-check-threshold=1024", "-vectorize-memory-check-threshold=1024")


def vectoriser_options(environ=os.environ) -> tuple[str, ...]:
    """The LLVM options this module sets: :data:`VECTORISER_OPTIONS`, or none with ``CABLEQUAD_LLVM_DEFAULTS``."""
    return () if environ.get("CABLEQUAD_LLVM_DEFAULTS") else VECTORISER_OPTIONS


def set_vectoriser_options() -> tuple[str, ...]:
    """Set :func:`vectoriser_options` in LLVM (before anything compiles); returns them."""
    import llvmlite.binding as llvm

    options = vectoriser_options()
    for option in options:
        llvm.set_option("cablequad", option)
    return options


LLVM_OPTIONS = set_vectoriser_options()


def _source_hash() -> str:
    h = hashlib.sha256()
    h.update(repr(LLVM_OPTIONS).encode())  # code compiled under other vectoriser options is another cache
    for path in sorted(PACKAGE_ROOT.rglob("*.py")):
        text = path.read_bytes()
        if b"njit" in text:
            h.update(str(path.relative_to(PACKAGE_ROOT)).encode())
            h.update(text)
    return h.hexdigest()[:16]


def remove_stale(base: str, keep: str, days: float = STALE_DAYS) -> list[str]:
    """Remove the ``numba-*`` folders under ``base`` other than ``keep`` not modified for ``days`` days."""
    removed: list[str] = []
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


def cache_base(environ=os.environ) -> str:
    """The folder that holds the ``numba-<hash>`` folders (see the module docstring for the order of choices)."""
    if environ.get("CABLEQUAD_CACHE_DIR"):
        return environ["CABLEQUAD_CACHE_DIR"]
    if environ.get("NUMBA_CACHE_DIR"):
        return os.path.join(environ["NUMBA_CACHE_DIR"], "cablequad")
    return os.path.join(os.path.expanduser("~"), ".cache", "cablequad")


def configure() -> str:
    """Create (or reuse) this source's cache folder, clean up stale ones, and return the folder."""
    base = cache_base()
    folder = os.path.join(base, f"numba-{_source_hash()}")
    try:
        os.makedirs(folder, exist_ok=True)
        os.utime(folder)  # marks the folder as in use (see remove_stale)
        remove_stale(base, folder)
    except OSError:  # read-only home: a per-user temporary folder still caches across processes
        folder = os.path.join(tempfile.gettempdir(), f"cablequad-numba-{os.getuid()}-{_source_hash()}")
        os.makedirs(folder, exist_ok=True)
    return folder


CACHE_DIR = configure()


def in_package(py_file: str) -> bool:
    """Whether ``py_file`` is a source file of this package."""
    try:
        return Path(py_file).resolve().is_relative_to(PACKAGE_ROOT)
    except (OSError, ValueError):  # a placeholder name such as "<string>"
        return False


class PackageLocator(caching._SourceFileBackedLocatorMixin, caching._CacheLocator):
    """Numba cache locator for the functions of this package only: they are cached under :data:`CACHE_DIR`.

    For any other function :meth:`from_function` returns None, and Numba asks its next locator, as it would have
    without cablequad.
    """

    def __init__(self, py_func, py_file):
        self._py_file = py_file
        self._lineno = py_func.__code__.co_firstlineno
        self._cache_path = os.path.join(CACHE_DIR, self.get_suitable_cache_subpath(py_file))

    def get_cache_path(self):
        return self._cache_path

    @classmethod
    def from_function(cls, py_func, py_file):
        if not in_package(py_file):
            return None
        return super().from_function(py_func, py_file)


def variant(func, name: str):
    """``func`` renamed ``name``: one of several compiled variants that a factory makes of one closure.

    Numba names the machine code of a function by its qualified name and a counter of the process that compiled
    it. Variants of one closure (the same qualified name) cached by two processes can therefore carry the same
    symbol, and a process that loads both from the cache then runs one in place of the other (seen: the tracking
    law evaluated as the set-point law after a set-point run). A name of its own per variant rules that out.

    Parameters
    ----------
    func : function
        The closure, before ``njit``.
    name : str
        Its name, unique in its module.

    Returns
    -------
    function
        ``func``, with ``__name__`` and ``__qualname__`` set to ``name``.
    """
    func.__name__ = func.__qualname__ = name
    return func


def install() -> None:
    """Put :class:`PackageLocator` first in the locators Numba tries for a cached function (once)."""
    # Older Numba releases name it _CacheImpl, which the installed release (what mypy reads) does not define.
    impl = getattr(caching, "CacheImpl", None) or caching._CacheImpl  # type: ignore[attr-defined]
    locators = impl._locator_classes  # one list, shared by the subclasses (functions, generators, CUDA)
    if PackageLocator not in locators:
        locators.insert(0, PackageLocator)


install()
