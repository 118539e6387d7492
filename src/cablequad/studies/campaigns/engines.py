"""The engines that run a campaign's chunks: a local process pool or a Dask cluster.
"""

from __future__ import annotations

import logging
import os
import signal

from ...errors import CablequadInputError
from .worker import _ignore_sigint, run_chunk

log = logging.getLogger("cablequad.studies.campaigns")


# ---- engines -----------------------------------------------------------------------------------------------------
def _chunks(items: list, size: int) -> list:
    return [items[k:k + size] for k in range(0, len(items), size)]


def _start_worker(pids) -> None:
    """Pool initializer: the worker leaves Ctrl-C to the parent and reports its pid (see :func:`_run_local`)."""
    _ignore_sigint()
    pids.put(os.getpid())


def _run_local(tasks, workers, submit_args: tuple[dict, tuple], on_chunk):
    """Run ``tasks`` on a local process pool, handing each chunk's result to ``on_chunk`` as it finishes.

    On Ctrl-C the queued chunks are cancelled and the workers still running a chunk are stopped at once (the
    executor has no public way to do that, so each worker reports its pid when it starts).
    """
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    ctx = multiprocessing.get_context()
    pids = ctx.SimpleQueue()
    ex = ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_start_worker, initargs=(pids,))
    futures = [ex.submit(run_chunk, *submit_args, t) for t in tasks]
    try:
        for fut in as_completed(futures):
            on_chunk(fut.result())
    except KeyboardInterrupt:
        for f in futures:
            f.cancel()
        started = []
        while not pids.empty():
            started.append(pids.get())
        ex.shutdown(wait=False, cancel_futures=True)
        for pid in started:  # stop the chunks in flight now rather than waiting for them
            try:
                os.kill(pid, signal.SIGTERM)
            except ProcessLookupError:  # already gone
                pass
        raise
    else:
        ex.shutdown(wait=True)
    finally:
        pids.close()  # after the workers' shutdown on a normal exit: a worker writes its pid when it starts


def _run_dask(tasks, workers, submit_args: tuple[dict, tuple], on_chunk, scheduler):
    try:
        from dask.distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise CablequadInputError("the Dask engine needs dask.distributed: pip install 'cablequad[dask]'") from None
    logging.getLogger("distributed").setLevel(logging.WARNING)  # its INFO chatter is not ours
    cluster = None
    if scheduler is None:
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None)
        client = Client(cluster)
    else:
        try:
            client = Client(scheduler, timeout="10s")
        except (OSError, TimeoutError) as e:
            raise CablequadInputError(f"--scheduler: cannot connect to {scheduler!r}: {e}") from None
    futures = []
    try:
        futures = [client.submit(run_chunk, *submit_args, t, pure=False) for t in tasks]
        for fut in as_completed(futures):
            on_chunk(fut.result())
    except KeyboardInterrupt:
        client.cancel(futures)
        raise
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def _dask_threads(scheduler) -> int:
    from dask.distributed import Client

    with Client(scheduler, timeout="10s") as c:
        return max(1, sum(c.nthreads().values()))


