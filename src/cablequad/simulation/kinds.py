"""The registry of input laws ("kinds"): one record per kind, from which the simulator derives everything else.

A kind is a law that gives the plant its inputs at every integrator stage or sample: a controller
(:mod:`cablequad.control`) or an actuator model (:mod:`cablequad.simulation.rotors`). Each kind's module defines its
law and registers one :class:`KindRecord` next to it (:func:`register_kind`): its name, its fixed integer code, the
compiled law, its configuration class and compile function, the text of its status codes and where it keeps its
position set point. The simulation loop (one compiled loop per kind, :func:`cablequad.simulation.loop.steps_for`),
:func:`compile_controller`, the experiment's moving set point and the scenario's list of kinds all read the records,
so that a new kind is one module with one record and no edit anywhere else.

The law (``KindRecord.law``) is compiled (``njit``) and has the call signature of :func:`control_law` less the kind:

    law(cp, t, y, z, P, n, zdot, Fth, M, diag, ws) -> (status, f)

with ``cp`` the flat parameters the compile function packed, time ``t`` (s), the plant state ``y`` (layout of
:mod:`cablequad.model.state`), the law's internal states ``z`` (integral terms), the packed model ``P``
(:func:`~cablequad.model.dynamics.fast.pack_params`), ``n`` links. It writes ``zdot = dz/dt``, the control force
``Fth`` on the quadrotor (N, inertial frame, e3 down: ``-f R e3`` for the full model ``eqn:xddot``, the fictitious
input ``u`` for the simplified model ``eqn:xddot_sim``), the body moment ``M`` (N m), the diagnostics ``diag``
(:data:`DIAG_LAYOUT`; a law leaves what it has no value for untouched, and callers start them at NaN), using the
scratch array ``ws`` (:attr:`CompiledController.workspace` floats); it returns a status (:data:`STATUS_OK` or a code
``>= FIRST_LAW_STATUS`` naming why it left its domain) and the thrust magnitude ``f`` (N). A law with other
arguments is registered through a small ``njit(inline="always")`` adapter, which costs nothing in compiled code.

Codes are fixed in the records (not counted at import): the compiled loops are cached on disk by code, so a code
must name the same law in every process.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np
from numba import types
from numba.core.errors import TypingError
from numba.extending import overload

from ..errors import ScenarioError

STATUS_OK = 0
FIRST_LAW_STATUS = 10  # status codes below this are the simulation loop's own (cablequad.simulation.loop)

# Controller diagnostics recorded with every sample (name, width); NaN where a law has no such quantity.
DIAG_LAYOUT = (("Psi", 1), ("e_R", 3), ("e_Omega", 3), ("Omega_c", 3), ("dOmega_c", 3), ("A", 3))
DIAG_SIZE = sum(w for _, w in DIAG_LAYOUT)
# Where each quantity starts in diag.
DIAG_PSI, DIAG_E_R, DIAG_E_OMEGA, DIAG_OMEGA_C, DIAG_DOMEGA_C, DIAG_A = (
    sum(w for _, w in DIAG_LAYOUT[:i]) for i in range(len(DIAG_LAYOUT)))


@dataclass(frozen=True)
class KindRecord:
    """Everything the simulator knows of one kind (see the module docstring).

    Parameters
    ----------
    name : str
        The configuration's ``kind`` (the scenario's ``controller.kind``).
    code : int
        The integer the compiled loops are built and cached for; fixed, unique.
    law : callable
        The compiled law, with the signature of the module docstring.
    config : type or None
        The configuration class (None for a kind no scenario configures, e.g. the rotors).
    compile : callable or None
        ``fn(config, params, horizon) -> CompiledController`` (None together with ``config``); ``horizon`` is a
        :class:`Horizon` or None.
    status_messages : dict
        Text for each status code ``>= FIRST_LAW_STATUS`` the law can return.
    setpoint : int or None
        Index in ``cp`` of the position set point ``x_d`` (3 floats, m, inertial frame), or None.
    tracks : bool
        Whether the law follows a payload reference (:attr:`Horizon.reference`); a kind that does not refuses one.
    needs_reference : bool
        Whether the law has nothing to do without a reference (it is refused without one).

    Raises
    ------
    ValueError
        If only one of ``config`` and ``compile`` is given, or a status code is below ``FIRST_LAW_STATUS``.
    """

    name: str
    code: int
    law: Callable
    config: type | None = None
    compile: Callable[[Any, Any, Any], "CompiledController"] | None = None
    status_messages: dict = field(default_factory=dict)
    setpoint: int | None = None
    tracks: bool = False
    needs_reference: bool = False

    def __post_init__(self):
        if (self.config is None) != (self.compile is None):
            raise ValueError(f"kind {self.name!r}: config and compile come together")
        low = [s for s in self.status_messages if s < FIRST_LAW_STATUS]
        if low:
            raise ValueError(f"kind {self.name!r}: status codes {low} are below FIRST_LAW_STATUS")

    def message(self, status: int) -> str:
        """The text of a status code the law returned.

        Parameters
        ----------
        status : int
            A status code of the law.

        Returns
        -------
        str
            The record's text, or a generic one for a code it does not name.
        """
        return self.status_messages.get(int(status), f"control law status {status}")


@dataclass(frozen=True)
class CompiledController:
    """A law ready for :func:`control_law`: its kind's code and what the compile function made of a configuration.

    Parameters
    ----------
    kind : int
        Integer kind code (:attr:`KindRecord.code`).
    cp : ndarray
        Flat float64 parameters of the law.
    z0 : ndarray, shape (nz,)
        Initial controller state (integral terms).
    rate_hz : float or None
        Sample rate (Hz) for zero-order hold, or None to evaluate at every integrator stage.
    simplified : bool
        True when the law drives the simplified model (the force ``u`` acts directly, ``eqn:xddot_sim``).
    workspace : int
        Floats of scratch space the law needs (allocated once per run, see :meth:`scratch`).
    outputs : callable or None
        ``outputs(t) -> dict`` of arrays the run records with its samples at the times ``t`` (s), e.g. a tracking
        law's ``payload_desired`` and ``x_desired``; None for none.
    """

    kind: int
    cp: np.ndarray
    z0: np.ndarray = field(default_factory=lambda: np.zeros(0))
    rate_hz: float | None = None
    simplified: bool = False
    workspace: int = 0
    outputs: Callable[[np.ndarray], dict] | None = None

    @property
    def nz(self) -> int:
        """Number of controller states.

        Returns
        -------
        int
            ``z0.size``.
        """
        return int(self.z0.size)

    @property
    def record(self) -> KindRecord:
        """The registry record of this law's kind.

        Returns
        -------
        KindRecord
            The record with code :attr:`kind`.
        """
        return kind_by_code(self.kind)

    def scratch(self) -> np.ndarray:
        """A fresh scratch array for the law.

        Returns
        -------
        ndarray
            Uninitialised floats, at least one (so that compiled code always gets an array).
        """
        return np.empty(max(self.workspace, 1))


@dataclass(frozen=True)
class Horizon:
    """What a law may know of its run before it starts: the times it will be evaluated at, and the reference.

    Parameters
    ----------
    duration : float
        Simulated time (s).
    step : float
        Integrator step (s); a law evaluated at every stage sees the times ``k step / 2``.
    integrator : str, optional
        ``"rkmk4"`` (fixed stages) or ``"dop853"`` (adaptive: any time in ``[0, duration]``).
    sample_interval : float or None, optional
        When the caller samples the law itself with zero-order hold (the experiment), its period (s): the law
        then sees the times ``k sample_interval``.
    reference : object, optional
        The payload reference to follow (:class:`cablequad.control.tracking.Reference`), or None.
    """

    duration: float
    step: float
    integrator: str = "rkmk4"
    sample_interval: float | None = None
    reference: Any = None

    def spacing(self, rate_hz: float | None) -> tuple[float, bool]:
        """The spacing of the times a law with zero-order-hold ``rate_hz`` (or None) sees, and whether it sees
        only multiples of it.

        Parameters
        ----------
        rate_hz : float or None
            The law's own sample rate (Hz).

        Returns
        -------
        tuple of (float, bool)
            ``(1 / rate_hz, True)``, ``(sample_interval, True)``, ``(step / 2, True)`` for RKMK4's stages, or
            ``(step / 2, False)`` for an adaptive integrator.
        """
        if rate_hz is not None:
            return 1.0 / rate_hz, True
        if self.sample_interval is not None:
            return self.sample_interval, True
        return self.step / 2.0, self.integrator == "rkmk4"


_BY_NAME: dict[str, KindRecord] = {}
_BY_CODE: dict[int, KindRecord] = {}


def register_kind(record: KindRecord) -> KindRecord:
    """Add a record to the registry (once per process).

    Parameters
    ----------
    record : KindRecord
        The record; its name and code must be new (registering the same record again is allowed).

    Returns
    -------
    KindRecord
        ``record`` itself.

    Raises
    ------
    ValueError
        If another record already has its name or code.
    """
    registries: tuple[tuple[str | int, dict[Any, KindRecord], str], ...] = (
        (record.name, _BY_NAME, "name"), (record.code, _BY_CODE, "code"))
    for key, table, what in registries:
        if key in table and table[key] is not record:
            raise ValueError(f"kind {what} {key!r} is already registered (by {table[key].name!r})")
    _BY_NAME[record.name] = _BY_CODE[record.code] = record
    return record


def kinds() -> tuple[KindRecord, ...]:
    """Every registered record, in code order.

    Returns
    -------
    tuple of KindRecord
        The records.
    """
    return tuple(_BY_CODE[c] for c in sorted(_BY_CODE))


def config_classes() -> dict[str, type]:
    """The configuration classes of the kinds a configuration selects (those with a ``config``).

    Returns
    -------
    dict
        ``{name: configuration class}``, in code order.
    """
    return {r.name: r.config for r in kinds() if r.config is not None}


def kind_by_code(code: int) -> KindRecord:
    """The record of a kind code.

    Parameters
    ----------
    code : int
        The kind's code (:attr:`KindRecord.code`).

    Returns
    -------
    KindRecord
        The record registered under ``code``.

    Raises
    ------
    ValueError
        If no kind has that code.
    """
    try:
        return _BY_CODE[int(code)]
    except KeyError:
        raise ValueError(f"unknown controller kind code {code}") from None


def kind_by_name(name: str) -> KindRecord:
    """The record of a kind name.

    Parameters
    ----------
    name : str
        The kind's name (a scenario's ``controller.kind``).

    Returns
    -------
    KindRecord
        The record whose ``name`` it is.

    Raises
    ------
    ValueError
        If no kind has that name (the message lists the known ones).
    """
    try:
        return _BY_NAME[name]
    except KeyError:
        raise ValueError(f"unknown controller kind {name!r}; known: {sorted(config_classes())}") from None


def kind_of_config(config) -> KindRecord:
    """The record of a controller configuration.

    Parameters
    ----------
    config : object
        Anything with a ``kind`` attribute naming a kind with a compile function.

    Returns
    -------
    KindRecord
        Its kind's record.

    Raises
    ------
    ValueError
        If the kind has no compile function (it is not configured by a controller configuration).
    """
    record = kind_by_name(config.kind)
    if record.compile is None:
        raise ValueError(f"kind {config.kind!r} is not configured by a controller configuration")
    return record


def compile_controller(config, params, horizon: Horizon | None = None) -> CompiledController:
    """Compile a controller configuration for a model, through its kind's compile function.

    Parameters
    ----------
    config : ControllerConfig
        The configuration (e.g. :class:`~cablequad.control.Geometric`).
    params : Params
        The model the law is designed for (gains may depend on it).
    horizon : Horizon, optional
        The run's times and reference; None for a law that needs neither.

    Returns
    -------
    CompiledController
        The law's code, flat parameters and initial states.

    Raises
    ------
    ScenarioError
        ``reference``: the horizon has a reference and the kind does not follow one, or it has none and the kind
        needs one; ``controller``: the kind's design needs a linear model that is singular to working precision.
    """
    record = kind_of_config(config)
    assert record.compile is not None  # kind_of_config refuses a kind without one
    if record.needs_reference and (horizon is None or horizon.reference is None):
        raise ScenarioError("reference", f"required by controller kind {record.name!r} (the path it flies)")
    if horizon is not None and horizon.reference is not None and not record.tracks:
        followers = sorted(r.name for r in kinds() if r.tracks)
        raise ScenarioError("reference", f"controller kind {record.name!r} does not follow a reference; "
                            f"kinds that do: {followers}")
    try:
        return record.compile(config, params, horizon)
    except np.linalg.LinAlgError as exc:  # e.g. a mass of 1e-300 kg beside links of 0.1 kg
        raise ScenarioError("controller", f"kind {record.name!r} needs the linear model of prop:FDMM, which is "
                            f"singular to working precision for this model ({exc}): its masses, lengths or "
                            "inertia differ by too many orders of magnitude") from None


def control_law(kind, cp, t, y, z, P, n, zdot, Fth, M, diag, ws):
    """Evaluate the law of kind code ``kind`` (arguments and results in the module docstring).

    Callable from Python and, with a constant ``kind``, from compiled code, where the kind's law is resolved
    while typing and inlined at the call: each kind's loop is compiled, and cached, with only its own law in it.
    """
    return kind_by_code(kind).law(cp, t, y, z, P, n, zdot, Fth, M, diag, ws)


@overload(control_law, inline="always")
def _control_law_compiled(kind, cp, t, y, z, P, n, zdot, Fth, M, diag, ws):
    if not isinstance(kind, types.IntegerLiteral):
        raise TypingError("control_law needs a constant kind in compiled code (see simulation.loop.steps_for)")
    try:
        law = _BY_CODE[kind.literal_value].law
    except KeyError:
        raise TypingError(f"unknown controller kind code {kind.literal_value}") from None

    def impl(kind, cp, t, y, z, P, n, zdot, Fth, M, diag, ws):
        return law(cp, t, y, z, P, n, zdot, Fth, M, diag, ws)
    return impl
