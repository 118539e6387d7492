"""Reading and writing runs: the trajectory (npz, csv or mat; read back from npz) and ``summary.json``, each
written atomically. The trajectory is any object with the fields of :class:`~cablequad.simulation.trajectory.Trajectory`
(this module does not import that class, which imports this one).

A file is first written next to its destination under a temporary name and then renamed into place, so a
reader never sees a half-written file and an interrupted write leaves the previous file (or none).
"""

from __future__ import annotations

import json
import os
import re
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from ..model.dynamics import energies
from ..model.params import Params
from .kinds import DIAG_LAYOUT, DIAG_SIZE

FORMATS = ("npz", "csv", "mat")
# The arrays of the simulate format, with their shapes (N samples, n links).
ARRAY_FIELDS = ("t", "x", "v", "R", "Omega", "q", "omega", "f", "M", "u")
# What the model gives from those (saved for readers of the file; a Trajectory recomputes them from its params).
DERIVED_FIELDS = ("payload", "tension")
# The entries of ``Trajectory.extra`` that are saved and read back: x_d ((3,) or (N, 3), m), the payload reference
# y_d (N, 3) (m), the time after which tracking is judged (s) and the wind at the vehicle (N, 3) (m/s, inertial).
EXTRA_FIELDS = ("x_desired", "payload_desired", "settle_time", "wind")
_PARAM_FIELDS = ("mass", "inertia", "link_masses", "link_lengths", "gravity", "force_disturbance",
                 "moment_disturbance", "vehicle_drag", "cable_drag")  # drag: absent from older files (zero)


@contextmanager
def atomic_path(path: Path):
    """Yield a temporary path in ``path``'s folder; rename it onto ``path`` when the block succeeds."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=path.suffix)
    os.close(fd)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes the file private; give it the permissions of a plain open()
    try:
        yield Path(tmp)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def csv_columns(n: int) -> list[str]:
    """Column names of the CSV format: one row per sample, SI units, paper frames."""
    cols = ["t"] + [f"x_{k}" for k in "123"] + [f"v_{k}" for k in "123"]
    cols += [f"R_{a}{b}" for a in "123" for b in "123"] + [f"Omega_{k}" for k in "123"]
    cols += [f"q{i}_{k}" for i in range(1, n + 1) for k in "123"]
    cols += [f"omega{i}_{k}" for i in range(1, n + 1) for k in "123"]
    cols += ["f"] + [f"M_{k}" for k in "123"] + [f"u_{k}" for k in "123"]
    return cols


def params_arrays(params: Params) -> dict:
    """The model as ``param_<field>`` arrays, stored next to a trajectory's samples."""
    return {f"param_{k}": np.asarray(getattr(params, k), dtype=float) for k in _PARAM_FIELDS}


def params_from_arrays(d) -> Params:
    fields: dict[str, Any] = {k: (float(d[f"param_{k}"]) if np.ndim(d[f"param_{k}"]) == 0
                                  else np.array(d[f"param_{k}"])) for k in _PARAM_FIELDS if f"param_{k}" in d}
    return Params(**fields)


def trajectory_arrays(traj) -> dict:
    """The arrays of the simulate file format: :data:`ARRAY_FIELDS`, ``z``, ``work``, the diagnostics by name,
    the model (:func:`params_arrays`) with what it gives, ``payload`` (N, 3) (m) and ``tension`` (N, n) (N, positive
    when taut), and the :data:`EXTRA_FIELDS` the run has."""
    d = {k: getattr(traj, k) for k in ARRAY_FIELDS}
    d["z"] = traj.z
    d["work"] = traj.work
    d.update(traj.diagnostics)
    if traj.params is not None:
        d.update(params_arrays(traj.params))
        d.update({k: getattr(traj, k) for k in DERIVED_FIELDS})
    d.update({k: np.asarray(traj.extra[k], dtype=float) for k in EXTRA_FIELDS if k in traj.extra})
    return d


def read_npz(path: Path) -> dict:
    """The fields of a trajectory from a file of :func:`write_trajectory`.

    Files from older versions lack some arrays: ``z`` is then empty, ``work`` and the diagnostics NaN, and
    ``extra`` holds only the :data:`EXTRA_FIELDS` present (``settle_time`` as a float). The :data:`DERIVED_FIELDS`
    are not read: the trajectory recomputes them from its state and model.

    Parameters
    ----------
    path : Path
        The ``.npz`` file.

    Returns
    -------
    dict
        Keyword arguments of :class:`~cablequad.simulation.trajectory.Trajectory` (``termination`` as its string).
    """
    with np.load(Path(path), allow_pickle=False) as d:
        arrays = {k: d[k] for k in ARRAY_FIELDS}
        N = len(arrays["t"])
        z = d["z"] if "z" in d else np.zeros((N, 0))
        work = d["work"] if "work" in d else np.full(N, np.nan)
        diag = (np.column_stack([d[name].reshape(N, -1) for name, _ in DIAG_LAYOUT])
                if all(name in d for name, _ in DIAG_LAYOUT) else np.full((N, DIAG_SIZE), np.nan))
        term, msg = (d["termination"].tolist() if "termination" in d else ["completed", ""])
        t_end = float(d["t_end"]) if "t_end" in d else float(arrays["t"][-1])
        params = params_from_arrays(d) if "param_mass" in d else None
        extra = {k: (float(d[k]) if k == "settle_time" else d[k]) for k in EXTRA_FIELDS if k in d}
    return dict(**arrays, z=z, work=work, diag=diag, params=params, termination=term, message=msg, t_end=t_end,
                extra=extra)


def _csv_table(traj) -> np.ndarray:
    N = len(traj)
    return np.column_stack([traj.t, traj.x, traj.v, traj.R.reshape(N, 9), traj.Omega, traj.q.reshape(N, -1),
                            traj.omega.reshape(N, -1), traj.f, traj.M, traj.u])


def write_trajectory(traj, path: Path, fmt: str = "npz") -> Path:
    """Write a trajectory to a file, atomically.

    Parameters
    ----------
    traj : Trajectory
        The run (any object with the trajectory's fields).
    path : Path
        Destination file.
    fmt : {"npz", "csv", "mat"}, optional
        ``npz``: the arrays of :data:`ARRAY_FIELDS`; ``csv``: one row per sample, columns :func:`csv_columns`;
        ``mat``: MATLAB v5 with the same array names as npz.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    ValueError
        If ``fmt`` is not one of :data:`FORMATS`.
    """
    path = Path(path)
    with atomic_path(path) as tmp:
        if fmt == "npz":
            with open(tmp, "wb") as fh:
                np.savez_compressed(fh, **trajectory_arrays(traj), termination=np.array([traj.termination.value,
                                                                             traj.message]),
                                    t_end=np.array(traj.t_end))
        elif fmt == "csv":
            np.savetxt(tmp, _csv_table(traj), delimiter=",", header=",".join(csv_columns(traj.n)), comments="",
                       fmt="%.17g")
        elif fmt == "mat":
            from scipy.io import savemat
            savemat(tmp, trajectory_arrays(traj), do_compression=True, oned_as="column")
        else:
            raise ValueError(f"unknown format {fmt!r}; known: {FORMATS}")
    return path


def energy_report(traj, params: Params) -> dict:
    """Energy bookkeeping of a run: ``E(t) - E(0) - W(t)`` is the integrator's error (W: work of the inputs)."""
    if len(traj) == 0:
        return {}
    E = energies(traj, params)[2]
    residual = E - E[0] - traj.work
    scale = float(np.max(np.abs(E - E[0]))) or 1.0
    return {
        "initial_total_energy_J": float(E[0]),
        "final_total_energy_J": float(E[-1]),
        "work_of_inputs_J": float(traj.work[-1]),
        "max_energy_balance_error_J": float(np.max(np.abs(residual))),
        "max_energy_balance_error_relative": float(np.max(np.abs(residual)) / scale),
    }


def dumps_json(obj) -> str:
    """Strict JSON with two-space indentation, but lists of numbers kept on one line (vectors, matrix rows).

    An undefined value (a NaN or infinite float, e.g. the settling time of a run that never settles) is written
    as ``null``: ``NaN`` and ``Infinity`` are not JSON, and strict parsers refuse them.
    """
    text = json.dumps(_finite(obj), indent=2, allow_nan=False)
    return re.sub(r"\[\s+([-+0-9.eE,\s]+?)\s+\]", lambda m: "[" + ", ".join(m.group(1).split()).replace(",,", ",")
                  + "]", text)


def write_json(obj, path: Path) -> Path:
    """Write ``obj`` as :func:`dumps_json` text to ``path`` atomically; return ``path``."""
    with atomic_path(Path(path)) as tmp:
        tmp.write_text(dumps_json(obj) + "\n")
    return Path(path)


def _finite(obj):
    """``obj`` with every non-finite float (NaN, +-inf) replaced by ``None`` (dicts, lists and tuples walked)."""
    if isinstance(obj, (float, np.floating)):
        return float(obj) if np.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v) for v in obj]
    return obj


__all__ = ["ARRAY_FIELDS", "DERIVED_FIELDS", "EXTRA_FIELDS", "FORMATS", "atomic_path", "csv_columns",
           "energy_report", "params_arrays", "params_from_arrays", "read_npz", "trajectory_arrays", "write_json",
           "write_trajectory"]
