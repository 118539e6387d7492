"""The Sec. 6 experiment in software: rotors, sensors, estimators, the 120 Hz loop, Case I vs Case II, CLI."""


import numpy as np
import pytest

from cablequad.errors import CablequadInputError
from cablequad.model.dynamics.fast import pack_params
from cablequad.model.state import State
from cablequad.simulation.integrators import make_workspace
from cablequad.simulation.kinds import DIAG_SIZE
from cablequad.simulation.loop import HOLD_SIZE, steps_for
from cablequad.simulation.samples import Samples
from cablequad.studies.experiment import ExperimentConfig, load_experiment, paper_vehicle, run_cases, run_experiment
from cablequad.vehicle import IMU, ConstantVelocityKF, MocapEstimator, MotionCapture, Rotors
from cablequad.vehicle.rotors import ROTOR_INPUT, rotor_thrusts, set_command
from helpers import cablequad, read_json

H = 1.0 / 1200


# ---- rotors ---------------------------------------------------------------------------------------------
def test_allocation_round_trip_and_signs():
    r = Rotors()
    assert np.allclose(r.B @ r.B_inv, np.eye(4), atol=1e-14)
    rng = np.random.default_rng(0)
    for _ in range(10):
        f, M = rng.uniform(2, 15), rng.normal(size=3) * 0.2
        assert np.allclose(r.wrench(r.allocate(f, M)), np.concatenate([[f], M]), atol=1e-12)
    # Moments from first principles: r_i x (-T_i b3), rotors at +d b1, +d b2, -d b1, -d b2 (b3 down).
    d = r.arm
    pos = d * np.array([[1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0]], float)
    for i in range(4):
        T = np.zeros(4)
        T[i] = 1.0
        M = np.cross(pos[i], [0.0, 0.0, -1.0])
        M[2] = r.c_tf * (-1.0 if i in (0, 2) else 1.0)  # reaction torques: rotors 1, 3 one way, 2, 4 the other
        assert np.allclose(r.wrench(T), np.concatenate([[1.0], M]))
    assert r.wrench([0, 1, 0, 0])[1] < 0  # lifting the right rotor (+b2) rolls left (-b1 moment)


def test_saturation_is_per_rotor():
    r = Rotors(thrust_min=0.0, thrust_max=6.0)
    T = r.command(8.0, [2.0, 0.0, 0.0])  # a roll moment far beyond what the rotors give
    assert np.all(T >= 0.0) and np.all(T <= 6.0)
    assert T[3] == 6.0 and T[1] == 0.0
    assert np.allclose(r.command(8.0, np.zeros(3)), 2.0)


def _fly_rotor_input(h, tau, commands, tick=1.0 / 120):
    """Open-loop flight driven by a schedule of rotor commands held for one tick each; final state."""
    p = paper_vehicle()
    rotors = Rotors(tau=tau)
    cp = rotors.make_cp(np.full(4, p.hover_thrust / 4))
    q0 = np.array([np.sin(0.3), 0.0, np.cos(0.3)])
    y = State(x=np.zeros(3), v=np.zeros(3), R=np.eye(3), Omega=np.zeros(3), q=q0[None], omega=np.zeros((1, 3))).pack()
    every = int(round(tick / h))
    P, ws = pack_params(p), make_workspace(1, 0, 0)
    outs = Samples.empty(2, 1, 0)
    K = every * len(commands)
    for j, T in enumerate(commands):
        set_command(cp, rotors.saturate(T), j * tick)
        k = j * every
        st, _ = steps_for(ROTOR_INPUT.code)(k, k + every, K, h, y, np.zeros(0), np.zeros(1), P, 1, cp, 0, 10 ** 9,
                                            np.zeros(HOLD_SIZE), np.full(DIAG_SIZE, np.nan), ws, outs)
        assert st == 0
    return y, cp


def test_motor_lag_is_exact_and_rkmk4_keeps_order_4():
    tau = 1e-3
    rng = np.random.default_rng(3)
    commands = 2.03 + 0.3 * rng.normal(size=(12, 4))
    # The produced thrust is the analytic exponential at any time in the tick.
    r = Rotors(tau=tau)
    cp = r.make_cp(np.full(4, 2.0))
    set_command(cp, commands[0], 0.5)
    for s in np.linspace(0.0, 1.0 / 120, 7):
        assert np.allclose(rotor_thrusts(cp, 0.5 + s), commands[0] + (2.0 - commands[0]) * np.exp(-s / tau),
                           rtol=0, atol=1e-15)
    # Convergence at order 4 in h with the stiff lag (h / tau = 0.83 at h = 1/1200 s).
    ref, _ = _fly_rotor_input(H / 16, tau, commands)
    errs = [np.max(np.abs(_fly_rotor_input(H / m, tau, commands)[0] - ref)) for m in (1, 2, 4)]
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert errs[0] < 1e-5
    assert np.all(orders > 3.5), (errs, orders)
    print("errors", errs, "orders", orders)


# ---- sensors and estimators -----------------------------------------------------------------------------
def test_mocap_rate_latency_and_dropout():
    rng = np.random.default_rng(1)
    mc = MotionCapture(30.0, 1e-3, latency_s=0.05, dropout=0.0, h=H, rng=rng)
    got = []
    for k in range(1200):
        mc.observe(k, np.zeros(3), np.array([0, 0, 0.7]))
        got += [(k * H, s) for s in mc.deliver(k)]
    ts = np.array([s.t for _, s in got])
    assert len(ts) == 29 and np.allclose(np.diff(ts), 1 / 30)  # 30 Hz; the last one still in flight
    assert all(abs(td - (s.t + 0.05)) < H for td, s in got)  # delivered 0.05 s later (to a step)
    assert all(abs(s.t_delivered - td) < 1e-12 for td, s in got)
    mcd = MotionCapture(30.0, 1e-3, latency_s=0.0, dropout=0.3, h=H, rng=np.random.default_rng(2))
    n = 0
    for k in range(0, 40 * 3000, 40):
        mcd.observe(k, np.zeros(3), np.zeros(3))
        n += len(mcd.deliver(k))
    assert abs(n / 3000 - 0.7) < 0.03


def test_imu_rate_bias_and_noise():
    imu = IMU(120.0, gyro_noise_std=0.01, gyro_bias_std=0.02, attitude_std_deg=0.5, h=H,
              rng=np.random.default_rng(4))
    samples = [s for k in range(12000) if (s := imu.observe(k, np.eye(3), np.zeros(3))) is not None]
    assert len(samples) == 1200 and np.allclose(np.diff([s.t for s in samples]), 1 / 120)
    g = np.array([s.gyro for s in samples])
    assert np.allclose(g.mean(0), imu.bias, atol=4 * 0.01 / np.sqrt(1200))
    assert np.allclose(g.std(0), 0.01, rtol=0.1)
    ang = [np.degrees(np.arccos(np.clip((np.trace(s.R) - 1) / 2, -1, 1))) for s in samples]
    assert 0.4 < np.sqrt(np.mean(np.square(ang)) / 3) < 0.6  # per-axis std of the attitude error


def test_velocity_filter_on_straight_line():
    rng = np.random.default_rng(5)
    kf = ConstantVelocityKF(3, accel_psd=0.1, meas_std=1e-3)
    v, x0 = np.array([0.4, -0.3, 0.1]), np.array([1.0, 2.0, -1.0])
    errs = []
    for k in range(900):
        t = k / 30
        kf.update(t, x0 + v * t + rng.normal(0, 1e-3, 3))
        if k >= 150:  # after the 5 s transient
            p, vh = kf.predict(t + 0.05)  # predicted to a later control instant
            errs.append(np.concatenate([vh - v, p - (x0 + v * (t + 0.05))]))
    e = np.sqrt(np.mean(np.square(errs), axis=0))
    assert np.all(e[:3] < 0.04)  # m/s, noise-limited (about 2.7 cm/s)
    assert np.all(e[3:] < 3e-3)  # m, 0.05 s ahead


def test_link_estimate_from_a_known_swing():
    """A link rotating at constant rate about e2: q and omega recovered from payload-minus-quadrotor samples."""
    rng = np.random.default_rng(6)
    est = MocapEstimator(meas_std=1e-3, accel_psd=0.1, link_accel_psd=1.0)
    w, l, errs = 0.5, 0.7, []
    for k in range(600):
        t = k / 30
        th = 0.2 + w * t
        q = np.array([np.sin(th), 0.0, np.cos(th)])
        x = np.array([0.1, 0.0, 0.0]) * t
        est.update(type("S", (), {"t": t, "x": x + rng.normal(0, 1e-3, 3), "payload": x + l * q
                                  + rng.normal(0, 1e-3, 3)})())
        if k > 150:
            _, _, qh, wh = est.estimate(t)
            errs.append([np.degrees(np.arccos(min(1.0, qh @ q))), np.linalg.norm(wh - [0, w, 0])])
    e = np.sqrt(np.mean(np.square(errs), axis=0))
    # noise floor ~0.06 rad/s (4 cm/s over 0.7 m) plus the constant-velocity model lagging the centripetal
    # acceleration l w^2 of the cable end: measured 0.16 deg and 0.12 rad/s
    assert e[0] < 0.3 and e[1] < 0.15  # deg, rad/s


# ---- the closed loop -------------------------------------------------------------------------------------
def test_reproducible_with_a_seed():
    cfg = ExperimentConfig(timing={"duration": 1.0})
    a = run_experiment(cfg, cfg.case_II, seed=7)
    b = run_experiment(cfg, cfg.case_II, seed=7)
    c = run_experiment(cfg, cfg.case_II, seed=8)
    assert np.array_equal(a.trajectory.x, b.trajectory.x) and np.array_equal(a.estimates["v"], b.estimates["v"])
    assert not np.array_equal(a.trajectory.x, c.trajectory.x)
    # The loop's timing: 120 Hz samples, 30 Hz motion capture delivered one period late.
    assert np.allclose(np.diff(a.trajectory.t), 1 / 120)
    assert np.allclose(np.diff(a.mocap_times), 1 / 30) and np.allclose(a.mocap_delivered - a.mocap_times, 1 / 30)


def test_case_II_damps_the_swing_better_than_case_I():
    cfg = load_experiment()
    runs = run_cases(cfg)
    m1, m2 = runs["case_I"].metrics(), runs["case_II"].metrics()
    assert m1["termination"] == m2["termination"] == "completed"
    ratio = m2["rms_deflection_deg"] / m1["rms_deflection_deg"]
    assert ratio < 0.6, ratio
    assert m2["swing_settling_time_s"] < 10.0 and m1["swing_settling_time_s"] is None
    lo, hi = cfg.rotors.thrust_min, cfg.rotors.thrust_max
    for m in (m1, m2):  # both reach the stepped set point without saturating a rotor
        assert m["final_position_error_m"] < 0.02
        # The recorded commands are clipped to [lo, hi]: a clipped command lands on a bound, so strict
        # inequalities hold only where the allocated (unsaturated) demand itself stayed inside the limits.
        assert lo < m["min_rotor_command_N"] and m["max_rotor_command_N"] < hi, m
    xd = runs["case_II"].trajectory.extra["x_desired"]
    t = runs["case_II"].trajectory.t
    assert np.allclose(xd[t < 5.0 - 1e-9], 0.0) and np.allclose(xd[t >= 5.0], [0.5, 0, 0])


def test_scenario_validation_names_the_field(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[mocap]\nnoise_std = -1.0\n")
    with pytest.raises(CablequadInputError, match=r"experiment\.mocap\.noise_std: must be >= 0"):
        load_experiment(bad)
    bad.write_text("[rotors]\nthrust_max = 1.0\n")
    with pytest.raises(CablequadInputError, match=r"experiment\.rotors\.thrust_max"):
        load_experiment(bad)
    bad.write_text("[manoeuvre]\nsteps = [{ time = 1.0 }]\n")
    with pytest.raises(CablequadInputError, match=r"experiment\.manoeuvre\.steps\[0\]"):
        load_experiment(bad)
    bad.write_text("[case_II]\nk_gain = 1.0\n")
    with pytest.raises(CablequadInputError, match=r"experiment\.case_II\.k_gain"):
        load_experiment(bad)


def test_cli_experiment(tmp_path):
    out = tmp_path / "tmp"
    res = cablequad("experiment", "--out", out, "--duration", "4", timeout=300)
    assert res.returncode == 0, res.stderr
    s = read_json(out / "summary.json")
    assert s["control_rate_hz"] == 120 and s["mocap_rate_hz"] == 30 and s["duration_s"] == 4
    for case in ("case_I", "case_II"):
        for key in ("rms_deflection_deg", "max_deflection_deg", "rms_position_error_m", "swing_settling_time_s"):
            assert key in s[case]
        assert (out / case / "trajectory.npz").exists()
    assert s["rms_deflection_ratio_II_over_I"] < 0.7
    for f in ("experiment_position.png", "experiment_position.pdf", "experiment_deflection.png",
              "experiment_deflection.pdf", "viewer.html"):
        assert (out / f).stat().st_size > 0
    bad = cablequad("experiment", "--out", out, "--duration", "-1", timeout=300)
    assert bad.returncode == 2 and "--duration" in bad.stderr


def test_flexible_cable_plant_with_one_link_design_still_damps_the_swing():

    from cablequad.studies.experiment import ExperimentConfig, run_cases, summary

    cfg = ExperimentConfig(cable={"links": 5, "cable_mass": 0.01}, timing={"duration": 6.0})
    plant = cfg.plant_params()
    assert plant.n == 5 and np.isclose(plant.link_lengths.sum(), 0.7) and plant.link_masses[-1] == 0.036
    runs = run_cases(cfg)
    s = summary(cfg, runs)
    assert runs["case_II"].trajectory.q.shape[1] == 5
    assert all(runs[c].trajectory.termination.value == "completed" for c in runs)
    # The controllers see only the quadrotor-to-payload chord; the cable controller still damps it clearly.
    assert s["rms_deflection_ratio_II_over_I"] < 0.7
