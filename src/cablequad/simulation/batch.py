"""Many trajectories of one chain size in one compiled loop: :func:`run_batch` and :class:`BatchSimulator`.

A batch is ``B`` lanes of the same number of links ``n``, each with its own model (masses, lengths, inertia,
disturbances, drag and wind), initial state and controller (gains, set point, reference). The lanes' arrays are
stacked along a leading batch axis (the states ``Y[B, 18 + 6 n]``, the packed models ``P[B, :]``, the controller
parameters ``CP[B, :]``, the integrator workspaces, the output buffers) and one compiled call advances every lane
that is still running, in parallel over the lanes (Numba's ``prange``; ``threads = 1`` runs them in turn). A lane
that stops (its law leaves its domain, its state becomes non-finite, a rod is compressed under
``on_slack = "stop"``) is masked out, its record kept up to its stop, while the others go on.

Each lane runs the same compiled code as the single-trajectory loop (:func:`cablequad.simulation.loop.steps_for`
and the simulator's advance, :func:`cablequad.simulation.stepper.advance_for`) on views of its own rows, so lane
``b`` of a batch gives the trajectory of its sample run alone, bit for bit, whatever the batch size, the order of
the lanes or the number of threads (``tests/test_batch.py``). Every kind with a compiled law runs in a batch
(open loop, geometric, geometric_pid, geometric with a payload reference, flat_feedforward); a controller written
in Python (``kind = "python"``) runs one trajectory at a time.

Memory: a lane holds its output buffer (:meth:`~cablequad.simulation.samples.Samples.nbytes` for its samples), its
packed model (a turbulent wind's gust table included: :func:`~cablequad.model.dynamics.fast.stage_nodes`), its
controller's parameters (a tracking law's feed-forward table included) and its workspace (a few kilobytes):
:func:`lane_nbytes`.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import numba
import numpy as np
from numba import njit, prange

from .._numba_cache import variant
from ..model.dynamics.fast import pack_for_run
from ..model.params import Params
from ..model.state import LINKS_START, State
from .integrators import (
    CABLE_SLACK,
    SL_COUNT,
    SL_TIMES,
    Workspace,
    make_workspace,
    slack_message,
    slack_stop,
)
from .kinds import DIAG_SIZE, kind_by_name
from .loop import HOLD_SIZE, INTERRUPTED, _Lane, _progress_bar, _run_steps
from .rotors import ROTOR_INPUT, Rotors, command_into
from .samples import Samples
from .soa import CLOSED_LOOPS, advance_held, advance_held_parallel, stack_params
from .stepper import _WIND_STEPS, HELD_KIND, _advance_held, steps_in
from .trajectory import Trajectory


# ---- lanes of stacked arrays ------------------------------------------------------------------------------------
@njit(inline="always")
def _lane_ws(W, b):
    """Lane ``b`` of a stacked :class:`~cablequad.simulation.integrators.Workspace` (views)."""
    return Workspace(W.ys[b], W.zs[b], W.th[b], W.K[b], W.acc[b], W.zdot[b], W.tension[b], W.tension0[b], W.Fth[b],
                     W.M[b], W.diag[b], W.law[b], W.slack[b], W.intervals[b])


@njit(inline="always")
def _lane_outs(O, b):
    """Lane ``b`` of a stacked :class:`~cablequad.simulation.samples.Samples` (views)."""
    return Samples(O.y[b], O.z[b], O.work[b], O.f[b], O.u[b], O.M[b], O.diag[b], O.tension[b])


def _stack(parts: Sequence) -> Any:
    """Named tuples of arrays of one shape each, stacked field by field along a new leading axis."""
    return type(parts[0])(*[np.stack(field) for field in zip(*parts)])


def _lane(stacked, b: int) -> Any:
    """Lane ``b`` of a stacked named tuple (views), from Python."""
    return type(stacked)(*[a[b] for a in stacked])


def _rows(arrays: Sequence[np.ndarray]) -> np.ndarray:
    """1-D float arrays as the rows of one array, zero-padded to the longest (the laws and the dynamics read the
    packed arrays through their own headers, so the padding is never read)."""
    out = np.zeros((len(arrays), max(a.size for a in arrays)))
    for b, a in enumerate(arrays):
        out[b, :a.size] = a
    return out


def _lanes(B: int | None, **values) -> tuple[int, dict]:
    """The batch size and each argument as a list of ``B`` values: a sequence is one value per lane (all sequences
    of one length), anything else is every lane's."""
    lists = {k: list(v) for k, v in values.items() if isinstance(v, (list, tuple))}
    sizes = {len(v) for v in lists.values()} | ({B} if B is not None else set())
    if len(sizes) > 1:
        raise ValueError("the per-lane arguments have different lengths: "
                         + ", ".join(f"{k} {len(v)}" for k, v in lists.items()) + (f", size {B}" if B else ""))
    size = sizes.pop() if sizes else 1
    if size < 1:
        raise ValueError("a batch needs at least one lane")
    return size, {k: lists.get(k, [v] * size) for k, v in values.items()}


def _threads(threads: int | None) -> int:
    if threads is None:
        return numba.config.NUMBA_NUM_THREADS  # type: ignore[attr-defined]
    if not isinstance(threads, int) or threads < 1:
        raise ValueError(f"threads must be an integer >= 1, got {threads!r}")
    return min(threads, numba.config.NUMBA_NUM_THREADS)  # type: ignore[attr-defined]


class _Threads:
    """Run a parallel variant with ``count`` threads, restoring Numba's setting after; ``count = 1`` (the serial
    variants) touches nothing, so that a process that runs only those (a forked campaign worker) never starts
    Numba's thread pool."""

    def __init__(self, count: int):
        self.count, self.before = count, 1

    def __enter__(self):
        if self.count > 1:
            self.before = numba.get_num_threads()
            numba.set_num_threads(self.count)

    def __exit__(self, *exc):
        if self.count > 1:
            numba.set_num_threads(self.before)


# ---- the compiled loops ------------------------------------------------------------------------------------------
def _run_entry(kind: int, parallel: bool):
    """The batched loop of kind ``kind``: :func:`~cablequad.simulation.loop._run_steps` on every active lane."""

    def steps(k0, k1, k_final, h, Y, Z, WORK, P, n, CP, ctrl_every, spo, HOLD, HOLD_DIAG, WS, OUTS, active,
              status, k_stop):
        for b in prange(Y.shape[0]):
            if active[b]:
                s, k = _run_steps(kind, k0, k1, k_final, h, Y[b], Z[b], WORK[b], P[b], n, CP[b], ctrl_every, spo,
                                  HOLD[b], HOLD_DIAG[b], _lane_ws(WS, b), _lane_outs(OUTS, b))
                status[b], k_stop[b] = s, k

    name = f"batch_steps_{kind}{'_parallel' if parallel else ''}"
    return njit(cache=True, parallel=parallel)(variant(steps, name))


def _advance_entry(kind: int, parallel: bool):
    """The batched advance under held inputs of kind ``kind``: the simulator's on every active lane."""

    def advance(k, K0, h, Y, WORK, P, n, CP, z, BACKUP, WS, active, status, done):
        for b in prange(Y.shape[0]):
            if active[b]:
                s, i = _advance_held(kind, k, K0[b] * h, h, Y[b], WORK[b], P[b], n, CP[b], z, BACKUP[b],
                                     _lane_ws(WS, b))
                status[b], done[b] = s, i

    name = f"batch_advance_{kind}{'_parallel' if parallel else ''}"
    return njit(cache=True, parallel=parallel)(variant(advance, name))


_COMPILED: dict = {}  # (what, kind code, parallel) -> compiled loop, built on first use


def _compiled(what: str, code: int, parallel: bool):
    key = (what, code, parallel)
    if key not in _COMPILED:
        _COMPILED[key] = (_run_entry if what == "run" else _advance_entry)(code, parallel)
    return _COMPILED[key]


@njit(cache=True)
def _command_lanes(RCP, T, K, h, fresh, thrust_min, thrust_max, active, wrench):
    """Command rotor thrusts ``T[b]`` (N) on every active lane ``b`` at its time ``K[b] h`` (s)."""
    for b in range(RCP.shape[0]):
        if active[b]:
            command_into(RCP[b], T[b], K[b] * h, fresh[b], thrust_min, thrust_max, wrench)


# ---- whole runs --------------------------------------------------------------------------------------------------
def lane_nbytes(N: int, n: int, nz: int, model: int, controller: int, law: int = 0) -> int:
    """The memory one lane of :func:`run_batch` sets aside, bytes.

    Parameters
    ----------
    N : int
        Samples recorded.
    n : int
        Links.
    nz : int
        Controller states.
    model : int
        Floats of its packed model (:func:`~cablequad.model.dynamics.fast.pack_for_run`; a turbulent wind's gust
        table is ``3 stage_nodes(n_steps)`` of them).
    controller : int
        Floats of its controller's parameters (a tracking law's feed-forward table included).
    law : int, optional
        Floats of its law's scratch space.

    Returns
    -------
    int
        Output buffer, state, controller states, packed model, parameters and workspace, float64.
    """
    ny, na = LINKS_START + 6 * n, 13 + 6 * n + nz
    workspace = ny + 2 * max(nz, 1) + 5 * na + 6 + 3 * n + 9 * n + 6 + DIAG_SIZE + max(law, 1) + SL_TIMES + 2 * n + 3
    state = ny + nz + 1 + HOLD_SIZE + DIAG_SIZE
    return Samples.nbytes(N, n, nz) + 8 * (state + model + controller + workspace)


def run_batch(params, initial, controller=None, *, duration: float, step: float = 1e-3,
              output_interval: float | None = None, reference=None, on_slack: str = "stop",
              threads: int | None = None, progress: bool = False,
              refused: dict | None = None) -> list[Trajectory | None]:
    """Simulate a batch of trajectories of one chain size in one compiled loop.

    Each of ``params``, ``initial``, ``controller`` and ``reference`` is one value for every lane or a list (or
    tuple) of one value per lane; the batch size ``B`` is the length of the lists. Lane ``b``'s trajectory is
    ``run(params[b], initial[b], controller[b], reference=reference[b], ...)``, bit for bit (module docstring);
    the lanes share the time grid (``duration``, ``step``, ``output_interval``) and ``on_slack``.

    Parameters
    ----------
    params : Params or sequence of Params
        The models (e3 points down); every lane has the same number of links.
    initial : State or sequence of State
        The initial states.
    controller : ControllerConfig or sequence of ControllerConfig, optional
        The controllers, all of one kind with a compiled law and one controller rate; default open loop at
        hover (each lane's own hover thrust).
    duration, step, output_interval : float
        Simulated time, RKMK4 step and sample spacing (s), as for :func:`~cablequad.simulation.loop.run`.
    reference : object or sequence, optional
        Payload references of a tracking controller (as for :func:`~cablequad.simulation.loop.run`).
    on_slack : {"stop", "continue"}, optional
        What a rod in compression does in each lane (as for :func:`~cablequad.simulation.loop.run`).
    threads : int, optional
        Threads that share the lanes; default Numba's thread count (``NUMBA_NUM_THREADS``); 1 runs them in
        turn in the calling thread.
    progress : bool, optional
        Show a progress bar (steps times lanes).
    refused : dict, optional
        Where given, a lane whose run cannot be set up (what :func:`~cablequad.simulation.loop.run` would raise
        for it alone: a controller with no design for its model, an infeasible reference, mismatched links) is
        left out and the others run: ``refused[b]`` is its exception and its entry of the result None (a Monte
        Carlo task's samples, one of which may be bad). Default: such a lane raises for the batch.

    Returns
    -------
    list of Trajectory
        One per lane, in order (None for a lane in ``refused``); ``wall_time`` is the batch's wall time divided
        by the number of lanes run (each lane's share). Their arrays view one stacked buffer per field.

    Raises
    ------
    ValueError
        Lists of different lengths, lanes with different numbers of links, kinds, controller states or rates, a
        controller written in Python, or (without ``refused``) what :func:`~cablequad.simulation.loop.run`
        refuses for a lane.
    """
    B, lane_args = _lanes(None, params=params, initial=initial, controller=controller, reference=reference)
    count = _threads(threads)
    shape: tuple | None = None  # the samples buffer (N, n, nz) the first lane set up asked for; every lane's
    ran: list[int] = []  # the lanes set up, by their index in the arguments
    lanes: list[_Lane] = []
    for b in range(B):
        asked: list = []
        try:
            lane = _Lane.prepare(lane_args["params"][b], lane_args["initial"][b], lane_args["controller"][b],
                                 duration=duration, step=step, output_interval=output_interval,
                                 integrator="rkmk4", reference=lane_args["reference"][b], base_dir=None,
                                 on_slack=on_slack, buffer=lambda N, n, nz, asked=asked: asked.append((N, n, nz)))
        except Exception as e:
            if refused is None:
                raise
            refused[b] = e
            continue
        if lane.traj is not None:
            raise ValueError(f"lane {b}: controller kind {lane.controller.kind!r} runs one trajectory at a time "
                             "(cablequad.simulation.run)")
        shape = shape or asked[0]
        first = lane if not lanes else lanes[0]
        if asked[0] != shape:
            raise ValueError(f"lane {b} has {asked[0][1]} links and {asked[0][2]} controller states, lane "
                             f"{ran[0]} {shape[1]} and {shape[2]}: a batch is one chain size and one kind")
        if (lane.ctrl.kind, lane.ctrl_every, lane.ctrl.workspace) != (first.ctrl.kind, first.ctrl_every,
                                                                       first.ctrl.workspace):
            raise ValueError(f"lane {b} has another controller kind, rate or workspace than lane {ran[0]} "
                             f"({lane.controller.kind!r} at {lane.ctrl.rate_hz} Hz, lane {ran[0]} "
                             f"{first.controller.kind!r} at {first.ctrl.rate_hz} Hz)")
        lanes.append(lane)
        ran.append(b)
    result: list[Trajectory | None] = [None] * B
    if shape is not None:
        for b, traj in zip(ran, _run_prepared(lanes, shape, count, on_slack, progress)):
            result[b] = traj
    return result


def _run_prepared(lanes: list[_Lane], shape: tuple, count: int, on_slack: str, progress: bool) -> list[Trajectory]:
    """The trajectories of ``lanes`` (set up by :meth:`_Lane.prepare`, every one's samples buffer of
    ``shape = (N, n, nz)``) run as one batch on ``count`` threads."""
    B = len(lanes)
    N, n, nz = shape
    outs = Samples.empty(N, n, nz, lanes=(B,))
    for b, lane in enumerate(lanes):
        lane.outs = _lane(outs, b)
    first = lanes[0]
    Y = np.stack([lane.y for lane in lanes])
    Z = np.stack([lane.z for lane in lanes])
    P = _rows([lane.P for lane in lanes])
    CP = _rows([np.asarray(lane.ctrl.cp, dtype=float) for lane in lanes])
    WS = _stack([lane.ws for lane in lanes])
    for b, lane in enumerate(lanes):  # the lane's own copies are no longer needed: views of the stacked rows
        lane.P = P[b, :lane.P.size]
        lane.y, lane.z = Y[b], Z[b]
    WORK = np.zeros((B, 1))
    HOLD = np.zeros((B, HOLD_SIZE))
    HOLD_DIAG = np.full((B, DIAG_SIZE), np.nan)
    parallel = count > 1 and B > 1
    steps = _compiled("run", first.ctrl.kind, parallel)
    soa_run = _soa_run(lanes, on_slack)
    active = np.ones(B, dtype=np.bool_)
    status = np.zeros(B, dtype=np.int64)
    k_stop = np.zeros(B, dtype=np.int64)
    n_steps, spo, h = first.n_steps, first.spo, first.step
    chunk = max(spo, (n_steps // 100) // spo * spo)  # about 1 % of the run: the progress bar and Ctrl-C
    bar = _progress_bar(n_steps * B, progress)
    t0 = time.perf_counter()
    k = 0
    try:
        with _Threads(count if parallel else 1):
            while True:
                k1 = min(k + chunk, n_steps)
                if on_slack == "continue":
                    WS = _room(WS, n, k1 - k)
                if soa_run is not None and np.count_nonzero(active) >= SOA_RUN_MIN_LANES:
                    soa_run(k, k1, n_steps, h, spo, n, Y, Z, WORK, P, CP, outs, active, status, k_stop, WS.slack,
                            parallel)
                else:  # the scalar lanes (also once too few lanes of an SoA batch are left: the same results)
                    steps(k, k1, n_steps, h, Y, Z, WORK, P, n, CP, first.ctrl_every, spo, HOLD, HOLD_DIAG, WS,
                          outs, active, status, k_stop)
                if on_slack == "continue":
                    for b in map(int, np.flatnonzero(WS.slack[:, SL_COUNT] > 0.0)):
                        lanes[b].log.drain(_lane(WS, b))
                if bar is not None:
                    bar.update(int(np.sum(np.minimum(k_stop, k1) - k, where=active)))
                active &= status == 0
                if k1 == n_steps or not active.any():
                    break
                k = k1
    except KeyboardInterrupt:
        status[active], k_stop[active] = INTERRUPTED, k
    finally:
        if bar is not None:
            bar.close()
    wall = (time.perf_counter() - t0) / B
    out = []
    for b, lane in enumerate(lanes):
        lane.ws = _lane(WS, b)
        out.append(lane.finish(int(status[b]), int(k_stop[b]), wall))
    return out


#: The fewest running lanes :func:`run_batch` steps through a kind's structure-of-arrays closed loop
#: (:data:`~cablequad.simulation.soa.CLOSED_LOOPS`); with fewer (from the start, or once lanes have stopped: checked
#: at every chunk) the lanes run the scalar loop, with the same results. The loops' time per lane-step, SoA against
#: scalar, for the paper's closed loop on one thread: 0.47x at 4 lanes, 0.92x at 8, 1.41x at 16, 1.99x at 64.
SOA_RUN_MIN_LANES = 16


def _soa_run(lanes: list, on_slack: str):
    """The structure-of-arrays run of the lanes' kind when they qualify (its kind has one, the law evaluated at
    every stage, drag-free models, ``on_slack = "stop"``, at least :data:`SOA_RUN_MIN_LANES` lanes), else None."""
    first = lanes[0]
    run = CLOSED_LOOPS.get(first.ctrl.kind)
    if run is None or first.ctrl_every != 0 or on_slack != "stop" or len(lanes) < SOA_RUN_MIN_LANES \
            or any(lane.params.has_drag for lane in lanes):
        return None
    return run


def _room(WS, n: int, k: int):
    """``WS`` with room in every lane's slack intervals for what ``k`` steps can close
    (:meth:`~cablequad.simulation.integrators.SlackIntervals.room`)."""
    need = n * (k // 2 + 2)
    if WS.intervals.shape[1] < need:
        return WS._replace(intervals=np.empty((WS.intervals.shape[0], need, 3)))
    return WS


# ---- stepping many plants ----------------------------------------------------------------------------------------
#: The fewest lanes :meth:`BatchSimulator.step` advances by the structure-of-arrays kernel: below about 8 lanes it is
#: slower than the lanes' scalar advance (``benchmarks/batch_soa.py``: 0.29x at 1 lane, 1.25x at 8, 5.7x at 512).
SOA_MIN_LANES = 8


class BatchSimulator:
    """Step ``B`` plants of one chain size from Python, each call advancing all of them in one compiled call.

    The batched :class:`~cablequad.simulation.stepper.Simulator`: lane ``b`` steps as a ``Simulator`` of
    ``params[b]`` from ``initial[b]`` would, bit for bit (the same compiled advance on its rows). Each lane has
    its own time (lanes are reset one at a time, as a vectorised environment's episodes end). The simulator keeps
    only the current states: no trajectory is recorded.

    Parameters
    ----------
    params : Params or sequence of Params
        The models, one per lane or one for all (e3 points down); every lane has the same number of links.
    initial : State or sequence of State
        The states :meth:`reset` returns to by default.
    step : float, optional
        The RKMK4 step (s).
    on_slack : {"stop", "continue"}, optional
        A rod in compression stops its lane (:attr:`status` ``CABLE_SLACK``, the lane's state the one at the start
        of the step that found it) or is integrated through (the slack intervals are not collected).
    size : int, optional
        The number of lanes when neither ``params`` nor ``initial`` is a sequence.
    rotors : cablequad.simulation.rotors.Rotors, optional
        The rotor set of :meth:`step_rotors`; default the paper's.
    threads : int, optional
        Threads that share the lanes (default Numba's thread count; 1: the calling thread alone).

    Raises
    ------
    ValueError
        Lists of different lengths, lanes with different numbers of links, a step that is not positive, or a
        ``threads`` below 1.

    Attributes
    ----------
    params : list of Params
        Each lane's model (:meth:`set_params` changes one).
    status : numpy.ndarray
        ``(B,)`` int: 0 for a running lane, ``NONFINITE`` (:mod:`~cablequad.simulation.stepper`) or
        ``CABLE_SLACK`` for a lane that stopped (it is not stepped again until :meth:`reset`).
    """

    def __init__(self, params, initial, step: float = 1e-3, on_slack: str = "stop", *, size: int | None = None,
                 rotors: Rotors | None = None, threads: int | None = None):
        B, lane_args = _lanes(size, params=params, initial=initial)
        if not step > 0:
            raise ValueError(f"the step must be > 0 s, got {step!r}")
        self.params: list = lane_args["params"]
        self.initial: list = lane_args["initial"]
        ns = {p.n for p in self.params} | {s.n for s in self.initial}
        if len(ns) != 1:
            raise ValueError(f"a batch is one chain size; the lanes have {sorted(ns)} links")
        self.n, self.h, self.size = ns.pop(), float(step), B
        self._threads = _threads(threads)
        self._on_slack = on_slack
        self._wind_steps = np.full(B, _WIND_STEPS, dtype=np.int64)
        self._packed = [pack_for_run(p, self.h, _WIND_STEPS) for p in self.params]
        self._P = _rows(self._packed)
        self._PL: np.ndarray | None = None  # the drag-free lanes' model columns of the SoA advance, when built
        self._drag = np.array([p.has_drag for p in self.params])
        self._ws = _stack([make_workspace(self.n, 0, 0, on_slack) for _ in range(B)])
        self._slack0 = self._ws.slack[0].copy()  # a fresh lane's slack record
        self._Y = np.stack([s.pack() for s in self.initial])
        self._work = np.zeros((B, 1))
        self._backup = np.empty((B, self._Y.shape[1] + 1))
        self._cp = np.zeros((B, 4))  # held [f, M (3)] per lane
        self.rotors = Rotors() if rotors is None else rotors
        self._rcp = np.tile(self.rotors.make_cp(), (B, 1))
        self._rotors_on = np.zeros(B, dtype=np.bool_)
        self._wrench = np.empty(4)
        self._k = np.zeros(B, dtype=np.int64)
        self.status = np.zeros(B, dtype=np.int64)
        self._messages = [""] * B
        self._z = np.zeros(0)
        self._parallel = self._threads > 1 and B > 1
        self._held = _compiled("advance", kind_by_name(HELD_KIND).code, self._parallel)
        self._rotor = _compiled("advance", ROTOR_INPUT.code, self._parallel)
        self._done = np.zeros(B, dtype=np.int64)

    def _which(self, lanes) -> np.ndarray:
        if lanes is None:
            return np.arange(self.size)
        idx = np.arange(self.size)[lanes]
        return np.atleast_1d(idx)

    def set_params(self, lane: int, params: Params) -> None:
        """Fly ``params`` on ``lane`` from its next :meth:`reset` on (domain randomisation).

        Parameters
        ----------
        lane : int
            The lane.
        params : Params
            Its new model, with the batch's number of links.

        Raises
        ------
        ValueError
            If ``params`` has another number of links.
        """
        if params.n != self.n:
            raise ValueError(f"params has {params.n} links, the batch {self.n}")
        self.params[lane] = params
        self._pack(lane, _WIND_STEPS)

    def _pack(self, lane: int, wind_steps: int) -> None:
        P = pack_for_run(self.params[lane], self.h, wind_steps)
        if P.size > self._P.shape[1]:
            self._P = np.pad(self._P, ((0, 0), (0, P.size - self._P.shape[1])))
        self._P[lane] = 0.0
        self._P[lane, :P.size] = P
        self._packed[lane] = P
        self._PL = None
        self._drag[lane] = self.params[lane].has_drag
        self._wind_steps[lane] = wind_steps

    def reset(self, lanes=None, states: Sequence[State] | None = None) -> None:
        """Start ``lanes`` again at ``t = 0`` from ``states`` (default: their initial states).

        Parameters
        ----------
        lanes : int, slice, sequence of int or bool mask, optional
            The lanes; default all.
        states : sequence of State, optional
            One state per lane reset, with the batch's number of links.

        Raises
        ------
        ValueError
            If ``states`` has another length or number of links.
        """
        idx = self._which(lanes)
        if states is None:
            states = [self.initial[b] for b in idx]
        if len(states) != idx.size:
            raise ValueError(f"{len(states)} states for {idx.size} lanes")
        for b, s in zip(idx, states):
            if s.n != self.n:
                raise ValueError(f"state has {s.n} links, the batch {self.n}")
            self._Y[b] = s.pack()
            self._messages[b] = ""
        self._work[idx] = 0.0
        self._k[idx] = 0
        self.status[idx] = 0
        self._rotors_on[idx] = False
        self._ws.slack[idx] = self._slack0

    @property
    def t(self) -> np.ndarray:
        """Each lane's simulated time (s).

        Returns
        -------
        numpy.ndarray
            ``(B,)``: steps since the lane's last reset times the step.
        """
        return self._k * self.h

    @property
    def y(self) -> np.ndarray:
        """The flat states (layout of :mod:`cablequad.model.state`), read-only.

        Returns
        -------
        numpy.ndarray
            ``(B, 18 + 6 n)``, a view that the next step changes.
        """
        v = self._Y.view()
        v.setflags(write=False)
        return v

    def state(self, lane: int) -> State:
        """One lane's state.

        Parameters
        ----------
        lane : int
            The lane.

        Returns
        -------
        State
            A copy (SI units, frames of :class:`~cablequad.model.state.State`).
        """
        return State.unpack(self._Y[lane].copy(), self.n)

    def message(self, lane: int) -> str:
        """Why ``lane`` stopped (``cable went slack: link i at t = ... s``, ``non-finite state at t = ... s``).

        Parameters
        ----------
        lane : int
            The lane.

        Returns
        -------
        str
            Empty for a running lane.
        """
        return self._messages[lane]

    def steps_in(self, dt: float) -> int:
        """The number of RKMK4 steps in ``dt`` (as :meth:`cablequad.simulation.stepper.Simulator.steps_in`).

        Parameters
        ----------
        dt : float
            A duration (s), a positive whole number of steps.

        Returns
        -------
        int
            ``dt / step``.

        Raises
        ------
        ValueError
            If it is not a whole number of steps (to a relative ``1e-9``).
        """
        return steps_in(dt, self.h)

    def step(self, f, M, dt: float) -> np.ndarray:
        """Hold thrust ``f[b]`` and moment ``M[b]`` on every running lane ``b`` over ``dt``.

        Parameters
        ----------
        f : array_like, shape (B,)
            Thrust magnitudes (N), along ``-R e3`` as each body turns (``eqn:xddot``).
        M : array_like, shape (B, 3)
            Body moments (N m, body frame, ``eqn:Wdot``).
        dt : float
            How long to hold them (s): a whole number of steps.

        Returns
        -------
        numpy.ndarray
            :attr:`status` after the step (a copy).
        """
        k = self.steps_in(dt)
        self._cp[:, 0] = f
        self._cp[:, 1:4] = M
        self._rotors_on[:] = False
        if self._on_slack == "stop" and self.size >= SOA_MIN_LANES and not self._drag.any():
            return self._advance_soa(k)
        return self._advance(self._held, self._cp, k)

    def step_rotors(self, T, dt: float) -> np.ndarray:
        """Command rotor thrusts ``T[b]`` on every running lane ``b`` over ``dt``.

        As :meth:`cablequad.simulation.stepper.Simulator.step_rotors` lane by lane: the command is clipped to the
        rotor limits and held; the produced thrusts follow it through the motor lag, in closed form at every
        stage, and their wrench ``B T`` drives the plant.

        Parameters
        ----------
        T : array_like, shape (B, 4)
            Commanded thrusts of rotors 1..4 (N).
        dt : float
            How long to hold the command (s): a whole number of steps.

        Returns
        -------
        numpy.ndarray
            :attr:`status` after the step (a copy).
        """
        k = self.steps_in(dt)
        T = np.ascontiguousarray(np.broadcast_to(np.asarray(T, dtype=float), (self.size, 4)))
        active = self.status == 0
        _command_lanes(self._rcp, T, self._k, self.h, ~self._rotors_on, self.rotors.thrust_min,
                       self.rotors.thrust_max, active, self._wrench)
        self._rotors_on |= active
        return self._advance(self._rotor, self._rcp, k)

    def _advance_soa(self, k: int) -> np.ndarray:
        """``k`` steps of the held wrench by the structure-of-arrays advance (:mod:`cablequad.simulation.soa`):
        the same operations in the same order as the lanes' scalar advance, vectorised across the lanes."""
        if self._PL is None:
            self._PL = stack_params(self._packed, self.n)
        active = self.status == 0
        Y = np.ascontiguousarray(self._Y.T)
        W = self._work[:, 0].copy()
        F = np.ascontiguousarray(self._cp[:, 0])
        M = np.ascontiguousarray(self._cp[:, 1:4].T)
        slack_t = np.full(self.size, np.nan)
        slack_link = np.zeros(self.size, dtype=np.int64)
        live = active.copy()
        advance = advance_held_parallel if self._parallel else advance_held
        with _Threads(self._threads if self._parallel else 1):
            advance(k, self.h, self._k * self.h, Y, W, F, M, self._PL, self.n, live, self.status, self._done,
                    slack_t, slack_link)
        self._Y[:] = Y.T
        self._work[:, 0] = W
        self._k += np.where(active, self._done, 0)
        for b in map(int, np.flatnonzero(active & (self.status != 0))):
            if self.status[b] == CABLE_SLACK:
                self._messages[b] = slack_message(int(slack_link[b]), float(slack_t[b]))
            else:
                self._messages[b] = f"non-finite state at t = {(self._k[b] + 1) * self.h:.6g} s"
        return self.status.copy()

    def _advance(self, advance, CP, k: int) -> np.ndarray:
        active = self.status == 0
        for lane in map(int, np.flatnonzero(active & (self._k + k > self._wind_steps))):  # past its gust table
            if self.params[lane].wind.turbulence is not None:
                self._pack(lane, max(2 * int(self._wind_steps[lane]), int(self._k[lane]) + k))
        if self._on_slack == "continue":
            self._ws = _room(self._ws, self.n, k)
        self._done[:] = 0
        with _Threads(self._threads if self._parallel else 1):
            advance(k, self._k, self.h, self._Y, self._work, self._P, self.n, CP, self._z, self._backup, self._ws,
                    active, self.status, self._done)
        self._ws.slack[:, SL_COUNT] = 0.0  # the slack intervals are not collected (class docstring)
        self._k += np.where(active, self._done, 0)
        for b in map(int, np.flatnonzero(active & (self.status != 0))):
            if self.status[b] == CABLE_SLACK:
                self._messages[b] = slack_stop(_lane(self._ws, b))[0]
            else:
                self._messages[b] = f"non-finite state at t = {(self._k[b] + 1) * self.h:.6g} s"
        return self.status.copy()


__all__ = ["BatchSimulator", "lane_nbytes", "run_batch"]
