"""The compiled-code cache: keyed by the compiled sources, private to cablequad, old versions' folders cleaned up.

The process-level checks run in a fresh interpreter: the cache is configured once, when cablequad is imported.
"""

import json
import os
import subprocess
import sys
import textwrap
import time
from pathlib import Path

from cablequad import _numba_cache

# A fresh process: imports cablequad, compiles one of its functions and one of another module (both cache=True),
# and reports where each landed and what the import did to the environment.
PROBE = textwrap.dedent("""\
    import json, os, sys
    before = os.environ.get("NUMBA_CACHE_DIR")
    import cablequad
    from cablequad import _numba_cache
    from cablequad.model.geometry import dot3
    import numpy as np
    import other
    dot3(np.ones(3), np.ones(3)), other.twice(2.0)
    print(json.dumps({"cache_dir": _numba_cache.CACHE_DIR, "before": before,
                      "after": os.environ.get("NUMBA_CACHE_DIR")}))
""")
OTHER = "from numba import njit\n\n\n@njit(cache=True)\ndef twice(x):\n    return 2.0 * x\n"


def _probe(tmp_path, **env_changes):
    (tmp_path / "other.py").write_text(OTHER)
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "CABLEQUAD_CACHE_DIR")}
    env.update(env_changes)
    env["PYTHONPATH"] = os.pathsep.join([str(tmp_path), env.get("PYTHONPATH", "")])
    r = subprocess.run([sys.executable, "-c", PROBE], env=env, cwd=tmp_path, capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout.strip().splitlines()[-1])


def _cached(folder) -> set:
    """Names of the modules that have Numba index files under ``folder``."""
    return {p.name.split(".")[0] for p in Path(folder).rglob("*.nbi")}


def test_cache_folder_is_keyed_by_the_compiled_sources():
    assert os.path.basename(_numba_cache.CACHE_DIR) == f"numba-{_numba_cache._source_hash()}"
    assert os.path.isdir(_numba_cache.CACHE_DIR)


def test_only_cablequad_functions_go_to_its_folder_and_the_environment_is_left_alone(tmp_path):
    cq = tmp_path / "cq"
    got = _probe(tmp_path, CABLEQUAD_CACHE_DIR=str(cq))
    assert got["before"] is None and got["after"] is None  # importing cablequad set no NUMBA_CACHE_DIR
    assert Path(got["cache_dir"]).parent == cq
    assert _cached(got["cache_dir"]) == {"geometry"}  # cablequad's own function, not other.twice
    assert _cached(tmp_path / "__pycache__") == {"other"}  # Numba's own choice for another module


def test_a_users_numba_cache_dir_is_respected(tmp_path):
    user = tmp_path / "user-numba"
    got = _probe(tmp_path, NUMBA_CACHE_DIR=str(user))
    assert got["before"] == got["after"] == str(user)
    assert Path(got["cache_dir"]).parent == user / "cablequad"  # cablequad's cache under the user's folder
    assert _cached(got["cache_dir"]) == {"geometry"}
    assert _cached(user) - {"geometry"} == {"other"}  # the other module where the user asked Numba to cache
    assert not (tmp_path / "__pycache__").exists() or _cached(tmp_path / "__pycache__") == set()


def test_a_locator_accepts_only_the_package_sources(tmp_path):
    assert _numba_cache.in_package(_numba_cache.__file__)
    assert not _numba_cache.in_package(str(tmp_path / "other.py")) and not _numba_cache.in_package("<string>")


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


def test_every_variant_of_a_compiled_closure_has_a_name_of_its_own():
    """The factories' compiled variants (the geometric law with and without a reference, each kind's loop, the
    simulator's advances) carry distinct qualified names, none ``<locals>``: Numba names machine code by that name
    and a per-process counter, so two variants of one name cached by two processes could share a symbol, and a
    process loading both would run one for the other (it did: a tracking run after a set-point run in one process
    flew the set-point law). Checked on the names, which is what the clash needs."""
    from cablequad.control.geometric import geometric_law, geometric_tracking_law
    from cablequad.simulation.kinds import kinds
    from cablequad.simulation.loop import steps_for
    from cablequad.simulation.stepper import advance_for

    compiled = [geometric_law, geometric_tracking_law, advance_for("open_loop"), advance_for("rotor_input")]
    compiled += [steps_for(record.code) for record in kinds()]
    names = [f"{f.py_func.__module__}.{f.py_func.__qualname__}" for f in compiled]
    assert len(set(names)) == len(names), names
    assert not any("<locals>" in name for name in names), names
