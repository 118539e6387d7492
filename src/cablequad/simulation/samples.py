"""The output buffer of every simulation path (RKMK4, DOP853, the experiment's loop) and its :class:`Trajectory`.

The buffer is a named tuple of preallocated arrays, one row per sample, which compiled code fills in place
(:func:`record`); :meth:`Samples.trajectory` then views its first rows as a :class:`Trajectory` (no copy: a long
run's samples are held once).
"""

from __future__ import annotations

import mmap
from typing import NamedTuple

import numpy as np
from numba import njit

from ..model.dynamics.fast import _drag_tensions, _solve_tensions, has_drag, set_wind
from ..model.state import LINKS_START, OMEGA_AT, R_AT, V_AT, X_AT
from .kinds import DIAG_SIZE
from .trajectory import Trajectory


def _pages(shape: tuple, value: float) -> np.ndarray:
    """A float64 array of ``shape`` set to ``value``, in an anonymous memory map of its own (freed with the last
    array viewing it): the buffer of a batch's lanes.

    NumPy asks the kernel for transparent huge pages for any array of 4 MiB or more, and where the kernel's THP
    ``defrag`` setting is ``madvise`` (the Linux default), a first write to such an array may compact memory to
    find a free 2 MiB page. A batch's buffer is hundreds of MB (0.66 MB a lane for the paper's 10 s closed loop
    recorded every 10 ms), and filling 500 lanes' in a fresh process took 52-3687 ms in NumPy's arrays against
    109-589 ms in a memory map on the development machine, over two runs (``benchmarks/batch_engine.py``'s
    buffer table, docs/batch.md). A memory map is not advised to use huge pages, and its pages are zero until
    written, so a zero ``value`` touches nothing."""
    size = int(np.prod(shape))
    if size == 0:  # a memory map cannot be empty
        return _plain(shape, value)
    a = np.frombuffer(mmap.mmap(-1, 8 * size), dtype=np.float64).reshape(shape)
    if value != 0.0:
        a.fill(value)
    return a


def _plain(shape: tuple, value: float) -> np.ndarray:
    """A float64 array of ``shape`` set to ``value``, NumPy's own (a zero one by ``np.zeros``, whose pages the
    system gives at their first write): the buffer of one lane."""
    return np.zeros(shape) if value == 0.0 else np.full(shape, value)


class Samples(NamedTuple):
    """``N`` samples of a run with ``n`` links and ``nz`` controller states (units as in :class:`Trajectory`)."""

    y: np.ndarray  # (N, 18 + 6n) the flat state (layout of cablequad.model.state)
    z: np.ndarray  # (N, nz) controller states
    work: np.ndarray  # (N,) work of the inputs since t = 0, J
    f: np.ndarray  # (N,) thrust magnitude, N
    u: np.ndarray  # (N, 3) control force on the quadrotor, N, inertial frame
    M: np.ndarray  # (N, 3) body moment, N m
    diag: np.ndarray  # (N, DIAG_SIZE) the law's diagnostics (cablequad.simulation.kinds.DIAG_LAYOUT)
    tension: np.ndarray  # (N, n) rod tensions at the sample's state under its inputs, N (positive when taut)

    @classmethod
    def empty(cls, N: int, n: int, nz: int, lanes: tuple[int, ...] = ()) -> "Samples":
        """A buffer for ``N`` samples: states, work, diagnostics and tensions NaN until recorded, inputs zero;
        with ``lanes = (B,)`` one for each of ``B`` lanes, stacked along a leading axis, in anonymous memory maps
        (no huge pages advised: :func:`_pages`)."""
        L = tuple(lanes)
        new = _pages if L else _plain
        return cls(y=new((*L, N, LINKS_START + 6 * n), np.nan), z=new((*L, N, nz), 0.0),
                   work=new((*L, N), np.nan), f=new((*L, N), 0.0), u=new((*L, N, 3), 0.0),
                   M=new((*L, N, 3), 0.0), diag=new((*L, N, DIAG_SIZE), np.nan), tension=new((*L, N, n), np.nan))

    @staticmethod
    def nbytes(N: int, n: int, nz: int) -> int:
        """The memory :meth:`empty` sets aside for ``N`` samples, bytes (float64 rows of y, z, work, f, u, M, diag,
        tension)."""
        return 8 * N * (LINKS_START + 6 * n + nz + 1 + 1 + 3 + 3 + DIAG_SIZE + n)

    def trajectory(self, count: int, interval: float, n: int, **meta) -> Trajectory:
        """The first ``count`` samples, taken every ``interval`` s from ``t = 0``, as a :class:`Trajectory`
        (views into the buffer); ``meta`` gives the remaining fields (termination, message, params, ...)."""
        Y = self.y[:count]
        wb = LINKS_START + 3 * n
        return Trajectory(
            t=np.arange(count) * interval, x=Y[:, X_AT:V_AT], v=Y[:, V_AT:R_AT],
            R=Y[:, R_AT:OMEGA_AT].reshape(-1, 3, 3), Omega=Y[:, OMEGA_AT:LINKS_START],
            q=Y[:, LINKS_START:wb].reshape(-1, n, 3), omega=Y[:, wb:].reshape(-1, n, 3),
            f=self.f[:count], M=self.M[:count], u=self.u[:count], z=self.z[:count], work=self.work[:count],
            diag=self.diag[:count], tension=self.tension[:count], **meta)


@njit(cache=True)
def record_tension(i, t, y, Fth, P, n, tws, out):
    """Write the rod tensions (N) of sample ``i`` of ``out``: state ``y`` at time ``t`` (s) under the force ``Fth``
    (N, inertial), by the dynamics' own solve (Prop. 1, with the drag's share in the wind at ``t`` when the packed
    model ``P`` has drag; ``n`` links, ``8 n`` floats of scratch ``tws``, which keeps them in ``tws[2 n:3 n]``).
    The RKMK4 loop copies them from its first stage instead (``Workspace.tension0``), where the step after the
    sample has solved them already."""
    _, T = _solve_tensions(y, Fth, P, n, tws)
    if has_drag(P, n):
        set_wind(P, n, t)
        _drag_tensions(y, P, n, tws)
    for k in range(n):
        out.tension[i, k] = T[k]


@njit(cache=True)
def record(i, y, z, work, f, Fth, M, diag, out):
    """Write sample ``i`` of ``out`` (:class:`Samples`) but its tensions (:func:`record_tension`): state ``y``,
    controller state ``z``, work ``work`` (J), thrust ``f`` (N), force ``Fth`` (N), moment ``M`` (N m) and
    diagnostics ``diag``."""
    for k in range(y.shape[0]):
        out.y[i, k] = y[k]
    for k in range(diag.shape[0]):
        out.diag[i, k] = diag[k]
    out.work[i] = work
    for k in range(z.shape[0]):
        out.z[i, k] = z[k]
    out.f[i] = f
    for k in range(3):
        out.u[i, k] = Fth[k]
        out.M[i, k] = M[k]
