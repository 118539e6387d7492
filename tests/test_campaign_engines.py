"""The local campaign engine: Ctrl-C stops the chunks in flight, by public means only."""

import ast
import inspect
import os
import sys
import time

import pytest

from cablequad.studies.campaigns import engines


def _chunk(pid_dir, task):
    """A stand-in for ``run_chunk``: task 0 finishes at once, any other runs (sleeps) until stopped."""
    (pid_dir / f"{task}.pid").write_text(str(os.getpid()))
    if task:
        time.sleep(120.0)
    return task


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] != "Z"  # a zombie has stopped running
    except FileNotFoundError:
        return False


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc; the pool's fork start method")
def test_ctrl_c_stops_the_chunk_in_flight(tmp_path, monkeypatch):
    monkeypatch.setattr(engines, "run_chunk", _chunk)

    def interrupt(result):  # the first finished chunk: as if the user pressed Ctrl-C then
        while not (tmp_path / "1.pid").exists():  # the sleeping chunk has started
            time.sleep(0.01)
        raise KeyboardInterrupt

    t0 = time.perf_counter()
    with pytest.raises(KeyboardInterrupt):
        engines._run_local([0, 1], 2, (tmp_path,), interrupt)
    assert time.perf_counter() - t0 < 60.0  # the 120 s chunk was not waited for
    sleeper = int((tmp_path / "1.pid").read_text())
    deadline = time.time() + 10.0  # SIGTERM is delivered asynchronously
    while _alive(sleeper) and time.time() < deadline:
        time.sleep(0.05)
    assert not _alive(sleeper)


def test_the_engines_use_no_private_attribute_of_the_standard_library():
    tree = ast.parse(inspect.getsource(engines))
    private = [n.attr for n in ast.walk(tree) if isinstance(n, ast.Attribute) and n.attr.startswith("_")
               and not n.attr.startswith("__")]
    private += [n.args[1].value for n in ast.walk(tree) if isinstance(n, ast.Call) and getattr(n.func, "id", "")
                == "getattr" and isinstance(n.args[1], ast.Constant) and str(n.args[1].value).startswith("_")]
    assert private == []
