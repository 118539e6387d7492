"""The paper's experiment (Sec. 6) emulated in software: Case I (quadrotor-only geometric PID) against Case II
(the proposed cable controller), on the 0.791 kg quadrotor with a 36 g payload on a 0.7 m cable.

The loop (:func:`run_experiment`) is what the vehicle's computer does, around a plant integrated by RKMK4:

- the plant (one rigid link as in the paper, or ``cable_links`` links: a flexible cable, while the controllers
  keep their one-link design model and see the quadrotor-to-payload chord) is driven by the thrusts the four
  rotors *produce* (:mod:`.vehicle.rotors`, kind
  ``ROTOR_INPUT``: saturated commands through an exactly integrated first-order motor lag), integrated at
  ``h = 1/1200 s`` by the compiled loop of :func:`cablequad.simulation.steps_for`, one control period at a time;
- the sensors (:mod:`.vehicle.sensors`) sample the truth on their own grids: motion capture (30 Hz, noise,
  latency, dropouts) and IMU (120 Hz: gyro with bias and noise, a noisy attitude estimate);
- the Vicon thread (:class:`.vehicle.MocapEstimator`) filters each delivered sample at its time stamp and
  predicts ``x, v, q_1, omega_1`` to the control instant;
- at 120 Hz the controller sees only the *estimated* state: its compiled law gives ``(f, M)``, its integral
  states take a forward-Euler step, and the allocation ``T = B^-1 [f; M]`` (saturated) is held for the period.

The estimator is initialised from one motion-capture sample at ``t = 0`` (as if it had been tracking before the
payload was released); the rotors start at the hover thrust ``M00 g / 4``.

Manoeuvre: hover at ``x_d`` with the payload released at rest from ``initial_swing_deg`` off vertical, then
piecewise-constant steps of ``x_d`` (written into the controller's ``cp`` at the switch time).

:func:`load_experiment` reads ``scenarios/experiment.toml`` (its own tables, validated here; see that file);
:func:`run_cases` runs both cases; :func:`write_results` writes trajectories, figures (Figs. 5-6 style), the
viewer and ``summary.json``.
"""

from __future__ import annotations

import dataclasses
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import metrics
from .control import Geometric, GeometricPID, compile_controller
from .control import geometric as _geo
from .control import geometric_pid as _pid
from .control.compiled import control_law
from .control.kinds import DIAG_SIZE, GEOMETRIC, GEOMETRIC_PID, LINEAR_SIMPLIFIED, ROTOR_INPUT
from .dynamics.energy import mass_positions
from .dynamics.fast import pack_params
from .errors import CablequadInputError
from .integrators import make_workspace
from .params import Params
from .simulation import steps_for
from .state import LINKS_START, State
from .trajectory import TerminationReason, Trajectory
from .vehicle.estimators import MocapEstimator
from .vehicle.rotors import Rotors, set_command
from .vehicle.sensors import IMU, MotionCapture

DEFAULT_SCENARIO = Path(__file__).resolve().parent / "data" / "experiment.toml"  # scenarios/ links to it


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


@dataclass
class ExperimentRun:
    """One case: the true ``trajectory`` (samples at the control ticks; ``f, M, u`` are the produced wrench,
    ``z`` the controller's integral states, ``diag`` its diagnostics, ``extra['x_desired']`` (N, 3)) and the
    ``estimates`` the controller saw (``t, x, v, q, omega, R, Omega``) with the rotor commands ``T_cmd`` (N, 4)."""

    name: str
    trajectory: Trajectory
    estimates: dict
    mocap_times: np.ndarray  # measurement time stamps of the samples that were delivered
    mocap_delivered: np.ndarray  # when each was delivered

    def metrics(self, threshold_deg: float = 3.0) -> dict:
        return case_metrics(self, threshold_deg)


def _xd_offset(kind: int) -> int:
    if kind == GEOMETRIC_PID:
        return _pid.H_XD
    if kind in (GEOMETRIC, LINEAR_SIMPLIFIED):
        return _geo.H_XD
    raise ValueError(f"controller kind {kind} has no position set point")


def run_experiment(config: ExperimentConfig, controller, name: str = "run", seed: int | None = None
                   ) -> ExperimentRun:
    """Run the closed loop of the module docstring with ``controller`` (a GeometricPID or Geometric config)."""
    params = config.params  # the controllers' design model: one link
    if params.n != 1:
        raise ValueError("the design model of the experiment has one link (n = 1)")
    plant = config.plant_params()
    seed = config.seed if seed is None else seed
    rng = np.random.default_rng(seed)
    h = 1.0 / config.integrator_rate_hz
    every = int(round(config.integrator_rate_hz / config.control_rate_hz))
    if every < 1 or abs(every * h * config.control_rate_hz - 1.0) > 1e-9:
        raise ValueError("the control period must be a multiple of the integrator step")
    n_ticks = int(round(config.duration * config.control_rate_hz))
    K = n_ticks * every
    dt = every * h
    mocap = MotionCapture(**dataclasses.asdict(config.mocap), h=h, rng=rng)
    imu = IMU(**dataclasses.asdict(config.imu), h=h, rng=rng)
    if mocap.every % every or imu.every % every:
        raise ValueError("mocap and IMU sample periods must be multiples of the control period")
    est = MocapEstimator(config.mocap.noise_std, config.estimator.accel_psd, config.estimator.link_accel_psd)
    controller = dataclasses.replace(controller, rate=None, position_desired=np.asarray(config.manoeuvre.hover,
                                                                                       float))
    ctrl = compile_controller(controller, params)
    ccp = ctrl.cp.copy()
    ixd = _xd_offset(ctrl.kind)
    rotors = config.rotors
    rcp = rotors.make_cp(np.full(4, plant.hover_thrust / 4.0), t_0=0.0)
    P = pack_params(plant)
    P_design = pack_params(params)
    n = plant.n
    lengths = plant.link_lengths
    y = config.initial_state().pack()
    z = np.array(ctrl.z0, float)
    zdot = np.zeros(max(ctrl.nz, 1))
    Fth, M = np.empty(3), np.empty(3)
    cdiag = np.full(DIAG_SIZE, np.nan)
    cws = ctrl.scratch()
    N = n_ticks + 1
    out_y = np.full((N, LINKS_START + 6 * n), np.nan)
    out_z = np.zeros((N, ctrl.nz))
    out_w, out_f, out_u, out_M = np.full(N, np.nan), np.zeros(N), np.zeros((N, 3)), np.zeros((N, 3))
    out_d = np.full((N, DIAG_SIZE), np.nan)
    E = {k: np.full((N, 3), np.nan) for k in ("x", "v", "q", "omega", "Omega")}
    E["R"] = np.full((N, 3, 3), np.nan)
    E["T_cmd"] = np.full((N, 4), np.nan)
    xd_hist = np.zeros((N, 3))
    ws = make_workspace(n, 0, 0)
    plant_steps = steps_for(ROTOR_INPUT)
    outs = (out_y, out_z, out_w, out_f, out_u, out_M, out_d)
    work = np.zeros(1)
    hold, hold_diag = np.zeros(7), np.full(DIAG_SIZE, np.nan)
    z_plant = np.zeros(0)
    mt, md = [], []

    def payload(yv):
        return yv[0:3] + lengths @ yv[LINKS_START:LINKS_START + 3 * n].reshape(n, 3)

    # Initialise the Vicon thread from one sample at t = 0 (it was tracking before the release).
    est.update(type("S", (), {"t": 0.0, "x": y[0:3] + rng.normal(0, config.mocap.noise_std, 3),
                              "payload": payload(y) + rng.normal(0, config.mocap.noise_std, 3)})())
    reason, message, count, t_end = TerminationReason.COMPLETED, "", N, config.duration
    for tick in range(N):
        k = tick * every
        t = k * h
        mocap.observe(k, y[0:3], payload(y))
        for s in mocap.deliver(k):
            est.update(s)
            mt.append(s.t)
            md.append(s.t_delivered)
        imu.observe(k, y[6:15].reshape(3, 3), y[15:18])
        xd = config.manoeuvre.x_desired(t)
        ccp[ixd:ixd + 3] = xd
        xd_hist[tick] = xd
        xh, vh, qh, wh = est.estimate(t)
        Rh, Oh = imu.last.R, imu.last.gyro
        ye = np.concatenate([xh, vh, Rh.ravel(), Oh, qh, wh])
        status, f = control_law(ctrl.kind, ccp, t, ye, z, P_design, 1, zdot, Fth, M, cdiag, cws)
        if status != 0:
            why = ctrl.status_messages.get(int(status), f"control law status {status}")
            reason, message, count, t_end = TerminationReason.CONTROLLER_DOMAIN, f"{why} at t = {t:.6g} s", tick, t
            break
        for j in range(ctrl.nz):
            z[j] += dt * zdot[j]
        T_cmd = rotors.command(f, M)
        set_command(rcp, T_cmd, t)
        for key, val in (("x", xh), ("v", vh), ("q", qh), ("omega", wh), ("Omega", Oh), ("R", Rh),
                         ("T_cmd", T_cmd)):
            E[key][tick] = val
        k1 = min(k + every, K)
        status, k_stop = plant_steps(k, k1, K, h, y, z_plant, work, P, n, rcp, 0, every, hold, hold_diag, ws, outs)
        out_z[tick] = z
        out_d[tick] = cdiag
        if status != 0:
            reason, message = TerminationReason.NONFINITE_STATE, f"non-finite state at t = {k_stop * h:.6g} s"
            count, t_end = tick + 1, k_stop * h
            break
    Y = out_y[:count]
    traj = Trajectory(
        t=np.arange(count) * dt, x=Y[:, 0:3].copy(), v=Y[:, 3:6].copy(), R=Y[:, 6:15].reshape(-1, 3, 3).copy(),
        Omega=Y[:, 15:18].copy(), q=Y[:, LINKS_START:LINKS_START + 3 * n].reshape(-1, n, 3).copy(),
        omega=Y[:, LINKS_START + 3 * n:].reshape(-1, n, 3).copy(), f=out_f[:count].copy(), M=out_M[:count].copy(),
        u=out_u[:count].copy(), z=out_z[:count].copy(), work=out_w[:count].copy(), diag=out_d[:count].copy(),
        termination=reason, message=message, t_end=t_end, params=plant,
        extra={"x_desired": xd_hist[:count].copy()})
    estimates = {k: v[:count].copy() for k, v in E.items()}
    estimates["t"] = traj.t.copy()
    return ExperimentRun(name=name, trajectory=traj, estimates=estimates, mocap_times=np.array(mt),
                         mocap_delivered=np.array(md))


def cable_direction(tr) -> np.ndarray:
    """Unit vector from the quadrotor to the payload, (N, 3): q_1 for one link, the chord of a flexible cable
    (what the motion capture gives the controller)."""
    d = mass_positions(tr, tr.params)[:, -1] - tr.x
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def cable_deflection_deg(tr) -> np.ndarray:
    """Angle of the quadrotor-to-payload direction from the vertical e3 (deg), (N,)."""
    return np.degrees(np.arccos(np.clip(cable_direction(tr)[:, 2], -1.0, 1.0)))


def case_metrics(run: ExperimentRun, threshold_deg: float = 3.0) -> dict:
    tr = run.trajectory
    defl = cable_deflection_deg(tr)
    xd = tr.extra["x_desired"]
    perr = np.linalg.norm(tr.x - xd, axis=1)
    e = run.estimates
    settle = metrics.settling_time(tr.t, defl, threshold_deg)
    return {
        "termination": tr.termination.value,
        "message": tr.message,
        "rms_deflection_deg": float(np.sqrt(np.mean(defl ** 2))),
        "max_deflection_deg": float(np.max(defl)),
        "rms_position_error_m": float(np.sqrt(np.mean(perr ** 2))),
        "final_position_error_m": float(perr[-1]),
        "swing_settling_time_s": None if np.isnan(settle) else settle,  # None: still swinging at the end
        "max_rotor_command_N": float(np.nanmax(e["T_cmd"])),
        "min_rotor_command_N": float(np.nanmin(e["T_cmd"])),
        "rms_velocity_estimate_error_m_s": float(np.sqrt(np.nanmean(np.sum((e["v"] - tr.v) ** 2, axis=1)))),
        "rms_link_direction_estimate_error_deg": float(np.degrees(np.sqrt(np.nanmean(
            np.arccos(np.clip(np.sum(e["q"] * cable_direction(tr), axis=1), -1, 1)) ** 2)))),
    }


def run_cases(config: ExperimentConfig, seed: int | None = None) -> dict:
    """Both cases with the same manoeuvre and the same sensor seed: ``{"case_I": run, "case_II": run}``."""
    return {"case_I": run_experiment(config, config.case_I, "case_I", seed),
            "case_II": run_experiment(config, config.case_II, "case_II", seed)}


def summary(config: ExperimentConfig, runs: dict) -> dict:
    m = {name: r.metrics(config.settle_threshold_deg) for name, r in runs.items()}
    out = {
        "control_rate_hz": config.control_rate_hz,
        "mocap_rate_hz": config.mocap.rate_hz,
        "imu_rate_hz": config.imu.rate_hz,
        "integrator_step_s": 1.0 / config.integrator_rate_hz,
        "duration_s": config.duration,
        "seed": config.seed,
        "initial_swing_deg": config.manoeuvre.initial_swing_deg,
        "x_desired_steps": [[t, list(p)] for t, p in config.manoeuvre.steps],
        "swing_settling_threshold_deg": config.settle_threshold_deg,
        **m,
    }
    if "case_I" in m and "case_II" in m:
        out["rms_deflection_ratio_II_over_I"] = m["case_II"]["rms_deflection_deg"] / m["case_I"]["rms_deflection_deg"]
    return out


# ------------------------------------------------------------------------------------------------------------
# Output
# ------------------------------------------------------------------------------------------------------------
def figures(runs: dict, out: Path) -> list[Path]:
    """Figs. 5-6 style: per axis x_d (black), x (red), the payload (blue, x + l_1 q_1 for one link); the
    deflection of the quadrotor-to-payload direction from the vertical."""
    import matplotlib
    from matplotlib.figure import Figure

    from .viz.plots import RC, save_png_pdf

    names = list(runs)
    titles = {"case_I": "Case I: quadrotor-only geometric PID",
              "case_II": "Case II: proposed controller (with the cable)"}
    files = []
    with matplotlib.rc_context(RC):
        fig = Figure(figsize=(7.5, 5.5), layout="constrained")
        axs = fig.subplots(3, len(names), sharex=True, squeeze=False)
        for c, name in enumerate(names):
            tr = runs[name].trajectory
            pl = mass_positions(tr, tr.params)[:, -1]
            xd = tr.extra["x_desired"]
            for a in range(3):
                s = -1.0 if a == 2 else 1.0
                ax = axs[a, c]
                ax.plot(tr.t, s * xd[:, a], "k", label="$x_d$")
                ax.plot(tr.t, s * tr.x[:, a], color="#c8242b", label="$x$")
                ax.plot(tr.t, s * pl[:, a], color="#1f4e9c", label="payload")
                ax.set_ylabel(["$x_1$ (m)", "$x_2$ (m)", "$-x_3$ (m, up)"][a])
            axs[0, c].set_title(titles.get(name, name))
            axs[-1, c].set_xlabel("t (s)")
        axs[0, 0].legend(loc="best")
        files += save_png_pdf(fig, out / "experiment_position")
        fig = Figure(figsize=(7.5, 2.6), layout="constrained")
        axs = fig.subplots(1, len(names), sharey=True, squeeze=False)
        for c, name in enumerate(names):
            tr = runs[name].trajectory
            ax = axs[0, c]
            ax.plot(tr.t, cable_deflection_deg(tr), color="#1f4e9c")
            ax.set_title(titles.get(name, name))
            ax.set_xlabel("t (s)")
        axs[0, 0].set_ylabel("link deflection from vertical (deg)")
        files += save_png_pdf(fig, out / "experiment_deflection")
    return files


def write_results(config: ExperimentConfig, runs: dict, out, figures_too: bool = True) -> dict:
    """Write ``case_*/trajectory.npz``, the figures, ``viewer.html`` and ``summary.json``; returns the summary."""
    from .io import write_json, write_trajectory
    from .viz.viewer import write_viewer

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    files = []
    for name, r in runs.items():
        (out / name).mkdir(exist_ok=True)
        files.append(write_trajectory(r.trajectory, out / name / "trajectory.npz"))
        est = out / name / "estimates.npz"
        np.savez_compressed(est, **r.estimates, mocap_times=r.mocap_times, mocap_delivered=r.mocap_delivered)
        files.append(est)
    if figures_too:
        files += figures(runs, out)
    files.append(write_viewer({n: r.trajectory for n, r in runs.items()}, out / "viewer.html",
                              title="cablequad: Sec. 6 experiment, Case I vs Case II"))
    s = summary(config, runs)
    s["files"] = [str(Path(f).relative_to(out)) for f in files] + ["summary.json"]
    write_json(s, out / "summary.json")
    return s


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
