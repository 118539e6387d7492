"""A whole campaign: draw, validate, run on an engine, collect, summarise.
"""

from __future__ import annotations

import copy
import itertools
import json
import logging
import math
import os
import shutil
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterator

import numpy as np

from ... import __version__
from ...errors import CablequadInputError
from ...simulation.io import RunFolder, dumps_json
from .engines import _dask_threads, _run_dask, _run_local, _window
from .output import (
    PARTITION_ROWS,
    _count_column,
    _Journal,
    _partition_rows,
    _PartitionWriter,
    _read_column,
    _read_journals,
    _read_partitions,
    _write_summary,
    read_samples,
    write_campaign,
)
from .sampling import Samples, draw_indices, draw_samples, validate_samples
from .spec import OUTCOME_COLUMNS, SETTLING_QUANTILES, parse_montecarlo
from .worker import _lost_chunk, _single_samples

log = logging.getLogger("cablequad.studies.campaigns")


# ---- the campaign ------------------------------------------------------------------------------------------------
STREAM_SAMPLES = 100_000  # campaigns of this many samples or more stream their rows to partitions by default
# The default task (default_chunk_size): as large as CHUNK_CAP samples and TASK_BYTES of records allow, in a whole
# number of rounds of one task a worker. A task's samples are the lanes of one batch, whose vectorised closed loop
# runs its lanes in blocks of up to 256 and is fastest with full blocks; lanes that stop early (a slack cable, often
# at t = 0) leave their block, so a batch needs more samples than one block to keep one full (docs/batch.md: tasks
# of 500 samples gave 1.15x the throughput of 250-sample ones in a campaign, 1.04-1.16x in one process). Equal
# tasks, as many a worker, leave no worker idle at the end for want of a task. 512 samples keep what a dead worker
# or Ctrl-C costs to seconds of work; TASK_BYTES bounds the records a worker holds at once (long or finely recorded
# runs get smaller tasks).
CHUNK_CAP = 512
STREAM_CHUNK_CAP = 512  # the same for a streamed campaign
TASK_BYTES = 512 * 2 ** 20  # bytes


def default_chunk_size(scenario, samples: int, workers: int, streamed: bool = False) -> int:
    """Samples per task by default: equal tasks, as many a worker, each within the sample and memory caps.

    The campaign runs in ``r`` rounds of one task a worker, ``r`` the fewest for which a task holds at most
    :data:`CHUNK_CAP` samples (:data:`STREAM_CHUNK_CAP` streamed) and :data:`TASK_BYTES` of records.

    Parameters
    ----------
    scenario : cablequad.scenario.Scenario
        The base scenario (its links and its ``[simulation]`` timing size a sample's record).
    samples : int
        The campaign's samples.
    workers : int
        Worker processes (or threads).
    streamed : bool, optional
        Whether the campaign streams its rows.

    Returns
    -------
    int
        ``ceil(samples / (workers r))``, at least 1 and at most the caps.
    """
    from ...schema import whole_steps
    from ...simulation.samples import Samples

    sim = scenario.simulation
    n_steps, spo = whole_steps(sim.duration, sim.step, sim.output_interval or sim.step)
    record = Samples.nbytes(n_steps // spo + 1, scenario.params.n, 6)  # 6: the geometric law's integral states
    cap = max(1, min(STREAM_CHUNK_CAP if streamed else CHUNK_CAP, TASK_BYTES // record))
    rounds = math.ceil(samples / (workers * cap))
    return max(1, math.ceil(samples / (workers * rounds)))


@dataclass
class CampaignResult:
    """The finished samples of a campaign and its summary.

    Parameters
    ----------
    columns : list of str
        ``sample``, the sampled columns, then the outcome columns.
    rows : list of dict
        One dict per finished sample, sorted by ``sample``, keys :attr:`columns`; empty for a streamed campaign,
        whose rows are in :attr:`partitions`.
    summary : dict
        What ``summary.json`` holds: seed, counts, success rate, settling-time quantiles, engine, scenario.
    files : list of pathlib.Path, optional
        The files written (empty unless an output folder was given).
    partitions : list of pathlib.Path, optional
        A streamed campaign's Parquet partitions (``samples/part-NNNNN.parquet``), which hold its rows.
    """

    columns: list
    rows: list
    summary: dict
    files: list = field(default_factory=list)
    partitions: list = field(default_factory=list)

    @property
    def interrupted(self) -> bool:
        """Whether Ctrl-C stopped the campaign before every sample finished.

        Returns
        -------
        bool
            ``summary["interrupted"]``.
        """
        return bool(self.summary.get("interrupted"))

    def column(self, name: str) -> np.ndarray:
        """One column over the finished samples (a streamed campaign's read back from its partitions).

        Parameters
        ----------
        name : str
            A name from :attr:`columns`.

        Returns
        -------
        numpy.ndarray
            The column's values, in sample order.
        """
        if self.partitions:
            return _read_column(self.partitions, name)
        return np.array([r[name] for r in self.rows])

    def counts(self, name: str) -> dict:
        """How often each value of one column occurs over the finished samples.

        Parameters
        ----------
        name : str
            A name from :attr:`columns`, e.g. ``"termination"``.

        Returns
        -------
        dict
            Value -> count; for rows in memory, in the order of first appearance by sample.
        """
        if self.partitions:
            return dict(_count_column(self.partitions, name))
        return dict(Counter(r[name] for r in self.rows))


def run_campaign(scenario, samples: int, seed: int, *, workers: int | None = None, engine: str = "local",
                 scheduler: str | None = None, chunk_size: int | None = None, out_dir=None, progress: bool = False,
                 on_chunk: Callable[[int, int], None] | None = None, resume=None, stream: bool | None = None,
                 partition_rows: int | None = None, window: int | None = None,
                 batch_size: int | None = None) -> CampaignResult:
    """Run ``samples`` draws of ``scenario``'s ``[montecarlo]`` table with seed ``seed``.

    Ctrl-C (KeyboardInterrupt) stops the pool and keeps the finished samples, with ``summary["interrupted"] = True``.
    A worker process that dies does not end the campaign: its samples are retried once, then recorded with
    ``termination = "worker_lost"`` and the reason (:mod:`~cablequad.studies.campaigns.engines`); every sample has
    a row, and ``summary["samples_failed"]`` counts those and the samples that raised (``"error"``).

    Memory: each chunk's samples are drawn (:func:`draw_indices`) when the chunk is submitted, and at most
    ``window`` chunks are in flight. A campaign held in memory keeps its rows (``samples.csv``); a *streamed* one
    writes them to Parquet partitions as chunks finish (:class:`~cablequad.studies.campaigns.output._PartitionWriter`)
    and keeps none: its summary and plots are computed at the end from the partitions, read back one or two
    columns at a time, so the client holds O(1) per sample but a bit mask of the finished ones and, at the end,
    two columns. Samples of a streamed campaign are validated where they run (an invalid one is a row with
    ``termination = "error"`` and the reason), the first chunk also up front; a campaign in memory validates every
    sample before anything runs (:func:`validate_samples`).

    Parameters
    ----------
    scenario : cablequad.scenario.Scenario
        The base scenario, with a ``[montecarlo]`` table.
    samples : int
        The number of samples, >= 1.
    seed : int
        The seed; sample ``i`` depends only on it and ``i`` (:func:`draw_samples`).
    workers : int, optional
        Processes (``"local"``; default ``os.cpu_count()``) or LocalCluster workers (``"dask"`` without a scheduler).
    engine : {"local", "dask"}, default "local"
        A local process pool, or Dask.
    scheduler : str, optional
        The address of a Dask scheduler; None: a LocalCluster.
    chunk_size : int, optional
        Samples per task; default :func:`default_chunk_size` (equal tasks, as many a worker, each at most
        :data:`CHUNK_CAP` samples and :data:`TASK_BYTES` of records).
    out_dir : str or os.PathLike or RunFolder, optional
        Where :func:`write_campaign` writes the results, checked (and made) before anything runs; None: nothing is
        written.
    progress : bool, default False
        Show a tqdm progress bar (else progress is logged).
    on_chunk : callable, optional
        ``on_chunk(done, total)``, called after each finished task (progress reports, tests).
    resume : str or os.PathLike, optional
        The folder of an earlier (interrupted or killed) run of the same campaign (same scenario, same seed): its
        finished samples are kept as they are and only the others run, so the rows are those of an uninterrupted
        campaign (the ``wall_time_s`` of the new ones aside).
    stream : bool, optional
        Write the rows to ``out_dir/samples/part-NNNNN.parquet`` as they finish instead of holding them; default:
        when ``samples >= STREAM_SAMPLES`` and ``out_dir`` is given.
    partition_rows : int, optional
        Rows per partition of a streamed campaign (default :data:`~.output.PARTITION_ROWS`).
    window : int, optional
        Tasks in flight at most (default :data:`~.engines.IN_FLIGHT_PER_WORKER` per worker).
    batch_size : int, optional
        Lanes of one batched compiled loop (:func:`~cablequad.simulation.batch.run_batch`) in a worker: the
        samples of a task that share the chain size, the controller kind and rate and the timing run together,
        at most ``batch_size`` at a time (default: all of them; 1: each alone). The rows do not depend on it
        (each lane is its sample's run bit for bit), only the speed.

    Returns
    -------
    CampaignResult
        The finished samples (or, streamed, the partitions), the summary and the files written.

    Raises
    ------
    CablequadInputError
        When ``samples``, ``engine``, ``workers``, ``chunk_size``, ``partition_rows``, ``window`` or
        ``batch_size`` is out of range, ``stream`` has no output folder, or ``resume`` is not a run of this
        campaign; the table's and the samples' problems are a :class:`CampaignError`.
    """
    if not isinstance(samples, int) or samples < 1:
        raise CablequadInputError(f"--samples: must be an integer >= 1, got {samples!r}")
    if engine not in ("local", "dask"):
        raise CablequadInputError(f"engine: must be 'local' or 'dask', got {engine!r}")
    for name, value in (("--workers", workers), ("--chunk-size", chunk_size), ("--partition-rows", partition_rows),
                        ("window", window), ("--batch-size", batch_size)):
        if value is not None and value < 1:
            raise CablequadInputError(f"{name}: must be >= 1, got {value}")
    if stream and out_dir is None:
        raise CablequadInputError("--stream: a streamed campaign needs an output folder (--out)")
    streamed = bool(stream) or (stream is None and out_dir is not None and samples >= STREAM_SAMPLES)
    spec = parse_montecarlo(scenario)
    if engine == "dask" and scheduler is not None:
        workers = workers or _dask_threads(scheduler)
    workers = workers or os.cpu_count() or 1
    chunk_size = chunk_size or default_chunk_size(scenario, samples, workers, streamed)
    drawn = None if streamed else draw_samples(spec, scenario, samples, seed)
    first = drawn if drawn is not None else draw_indices(spec, scenario, range(min(samples, chunk_size)), seed)
    validate_samples(spec, scenario, first)
    columns = ["sample", *spec.columns, *OUTCOME_COLUMNS]
    header = {"seed": seed, "scenario": _scenario_json(scenario), "columns": columns}
    finished = np.zeros(samples, dtype=bool)  # the samples with a row (resumed or run here)
    resumed, killed = ([], []) if resume is None else _resumed(resume, spec, scenario, seed, header, finished)
    folder = out_dir if out_dir is None or isinstance(out_dir, RunFolder) else RunFolder(out_dir, "out_dir")
    outcomes: dict = {}  # in memory: sample -> outcome columns
    journal = writer = None
    if streamed:  # the rows, as they come, go to partitions in the run's staging folder (committed at the end)
        assert folder is not None  # stream needs out_dir: checked above
        writer = _PartitionWriter(folder.stage, spec, columns, header, partition_rows or PARTITION_ROWS)
    elif folder is not None:  # every finished sample, as it comes: what --resume reads if this run is killed
        journal = _Journal(folder.stage, header)
    sink = writer or journal

    def keep(rows: list) -> None:
        if writer is None:
            outcomes.update((r["sample"], {c: r[c] for c in OUTCOME_COLUMNS}) for r in rows)
        if sink is not None:
            sink.add(rows)

    for rows in resumed:  # checked and drawn a partition at a time (bounded)
        keep(rows)
    samples_resumed = int(finished.sum())
    in_flight: dict = {}  # sample -> drawn values, for the samples submitted and not finished
    most = [0]  # the most samples in flight at once (the window's bound, measured)

    def tasks():
        todo = (i for i in range(samples) if not finished[i])
        while chunk := list(itertools.islice(todo, chunk_size)):
            d = draw_indices(spec, scenario, chunk, seed) if drawn is None else Samples(
                drawn.columns, [drawn.values[i] for i in chunk], [drawn.overrides[i] for i in chunk])
            in_flight.update(zip(chunk, d.values))
            most[0] = max(most[0], len(in_flight))
            yield list(zip(chunk, d.overrides))

    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=samples, initial=samples_resumed, unit="run", desc="montecarlo", leave=False)
    last_log = [0.0]
    done = [samples_resumed]

    def collect(chunk_result):
        keep([{"sample": i, **in_flight.pop(i), **out} for i, out in chunk_result])
        done[0] += len(chunk_result)
        if bar is not None:
            bar.update(len(chunk_result))
        elif time.monotonic() - last_log[0] > 2.0 or done[0] == samples:
            last_log[0] = time.monotonic()
            log.info("%d/%d samples done", done[0], samples)
        if on_chunk is not None:
            on_chunk(done[0], samples)

    submit_args = (copy.deepcopy(scenario.raw), (spec.position_tolerance, spec.deflection_tolerance_deg), batch_size)
    t0 = time.perf_counter()
    interrupted = False
    failure: Exception | None = None
    try:
        if engine == "local":
            _run_local(tasks(), workers, submit_args, collect, _lost_chunk, _single_samples, window)
        else:
            _run_dask(tasks(), workers, submit_args, collect, scheduler, _lost_chunk, window)
    except KeyboardInterrupt:
        interrupted = True
    except Exception as e:
        if writer is None:  # nothing worth keeping: a campaign in memory is cheap to run again
            if folder is not None:
                folder.discard()
            raise
        failure = e  # a streamed campaign keeps its finished partitions, resumable, then raises
        interrupted = True
    except BaseException:
        if folder is not None:
            folder.discard()
        raise
    finally:
        if bar is not None:
            bar.close()
        if journal is not None:
            journal.close()
    wall = time.perf_counter() - t0
    engine_name = "local" if engine == "local" else ("dask-local" if scheduler is None else "dask")
    details = {"engine": engine_name, "scheduler": scheduler, "workers": workers, "chunk_size": chunk_size,
               "batch_size": batch_size,
               "window": _window(workers, window), "max_samples_in_flight": most[0], "streamed": streamed,
               "resumed_from": None if resume is None else str(resume), "samples_resumed": samples_resumed}
    rows = [{"sample": i, **(drawn.values[i] if drawn else {}), **outcomes[i]} for i in sorted(outcomes)]
    result = CampaignResult(columns, rows, {})
    if writer is None:
        result.summary = _summary(scenario, spec, result, samples, seed, wall, interrupted, details)
        if folder is not None:
            result.files = write_campaign(result, spec, folder)
    else:
        assert folder is not None
        with folder.writing() as stage:  # Ctrl-C is held back: the last partition, the summary and the plots
            writer.flush()
            result.partitions = writer.paths
            details["partitions"] = len(writer.paths)
            result.summary = _summary(scenario, spec, result, samples, seed, wall, interrupted, details)
            if failure is not None:
                result.summary["error"] = f"{type(failure).__name__}: {failure}"
            _write_summary(result, spec, stage, writer.paths)
        result.files = folder.files
        result.partitions = [folder.out / p.relative_to(folder.stage) for p in writer.paths]
    for stage in killed:  # the killed runs' staging folders: their samples are in the table now
        if folder is not None:
            shutil.rmtree(stage, ignore_errors=True)
    if failure is not None:
        raise failure
    return result


def _scenario_record(scenario) -> dict:
    """The scenario as the summary records it: the validated data and the ``[montecarlo]`` table as given."""
    return {**scenario.data, "montecarlo": copy.deepcopy(scenario.raw.get("montecarlo"))}


def _scenario_json(scenario) -> dict:
    """:func:`_scenario_record` as it reads back from ``summary.json``."""
    return json.loads(dumps_json(_scenario_record(scenario)))


def _resumed(folder, spec, scenario, seed: int, header: dict, finished: np.ndarray) -> tuple[Iterator, list]:
    """The rows of the finished samples of an earlier run of this campaign in ``folder``, a batch at a time, each
    sample once (marked in ``finished``), checked to be that campaign: same seed, same scenario, same columns,
    same drawn values. Sources: its ``samples.csv`` or committed partitions, and the journals and partitions of
    runs killed before they committed. Also returns the staging folders of the killed runs read (removed once
    this run is committed)."""
    folder = Path(folder)
    columns = header["columns"]
    sources: list = []  # callables giving a batch of rows each
    if (folder / "summary.json").exists():
        try:
            summary = json.loads((folder / "summary.json").read_text())
        except (OSError, ValueError) as e:
            raise CablequadInputError(f"--resume: cannot read '{folder / 'summary.json'}' ({e})") from None
        if summary.get("seed") != seed:
            raise CablequadInputError(f"--resume: the campaign in '{folder}' has seed {summary.get('seed')!r}, "
                                      f"not {seed}")
        if summary.get("scenario") != header["scenario"]:
            raise CablequadInputError(f"--resume: the campaign in '{folder}' was run with another scenario (its "
                                      "summary.json records it)")
        if not summary.get("streamed"):
            old_columns, rows = read_samples(folder / "samples.csv", spec)
            if old_columns != columns:
                raise CablequadInputError(f"--resume: the samples.csv in '{folder}' has other columns than this "
                                          "campaign")
            sources.append(lambda rows=rows: rows)
    killed = set()
    for stage, old, rows in _read_journals(folder):
        if old == header:
            sources.append(lambda rows=rows: rows)
            killed.add(stage)
        else:
            log.warning("--resume: %s is the journal of another campaign; not used", stage)
    for path, old in _read_partitions(folder):
        if old == header:
            sources.append(lambda path=path: _partition_rows(path))
            if path.parent.parent != folder:
                killed.add(path.parent.parent)
        else:
            log.warning("--resume: %s is a partition of another campaign; not used", path)
    if not sources:
        raise CablequadInputError(f"--resume: '{folder}' holds no campaign to resume (no summary.json, and no "
                                  "journal or partition of a killed run)")

    def batches():
        for source in sources:
            rows = []
            for r in source():
                i = r["sample"]
                if i < len(finished) and not finished[i]:
                    finished[i] = True
                    rows.append(r)
            drawn = draw_indices(spec, scenario, [r["sample"] for r in rows], seed)
            for r, values in zip(rows, drawn.values):
                if any(r[c] != values[c] for c in drawn.columns):
                    raise CablequadInputError(f"--resume: sample {r['sample']} in '{folder}' has other drawn "
                                              "values than this campaign's")
            if rows:
                yield rows

    return batches(), sorted(killed)


def _quantiles(values) -> dict | None:
    a = np.asarray(values, dtype=float)
    a = a[np.isfinite(a)]
    if a.size == 0:
        return None
    out = {f"q{round(q * 100):02d}": float(np.quantile(a, q)) for q in SETTLING_QUANTILES}
    out.update(min=float(a.min()), max=float(a.max()), mean=float(a.mean()), count=int(a.size))
    return out


def _summary(scenario, spec, result: CampaignResult, samples, seed, wall, interrupted, engine) -> dict:
    """``summary.json``: from the finished rows, read a column at a time (a streamed campaign's from its
    partitions)."""
    terminations = result.counts("termination")
    done = sum(terminations.values())
    converged = result.column("converged").astype(bool)
    settling = result.column("settling_time_s").astype(float)[converged] if done else []
    return {
        "cablequad_version": __version__,
        "scenario_file": str(scenario.source) if scenario.source else None,
        "seed": seed,
        "samples_requested": samples,
        "samples_finished": done,
        "interrupted": interrupted,
        "samples_failed": terminations.get("error", 0) + terminations.get("worker_lost", 0),
        "converged": int(converged.sum()),
        "success_rate": int(converged.sum()) / done if done else None,
        "terminations": terminations,
        "cable_slack": terminations.get("cable_slack", 0),  # stopped: a rod would have pushed
        "convergence": {"position_tolerance_m": spec.position_tolerance,
                        "deflection_tolerance_deg": spec.deflection_tolerance_deg},
        "settling_time_s": _quantiles(settling),
        "parameters": [{"key": p.key, "dist": p.dist, "columns": p.columns} for p in spec.parameters],
        **engine,
        "wall_time_s": wall,
        "trajectories_per_minute": 60.0 * done / wall if wall > 0 else None,
        "scenario": _scenario_record(scenario),
    }
