"""A campaign's files: ``samples.csv``, ``samples.parquet``, ``summary.json`` and the plots.
"""

from __future__ import annotations

import csv
import logging
import math
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ...simulation.io import atomic_path, write_json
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

    Parameters
    ----------
    result : CampaignResult
        The finished campaign.
    spec : MonteCarloSpec
        Its ``[montecarlo]`` table (the column types and the plotted keys).
    out_dir : str or os.PathLike
        The output folder, created when missing.

    Returns
    -------
    list of pathlib.Path
        The files written, ``summary.json`` last.
    """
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
    types = column_types(spec)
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

