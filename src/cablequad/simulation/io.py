"""Reading and writing runs: the trajectory (npz, csv or mat; read back from npz) and ``summary.json``, each
written atomically. The trajectory is any object with the fields of :class:`~cablequad.simulation.trajectory.Trajectory`
(this module does not import that class, which imports this one).

A file is first written next to its destination under a temporary name and then renamed into place, so a
reader never sees a half-written file and an interrupted write leaves the previous file (or none).

The files of one run are committed together or not at all (:class:`RunFolder`): they are written into a hidden
staging folder inside the output folder and moved in only when every one of them is written; the earlier run's
``summary.json`` goes first and the new one comes last, and the earlier run's other files that the new run does
not write again are removed, so the folder never mixes two runs under one summary.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import tempfile
import threading
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import CablequadInputError
from ..model.dynamics import energies
from ..model.params import Params
from .kinds import DIAG_LAYOUT, DIAG_SIZE

FORMATS = ("npz", "csv", "mat")
# The arrays of the simulate format, with their shapes (N samples, n links).
ARRAY_FIELDS = ("t", "x", "v", "R", "Omega", "q", "omega", "f", "M", "u")
# What the model gives from those (saved for readers of the file; a Trajectory recomputes them from its params).
DERIVED_FIELDS = ("payload",)
# The entries of ``Trajectory.extra`` that are saved and read back: x_d ((3,) or (N, 3), m), the payload reference
# y_d (N, 3) (m), the time after which tracking is judged (s), the wind at the vehicle (N, 3) (m/s, inertial) and the
# slack intervals (K, 3) of on_slack = "continue" (t_start s, t_end s, link 1-based).
EXTRA_FIELDS = ("x_desired", "payload_desired", "settle_time", "wind", "slack_intervals")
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


STAGE_PREFIX = ".cablequad-stage-"


class RunFolder:
    """The output folder of one run, whose files are committed together or not at all.

    Made before the run, so that a folder that cannot be written is refused before any work: the folder (and
    any missing parents) is created with a hidden staging folder in it (``.cablequad-stage-*``). The run writes
    its files under :attr:`stage`; :meth:`writing` moves them in, or removes them on a failure.

    Parameters
    ----------
    out : str or os.PathLike
        The output folder; ``""`` is refused (it would mean the current folder).
    field : str, default "--out"
        What the error messages name.

    Attributes
    ----------
    out : pathlib.Path
        The output folder.
    stage : pathlib.Path
        Where the run writes its files (same layout as :attr:`out`; same file system, so moves are renames).
    files : list of pathlib.Path
        After :meth:`writing`: the files committed, ``summary.json`` last.

    Raises
    ------
    CablequadInputError
        ``<field>: ...`` when ``out`` is empty, is not a folder, or cannot be created or written.
    """

    def __init__(self, out, field: str = "--out"):
        self.field = field
        if str(out) == "":
            raise CablequadInputError(f"{field}: empty path; give a folder (e.g. '.' for the current one)")
        self.out = Path(out)
        self.files: list[Path] = []
        self._ended = False
        if self.out.exists() and not self.out.is_dir():
            raise CablequadInputError(f"{field}: '{out}' exists and is not a folder")
        self._created = [p for p in (self.out, *self.out.parents) if not p.exists()]
        try:
            self.out.mkdir(parents=True, exist_ok=True)
            self.stage = Path(tempfile.mkdtemp(prefix=STAGE_PREFIX, dir=self.out))
        except OSError as e:
            self._remove_created()
            raise CablequadInputError(f"{field}: cannot write to '{out}': {e.strerror or e}") from None

    def _remove_created(self) -> None:
        for p in self._created:  # innermost first; only what this run created, and only while empty
            try:
                p.rmdir()
            except OSError:
                break

    def discard(self) -> None:
        """Remove the staging folder and the folders this run created (when empty); nothing else changes.

        Does nothing once :meth:`writing` has ended (committed, kept after Ctrl-C, or discarded).
        """
        if self._ended:
            return
        self._ended = True
        shutil.rmtree(self.stage, ignore_errors=True)
        self._remove_created()

    @contextmanager
    def writing(self, hold_sigint: bool = True):
        """Write the run's files under :attr:`stage` in the block, then commit them together.

        A failure to write (a full disk, ``ulimit -f``, a read-only folder) removes what was staged and becomes
        one line; the folder keeps the earlier run's files, unchanged. Ctrl-C (SIGINT) never discards a finished
        run: during the commit it is held back until the commit is done; during the block it is held back too
        (``hold_sigint``, for writes that take a moment) and then raised as ``KeyboardInterrupt`` saying the run
        was written, or else (long writes: figures, animations) it stops the block at once and the files staged so
        far are kept in :attr:`stage`, which the ``KeyboardInterrupt`` names.

        Parameters
        ----------
        hold_sigint : bool, default True
            Hold Ctrl-C back during the block as well as during the commit.

        Yields
        ------
        pathlib.Path
            :attr:`stage`.

        Raises
        ------
        CablequadInputError
            ``<field>: cannot write the results to '<out>': <reason>; nothing was written ...``.
        KeyboardInterrupt
            After Ctrl-C, saying where the run's files are.
        """
        held: list = []
        try:
            with _sigint_held(held) if hold_sigint else _nothing():
                yield self.stage
            with _sigint_held(held):
                self.files = _commit(self.stage, self.out)
                shutil.rmtree(self.stage, ignore_errors=True)
                self._ended = True
        except OSError as e:
            self.discard()
            raise CablequadInputError(f"{self.field}: cannot write the results to '{self.out}': "
                                      f"{e.strerror or e}; nothing was written (earlier results there are "
                                      "unchanged)") from None
        except KeyboardInterrupt:
            self._ended = True
            raise KeyboardInterrupt(f"the files written so far are kept in '{self.stage}'") from None
        except BaseException:
            self.discard()
            raise
        if held:
            raise KeyboardInterrupt(f"the finished run was written completely to '{self.out}' first")


@contextmanager
def _nothing():
    yield


@contextmanager
def _sigint_held(held: list):
    """Hold SIGINT back in the block (main thread only), appending to ``held`` when one comes."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, lambda signum, frame: held.append(signum))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def _listed_files(out: Path) -> list[Path]:
    """The files an earlier run's ``summary.json`` in ``out`` lists (inside ``out`` only); [] if none."""
    try:
        summary = json.loads((out / "summary.json").read_text())
        names = summary["files"] if "cablequad_version" in summary else []
    except (OSError, ValueError, TypeError, KeyError):
        return []
    root = out.resolve()
    listed = []
    for name in names if isinstance(names, list) else []:
        p = (out / str(name)).resolve()
        if p != root and root in p.parents and p.is_file():
            listed.append(p)
    return listed


def _commit(stage: Path, out: Path) -> list[Path]:
    """Move every file under ``stage`` but the dot files into ``out``: the old summary out first, the new one in
    last."""
    new = sorted((p for p in stage.rglob("*") if p.is_file() and not p.name.startswith(".")),
                 key=lambda p: (p.name == "summary.json", str(p)))  # dot files: the run's own bookkeeping
    with _locked(out):  # two runs committing into one folder take turns
        stale = [p for p in _listed_files(out) if p.relative_to(out.resolve()) not in
                 {q.relative_to(stage) for q in new}]
        (out / "summary.json").unlink(missing_ok=True)
        for p in stale:
            p.unlink(missing_ok=True)
        files = []
        for p in new:
            dest = out / p.relative_to(stage)
            dest.parent.mkdir(parents=True, exist_ok=True)
            os.replace(p, dest)
            files.append(dest)
    return files


@contextmanager
def _locked(folder: Path):
    try:
        import fcntl
    except ImportError:  # not POSIX: no lock
        yield
        return
    fd = os.open(folder, os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)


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
    """The arrays of the simulate file format: :data:`ARRAY_FIELDS`, ``z``, ``work``, the recorded rod tensions
    ``tension`` (N, n) (N, positive when taut), the diagnostics by name, the model (:func:`params_arrays`) with what
    it gives, ``payload`` (N, 3) (m), and the :data:`EXTRA_FIELDS` the run has."""
    d = {k: getattr(traj, k) for k in ARRAY_FIELDS}
    d["z"] = traj.z
    d["work"] = traj.work
    d["tension"] = traj.tension
    d.update(traj.diagnostics)
    if traj.params is not None:
        d.update(params_arrays(traj.params))
        d.update({k: getattr(traj, k) for k in DERIVED_FIELDS})
    d.update({k: np.asarray(traj.extra[k], dtype=float) for k in EXTRA_FIELDS if k in traj.extra})
    return d


def read_npz(path: Path) -> dict:
    """The fields of a trajectory from a file of :func:`write_trajectory`.

    Files from older versions lack some arrays: ``z`` is then empty, ``work`` and the diagnostics NaN, ``tension``
    None (the trajectory then computes it from its state, inputs and model by the same solve), and ``extra`` holds
    only the :data:`EXTRA_FIELDS` present (``settle_time`` as a float). The :data:`DERIVED_FIELDS` are not read:
    the trajectory recomputes them from its state and model.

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
        tension = d["tension"] if "tension" in d else None
        diag = (np.column_stack([d[name].reshape(N, -1) for name, _ in DIAG_LAYOUT])
                if all(name in d for name, _ in DIAG_LAYOUT) else np.full((N, DIAG_SIZE), np.nan))
        term, msg = (d["termination"].tolist() if "termination" in d else ["completed", ""])
        t_end = float(d["t_end"]) if "t_end" in d else float(arrays["t"][-1])
        params = params_from_arrays(d) if "param_mass" in d else None
        extra = {k: (float(d[k]) if k == "settle_time" else d[k]) for k in EXTRA_FIELDS if k in d}
    return dict(**arrays, z=z, work=work, diag=diag, params=params, termination=term, message=msg, t_end=t_end,
                extra=extra, tension=tension)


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


__all__ = ["ARRAY_FIELDS", "DERIVED_FIELDS", "EXTRA_FIELDS", "FORMATS", "RunFolder", "atomic_path", "csv_columns",
           "energy_report", "params_arrays", "params_from_arrays", "read_npz", "trajectory_arrays", "write_json",
           "write_trajectory"]
