"""The closed loop of the experiment: sensors, estimator and control at their rates around the RKMK4 plant.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...control.tracking import desired_outputs
from ...model.dynamics.fast import pack_for_run, pack_params
from ...model.state import LINKS_START, OMEGA_AT, R_AT, V_AT, X_AT, omega_slice, q_slice
from ...simulation.integrators import CABLE_SLACK, SlackIntervals, make_workspace, slack_stop
from ...simulation.kinds import DIAG_SIZE, compile_controller, control_law, kind_of_config
from ...simulation.loop import HOLD_SIZE, steps_for
from ...simulation.rotors import ROTOR_INPUT, set_command
from ...simulation.samples import Samples
from ...simulation.trajectory import TerminationReason, Trajectory, wind_record
from ...vehicle.estimators import MocapEstimator
from ...vehicle.sensors import IMU, MotionCapture
from .config import ExperimentConfig


@dataclass
class ExperimentRun:
    """One case of the experiment: the true trajectory and what the controller saw.

    Parameters
    ----------
    name : str
        The case, e.g. ``"case_I"``.
    trajectory : cablequad.simulation.Trajectory
        The true motion, sampled at the control ticks; ``f, M, u`` are the produced wrench, ``z`` the controller's
        integral states, ``diag`` its diagnostics, ``extra['x_desired']`` (N, 3) the set point, m; with a
        ``[reference]`` also ``extra['payload_desired']`` (N, 3), m, and ``extra['settle_time']``, s
        (:func:`run_experiment`).
    estimates : dict
        The estimates the controller saw (``t, x, v, q, omega, R, Omega``) and the rotor commands ``T_cmd`` (N, 4), N.
    mocap_times : numpy.ndarray
        Measurement time stamps of the motion-capture samples that were delivered, s.
    mocap_delivered : numpy.ndarray
        When each was delivered, s.
    """

    name: str
    trajectory: Trajectory
    estimates: dict
    mocap_times: np.ndarray  # measurement time stamps of the samples that were delivered
    mocap_delivered: np.ndarray  # when each was delivered

    def metrics(self, threshold_deg: float = 3.0) -> dict:
        """The case's metrics (:func:`~cablequad.studies.experiment.metrics.case_metrics`).

        Parameters
        ----------
        threshold_deg : float, default 3.0
            The deflection (deg) below which the payload counts as settled.

        Returns
        -------
        dict
            Deflection, position error, settling, rotor commands and estimator errors.
        """
        from .metrics import case_metrics

        return case_metrics(self, threshold_deg)


def _true_chord(y, lengths) -> tuple[np.ndarray, np.ndarray]:
    """The quadrotor-to-payload direction and its angular velocity in the true state (what the one-link design
    model's ``q_1, omega_1`` are for a cable of several links; the links themselves for one).

    With ``r = sum_i l_i q_i`` and ``dr/dt = sum_i l_i omega_i x q_i`` (eqn:qidot): ``q = r / |r|``,
    ``dq/dt = (I - q q^T) (dr/dt) / |r|`` and ``omega = q x dq/dt``, as :class:`~cablequad.vehicle.MocapEstimator`
    forms them from its filtered ``r``.

    Parameters
    ----------
    y : numpy.ndarray
        The packed state (:meth:`cablequad.model.state.State.pack`).
    lengths : numpy.ndarray, shape (n,)
        Link lengths, m.

    Returns
    -------
    q, omega : numpy.ndarray, shape (3,)
        Unit direction and angular velocity (rad/s), inertial frame (e3 down).
    """
    n = lengths.size
    qs, ws = y[q_slice(n)].reshape(n, 3), y[omega_slice(n)].reshape(n, 3)
    r, rd = lengths @ qs, lengths @ np.cross(ws, qs)
    L = np.linalg.norm(r)
    q = r / L
    return q, np.cross(q, (rd - np.dot(q, rd) * q) / L)


def run_experiment(config: ExperimentConfig, controller, name: str = "run", seed: int | None = None
                   ) -> ExperimentRun:
    """Run the closed loop of the module docstring with one controller: sensors, estimator, ZOH control, rotors.

    With a ``[reference]`` the run starts on it (:meth:`ExperimentConfig.initial_state`, the rotors producing the
    flat ``f, M`` at ``t = 0``) and the manoeuvre is not used. A controller that follows a reference
    (``KindRecord.tracks``: Case II's geometric law) is compiled with it on the one-link design model, its
    feed-forward tabulated at the control ticks; any other (Case I's PID) has the point ``cable.length`` above the
    payload's reference, ``y(t) - L e3``, written into its set point at every tick. The trajectory records the
    payload's reference and that ``x_desired`` (:func:`cablequad.control.tracking.desired_outputs`). The plant's
    rod tensions are checked at every RKMK4 stage: under ``timing.on_slack = "stop"`` a compressed rod ends the
    case (``cable_slack``, the ticks up to the step that found it kept), under ``"continue"`` the trajectory's
    ``extra["slack_intervals"]`` lists them (``docs/tension-and-slack.md``).

    Parameters
    ----------
    config : ExperimentConfig
        The experiment.
    controller : cablequad.control.GeometricPID or cablequad.control.Geometric
        The controller configuration; its ``rate`` and ``position_desired`` are set by the experiment.
    name : str, default "run"
        The case's name in the result.
    seed : int, optional
        The sensor noise seed; default ``timing.seed``.

    Returns
    -------
    ExperimentRun
        The true trajectory and the estimates.

    Raises
    ------
    ValueError
        When the design model has more than one link, the rates do not divide, or the controller kind has no
        position set point.
    """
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
    mocap = MotionCapture(**config.mocap.model_dump(), h=h, rng=rng)
    imu = IMU(**config.imu.model_dump(), h=h, rng=rng)
    if mocap.every % every or imu.every % every:
        raise ValueError("mocap and IMU sample periods must be multiples of the control period")
    est = MocapEstimator(config.mocap.noise_std, config.estimator.accel_psd, config.estimator.link_accel_psd)
    controller = controller.with_(rate=None, position_desired=config.manoeuvre.hover)
    reference = config.bound_reference()
    design = None  # the reference the law follows (the design model's), if it follows one
    if reference is not None and kind_of_config(controller).tracks:
        design = config.design_reference(reference)
    ctrl = compile_controller(controller, params, config.horizon(design))
    times = (np.arange(n_ticks + 1) * every) * h
    if reference is None:
        desired = {"x_desired": np.array([config.manoeuvre.x_desired(t) for t in times]).reshape(-1, 3)}
    elif design is not None:
        assert ctrl.outputs is not None  # a tracking kind compiled with a reference records it
        desired = ctrl.outputs(times)
    else:
        desired = desired_outputs(params, reference, times, feedforward=False)
    ccp = ctrl.cp.copy()
    ixd = ctrl.record.setpoint  # moved every tick, unless the law follows its reference (its own table)
    if ixd is None and design is None:
        raise ValueError(f"controller kind {ctrl.record.name!r} has no position set point")
    rotors = config.rotors.build()
    if reference is None:
        y, thrusts = config.initial_state().pack(), np.full(4, plant.hover_thrust / 4.0)
    else:
        start = config.flat_start(reference)
        y, thrusts = start.state.pack(), rotors.allocate(start.thrust, start.moment)
    rcp = rotors.make_cp(thrusts, t_0=0.0)
    P = pack_for_run(plant, h, K)  # the plant's wind on the grid of its RKMK4 stages
    P_design = pack_params(params)
    n = plant.n
    lengths = plant.link_lengths
    z = np.array(ctrl.z0, float)
    zdot = np.zeros(max(ctrl.nz, 1))
    Fth, M = np.empty(3), np.empty(3)
    cdiag = np.full(DIAG_SIZE, np.nan)
    cws = ctrl.scratch()
    N = n_ticks + 1
    outs = Samples.empty(N, n, ctrl.nz)
    E = {k: np.full((N, 3), np.nan) for k in ("x", "v", "q", "omega", "Omega")}
    E["R"] = np.full((N, 3, 3), np.nan)
    E["T_cmd"] = np.full((N, 4), np.nan)
    ws = make_workspace(n, 0, 0, config.on_slack)
    slack = SlackIntervals()
    plant_steps = steps_for(ROTOR_INPUT.code)
    work = np.zeros(1)
    hold, hold_diag = np.zeros(HOLD_SIZE), np.full(DIAG_SIZE, np.nan)
    z_plant = np.zeros(0)
    mt, md = [], []

    def payload(yv):
        return yv[X_AT:X_AT + 3] + lengths @ yv[LINKS_START:LINKS_START + 3 * n].reshape(n, 3)

    # Initialise the Vicon thread from one sample at t = 0 (it was tracking before the release).
    est.update(type("S", (), {"t": 0.0, "x": y[X_AT:X_AT + 3] + rng.normal(0, config.mocap.noise_std, 3),
                              "payload": payload(y) + rng.normal(0, config.mocap.noise_std, 3)})())
    reason, message, count, t_end = TerminationReason.COMPLETED, "", N, config.duration
    for tick in range(N):
        k = tick * every
        t = times[tick]
        mocap.observe(k, y[X_AT:X_AT + 3], payload(y))
        for s in mocap.deliver(k):
            est.update(s)
            mt.append(s.t)
            md.append(s.t_delivered)
        imu.observe(k, y[R_AT:R_AT + 9].reshape(3, 3), y[OMEGA_AT:OMEGA_AT + 3])
        if ixd is not None and design is None:
            ccp[ixd:ixd + 3] = desired["x_desired"][tick]
        if config.estimator.true_state:
            xh, vh, qh, wh = y[X_AT:X_AT + 3].copy(), y[V_AT:V_AT + 3].copy(), *_true_chord(y, lengths)
            Rh, Oh = y[R_AT:R_AT + 9].reshape(3, 3).copy(), y[OMEGA_AT:OMEGA_AT + 3].copy()
        else:
            xh, vh, qh, wh = est.estimate(t)
            assert imu.last is not None  # step 0 is on every sensor's grid, so the IMU has sampled
            Rh, Oh = imu.last.R, imu.last.gyro
        ye = np.concatenate([xh, vh, Rh.ravel(), Oh, qh, wh])
        status, f = control_law(ctrl.kind, ccp, t, ye, z, P_design, 1, zdot, Fth, M, cdiag, cws)
        if status != 0:
            why = ctrl.record.message(status)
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
        ws = slack.room(ws, k1 - k)
        status, k_stop = plant_steps(k, k1, K, h, y, z_plant, work, P, n, rcp, 0, every, hold, hold_diag, ws, outs)
        slack.drain(ws)
        outs.z[tick] = z
        outs.diag[tick] = cdiag
        if status == CABLE_SLACK:  # the state at step k_stop is kept, with its tick if it is one
            message, t_end = slack_stop(ws)
            reason, count = TerminationReason.CABLE_SLACK, k_stop // every + 1
            break
        if status != 0:
            reason, message = TerminationReason.NONFINITE_STATE, f"non-finite state at t = {k_stop * h:.6g} s"
            count, t_end = tick + 1, k_stop * h
            break
    extra = {**{k: v if k == "settle_time" else v[:count].copy() for k, v in desired.items()},
             **wind_record(plant, P, np.arange(count) * dt)}
    if config.on_slack == "continue":
        extra["slack_intervals"] = slack.close(ws, t_end)
    traj = outs.trajectory(count, dt, n, termination=reason, message=message, t_end=t_end, params=plant,
                           extra=extra)
    estimates = {k: v[:count].copy() for k, v in E.items()}
    estimates["t"] = traj.t.copy()
    return ExperimentRun(name=name, trajectory=traj, estimates=estimates, mocap_times=np.array(mt),
                         mocap_delivered=np.array(md))

def run_cases(config: ExperimentConfig, seed: int | None = None) -> dict:
    """Run both cases with the same manoeuvre and the same sensor seed.

    Parameters
    ----------
    config : ExperimentConfig
        The experiment (its ``case_I`` and ``case_II`` controllers).
    seed : int, optional
        The sensor noise seed of both runs; default ``timing.seed``.

    Returns
    -------
    dict
        ``{"case_I": ExperimentRun, "case_II": ExperimentRun}``.
    """
    return {"case_I": run_experiment(config, config.case_I, "case_I", seed),
            "case_II": run_experiment(config, config.case_II, "case_II", seed)}

