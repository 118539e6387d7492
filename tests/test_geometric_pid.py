"""The quadrotor-only geometric PID controller (ECC 2013) that Sec. 6 (Case I) compares against.

Each test is named after what it proves; each tolerance carries a one-line reason.
"""

import numpy as np
import pytest

from cablequad.control import GeometricPID, compile_controller
from cablequad.control.attitude import commanded_attitude
from cablequad.control.geometric_pid import geometric_pid_law
from cablequad.model.geometry import sat, so3_exp, vee
from cablequad.model.params import Params
from cablequad.model.state import State
from cablequad.scenario import scenario_from_toml_text
from cablequad.simulation.kinds import DIAG_SIZE
from cablequad.simulation.loop import run, simulate
from helpers import cablequad

E1 = np.array([1.0, 0.0, 0.0])
# The paper's experimental vehicle (Sec. 6): m = 0.791 kg, J = diag(0.56, 0.56, 1.05) 1e-2 kg m^2, one 0.7 m link.
VEHICLE = dict(mass=0.791, inertia=[0.56e-2, 0.56e-2, 1.05e-2], link_lengths=[0.7])
LIGHT = Params(link_masses=[1e-6], **VEHICLE)  # a 1 mg payload: the cable's pull (~1e-5 N) is negligible
DELTA_X = np.array([0.3, -0.2, 0.25])  # N: gives ~25 mm offsets at k_x = 12.8 N/m, within k_i sigma = 1 N
DELTA_R = np.array([0.03, -0.02, 0.01])  # N m: the paper's Sec. 5 moment disturbance


def offset_start(q=(0.0, 0.0, 1.0)):
    """Off the goal in position, velocity, attitude and rate, the link at q, at rest."""
    return State(x=[0.2, -0.1, 0.1], v=[0.1, 0.2, 0.0], R=so3_exp(np.array([0.1, -0.1, 0.2])), Omega=[0.5, -0.3, 0.2],
                 q=[q], omega=[[0.0, 0.0, 0.0]])


def hanging(theta_deg=0.0):
    th = np.radians(theta_deg)
    return State(x=np.zeros(3), v=np.zeros(3), R=np.eye(3), Omega=np.zeros(3), q=[[np.sin(th), 0.0, np.cos(th)]],
                 omega=[[0.0, 0.0, 0.0]])


# ---- 1. regulation and integral action ---------------------------------------------------------------------------
def test_converges_to_the_desired_position_and_attitude_from_an_offset_start():
    tr = run(LIGHT, offset_start(), GeometricPID(), duration=30.0, step=1e-3, output_interval=1e-2)
    assert tr.termination == "completed", tr.message
    # 1 mm: the brief's bar; the slowest closed-loop pole (-0.17 1/s, the integral) leaves ~0.1 mm at 30 s.
    assert np.linalg.norm(tr.x[-1]) <= 1e-3
    # Psi ~ angle^2 / 2: 1e-6 is a 1.4 mrad attitude error; at rest it is at round-off.
    assert tr.diagnostics["Psi"][-1] <= 1e-6


def test_integral_terms_reject_constant_disturbances_that_leave_an_offset_without_them():
    p = LIGHT.with_(force_disturbance=DELTA_X, moment_disturbance=DELTA_R)
    on = run(p, offset_start(), GeometricPID(), duration=30.0, step=1e-3, output_interval=1e-2)
    off = run(p, offset_start(), GeometricPID(integral=False), duration=30.0, step=1e-3, output_interval=1e-2)
    assert on.termination == off.termination == "completed"
    assert np.linalg.norm(on.x[-1]) <= 1e-3  # 1 mm: the integrals remove the offset (~0.2 mm at 30 s)
    assert np.linalg.norm(off.x[-1]) > 5e-3  # 5 mm: PD alone leaves |Delta_x|/k_x plus the Delta_R tilt (~70 mm)
    cfg = GeometricPID()
    # The integrals end up holding the disturbances: k_i sat(e_i) = Delta_x and k_I e_I = Delta_R (R = R_c at rest).
    # 0.02 N: k_x = 12.8 N/m times the <= 1 mm residual offset still carried by the proportional term.
    assert np.allclose(cfg.k_i * on.z[-1, :3], DELTA_X, atol=0.02)
    # 1e-3 N m: the attitude loop settles ~30x faster (slow pole -0.5 1/s), leaving e_R at ~1e-7.
    assert np.allclose(cfg.k_I * on.z[-1, 3:], DELTA_R, atol=1e-3)


def test_without_the_disturbance_estimate_in_its_model_a_horizontal_force_leaves_an_offset():
    # Why disturbance_estimate defaults on: the bare model believes xdd = -Delta_x/m at the goal, so Omega_c carries
    # a constant bias that the attitude integral (of e_Omega) cannot reconcile with e_R = 0.
    p = LIGHT.with_(force_disturbance=DELTA_X)
    tr = run(p, offset_start(), GeometricPID(disturbance_estimate=False), duration=30.0, step=1e-3,
             output_interval=1e-2)
    assert tr.termination == "completed"
    assert np.linalg.norm(tr.x[-1]) > 5e-3  # 5 mm: measured ~80 mm, with the e_i integral pinned at sigma


def test_controller_mass_defaults_to_the_vehicle_alone_and_can_be_set():
    p = Params(link_masses=[0.036], **VEHICLE)
    for cfg, mass in ((GeometricPID(), 0.791), (GeometricPID(mass=0.827), 0.827)):
        c = compile_controller(cfg, p)
        y, z = hanging().pack(), np.zeros(6)
        status, f = geometric_pid_law(c.cp, 0.0, y, z, 1, np.zeros(6), np.zeros(3), np.zeros(3), np.zeros(DIAG_SIZE))
        assert status == 0 and f == pytest.approx(mass * 9.81, rel=1e-14)  # f = m_c g at the goal, exactly


# ---- 2. Omega_c and dOmega_c are exact ---------------------------------------------------------------------------
def rates_misfit(tr, h):
    """Max misfit (relative to the max of each) of Omega_c and dOmega_c/dt against central differences of R_c and
    Omega_c over the samples (R_c rebuilt from the recorded A and b1d)."""
    d = tr.diagnostics
    z3 = np.zeros(3)
    Rc = np.array([commanded_attitude(a, z3, z3, E1, 1.0)[1] for a in d["A"]])
    X = np.einsum("nji,njk->nik", Rc[1:-1], Rc[2:] - Rc[:-2]) / (2.0 * h)
    W_fd = np.array([vee(0.5 * (x - x.T)) for x in X])
    Wd_fd = (d["Omega_c"][2:] - d["Omega_c"][:-2]) / (2.0 * h)
    W, Wd = d["Omega_c"][1:-1], d["dOmega_c"][1:-1]
    return np.abs(W_fd - W).max() / np.abs(W).max(), np.abs(Wd_fd - Wd).max() / np.abs(Wd).max()


def test_commanded_rates_equal_finite_differences_of_R_c_where_the_controllers_model_is_exact():
    # 1 mg payload, no Delta_x and the bare model (m xdd = m g e3 - f R e3): the controller's model is the plant.
    cfg = GeometricPID(disturbance_estimate=False)
    q = [np.sin(0.5), 0.0, np.cos(0.5)]
    misfits = []
    for h in (1e-3, 5e-4):
        tr = run(LIGHT, offset_start(q), cfg, duration=3.0, step=h, output_interval=h)
        assert np.abs(tr.z[:, :3]).max() < 0.9 * cfg.sigma  # inside the saturation: R_c is smooth everywhere
        misfits.append(rates_misfit(tr, h))
    (w1, wd1), (w2, wd2) = misfits
    # 3e-4: the O(h^2) truncation of the central differences at h = 1 ms (measured 4e-5 and 1e-4) ...
    assert w1 < 3e-4 and wd1 < 3e-4
    # ... and it is truncation, not a model error: it falls ~4x when h halves (3x allows for the 1e-5 N cable).
    assert w1 / w2 > 3.0 and wd1 / wd2 > 3.0


def test_commanded_rates_differ_from_finite_differences_when_the_model_is_wrong():
    # A 0.3 kg payload swinging at 29 deg: the cable tension, which the controller ignores, moves the quadrotor.
    heavy = Params(link_masses=[0.3], **VEHICLE)
    tr = run(heavy, offset_start([np.sin(0.5), 0.0, np.cos(0.5)]), GeometricPID(disturbance_estimate=False),
             duration=3.0, step=1e-3, output_interval=1e-3)
    w, wd = rates_misfit(tr, 1e-3)
    assert w > 0.1 and wd > 0.05  # measured 0.5 and 0.24: hundreds of times the check's 3e-4, so it can fail


@pytest.mark.parametrize("estimate", [False, True])
def test_commanded_rates_are_the_exact_derivatives_along_the_controllers_own_model(estimate, rng):
    """Central differences along the model's own flow (xdot = v, vdot = g e3 - f R e3 / m_c [+ k_i sat(e_i) / m_c],
    Rdot = R hat(Omega), zdot), the second-order path terms cancelling in central differences."""
    p = Params(link_masses=[0.036], **VEHICLE)
    cfg = GeometricPID(disturbance_estimate=estimate, position_desired=np.array([0.1, 0.2, -0.3]))
    c = compile_controller(cfg, p)
    mc, g, ki = 0.791, 9.81, cfg.k_i

    def law(y, z):
        zdot, Fth, M, diag = np.zeros(6), np.zeros(3), np.zeros(3), np.zeros(DIAG_SIZE)
        status, f = geometric_pid_law(c.cp, 0.0, y, z, 1, zdot, Fth, M, diag)
        assert status == 0
        return Fth, zdot, diag

    def moved(y, z, ydot, zdot, tau):
        y2 = y + tau * ydot
        y2[6:15] = (y[6:15].reshape(3, 3) @ so3_exp(tau * y[15:18])).ravel()
        return y2, z + tau * zdot

    eps = 2e-5  # central differences: truncation O(eps^2) (measured <= 4e-8 relative), round-off ~1e-16 / eps
    for _ in range(5):
        y = State(x=rng.normal(size=3) * 0.3, v=rng.normal(size=3), R=so3_exp(rng.normal(size=3) * 0.4),
                  Omega=rng.normal(size=3), q=[[0.0, 0.0, 1.0]], omega=[[0.0, 0.0, 0.0]]).pack()
        z = rng.uniform(-0.2, 0.2, 6) * np.array([1, 1, 1, 0.4, 0.4, 0.4])  # inside sigma and integral_R_max
        Fth, zdot, diag = law(y, z)
        ydot = np.zeros_like(y)
        ydot[0:3] = y[3:6]
        ydot[3:6] = g * np.array([0.0, 0.0, 1.0]) + Fth / mc + (ki / mc * sat(cfg.sigma, z[:3]) if estimate else 0.0)
        (_, _, dp), (_, _, dm) = (law(*moved(y, z, ydot, zdot, s * eps)) for s in (1.0, -1.0))
        z3 = np.zeros(3)
        Rp, Rm = (commanded_attitude(d[13:16], z3, z3, E1, 1.0)[1] for d in (dp, dm))
        Rc = commanded_attitude(diag[13:16], z3, z3, E1, 1.0)[1]
        X = Rc.T @ (Rp - Rm) / (2.0 * eps)
        W, Wd = diag[7:10], diag[10:13]
        # 1e-6 relative: 25x the truncation, and far below any model error (the test above: 0.5).
        assert np.allclose(vee(0.5 * (X - X.T)), W, rtol=0, atol=1e-6 * max(1.0, np.abs(W).max()))
        assert np.allclose((dp[7:10] - dm[7:10]) / (2.0 * eps), Wd, rtol=0, atol=1e-6 * max(1.0, np.abs(Wd).max()))


# ---- 3. the paper's experiment, Case I -----------------------------------------------------------------------------
def test_case_I_vehicle_released_from_a_30_degree_swing_stays_stable_and_holds_position(capsys):
    p = Params(link_masses=[0.036], **VEHICLE)
    tr = run(p, hanging(30.0), GeometricPID(), duration=10.0, step=1e-3, output_interval=1e-2)
    assert tr.termination == "completed", tr.message
    ex = np.linalg.norm(tr.x, axis=1)
    deflection = np.degrees(np.arccos(np.clip(tr.q[:, 0, 2], -1.0, 1.0)))
    rms = np.sqrt(np.mean(deflection ** 2))
    late = np.sqrt(np.mean(deflection[tr.t >= 8.0] ** 2))
    with capsys.disabled():
        print(f"\nCase I (geometric PID, 30 deg release): RMS deflection over 10 s {rms:.2f} deg, "
              f"last 2 s {late:.2f} deg, max |x - x_d| {ex.max() * 1e3:.1f} mm")
    # Holds position: 0.1 m is ~4x the measured 27 mm peak, which the swing's reaction and the payload weight set.
    assert ex.max() < 0.1
    # Stable and bounded: the swing never exceeds its release angle (a small margin for the quadrotor's motion).
    assert deflection.max() <= 31.0
    assert np.nanmax(tr.diagnostics["Psi"]) < 0.01  # attitude tracks R_c throughout (measured 3e-4)


# ---- 4. bad scenario input through the command line -----------------------------------------------------------------
SCENARIO = """\
[vehicle]
mass = 0.791
inertia = [0.56e-2, 0.56e-2, 1.05e-2]
[cable]
link_masses = [0.036]
link_lengths = [0.7]
[initial]
position = [0.1, -0.1, 0.05]
[controller]
kind = "geometric_pid"
position_desired = [0.0, 0.0, 0.0]
b1_desired = [1.0, 0.0, 0.0]
k_x = 12.8
k_v = 4.22
rate = 120.0
[simulation]
duration = 30.0
step = 8.333333333333333e-4
"""


def _edit(old, new):
    assert old in SCENARIO, old
    return SCENARIO.replace(old, new)


BAD = {
    "unknown_key": (_edit("k_v = 4.22", "k_vv = 4.22"), ["scenario.controller.k_vv", "unknown key", "'k_v'"]),
    "negative_gain": (_edit("k_x = 12.8", "k_x = -12.8"), ["scenario.controller.k_x", "> 0", "-12.8"]),
    "b1d_along_e3": (_edit("b1_desired = [1.0, 0.0, 0.0]", "b1_desired = [0.0, 0.0, 1.0]"),
                     ["scenario.controller.b1_desired", "parallel to e3"]),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_controller_input_exits_2_naming_the_field(case, tmp_path):
    text, expected = BAD[case]
    path = tmp_path / "s.toml"
    path.write_text(text)
    r = cablequad("simulate", path, "--out", tmp_path / "out")
    assert r.returncode == 2, (r.stdout, r.stderr)
    line = r.stderr.strip()
    assert len(line.splitlines()) == 1 and line.startswith("cablequad: "), r.stderr
    for word in expected:
        assert word in line, (word, line)
    assert not (tmp_path / "out").exists()


# ---- 5. zero-order hold at the experiment's 120 Hz -----------------------------------------------------------------
def test_scenario_at_120_hz_zero_order_hold_runs_and_converges():
    sc = scenario_from_toml_text(SCENARIO)
    assert isinstance(sc.controller, GeometricPID) and sc.controller.rate == 120.0
    assert sc.controller.mass is None and sc.controller.disturbance_estimate  # defaults filled in
    tr = simulate(sc)
    assert tr.termination == "completed", tr.message
    # 1 mm: the brief's bar, now with the 36 g payload's weight (0.35 N) as the integral's disturbance.
    assert np.linalg.norm(tr.x[-1]) <= 1e-3
    held = simulate(sc.with_overrides(simulation__duration=0.1, simulation__output_interval=8.333333333333333e-4))
    f = held.f.reshape(-1)[:120].reshape(-1, 10)  # ten 1/1200 s steps per 1/120 s control period
    assert np.all(f == f[:, :1])  # held exactly between samples
    assert np.all(np.diff(f[:, 0]) != 0.0)  # and updated at each
