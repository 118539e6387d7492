"""The simulation loop: integrator steps, controller rate, sampling, termination.

``simulate(scenario)`` runs a validated scenario; :func:`run` is the same loop on plain objects
(parameters, initial state, controller configuration, timing). The hot loop (:func:`steps_for`) is compiled;
Python only slices it into chunks for the progress bar and for a clean stop on Ctrl-C.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path
from typing import Any

import numpy as np
from numba import njit

from .._numba_cache import variant
from ..errors import ScenarioError
from ..model.dynamics.fast import accelerations_into, drag_power, has_drag, pack_for_run, set_wind
from ..model.flatness import as_reference
from ..model.geometry import hat
from ..model.params import Params
from ..model.state import LINKS_START, OMEGA_AT, R_AT, V_AT, State
from ..schema import MAX_STEPS, input_error, tol, whole_steps
from .integrators import (
    CABLE_SLACK,
    SL_FLAGGED,
    SL_OPEN,
    SL_STOP,
    SlackIntervals,
    clear_flags,
    flag_slack,
    input_power,
    log_slack,
    make_workspace,
    rkmk4_step,
    slack_stop,
)
from .kinds import DIAG_SIZE, Horizon, compile_controller, config_classes, control_law, kind_by_code
from .samples import Samples, record, record_tension
from .stepper import run_sampled
from .trajectory import TerminationReason, Trajectory, wind_record

NONFINITE = 1  # status code of the compiled loop: NaN/inf in the state
INTERRUPTED = -2  # status of a run stopped by Ctrl-C between chunks
# The kind of run(controller=None): constant hover inputs. Its record (cablequad.control.open_loop) is registered
# whenever cablequad is imported, because the package imports cablequad.control before this module.
DEFAULT_KIND = "open_loop"
# The inputs a sampled controller holds between samples: [f, Fth (3), M (3)].
HOLD_F, HOLD_FTH, HOLD_M, HOLD_SIZE = 0, 1, 4, 7


@njit(cache=True)
def _run_steps(kind, k0, k1, k_final, h, y, z, work, P, n, cp, ctrl_every, spo, hold, hold_diag, ws, outs):
    """The simulation loop of one trajectory under the law of kind code ``kind`` (a constant at every call site,
    see :func:`steps_for`, whose documentation gives the arguments and the result); the single-trajectory loop and
    the batched one (:mod:`cablequad.simulation.batch`) both run it, so that a lane of a batch is the same
    computation as the run of its sample alone."""
    nz = z.shape[0]
    law_ws, slack, intervals = ws.law, ws.slack, ws.intervals  # read once (faster in Numba)
    tws, t0ws = ws.tension, ws.tension0
    pending = -1  # a sample whose tensions the next step's first stage gives
    zdot = np.empty(max(nz, 1))
    Fth = np.empty(3)
    M = np.empty(3)
    diag = np.full(hold_diag.shape[0], np.nan)
    Fh = hold[HOLD_FTH:HOLD_FTH + 3]
    Mh = hold[HOLD_M:HOLD_M + 3]
    last = min(k1, k_final)
    for k in range(k0, last + 1):
        t = k * h
        if ctrl_every > 0:
            # A sample at k0 > 0 was taken at the end of the previous call (it stops at k == k1 after
            # sampling): taking it again would step the integral states z twice.
            if k % ctrl_every == 0 and (k > k0 or k0 == 0):
                status, f = control_law(kind, cp, t, y, z, P, n, zdot, Fth, M, hold_diag, law_ws)
                if status != 0:
                    return status, k
                hold[HOLD_F] = f
                for j in range(3):
                    Fh[j] = Fth[j]
                    Mh[j] = M[j]
                for j in range(nz):
                    z[j] += ctrl_every * h * zdot[j]
        if k % spo == 0:
            if ctrl_every > 0:
                record(k // spo, y, z, work[0], hold[HOLD_F], Fh, Mh, hold_diag, outs)
            else:
                status, f = control_law(kind, cp, t, y, z, P, n, zdot, Fth, M, diag, law_ws)
                if status != 0:
                    return status, k
                record(k // spo, y, z, work[0], f, Fth, M, diag, outs)
            pending = k // spo
        if k == k1 or k == k_final:
            if pending >= 0:  # no step follows in this call: solve them here
                record_tension(pending, t, y, Fh if ctrl_every > 0 else Fth, P, n, tws, outs)
            break
        status = rkmk4_step(t, h, y, z, work, P, n, nz, kind, cp, ctrl_every > 0, Fh, Mh, ws)
        if pending >= 0:  # the first stage solved them at (t, y) under the same inputs (stale only if the law
            for j in range(n):  # failed there: that sample is then not kept)
                outs.tension[pending, j] = t0ws[j]
            pending = -1
        if status != 0:
            return status, k
        if slack[SL_FLAGGED] > 0.0 or slack[SL_OPEN] > 0.0:
            log_slack(t, n, slack, intervals)
        for j in range(y.shape[0]):
            if not np.isfinite(y[j]):
                return NONFINITE, k + 1
        for j in range(nz):
            if not np.isfinite(z[j]):
                return NONFINITE, k + 1
    return 0, last


def _steps_entry(kind: int):
    """The compiled loop of controller ``kind`` (see :func:`steps_for`): :func:`_run_steps` with ``kind`` a constant
    (a closure variable), so that only that kind's law is compiled in; Numba's cache key includes closure values,
    so each kind's loop is cached on its own (under a name of its own, ``_numba_cache.variant``)."""

    def steps(k0, k1, k_final, h, y, z, work, P, n, cp, ctrl_every, spo, hold, hold_diag, ws, outs):
        return _run_steps(kind, k0, k1, k_final, h, y, z, work, P, n, cp, ctrl_every, spo, hold, hold_diag, ws, outs)

    return njit(cache=True)(variant(steps, f"steps_{kind}"))


_STEPPERS: dict = {}  # code -> compiled loop, built on first use


def steps_for(kind: int):
    """The compiled simulation loop of one kind, built on first use.

    Its signature is
    ``steps(k0, k1, k_final, h, y, z, work, P, n, cp, ctrl_every, spo, hold, hold_diag, ws, outs) -> (status, k)``.
    It runs steps ``k0 .. k1-1`` (time ``k h``), recording every ``spo``-th step (and ``k_final`` when reached)
    into ``outs`` (:class:`~cablequad.simulation.samples.Samples`). ``ctrl_every > 0`` samples the controller
    every ``ctrl_every`` steps with zero-order hold (``hold`` keeps ``[f, Fth (3), M (3)]`` across calls, see
    ``HOLD_*``, and ``z`` takes a forward-Euler step per sample); ``0`` evaluates it at every stage. ``ws`` is
    the integrator's :class:`~cablequad.simulation.integrators.Workspace` (its ``on_slack``: a compressed rod
    stops the loop with :data:`~cablequad.simulation.integrators.CABLE_SLACK` at the start of that step, or is
    logged into ``ws.intervals``, which must have room for what ``k1 - k0`` steps can close).

    Parameters
    ----------
    kind : int
        The kind's code (:attr:`~cablequad.simulation.kinds.KindRecord.code`).

    Returns
    -------
    callable
        The compiled loop; it returns ``(status, k)``: ``status`` 0 when steps up to ``k1`` are done, otherwise
        the control status, :data:`NONFINITE` or ``CABLE_SLACK``, with ``k`` the step at whose start the run
        stopped (for ``CABLE_SLACK`` the state is the one at that start).
    """
    code = kind_by_code(kind).code
    if code not in _STEPPERS:
        _STEPPERS[code] = _steps_entry(code)
    return _STEPPERS[code]


def run(params: Params, initial: State, controller=None, *, duration: float, step: float = 1e-3,
        output_interval: float | None = None, integrator: str = "rkmk4", rtol: float = 1e-12,
        atol: float = 1e-12, reference=None, progress: bool = False, base_dir: Path | None = None,
        on_slack: str = "stop") -> Trajectory:
    """Simulate ``params`` from ``initial`` under ``controller``.

    The run stops early on NaN/inf, when the control law leaves its domain or (``on_slack = "stop"``) when a rod
    is compressed; what was computed is kept and the trajectory's ``termination`` and ``message`` say when and why.
    Every sample records the rod tensions (``Trajectory.tension``).

    Parameters
    ----------
    params : Params
        The model (masses, lengths, disturbances; e3 points down).
    initial : State
        The initial state; its number of links must match ``params``.
    controller : ControllerConfig, optional
        A controller configuration; default open loop at hover.
    duration : float
        Simulated time (s), a multiple of ``output_interval``.
    step : float, optional
        Integrator step (s); also the base of the sample times.
    output_interval : float, optional
        Time between recorded samples (s), a multiple of ``step``; ``step`` by default.
    integrator : {"rkmk4", "dop853"}, optional
        The Lie-group RKMK4 at fixed ``step``, or SciPy's adaptive 8th-order method on embedded coordinates
        (the high-accuracy reference; continuous-time controllers only).
    rtol, atol : float, optional
        Tolerances of ``dop853``.
    reference : object, optional
        A payload reference for a tracking controller: a path configuration (:mod:`cablequad.model.paths`) or a
        bound :class:`cablequad.control.tracking.Reference`; the trajectory then records ``payload_desired`` and
        ``x_desired`` at its samples.
    progress : bool, optional
        Show a progress bar.
    base_dir : pathlib.Path, optional
        The folder a controller written in Python (``kind = "python"``) is found in when its ``object`` names a
        relative file; None: the working directory.
    on_slack : {"stop", "continue"}, optional
        A rod tension below ``-tol`` (:func:`~cablequad.model.dynamics.fast.slack_tolerance`, the solve's
        round-off): ``"stop"`` ends the run (``cable_slack``, the message gives the link and the time: with
        ``rkmk4`` the time of the RKMK4 stage that found it, checked at every stage; with ``dop853`` the first
        sample where it is found, checked at the samples only); ``"continue"`` integrates the rigid-rod model on
        and records the intervals in ``extra["slack_intervals"]`` (``docs/tension-and-slack.md``).

    Returns
    -------
    Trajectory
        The samples, with the termination reason and wall time.

    Raises
    ------
    ValueError
        If the link counts differ, the times are not multiples of one another, the control period is not a
        multiple of ``step``, or the integrator is unknown or cannot run a sampled controller.
    ScenarioError
        ``controller.object: ...`` when a controller written in Python cannot be loaded, constructed or called
        at ``t = 0`` (:mod:`cablequad.control.python`, which passes it the reference as ``reference=``);
        ``reference: ...`` when that reference is infeasible; ``simulation.integrator: ...`` when it is given an
        integrator other than ``rkmk4``.
    """
    lane = _Lane.prepare(params, initial, controller, duration=duration, step=step,
                         output_interval=output_interval, integrator=integrator, reference=reference,
                         base_dir=base_dir, on_slack=on_slack)
    if lane.traj is not None:  # a controller written in Python: run by its own loop
        return lane.traj
    t0 = time.perf_counter()
    if integrator == "rkmk4":
        status, k_stop, lane.ws = _run_rkmk4(lane.y, lane.z, lane.P, lane.params.n, lane.ctrl, lane.ctrl_every, step,
                                             lane.n_steps, lane.spo, progress, lane.outs, lane.ws, lane.log)
    elif integrator == "dop853":
        if lane.ctrl_every:
            raise ValueError("the dop853 reference integrates continuous-time controllers only")
        status, k_stop = _run_dop853(lane.y, lane.z, lane.P, lane.params.n, lane.ctrl, step, lane.n_steps, lane.spo,
                                     rtol, atol, lane.outs, lane.ws, lane.log)
    else:
        raise ValueError(f"unknown integrator {integrator!r}; known: 'rkmk4', 'dop853'")
    return lane.finish(status, k_stop, time.perf_counter() - t0)


@dataclasses.dataclass
class _Lane:
    """Internal: one trajectory's run, set up (:meth:`prepare`) for a compiled loop and turned into its
    :class:`Trajectory` after it (:meth:`finish`); :func:`run` has one, :func:`cablequad.simulation.batch.run_batch`
    one per sample of the batch."""

    controller: Any  # the configuration
    ctrl: Any  # its CompiledController (None for a controller written in Python)
    params: Params  # the model flown (the simplified model's without the moment disturbance)
    n_steps: int
    spo: int  # steps per output
    step: float  # s
    ctrl_every: int  # steps per controller sample; 0: at every stage
    on_slack: str
    # set by prepare for a compiled law: the samples' buffer, the state (and its start), the controller states,
    # the packed model, the workspace and the slack log
    outs: Any = None
    y: Any = None
    start: Any = None
    z: Any = None
    P: Any = None
    ws: Any = None
    log: Any = None
    traj: Trajectory | None = None  # the finished run of a controller written in Python

    @classmethod
    def prepare(cls, params: Params, initial: State, controller, *, duration: float, step: float,
                output_interval: float | None, integrator: str, reference, base_dir, on_slack: str,
                buffer=Samples.empty) -> _Lane:
        """Check the run's settings, compile its controller and set aside its buffers (``buffer(N, n, nz)`` gives
        the samples' buffer: a batch's gives a view of its stacked buffer)."""
        if initial.n != params.n:
            raise ValueError(f"initial state has {initial.n} links, parameters {params.n}")
        output_interval = step if output_interval is None else output_interval
        n_steps, spo = whole_steps(duration, step, output_interval)
        if n_steps > MAX_STEPS:
            raise ValueError(f"{n_steps:.3g} steps; the limit is {tol(MAX_STEPS)}")
        # Times snapped to whole steps (to MULTIPLE_TOL): samples at k spo step, the run ending at n_steps step.
        duration = n_steps * step
        if controller is None:
            controller = config_classes()[DEFAULT_KIND]()
        horizon = Horizon(duration=duration, step=step, integrator=integrator,
                          reference=as_reference(reference, params.n))
        python_law = getattr(controller, "python_law", None)
        if python_law is not None:  # a law written in Python (cablequad.control.python): a Python loop over samples
            if integrator != "rkmk4":
                raise ScenarioError("simulation.integrator", f"controller kind {controller.kind!r} runs on 'rkmk4' "
                                    f"only (it is sampled), got {integrator!r}")
            law = python_law(params, base_dir, horizon)
            traj = run_sampled(params, initial, law, rate=controller.rate, n_steps=n_steps, step=step,
                               steps_per_output=spo, rotors=law.rotors, on_slack=on_slack)
            traj = dataclasses.replace(traj, extra={**traj.extra, **law.outputs(traj.t)})
            return cls(controller, None, params, n_steps, spo, step, 0, on_slack, traj=traj)
        ctrl = compile_controller(controller, params, horizon)
        if ctrl.rate_hz is not None:
            ctrl_every = int(round(1.0 / (ctrl.rate_hz * step)))
            if ctrl_every < 1 or abs(ctrl_every * step * ctrl.rate_hz - 1.0) > 1e-9:
                raise ValueError("the control period must be a multiple of the integrator step")
        else:
            ctrl_every = 0
        if ctrl.simplified:  # the simplified model has no attitude dynamics to disturb (eqn:xddot_sim)
            params = params.with_(moment_disturbance=np.zeros(3))
        n = params.n
        lane = cls(controller, ctrl, params, n_steps, spo, step, ctrl_every, on_slack)
        lane.outs = buffer(n_steps // spo + 1, n, ctrl.nz)
        lane.y = initial.pack()
        lane.start = lane.y.copy()
        lane.z = np.array(ctrl.z0, dtype=float)
        lane.P = pack_for_run(params, step, n_steps)
        lane.ws = make_workspace(n, ctrl.nz, ctrl.workspace, on_slack)
        lane.log = SlackIntervals()
        return lane

    def finish(self, status: int, k_stop: int, wall: float) -> Trajectory:
        """The trajectory of a run that ended with ``status`` at step ``k_stop`` after ``wall`` seconds."""
        ctrl, outs, step, spo, n = self.ctrl, self.outs, self.step, self.spo, self.params.n
        output_interval, duration = spo * step, self.n_steps * step
        N = self.n_steps // spo + 1
        t_stop = k_stop * step
        if status == 0:
            reason, msg, count = TerminationReason.COMPLETED, "", N
        elif status == CABLE_SLACK:  # the state at step k_stop is kept, with its sample if it has one
            reason, count = TerminationReason.CABLE_SLACK, min(k_stop // spo + 1, N)
            msg, t_stop = slack_stop(self.ws)
        else:
            count = k_stop // spo + 1 if k_stop % spo else k_stop // spo
            count = min(count, N)
            if count == 0:  # the law failed at t = 0, before the first sample: keep the initial state, inputs NaN
                outs.y[0], outs.z[0], outs.work[0] = self.start, ctrl.z0, 0.0
                outs.f[0], outs.u[0], outs.M[0] = np.nan, np.nan, np.nan
                count = 1
            if status == INTERRUPTED:
                reason, msg = TerminationReason.INTERRUPTED, f"interrupted at t = {t_stop:.6g} s"
            elif status == NONFINITE:
                reason, msg = TerminationReason.NONFINITE_STATE, f"non-finite state at t = {t_stop:.6g} s"
            else:
                reason = TerminationReason.CONTROLLER_DOMAIN
                msg = f"{ctrl.record.message(status)} at t = {t_stop:.6g} s"
        t_samples = np.arange(count) * output_interval
        extra = {**_extra(self.controller, ctrl, t_samples), **wind_record(self.params, self.P, t_samples)}
        if self.on_slack == "continue":
            extra["slack_intervals"] = self.log.close(self.ws, t_stop if status else duration)
        return outs.trajectory(count, output_interval, n, termination=reason, message=msg,
                               t_end=t_stop if status else duration, wall_time=wall, params=self.params,
                               extra=extra)


def _extra(controller, ctrl, t) -> dict:
    """What the trajectory records of the controller: what its law records at the sample times ``t`` (a tracking
    law's reference), else its set point, where it has one."""
    if ctrl.outputs is not None:
        return ctrl.outputs(t)
    xd = getattr(controller, "position_desired", None)
    return {} if xd is None else {"x_desired": np.asarray(xd, dtype=float).copy()}


def _run_rkmk4(y, z, P, n, ctrl, ctrl_every, h, n_steps, spo, progress, outs, ws, log):
    steps = steps_for(ctrl.kind)
    hold = np.zeros(HOLD_SIZE)
    hold_diag = np.full(DIAG_SIZE, np.nan)
    work = np.zeros(1)
    # Chunks of whole output intervals: about 1 % of the run each, for the progress bar and Ctrl-C.
    chunk = max(spo, (n_steps // 100) // spo * spo)
    bar = _progress_bar(n_steps, progress)
    k = 0
    try:
        while True:
            k1 = min(k + chunk, n_steps)
            ws = log.room(ws, k1 - k)
            status, k_stop = steps(k, k1, n_steps, h, y, z, work, P, n, ctrl.cp, ctrl_every, spo, hold, hold_diag,
                                   ws, outs)
            log.drain(ws)
            if bar is not None:
                bar.update(k_stop - k)
            if status != 0:
                return status, k_stop, ws
            if k1 == n_steps:
                return 0, n_steps, ws
            k = k1
    except KeyboardInterrupt:
        return INTERRUPTED, k, ws
    finally:
        if bar is not None:
            bar.close()


def _progress_bar(total, enabled):
    if not enabled:
        return None
    from tqdm import tqdm
    return tqdm(total=total, unit="step", unit_scale=True, leave=False, desc="simulating")


def _embedded_field(P, n, ctrl):
    """dy/dt in embedded coordinates (R as 9 numbers), for scipy's integrators."""
    nz = ctrl.nz
    acc = np.empty(6 + 3 * n)
    zdot = np.empty(max(nz, 1))
    Fth, M = np.empty(3), np.empty(3)
    diag = np.empty(DIAG_SIZE)
    cws = ctrl.scratch()
    wb = LINKS_START + 3 * n
    ny = LINKS_START + 6 * n
    drag = has_drag(P, n)

    def field(t, yz):
        y, z = yz[:ny], yz[ny:-1]
        status, _ = control_law(ctrl.kind, ctrl.cp, t, y, z, P, n, zdot, Fth, M, diag, cws)
        if status != 0:
            raise _ControlStop(status, t)
        if drag:
            set_wind(P, n, t)
        accelerations_into(y, Fth, M, P, n, acc)
        R = y[R_AT:OMEGA_AT].reshape(3, 3)
        Om = y[OMEGA_AT:LINKS_START]
        q = y[LINKS_START:wb].reshape(n, 3)
        w = y[wb:].reshape(n, 3)
        Rdot = R @ hat(Om)  # eqn:Rdot
        return np.concatenate([y[V_AT:R_AT], acc[0:3], Rdot.ravel(), acc[3:6], np.cross(w, q).ravel(), acc[6:],
                               zdot[:nz], [input_power(y, Fth, M, P) + (drag_power(y, P, n) if drag else 0.0)]])
    return field


class _ControlStop(Exception):
    def __init__(self, status, t):
        super().__init__(status, t)
        self.status, self.t = status, t


def _run_dop853(y, z, P, n, ctrl, h, n_steps, spo, rtol, atol, outs, ws, log):
    """The DOP853 reference run; the rods are checked for slack at the samples (an interval runs from the first
    compressed sample to the next taut one)."""
    from scipy.integrate import solve_ivp
    N = n_steps // spo + 1
    t_eval = np.arange(N) * spo * h
    ny = y.size
    field = _embedded_field(P, n, ctrl)
    try:
        sol = solve_ivp(field, (0.0, t_eval[-1]), np.concatenate([y, z, [0.0]]), method="DOP853", t_eval=t_eval,
                        rtol=rtol, atol=atol)
        # sol.y is a list, not an array, when the solver failed before the first sample.
        Y = np.ascontiguousarray(np.reshape(np.asarray(sol.y, dtype=float), (ny + ctrl.nz + 1, -1)).T)
        # On a failure the samples kept are the Y rows, samples 0 .. len(Y) - 1: stopping one step after the
        # last keeps them (the caller counts the samples from the step it stopped at).
        status, k_stop = (0, n_steps) if sol.status == 0 else (NONFINITE, (len(Y) - 1) * spo + 1 if len(Y) else 0)
    except _ControlStop as stop:
        return stop.status, int(stop.t / h)
    zdot = np.empty(max(ctrl.nz, 1))
    Fth, M = np.empty(3), np.empty(3)
    diag = np.full(DIAG_SIZE, np.nan)
    cws = ctrl.scratch()
    ws = log.room(ws, len(Y))
    for i, row in enumerate(Y):
        yi, zi = row[:ny], row[ny:-1]
        _, f = control_law(ctrl.kind, ctrl.cp, t_eval[i], yi, zi, P, n, zdot, Fth, M, diag, cws)
        record(i, yi, zi, row[-1], f, Fth, M, diag, outs)
        record_tension(i, t_eval[i], yi, Fth, P, n, ws.tension, outs)  # leaves them in ws.tension for flag_slack
        clear_flags(ws.slack, n)
        if outs.tension[i].min() < 0.0 and flag_slack(t_eval[i], yi, Fth, P, n, ws.tension, ws.slack):
            return CABLE_SLACK, i * spo
        if ws.slack[SL_STOP] == 0.0:
            log_slack(t_eval[i], n, ws.slack, ws.intervals)
    log.drain(ws)
    return status, k_stop


def simulate_open_loop(params: Params, initial: State, thrust: float, moment, duration: float, step: float,
                       output_interval: float, integrator: str = "rkmk4", on_slack: str = "stop") -> Trajectory:
    """Open-loop run with constant thrust and body moment (the paper's first example).

    Parameters
    ----------
    params : Params
        The model.
    initial : State
        The initial state.
    thrust : float
        Thrust magnitude ``f`` (N), along ``-R e3``.
    moment : array_like, shape (3,)
        Body moment ``M`` (N m, body frame).
    duration, step, output_interval : float
        Simulated time, integrator step and sample spacing (s), as for :func:`run`.
    integrator : str, optional
        ``"rkmk4"`` or ``"dop853"``.
    on_slack : {"stop", "continue"}, optional
        What a rod in compression does, as for :func:`run`.

    Returns
    -------
    Trajectory
        The samples of the run.
    """
    config = config_classes()[DEFAULT_KIND](thrust=thrust, moment=np.asarray(moment, float))
    return run(params, initial, config, duration=duration,
               step=step, output_interval=output_interval, integrator=integrator, on_slack=on_slack)


def simulate(scenario, progress: bool = False) -> Trajectory:
    """Run a validated scenario (see :func:`cablequad.load_scenario`).

    Parameters
    ----------
    scenario : cablequad.scenario.Scenario
        Model, initial state, controller and ``[simulation]`` settings.
    progress : bool, optional
        Show a progress bar.

    Returns
    -------
    Trajectory
        What :func:`run` returns for the scenario's settings.

    Raises
    ------
    ScenarioError
        ``<file>: scenario.<key>: ...`` when a problem shows as the run starts: a controller written in Python
        fails its checks (:mod:`cablequad.control.python`), or a design the law needs does not exist.
    """
    sim = scenario.simulation
    source = None if scenario.source is None else Path(scenario.source)
    try:
        return run(scenario.params, scenario.initial, scenario.controller, duration=sim.duration, step=sim.step,
                   output_interval=sim.output_interval, integrator=sim.integrator, rtol=sim.rtol, atol=sim.atol,
                   reference=scenario.reference, progress=progress,
                   base_dir=None if source is None else source.parent, on_slack=sim.on_slack)
    except ScenarioError as exc:
        # a problem found as the run starts (a controller written in Python, a design the law needs) is named as
        # a key of the scenario file
        field = exc.field if exc.field.startswith("scenario") else f"scenario.{exc.field}"
        raise input_error(field, exc.reason, source) from None
