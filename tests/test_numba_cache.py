"""The compiled-code cache folder: keyed by the compiled sources, old versions' folders cleaned up."""

import os
import time

from cablequad import _numba_cache


def test_cache_folder_is_keyed_by_the_compiled_sources_and_in_use():
    assert os.path.basename(_numba_cache.CACHE_DIR).endswith(_numba_cache._source_hash())
    assert os.environ["NUMBA_CACHE_DIR"] == _numba_cache.CACHE_DIR


def test_only_unused_folders_of_other_versions_are_removed(tmp_path):
    def folder(name, age_days):
        p = tmp_path / name
        p.mkdir()
        (p / "f.nbc").write_bytes(b"x")
        t = time.time() - age_days * 86400.0
        os.utime(p, (t, t))
        return p

    old, recent, current = folder("numba-old", 40), folder("numba-recent", 5), folder("numba-current", 400)
    other = folder("not-ours", 400)
    removed = _numba_cache.remove_stale(str(tmp_path), str(current))
    assert removed == [str(old)]
    assert not old.exists() and recent.exists() and current.exists() and other.exists()
    assert _numba_cache.remove_stale(str(tmp_path / "missing"), str(current)) == []
