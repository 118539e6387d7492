"""The experiment's configuration: the paper's vehicle, rotors, sensors, estimator, manoeuvre and both cases, and
the loader of ``scenarios/experiment.toml``.

:class:`ExperimentConfig` is both the schema of that file (one table per field, every key declared once with
its unit and default) and the configuration :func:`~cablequad.studies.experiment.run_cases` consumes; the file is
validated through :func:`cablequad.schema.validate`, so a problem reads
``<file>: experiment.<table>.<key>: <what is wrong>``.
"""

from __future__ import annotations

import os
import tomllib
from pathlib import Path
from typing import Annotated, Any, ClassVar, NamedTuple

import numpy as np
from pydantic import PrivateAttr, field_validator, model_validator

from ...control import ControllerConfig, Geometric, GeometricPID, compile_controller
from ...control.design import PAPER_KOMEGA, PAPER_KQ
from ...control.tracking import feedforward_table, nominal
from ...errors import CablequadInputError, ScenarioError
from ...model.flatness import FlatState, Reference, flat_state
from ...model.params import Params
from ...model.state import State
from ...scenario.model import ReferenceTable
from ...scenario.tables import ON_SLACK_DOC, MassDrag, OnSlack, VehicleDrag, WindKeys
from ...schema import (
    Config,
    Flag,
    Fraction,
    Integer,
    NonNegative,
    Positive,
    Vec3,
    exactly,
    fail,
    input_error,
    setting,
    unknown_key,
    validate,
)
from ...simulation.kinds import Horizon
from ...simulation.rotors import RotorsTable

DEFAULT_SCENARIO = Path(__file__).resolve().parents[2] / "data" / "experiment.toml"  # scenarios/ links to it
# Relative misfit allowed between rates that must be whole multiples of each other (decimal rates in Hz).
RATE_TOL = 1e-9


class VehicleTable(Config, VehicleDrag):
    """``[vehicle]``: the quadrotor of Sec. 6 (mass with one battery, body-frame inertia diagonal) and its drag."""

    mass: Positive = setting(0.791, unit="kg", doc="quadrotor mass m")
    inertia: Annotated[tuple[Positive, ...], exactly(3)] = setting((0.56e-2, 0.56e-2, 1.05e-2), unit="kg m^2",
                                                                    doc="inertia J, body-frame diagonal")


class CableTable(Config, MassDrag):
    """``[cable]``: the payload on its cable; the controllers' design model is one link of ``length``. ``drag`` has
    one entry per simulated mass (``links``; the last is the payload's)."""

    payload_mass: Positive = setting(0.036, unit="kg", doc="m_1, the payload")
    length: Positive = setting(0.7, unit="m", doc="l_1, quadrotor to payload")
    links: Integer = setting(1, ge=1, doc="simulated links: 1 as in the paper; more fly a flexible cable")
    cable_mass: NonNegative = setting(0.0, unit="kg", doc="spread over the inner mass points when links > 1 "
                                      "(must be > 0 then)")

    @model_validator(mode="after")
    def _inner_masses(self) -> CableTable:
        if self.links > 1 and not self.cable_mass > 0:
            raise fail(f"must be > 0 with links = {self.links} (the inner mass points)", at=("cable_mass",))
        if self.drag is not None and len(self.drag) != self.links:
            raise fail(f"must have one entry per simulated mass (links = {self.links}), got {len(self.drag)}",
                       at=("drag",))
        return self


class EnvironmentTable(Config, WindKeys):
    """``[environment]``: gravity along +e3, and the wind (mean and Dryden gusts) the simulated vehicle flies in;
    the controllers' design model is in still air."""

    gravity: Positive = setting(9.81, unit="m/s^2", doc="g")


class TimingTable(Config):
    """``[timing]``: duration, the integrator and control rates, the noise seed and the settling threshold."""

    duration: Positive = setting(12.0, unit="s", doc="simulated time")
    integrator_rate_hz: Positive = setting(1200.0, unit="Hz", doc="RKMK4 steps per second, a multiple of "
                                           "control_rate_hz")
    control_rate_hz: Positive = setting(120.0, unit="Hz", doc="the IMU thread computes the control at this rate")
    seed: Integer = setting(0, ge=0, doc="numpy.random.default_rng seed of all sensor noise")
    settle_threshold_deg: Positive = setting(3.0, unit="deg", doc="swing settling: the deflection stays below "
                                             "this")
    on_slack: OnSlack = setting("stop", doc=ON_SLACK_DOC)

    @model_validator(mode="after")
    def _whole_ticks(self) -> TimingTable:
        r = self.integrator_rate_hz / self.control_rate_hz
        if abs(r - round(r)) > RATE_TOL:
            raise fail(f"must be a multiple of control_rate_hz = {self.control_rate_hz:g}",
                       at=("integrator_rate_hz",))
        return self


class MocapConfig(Config):
    """``[mocap]``: the Vicon system, quadrotor and payload positions."""

    rate_hz: Positive = setting(30.0, unit="Hz", doc="the Vicon thread's rate")
    noise_std: NonNegative = setting(1e-3, unit="m", doc="white Gaussian noise per axis")
    latency_s: NonNegative = setting(1.0 / 30.0, unit="s", doc="delivery delay, rounded to whole steps")
    dropout: Fraction = setting(0.0, doc="probability that a sample is lost")


class ImuConfig(Config):
    """``[imu]``: the 3DM-GX3 (gyro and attitude estimate)."""

    rate_hz: Positive = setting(120.0, unit="Hz", doc="must equal control_rate_hz")
    gyro_noise_std: NonNegative = setting(0.005, unit="rad/s", doc="white gyro noise")
    gyro_bias_std: NonNegative = setting(0.005, unit="rad/s", doc="constant gyro bias, drawn once per run")
    attitude_std_deg: NonNegative = setting(0.5, unit="deg", doc="white error of the attitude estimate")


class EstimatorConfig(Config):
    """``[estimator]``: the constant-velocity Kalman filters of the Vicon thread."""

    accel_psd: Positive = setting(0.1, unit="m^2/s^3", doc="quadrotor position filter")
    link_accel_psd: Positive = setting(1.0, unit="m^2/s^3", doc="cable vector (payload - quadrotor) filter")
    true_state: Flag = setting(False, doc="the controllers see the true state (x, v, R, Omega and the quadrotor-to-"
                               "payload direction) instead of the estimates; the sensors still run")


class Step(NamedTuple):
    """One step of the set point: ``{ time = s, position = [x1, x2, x3] }``."""

    time: NonNegative
    position: Vec3


class Manoeuvre(Config):
    """``[manoeuvre]``: hover at ``hover`` with the payload released at rest off vertical, then steps of x_d."""

    hover: Vec3 = setting((0.0, 0.0, 0.0), unit="m", doc="x_d before the first step (e3 down)")
    initial_swing_deg: NonNegative = setting(30.0, unit="deg", lt=90, doc="the payload is released at rest this "
                                             "far from vertical ...")
    swing_direction: Vec3 = setting((1.0, 0.0, 0.0), doc="... toward this horizontal direction")
    steps: tuple[Step, ...] = setting((Step(5.0, (0.5, 0.0, 0.0)),), doc="(time s, new x_d m), in time order")

    @field_validator("swing_direction")
    @classmethod
    def _horizontal(cls, d: tuple) -> tuple:
        if np.hypot(d[0], d[1]) < 1e-9:
            raise fail("must have a horizontal component")
        return d

    @field_validator("steps")
    @classmethod
    def _in_order(cls, steps: tuple) -> tuple:
        for i in range(1, len(steps)):
            if steps[i].time < steps[i - 1].time:
                raise fail("steps must be in time order", at=(i, "time"))
        return steps

    def x_desired(self, t: float) -> np.ndarray:
        """The set point at time ``t`` (s): the last step at or before ``t``."""
        xd = np.asarray(self.hover, float)
        for ts, pos in self.steps:
            if t >= ts - 1e-12:  # a step at ts takes effect at the tick of ts despite round-off in t
                xd = np.asarray(pos, float)
        return xd


# Keys of a controller table the experiment sets itself (the set point follows the manoeuvre, the law runs at
# the control rate).
_SET_BY_EXPERIMENT = ("kind", "position_desired", "rate")


def _case_table(cls: type[ControllerConfig], value: Any, defaults: dict) -> Any:
    """A case's controller table: the keys of ``cls`` less those the experiment sets, ``defaults`` filled in."""
    if not isinstance(value, dict):
        return value
    known = [k for k in cls.model_fields if k not in _SET_BY_EXPERIMENT]
    for key in value:
        if key not in known:
            raise fail(unknown_key(key, known), at=(key,))
    return {**defaults, **value}


def _read(table: str, key: str) -> property:
    """A read-only attribute for ``<table>.<key>`` (the names the loop and the summary read)."""
    return property(lambda self: getattr(getattr(self, table), key), doc=f"``{table}.{key}``")


class ExperimentConfig(Config):
    """The experiment file (``scenarios/experiment.toml``) of Sec. 6, one table per field; every table may be left out.

    Errors read ``experiment.<table>.<key>: <what is wrong>``; the tables are checked against each other (the rotors
    lift the vehicle, the mocap and IMU rates fit the control rate, both cases compile for the design model).
    """

    error_root = "experiment"

    vehicle: VehicleTable = setting(VehicleTable(), doc="the quadrotor")
    cable: CableTable = setting(CableTable(), doc="the payload and cable")
    environment: EnvironmentTable = setting(EnvironmentTable(), doc="gravity and the wind")
    rotors: RotorsTable = setting(RotorsTable(), doc="the rotor set")
    timing: TimingTable = setting(TimingTable(), doc="time and rates")
    mocap: MocapConfig = setting(MocapConfig(), doc="motion capture")
    imu: ImuConfig = setting(ImuConfig(), doc="the IMU")
    estimator: EstimatorConfig = setting(EstimatorConfig(), doc="the Vicon thread's filters")
    manoeuvre: Manoeuvre = setting(Manoeuvre(), doc="the set point and the release (without a [reference])")
    reference: ReferenceTable | None = setting(None, doc="the payload's reference path (the scenario's "
                                               "[reference] keys); it replaces the manoeuvre: the run starts on it")
    case_I: GeometricPID = setting(GeometricPID(), doc="Case I: the quadrotor-only geometric PID (Sec. 6); kind, "
                                   "position_desired and rate are set by the experiment")
    # Paper-structure gains with the same k_x, k_v as Case I plus the first link's k_q, k_omega of Sec. 5
    # (Hurwitz for n = 1: spectral abscissa -0.51 1/s, against -0.06 without the link terms).
    case_II: Geometric = setting(Geometric(k_q=PAPER_KQ[:1], k_omega=PAPER_KOMEGA[:1]),
                                 doc="Case II: the proposed controller, designed for one link "
                                 "(k_q, k_omega default to the first link's of Sec. 5); kind, position_desired and "
                                 "rate are set by the experiment")

    @field_validator("case_I", mode="before")
    @classmethod
    def _case_I(cls, value: Any) -> Any:
        return _case_table(GeometricPID, value, {})

    @field_validator("case_II", mode="before")
    @classmethod
    def _case_II(cls, value: Any) -> Any:
        return _case_table(Geometric, value, {"k_q": PAPER_KQ[:1], "k_omega": PAPER_KOMEGA[:1]})

    # The folder relative file names of ``[reference]`` are read from (the experiment file's); None: the working
    # directory. Set by load_experiment and kept by with_.
    _base_dir: Path | None = PrivateAttr(default=None)

    def with_(self, **changes: Any) -> ExperimentConfig:
        """A validated copy with some tables replaced (reading ``[reference]`` files from the same folder).

        Parameters
        ----------
        **changes
            Tables to replace, by field name.

        Returns
        -------
        ExperimentConfig
            The copy.
        """
        out = super().with_(**changes)
        out._base_dir = self._base_dir
        return out

    @model_validator(mode="after")
    def _consistent(self) -> ExperimentConfig:
        crate, params = self.timing.control_rate_hz, self.params
        if 4 * self.rotors.thrust_max <= params.hover_thrust:
            raise fail(f"4 x {self.rotors.thrust_max} N cannot lift the {params.hover_thrust:.3f} N of the vehicle "
                       "and payload", at=("rotors", "thrust_max"))
        r = crate / self.mocap.rate_hz
        if abs(r - round(r)) > RATE_TOL:
            raise fail(f"control_rate_hz = {crate:g} must be a multiple of it", at=("mocap", "rate_hz"))
        if abs(self.imu.rate_hz - crate) > RATE_TOL:
            raise fail(f"must equal control_rate_hz = {crate:g} (the IMU thread runs the control)",
                       at=("imu", "rate_hz"))
        for case in ("case_I", "case_II"):
            try:
                compile_controller(getattr(self, case), params)
            except ScenarioError as exc:  # a key of the case: "controller.<key>"
                raise fail(exc.reason, at=(case, *exc.field.split(".")[1:])) from None
            except (ValueError, CablequadInputError) as exc:
                raise fail(str(exc), at=(case,)) from None
        if self.reference is not None and self.manoeuvre != Manoeuvre():
            raise fail("not used with a [reference] (the run starts on the reference and follows it); leave "
                       "[manoeuvre] out", at=("manoeuvre",))
        return self

    # ---- what the loop reads ----
    @property
    def params(self) -> Params:
        """The controllers' design model: the vehicle with one link carrying the payload."""
        return Params(mass=self.vehicle.mass, inertia=np.asarray(self.vehicle.inertia),
                      link_masses=np.array([self.cable.payload_mass]), link_lengths=np.array([self.cable.length]),
                      gravity=self.environment.gravity)

    duration: ClassVar[property] = _read("timing", "duration")
    integrator_rate_hz: ClassVar[property] = _read("timing", "integrator_rate_hz")
    control_rate_hz: ClassVar[property] = _read("timing", "control_rate_hz")
    seed: ClassVar[property] = _read("timing", "seed")
    settle_threshold_deg: ClassVar[property] = _read("timing", "settle_threshold_deg")
    on_slack: ClassVar[property] = _read("timing", "on_slack")
    cable_links: ClassVar[property] = _read("cable", "links")

    def plant_params(self) -> Params:
        """The simulated vehicle: ``params`` on ``cable.links`` links, with drag, in the wind.

        Its cable is cut into ``cable.links`` equal links, with the drag of ``[vehicle]`` and ``[cable]`` and the
        wind of ``[environment]``. The payload is at the end of the last link and ``cable.cable_mass`` is shared
        by the inner points; with one link, no drag and no wind it equals ``params``.

        Returns
        -------
        cablequad.model.params.Params
            Masses in kg, lengths in m (each ``cable.length / links``), inertia in kg m^2.
        """
        n, params = self.cable.links, self.params
        if n > 1:
            L, payload = self.cable.length, self.cable.payload_mass
            params = params.with_(link_lengths=np.full(n, L / n), link_masses=np.concatenate(
                [np.full(n - 1, self.cable.cable_mass / (n - 1)), [payload]]))
        return params.with_(vehicle_drag=np.asarray(self.vehicle.drag, dtype=float),
                            cable_drag=self.cable.drag_coefficients(n), wind=self.environment.wind_model())

    def bound_reference(self) -> Reference | None:
        """The ``[reference]`` bound to the plant's ``cable.links`` links.

        Its curve is smooth to the order the plant's flat map needs, ``2 links + 4``, which also serves the one-link
        design model (:meth:`design_reference`).

        Returns
        -------
        cablequad.model.flatness.Reference or None
            The payload path (m, inertial frame, e3 down); None without a ``[reference]``.

        Raises
        ------
        ScenarioError
            ``reference.<key>`` where the path cannot be built (e.g. a ``python`` function that fails).
        """
        if self.reference is None:
            return None
        return Reference.bind(self.reference, self.cable.links, self._base_dir)

    def flat_start(self, reference: Reference) -> FlatState:
        """The plant's flat state and inputs at ``t = 0`` on ``reference`` (where a run with a reference starts).

        Parameters
        ----------
        reference : cablequad.model.flatness.Reference
            The payload path, bound to the plant's links (:meth:`bound_reference`).

        Returns
        -------
        cablequad.model.flatness.FlatState
            State, thrust ``f`` (N) and moment ``M`` (N m, body frame) of :func:`~cablequad.model.flatness.flat_state`.
        """
        plant = self.plant_params()
        return flat_state(plant, reference.curve(np.zeros(1), 2 * plant.n + 4)[:, 0], b1d=reference.heading)

    def check_reference(self) -> None:
        """Refuse a ``[reference]`` the vehicle cannot fly, before any run (:mod:`cablequad.control.tracking`).

        Case II is compiled with the run's horizon (its feed-forward on the one-link design model, checked on the
        control ticks ``k / control_rate_hz``); a plant of several links is checked on the same grid; Case I, which
        follows the point ``cable.length`` above the payload's reference, needs nothing more.

        Raises
        ------
        ScenarioError
            ``reference: <quantity, link and time>`` (a slack link, a non-positive thrust, a link beyond
            ``case_II.max_link_angle``, a thrust axis along the heading), or ``reference.<key>``.
        """
        reference = self.bound_reference()
        if reference is None:
            return
        compile_controller(self.case_II, self.params, self.horizon(self.design_reference(reference)))
        plant = self.plant_params()
        if plant.n > 1:
            feedforward_table(nominal(plant), reference, self.duration, 1.0 / self.control_rate_hz)

    @staticmethod
    def design_reference(reference: Reference) -> Reference:
        """The same payload curve as the one-link design model's reference.

        Parameters
        ----------
        reference : cablequad.model.flatness.Reference
            The path bound to the plant (:meth:`bound_reference`).

        Returns
        -------
        cablequad.model.flatness.Reference
            ``reference`` with ``n = 1``: the feed-forward then takes orders ``0..6`` of the same curve.
        """
        return Reference(path=reference.path, curve=reference.curve, n=1)

    def horizon(self, reference: Reference | None) -> Horizon:
        """What a law compiled for this experiment knows of its run (:class:`~cablequad.simulation.kinds.Horizon`).

        RKMK4 at ``1 / integrator_rate_hz``; the loop samples the law with zero-order hold at the control ticks.

        Parameters
        ----------
        reference : cablequad.model.flatness.Reference or None
            The reference the law follows (the design model's), or None.

        Returns
        -------
        cablequad.simulation.kinds.Horizon
            ``duration`` (s), ``step`` (s), ``sample_interval = 1 / control_rate_hz`` (s) and the reference.
        """
        return Horizon(duration=self.duration, step=1.0 / self.integrator_rate_hz,
                       sample_interval=1.0 / self.control_rate_hz, reference=reference)

    def initial_state(self) -> State:
        """Where the run starts: on the ``[reference]``, or released from hover.

        With a reference, the plant's flat state at ``t = 0``; otherwise hover at rest with the whole cable straight
        at the initial swing angle.

        Returns
        -------
        cablequad.model.state.State
            With a reference, :meth:`flat_start`'s state. Otherwise ``x = manoeuvre.hover`` (m, inertial frame, e3
            down), ``v = 0``, ``R = I``, ``Omega = 0``, and every ``q_i`` at ``manoeuvre.initial_swing_deg`` from e3
            towards the horizontal ``manoeuvre.swing_direction``, ``omega_i = 0``.
        """
        reference = self.bound_reference()
        if reference is not None:
            return self.flat_start(reference).state
        d = np.asarray(self.manoeuvre.swing_direction, float)
        d = d - d[2] * np.array([0.0, 0.0, 1.0])
        d /= np.linalg.norm(d)
        th = np.radians(self.manoeuvre.initial_swing_deg)
        q = np.sin(th) * d + np.cos(th) * np.array([0.0, 0.0, 1.0])
        n = self.cable.links
        return State(x=np.asarray(self.manoeuvre.hover, float), v=np.zeros(3), R=np.eye(3), Omega=np.zeros(3),
                     q=np.tile(q, (n, 1)), omega=np.zeros((n, 3)))


def paper_vehicle() -> Params:
    """The vehicle of Sec. 6, as the one-link design model of the default experiment.

    Returns
    -------
    cablequad.model.params.Params
        m = 0.791 kg, J = diag(0.56, 0.56, 1.05) 1e-2 kg m^2, m_1 = 0.036 kg, l_1 = 0.7 m.
    """
    return ExperimentConfig().params


def load_experiment(path: str | os.PathLike | None = None, *, duration: float | None = None,
                    seed: int | None = None) -> ExperimentConfig:
    """Read and validate an experiment file, with the command line's overrides.

    Parameters
    ----------
    path : str or os.PathLike, optional
        The TOML file; default ``scenarios/experiment.toml`` (the packaged copy).
    duration : float, optional
        Replaces ``timing.duration``, s (> 0).
    seed : int, optional
        Replaces ``timing.seed`` (>= 0), the seed of the sensor noise.

    Returns
    -------
    ExperimentConfig
        The validated configuration.

    Raises
    ------
    CablequadInputError
        When the file cannot be read, or ``duration`` / ``seed`` is out of range; a problem in the file (also a
        ``[reference]`` the vehicle cannot fly within the duration, :meth:`ExperimentConfig.check_reference`) is a
        :class:`~cablequad.errors.ScenarioError` ``<file>: experiment.<path>: <what is wrong>``.
    """
    path = Path(path) if path is not None else DEFAULT_SCENARIO
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise CablequadInputError(f"--scenario: cannot read '{path}': No such file or directory") from None
    except tomllib.TOMLDecodeError as exc:
        raise input_error("experiment", f"invalid TOML: {exc}", path) from None
    config = validate(ExperimentConfig, data, root="experiment", source=path)
    config._base_dir = path.parent
    timing = {}
    if duration is not None:
        if not duration > 0:
            raise CablequadInputError(f"--duration: must be > 0, got {duration}")
        timing["duration"] = float(duration)
    if seed is not None:
        if seed < 0:
            raise CablequadInputError(f"--seed: must be >= 0, got {seed}")
        timing["seed"] = int(seed)
    config = config.with_(timing=config.timing.with_(**timing)) if timing else config
    try:
        config.check_reference()
    except ScenarioError as exc:
        raise input_error(f"experiment.{exc.field}", exc.reason, path) from None
    return config
