"""The local campaign engine: Ctrl-C stops the chunks in flight, by public means only, raised where the engine
can clean up (never inside the pool's own code)."""

import ast
import inspect
import multiprocessing
import os
import signal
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


@pytest.mark.skipif(sys.platform == "win32", reason="SIGINT to this process")
def test_ctrl_c_while_the_parent_waits_is_raised_at_its_own_check_not_inside_the_pool_code():
    before = signal.getsignal(signal.SIGINT)
    with engines._DeferredInterrupt() as interrupt:
        os.kill(os.getpid(), signal.SIGINT)  # the handler runs at the next bytecode boundary of this thread
        time.sleep(0.05)
        assert interrupt.pending  # noted, not raised: nothing above was interrupted
        with pytest.raises(KeyboardInterrupt):
            interrupt.check()
        interrupt.check()  # raised once per Ctrl-C
    assert signal.getsignal(signal.SIGINT) is before  # the default handler is back


@pytest.mark.skipif(sys.platform == "win32", reason="SIGINT to this process")
def test_a_callers_own_sigint_handler_is_left_in_place():
    seen = []
    previous = signal.signal(signal.SIGINT, lambda signum, frame: seen.append(signum))
    try:
        with engines._DeferredInterrupt() as interrupt:
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.05)
            assert seen == [signal.SIGINT] and not interrupt.pending
    finally:
        signal.signal(signal.SIGINT, previous)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the pool's fork start method; SIGINT to this process")
def test_a_real_ctrl_c_stops_the_pool_and_every_worker_it_started(tmp_path, monkeypatch):
    monkeypatch.setattr(engines, "run_chunk", _chunk)

    def press_ctrl_c(result):  # a SIGINT delivered while the parent waits on the pool (not raised by a callback)
        while not (tmp_path / "1.pid").exists():
            time.sleep(0.01)
        os.kill(os.getpid(), signal.SIGINT)

    others = set(multiprocessing.active_children())  # children that are not the pool's (other tests')
    t0 = time.perf_counter()
    with pytest.raises(KeyboardInterrupt):
        engines._run_local([0, 1, 2, 3], 2, (tmp_path,), press_ctrl_c)
    assert time.perf_counter() - t0 < 60.0  # the 120 s chunks were not waited for
    deadline = time.time() + 10.0  # SIGTERM is delivered asynchronously
    while set(multiprocessing.active_children()) - others and time.time() < deadline:
        time.sleep(0.05)
    assert not set(multiprocessing.active_children()) - others  # no worker of the pool is left running
