"""The experiment's configuration: the paper's vehicle, sensors, estimator, manoeuvre and both cases, and the
loader of ``scenarios/experiment.toml``.
"""

from __future__ import annotations

import dataclasses
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ...control import Geometric, GeometricPID, compile_controller
from ...errors import CablequadInputError
from ...model.params import Params
from ...model.state import State
from ...vehicle.rotors import Rotors

DEFAULT_SCENARIO = Path(__file__).resolve().parents[2] / "data" / "experiment.toml"  # scenarios/ links to it


def paper_vehicle() -> Params:
    """Sec. 6: m = 0.791 kg, J = diag(0.56, 0.56, 1.05) 1e-2 kg m^2, m_1 = 0.036 kg, l_1 = 0.7 m."""
    return Params(mass=0.791, inertia=[0.56e-2, 0.56e-2, 1.05e-2], link_masses=[0.036], link_lengths=[0.7])


@dataclass(frozen=True)
class MocapConfig:
    rate_hz: float = 30.0
    noise_std: float = 1e-3  # m per axis
    latency_s: float = 1.0 / 30.0
    dropout: float = 0.0  # probability a sample is lost


@dataclass(frozen=True)
class ImuConfig:
    rate_hz: float = 120.0
    gyro_noise_std: float = 0.005  # rad/s
    gyro_bias_std: float = 0.005  # rad/s, constant bias drawn once per run
    attitude_std_deg: float = 0.5


@dataclass(frozen=True)
class EstimatorConfig:
    accel_psd: float = 0.1  # m^2/s^3, quadrotor position filter
    link_accel_psd: float = 1.0  # m^2/s^3, cable-vector filter


@dataclass(frozen=True)
class Manoeuvre:
    hover: tuple = (0.0, 0.0, 0.0)  # m, x_d before the first step (e3 down)
    initial_swing_deg: float = 30.0  # payload released at rest this far from vertical ...
    swing_direction: tuple = (1.0, 0.0, 0.0)  # ... toward this horizontal direction
    steps: tuple = ((5.0, (0.5, 0.0, 0.0)),)  # (time s, new x_d m), in time order

    def x_desired(self, t: float) -> np.ndarray:
        xd = np.asarray(self.hover, float)
        for ts, pos in self.steps:
            if t >= ts - 1e-12:
                xd = np.asarray(pos, float)
        return xd


@dataclass(frozen=True)
class ExperimentConfig:
    params: Params = field(default_factory=paper_vehicle)
    rotors: Rotors = field(default_factory=Rotors)
    mocap: MocapConfig = field(default_factory=MocapConfig)
    imu: ImuConfig = field(default_factory=ImuConfig)
    estimator: EstimatorConfig = field(default_factory=EstimatorConfig)
    manoeuvre: Manoeuvre = field(default_factory=Manoeuvre)
    duration: float = 12.0  # s
    integrator_rate_hz: float = 1200.0
    control_rate_hz: float = 120.0
    seed: int = 0
    settle_threshold_deg: float = 3.0  # swing settling: deflection stays below this
    # The flown cable: 1 rigid link as in the paper, or ``cable_links`` equal links (a flexible cable) carrying
    # ``cable_mass`` (kg) spread over the inner mass points; the controllers' design model stays one link.
    cable_links: int = 1
    cable_mass: float = 0.0
    case_I: GeometricPID = field(default_factory=GeometricPID)
    # Paper-structure gains with the same k_x, k_v as Case I plus the first link's k_q, k_omega of Sec. 5
    # (Hurwitz for n = 1: spectral abscissa -0.51 1/s, against -0.06 without the link terms).
    case_II: Geometric = field(default_factory=lambda: Geometric(k_q=(11.01,), k_omega=(0.93,)))

    def plant_params(self) -> Params:
        """The simulated vehicle: ``params`` (the one-link design model) with its cable cut into
        ``cable_links`` equal links, the payload at the end and ``cable_mass`` on the inner points."""
        n = self.cable_links
        if n == 1:
            return self.params
        L, payload = float(self.params.link_lengths[0]), float(self.params.link_masses[0])
        return self.params.with_(link_lengths=np.full(n, L / n),
                                 link_masses=np.concatenate([np.full(n - 1, self.cable_mass / (n - 1)), [payload]]))

    def initial_state(self) -> State:
        """Hover at rest, the whole cable straight at the initial swing angle."""
        d = np.asarray(self.manoeuvre.swing_direction, float)
        d = d - d[2] * np.array([0.0, 0.0, 1.0])
        d /= np.linalg.norm(d)
        th = np.radians(self.manoeuvre.initial_swing_deg)
        q = np.sin(th) * d + np.cos(th) * np.array([0.0, 0.0, 1.0])
        n = self.cable_links
        return State(x=np.asarray(self.manoeuvre.hover, float), v=np.zeros(3), R=np.eye(3), Omega=np.zeros(3),
                     q=np.tile(q, (n, 1)), omega=np.zeros((n, 3)))

# ------------------------------------------------------------------------------------------------------------
# The scenario file
# ------------------------------------------------------------------------------------------------------------
def _err(where, what):
    return CablequadInputError(f"{where}: {what}")


def _num(tbl, key, where, default, *, positive=False, nonneg=False, unit=False):
    if key not in tbl:
        return default
    v = tbl[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v):
        raise _err(f"{where}.{key}", f"must be a finite number, got {v!r}")
    if positive and not v > 0:
        raise _err(f"{where}.{key}", f"must be > 0, got {v!r}")
    if nonneg and not v >= 0:
        raise _err(f"{where}.{key}", f"must be >= 0, got {v!r}")
    if unit and not 0 <= v < 1:
        raise _err(f"{where}.{key}", f"must be in [0, 1), got {v!r}")
    return float(v)


def _vec(v, where, size=3):
    if (not isinstance(v, list) or len(v) != size
            or not all(isinstance(a, (int, float)) and not isinstance(a, bool) for a in v)):
        raise _err(where, f"must be a list of {size} numbers, got {v!r}")
    return tuple(float(a) for a in v)


def _table(data, key, allowed):
    t = data.get(key, {})
    if not isinstance(t, dict):
        raise _err(f"experiment.{key}", "must be a table")
    unknown = sorted(set(t) - set(allowed))
    if unknown:
        raise _err(f"experiment.{key}.{unknown[0]}", f"unknown field; known: {', '.join(sorted(allowed))}")
    return t


def _controller(cls, tbl, where):
    names = {f.name for f in dataclasses.fields(cls)} - {"rate", "position_desired"}
    unknown = sorted(set(tbl) - names)
    if unknown:
        raise _err(f"{where}.{unknown[0]}", f"unknown field of {cls.__name__}")
    kw = {}
    for k, v in tbl.items():
        kw[k] = tuple(v) if isinstance(v, list) else v
        if k in ("b1_desired",):
            kw[k] = np.asarray(_vec(v, f"{where}.{k}"))
    try:
        return cls(**kw)
    except (TypeError, ValueError) as exc:
        raise _err(where, str(exc)) from None


def load_experiment(path=None, *, duration: float | None = None, seed: int | None = None) -> ExperimentConfig:
    """Read and validate an experiment file (default ``scenarios/experiment.toml``); overrides from the CLI."""
    path = Path(path) if path is not None else DEFAULT_SCENARIO
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise _err("--scenario", f"cannot read '{path}': No such file or directory") from None
    except tomllib.TOMLDecodeError as exc:
        raise _err("experiment", f"'{path}' is not valid TOML: {exc}") from None
    known = {"vehicle", "cable", "environment", "rotors", "timing", "mocap", "imu", "estimator", "manoeuvre",
             "case_I", "case_II"}
    for k in data:
        if k not in known:
            raise _err(f"experiment.{k}", f"unknown table; known: {', '.join(sorted(known))}")
    d = ExperimentConfig()
    p0 = d.params
    veh = _table(data, "vehicle", {"mass", "inertia"})
    cab = _table(data, "cable", {"payload_mass", "length", "links", "cable_mass"})
    links = cab.get("links", 1)
    if isinstance(links, bool) or not isinstance(links, int) or links < 1:
        raise _err("experiment.cable.links", f"must be an integer >= 1, got {links!r}")
    cable_mass = _num(cab, "cable_mass", "experiment.cable", 0.0, nonneg=True)
    if links > 1 and not cable_mass > 0:
        raise _err("experiment.cable.cable_mass", f"must be > 0 with links = {links} (the inner mass points)")
    env = _table(data, "environment", {"gravity"})
    params = Params(mass=_num(veh, "mass", "experiment.vehicle", p0.mass, positive=True),
                    inertia=np.asarray(_vec(veh["inertia"], "experiment.vehicle.inertia")) if "inertia" in veh
                    else p0.inertia,
                    link_masses=[_num(cab, "payload_mass", "experiment.cable", 0.036, positive=True)],
                    link_lengths=[_num(cab, "length", "experiment.cable", 0.7, positive=True)],
                    gravity=_num(env, "gravity", "experiment.environment", 9.81, positive=True))
    if np.any(np.asarray(params.inertia).diagonal() <= 0):
        raise _err("experiment.vehicle.inertia", "must be > 0")
    ro = _table(data, "rotors", {f.name for f in dataclasses.fields(Rotors)})
    r0 = Rotors()
    w = "experiment.rotors"
    rot_kw = dict(arm=_num(ro, "arm", w, r0.arm, positive=True), c_tf=_num(ro, "c_tf", w, r0.c_tf, positive=True),
                  thrust_min=_num(ro, "thrust_min", w, r0.thrust_min, nonneg=True),
                  thrust_max=_num(ro, "thrust_max", w, r0.thrust_max, positive=True),
                  tau=_num(ro, "tau", w, r0.tau, nonneg=True))
    if not rot_kw["thrust_max"] > rot_kw["thrust_min"]:
        raise _err(f"{w}.thrust_max", f"must be > thrust_min = {rot_kw['thrust_min']}")
    if 4 * rot_kw["thrust_max"] <= params.hover_thrust:
        raise _err(f"{w}.thrust_max", f"4 x {rot_kw['thrust_max']} N cannot lift the {params.hover_thrust:.3f} N "
                                      "of the vehicle and payload")
    rotors = Rotors(**rot_kw)
    ti = _table(data, "timing", {"duration", "integrator_rate_hz", "control_rate_hz", "seed",
                                 "settle_threshold_deg"})
    w = "experiment.timing"
    dur = _num(ti, "duration", w, d.duration, positive=True)
    irate = _num(ti, "integrator_rate_hz", w, d.integrator_rate_hz, positive=True)
    crate = _num(ti, "control_rate_hz", w, d.control_rate_hz, positive=True)
    if abs(irate / crate - round(irate / crate)) > 1e-9:
        raise _err(f"{w}.integrator_rate_hz", f"must be a multiple of control_rate_hz = {crate:g}")
    sd = ti.get("seed", d.seed)
    if isinstance(sd, bool) or not isinstance(sd, int) or sd < 0:
        raise _err(f"{w}.seed", f"must be an integer >= 0, got {sd!r}")
    thr = _num(ti, "settle_threshold_deg", w, d.settle_threshold_deg, positive=True)
    mo = _table(data, "mocap", {f.name for f in dataclasses.fields(MocapConfig)})
    w = "experiment.mocap"
    m0 = MocapConfig()
    mocap = MocapConfig(rate_hz=_num(mo, "rate_hz", w, m0.rate_hz, positive=True),
                        noise_std=_num(mo, "noise_std", w, m0.noise_std, nonneg=True),
                        latency_s=_num(mo, "latency_s", w, m0.latency_s, nonneg=True),
                        dropout=_num(mo, "dropout", w, m0.dropout, unit=True))
    if abs(crate / mocap.rate_hz - round(crate / mocap.rate_hz)) > 1e-9:
        raise _err(f"{w}.rate_hz", f"control_rate_hz = {crate:g} must be a multiple of it")
    im = _table(data, "imu", {f.name for f in dataclasses.fields(ImuConfig)})
    w = "experiment.imu"
    i0 = ImuConfig()
    imu = ImuConfig(rate_hz=_num(im, "rate_hz", w, i0.rate_hz, positive=True),
                    gyro_noise_std=_num(im, "gyro_noise_std", w, i0.gyro_noise_std, nonneg=True),
                    gyro_bias_std=_num(im, "gyro_bias_std", w, i0.gyro_bias_std, nonneg=True),
                    attitude_std_deg=_num(im, "attitude_std_deg", w, i0.attitude_std_deg, nonneg=True))
    if abs(imu.rate_hz - crate) > 1e-9:
        raise _err(f"{w}.rate_hz", f"must equal control_rate_hz = {crate:g} (the IMU thread runs the control)")
    es = _table(data, "estimator", {f.name for f in dataclasses.fields(EstimatorConfig)})
    w = "experiment.estimator"
    estimator = EstimatorConfig(accel_psd=_num(es, "accel_psd", w, 0.1, positive=True),
                                link_accel_psd=_num(es, "link_accel_psd", w, 1.0, positive=True))
    ma = _table(data, "manoeuvre", {"hover", "initial_swing_deg", "swing_direction", "steps"})
    w = "experiment.manoeuvre"
    m0 = Manoeuvre()
    hover = _vec(ma["hover"], f"{w}.hover") if "hover" in ma else m0.hover
    swing = _num(ma, "initial_swing_deg", w, m0.initial_swing_deg, nonneg=True)
    if swing >= 90:
        raise _err(f"{w}.initial_swing_deg", f"must be < 90, got {swing}")
    sdir = _vec(ma["swing_direction"], f"{w}.swing_direction") if "swing_direction" in ma else m0.swing_direction
    if np.hypot(sdir[0], sdir[1]) < 1e-9:
        raise _err(f"{w}.swing_direction", "must have a horizontal component")
    steps = m0.steps
    if "steps" in ma:
        if not isinstance(ma["steps"], list):
            raise _err(f"{w}.steps", "must be a list of {time, position} tables")
        steps, last = [], -np.inf
        for i, s in enumerate(ma["steps"]):
            wi = f"{w}.steps[{i}]"
            if not isinstance(s, dict) or set(s) != {"time", "position"}:
                raise _err(wi, "must be a table {time = s, position = [x1, x2, x3]}")
            ts = _num(s, "time", wi, 0.0, nonneg=True)
            if ts < last:
                raise _err(f"{wi}.time", "steps must be in time order")
            last = ts
            steps.append((ts, _vec(s["position"], f"{wi}.position")))
        steps = tuple(steps)
    manoeuvre = Manoeuvre(hover=hover, initial_swing_deg=swing, swing_direction=sdir, steps=steps)
    case_I = _controller(GeometricPID, _table(data, "case_I", [f.name for f in dataclasses.fields(GeometricPID)]),
                         "experiment.case_I")
    c2 = {"k_q": [11.01], "k_omega": [0.93], **data.get("case_II", {})}
    case_II = _controller(Geometric, c2, "experiment.case_II")
    try:
        compile_controller(case_II, params)
        compile_controller(case_I, params)
    except (ValueError, CablequadInputError) as exc:
        raise _err("experiment.case_II", str(exc)) from None
    if duration is not None:
        if not duration > 0:
            raise _err("--duration", f"must be > 0, got {duration}")
        dur = float(duration)
    if seed is not None:
        if seed < 0:
            raise _err("--seed", f"must be >= 0, got {seed}")
        sd = int(seed)
    return ExperimentConfig(params=params, rotors=rotors, mocap=mocap, imu=imu, estimator=estimator,
                            manoeuvre=manoeuvre, duration=dur, integrator_rate_hz=irate, control_rate_hz=crate,
                            seed=sd, settle_threshold_deg=thr, case_I=case_I, case_II=case_II, cable_links=links,
                            cable_mass=cable_mass)
