"""A whole campaign: draw, validate, run on an engine, collect, summarise.
"""

from __future__ import annotations

import copy
import logging
import math
import os
import shutil
import time
from collections import Counter
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ... import __version__
from ...errors import CablequadInputError
from ...simulation.io import RunFolder, dumps_json
from .engines import _chunks, _dask_threads, _run_dask, _run_local
from .output import _Journal, _read_journals, read_samples, write_campaign
from .sampling import draw_samples, validate_samples
from .spec import OUTCOME_COLUMNS, SETTLING_QUANTILES, parse_montecarlo
from .worker import _lost_chunk, _single_samples

log = logging.getLogger("cablequad.studies.campaigns")


# ---- the campaign ------------------------------------------------------------------------------------------------
@dataclass
class CampaignResult:
    """The finished samples of a campaign and its summary.

    Parameters
    ----------
    columns : list of str
        ``sample``, the sampled columns, then the outcome columns.
    rows : list of dict
        One dict per finished sample, sorted by ``sample``, keys :attr:`columns`.
    summary : dict
        What ``summary.json`` holds: seed, counts, success rate, settling-time quantiles, engine, scenario.
    files : list of pathlib.Path, optional
        The files written (empty unless an output folder was given).
    """

    columns: list
    rows: list
    summary: dict
    files: list = field(default_factory=list)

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
        """One column over the finished samples.

        Parameters
        ----------
        name : str
            A name from :attr:`columns`.

        Returns
        -------
        numpy.ndarray
            The column's values, in sample order.
        """
        return np.array([r[name] for r in self.rows])


def run_campaign(scenario, samples: int, seed: int, *, workers: int | None = None, engine: str = "local",
                 scheduler: str | None = None, chunk_size: int | None = None, out_dir=None, progress: bool = False,
                 on_chunk: Callable[[int, int], None] | None = None, resume=None) -> CampaignResult:
    """Run ``samples`` draws of ``scenario``'s ``[montecarlo]`` table with seed ``seed``.

    Ctrl-C (KeyboardInterrupt) stops the pool and keeps the finished samples, with ``summary["interrupted"] = True``.
    A worker process that dies does not end the campaign: its samples are retried once, then recorded with
    ``termination = "worker_lost"`` and the reason (:mod:`~cablequad.studies.campaigns.engines`); every sample has
    a row, and ``summary["samples_failed"]`` counts those and the samples that raised (``"error"``).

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
        Samples per task; default about four tasks per worker (at most 16 samples).
    out_dir : str or os.PathLike or RunFolder, optional
        Where :func:`write_campaign` writes the results, checked (and made) before anything runs; None: nothing is
        written.
    progress : bool, default False
        Show a tqdm progress bar (else progress is logged).
    on_chunk : callable, optional
        ``on_chunk(done, total)``, called after each finished task (progress reports, tests).
    resume : str or os.PathLike, optional
        The folder of an earlier (interrupted) run of the same campaign (same scenario, same seed): its finished
        samples are kept as they are and only the others run, so the rows are those of an uninterrupted campaign
        (the ``wall_time_s`` of the new ones aside).

    Returns
    -------
    CampaignResult
        The finished samples, the summary and the files written.

    Raises
    ------
    CablequadInputError
        When ``samples``, ``engine``, ``workers`` or ``chunk_size`` is out of range, or ``resume`` is not a run of
        this campaign; the table's and the samples' problems are a :class:`CampaignError`.
    """
    if not isinstance(samples, int) or samples < 1:
        raise CablequadInputError(f"--samples: must be an integer >= 1, got {samples!r}")
    if engine not in ("local", "dask"):
        raise CablequadInputError(f"engine: must be 'local' or 'dask', got {engine!r}")
    if workers is not None and workers < 1:
        raise CablequadInputError(f"--workers: must be >= 1, got {workers}")
    if chunk_size is not None and chunk_size < 1:
        raise CablequadInputError(f"--chunk-size: must be >= 1, got {chunk_size}")
    spec = parse_montecarlo(scenario)
    drawn = draw_samples(spec, scenario, samples, seed)
    validate_samples(spec, scenario, drawn)
    if engine == "dask" and scheduler is not None:
        workers = workers or _dask_threads(scheduler)
    workers = workers or os.cpu_count() or 1
    chunk_size = chunk_size or max(1, min(16, math.ceil(samples / (4 * workers))))
    columns = ["sample", *drawn.columns, *OUTCOME_COLUMNS]
    outcomes, killed = ({}, []) if resume is None else _resumed(resume, spec, scenario, seed, drawn, columns)
    todo = [(i, ov) for i, ov in enumerate(drawn.overrides) if i not in outcomes]
    tasks = _chunks(todo, chunk_size)
    submit_args = (copy.deepcopy(scenario.raw), (spec.position_tolerance, spec.deflection_tolerance_deg))
    folder = out_dir if out_dir is None or isinstance(out_dir, RunFolder) else RunFolder(out_dir, "out_dir")
    journal = None
    if folder is not None:  # every finished sample, as it comes: what --resume reads if this run is killed
        journal = _Journal(folder.stage, {"seed": seed, "scenario": _scenario_json(scenario), "columns": columns})
        journal.add([{"sample": i, **drawn.values[i], **outcomes[i]} for i in sorted(outcomes)])
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=samples, unit="run", desc="montecarlo", leave=False)
    last_log = [0.0]

    def collect(chunk_result):
        for i, out in chunk_result:
            outcomes[i] = out
        if journal is not None:
            journal.add([{"sample": i, **drawn.values[i], **out} for i, out in chunk_result])
        if bar is not None:
            bar.update(len(chunk_result))
        elif time.monotonic() - last_log[0] > 2.0 or len(outcomes) == samples:
            last_log[0] = time.monotonic()
            log.info("%d/%d samples done", len(outcomes), samples)
        if on_chunk is not None:
            on_chunk(len(outcomes), samples)

    t0 = time.perf_counter()
    interrupted = False
    try:
        if engine == "local":
            _run_local(tasks, workers, submit_args, collect, _lost_chunk, _single_samples)
        else:
            _run_dask(tasks, workers, submit_args, collect, scheduler, _lost_chunk)
    except KeyboardInterrupt:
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
    rows = [{"sample": i, **drawn.values[i], **outcomes[i]} for i in sorted(outcomes)]
    engine_name = "local" if engine == "local" else ("dask-local" if scheduler is None else "dask")
    summary = _summary(scenario, spec, rows, samples, seed, wall, interrupted,
                       {"engine": engine_name, "scheduler": scheduler, "workers": workers, "chunk_size": chunk_size,
                        "resumed_from": None if resume is None else str(resume),
                        "samples_resumed": samples - len(todo)})
    result = CampaignResult(columns, rows, summary)
    if folder is not None:
        result.files = write_campaign(result, spec, folder)
        for stage in killed:  # the killed runs' staging folders: their samples are in the table now
            shutil.rmtree(stage, ignore_errors=True)
    return result


def _scenario_record(scenario) -> dict:
    """The scenario as the summary records it: the validated data and the ``[montecarlo]`` table as given."""
    return {**scenario.data, "montecarlo": copy.deepcopy(scenario.raw.get("montecarlo"))}


def _scenario_json(scenario) -> dict:
    """:func:`_scenario_record` as it reads back from ``summary.json``."""
    import json

    return json.loads(dumps_json(_scenario_record(scenario)))


def _resumed(folder, spec, scenario, seed: int, drawn, columns: list) -> tuple[dict, list]:
    """The outcomes (sample -> outcome columns) of the finished samples of an earlier run of this campaign in
    ``folder`` (its samples.csv, and the journals of runs killed before they wrote one), checked to be that
    campaign: same seed, same scenario, same columns, same drawn values. Also returns the staging folders of the
    killed runs read (removed once this run is committed)."""
    import json
    from pathlib import Path

    folder = Path(folder)
    record = _scenario_json(scenario)
    sources = []
    if (folder / "summary.json").exists():
        try:
            summary = json.loads((folder / "summary.json").read_text())
        except (OSError, ValueError) as e:
            raise CablequadInputError(f"--resume: cannot read '{folder / 'summary.json'}' ({e})") from None
        if summary.get("seed") != seed:
            raise CablequadInputError(f"--resume: the campaign in '{folder}' has seed {summary.get('seed')!r}, "
                                      f"not {seed}")
        if summary.get("scenario") != record:
            raise CablequadInputError(f"--resume: the campaign in '{folder}' was run with another scenario (its "
                                      "summary.json records it)")
        old_columns, rows = read_samples(folder / "samples.csv", spec)
        if old_columns != columns:
            raise CablequadInputError(f"--resume: the samples.csv in '{folder}' has other columns than this "
                                      "campaign")
        sources.append(rows)
    killed = []
    for stage, header, rows in _read_journals(folder):
        if header == {"seed": seed, "scenario": record, "columns": columns}:
            sources.append(rows)
            killed.append(stage)
        else:
            log.warning("--resume: %s is the journal of another campaign; not used", stage)
    if not sources:
        raise CablequadInputError(f"--resume: '{folder}' holds no campaign to resume (no summary.json, and no "
                                  "journal of a killed run)")
    outcomes = {}
    for r in (r for rows in sources for r in rows):
        i = r["sample"]
        if i >= len(drawn.values) or i in outcomes:
            continue
        if any(r[c] != drawn.values[i][c] for c in drawn.columns):
            raise CablequadInputError(f"--resume: sample {i} in '{folder}' has other drawn values than this "
                                      "campaign's")
        outcomes[i] = {c: r[c] for c in OUTCOME_COLUMNS}
    return outcomes, killed


def _quantiles(values) -> dict | None:
    a = np.asarray([v for v in values if np.isfinite(v)], dtype=float)
    if a.size == 0:
        return None
    out = {f"q{round(q * 100):02d}": float(np.quantile(a, q)) for q in SETTLING_QUANTILES}
    out.update(min=float(a.min()), max=float(a.max()), mean=float(a.mean()), count=int(a.size))
    return out


def _summary(scenario, spec, rows, samples, seed, wall, interrupted, engine) -> dict:
    done = len(rows)
    converged = sum(r["converged"] for r in rows)
    failed = sum(r["termination"] in ("error", "worker_lost") for r in rows)
    return {
        "cablequad_version": __version__,
        "scenario_file": str(scenario.source) if scenario.source else None,
        "seed": seed,
        "samples_requested": samples,
        "samples_finished": done,
        "interrupted": interrupted,
        "samples_failed": failed,
        "converged": converged,
        "success_rate": converged / done if done else None,
        "terminations": dict(Counter(r["termination"] for r in rows)),
        "cable_slack": sum(r["termination"] == "cable_slack" for r in rows),  # stopped: a rod would have pushed
        "convergence": {"position_tolerance_m": spec.position_tolerance,
                        "deflection_tolerance_deg": spec.deflection_tolerance_deg},
        "settling_time_s": _quantiles(r["settling_time_s"] for r in rows if r["converged"]),
        "parameters": [{"key": p.key, "dist": p.dist, "columns": p.columns} for p in spec.parameters],
        **engine,
        "wall_time_s": wall,
        "trajectories_per_minute": 60.0 * done / wall if wall > 0 else None,
        "scenario": _scenario_record(scenario),
    }


