"""The whole scenario: the file's schema with its checks across tables, and the validated :class:`Scenario`."""

from __future__ import annotations

import copy
import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, Union

import numpy as np
from pydantic import Field, model_validator

from ..control import CONTROLLER_CONFIGS, ControllerConfig, OpenLoop, compile_controller
from ..errors import ScenarioError
from ..model.dynamics.fast import stage_nodes
from ..model.flatness import Reference, flat_state
from ..model.params import Params
from ..model.paths import PATH_CONFIGS, PathConfig
from ..model.state import State
from ..schema import MAX_STEPS, MEMORY_BUDGET, Table, fail, input_error, multiple, setting, size_text, tol, whole_steps
from ..simulation.kinds import Horizon, kind_of_config
from ..simulation.samples import Samples
from .tables import (
    CableTable,
    EnvironmentTable,
    InitialTable,
    MonteCarloPlaceholder,
    SimulationTable,
    VehicleTable,
    per_link,
)

# |q_i . omega_i| allowed, relative to max(1, |omega_i|) (eqn:qidot asks for 0): 12-digit decimals of a unit
# vector are unit to ~1e-12, so this forgives round-off and still refuses a real mistake.
PERPENDICULAR_TOL = 1e-9

if TYPE_CHECKING:  # the union of the registered kinds, built at import: statically, one controller configuration
    ControllerTable = ControllerConfig
    ReferenceTable = PathConfig
else:
    ControllerTable = Annotated[Union[CONTROLLER_CONFIGS], Field(discriminator="kind")]
    ReferenceTable = Annotated[Union[PATH_CONFIGS], Field(discriminator="kind")]


class ScenarioModel(Table):
    """The whole scenario file. Whole tables may be left out except ``[vehicle]``, ``[cable]`` and
    ``[simulation]``; without ``[initial]`` the run starts at the hanging equilibrium, without ``[controller]`` in
    open loop at hover thrust. When a ``[controller]`` table is given, its ``kind`` is required."""

    vehicle: VehicleTable = setting(doc="the quadrotor")
    cable: CableTable = setting(doc="the links")
    environment: EnvironmentTable = Field(default_factory=EnvironmentTable, description="gravity, disturbances")
    initial: InitialTable = Field(default_factory=InitialTable, description="the initial state")
    controller: ControllerTable = Field(default_factory=OpenLoop, description="the controller")
    reference: ReferenceTable | None = Field(default=None, description="the payload's reference path; none: the "
                                             "controller's set point")
    simulation: SimulationTable = setting(doc="the integration")
    montecarlo: MonteCarloPlaceholder = Field(default_factory=MonteCarloPlaceholder,
                                              description="distributions for cablequad montecarlo")

    @model_validator(mode="after")
    def _initial_links_fit_cable(self) -> ScenarioModel:
        n = len(self.cable.link_masses)
        for name in ("link_directions", "link_angular_velocities"):
            given = getattr(self.initial, name)
            if given is not None and len(given) != n:
                raise fail(per_link(n, len(given)), at=("initial", name))
        if self.initial.from_reference and self.reference is None:
            raise fail("needs a [reference] table (the path to start on)", at=("initial", "from_reference"))
        sim = self.simulation
        rate = getattr(self.controller, "rate", None)
        if rate is not None:
            if sim.integrator != "rkmk4":
                raise fail(f"a sampled controller runs on integrator 'rkmk4' only (the dop853 reference integrates "
                           f"continuous-time laws), got simulation.integrator = {sim.integrator!r}",
                           at=("controller", "rate"))
            if 1.0 / rate > MAX_STEPS * sim.step:
                raise fail(f"the control period 1/rate = {1.0 / rate:.3g} s is more than {tol(MAX_STEPS)} steps of "
                           f"simulation.step = {sim.step!r} s", at=("controller", "rate"))
            if not multiple(1.0 / rate, sim.step):
                raise fail(f"the control period 1/rate = {1.0 / rate!r} s must be an integer multiple of "
                           f"simulation.step = {sim.step!r} s", at=("controller", "rate"))
        assert sim.output_interval is not None  # SimulationTable fills it in when it validates
        n_steps, spo = whole_steps(sim.duration, sim.step, sim.output_interval)
        samples = n_steps // spo + 1
        need = Samples.nbytes(samples, n, 0)
        if need > MEMORY_BUDGET:
            name = "output_interval" if sim._interval_given else "step"
            raise fail(f"{sim.output_interval!r} s between samples for {sim.duration!r} s keeps {samples:.3g} samples "
                       f"({size_text(need)}); the limit is {size_text(MEMORY_BUDGET)} (raise output_interval)",
                       at=("simulation", name))
        gusts = 24 * stage_nodes(n_steps) if self.environment.turbulence is not None else 0
        if gusts > MEMORY_BUDGET:
            raise fail(f"the gusts of {sim.duration!r} s at step = {sim.step!r} s take {size_text(gusts)} (a wind node "
                       f"at every RKMK4 stage time); the limit is {size_text(MEMORY_BUDGET)} (raise step or shorten "
                       "duration)", at=("environment", "turbulence"))
        for i, (q, w) in enumerate(zip(*self.initial.links(n))):
            along = float(np.dot(q, w))
            if abs(along) > PERPENDICULAR_TOL * max(1.0, float(np.linalg.norm(w))):
                raise fail(f"must be perpendicular to link_directions[{i}] (q . omega = 0, eqn:qidot), "
                           f"got q . omega = {along!r}", at=("initial", "link_angular_velocities", i))
        return self


@dataclass(frozen=True)
class SimulationConfig:
    """How to integrate: the validated ``[simulation]`` table (times in s).

    ``output_interval`` is a whole number of steps and ``duration`` a whole number of output intervals (checked
    when the scenario is validated; ``docs/scenario-keys.md`` gives the keys' defaults and bounds).

    Parameters
    ----------
    duration : float
        Simulated time, s.
    step : float
        Integrator step, s (fixed for ``rkmk4``; the initial step for ``dop853``).
    output_interval : float
        Time between recorded samples, s.
    integrator : str
        ``"rkmk4"`` (fixed-step Lie-group RK4) or ``"dop853"`` (high-accuracy reference).
    rtol : float
        Relative tolerance of ``dop853``.
    atol : float
        Absolute tolerance of ``dop853``.
    on_slack : str, optional
        ``"stop"`` (a rod in compression ends the run, ``cable_slack``) or ``"continue"`` (the rigid-rod model goes
        on; the slack intervals are recorded), see ``docs/tension-and-slack.md``.
    """

    duration: float
    step: float
    output_interval: float
    integrator: str
    rtol: float
    atol: float
    on_slack: str = "stop"

    @property
    def n_steps(self) -> int:
        """Number of integrator steps in ``duration`` (:func:`cablequad.schema.whole_steps`)."""
        return whole_steps(self.duration, self.step, self.output_interval)[0]

    @property
    def steps_per_output(self) -> int:
        """Number of integrator steps between recorded samples (:func:`cablequad.schema.whole_steps`)."""
        return whole_steps(self.duration, self.step, self.output_interval)[1]


@dataclass(frozen=True, eq=False)
class Scenario:
    """A validated scenario: the model, the initial state, the controller and the integration settings.

    Built by :func:`~cablequad.scenario.load.scenario_from_dict` and the functions that read files; two scenarios
    are equal when their ``data`` are.

    Parameters
    ----------
    params : cablequad.model.params.Params
        The model parameters (m, J, m_i, l_i, g, Delta_x, Delta_R; SI units, e3 down).
    initial : cablequad.model.state.State
        The initial state (x, v in the inertial frame; R; Omega in the body frame; q_i, omega_i).
    controller : cablequad.control.ControllerConfig
        The controller configuration, e.g. :class:`~cablequad.control.OpenLoop`, with its model-dependent defaults
        resolved (:meth:`~cablequad.control.ControllerConfig.resolve`).
    simulation : SimulationConfig
        The integration settings.
    reference : cablequad.model.flatness.Reference or None
        The payload's reference path bound to the chain (``[reference]``), checked feasible on the controller's
        time grid, or None.
    source : pathlib.Path or None
        The file it was read from, if any (it prefixes error messages).
    data : dict
        The validated scenario with every default filled in, as plain JSON-serialisable Python (dicts, lists,
        floats, strings; ``vehicle.inertia`` always as a 3x3 list); ``scenario_from_dict(data)`` gives this
        scenario back.
    raw : dict
        The input as given, before defaults; :meth:`with_overrides` edits it, so that defaults computed from
        other keys (hover thrust, output interval) follow the change.
    """

    params: Params
    initial: State
    controller: ControllerConfig
    simulation: SimulationConfig
    source: Path | None
    data: dict
    raw: dict = field(repr=False)
    reference: Reference | None = None

    def __eq__(self, other):
        if not isinstance(other, Scenario):
            return NotImplemented
        return self.data == other.data

    def with_overrides(self, **dotted: Any) -> Scenario:
        """A copy with some keys replaced and validated again.

        E.g. ``with_overrides(simulation__duration=1.0)`` or ``with_overrides(**{"simulation.duration": 1.0})``.

        Parameters
        ----------
        **dotted : Any
            Values by dotted key below ``scenario`` (``__`` stands for ``.``); plain Python (floats, lists), as in a
            TOML file, in the key's unit.

        Returns
        -------
        Scenario
            The new scenario, with the same ``source``; defaults computed from other keys follow the change.
        """
        from .load import _scenario_from_raw

        raw, depth = self._merged(dotted, share=False)
        return _scenario_from_raw(raw, self.source, depth=depth)  # raw is a fresh copy: kept as it is

    def check_overrides(self, **dotted: Any) -> None:
        """Raise what :meth:`with_overrides` would raise for ``dotted``, keeping nothing.

        A campaign checks each sample this way before anything runs. The scenario it builds shares the unchanged
        tables with this one's ``raw`` instead of copying them, and is dropped.

        Parameters
        ----------
        **dotted : Any
            Values by dotted key below ``scenario``, as for :meth:`with_overrides`.

        Raises
        ------
        cablequad.errors.ScenarioError
            The new scenario's first problem.
        """
        from .load import _scenario_from_raw

        raw, depth = self._merged(dotted, share=True)
        _scenario_from_raw(raw, self.source, depth=depth)

    def _merged(self, dotted: dict, share: bool) -> tuple[dict, int]:
        """``raw`` with the dotted keys replaced, and how deeply it nests as far as a check needs (this scenario's
        raw passed the depth limit, so only the new values count; they are measured before they are copied).
        ``share``: only the tables on the keys' paths are copied (the rest is this scenario's, not to be
        modified); else all of it, and the new values, are."""
        from .load import MAX_DEPTH, _depth

        paths = [(key.replace("__", ".").split("."), value) for key, value in dotted.items()]
        depth = max([len(keys) + _depth(value) for keys, value in paths], default=0)
        raw = dict(self.raw) if share else copy.deepcopy(self.raw)
        if depth > MAX_DEPTH:
            return raw, depth
        for (*tables, leaf), value in paths:
            node = raw
            for name in tables:
                child = node.get(name)
                child = {} if not isinstance(child, dict) else dict(child) if share else child
                node[name] = child
                node = child
            node[leaf] = value if share else copy.deepcopy(value)  # a new scenario shares nothing with the caller
        return raw, depth


def build(model: ScenarioModel, raw: dict, source: Path | None) -> Scenario:
    """The :class:`Scenario` of a validated file; the controller's model-dependent defaults are resolved here
    (a default that does not fit the model is reported as ``scenario.controller.<key>``)."""
    vehicle, cable, env, ini, sim = model.vehicle, model.cable, model.environment, model.initial, model.simulation
    params = Params(
        mass=vehicle.mass, inertia=vehicle.inertia_matrix(), link_masses=np.asarray(cable.link_masses),
        link_lengths=np.asarray(cable.link_lengths), gravity=env.gravity,
        force_disturbance=np.asarray(env.force_disturbance), moment_disturbance=np.asarray(env.moment_disturbance),
        vehicle_drag=np.asarray(vehicle.drag, dtype=float), cable_drag=cable.drag_coefficients(len(cable.link_masses)),
        wind=env.wind_model(),
    )
    assert sim.output_interval is not None  # SimulationTable fills it in when it validates
    simulation = SimulationConfig(duration=sim.duration, step=sim.step, output_interval=sim.output_interval,
                                  integrator=sim.integrator, rtol=sim.rtol, atol=sim.atol, on_slack=sim.on_slack)
    try:
        controller = model.controller.resolve(params)
        reference = None
        if model.reference is not None:
            reference = Reference.bind(model.reference, params.n, None if source is None else source.parent)
        # (a controller written in Python has no compiled law: its reference is checked as its run starts)
        compiled = not hasattr(controller, "python_law")
        if compiled and (reference is not None or kind_of_config(controller).needs_reference):
            # Compiled here for what only the model and the law decide: whether the kind and the reference go
            # together, and the reference's feasibility on the law's time grid (control.tracking; the table is
            # kept for the run).
            compile_controller(controller, params, Horizon(duration=sim.duration, step=sim.step,
                                                           integrator=sim.integrator, reference=reference))
    except ScenarioError as exc:
        raise input_error(f"scenario.{exc.field}", exc.reason, source) from None
    if ini.from_reference:
        assert reference is not None  # ScenarioModel refuses from_reference without a reference
        start = flat_state(params, reference.curve(np.zeros(1), 2 * params.n + 4)[:, 0], b1d=reference.heading)
        initial = start.state
        q, w = initial.q.tolist(), initial.omega.tolist()
    else:
        q, w = ini.links(params.n)
        initial = State(x=np.asarray(ini.position), v=np.asarray(ini.velocity), R=np.asarray(ini.attitude),
                        Omega=np.asarray(ini.angular_velocity), q=np.asarray(q), omega=np.asarray(w))
    data = {
        "vehicle": {"mass": vehicle.mass, "inertia": params.inertia.tolist(), "drag": list(vehicle.drag)},
        "cable": {**cable.model_dump(mode="json"), "drag": params.cable_drag.tolist()},
        "environment": env.model_dump(mode="json"),
        "initial": ({"from_reference": True} if ini.from_reference else
                    {**ini.model_dump(mode="json"), "link_directions": q, "link_angular_velocities": w}),
        "controller": controller.model_dump(mode="json"),
        "simulation": dataclasses.asdict(simulation),
    }
    if model.reference is not None:
        data["reference"] = model.reference.model_dump(mode="json")
    return Scenario(params=params, initial=initial, controller=controller, simulation=simulation,
                    source=source, data=data, raw=raw, reference=reference)  # data: built afresh above
