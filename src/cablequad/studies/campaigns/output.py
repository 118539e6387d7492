"""A campaign's files: ``samples.csv``, ``samples.parquet`` (or a streamed campaign's Parquet partitions),
``summary.json`` and the plots.
"""

from __future__ import annotations

import csv
import json
import logging
import math
import time
from collections import Counter
from pathlib import Path
from typing import TYPE_CHECKING, Callable

import numpy as np

from ...errors import CablequadInputError
from ...simulation.io import RunFolder, atomic_path, write_json
from .spec import MonteCarloSpec, column_types

log = logging.getLogger("cablequad.studies.campaigns")


# ---- output ------------------------------------------------------------------------------------------------------
def _csv_cell(v) -> str:
    if isinstance(v, float):
        return repr(v)
    return str(v)


if TYPE_CHECKING:
    from .campaign import CampaignResult


def write_campaign(result: CampaignResult, spec: MonteCarloSpec, out_dir) -> list:
    """Write a campaign's files: ``samples.csv``, ``samples.parquet``, the plots and ``summary.json``.

    ``samples.parquet`` is written when pyarrow is installed; ``result.summary["files"]`` is set to the file names.
    The files are committed together or not at all (:class:`~cablequad.simulation.io.RunFolder`): files of an
    earlier run in the folder that this one does not write are removed.

    Parameters
    ----------
    result : CampaignResult
        The finished campaign.
    spec : MonteCarloSpec
        Its ``[montecarlo]`` table (the column types and the plotted keys).
    out_dir : str or os.PathLike or RunFolder
        The output folder, created when missing (or the RunFolder made for it before the campaign ran).

    Returns
    -------
    list of pathlib.Path
        The files written, ``summary.json`` last.

    Raises
    ------
    CablequadInputError
        When the folder cannot be written (one line; nothing written, earlier files unchanged).
    """
    folder = out_dir if isinstance(out_dir, RunFolder) else RunFolder(out_dir, "out_dir")
    with folder.writing() as stage:
        _write_files(result, spec, stage)
    return folder.files


def _write_files(result: CampaignResult, spec: MonteCarloSpec, out: Path) -> None:
    files = []
    with atomic_path(out / "samples.csv") as tmp:
        with open(tmp, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(result.columns)
            for r in result.rows:
                w.writerow([_csv_cell(r[c]) for c in result.columns])
    files.append(out / "samples.csv")
    try:
        import pyarrow.parquet as pq
    except ImportError:
        log.info("pyarrow is not installed: samples.parquet skipped (pip install pyarrow)")
    else:
        table = _arrow_table(spec, result.columns, {c: [r[c] for r in result.rows] for c in result.columns})
        with atomic_path(out / "samples.parquet") as tmp:
            pq.write_table(table, tmp)
        files.append(out / "samples.parquet")
    _write_summary(result, spec, out, files)


def _write_summary(result: CampaignResult, spec: MonteCarloSpec, out: Path, files: list) -> None:
    """Write the plots and ``summary.json`` into ``out``, after ``files`` (the table's, already written there);
    ``result.summary["files"]`` lists them all, relative to ``out``."""
    files = files + _plots(result, spec, out)
    result.summary["files"] = [f.relative_to(out).as_posix() for f in files] + ["summary.json"]
    write_json(result.summary, out / "summary.json")


def _arrow_table(spec: MonteCarloSpec, columns: list, data: dict, metadata: dict | None = None):
    """A pyarrow table of ``data`` (column -> list of values), each column of its type (:func:`column_types`)."""
    import pyarrow as pa

    types = column_types(spec)
    pa_types = {"int64": pa.int64(), "float64": pa.float64(), "bool": pa.bool_(), "string": pa.string()}
    schema = pa.schema([(c, pa_types[types[c]]) for c in columns], metadata=metadata)
    return pa.Table.from_pydict(data, schema=schema)


# ---- streamed campaigns: the samples table as Parquet partitions -------------------------------------------------
SAMPLES_DIR = "samples"  # the partitions of a streamed campaign: <out>/samples/part-NNNNN.parquet
PARTITION_ROWS = 20_000  # rows per partition (a partition is written once it has them, or after PARTITION_SECONDS)
PARTITION_SECONDS = 30.0  # so that a campaign killed outright loses at most about this much finished work
_HEADER_KEY = b"cablequad.campaign"  # the partition's metadata: the campaign it belongs to (seed, scenario, columns)


class _PartitionWriter:
    """The finished samples of a streamed campaign, written as Parquet partitions as they come.

    Rows are kept by column until ``rows`` of them have come (or ``seconds`` have passed since the last
    partition), then written, sorted by ``sample``, as ``<stage>/samples/part-NNNNN.parquet``: a partition holds
    the rows of a group of finished chunks (not a range of indices), each sample in one partition only. Each file
    is written under a dot name and renamed (:func:`~cablequad.simulation.io.atomic_path`), so a partition is
    complete or absent, and only ``part-*.parquet`` names are read back (:func:`_read_partitions`). Each carries
    ``header`` (the campaign: seed, scenario, columns) in its metadata, for ``--resume``.
    """

    def __init__(self, stage: Path, spec: MonteCarloSpec, columns: list, header: dict,
                 rows: int = PARTITION_ROWS, seconds: float = PARTITION_SECONDS):
        self.folder = Path(stage) / SAMPLES_DIR
        self.folder.mkdir(exist_ok=True)
        self.paths: list[Path] = []
        self._spec, self._columns, self._rows, self._seconds = spec, columns, rows, seconds
        self._metadata = {_HEADER_KEY: json.dumps(header).encode()}
        self._data: dict = {c: [] for c in columns}
        self._since = time.monotonic()

    def add(self, rows: list) -> None:
        """Keep ``rows`` (dicts: column -> value); write a partition when enough have come."""
        for r in rows:
            for c in self._columns:
                self._data[c].append(r[c])
        if len(self._data["sample"]) >= self._rows or time.monotonic() - self._since >= self._seconds:
            self.flush()

    def flush(self) -> None:
        """Write the rows kept so far as the next partition (nothing when there are none); they are dropped once
        it is written, and kept when the write fails (Ctrl-C, a full disk), for the next try."""
        import pyarrow.parquet as pq

        if not self._data["sample"]:
            return
        table = _arrow_table(self._spec, self._columns, self._data, self._metadata)
        table = table.take(np.argsort(np.asarray(self._data["sample"]), kind="stable"))
        path = self.folder / f"part-{len(self.paths):05d}.parquet"
        with atomic_path(path) as tmp:
            pq.write_table(table, tmp)
        self.paths.append(path)
        self._data = {c: [] for c in self._columns}
        self._since = time.monotonic()


def _read_partitions(folder) -> list:
    """``[(path, header), ...]`` of the finished partitions of streamed campaigns in ``folder``: committed ones
    (``folder/samples``) first, then those of runs killed before they committed (in their staging folders).

    Only complete partitions are listed: files named ``part-*.parquet`` (a partition being written has a dot
    name) whose footer reads; one that does not read is skipped with a warning (its samples run again).
    """
    import pyarrow.parquet as pq

    from ...simulation.io import STAGE_PREFIX

    folder = Path(folder)
    found = []
    for path in [*sorted((folder / SAMPLES_DIR).glob("part-*.parquet")),
                 *sorted(folder.glob(f"{STAGE_PREFIX}*/{SAMPLES_DIR}/part-*.parquet"))]:
        try:
            header = json.loads((pq.read_schema(path).metadata or {})[_HEADER_KEY])
        except (OSError, ValueError, KeyError) as e:  # pyarrow's ArrowInvalid is a ValueError
            log.warning("--resume: %s is not a partition of a campaign (%s); not used", path, e)
            continue
        found.append((path, header))
    return found


def _partition_rows(path: Path) -> list:
    """The rows of one partition, as dicts (column -> ``int``, ``float``, ``bool`` or ``str``; floats exactly)."""
    import pyarrow.parquet as pq

    return pq.read_table(path).to_pylist()


def _read_column(paths: list, name: str) -> np.ndarray:
    """Column ``name`` of the partitions ``paths``, in sample order (two columns read at a time: bounded)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.concat_tables([pq.read_table(p, columns=list(dict.fromkeys(["sample", name]))) for p in paths])
    order = np.argsort(table["sample"].to_numpy(), kind="stable")
    return table[name].to_numpy(zero_copy_only=False)[order]


def _count_column(paths: list, name: str) -> Counter:
    """How often each value of column ``name`` occurs in the partitions ``paths`` (one column read at a time)."""
    import pyarrow.parquet as pq

    counts: Counter = Counter()
    for p in paths:
        for item in pq.read_table(p, columns=[name])[name].value_counts().to_pylist():
            counts[item["values"]] += item["counts"]
    return counts


def read_samples(path, spec: MonteCarloSpec) -> tuple[list, list]:
    """Read a campaign's ``samples.csv`` back, each cell as the type of its column (floats exactly).

    Parameters
    ----------
    path : str or os.PathLike
        The ``samples.csv`` written by :func:`write_campaign`.
    spec : MonteCarloSpec
        The campaign's ``[montecarlo]`` table (the column types).

    Returns
    -------
    columns : list of str
        The header.
    rows : list of dict
        One dict per row, column -> value (``int``, ``float``, ``bool`` or ``str``).

    Raises
    ------
    CablequadInputError
        When the file cannot be read or a cell does not parse as its column's type (``--resume``).
    """
    types = column_types(spec)
    parse: dict[str, Callable] = {"int64": int, "float64": float, "string": str,
                                  "bool": {"True": True, "False": False}.__getitem__}
    try:
        with open(path, newline="") as fh:
            reader = csv.reader(fh)
            columns = next(reader)
            rows = [{c: parse[types[c]](v) for c, v in zip(columns, line, strict=True)} for line in reader]
    except (OSError, StopIteration, KeyError, ValueError) as e:
        raise CablequadInputError(f"--resume: cannot read '{path}' as a campaign's samples table "
                                  f"({type(e).__name__}: {e})") from None
    return columns, rows


JOURNAL = ".journal.jsonl"  # in the run's staging folder; not committed (a dot file)


class _Journal:
    """The finished samples of a running campaign, one JSON line each, flushed as they come.

    It lives in the run's staging folder (:class:`~cablequad.simulation.io.RunFolder`), so a campaign that ends
    normally removes it with that folder; a campaign killed outright leaves it for ``--resume``
    (:func:`_read_journals`). The first line is ``header``; floats are written with ``repr``, so read back exactly.
    """

    def __init__(self, stage: Path, header: dict):
        self._fh = open(Path(stage) / JOURNAL, "w")
        self._write(header)

    def _write(self, obj) -> None:
        self._fh.write(json.dumps(obj, default=lambda o: o.item()) + "\n")

    def add(self, rows: list) -> None:
        """Append ``rows`` (dicts: column -> value) and flush them to the file."""
        for r in rows:
            self._write(r)
        self._fh.flush()

    def close(self) -> None:
        """Close the file."""
        self._fh.close()


def _read_journals(folder) -> list:
    """``[(staging folder, header, rows), ...]`` of the journals that killed campaigns left in ``folder``.

    A line cut short by the kill is skipped.
    """
    from ...simulation.io import STAGE_PREFIX

    found = []
    for path in sorted(Path(folder).glob(f"{STAGE_PREFIX}*/{JOURNAL}")):
        lines = []
        with open(path) as fh:
            for line in fh:
                try:
                    lines.append(json.loads(line))
                except ValueError:  # the last line, cut short by the kill
                    pass
        if lines:
            found.append((path.parent, lines[0], lines[1:]))
    return found


def _bins(x: np.ndarray):
    """Labels and the bin of each value: the distinct values when few, else 10 equal-width bins."""
    distinct = np.unique(x)
    if distinct.size <= 10:
        return [f"{v:.4g}" for v in distinct], np.searchsorted(distinct, x), distinct
    edges = np.linspace(x.min(), x.max(), 11)
    idx = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, 9)
    return [f"{a:.3g}" for a in edges[:-1]], idx, 0.5 * (edges[:-1] + edges[1:])


def _plots(result: CampaignResult, spec: MonteCarloSpec, out: Path) -> list:
    """The success-rate and settling-time figures; columns come from :meth:`CampaignResult.column` (a streamed
    campaign's are read back from its partitions one at a time)."""
    if not result.summary["samples_finished"]:
        return []
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        log.info("matplotlib is not installed: plots skipped (pip install 'cablequad[viz]')")
        return []
    files = []
    numeric = [c for p in spec.parameters if p.kind in ("float64", "int64") for c in p.columns]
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

