"""Monte Carlo campaigns: many runs of one scenario with some keys drawn from distributions.

The scenario's ``[montecarlo]`` table names the distributions (dotted scenario keys, as in
:meth:`~cablequad.scenario.Scenario.with_overrides`) and the convergence criterion::

    [montecarlo.parameters]
    "initial.swing_angle_deg" = { dist = "uniform", low = 0.0, high = 60.0 }      # derived, see below
    "cable.link_masses" = { dist = "normal", mean = 0.1, std = 0.01, clip = [0.01, 1.0] }   # every entry
    "environment.force_disturbance" = { dist = "normal", mean = [0, 0, 0], std = 0.01 }
    "controller.k_x" = { dist = "choice", values = [8.0, 12.8, 16.0] }
    [montecarlo.convergence]
    position_tolerance = 0.01         # m, |x - x_d| at the end (and the band of the settling time)
    deflection_tolerance_deg = 2.0    # deg, largest link deflection from e3 at the end

Distributions: ``uniform`` (``low``, ``high``), ``normal`` (``mean``, ``std`` >= 0, optional ``clip = [lo, hi]``),
``choice`` (``values``: numbers, booleans or strings; for a list-valued key each value may also be a whole list).
For a list-valued key (e.g. ``cable.link_masses``) each entry is drawn independently; ``low``/``high``/``mean``/
``std`` may be one number (every entry) or one per entry. ``initial.swing_angle_deg`` is derived: the whole cable
is rotated about e2 by that angle from the vertical, links straight and at rest (``q_i = [sin a, 0, cos a]``,
``omega_i = 0``); it cannot be combined with ``initial.link_directions`` / ``initial.link_angular_velocities``.

Reproducibility: every sample is drawn up front in the parent, sample ``i`` from
``default_rng(SeedSequence(seed).spawn(n)[i])`` (parameters in table order), and validated there through
``with_overrides`` before anything runs; workers only simulate. Results are sorted by sample index, so the table
is the same whatever the number of workers or the engine (only ``wall_time_s`` differs), and sample ``i`` does not
depend on ``--samples``.

Engines: ``"local"`` (a process pool, chunks of several samples per task) and ``"dask"`` (``dask.distributed``:
an existing scheduler, or a ``LocalCluster`` started in-process when no address is given).
"""

from __future__ import annotations

import copy
import csv
import difflib
import logging
import math
import os
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from . import __version__
from .errors import CablequadInputError, ScenarioError
from .io import atomic_path, write_json

log = logging.getLogger("cablequad.campaigns")

SWING_KEY = "initial.swing_angle_deg"
DISTRIBUTIONS = {"uniform": ("low", "high"), "normal": ("mean", "std"), "choice": ("values",)}
OPTIONAL = {"normal": ("clip",)}
CONVERGENCE_DEFAULTS = {"position_tolerance": 0.01, "deflection_tolerance_deg": 2.0}
SETTLING_QUANTILES = (0.05, 0.25, 0.5, 0.75, 0.95)

#: The outcome columns of the samples table, after ``sample`` and the sampled columns, with their types.
OUTCOME_COLUMNS = {
    "converged": "bool",
    "settling_time_s": "float64",            # first time after which |x - x_d| <= position_tolerance for good
    "peak_link_deflection_deg": "float64",   # max over time and links of the angle between q_i and e3
    "peak_tilt_deg": "float64",              # max over time of the angle between R e3 and e3
    "final_position_error_m": "float64",
    "final_e_q": "float64",
    "final_e_omega_rad_s": "float64",
    "final_Psi": "float64",
    "final_link_deflection_deg": "float64",  # largest link deflection at the last sample
    "t_end_s": "float64",
    "termination": "string",
    "message": "string",
    "wall_time_s": "float64",
}


class CampaignError(CablequadInputError):
    """A ``[montecarlo]`` table that cannot be used; ``str()`` is one line naming the field."""


# ---- the [montecarlo] table --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ParameterSpec:
    """One sampled key: ``size`` is None for a scalar key, else the number of entries (one column each)."""

    key: str
    dist: str
    args: dict
    size: int | None
    kind: str  # column type: "float64", "bool" or "string"
    whole: bool = False  # choice among whole lists for a list-valued key

    @property
    def columns(self) -> list[str]:
        return [self.key] if self.size is None else [f"{self.key}[{i}]" for i in range(self.size)]


@dataclass(frozen=True)
class MonteCarloSpec:
    parameters: tuple[ParameterSpec, ...]
    position_tolerance: float
    deflection_tolerance_deg: float

    @property
    def columns(self) -> list[str]:
        return [c for p in self.parameters for c in p.columns]


def _where(key: str, arg: str | None = None) -> str:
    return f'scenario.montecarlo.parameters["{key}"]' + (f".{arg}" if arg else "")


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _leaf_keys(d: dict, prefix: str = "") -> list[str]:
    out = []
    for k, v in d.items():
        out += _leaf_keys(v, f"{prefix}{k}.") if isinstance(v, dict) else [f"{prefix}{k}"]
    return out


def _lookup(data: dict, key: str):
    node = data
    for part in key.split("."):
        if not isinstance(node, dict) or part not in node:
            keys = _leaf_keys(data) + [SWING_KEY]
            close = difflib.get_close_matches(key, keys, n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise CampaignError(f"{_where(key)}: unknown scenario key{hint}")
        node = node[part]
    return node


def _numbers(key, arg, value, size) -> np.ndarray:
    """A number, or (for a list-valued key) one number per entry, as an array broadcastable to ``(size,)``."""
    if _is_number(value):
        return np.array(float(value))
    if size is not None and isinstance(value, list):
        if len(value) != size:
            raise CampaignError(f"{_where(key, arg)}: must have one entry per entry of the key ({size}), "
                                f"got {len(value)}")
        for i, v in enumerate(value):
            if not _is_number(v):
                raise CampaignError(f"{_where(key, arg)}[{i}]: expected a finite number, got {v!r}")
        return np.array(value, dtype=float)
    what = "a finite number" if size is None else f"a finite number or {size} of them"
    raise CampaignError(f"{_where(key, arg)}: expected {what}, got {value!r}")


def _parameter(key: str, table: Any, data: dict) -> ParameterSpec:
    if not isinstance(table, dict):
        raise CampaignError(f"{_where(key)}: expected a table such as {{ dist = \"uniform\", low = 0, high = 1 }}, "
                            f"got {table!r}")
    dist = table.get("dist")
    if dist is None:
        raise CampaignError(f"{_where(key, 'dist')}: missing required key; known: {', '.join(DISTRIBUTIONS)}")
    if dist not in DISTRIBUTIONS:
        close = difflib.get_close_matches(str(dist), list(DISTRIBUTIONS), n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        raise CampaignError(f"{_where(key, 'dist')}: unknown distribution {dist!r}; known: "
                            f"{', '.join(DISTRIBUTIONS)}{hint}")
    allowed = ("dist", *DISTRIBUTIONS[dist], *OPTIONAL.get(dist, ()))
    for arg in table:
        if arg not in allowed:
            raise CampaignError(f"{_where(key, arg)}: unknown key for dist = {dist!r}; expected one of "
                                f"{', '.join(allowed)}")
    for arg in DISTRIBUTIONS[dist]:
        if arg not in table:
            raise CampaignError(f"{_where(key, arg)}: missing required key for dist = {dist!r}")
    if key == SWING_KEY:
        size, current = None, 0.0
    else:
        current = _lookup(data, key)
        if isinstance(current, dict):
            raise CampaignError(f"{_where(key)}: is a table; name one of its keys, e.g. "
                                f"{key}.{next(iter(current), 'key')}")
        if isinstance(current, list) and any(isinstance(c, list) for c in current):
            raise CampaignError(f"{_where(key)}: nested arrays are not sampled (sample a derived quantity such as "
                                f"{SWING_KEY!r} instead)")
        size = len(current) if isinstance(current, list) else None
    if dist == "choice":
        values = table["values"]
        if not isinstance(values, list) or not values:
            raise CampaignError(f"{_where(key, 'values')}: expected a non-empty array, got {values!r}")
        whole = size is not None and all(isinstance(v, list) for v in values)
        flat = [x for v in values for x in v] if whole else values
        if whole and any(len(v) != size for v in values):
            raise CampaignError(f"{_where(key, 'values')}: each array must have {size} entries")
        if all(isinstance(v, bool) for v in flat):
            kind = "bool"
        elif all(_is_number(v) for v in flat):
            kind = "float64"
        elif all(isinstance(v, str) for v in flat):
            kind = "string"
        else:
            raise CampaignError(f"{_where(key, 'values')}: expected finite numbers, booleans or strings of one "
                                f"type, got {values!r}")
        return ParameterSpec(key, dist, {"values": values}, size, kind, whole)
    if isinstance(current, (bool, str)):
        raise CampaignError(f"{_where(key, 'dist')}: {key} is not a number; only dist = 'choice' applies")
    if dist == "uniform":
        low, high = (_numbers(key, a, table[a], size) for a in ("low", "high"))
        if np.any(low > high):
            raise CampaignError(f"{_where(key, 'high')}: must be >= low, got low = {table['low']!r}, "
                                f"high = {table['high']!r}")
        return ParameterSpec(key, dist, {"low": low, "high": high}, size, "float64")
    mean, std = (_numbers(key, a, table[a], size) for a in ("mean", "std"))
    if np.any(std < 0):
        raise CampaignError(f"{_where(key, 'std')}: must be >= 0, got {table['std']!r}")
    args = {"mean": mean, "std": std}
    if "clip" in table:
        clip = table["clip"]
        if not (isinstance(clip, list) and len(clip) == 2 and all(_is_number(c) for c in clip)
                and clip[0] <= clip[1]):
            raise CampaignError(f"{_where(key, 'clip')}: expected [low, high] with low <= high, got {clip!r}")
        args["clip"] = (float(clip[0]), float(clip[1]))
    return ParameterSpec(key, dist, args, size, "float64")


def parse_montecarlo(scenario) -> MonteCarloSpec:
    """The scenario's ``[montecarlo]`` table, checked (raises :class:`CampaignError` naming the field)."""
    table = scenario.raw.get("montecarlo") or {}
    params = table.get("parameters") or {}
    if not params:
        raise CampaignError("scenario.montecarlo.parameters: missing; name at least one key to sample, e.g. "
                            f'"{SWING_KEY}" = {{ dist = "uniform", low = 0.0, high = 60.0 }}')
    if SWING_KEY in params:
        for other in ("initial.link_directions", "initial.link_angular_velocities"):
            if other in params:
                raise CampaignError(f"{_where(other)}: cannot be sampled together with {SWING_KEY!r}, which sets it")
    specs = tuple(_parameter(k, v, scenario.data) for k, v in params.items())
    conv = dict(CONVERGENCE_DEFAULTS)
    for k, v in (table.get("convergence") or {}).items():
        if k not in conv:
            raise CampaignError(f"scenario.montecarlo.convergence.{k}: unknown key; expected one of "
                                f"{', '.join(CONVERGENCE_DEFAULTS)}")
        if not _is_number(v) or v <= 0:
            raise CampaignError(f"scenario.montecarlo.convergence.{k}: must be a number > 0, got {v!r}")
        conv[k] = float(v)
    return MonteCarloSpec(specs, conv["position_tolerance"], conv["deflection_tolerance_deg"])


# ---- drawing samples ---------------------------------------------------------------------------------------------
def swing_overrides(n_links: int, angle_deg: float) -> dict:
    """Overrides putting the whole cable straight at ``angle_deg`` from e3, rotated about e2, at rest."""
    a = math.radians(angle_deg)
    q = [math.sin(a), 0.0, math.cos(a)]
    return {"initial.link_directions": [list(q) for _ in range(n_links)],
            "initial.link_angular_velocities": [[0.0, 0.0, 0.0] for _ in range(n_links)]}


def _draw(p: ParameterSpec, rng: np.random.Generator):
    """One value of one parameter (a scalar, or a list of ``p.size``), plain Python."""
    shape = None if p.size is None else (p.size,)
    if p.dist == "uniform":
        a = rng.uniform(p.args["low"], p.args["high"], size=shape)
    elif p.dist == "normal":
        a = rng.normal(p.args["mean"], p.args["std"], size=shape)
        if "clip" in p.args:
            a = np.clip(a, *p.args["clip"])
    else:
        values = p.args["values"]
        conv = float if p.kind == "float64" else (lambda v: v)
        if p.whole:
            return [conv(x) for x in values[int(rng.integers(len(values)))]]
        idx = rng.integers(len(values), size=shape)
        return conv(values[int(idx)]) if p.size is None else [conv(values[i]) for i in idx]
    return a.tolist() if p.size is not None else float(a)


@dataclass(frozen=True)
class Samples:
    """The drawn samples: ``values[i]`` maps each column to sample ``i``'s value; ``overrides[i]`` is what
    :meth:`~cablequad.scenario.Scenario.with_overrides` receives for it."""

    columns: list
    values: list
    overrides: list


def draw_samples(spec: MonteCarloSpec, base, n: int, seed: int) -> Samples:
    """Draw ``n`` samples: sample ``i`` from ``default_rng(SeedSequence(seed).spawn(n)[i])``, parameters in
    table order, so that it depends only on ``seed`` and ``i`` (not on ``n``, the workers or the engine)."""
    values, overrides = [], []
    n_links = base.params.n
    for child in np.random.SeedSequence(seed).spawn(n):
        rng = np.random.default_rng(child)
        row, ov = {}, {}
        for p in spec.parameters:
            v = _draw(p, rng)
            row.update(zip(p.columns, [v] if p.size is None else v))
            if p.key == SWING_KEY:
                ov.update(swing_overrides(n_links, v))
            else:
                ov[p.key] = v
        values.append(row)
        overrides.append(ov)
    return Samples(spec.columns, values, overrides)


def _culprit(spec: MonteCarloSpec, err: ScenarioError) -> str:
    where = err.field.removeprefix("scenario.")
    for p in spec.parameters:
        targets = ("initial.link_directions", "initial.link_angular_velocities") if p.key == SWING_KEY else (p.key,)
        if any(where == t or where.startswith(t + "[") or where.startswith(t + ".") for t in targets):
            return _where(p.key)
    return "scenario.montecarlo.parameters"


def validate_samples(spec: MonteCarloSpec, base, samples: Samples) -> None:
    """Every sampled scenario through ``with_overrides``; the first invalid one is a :class:`CampaignError`."""
    for i, ov in enumerate(samples.overrides):
        try:
            base.with_overrides(**ov)
        except ScenarioError as e:
            clip = " (give clip = [low, high] to keep a normal distribution in range)" \
                if any(p.dist == "normal" and "clip" not in p.args for p in spec.parameters) else ""
            raise CampaignError(f"{_culprit(spec, e)}: sample {i} gives an invalid scenario: {e}{clip}") from None


# ---- running one sample (in a worker) ----------------------------------------------------------------------------
_BASE_CACHE: dict = {}


def _base(raw: dict):
    from .scenario import scenario_from_dict

    key = repr(raw)
    if key not in _BASE_CACHE:
        _BASE_CACHE.clear()
        _BASE_CACHE[key] = scenario_from_dict(raw)
    return _BASE_CACHE[key]


def evaluate(traj, x_desired, position_tolerance: float, deflection_tolerance_deg: float) -> dict:
    """The outcome columns of one trajectory (see :data:`OUTCOME_COLUMNS`)."""
    from . import metrics

    nan = float("nan")
    out = {"termination": traj.termination.value, "message": traj.message, "t_end_s": float(traj.t_end),
           "wall_time_s": float(traj.wall_time)}
    if len(traj) == 0:
        out.update(converged=False, settling_time_s=nan, peak_link_deflection_deg=nan, peak_tilt_deg=nan,
                   final_position_error_m=nan, final_e_q=nan, final_e_omega_rad_s=nan, final_Psi=nan,
                   final_link_deflection_deg=nan)
        return out
    pos = metrics.position_error(traj, x_desired)
    defl = metrics.deflection_deg(traj)
    tilt = np.degrees(np.arccos(np.clip(traj.R[:, 2, 2], -1.0, 1.0)))
    final = metrics.final_errors(traj, x_desired)
    completed = traj.termination.value == "completed"
    out.update(
        converged=bool(completed and final["position_error_m"] <= position_tolerance
                       and float(defl[-1].max()) <= deflection_tolerance_deg),
        settling_time_s=metrics.settling_time(traj.t, pos, position_tolerance) if completed else nan,
        peak_link_deflection_deg=float(defl.max()), peak_tilt_deg=float(tilt.max()),
        final_position_error_m=final["position_error_m"], final_e_q=final["e_q"],
        final_e_omega_rad_s=final["e_omega_rad_s"], final_Psi=final["Psi"],
        final_link_deflection_deg=float(defl[-1].max()))
    return out


def run_sample(base, overrides: dict, position_tolerance: float, deflection_tolerance_deg: float) -> dict:
    from .simulation import simulate

    t0 = time.perf_counter()
    try:
        sc = base.with_overrides(**overrides)
        traj = simulate(sc)
        xd = traj.extra.get("x_desired", np.zeros(3))
        out = evaluate(traj, xd, position_tolerance, deflection_tolerance_deg)
    except Exception as e:  # one bad sample must not end a campaign: recorded, and counted in the summary
        out = {c: float("nan") for c, t in OUTCOME_COLUMNS.items() if t == "float64"}
        out.update(converged=False, termination="error", message=f"{type(e).__name__}: {e}")
    out["wall_time_s"] = time.perf_counter() - t0
    return out


def run_chunk(base_raw: dict, tolerances: tuple, items: list) -> list:
    """Run ``items`` = ``[(index, overrides), ...]``; returns ``[(index, outcome), ...]``."""
    base = _base(base_raw)
    return [(i, run_sample(base, ov, *tolerances)) for i, ov in items]


def _ignore_sigint():
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent handles Ctrl-C and stops the pool


# ---- engines -----------------------------------------------------------------------------------------------------
def _chunks(items: list, size: int) -> list:
    return [items[k:k + size] for k in range(0, len(items), size)]


def _run_local(tasks, workers, submit_args, on_chunk):
    from concurrent.futures import ProcessPoolExecutor, as_completed

    ex = ProcessPoolExecutor(max_workers=workers, initializer=_ignore_sigint)
    futures = [ex.submit(run_chunk, *submit_args, t) for t in tasks]
    try:
        for fut in as_completed(futures):
            on_chunk(fut.result())
    except KeyboardInterrupt:
        for f in futures:
            f.cancel()
        procs = list(getattr(ex, "_processes", {}).values())
        ex.shutdown(wait=False, cancel_futures=True)
        for p in procs:  # stop the chunks in flight now rather than waiting for them
            p.terminate()
        raise
    ex.shutdown(wait=True)


def _run_dask(tasks, workers, submit_args, on_chunk, scheduler):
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


# ---- the campaign ------------------------------------------------------------------------------------------------
@dataclass
class CampaignResult:
    """``rows``: one dict per finished sample, sorted by ``sample``, keys :attr:`columns`."""

    columns: list
    rows: list
    summary: dict
    files: list = field(default_factory=list)

    @property
    def interrupted(self) -> bool:
        return bool(self.summary.get("interrupted"))

    def column(self, name: str) -> np.ndarray:
        return np.array([r[name] for r in self.rows])


def _column_types(spec: MonteCarloSpec) -> dict:
    types = {"sample": "int64"}
    for p in spec.parameters:
        types.update({c: p.kind for c in p.columns})
    types.update(OUTCOME_COLUMNS)
    return types


def run_campaign(scenario, samples: int, seed: int, *, workers: int | None = None, engine: str = "local",
                 scheduler: str | None = None, chunk_size: int | None = None, out_dir=None, progress: bool = False,
                 on_chunk: Callable[[int, int], None] | None = None) -> CampaignResult:
    """Run ``samples`` draws of ``scenario``'s ``[montecarlo]`` table with seed ``seed``.

    ``engine`` is ``"local"`` (process pool of ``workers``, default ``os.cpu_count()``) or ``"dask"`` (the
    scheduler at ``scheduler``, or a LocalCluster of ``workers`` processes when None). ``chunk_size`` samples
    go to each task (default: about four tasks per worker). Ctrl-C (KeyboardInterrupt) stops the pool and keeps
    the finished samples, with ``summary["interrupted"] = True``. ``on_chunk(done, total)`` is called after each
    finished task (a hook for progress reports and tests). With ``out_dir``, :func:`write_campaign` writes the
    results there.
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
        "convergence": {"position_tolerance_m": spec.position_tolerance,
                        "deflection_tolerance_deg": spec.deflection_tolerance_deg},
        "settling_time_s": _quantiles(r["settling_time_s"] for r in rows if r["converged"]),
        "parameters": [{"key": p.key, "dist": p.dist, "columns": p.columns} for p in spec.parameters],
        **engine,
        "wall_time_s": wall,
        "trajectories_per_minute": 60.0 * done / wall if wall > 0 else None,
        "scenario": {**scenario.data, "montecarlo": copy.deepcopy(scenario.raw.get("montecarlo"))},
    }


# ---- output ------------------------------------------------------------------------------------------------------
def _csv_cell(v) -> str:
    if isinstance(v, float):
        return repr(v)
    return str(v)


def write_campaign(result: CampaignResult, spec: MonteCarloSpec, out_dir) -> list:
    """``samples.csv``, ``samples.parquet`` (when pyarrow is installed), the plots and ``summary.json``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files = []
    with atomic_path(out / "samples.csv") as tmp:
        with open(tmp, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(result.columns)
            for r in result.rows:
                w.writerow([_csv_cell(r[c]) for c in result.columns])
    files.append(out / "samples.csv")
    types = _column_types(spec)
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        log.info("pyarrow is not installed: samples.parquet skipped (pip install pyarrow)")
    else:
        pa_types = {"int64": pa.int64(), "float64": pa.float64(), "bool": pa.bool_(), "string": pa.string()}
        schema = pa.schema([(c, pa_types[types[c]]) for c in result.columns])
        table = pa.Table.from_pydict({c: [r[c] for r in result.rows] for c in result.columns}, schema=schema)
        with atomic_path(out / "samples.parquet") as tmp:
            pq.write_table(table, tmp)
        files.append(out / "samples.parquet")
    files += _plots(result, spec, out)
    result.summary["files"] = [f.name for f in files] + ["summary.json"]
    files.append(write_json(result.summary, out / "summary.json"))
    return files


def _bins(x: np.ndarray):
    """Labels and the bin of each value: the distinct values when few, else 10 equal-width bins."""
    distinct = np.unique(x)
    if distinct.size <= 10:
        return [f"{v:.4g}" for v in distinct], np.searchsorted(distinct, x), distinct
    edges = np.linspace(x.min(), x.max(), 11)
    idx = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, 9)
    return [f"{a:.3g}" for a in edges[:-1]], idx, 0.5 * (edges[:-1] + edges[1:])


def _plots(result: CampaignResult, spec: MonteCarloSpec, out: Path) -> list:
    if not result.rows:
        return []
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        log.info("matplotlib is not installed: plots skipped (pip install 'cablequad[viz]')")
        return []
    files = []
    numeric = [c for p in spec.parameters if p.kind == "float64" for c in p.columns]
    ok = result.column("converged").astype(bool)
    if numeric:
        cols = min(3, len(numeric))
        nrows = math.ceil(len(numeric) / cols)
        fig, axes = plt.subplots(nrows, cols, figsize=(4.2 * cols, 3.2 * nrows), squeeze=False)
        for ax, c in zip(axes.flat, numeric):
            x = result.column(c).astype(float)
            labels, idx, centers = _bins(x)
            rate = [ok[idx == k].mean() if np.any(idx == k) else np.nan for k in range(len(labels))]
            count = [int(np.sum(idx == k)) for k in range(len(labels))]
            ax.bar(range(len(labels)), rate, color="tab:blue")
            for k, n in enumerate(count):
                ax.text(k, 1.02, str(n), ha="center", va="bottom", fontsize=7)
            ax.set_xticks(range(len(labels)), labels, rotation=45, fontsize=7)
            ax.set_ylim(0, 1.12)
            ax.set_xlabel(c + (" (bin start)" if len(labels) == 10 and np.unique(x).size > 10 else ""))
            ax.set_ylabel("success rate")
        for ax in list(axes.flat)[len(numeric):]:
            ax.set_visible(False)
        fig.suptitle(f"success rate ({int(ok.sum())}/{len(ok)}; sample counts above the bars)")
        fig.tight_layout()
        files.append(_save(fig, out / "success_rate.png"))
        plt.close(fig)
    fig, ax = plt.subplots(figsize=(5, 3.5))
    ts = result.column("settling_time_s").astype(float)[ok]
    ts = ts[np.isfinite(ts)]
    if ts.size:
        ax.hist(ts, bins=min(30, max(5, ts.size // 3)), color="tab:green")
    ax.set_xlabel(f"settling time, |x - x_d| <= {spec.position_tolerance:g} m (s)")
    ax.set_ylabel("converged samples")
    ax.set_title(f"settling time ({ts.size} converged samples)")
    fig.tight_layout()
    files.append(_save(fig, out / "settling_time_hist.png"))
    plt.close(fig)
    return files


def _save(fig, path: Path) -> Path:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    return path


__all__ = ["OUTCOME_COLUMNS", "SWING_KEY", "CampaignError", "CampaignResult", "MonteCarloSpec", "ParameterSpec",
           "Samples", "draw_samples", "evaluate", "parse_montecarlo", "run_campaign", "run_sample",
           "swing_overrides", "validate_samples", "write_campaign"]
