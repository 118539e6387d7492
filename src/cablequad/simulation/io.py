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
import math
import os
import re
import shutil
import signal
import struct
import tempfile
import threading
import zipfile
import zlib
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from ..errors import CablequadInputError
from ..model.dynamics import energies
from ..model.params import Params
from ..schema import MEMORY_BUDGET, QUOTE_LIMIT, size_text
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
# An energy balance error above this fraction of the energy change makes the run's accuracy doubtful: RKMK4 at a
# step that resolves the motion stays below 1e-6 (1e-13 on the shipped scenarios).
ENERGY_WARN_RELATIVE = 1e-2
# ... but an error below this fraction of the energy itself is round-off (a run at rest changes E by ~1e-16 J).
ENERGY_ROUNDOFF = 1e-9
# |q| - 1 and R^T R - I allowed in a trajectory read back: far beyond what any integrator leaves (RKMK4 keeps them
# to round-off; dop853 at its loosest rtol drifts by less), so only values that are not directions are refused.
MANIFOLD_TOL = 0.1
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
    """The model saved by :func:`params_arrays`, each array checked for its shape (a ValueError says which)."""
    matrix = "param_inertia" not in d or np.ndim(d["param_inertia"]) == 2  # else the diagonal
    return Params(mass=float(_array(d, "param_mass", ())), gravity=float(_array(d, "param_gravity", ())),
                  inertia=_array(d, "param_inertia", (3, 3) if matrix else (3,)),
                  link_masses=_array(d, "param_link_masses", (None,)),
                  link_lengths=_array(d, "param_link_lengths", (None,)),
                  force_disturbance=_array(d, "param_force_disturbance", (3,)),
                  moment_disturbance=_array(d, "param_moment_disturbance", (3,)),
                  # drag: absent from older files (no drag)
                  vehicle_drag=_array(d, "param_vehicle_drag", (3,)) if "param_vehicle_drag" in d else np.zeros(3),
                  cable_drag=_array(d, "param_cable_drag", (None,)) if "param_cable_drag" in d else np.zeros(0))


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
    """The fields of a trajectory from a file of :func:`write_trajectory`, every array checked.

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

    Raises
    ------
    OSError
        When the file cannot be opened.
    ValueError
        When it is not a regular file, not an npz (a ``.npy``, a CSV, a truncated or damaged archive), or an
        array is missing, not numeric or of a shape that does not fit the others: one line saying which.
    """
    path = Path(path)
    if path.exists() and not path.is_file():  # a folder, a FIFO (np.load would wait for a writer), a device
        raise ValueError("not a regular file")
    with open(path, "rb") as fh:
        magic = fh.read(6)
    if magic.startswith(b"\x93NUMPY"):
        raise ValueError("a single .npy array, not the .npz archive simulate writes")
    if not magic.startswith(b"PK\x03\x04"):
        raise ValueError("not an .npz archive (simulate --format csv and mat files are not read back)")
    try:
        _check_members(path)
        with np.load(path, allow_pickle=False) as d:
            return _fields(d)
    # zipfile's errors for a damaged archive; NotImplementedError and RuntimeError for flag bits it cannot read
    # (compression methods, patched data, encryption), which a flipped bit sets.
    except (zipfile.BadZipFile, zlib.error, EOFError, struct.error, NotImplementedError, RuntimeError) as exc:
        raise ValueError(f"a damaged .npz archive ({' '.join(str(exc).split())[:QUOTE_LIMIT]})") from None


def _check_members(path: Path) -> None:
    """Refuse an archive with a member that fails its CRC, whose arrays would not fit MEMORY_BUDGET or whose
    headers claim more data than they hold (a damaged header could make NumPy allocate its shape before it finds
    the data short)."""
    with zipfile.ZipFile(path) as z:
        bad = z.testzip()  # every member's CRC-32 (which finds any flipped byte): np.load reads only what it needs
        if bad is not None:
            raise ValueError(f"a damaged .npz archive (array {bad!r} fails its CRC check)")
        infos = z.infolist()
        total = sum(i.file_size for i in infos)
        if total > MEMORY_BUDGET:
            raise ValueError(f"its arrays take {size_text(total)}; the limit is {size_text(MEMORY_BUDGET)}")
        for info in infos:
            with z.open(info) as fh:
                fmt = np.lib.format
                header = fmt.read_array_header_1_0 if fmt.read_magic(fh) == (1, 0) else fmt.read_array_header_2_0
                shape, _, dtype = header(fh)
                if dtype.hasobject:
                    raise ValueError(f"array {info.filename!r} holds Python objects")
                if math.prod(shape) * dtype.itemsize > info.file_size:
                    raise ValueError(f"array {info.filename!r} claims shape {shape} but holds less data")


def _array(d, name: str, shape: tuple) -> np.ndarray:
    """``d[name]`` as float, checked to have ``shape`` (None: any size there)."""
    if name not in d:
        raise ValueError(f"no array {name!r}")
    a = d[name]
    if a.dtype.kind not in "fiub":
        raise ValueError(f"array {name!r} is not numeric (dtype {a.dtype})")
    if a.ndim != len(shape) or any(want is not None and got != want for got, want in zip(a.shape, shape)):
        want = "(" + ", ".join("*" if w is None else str(w) for w in shape) + ("," if len(shape) == 1 else "") + ")"
        raise ValueError(f"array {name!r} has shape {a.shape}, expected {want}")
    return a.astype(float)


def _check_state(arrays: dict, params: Params | None) -> None:
    """Refuse what no run writes: no samples, a first sample (the initial state) that is not finite, link
    directions or attitudes off their manifolds by more than MANIFOLD_TOL, a model of masses or lengths <= 0."""
    if len(arrays["t"]) == 0:
        raise ValueError("no samples (every run keeps at least its initial state)")
    for name in ("x", "v", "R", "Omega", "q", "omega"):
        if not np.all(np.isfinite(arrays[name][0])):
            raise ValueError(f"array {name!r} is not finite at t = 0 (the initial state)")
    finite = np.all(np.isfinite(arrays["q"]), axis=(1, 2)) & np.all(np.isfinite(arrays["R"]), axis=(1, 2))
    q, R = arrays["q"][finite], arrays["R"][finite]
    with np.errstate(over="ignore", invalid="ignore"):  # a huge entry: its norm is inf, refused below
        off_q = np.max(np.abs(np.linalg.norm(q, axis=2) - 1.0), initial=0.0)
        off_R = np.max(np.abs(np.swapaxes(R, 1, 2) @ R - np.eye(3)), initial=0.0)
    if not (off_q <= MANIFOLD_TOL and off_R <= MANIFOLD_TOL):
        raise ValueError(f"array 'q' or 'R' is off its manifold (max||q| - 1| = {off_q:.3g}, max|R^T R - I| = "
                         f"{off_R:.3g}; the limit is {MANIFOLD_TOL:g})")
    if params is not None:
        positive = np.concatenate([[params.mass], params.link_masses, params.link_lengths])
        if not (np.all(positive > 0) and np.all(np.isfinite(positive)) and params.gravity >= 0):
            raise ValueError("the model has a mass or a length <= 0 or not finite, or gravity < 0")


def _fields(d) -> dict:
    """The Trajectory fields of an open npz ``d``, every array checked against the sample count N of ``t``."""
    t = _array(d, "t", (None,))
    N = len(t)
    if not np.all(np.isfinite(t)):
        raise ValueError("array 't' has a value that is not finite")
    q = _array(d, "q", (N, None, 3))
    n = q.shape[1]
    if n < 1:
        raise ValueError("array 'q' has no links")
    shapes = {"x": (N, 3), "v": (N, 3), "R": (N, 3, 3), "Omega": (N, 3), "omega": (N, n, 3), "f": (N,),
              "M": (N, 3), "u": (N, 3)}
    arrays = {"t": t, "q": q, **{k: _array(d, k, shape) for k, shape in shapes.items()}}
    z = _array(d, "z", (N, None)) if "z" in d else np.zeros((N, 0))
    work = _array(d, "work", (N,)) if "work" in d else np.full(N, np.nan)
    tension = _array(d, "tension", (N, n)) if "tension" in d else None
    diag = (np.column_stack([_array(d, name, (N,) if w == 1 else (N, w)).reshape(N, -1)
                             for name, w in DIAG_LAYOUT])
            if all(name in d for name, _ in DIAG_LAYOUT) else np.full((N, DIAG_SIZE), np.nan))
    term, msg = ["completed", ""]
    if "termination" in d:
        pair = d["termination"]
        if pair.dtype.kind != "U" or pair.shape != (2,):
            raise ValueError(f"array 'termination' is not two strings (got {pair.dtype} of shape {pair.shape})")
        term, msg = pair.tolist()
    t_end = float(_array(d, "t_end", ())) if "t_end" in d else (float(t[-1]) if N else 0.0)
    params = params_from_arrays(d) if "param_mass" in d else None
    if params is not None and params.n != n:
        raise ValueError(f"the model has {params.n} links, array 'q' {n}")
    _check_state(arrays, params)
    extra: dict = {}
    if "x_desired" in d:
        extra["x_desired"] = _array(d, "x_desired", (3,) if d["x_desired"].ndim == 1 else (N, 3))
    if "payload_desired" in d:
        extra["payload_desired"] = _array(d, "payload_desired", (N, 3))
    if "settle_time" in d:
        extra["settle_time"] = float(_array(d, "settle_time", ()))
    if "wind" in d:
        extra["wind"] = _array(d, "wind", (N, 3))
    if "slack_intervals" in d:
        extra["slack_intervals"] = _array(d, "slack_intervals", (None, 3))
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
    """Energy bookkeeping of a run: ``E(t) - E(0) - W(t)`` is the integrator's error (W: work of the inputs).

    Relative to the largest energy change; :func:`energy_warning` says when it is too large to trust the run."""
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


def energy_warning(report: dict, step: float) -> str | None:
    """The warning for an :func:`energy_report` whose balance fails: the error above ENERGY_WARN_RELATIVE of
    the energy change and above round-off (ENERGY_ROUNDOFF of the energy); None when the balance holds."""
    if not report:
        return None
    error, rel = report["max_energy_balance_error_J"], report["max_energy_balance_error_relative"]
    scale = max(abs(report["initial_total_energy_J"]), abs(report["final_total_energy_J"]), 1.0)
    if not (rel > ENERGY_WARN_RELATIVE and error > ENERGY_ROUNDOFF * scale):  # a NaN error (a run stopped on NaN): none
        return None
    return (f"the energy balance fails by {100 * rel:.3g} % of the energy change (max |E - E(0) - W| = "
            f"{error:.3g} J): step = {step!r} s is too large for this motion; try a smaller step")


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
           "energy_report", "energy_warning", "params_arrays", "params_from_arrays", "read_npz", "trajectory_arrays",
           "write_json", "write_trajectory"]
