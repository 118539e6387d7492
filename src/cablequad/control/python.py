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

Not yet: the four rotor thrusts as a return form, and a ``[reference]`` (this kind refuses one).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Literal

import numpy as np
from numba import njit
from pydantic import Field

from ..errors import ScenarioError
from ..schema import Positive, setting
from ..simulation.kinds import FIRST_LAW_STATUS, KindRecord, register_kind
from ..userobjects import load_object
from .base import ControllerConfig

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

    def python_law(self, params, base_dir: Path | None = None) -> PythonLaw:
        """The user's controller, loaded and constructed for one run.

        Parameters
        ----------
        params : cablequad.model.params.Params
            The model, passed to the constructor.
        base_dir : pathlib.Path or None, optional
            The folder of the scenario file, against which a relative ``object`` file is found.

        Returns
        -------
        PythonLaw
            The constructed object behind the checks of the module docstring.

        Raises
        ------
        ScenarioError
            ``controller.object: ...`` when the object cannot be loaded or constructed.
        """
        return PythonLaw(self, params, base_dir)


def _one_line(exc: BaseException) -> str:
    return " ".join(f"{type(exc).__name__}: {exc}".split())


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
                         f"{type(out).__name__} {_short(out)}")
    if not (np.isfinite(f) and np.all(np.isfinite(M))):
        raise ValueError(f"returned a non-finite input: f = {f!r}, M = {M.tolist()}")
    return f, M


def _short(value) -> str:
    text = " ".join(repr(value).split())
    return text if len(text) <= 80 else text[:77] + "..."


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

    Raises
    ------
    ScenarioError
        ``controller.object: ...`` when the object is missing, not callable, or its construction fails.
    """

    def __init__(self, config: PythonController, params, base_dir: Path | None):
        factory = load_object(config.object, base_dir, FIELD)
        if not callable(factory):
            raise ScenarioError(FIELD, f"{config.object!r} is not callable (expected a class or a factory called "
                                "(params, **options))")
        try:
            self.controller = factory(params, **config.options)
        except Exception as exc:  # noqa: BLE001  (the user's code may raise anything; reported in one line)
            raise ScenarioError(FIELD, f"{config.object}(params, **options) raised {_one_line(exc)}") from None
        if not callable(self.controller):
            raise ScenarioError(FIELD, f"{config.object}(params, **options) made a {type(self.controller).__name__}, "
                                "which is not callable as (t, state)")
        self.spec = config.object

    def start(self, state) -> tuple[float, np.ndarray]:
        """Reset the object (if it has ``reset``) and make the first call, at ``t = 0`` on ``state``.

        Parameters
        ----------
        state : cablequad.model.state.State
            The initial state.

        Returns
        -------
        tuple of (float, ndarray)
            ``f`` (N) and ``M`` (N m, body frame) for the first sample.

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
            raise ScenarioError(FIELD, f"{where} raised {_one_line(exc)}") from None
        try:
            return _inputs(out)
        except ValueError as exc:
            raise ScenarioError(FIELD, f"{where}: {exc}") from None

    def __call__(self, t: float, state) -> tuple[float, np.ndarray]:
        """The object's inputs at ``t``, checked.

        Parameters
        ----------
        t : float
            Time (s).
        state : cablequad.model.state.State
            The state at ``t``.

        Returns
        -------
        tuple of (float, ndarray)
            ``f`` (N) and ``M`` (N m, body frame).

        Raises
        ------
        ValueError
            If the object returns something other than ``(f, M)`` or a non-finite value; whatever the object
            raises passes through.
        """
        return _inputs(self.controller(t, state))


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
