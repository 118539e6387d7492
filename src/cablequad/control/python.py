"""A controller written in Python: ``[controller] kind = "python"``, sampled with zero-order hold.

The contract (issue 12)::

    [controller]
    kind = "python"
    object = "my_controller.py:MyController"   # a file relative to the scenario file, or "package.module:Name"
    rate = 500                                 # Hz, required: zero-order hold
    [controller.options]                       # keyword arguments of the constructor
    k_x = 6.0

``MyController(params, **options)`` is constructed once per run (``params``: :class:`~cablequad.model.params.Params`);
its optional ``reset(state)`` is called at the start; then ``__call__(t, state)`` every ``1 / rate`` s returns
``(f, M)``: the thrust magnitude ``f`` (N, along ``-R e3``, ``eqn:xddot``) and the body moment ``M`` (3 numbers,
N m, body frame, ``eqn:Wdot``). ``state`` is a :class:`~cablequad.model.state.State` (read-only arrays ``x, v``
(m, m/s, inertial, e3 down), ``R`` (body to inertial), ``Omega`` (rad/s, body), ``q, omega`` (n x 3, inertial)).
Between samples ``f`` is held as a magnitude (its direction turns with the body, as a rotor's thrust does) and
``M`` in the body frame, and the plant is the compiled RKMK4 at ``simulation.step``
(:class:`~cablequad.simulation.stepper.Simulator`).

Checks. The object is loaded, constructed, reset and called once at ``t = 0`` on the initial state when the run
starts (that first call is the run's first sample): any failure there (missing file or name, not callable, the
constructor or the call raising, a return that is not ``(f, M)``, NaN or inf) is a
:class:`~cablequad.errors.ScenarioError` naming ``controller.object`` (exit 2 from the command line). A later call
that raises, or returns a bad or non-finite input, stops the run: reason ``controller_error``, the message
``<exception> at t = <t> s``, and every sample computed so far kept (exit 1).

A reference. When the scenario has a ``[reference]`` (or :func:`~cablequad.simulation.loop.run` is given one), the
constructor is also passed the keyword ``reference``: the path bound to the chain, a
:class:`cablequad.flatness.Reference`, whose :meth:`~cablequad.flatness.Reference.at` gives at one time ``t`` the
whole flat state ``x_d, v_d, R_d, Omega_d, q_d, omega_d`` and inputs ``f_d, M_d`` (``eqn:xddot``, ``eqn:Wdot``)
and :meth:`~cablequad.flatness.Reference.payload_at` the payload's position, velocity and acceleration. A
constructor that takes neither ``reference`` nor ``**kwargs`` is refused (``controller.object``), and so is an
option named ``reference`` (``controller.options``). The path is checked feasible over the run on the
disturbance-free model, as for the compiled tracking kinds (no slack link, a positive thrust:
:func:`~cablequad.control.tracking.feedforward_table`, a one-line ``reference`` error), and the trajectory records
``payload_desired``, ``x_desired`` (the flat quadrotor position) and ``settle_time`` as theirs do
(:func:`~cablequad.control.tracking.desired_outputs`), so that ``summary.json``'s ``tracking`` block and the plots
have them.

Rotor thrusts, the second return form. With ``output = "rotors"`` ``__call__`` (and the first call) returns the four
rotor thrusts ``T`` (N, rotors 1..4 of :mod:`cablequad.simulation.rotors`: on +b1, +b2, -b1, -b2), commanded to the
rotor set of ``[controller.rotors]`` (the experiment's ``[rotors]`` keys ``arm, c_tf, thrust_min, thrust_max, tau``,
the paper's values by default): each command is clipped to ``[thrust_min, thrust_max]`` and held, the produced
thrusts follow it through the first-order motor lag evaluated exactly at every RKMK4 stage (the ``rotor_input``
kind's law), and the wrench ``[f; M] = B T`` they produce drives the plant
(:meth:`~cablequad.simulation.stepper.Simulator.step_rotors`). The rotors start at the first command (no spin-up).
The trajectory records the produced ``f`` and ``M``. A return that is not 4 finite numbers is refused as above.
"""

from __future__ import annotations

import inspect
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numba import njit
from pydantic import Field, model_validator

from ..errors import ScenarioError, exception_line
from ..schema import Positive, fail, quote, setting
from ..simulation.kinds import FIRST_LAW_STATUS, Horizon, KindRecord, register_kind
from ..simulation.rotors import RotorsTable
from ..userobjects import load_object
from .base import ControllerConfig
from .tracking import desired_outputs, feedforward_table, nominal

FIELD = "controller.object"  # the key every problem with the user's object is reported under
NOT_COMPILED = FIRST_LAW_STATUS  # the status of the placeholder law (a Python law has no compiled form)


class PythonController(ControllerConfig):
    """``[controller]`` with ``kind = "python"``: a controller object written in Python, sampled at ``rate``.

    Its subtable ``[controller.options]`` (any keys) holds the keyword arguments of the constructor; see
    :mod:`cablequad.control.python` for the contract of the object.
    """

    kind: Literal["python"] = setting("python", doc="the controller", title="controller kind")
    object: str = setting(doc="the controller class or factory, called (params, **options): 'file.py:Name' "
                          "(relative to the scenario file) or 'package.module:Name'")
    rate: Positive = setting(unit="Hz", doc="sample rate: its output is held (zero-order hold) for 1/rate")
    options: dict[str, Any] = Field(default_factory=dict, description="keyword arguments of the constructor")
    output: Literal["wrench", "rotors"] = setting("wrench", doc="what the object returns: 'wrench' (f, M), or "
                                                  "'rotors' the four rotor thrusts (N) through [controller.rotors]")
    rotors: RotorsTable = setting(RotorsTable(), doc="the rotor set of output = 'rotors' (allocation, limits, motor "
                                  "lag; the paper's by default)")

    @model_validator(mode="after")
    def _rotors_need_rotor_output(self) -> PythonController:
        if self.output != "rotors" and self.rotors != RotorsTable():  # (the defaults: a dumped table reloads)
            raise fail("is the rotor set of output = 'rotors' (output is 'wrench')", at=("rotors",))
        return self

    def python_law(self, params, base_dir: Path | None = None, horizon: Horizon | None = None) -> PythonLaw:
        """The user's controller, loaded and constructed for one run.

        Parameters
        ----------
        params : cablequad.model.params.Params
            The model, passed to the constructor.
        base_dir : pathlib.Path or None, optional
            The folder of the scenario file, against which a relative ``object`` file is found.
        horizon : cablequad.simulation.kinds.Horizon or None, optional
            The run's duration and its bound reference (passed to the constructor as ``reference``), if any.

        Returns
        -------
        PythonLaw
            The constructed object behind the checks of the module docstring.

        Raises
        ------
        ScenarioError
            ``controller.object: ...`` when the object cannot be loaded or constructed; ``reference: ...`` when the
            reference is infeasible (module docstring).
        """
        return PythonLaw(self, params, base_dir, horizon)


def _inputs(out) -> tuple[float, np.ndarray]:
    """``(f, M)`` checked: a finite number and 3 finite numbers; ValueError with the reason otherwise."""
    try:
        f_raw, M_raw = out
        M = np.asarray(M_raw, dtype=float)
        f = float(np.asarray(f_raw, dtype=float).item()) if np.ndim(f_raw) == 0 else None
    except (TypeError, ValueError):
        f, M = None, np.zeros(0)
    if f is None or M.shape != (3,):
        raise ValueError(f"must return (f, M), the thrust (N) and the body moment (3 numbers, N m); got "
                         f"{type(out).__name__} {quote(out)}")
    if not (np.isfinite(f) and np.all(np.isfinite(M))):
        raise ValueError(f"returned a non-finite input: f = {f!r}, M = {M.tolist()}")
    return f, M


def _thrusts(out) -> np.ndarray:
    """The four rotor thrusts checked finite; ValueError with the reason otherwise."""
    try:
        T = np.array(out, dtype=float)
    except (TypeError, ValueError):
        T = np.zeros(0)
    if T.shape != (4,):
        raise ValueError(f"must return the four rotor thrusts (N), output = 'rotors'; got {type(out).__name__} "
                         f"{quote(out)}")
    if not np.all(np.isfinite(T)):
        raise ValueError(f"returned a non-finite rotor thrust: {T.tolist()}")
    return T


def _takes(factory, name: str) -> bool:
    """Whether ``factory`` accepts the keyword ``name`` (a named parameter or ``**kwargs``); True when its
    signature cannot be read (the call then tells)."""
    try:
        parameters = inspect.signature(factory).parameters.values()
    except (TypeError, ValueError):
        return True
    return any(p.kind is p.VAR_KEYWORD or (p.name == name and p.kind is not p.POSITIONAL_ONLY) for p in parameters)


class PythonLaw:
    """One run's controller object, with the checks of :mod:`cablequad.control.python`.

    Parameters
    ----------
    config : PythonController
        The configuration (``object``, ``options``).
    params : cablequad.model.params.Params
        The model, passed to the constructor.
    base_dir : pathlib.Path or None
        The folder a relative ``object`` file is found in (None: the working directory).
    horizon : cablequad.simulation.kinds.Horizon or None, optional
        The run's duration and reference; with a reference the constructor gets ``reference=``.

    Raises
    ------
    ScenarioError
        ``controller.object: ...`` when the object is missing, not callable, or its construction fails (also when
        a reference is given and the constructor does not take it); ``controller.options: ...`` for an option
        named ``reference`` next to a reference; ``reference: ...`` for an infeasible reference.
    """

    def __init__(self, config: PythonController, params, base_dir: Path | None, horizon: Horizon | None = None):
        factory = load_object(config.object, base_dir, FIELD)
        if not callable(factory):
            raise ScenarioError(FIELD, f"{config.object!r} is not callable (expected a class or a factory called "
                                "(params, **options))")
        self.reference = None if horizon is None else horizon.reference
        self._design = nominal(params)
        options = dict(config.options)
        if horizon is not None and self.reference is not None:
            if "reference" in options:
                raise ScenarioError("controller.options", "'reference' is the scenario's [reference], passed by "
                                    "cablequad: rename this option")
            if not _takes(factory, "reference"):
                raise ScenarioError(FIELD, f"{config.object}(params, **options) does not take the keyword "
                                    "'reference', which a scenario with a [reference] passes (the bound path, "
                                    "cablequad.flatness.Reference)")
            # The feasibility of the path on the law's sample times (a slack link, no thrust), as the compiled
            # tracking kinds check theirs; feedforward=False: no table of the flat state is kept.
            feedforward_table(self._design, self.reference, horizon.duration, 1.0 / config.rate,
                              feedforward=False)
            options["reference"] = self.reference
        try:
            self.controller = factory(params, **options)
        except Exception as exc:  # noqa: BLE001  (the user's code may raise anything; reported in one line)
            raise ScenarioError(FIELD, f"{config.object}(params, **options) raised {exception_line(exc)}") from None
        if not callable(self.controller):
            raise ScenarioError(FIELD, f"{config.object}(params, **options) made a {type(self.controller).__name__}, "
                                "which is not callable as (t, state)")
        self.spec = config.object
        #: The rotor set of ``output = "rotors"`` (:class:`~cablequad.simulation.rotors.Rotors`), else None.
        self.rotors = config.rotors.build() if config.output == "rotors" else None
        self._check = _inputs if self.rotors is None else _thrusts

    def outputs(self, t) -> dict:
        """What the run records of the reference at the sample times ``t`` (empty without one).

        Parameters
        ----------
        t : ndarray, shape (N,)
            Sample times (s).

        Returns
        -------
        dict
            ``payload_desired`` (N, 3), ``x_desired`` (N, 3) (m, inertial) and ``settle_time`` (s) of
            :func:`~cablequad.control.tracking.desired_outputs` on the disturbance-free model, or ``{}``.
        """
        return {} if self.reference is None else desired_outputs(self._design, self.reference, t)

    def start(self, state):
        """Reset the object (if it has ``reset``) and make the first call, at ``t = 0`` on ``state``.

        Parameters
        ----------
        state : cablequad.model.state.State
            The initial state.

        Returns
        -------
        tuple of (float, ndarray) or ndarray
            ``f`` (N) and ``M`` (N m, body frame) for the first sample; with ``output = "rotors"`` the four rotor
            thrusts (N, shape (4,)).

        Raises
        ------
        ScenarioError
            ``controller.object: ...`` when ``reset`` or the call raises, or the call returns a bad input.
        """
        where = f"{self.spec} at t = 0 on the initial state"
        try:
            reset = getattr(self.controller, "reset", None)
            if callable(reset):
                reset(state)
            out = self.controller(0.0, state)
        except Exception as exc:  # noqa: BLE001  (the user's code may raise anything; reported in one line)
            raise ScenarioError(FIELD, f"{where} raised {exception_line(exc)}") from None
        try:
            return self._check(out)
        except ValueError as exc:
            raise ScenarioError(FIELD, f"{where}: {exc}") from None

    def __call__(self, t: float, state):
        """The object's inputs at ``t``, checked.

        Parameters
        ----------
        t : float
            Time (s).
        state : cablequad.model.state.State
            The state at ``t``.

        Returns
        -------
        tuple of (float, ndarray) or ndarray
            ``f`` (N) and ``M`` (N m, body frame), or with ``output = "rotors"`` the four rotor thrusts (N).

        Raises
        ------
        ValueError
            If the object returns something other than its output form or a non-finite value; whatever the object
            raises passes through.
        """
        return self._check(self.controller(t, state))


@njit(cache=True)
def python_placeholder_law(cp, t, y, z, P, n, zdot, Fth, M, diag, ws):
    """The record's compiled law: a Python controller has none, so it only reports :data:`NOT_COMPILED`."""
    return NOT_COMPILED, np.nan


def compile_python(config, params, horizon=None):
    raise ScenarioError("controller.kind", "'python' runs in the Python loop of cablequad simulate / cablequad.run "
                        "only (a compiled loop cannot call it)")


PYTHON = register_kind(KindRecord(name="python", code=8, law=python_placeholder_law, config=PythonController,
                                  compile=compile_python,
                                  status_messages={NOT_COMPILED: "a Python controller has no compiled law"}))
