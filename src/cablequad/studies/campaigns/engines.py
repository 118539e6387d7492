"""The engines that run a campaign's chunks: a local process pool or a Dask cluster.

A worker that dies (killed, out of memory, a crash in compiled code) does not end the campaign. Local pool: the
pool is rebuilt; the chunks that had not started are run again as before, and each chunk that was running when the
pool broke is retried once, alone in a pool of one worker, split into single samples, so a sample that kills its
worker again is the only one blamed; it is then handed to ``on_lost`` with the reason. Dask: the scheduler
reschedules a lost worker's tasks itself (a LocalCluster started here allows one retry); a task it gives up on
(``KilledWorker``) is handed to ``on_lost``.
"""

from __future__ import annotations

import logging
import signal
import threading
import time
from typing import Any, Callable, Iterable

from ...errors import CablequadInputError
from .worker import _ignore_sigint, run_chunk

log = logging.getLogger("cablequad.studies.campaigns")

IN_FLIGHT_PER_WORKER = 4  # tasks in flight per worker (thread): enough that none waits for the parent
POLL_S = 0.1  # s: how often the parent looks for a Ctrl-C while it waits for a chunk (the user's wait at most)


class _DeferredInterrupt:
    """While the parent waits on its workers, Ctrl-C is noted and raised by :meth:`check`, never inside the pool's
    own code.

    A KeyboardInterrupt raised asynchronously inside ``concurrent.futures.wait`` (or Dask's ``as_completed``) can
    leave a future's lock held; the pool's manager thread then blocks on it forever and the process never exits,
    though it has written its results (seen in CI on CPython 3.11). So the handler only sets a flag, the parent
    waits in steps of :data:`POLL_S` and raises at a point of its own choosing. The handler is installed only in
    the main thread and only over Python's default one (a caller's own handler is left alone), and restored after.
    """

    def __init__(self):
        self.pending = False
        self.previous = None

    def __enter__(self):
        if (threading.current_thread() is threading.main_thread()
                and signal.getsignal(signal.SIGINT) is signal.default_int_handler):
            self.previous = signal.signal(signal.SIGINT, self.note)
        return self

    def note(self, signum, frame):
        self.pending = True

    def check(self) -> None:
        """Raise KeyboardInterrupt if Ctrl-C was pressed since :meth:`__enter__`."""
        if self.pending:
            self.pending = False
            raise KeyboardInterrupt

    def __exit__(self, *exc):
        if self.previous is not None:
            signal.signal(signal.SIGINT, self.previous)
            self.previous = None
        return False


# ---- engines -----------------------------------------------------------------------------------------------------
def _chunks(items: list, size: int) -> list:
    return [items[k:k + size] for k in range(0, len(items), size)]


_STARTED: Any = None  # in a pool worker: the queue on which it reports the key of each task it starts


def _start_worker(started) -> None:
    """Pool initializer: the worker leaves Ctrl-C to the parent and keeps the queue for :func:`_run_task`."""
    global _STARTED
    _ignore_sigint()
    _STARTED = started


def _run_task(key, *args):
    """In a pool worker: report ``key`` (see :func:`_run_local`), then run the chunk."""
    _STARTED.put(key)
    return run_chunk(*args)


def _single(task) -> list:
    return [task]


class _Source:
    """The tasks of a campaign, numbered and pulled one at a time (a list, or a generator that draws each chunk
    when it is asked for), so that no more tasks exist than the engine has in flight."""

    def __init__(self, tasks: Iterable):
        self.numbered = enumerate(tasks)
        self.done = False

    def next(self) -> tuple | None:
        """The next ``(key, task)``, or None once every task has been pulled."""
        if not self.done:
            item = next(self.numbered, None)
            if item is not None:
                return item
            self.done = True
        return None


def _window(workers: int, window: int | None) -> int:
    """Tasks in flight at most: ``window``, or a few per worker so that none waits for the parent."""
    return window or IN_FLIGHT_PER_WORKER * workers


def _run_local(tasks: Iterable, workers, submit_args: tuple, on_chunk, on_lost: Callable | None = None,
               split: Callable = _single, window: int | None = None):
    """Run ``tasks`` on a local process pool, handing each chunk's result to ``on_chunk`` as it finishes.

    At most ``window`` tasks (default :data:`IN_FLIGHT_PER_WORKER` per worker) are submitted and unfinished at
    any time; the next is pulled from ``tasks`` (an iterable, which may draw each task when asked) as one
    finishes. A broken pool (a worker died) is rebuilt and the unfinished chunks run again; the chunks in flight
    when it broke are retried once each, ``split(task)`` into smaller tasks, one at a time in a one-worker pool,
    and a task that breaks that pool too is handed to ``on_lost(task, reason)`` (whose result goes to
    ``on_chunk``; without ``on_lost``, ``BrokenProcessPool`` is raised). A pool that breaks three times in a row
    before any chunk started (workers dying as they start) makes every unfinished chunk a suspect, so the campaign
    always ends.

    Each worker reports the key of each chunk it starts, so that a broken pool knows which chunks were running.
    On Ctrl-C (see :class:`_DeferredInterrupt`) the pool's processes are terminated at once rather than waited for
    (the executor has no public way to do that; they are the children this process gained with the pool), so no
    queued chunk starts.
    """
    import multiprocessing

    ctx = multiprocessing.get_context()
    source = _Source(tasks)
    limit = _window(workers, window)
    pending: dict = {}  # key -> task: pulled from the source and not finished
    suspects: list = []
    idle_breaks = 0
    while pending or not source.done:  # one pass per pool; a pass that breaks leaves the chunks it did not finish
        broke, running = _pool_pass(ctx, pending, workers, submit_args, on_chunk, source, limit)
        idle_breaks = idle_breaks + 1 if broke and not running else 0
        if idle_breaks >= 3:
            running = list(pending)
        suspects += [pending.pop(k) for k in running]
    retries = dict(enumerate(t for s in suspects for t in split(s)))
    if retries:
        log.warning("a worker process died; retrying the %d chunk(s) it may have been running, one sample at "
                    "a time", len(suspects))
    while retries:
        broke, running = _pool_pass(ctx, retries, 1, submit_args, on_chunk)
        for k in running or (list(retries)[:1] if broke else []):
            task = retries.pop(k)
            reason = "the worker process died running this sample, twice (killed, out of memory or a crash)"
            if on_lost is None:
                from concurrent.futures.process import BrokenProcessPool
                raise BrokenProcessPool(reason)
            on_chunk(on_lost(task, reason))


def _pool_pass(ctx, pending: dict, workers: int, submit_args: tuple, on_chunk, source: _Source | None = None,
               limit: int = 0) -> tuple[bool, list]:
    """Run ``pending`` (key -> task) on one pool, then tasks pulled from ``source`` while fewer than ``limit``
    are in flight, removing each finished task.

    Returns whether the pool broke and the keys of the unfinished tasks that had started then.
    """
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    started = ctx.SimpleQueue()  # a new one per pool: a worker killed while writing to it may hold its lock
    begun: set = set()

    def drain():
        while not started.empty():
            begun.add(started.get())

    # Ctrl-C is noted from the pool's creation to its shutdown and raised where this code can clean up
    with _DeferredInterrupt() as interrupt:
        others = set(ctx.active_children())  # child processes that are not this pool's
        ex = ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_start_worker, initargs=(started,))
        live = {ex.submit(_run_task, k, *submit_args, t): k for k, t in pending.items()}  # submitted, not handed on

        def top_up():
            while source is not None and len(live) < limit and (item := source.next()) is not None:
                pending[item[0]] = item[1]
                live[ex.submit(_run_task, item[0], *submit_args, item[1])] = item[0]

        broke = False
        try:
            top_up()
            while live and not broke:
                interrupt.check()
                done, _ = wait(live, timeout=POLL_S, return_when=FIRST_COMPLETED)
                for fut in done:
                    try:
                        result = fut.result()
                    except BrokenProcessPool:
                        broke = True
                        break
                    del pending[live.pop(fut)]
                    on_chunk(result)
                if not broke:
                    top_up()
            interrupt.check()
            ex.shutdown(wait=True)
            drain()  # after the shutdown: every report of a started chunk is in the queue
        except KeyboardInterrupt:
            # Stop the chunks in flight now rather than waiting for them: every process this pool started,
            # whether or not it has reported yet. The futures are left to the pool, which fails them as broken;
            # cancelling them too makes CPython 3.11's pool thread fail a cancelled future (InvalidStateError).
            ex.shutdown(wait=False)
            for proc in set(ctx.active_children()) - others:
                proc.terminate()
            raise
        finally:
            started.close()
    for fut, k in live.items():  # finished while the pool was breaking
        if k in pending and fut.exception() is None:
            del pending[k]
            on_chunk(fut.result())
    return broke, [k for k in pending if k in begun]


def _run_dask(tasks: Iterable, workers, submit_args: tuple, on_chunk, scheduler, on_lost: Callable | None = None,
              window: int | None = None):
    """Run ``tasks`` on Dask (``scheduler``, or a LocalCluster of ``workers`` processes), handing each chunk's
    result to ``on_chunk`` as it finishes; at most ``window`` tasks (default :data:`IN_FLIGHT_PER_WORKER` per
    worker thread) are in flight, the next pulled from ``tasks`` as one finishes (``as_completed(...).add``)."""
    try:
        import dask
        from dask.distributed import Client, LocalCluster, as_completed
        from distributed import KilledWorker
    except ImportError:
        raise CablequadInputError("the Dask engine needs dask.distributed: pip install 'cablequad[dask]'") from None
    logging.getLogger("distributed").setLevel(logging.WARNING)  # its INFO chatter is not ours
    cluster = None
    if scheduler is None:
        # a task whose worker dies is retried once, then given up on (KilledWorker)
        with dask.config.set({"distributed.scheduler.allowed-failures": 1}):
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None)
        client = Client(cluster)
    else:
        try:
            client = Client(scheduler, timeout="10s")
        except (OSError, TimeoutError) as e:
            raise CablequadInputError(f"--scheduler: cannot connect to {scheduler!r}: {e}") from None
    source = _Source(tasks)
    limit = _window(workers, window)
    live: dict = {}  # future -> task, submitted and not handed on
    flow = as_completed()

    def top_up():
        while len(live) < limit and (item := source.next()) is not None:
            fut = client.submit(run_chunk, *submit_args, item[1], pure=False)
            live[fut] = item[1]
            flow.add(fut)

    interrupt = _DeferredInterrupt()
    try:
        with interrupt:
            top_up()
            while live:
                interrupt.check()
                batch = flow.next_batch(block=False)
                if not batch:
                    time.sleep(POLL_S)
                for fut in batch:
                    task = live.pop(fut)
                    try:
                        result = fut.result()
                    except KilledWorker as e:
                        if on_lost is None:
                            raise
                        result = on_lost(task, f"the Dask worker running this chunk died, more than once ({e})")
                    on_chunk(result)
                    top_up()
            interrupt.check()
    except KeyboardInterrupt:
        client.cancel(list(live))
        raise
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def _dask_threads(scheduler) -> int:
    from dask.distributed import Client

    with Client(scheduler, timeout="10s") as c:
        return max(1, sum(c.nthreads().values()))
