"""Scenario files: one TOML file describes a whole run: the model, the initial state, the controller, the simulation.

Frames and units are the paper's (Sec. 2): inertial frame with e3 pointing down (along gravity), SI units.
The tables and keys (``*`` = required; every other key has the default shown)::

    [vehicle]            mass*              m, kg, > 0
                         inertia*           J, kg m^2: 3 values (the diagonal, each > 0) or a 3x3 list (SPD)
    [cable]              link_masses*       m_i, kg, n >= 1 values, each > 0 (link_masses[-1] is the payload)
                         link_lengths*      l_i, m, n values, each > 0
    [environment]        gravity            g, m/s^2, along +e3, >= 0                          9.81
                         force_disturbance  Delta_x, N, inertial frame (eqn:xddot)             [0, 0, 0]
                         moment_disturbance Delta_R, N m, body frame (eqn:Wdot)                [0, 0, 0]
    [initial]            position           x(0), m                                            [0, 0, 0]
                         velocity           v(0), m/s                                          [0, 0, 0]
                         attitude           R(0), rotation matrix, body -> inertial            identity
                         angular_velocity   Omega(0), rad/s, body frame                        [0, 0, 0]
                         link_directions    q_i(0), n unit vectors                             all e3
                         link_angular_velocities  omega_i(0), rad/s, inertial, each _|_ q_i    all 0
    [controller]         kind               "open_loop", "geometric", "linear_simplified",    "open_loop"
                                            "geometric_pid"
      kind = "open_loop" thrust             f, N, constant                                     M00 g (hover)
                         moment             M, N m, body frame, constant                       [0, 0, 0]
      kind = "geometric" / "linear_simplified": the keys of cablequad.control.Geometric (gains, integral terms,
                         rate in Hz for zero-order hold, domain bounds); k_q and k_omega have one entry per link
      kind = "geometric_pid": the keys of cablequad.control.GeometricPID (the quadrotor-only PID of Sec. 6, Case I)
    [simulation]         duration*          s, > 0, an integer multiple of output_interval
                         step               s, > 0                                             1e-3
                         output_interval    s, an integer multiple of step  10 step if it divides duration, else step
                         integrator         "rkmk4" (fixed-step Lie-group RK4) or "dop853" (reference)   "rkmk4"
                         rtol, atol         tolerances of "dop853" (unused by "rkmk4")         1e-12, 1e-12
    [montecarlo]         parameters, convergence: distributions for ``cablequad montecarlo``; ignored by a single
                         run (schema and checks in cablequad.studies.campaigns)

Whole tables may be left out except ``[vehicle]``, ``[cable]`` and ``[simulation]``; without ``[initial]`` the
run starts at the hanging equilibrium, without ``[controller]`` in open loop at hover thrust. When a
``[controller]`` table is given, its ``kind`` is required. Every number must be finite (TOML's ``nan`` and
``inf`` are refused); TOML integers are accepted where floats are expected.

Every problem is reported as one :class:`~cablequad.errors.ScenarioError`, ``<field>: <what is wrong>``, where
``<field>`` is the dotted path from ``scenario`` with list indices in brackets, e.g.
``scenario.cable.link_masses[2]: must be > 0, got -0.1``. When a file has several problems the first in file
order is reported.

Adding a controller kind is one model class: give it ``kind: Literal["<name>"]`` and a ``to_config(params)``
method returning a frozen :class:`ControllerConfig` dataclass whose field names are the table's keys, and list it
in ``_CONTROLLER_MODELS``.
"""

from __future__ import annotations

import copy
import dataclasses
import datetime
import difflib
import math
import os
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal, Union, get_args

import numpy as np
from pydantic import AfterValidator, BaseModel, ConfigDict, Discriminator, Field, Tag, ValidationError, model_validator
from pydantic_core import PydanticCustomError

from ..control import ControllerConfig, Geometric, GeometricPID, LinearSimplified, OpenLoop
from ..control.design import PAPER_KOMEGA, PAPER_KQ
from ..errors import ScenarioError
from ..model.geometry import is_rotation
from ..model.params import Params
from ..model.state import State

# ---- tolerances -------------------------------------------------------------------------------------------------
# ||q_i| - 1| allowed for a link direction: 12-digit decimals of a unit vector are unit to ~1e-12, so this accepts
# any honestly normalised vector and still refuses a real mistake.
UNIT_TOL = 1e-9
# |q_i . omega_i| allowed, relative to max(1, |omega_i|) (eqn:qidot asks for 0): same round-off argument as UNIT_TOL.
PERPENDICULAR_TOL = 1e-9
# max|R^T R - I| and |det R - 1| allowed for R(0): 12-digit decimals of a rotation are orthogonal to ~1e-12.
ROTATION_TOL = 1e-9
# max|J - J^T| allowed, relative to max|J|: forgives only the last bits of a computed symmetric matrix.
SYMMETRY_TOL = 1e-12
# Relative misfit allowed in "a is an integer multiple of b": decimal times such as 1e-3 are inexact in binary,
# so their ratios miss an integer by ~1e-16 relative.
MULTIPLE_TOL = 1e-9


# ---- configuration dataclasses (what the rest of cablequad consumes) ---------------------------------------------
def _readonly(a) -> np.ndarray:
    out = np.array(a, dtype=float)
    out.setflags(write=False)
    return out


@dataclass(frozen=True)
class SimulationConfig:
    """How to integrate: times in s; ``output_interval`` is a whole number of steps, ``duration`` a whole
    number of output intervals (checked when the scenario is validated).

    Attributes:
        duration: simulated time, s.
        step: integrator step, s (fixed for ``rkmk4``).
        output_interval: time between recorded samples, s.
        integrator: ``"rkmk4"`` (fixed-step Lie-group RK4) or ``"dop853"`` (high-accuracy reference).
        rtol, atol: relative and absolute tolerances of ``dop853``.
    """

    duration: float
    step: float
    output_interval: float
    integrator: str
    rtol: float
    atol: float

    @property
    def n_steps(self) -> int:
        """Number of integrator steps in ``duration``."""
        return round(self.duration / self.step)

    @property
    def steps_per_output(self) -> int:
        """Number of integrator steps between recorded samples."""
        return round(self.output_interval / self.step)


@dataclass(frozen=True, eq=False)
class Scenario:
    """A validated scenario.

    Attributes:
        params: the model parameters (m, J, m_i, l_i, g, Delta_x, Delta_R).
        initial: the initial state (x, v, R, Omega, q_i, omega_i).
        controller: the controller configuration, e.g. :class:`~cablequad.control.OpenLoop`.
        simulation: the integration settings.
        source: the file it was read from, if any.
        data: the validated scenario with every default filled in, as plain JSON-serialisable Python (dicts,
            lists, floats, strings; ``vehicle.inertia`` always as a 3x3 list); ``scenario_from_dict(data)``
            gives this scenario back. Two scenarios are equal when their ``data`` are.
        raw: the input as given, before defaults; :meth:`with_overrides` edits it, so that defaults computed
            from other keys (hover thrust, output interval) follow the change.
    """

    params: Params
    initial: State
    controller: ControllerConfig
    simulation: SimulationConfig
    source: Path | None
    data: dict
    raw: dict = field(repr=False)

    def __eq__(self, other):
        if not isinstance(other, Scenario):
            return NotImplemented
        return self.data == other.data

    def with_overrides(self, **dotted: Any) -> "Scenario":
        """A copy with some keys replaced and validated again, e.g. ``with_overrides(simulation__duration=1.0)``
        or ``with_overrides(**{"simulation.duration": 1.0})`` (``__`` stands for ``.``); values are plain
        Python (floats, lists), as in a TOML file."""
        raw = copy.deepcopy(self.raw)
        for key, value in dotted.items():
            *tables, leaf = key.replace("__", ".").split(".")
            node = raw
            for name in tables:
                node = node.setdefault(name, {})
            node[leaf] = value
        return scenario_from_dict(raw, source=self.source)


# ---- field types -------------------------------------------------------------------------------------------------
def _fail(reason: str, at: tuple = ()) -> PydanticCustomError:
    """Our own validation error; ``at`` extends the location pydantic reports (for checks made by a table)."""
    return PydanticCustomError("cablequad", "{reason}", {"reason": reason, "at": at})


def _tol(x: float) -> str:
    """A tolerance as written in the docs, ``1e-9`` rather than Python's ``1e-09``."""
    mantissa, exponent = f"{x:.0e}".split("e")
    return f"{mantissa}e{int(exponent)}"


def _exactly(k: int) -> AfterValidator:
    def check(values: list) -> list:
        if len(values) != k:
            raise _fail(f"must have exactly {k} entries, got {len(values)}")
        return values

    return AfterValidator(check)


def _check_unit(q: list[float]) -> list[float]:
    norm = math.sqrt(sum(c * c for c in q))
    if abs(norm - 1.0) > UNIT_TOL:
        raise _fail(f"must be a unit vector (|q| = 1 to {_tol(UNIT_TOL)}), got |q| = {norm!r}")
    return q


def _check_rotation(R: list[list[float]]) -> list[list[float]]:
    if not is_rotation(R, ROTATION_TOL):
        A = np.array(R)
        orth = np.max(np.abs(A.T @ A - np.eye(3)))
        raise _fail(f"must be a rotation matrix (R^T R = I and det R = +1 to {_tol(ROTATION_TOL)}), "
                    f"got max|R^T R - I| = {orth:.3g}, det R = {np.linalg.det(A):.12g}")
    return R


def _check_spd(J: list[list[float]]) -> list[list[float]]:
    A = np.array(J)
    asym = np.abs(A - A.T)
    if asym.max() > SYMMETRY_TOL * np.abs(A).max():
        i, j = sorted(np.unravel_index(np.argmax(asym), asym.shape))
        raise _fail(f"must be symmetric, got [{i}][{j}] = {float(A[i, j])!r} but [{j}][{i}] = {float(A[j, i])!r}")
    smallest = np.linalg.eigvalsh(A).min()
    if not smallest > 0.0:
        raise _fail(f"must be positive-definite, got smallest eigenvalue {smallest:.6g}")
    return J


def _inertia_form(value: Any) -> str:
    """``matrix`` when any entry is itself a list (a 3x3 J), else ``diagonal`` (3 values)."""
    rows = value if isinstance(value, (list, tuple)) else ()
    return "matrix" if any(isinstance(r, (list, tuple)) for r in rows) else "diagonal"


# strict: a TOML integer becomes a float, but a boolean or a string is refused
Number = Annotated[float, Field(strict=True, allow_inf_nan=False)]
Positive = Annotated[Number, Field(gt=0)]
NonNegative = Annotated[Number, Field(ge=0)]
Vec3 = Annotated[list[Number], _exactly(3)]
Mat3 = Annotated[list[Vec3], _exactly(3)]
UnitVec3 = Annotated[Vec3, AfterValidator(_check_unit)]
Rotation = Annotated[Mat3, AfterValidator(_check_rotation)]
Inertia = Annotated[
    Union[
        Annotated[Annotated[list[Positive], _exactly(3)], Tag("diagonal")],
        Annotated[Mat3, AfterValidator(_check_spd), Tag("matrix")],
    ],
    Discriminator(_inertia_form),
]


def _check_not_empty(values: list) -> list:
    if not values:
        raise _fail("must have at least one entry (one per link), got none")
    return values


LinkValues = Annotated[list[Positive], AfterValidator(_check_not_empty)]


def _zeros() -> list[float]:
    return [0.0, 0.0, 0.0]


def _per_link(n: int, got: int) -> str:
    return f"must have one entry per link (n = {n}, the length of scenario.cable.link_masses), got {got}"


def _multiple(a: float, b: float) -> bool:
    """Whether ``a > 0`` is an integer multiple of ``b > 0`` to MULTIPLE_TOL, relative (the integer is then >= 1)."""
    r = a / b
    return abs(r - round(r)) <= MULTIPLE_TOL * r


# ---- tables ------------------------------------------------------------------------------------------------------
class _Table(BaseModel):
    model_config = ConfigDict(extra="forbid")


class VehicleModel(_Table):
    """``[vehicle]``: the quadrotor, mass m (kg) and inertia J (kg m^2, body frame) of ``eqn:TQ``."""

    mass: Positive
    inertia: Inertia

    def inertia_matrix(self) -> np.ndarray:
        J = np.array(self.inertia, dtype=float)
        return np.diag(J) if J.ndim == 1 else J


class CableModel(_Table):
    """``[cable]``: the n links, point masses m_i (kg) at their outboard ends and lengths l_i (m)."""

    link_masses: LinkValues
    link_lengths: LinkValues

    @model_validator(mode="after")
    def _one_length_per_mass(self) -> "CableModel":
        if len(self.link_lengths) != len(self.link_masses):
            raise _fail(_per_link(len(self.link_masses), len(self.link_lengths)), at=("link_lengths",))
        return self


class EnvironmentModel(_Table):
    """``[environment]``: gravity g (m/s^2, along +e3) and the fixed disturbances Delta_x (N, inertial) and
    Delta_R (N m, body) of ``eqn:xddot`` and ``eqn:Wdot``."""

    gravity: NonNegative = 9.81
    force_disturbance: Vec3 = Field(default_factory=_zeros)
    moment_disturbance: Vec3 = Field(default_factory=_zeros)


class InitialModel(_Table):
    """``[initial]``: the state at t = 0; each key defaults to the hanging equilibrium at rest."""

    position: Vec3 = Field(default_factory=_zeros)
    velocity: Vec3 = Field(default_factory=_zeros)
    attitude: Rotation = Field(default_factory=lambda: np.eye(3).tolist())
    angular_velocity: Vec3 = Field(default_factory=_zeros)
    link_directions: list[UnitVec3] | None = None
    link_angular_velocities: list[Vec3] | None = None

    def links(self, n: int) -> tuple[list[list[float]], list[list[float]]]:
        """(q_i, omega_i) for n links, defaults (all e3, all 0) filled in."""
        q = self.link_directions if self.link_directions is not None else [[0.0, 0.0, 1.0] for _ in range(n)]
        w = self.link_angular_velocities if self.link_angular_velocities is not None else [_zeros() for _ in range(n)]
        return q, w


class OpenLoopModel(_Table):
    """``[controller]`` with ``kind = "open_loop"``: constant thrust f (N) and moment M (N m, body frame)."""

    kind: Literal["open_loop"]
    thrust: Number | None = None
    moment: Vec3 = Field(default_factory=_zeros)

    def to_config(self, params: Params) -> OpenLoop:
        """The configuration; the thrust defaults to hover, f = M00 g (``eqn:Mij``)."""
        thrust = params.hover_thrust if self.thrust is None else self.thrust
        return OpenLoop(thrust=thrust, moment=np.asarray(self.moment, dtype=float))


def _check_heading(b: list[float]) -> list[float]:
    norm = math.sqrt(sum(c * c for c in b))
    if norm < 1e-9:
        raise _fail("must be a nonzero vector (the desired direction of the first body axis)")
    # b1d parallel to e3 leaves the heading undefined at hover, where b3c = e3 (Sec. 4.1).
    if math.hypot(b[0], b[1]) < 1e-6 * norm:
        raise _fail(f"must not be parallel to e3 (the thrust axis at hover), got {b!r}")
    return b


Heading = Annotated[Vec3, AfterValidator(_check_heading)]
Gains = Annotated[list[NonNegative], AfterValidator(_check_not_empty)]
Weights4 = Annotated[list[Positive], _exactly(4)]


class GeometricModel(_Table):
    """``[controller]`` with ``kind = "geometric"``: the controller of Sec. 4 (:class:`~cablequad.control.Geometric`
    documents every key, its unit and why its default was chosen)."""

    kind: Literal["geometric"]
    position_desired: Vec3 = Field(default_factory=_zeros)
    b1_desired: Heading = Field(default_factory=lambda: [1.0, 0.0, 0.0])
    gains: Literal["paper", "lqr"] = "paper"
    gain_structure: Literal["consistent", "printed"] = "consistent"
    k_x: Positive = 12.8
    k_v: Positive = 4.22
    k_q: Gains | None = None
    k_omega: Gains | None = None
    k_R: Positive | None = None
    k_Omega: Positive | None = None
    k_I: NonNegative = 1.5
    c_2: Positive = 0.7
    k_z: NonNegative = 0.2
    sigma: Positive = 0.3
    lyapunov_Q: Weights4 = Field(default_factory=lambda: [1000.0, 1.0, 1.0, 1.0])
    integral: bool = True
    anti_windup: bool = True
    integral_R_max: Positive = 0.1
    max_link_angle: Annotated[Number, Field(gt=0, le=180)] = 170.0
    psi_max: Annotated[Number, Field(gt=0, lt=2)] | None = None
    rate: Positive | None = None
    derivative_model: Literal["plant", "nominal"] = "plant"
    lqr_position: Positive = 0.1
    lqr_link_angle: Positive = 0.1
    lqr_velocity: Positive = 0.5
    lqr_link_rate: Positive = 1.0
    lqr_force: Positive | None = None

    def check_links(self, n: int) -> None:
        """Per-link gains: one per link with ``gains = "paper"`` (the paper's five values are the default for n = 5)."""
        if self.gains != "paper":
            return
        for name, paper in (("k_q", PAPER_KQ), ("k_omega", PAPER_KOMEGA)):
            given = getattr(self, name)
            if given is None and n != len(paper):
                raise _fail(f"required with gains = 'paper' for n = {n} links (one per link; the paper's "
                            f"defaults are for n = 5), or set gains = 'lqr'", at=("controller", name))
            if given is not None and len(given) != n:
                raise _fail(_per_link(n, len(given)), at=("controller", name))

    def to_config(self, params: Params):
        d = self.model_dump(exclude={"kind", "rate"})
        for name, paper in (("k_q", PAPER_KQ), ("k_omega", PAPER_KOMEGA)):
            d[name] = tuple(d[name]) if d[name] is not None else tuple(paper)
        if self.gains == "paper":  # the paper's attitude gains unless given (LQR: derived, see the config)
            d["k_R"] = 0.65 if self.k_R is None else self.k_R
            d["k_Omega"] = 0.11 if self.k_Omega is None else self.k_Omega
        d["lyapunov_Q"] = tuple(d["lyapunov_Q"])
        cls = LinearSimplified if self.kind == "linear_simplified" else Geometric
        return cls(**{k: (np.asarray(v, float) if k in ("position_desired", "b1_desired") else v)
                      for k, v in d.items()}, rate=self.rate)


class LinearSimplifiedModel(GeometricModel):
    """``[controller]`` with ``kind = "linear_simplified"``: Sec. 3, the force ``u`` acting directly."""

    kind: Literal["linear_simplified"]


class GeometricPIDModel(_Table):
    """``[controller]`` with ``kind = "geometric_pid"``: the quadrotor-only geometric PID controller (ECC 2013) of
    Sec. 6, Case I (:class:`~cablequad.control.GeometricPID` documents every key; the defaults are its own)."""

    kind: Literal["geometric_pid"]
    position_desired: Vec3 = Field(default_factory=_zeros)
    b1_desired: Heading = Field(default_factory=lambda: [1.0, 0.0, 0.0])
    k_x: Positive = GeometricPID.k_x
    k_v: Positive = GeometricPID.k_v
    k_i: NonNegative = GeometricPID.k_i
    c_1: Positive = GeometricPID.c_1
    sigma: Positive = GeometricPID.sigma
    k_R: Positive = GeometricPID.k_R
    k_Omega: Positive = GeometricPID.k_Omega
    k_I: NonNegative = GeometricPID.k_I
    c_2: Positive = GeometricPID.c_2
    mass: Positive | None = GeometricPID.mass
    integral: bool = GeometricPID.integral
    anti_windup: bool = GeometricPID.anti_windup
    integral_R_max: Positive = GeometricPID.integral_R_max
    psi_max: Annotated[Number, Field(gt=0, lt=2)] | None = GeometricPID.psi_max
    rate: Positive | None = GeometricPID.rate
    disturbance_estimate: bool = GeometricPID.disturbance_estimate

    def to_config(self, params: Params) -> GeometricPID:
        d = self.model_dump(exclude={"kind"})
        return GeometricPID(**{k: (np.asarray(v, float) if k in ("position_desired", "b1_desired") else v)
                               for k, v in d.items()})


_CONTROLLER_MODELS = (OpenLoopModel, GeometricModel, LinearSimplifiedModel, GeometricPIDModel)
CONTROLLER_KINDS: dict[str, type[_Table]] = {get_args(m.model_fields["kind"].annotation)[0]: m
                                             for m in _CONTROLLER_MODELS}
ControllerModel = Annotated[Union[_CONTROLLER_MODELS], Field(discriminator="kind")]


class SimulationModel(_Table):
    """``[simulation]``: duration, step and output interval (s), and the integrator."""

    duration: Positive
    step: Positive = 1e-3
    output_interval: Positive | None = None
    integrator: Literal["rkmk4", "dop853"] = "rkmk4"
    rtol: Positive = 1e-12
    atol: Positive = 1e-12

    @model_validator(mode="after")
    def _whole_steps(self) -> "SimulationModel":
        given = self.output_interval is not None
        if not given:
            ten = 10.0 * self.step
            self.output_interval = ten if _multiple(self.duration, ten) else self.step
        if not _multiple(self.output_interval, self.step):
            r = self.output_interval / self.step
            raise _fail(f"must be an integer multiple of step = {self.step!r} s, got {self.output_interval!r} s "
                        f"({r:.6g} steps)", at=("output_interval",))
        if not _multiple(self.duration, self.output_interval):
            unit, name = (self.output_interval, "output_interval") if given else (self.step, "step")
            raise _fail(f"must be an integer multiple of {name} = {unit!r} s, got {self.duration!r} s "
                        f"({self.duration / unit:.6g} {name.replace('_', ' ')}s)", at=("duration",))
        return self


class MonteCarloModel(_Table):
    """``[montecarlo]``: read only by ``cablequad montecarlo`` (:mod:`cablequad.studies.campaigns` validates the
    distributions and the convergence criterion); a single run ignores it."""

    parameters: dict[str, dict[str, Any]] = Field(default_factory=dict)
    convergence: dict[str, Any] = Field(default_factory=dict)


class ScenarioModel(_Table):
    """The whole file."""

    vehicle: VehicleModel
    cable: CableModel
    environment: EnvironmentModel = Field(default_factory=EnvironmentModel)
    initial: InitialModel = Field(default_factory=InitialModel)
    controller: ControllerModel = Field(default_factory=lambda: OpenLoopModel(kind="open_loop"))
    simulation: SimulationModel
    montecarlo: MonteCarloModel = Field(default_factory=MonteCarloModel)

    @model_validator(mode="after")
    def _initial_links_fit_cable(self) -> "ScenarioModel":
        n = len(self.cable.link_masses)
        for name in ("link_directions", "link_angular_velocities"):
            given = getattr(self.initial, name)
            if given is not None and len(given) != n:
                raise _fail(_per_link(n, len(given)), at=("initial", name))
        if hasattr(self.controller, "check_links"):
            self.controller.check_links(n)
        rate = getattr(self.controller, "rate", None)
        if rate is not None and not _multiple(1.0 / rate, self.simulation.step):
            raise _fail(f"the control period 1/rate = {1.0 / rate!r} s must be an integer multiple of "
                        f"simulation.step = {self.simulation.step!r} s", at=("controller", "rate"))
        for i, (q, w) in enumerate(zip(*self.initial.links(n))):
            along = float(np.dot(q, w))
            if abs(along) > PERPENDICULAR_TOL * max(1.0, float(np.linalg.norm(w))):
                raise _fail(f"must be perpendicular to link_directions[{i}] (q . omega = 0, eqn:qidot), "
                            f"got q . omega = {along!r}", at=("initial", "link_angular_velocities", i))
        return self


# ---- pydantic errors -> our one-line messages -------------------------------------------------------------------
_UNION_TAGS = {"diagonal", "matrix", *CONTROLLER_KINDS}


def _child(node: Any, part: Any) -> Any:
    if isinstance(node, dict):
        return node.get(part)
    if isinstance(node, (list, tuple)) and isinstance(part, int) and part < len(node):
        return node[part]
    return None


def _where(err: dict, data: Any) -> tuple:
    """The error's location in the input: pydantic's, less union tags, plus what our checks add."""
    loc, node = [], data
    for part in err["loc"]:
        if part in _UNION_TAGS and not (isinstance(node, dict) and part in node):
            continue
        loc.append(part)
        node = _child(node, part)
    ctx = err.get("ctx", {})
    if err["type"] == "cablequad":
        loc.extend(ctx["at"])
    elif err["type"] in ("union_tag_invalid", "union_tag_not_found"):
        loc.append(ctx["discriminator"].strip("'"))
    return tuple(loc)


def _file_position(loc: tuple, data: Any) -> list[int]:
    """Sort key placing an error where its location appears in the input (tomllib keeps file order);
    a missing key sorts after the keys present in its table."""
    key, node = [], data
    for part in loc:
        if isinstance(node, dict):
            key.append(list(node).index(part) if part in node else len(node))
        else:
            key.append(part if isinstance(part, int) else 0)
        node = _child(node, part)
    return key


def _path(loc: tuple) -> str:
    return "scenario" + "".join(f"[{p}]" if isinstance(p, int) else f".{p}" for p in loc)


def _toml_type(value: Any) -> str:
    kinds = ((bool, "boolean"), (int, "integer"), (float, "float"), (str, "string"), ((list, tuple), "array"),
             (dict, "table"), (datetime.datetime, "datetime"), (datetime.date, "date"), (datetime.time, "time"))
    return next((name for t, name in kinds if isinstance(value, t)), type(value).__name__)


def _describe(value: Any) -> str:
    text = repr(value)
    return f"{_toml_type(value)} {text if len(text) <= 60 else text[:57] + '...'}"


def _one_of(choices) -> str:
    return ", ".join(map(repr, choices))


def _did_you_mean(word: Any, choices) -> str:
    """``; did you mean 'x'?`` for the closest choice (difflib), or nothing when none is close."""
    close = difflib.get_close_matches(str(word), list(choices), n=1)
    return f"; did you mean {close[0]!r}?" if close else ""


def _table_keys(table: tuple, data: dict) -> list[str]:
    """The keys allowed in the table at ``table`` (a location with its union tags removed)."""
    if not table:
        return list(ScenarioModel.model_fields)
    if table == ("controller",):
        return list(CONTROLLER_KINDS[data["controller"]["kind"]].model_fields)
    return list(ScenarioModel.model_fields[table[0]].annotation.model_fields)


def _reason(err: dict, loc: tuple, data: Any) -> str:
    kind, ctx, value = err["type"], err.get("ctx", {}), err.get("input")
    if kind == "cablequad":
        return ctx["reason"]
    if kind == "missing":
        return "missing required " + ("table" if len(loc) == 1 else "key")
    if kind == "extra_forbidden":
        keys = _table_keys(loc[:-1], data)
        return "unknown key" + (_did_you_mean(loc[-1], keys) or "; expected one of " + _one_of(keys))
    if kind == "float_type":
        return f"expected a number, got {_describe(value)}"
    if kind == "list_type":
        return f"expected an array, got {_describe(value)}"
    if kind in ("model_type", "model_attributes_type"):
        return f"expected a table, got {_describe(value)}"
    if kind == "finite_number":
        return f"must be finite, got {value!r}"
    if kind == "greater_than":
        return f"must be > {ctx['gt']:g}, got {value!r}"
    if kind == "greater_than_equal":
        return f"must be >= {ctx['ge']:g}, got {value!r}"
    if kind == "literal_error":
        return f"must be {ctx['expected']}, got {_describe(value)}"
    if kind == "union_tag_invalid":
        return (f"unknown controller kind {value['kind']!r}; known kinds: {_one_of(CONTROLLER_KINDS)}"
                + _did_you_mean(value["kind"], CONTROLLER_KINDS))
    if kind == "union_tag_not_found":
        return "missing required key; known kinds: " + _one_of(CONTROLLER_KINDS)
    return f"invalid value ({err['msg']})"


def _first_error(exc: ValidationError, data: Any) -> ScenarioError:
    located = [(_where(err, data), err) for err in exc.errors()]
    loc, err = min(located, key=lambda item: _file_position(item[0], data))  # min keeps the first of equals
    return ScenarioError(_path(loc), _reason(err, loc, data))


# ---- public API --------------------------------------------------------------------------------------------------
def scenario_from_dict(d: dict, source: str | os.PathLike | None = None) -> Scenario:
    """Validate a scenario given as a mapping (the parsed TOML) and build it; raises :class:`ScenarioError`."""
    raw = copy.deepcopy(d)
    try:
        model = ScenarioModel.model_validate(raw)
    except ValidationError as exc:
        raise _first_error(exc, raw) from None
    return _build(model, raw, None if source is None else Path(source))


def scenario_from_toml_text(text: str, source: str | os.PathLike | None = None) -> Scenario:
    """Parse TOML text and validate it (``source`` only names the file in messages and in the result)."""
    try:
        d = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:  # its message ends with "(at line L, column C)"
        where = "" if source is None else f" in '{source}'"
        raise ScenarioError("scenario", f"invalid TOML{where}: {exc}") from None
    return scenario_from_dict(d, source)


def load_scenario(path: str | os.PathLike) -> Scenario:
    """Read and validate a scenario file; raises :class:`ScenarioError` (a ``CablequadInputError``)."""
    try:
        raw = Path(path).read_bytes()
    except OSError as exc:
        raise ScenarioError("scenario", f"cannot read '{path}': {exc.strerror or exc}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ScenarioError("scenario", f"cannot read '{path}': not UTF-8 text (byte {exc.start})") from None
    return scenario_from_toml_text(text, path)


def _build(model: ScenarioModel, raw: dict, source: Path | None) -> Scenario:
    vehicle, cable, env, ini, sim = model.vehicle, model.cable, model.environment, model.initial, model.simulation
    params = Params(
        mass=vehicle.mass, inertia=vehicle.inertia_matrix(), link_masses=cable.link_masses,
        link_lengths=cable.link_lengths, gravity=env.gravity, force_disturbance=env.force_disturbance,
        moment_disturbance=env.moment_disturbance,
    )
    q, w = ini.links(params.n)
    initial = State(x=ini.position, v=ini.velocity, R=ini.attitude, Omega=ini.angular_velocity, q=q, omega=w)
    controller = model.controller.to_config(params)
    simulation = SimulationConfig(duration=sim.duration, step=sim.step, output_interval=sim.output_interval,
                                  integrator=sim.integrator, rtol=sim.rtol, atol=sim.atol)
    data = {
        "vehicle": {"mass": vehicle.mass, "inertia": params.inertia.tolist()},
        "cable": cable.model_dump(),
        "environment": env.model_dump(),
        "initial": {**ini.model_dump(), "link_directions": q, "link_angular_velocities": w},
        "controller": {"kind": controller.kind, **_plain(dataclasses.asdict(controller))},
        "simulation": dataclasses.asdict(simulation),
    }
    return Scenario(params=params, initial=initial, controller=controller, simulation=simulation,
                    source=source, data=copy.deepcopy(data), raw=raw)


def _plain(d: dict) -> dict:
    return {k: v.tolist() if isinstance(v, np.ndarray) else list(v) if isinstance(v, tuple) else v
            for k, v in d.items()}
