"""A whole campaign: draw, validate, run on an engine, collect, summarise.
"""

from __future__ import annotations

import copy
import logging
import math
import os
import time
from collections import Counter
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ... import __version__
from ...errors import CablequadInputError
from .engines import _chunks, _dask_threads, _run_dask, _run_local
from .output import write_campaign
from .sampling import draw_samples, validate_samples
from .spec import OUTCOME_COLUMNS, SETTLING_QUANTILES, parse_montecarlo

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
                 on_chunk: Callable[[int, int], None] | None = None) -> CampaignResult:
    """Run ``samples`` draws of ``scenario``'s ``[montecarlo]`` table with seed ``seed``.

    Ctrl-C (KeyboardInterrupt) stops the pool and keeps the finished samples, with ``summary["interrupted"] = True``.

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
    out_dir : str or os.PathLike, optional
        Where :func:`write_campaign` writes the results; None: nothing is written.
    progress : bool, default False
        Show a tqdm progress bar (else progress is logged).
    on_chunk : callable, optional
        ``on_chunk(done, total)``, called after each finished task (progress reports, tests).

    Returns
    -------
    CampaignResult
        The finished samples, the summary and the files written.

    Raises
    ------
    CablequadInputError
        When ``samples``, ``engine``, ``workers`` or ``chunk_size`` is out of range; the table's and the samples'
        problems are a :class:`CampaignError`.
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
    tasks = _chunks(list(enumerate(drawn.overrides)), chunk_size)
    submit_args = (copy.deepcopy(scenario.raw), (spec.position_tolerance, spec.deflection_tolerance_deg))
    outcomes: dict = {}
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=samples, unit="run", desc="montecarlo", leave=False)
    last_log = [0.0]

    def collect(chunk_result):
        for i, out in chunk_result:
            outcomes[i] = out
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
            _run_local(tasks, workers, submit_args, collect)
        else:
            _run_dask(tasks, workers, submit_args, collect, scheduler)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        if bar is not None:
            bar.close()
    wall = time.perf_counter() - t0
    columns = ["sample", *drawn.columns, *OUTCOME_COLUMNS]
    rows = [{"sample": i, **drawn.values[i], **outcomes[i]} for i in sorted(outcomes)]
    engine_name = "local" if engine == "local" else ("dask-local" if scheduler is None else "dask")
    summary = _summary(scenario, spec, rows, samples, seed, wall, interrupted,
                       {"engine": engine_name, "scheduler": scheduler, "workers": workers, "chunk_size": chunk_size})
    result = CampaignResult(columns, rows, summary)
    if out_dir is not None:
        result.files = write_campaign(result, spec, out_dir)
    return result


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
    return {
        "cablequad_version": __version__,
        "scenario_file": str(scenario.source) if scenario.source else None,
        "seed": seed,
        "samples_requested": samples,
        "samples_finished": done,
        "interrupted": interrupted,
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
        "scenario": {**scenario.data, "montecarlo": copy.deepcopy(scenario.raw.get("montecarlo"))},
    }


