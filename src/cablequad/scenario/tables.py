"""The tables of a scenario file other than ``[controller]`` (whose kinds are
:data:`cablequad.control.CONTROLLER_CONFIGS`): each key declared once, with its unit, default, bounds and meaning
(``docs/scenario-keys.md`` lists them).

Frames and units are the paper's (Sec. 2): inertial frame with e3 pointing down (along gravity), SI units.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

import numpy as np
from pydantic import AfterValidator, Field, PrivateAttr, model_validator

from ..model.geometry import is_rotation
from ..model.wind import Turbulence, Wind
from ..schema import (
    MAX_STEPS,
    Flag,
    Gains,
    Inertia,
    Integer,
    LinkValues,
    Mat3,
    NonNegative,
    Note,
    Positive,
    Table,
    UnitVec3,
    Vec3,
    exactly,
    fail,
    multiple,
    setting,
    tol,
    whole_steps,
)

# max|R^T R - I| and |det R - 1| allowed for R(0): 12-digit decimals of a rotation are orthogonal to ~1e-12.
ROTATION_TOL = 1e-9
ZERO3 = (0.0, 0.0, 0.0)


def _rotation(R: tuple) -> tuple:
    if not is_rotation(R, ROTATION_TOL):
        A = np.array(R)
        orth = np.max(np.abs(A.T @ A - np.eye(3)))
        raise fail(f"must be a rotation matrix (R^T R = I and det R = +1 to {tol(ROTATION_TOL)}), "
                   f"got max|R^T R - I| = {orth:.3g}, det R = {np.linalg.det(A):.12g}")
    return R


Rotation = Annotated[Mat3, AfterValidator(_rotation), Note(f"rotation matrix (to {tol(ROTATION_TOL)})")]
NonNegativeVec3 = Annotated[tuple[NonNegative, ...], exactly(3), Note("3 numbers >= 0")]
PositiveVec3 = Annotated[tuple[Positive, ...], exactly(3), Note("3 numbers > 0")]


def per_link(n: int, got: int) -> str:
    """The reason for a per-link list of the wrong length."""
    return f"must have one entry per link (n = {n}, the length of scenario.cable.link_masses), got {got}"


class VehicleDrag(Table):
    """The quadrotor's drag key, shared by the ``[vehicle]`` tables of a scenario and of the experiment."""

    drag: NonNegativeVec3 = setting(ZERO3, unit="N s/m", doc="D, linear drag along the body axes: "
                                    "F = -R diag(D) R^T (v - wind)")


class MassDrag(Table):
    """The point masses' drag key, shared by the ``[cable]`` tables of a scenario and of the experiment (each checks
    its length against its own number of masses)."""

    drag: Gains | None = setting(None, unit="kg/m", doc="c_i, quadratic drag of each mass: F_i = -c_i |v_i - "
                                 "wind| (v_i - wind); none: all 0")

    def drag_coefficients(self, n: int) -> np.ndarray:
        """c_i (kg/m) of ``n`` masses, zeros when not given."""
        return np.zeros(n) if self.drag is None else np.asarray(self.drag, dtype=float)


class VehicleTable(VehicleDrag):
    """``[vehicle]``: the quadrotor, mass m and inertia J (body frame) of ``eqn:TQ``, and its drag."""

    mass: Positive = setting(unit="kg", doc="quadrotor mass m")
    inertia: Inertia = setting(unit="kg m^2", doc="inertia J, body frame: the diagonal or the whole matrix")

    def inertia_matrix(self) -> np.ndarray:
        J = np.array(self.inertia, dtype=float)
        return np.diag(J) if J.ndim == 1 else J


class CableTable(MassDrag):
    """``[cable]``: the n links, point masses m_i at their outboard ends (``link_masses[-1]`` is the payload) and
    lengths l_i, and the masses' drag."""

    link_masses: LinkValues = setting(unit="kg", doc="m_i, one per link, n >= 1")
    link_lengths: LinkValues = setting(unit="m", doc="l_i, one per link")

    @model_validator(mode="after")
    def _one_length_per_mass(self) -> CableTable:
        for name in ("link_lengths", "drag"):
            given = getattr(self, name)
            if given is not None and len(given) != len(self.link_masses):
                raise fail(per_link(len(self.link_masses), len(given)), at=(name,))
        return self


class TurbulenceTable(Table):
    """``[environment.turbulence]``: Dryden gusts on top of the mean wind (MIL-F-8785C continuous forms, Taylor's
    hypothesis at the airspeed |wind|; axes longitudinal along the wind's horizontal direction, lateral, vertical
    e3: ``docs/wind-and-drag.md``)."""

    model: Literal["dryden"] = setting("dryden", doc="the turbulence spectra")
    sigma: NonNegativeVec3 = setting(unit="m/s", doc="RMS gust, longitudinal, lateral, vertical")
    length_scale: PositiveVec3 = setting(unit="m", doc="scale lengths L_u, L_v, L_w")
    seed: Integer = setting(0, doc="seed of numpy's PCG64: the same seed, the same gusts", ge=0)

    def build(self, mean) -> Wind:
        """The :class:`~cablequad.model.wind.Wind` of this turbulence on the mean wind ``mean`` (m/s)."""
        return Wind(mean=np.asarray(mean, dtype=float),
                    turbulence=Turbulence(sigma=np.asarray(self.sigma), length_scale=np.asarray(self.length_scale),
                                          seed=self.seed, model=self.model))


class WindKeys(Table):
    """The wind keys, shared by the ``[environment]`` tables of a scenario and of the experiment."""

    wind: Vec3 = setting(ZERO3, unit="m/s", doc="the mean wind, inertial frame, the same at every body")
    turbulence: TurbulenceTable | None = Field(default=None, description="gusts on top of the mean wind; none: "
                                               "a steady wind")

    @model_validator(mode="after")
    def _turbulence_needs_wind(self) -> WindKeys:
        if self.turbulence is not None and not any(self.wind):
            raise fail("needs a non-zero environment.wind (the Dryden filters' airspeed is |wind|, Taylor's "
                       "frozen turbulence)", at=("turbulence",))
        return self

    def wind_model(self) -> Wind:
        """The :class:`~cablequad.model.wind.Wind` of this table."""
        if self.turbulence is None:
            return Wind(mean=np.asarray(self.wind, dtype=float))
        return self.turbulence.build(self.wind)


class EnvironmentTable(WindKeys):
    """``[environment]``: gravity, the fixed disturbances of ``eqn:xddot`` and ``eqn:Wdot``, and the wind."""

    gravity: NonNegative = setting(9.81, unit="m/s^2", doc="g, along +e3")
    force_disturbance: Vec3 = setting(ZERO3, unit="N", doc="Delta_x, inertial frame (eqn:xddot)")
    moment_disturbance: Vec3 = setting(ZERO3, unit="N m", doc="Delta_R, body frame (eqn:Wdot)")


class InitialTable(Table):
    """``[initial]``: the state at t = 0; each key defaults to the hanging equilibrium at rest."""

    position: Vec3 = setting(ZERO3, unit="m", doc="x(0), inertial frame")
    velocity: Vec3 = setting(ZERO3, unit="m/s", doc="v(0), inertial frame")
    attitude: Rotation = setting(((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)), doc="R(0), body to inertial")
    angular_velocity: Vec3 = setting(ZERO3, unit="rad/s", doc="Omega(0), body frame")
    link_directions: tuple[UnitVec3, ...] | None = setting(None, doc="q_i(0), one unit vector per link; none: "
                                                           "all e3 (hanging)")
    link_angular_velocities: tuple[Vec3, ...] | None = setting(None, unit="rad/s", doc="omega_i(0), inertial, "
                                                               "each perpendicular to q_i; none: all 0")
    from_reference: Flag = setting(False, doc="start exactly on the [reference]: the whole flat state at t = 0 "
                                   "(the other keys of this table are then not given)")

    @model_validator(mode="after")
    def _nothing_beside_from_reference(self) -> InitialTable:
        if self.from_reference:
            given = sorted(self.model_fields_set - {"from_reference"})
            if given:
                raise fail("not used with from_reference = true (the reference gives the whole initial state)",
                           at=(given[0],))
        return self

    def links(self, n: int) -> tuple[list[list[float]], list[list[float]]]:
        """(q_i, omega_i) for n links, defaults (all e3, all 0) filled in, as lists."""
        q = self.link_directions if self.link_directions is not None else [(0.0, 0.0, 1.0)] * n
        w = self.link_angular_velocities if self.link_angular_velocities is not None else [ZERO3] * n
        return [list(v) for v in q], [list(v) for v in w]


#: What a rod in compression does (``docs/tension-and-slack.md``); also the experiment's ``timing.on_slack``.
OnSlack = Literal["stop", "continue"]
ON_SLACK_DOC = ("a rod tension below zero (beyond round-off): stop the run (cable_slack, exit status 1), or go on "
                "with the rigid-rod model and record the slack intervals")


class SimulationTable(Table):
    """``[simulation]``: duration, step and output interval, and the integrator."""

    duration: Positive = setting(unit="s", doc="simulated time, an integer multiple of output_interval")
    step: Positive = setting(1e-3, unit="s", doc="integrator step (fixed for rkmk4)")
    output_interval: Positive | None = setting(None, unit="s", doc="time between recorded samples, an integer "
                                               "multiple of step; none: 10 steps if that divides duration, else "
                                               "one step")
    integrator: Literal["rkmk4", "dop853"] = setting("rkmk4", doc="fixed-step Lie-group RK4, or the "
                                                     "high-accuracy reference")
    # SciPy raises an rtol below 100 eps (2.2e-14) to that with a warning: 1e-13 is the smallest it honours.
    rtol: Positive = setting(1e-12, doc="relative tolerance of dop853 (unused by rkmk4)", ge=1e-13, lt=1)
    # atol is the error allowed on a component at 0; below 1e-20 (far under the round-off of the others, ~1e-16)
    # the step only collapses (atol = 1e-300 fails at the first step).
    atol: Positive = setting(1e-12, doc="absolute tolerance of dop853 (unused by rkmk4)", ge=1e-20)
    on_slack: OnSlack = setting("stop", doc=ON_SLACK_DOC)

    #: Whether output_interval was given (else it is filled in from step; a limit on it then names step).
    _interval_given: bool = PrivateAttr(False)

    @model_validator(mode="after")
    def _whole_steps(self) -> SimulationTable:
        given = self._interval_given = self.output_interval is not None
        if self.output_interval is None:
            ten = 10.0 * self.step
            self.output_interval = ten if multiple(self.duration, ten) else self.step
        if not multiple(self.output_interval, self.step):
            r = self.output_interval / self.step
            raise fail(f"must be an integer multiple of step = {self.step!r} s, got {self.output_interval!r} s "
                       f"({r:.6g} steps)", at=("output_interval",))
        if not multiple(self.duration, self.output_interval):
            unit, name = (self.output_interval, "output_interval") if given else (self.step, "step")
            raise fail(f"must be an integer multiple of {name} = {unit!r} s, got {self.duration!r} s "
                       f"({self.duration / unit:.6g} {name.replace('_', ' ')}s)", at=("duration",))
        n_steps, _ = whole_steps(self.duration, self.step, self.output_interval)
        if n_steps > MAX_STEPS:
            raise fail(f"{self.step!r} s for {self.duration!r} s takes {n_steps:.3g} steps; the limit is "
                       f"{tol(MAX_STEPS)} (raise step or shorten duration)", at=("step",))
        return self


class MonteCarloPlaceholder(Table):
    """``[montecarlo]``: read only by ``cablequad montecarlo``, which validates it (its keys are listed with the
    other tables); a single run ignores it."""

    parameters: dict[str, Any] = setting({}, doc="the sampled keys and their distributions")
    convergence: dict[str, Any] = setting({}, doc="the convergence criterion")
