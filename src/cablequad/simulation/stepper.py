"""A stepping simulator: advance the compiled plant by one call per control sample, from a Python loop.

:class:`Simulator` holds one run of a scenario's model. ``step(f, M, dt)`` holds the thrust magnitude ``f`` (N,
along the body axis ``-R e3``, so that it turns with the body as a rotor's thrust does, ``eqn:xddot``) and the
body moment ``M`` (N m, ``eqn:Wdot``) over ``dt`` and integrates the plant with the compiled RKMK4
(:func:`~cablequad.simulation.integrators.rkmk4_step`) at the scenario's ``simulation.step``. Those are the
inputs of the open-loop kind, whose law is evaluated at every RKMK4 stage: ``step`` with constant inputs is the
batch :func:`~cablequad.simulation.loop.run` with ``OpenLoop(thrust=f, moment=M)``, to round-off.
``step_rotors(T, dt)`` holds four rotor thrust commands instead, through the rotor model of
:mod:`cablequad.simulation.rotors` (per-rotor saturation, the first-order motor lag evaluated exactly at every
stage by the ``rotor_input`` kind's law, the wrench ``B T`` of the produced thrusts).

:func:`run_sampled` is the batch run of a controller written in Python (``[controller] kind = "python"``,
:mod:`cablequad.control.python`): a Python loop that calls the controller every sample and advances the plant
in between with the same compiled function.

One call allocates nothing in compiled code: the state, the held inputs and the integrator's workspace are
preallocated; ``step`` returns a :class:`~cablequad.model.state.State` whose read-only arrays view one copy of
the flat state.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np
from numba import njit

from .._numba_cache import variant
from ..errors import exception_line
from ..model.dynamics.fast import pack_for_run, tensions_into
from ..model.params import Params
from ..model.state import LINKS_START, OMEGA_AT, R_AT, V_AT, X_AT, State
from .integrators import (
    CABLE_SLACK,
    SL_FLAGGED,
    SL_OPEN,
    SlackIntervals,
    log_slack,
    make_workspace,
    rkmk4_step,
    slack_stop,
)
from .kinds import DIAG_SIZE, kind_by_name
from .rotors import ROTOR_INPUT, Rotors, command_into
from .samples import Samples
from .trajectory import TerminationReason, Trajectory, wind_record

#: The kind whose law applies the held inputs ``cp = [f, M (3)]``: thrust ``f`` along ``-R e3`` at every stage.
HELD_KIND = "open_loop"
#: Status of :func:`advance_for` when NaN/inf appears in the state.
NONFINITE = 1

# Columns of a recorded row: the flat state, then the work (J), f (N), the control force (N) and M (N m).
_EXTRA = 1 + 1 + 3 + 3
# Steps the first wind table of a turbulent run covers; it is rebuilt twice as long (the same gusts, a longer
# table: model.wind) whenever the run goes past it.
_WIND_STEPS = 4096


class CableSlackError(FloatingPointError):
    """:meth:`Simulator.step` found a rod in compression under ``on_slack = "stop"``.

    A subclass of :class:`FloatingPointError`, the error of a step that cannot go on, so that code catching a
    failed step (the environments of :mod:`cablequad.envs` end the episode) catches this one too. The message is
    ``cable went slack: link i at t = ... s``.
    """


@njit(cache=True)
def _advance_held(kind, k, t0, h, y, work, P, n, cp, z, backup, ws):
    """The body of :func:`advance_for` (its documentation gives the arguments and the result), for kind code
    ``kind``, a constant at every call site; :class:`cablequad.simulation.batch.BatchSimulator` runs it per lane."""
    slack, intervals = ws.slack, ws.intervals
    for i in range(k):
        for j in range(y.shape[0]):
            backup[j] = y[j]
        backup[y.shape[0]] = work[0]
        if rkmk4_step(t0 + i * h, h, y, z, work, P, n, 0, kind, cp, False, cp, cp, ws) == CABLE_SLACK:
            return CABLE_SLACK, i
        if slack[SL_FLAGGED] > 0.0 or slack[SL_OPEN] > 0.0:
            log_slack(t0 + i * h, n, slack, intervals)
        for j in range(y.shape[0]):
            if not np.isfinite(y[j]):
                for m in range(y.shape[0]):
                    y[m] = backup[m]
                work[0] = backup[y.shape[0]]
                return NONFINITE, i
    return 0, k


def _advance_entry(kind: int):
    def advance(k, t0, h, y, work, P, n, cp, z, backup, ws):
        return _advance_held(kind, k, t0, h, y, work, P, n, cp, z, backup, ws)

    return njit(cache=True)(variant(advance, f"advance_{kind}"))


_ADVANCE: dict = {}  # kind name -> the compiled advance, built on first use (the held kind registers later)


def advance_for(kind: str = HELD_KIND):
    """The compiled advance of the plant under held inputs, built on first use.

    Its signature is ``advance(k, t0, h, y, work, P, n, cp, z, backup, ws) -> (status, i)``: ``k`` RKMK4 steps
    of ``h`` (s) from time ``t0`` of the flat state ``y`` and the work ``work[0]`` (J), in place, under the law
    of ``kind`` with parameters ``cp`` evaluated at every stage (the held kind: thrust ``cp[0]`` (N, along
    ``-R e3``) and body moment ``cp[1:4]`` (N m)); ``P`` the packed model, ``z`` an empty array, ``backup``
    ``y.size + 1`` floats of scratch, ``ws`` a :class:`~cablequad.simulation.integrators.Workspace` for no
    controller states. ``status`` is 0, or :data:`NONFINITE` when step ``i`` gave NaN/inf: ``y`` and ``work``
    are then left as they were before it, or ``CABLE_SLACK`` when a stage of step ``i`` found a rod in compression
    under the workspace's ``on_slack = "stop"`` (``y`` is the state at its start); under ``"continue"`` the slack
    intervals are logged into ``ws``.

    Parameters
    ----------
    kind : str, optional
        The name of a kind whose law needs no internal states: :data:`HELD_KIND` (held ``f, M``) or
        ``"rotor_input"`` (held rotor commands through the motor lag).

    Returns
    -------
    callable
        The compiled function.
    """
    if kind not in _ADVANCE:
        _ADVANCE[kind] = _advance_entry(kind_by_name(kind).code)
    return _ADVANCE[kind]


def steps_in(dt: float, h: float) -> int:
    """The number of RKMK4 steps of ``h`` (s) in ``dt`` (s).

    Parameters
    ----------
    dt : float
        A duration (s), a positive whole number of steps.
    h : float
        The step (s).

    Returns
    -------
    int
        ``dt / h``.

    Raises
    ------
    ValueError
        If ``dt`` is not a positive whole number of steps (to a relative ``1e-9``, which forgives the round-off of
        decimal times).
    """
    k = int(round(dt / h))
    if k < 1 or abs(k * h - dt) > 1e-9 * dt:
        raise ValueError(f"dt = {dt!r} s is not a positive whole number of steps of {h!r} s")
    return k


def _view(y: np.ndarray, n: int) -> State:
    """A :class:`State` of read-only views into one copy of ``y`` (no per-field copies: cheap enough per step)."""
    c = y.copy()
    c.setflags(write=False)
    wb = LINKS_START + 3 * n
    state = object.__new__(State)
    for name, part in (("x", c[X_AT:V_AT]), ("v", c[V_AT:R_AT]), ("R", c[R_AT:OMEGA_AT].reshape(3, 3)),
                       ("Omega", c[OMEGA_AT:LINKS_START]), ("q", c[LINKS_START:wb].reshape(n, 3)),
                       ("omega", c[wb:].reshape(n, 3))):
        object.__setattr__(state, name, part)
    return state


class Simulator:
    """Step a scenario's plant from Python: inputs held over each call, the compiled RKMK4 in between.

    Parameters
    ----------
    scenario : cablequad.scenario.Scenario
        Its model (``params``), initial state (``initial``) and integrator step (``simulation.step``, s) are
        used; its controller is not.
    rotors : cablequad.simulation.rotors.Rotors, optional
        The rotor set of :meth:`step_rotors`; default the paper's (``Rotors()``).

    Notes
    -----
    A step that makes the state NaN/inf raises :class:`FloatingPointError` with the time at which it happened;
    the simulator then keeps the last finite state and its time, and refuses to step until :meth:`reset`. Under
    the scenario's ``simulation.on_slack = "stop"`` a rod in compression raises :class:`CableSlackError` (a
    :class:`FloatingPointError`) in the same way, the state being the one at the start of the RKMK4 step that
    found it; under ``"continue"`` the steps go on and :meth:`trajectory` records the slack intervals.

    Examples
    --------
    >>> import cablequad
    >>> sim = cablequad.Simulator(cablequad.load_scenario("scenarios/single_pendulum.toml"))
    >>> state = sim.reset()
    >>> state = sim.step(sim.params.hover_thrust, (0.0, 0.0, 0.0), 0.01)
    >>> round(sim.t, 9)
    0.01
    """

    def __init__(self, scenario, rotors: Rotors | None = None):
        self._setup(scenario.params, scenario.initial, scenario.simulation.step, scenario.simulation.on_slack, rotors)

    @classmethod
    def of(cls, params: Params, initial: State, step: float = 1e-3, on_slack: str = "stop", *,
           rotors: Rotors | None = None) -> Simulator:
        """A simulator of a model without a scenario.

        Parameters
        ----------
        params : Params
            The model (masses, lengths, disturbances; e3 points down).
        initial : State
            The state :meth:`reset` returns to by default.
        step : float, optional
            The RKMK4 step (s).
        on_slack : {"stop", "continue"}, optional
            What a rod in compression does: raise :class:`CableSlackError`, or go on and be logged.
        rotors : Rotors, optional
            The rotor set of :meth:`step_rotors`; default the paper's.

        Returns
        -------
        Simulator
            Reset to ``initial`` at ``t = 0``.
        """
        sim = cls.__new__(cls)
        sim._setup(params, initial, step, on_slack, rotors)
        return sim

    def _setup(self, params: Params, initial: State, step: float, on_slack: str, rotors: Rotors | None = None) -> None:
        if initial.n != params.n:
            raise ValueError(f"initial state has {initial.n} links, parameters {params.n}")
        if not step > 0:
            raise ValueError(f"the step must be > 0 s, got {step!r}")
        self.params, self.initial, self.h = params, initial, float(step)
        self._n = params.n
        self._wind_steps = _WIND_STEPS
        self._P = pack_for_run(params, self.h, self._wind_steps)
        self._on_slack = on_slack
        self._ws = make_workspace(params.n, 0, 0, on_slack)
        self._z = np.zeros(0)
        self._cp = np.zeros(4)  # the held inputs [f, M (3)]
        self._y = initial.pack()
        self._backup = np.empty(self._y.size + 1)
        self._work = np.zeros(1)
        self._advance = advance_for()
        self.rotors = Rotors() if rotors is None else rotors
        self._rcp = self.rotors.make_cp()  # the rotor law's [tau, t_0, T_cmd, T_0, B]
        self._wrench = np.empty(4)  # the wrench the rotors produce at the last command's time
        self._law = (self._advance, self._cp)  # the advance and parameters of the held inputs
        self.reset()

    def reset(self, state: State | None = None) -> State:
        """Start again at ``t = 0`` from ``state`` (default: the initial state); the recorded steps are cleared.

        Parameters
        ----------
        state : State, optional
            The state to start from; its number of links must be the model's.

        Returns
        -------
        State
            The state at ``t = 0``.

        Raises
        ------
        ValueError
            If ``state`` has another number of links.
        """
        state = self.initial if state is None else state
        if state.n != self._n:
            raise ValueError(f"state has {state.n} links, the model {self._n}")
        self._y[:] = state.pack()
        self._ws = make_workspace(self._n, 0, 0, self._on_slack)  # no flags or open intervals carried over
        self._slack = SlackIntervals()
        self._work[0] = 0.0
        self._rotors_on = False  # whether the rotors hold a command (the next one continues their lag)
        self._k = 0  # integrator steps done since t = 0
        self._stopped, self._reason, self._t_slack = "", TerminationReason.COMPLETED, float("nan")
        self._rows = np.full((64, self._y.size + _EXTRA), np.nan)
        self._steps_at = np.zeros(64, dtype=np.int64)
        self._count = 0
        self._record()
        self._state = _view(self._y, self._n)
        return self._state

    @property
    def t(self) -> float:
        """The simulated time (s).

        Returns
        -------
        float
            Steps done since the last :meth:`reset`, times the step.
        """
        return self._k * self.h

    @property
    def state(self) -> State:
        """The current state.

        Returns
        -------
        State
            Read-only arrays (SI units, frames of :class:`~cablequad.model.state.State`).
        """
        return self._state

    def steps_in(self, dt: float) -> int:
        """The number of RKMK4 steps in ``dt``.

        Parameters
        ----------
        dt : float
            A duration (s), a whole number of steps.

        Returns
        -------
        int
            ``dt / step``.

        Raises
        ------
        ValueError
            If ``dt`` is not a positive whole number of steps (to a relative ``1e-9``, which forgives the
            round-off of decimal times).
        """
        return steps_in(dt, self.h)

    def step(self, f: float, M, dt: float) -> State:
        """Hold thrust ``f`` and moment ``M`` over ``dt`` and return the state at ``t + dt``.

        Parameters
        ----------
        f : float
            Thrust magnitude (N), along ``-R e3`` as the body turns (``eqn:xddot``).
        M : array_like, shape (3,)
            Body moment (N m, body frame, ``eqn:Wdot``).
        dt : float
            How long to hold them (s): a whole number of the scenario's steps.

        Returns
        -------
        State
            The state at the new :attr:`t`.

        Raises
        ------
        ValueError
            If ``dt`` is not a whole number of steps.
        FloatingPointError
            If the state became NaN/inf (the message gives the time); the simulator keeps the last finite
            state, and every later call raises until :meth:`reset`.
        """
        k = self.steps_in(dt)
        self._hold(f, M)
        return self._advance_by(k)

    def step_rotors(self, T, dt: float) -> State:
        """Command rotor thrusts ``T`` over ``dt`` and return the state at ``t + dt``.

        The command is clipped to the rotor limits and held; each rotor's thrust follows it through the motor
        lag ``tau dT/dt = T_cmd - T`` from its thrust at :attr:`t`, in closed form at every RKMK4 stage, and the
        wrench ``[f; M] = B T`` of the produced thrusts drives the plant (:mod:`cablequad.simulation.rotors`). The
        first command after :meth:`reset` or :meth:`step` starts the rotors at it. The trajectory records the
        produced ``f`` and ``M`` at each sample.

        Parameters
        ----------
        T : array_like, shape (4,)
            Commanded thrusts of rotors 1..4 (N; on +b1, +b2, -b1, -b2, along ``-b3``).
        dt : float
            How long to hold the command (s): a whole number of the scenario's steps.

        Returns
        -------
        State
            The state at ``t + dt``.

        Raises
        ------
        ValueError, FloatingPointError
            As :meth:`step`: ``dt`` not a whole number of steps; a non-finite state.
        """
        k = self.steps_in(dt)
        self._hold_rotors(T)
        return self._advance_by(k)

    def _hold(self, f: float, M) -> None:
        """Hold ``(f, M)`` from now on: the inputs of the last recorded sample."""
        if self._stopped:
            raise FloatingPointError(f"{self._stopped}; reset() first")
        self._cp[0] = f
        self._cp[1:4] = M
        self._rotors_on = False
        self._law = (self._advance, self._cp)
        self._rows[self._count - 1, -7:] = self._inputs(f, self._cp[1:4])

    def _hold_rotors(self, T) -> None:
        """Command rotor thrusts ``T`` from now on (a command equal to the held one continues it); the last
        recorded sample's inputs are the wrench the rotors produce at its time."""
        if self._stopped:
            raise FloatingPointError(f"{self._stopped}; reset() first")
        w = self._wrench
        command_into(self._rcp, np.asarray(T, dtype=float), self.t, not self._rotors_on, self.rotors.thrust_min,
                     self.rotors.thrust_max, w)
        self._rotors_on = True
        self._law = (advance_for(ROTOR_INPUT.name), self._rcp)
        self._rows[self._count - 1, -7:] = self._inputs(w[0], w[1:])

    def _advance_by(self, k: int) -> State:
        """``k`` steps under the held inputs, then record the new state."""
        if self.params.wind.turbulence is not None and self._k + k > self._wind_steps:
            self._wind_steps = max(2 * self._wind_steps, self._k + k)
            self._P = pack_for_run(self.params, self.h, self._wind_steps)
        self._ws = self._slack.room(self._ws, k)
        advance, cp = self._law
        status, done = advance(k, self._k * self.h, self.h, self._y, self._work, self._P, self._n, cp, self._z,
                               self._backup, self._ws)
        self._slack.drain(self._ws)
        self._k += done
        self._state = _view(self._y, self._n)
        if status == CABLE_SLACK:
            self._stopped, self._t_slack = slack_stop(self._ws)
            self._reason = TerminationReason.CABLE_SLACK
            raise CableSlackError(self._stopped)
        if status != 0:
            self._stopped = f"non-finite state at t = {self.t + self.h:.6g} s"
            self._reason = TerminationReason.NONFINITE_STATE
            raise FloatingPointError(self._stopped)
        self._record()
        return self._state

    def _inputs(self, f: float, M) -> np.ndarray:
        """``[f, -f R e3 (3), M (3)]`` at the current attitude."""
        return np.concatenate([[f], -f * self._y[R_AT + 2:OMEGA_AT:3], M])

    def _record(self) -> None:
        if self._count == self._rows.shape[0]:
            self._rows = np.concatenate([self._rows, np.full_like(self._rows, np.nan)])
            self._steps_at = np.concatenate([self._steps_at, np.zeros_like(self._steps_at)])
        row = self._rows[self._count]
        row[:self._y.size] = self._y
        row[self._y.size] = self._work[0]
        self._steps_at[self._count] = self._k
        self._count += 1

    def trajectory(self) -> Trajectory:
        """The states after every :meth:`step` since the last :meth:`reset`, as a :class:`Trajectory`.

        Sample ``i`` holds the inputs applied from it to sample ``i + 1`` (the last one's are NaN: not yet
        applied); the force ``u`` is ``-f R e3`` at the sample.

        Returns
        -------
        Trajectory
            A copy; its termination is ``cable_slack`` or ``nonfinite_state`` when a step failed, else
            ``completed``; its ``tension`` is the dynamics' solve at each recorded state under the inputs held from
            it (NaN for the last); under ``on_slack = "continue"`` ``extra["slack_intervals"]`` has the intervals
            so far (an open one ending at :attr:`t`).
        """
        N, ny = self._count, self._y.size
        rows = self._rows[:N]
        Y, U = rows[:, :ny].copy(), rows[:, ny + 2:ny + 5].copy()
        t = self._steps_at[:N] * self.h
        extra = wind_record(self.params, self._P, t)
        tension = np.empty((N, self._n))
        W = extra.get("wind")
        tensions_into(Y, U, self._P, self._n, tension, *(() if W is None else (W,)))  # with the drag in that wind
        out = Samples(y=Y, z=np.zeros((N, 0)), work=rows[:, ny].copy(), f=rows[:, ny + 1].copy(), u=U,
                      M=rows[:, ny + 5:].copy(), diag=np.full((N, DIAG_SIZE), np.nan), tension=tension)
        reason = self._reason if self._stopped else TerminationReason.COMPLETED
        if self._on_slack == "continue":
            extra["slack_intervals"] = self._slack.close(self._ws, self.t)  # leaves the log as it was
        traj = out.trajectory(N, self.h, self._n, termination=reason, message=self._stopped, t_end=self.t,
                              params=self.params, extra=extra)
        return dataclasses.replace(traj, t=t)  # the calls' dt may differ: their own times


def run_sampled(params: Params, initial: State, law, *, rate: float, n_steps: int, step: float,
                steps_per_output: int, on_slack: str = "stop", rotors: Rotors | None = None) -> Trajectory:
    """The batch run of a law written in Python, sampled at ``rate`` with zero-order hold (a Python loop).

    At every sample ``t`` the law gives ``(f, M)``, held over ``1 / rate`` by :meth:`Simulator.step` (thrust
    magnitude ``f`` in N along ``-R e3``, body moment ``M`` in N m); states are recorded every
    ``steps_per_output`` steps. With ``rotors`` the law gives the four rotor thrusts instead, commanded to that rotor
    set by :meth:`Simulator.step_rotors`.

    Parameters
    ----------
    params : Params
        The model to fly (e3 down).
    initial : State
        The state at ``t = 0``.
    law : object
        ``law.start(state) -> (f, M)`` for the first sample (its failures are the caller's to report) and
        ``law(t, state) -> (f, M)`` for the next ones (e.g. :class:`cablequad.control.python.PythonLaw`); with
        ``rotors``, the four rotor thrusts (N) instead of ``(f, M)``.
    rate : float
        Sample rate (Hz); ``1 / rate`` is a whole number of steps.
    n_steps : int
        Integrator steps in the run, a multiple of ``steps_per_output``.
    step : float
        Integrator step (s).
    steps_per_output : int
        Steps between recorded samples.
    on_slack : {"stop", "continue"}, optional
        A rod in compression stops the run (``cable_slack``, at the RKMK4 stage that found it) or is logged
        (``extra["slack_intervals"]``), as in :func:`~cablequad.simulation.loop.run`.
    rotors : Rotors, optional
        The rotor set of a law that returns rotor thrusts; None: it returns ``(f, M)``.

    Returns
    -------
    Trajectory
        The samples; a law that raises stops the run (``controller_error``, with its message and time), a
        non-finite state or a compressed rod too (``nonfinite_state``, ``cable_slack``): what was computed up to
        there is kept, the state at the stop included when it falls on an output time.

    Raises
    ------
    ValueError
        If the sample period is not a whole number of steps.
    """
    sim = Simulator.of(params, initial, step, on_slack, rotors=rotors)
    hold = sim._hold_rotors if rotors is not None else (lambda u: sim._hold(*u))
    try:
        every = sim.steps_in(1.0 / rate)
    except ValueError:
        raise ValueError("the control period must be a multiple of the integrator step") from None
    t0 = time.perf_counter()
    u = law.start(sim.state)
    reason, msg = TerminationReason.COMPLETED, ""
    k, failed = 0, False
    try:
        while True:
            if k % every == 0 and k:
                try:
                    u = law(sim.t, sim.state)
                except Exception as exc:  # noqa: BLE001  (the user's code may raise anything: the run reports it)
                    text = exception_line(exc)
                    reason, msg = TerminationReason.CONTROLLER_ERROR, f"{text} at t = {sim.t:.6g} s"
                    failed = True  # the sample at sim.t has no inputs: it is not kept (as in the compiled loop)
                    break
            hold(u)
            if k == n_steps:
                break
            k_next = min((k // every + 1) * every, (k // steps_per_output + 1) * steps_per_output, n_steps)
            sim._advance_by(k_next - k)
            k = k_next
    except CableSlackError as exc:
        reason, msg = TerminationReason.CABLE_SLACK, str(exc)
    except FloatingPointError as exc:
        reason, msg = TerminationReason.NONFINITE_STATE, str(exc)
    except KeyboardInterrupt:
        reason, msg = TerminationReason.INTERRUPTED, f"interrupted at t = {sim.t:.6g} s"
    wall = time.perf_counter() - t0
    traj = sim.trajectory()
    rows = len(traj) - 1 if failed else len(traj)
    keep = np.flatnonzero(sim._steps_at[:rows] % steps_per_output == 0)
    pick = {name: getattr(traj, name)[keep] for name in ("t", "x", "v", "R", "Omega", "q", "omega", "f", "M", "u",
                                                         "z", "work", "diag", "tension")}
    t_end = sim.t + (step if reason is TerminationReason.NONFINITE_STATE else 0.0)
    if reason is TerminationReason.CABLE_SLACK:
        t_end = sim._t_slack
    extra = {k: v if k == "slack_intervals" else v[keep] for k, v in traj.extra.items()}  # per sample: the wind
    return dataclasses.replace(traj, **pick, termination=reason, message=msg, t_end=t_end, wall_time=wall,
                               extra=extra)
