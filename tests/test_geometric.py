"""The controllers of Secs. 3-4 on the paper's example and beyond: integral terms, LQR, exact Omega_c, domain."""

from pathlib import Path

import numpy as np
import pytest

from cablequad import load_scenario, simulate
from cablequad.control import Geometric, LinearSimplified
from cablequad.control.attitude import commanded_attitude
from cablequad.model.geometry import so3_exp, so3_log
from cablequad.model.params import Params
from cablequad.model.state import State
from cablequad.simulation.loop import run
from cablequad.simulation.trajectory import TerminationReason
from conftest import curved_cable, paper_params

PAPER = Path(__file__).resolve().parents[1] / "scenarios" / "paper_5link.toml"


def _paper_start():
    return State(x=[0.6, -0.7, 0.2], v=[0, 0, 0], R=np.eye(3), Omega=[0, 0, 0],
                 q=curved_cable(5, np.radians(18), np.radians(90)), omega=np.zeros((5, 3)))


def test_paper_example_integral_terms_remove_the_offset_of_the_disturbances():
    sc = load_scenario(PAPER)
    with_i = simulate(sc)
    without = simulate(sc.with_overrides(**{"controller.integral": False}))
    err_with = np.linalg.norm(with_i.x[-1] - sc.controller.position_desired)
    err_without = np.linalg.norm(without.x[-1] - sc.controller.position_desired)
    psi = with_i.diagnostics["Psi"][-1]
    print(f"|x - x_d| at 10 s: with integral terms {err_with * 1e3:.2f} mm (Psi {psi:.1e}), "
          f"without {err_without * 1e3:.1f} mm")
    assert with_i.t[-1] == 10.0 and with_i.termination is TerminationReason.COMPLETED
    assert err_with <= 5e-3 and psi <= 1e-4  # the acceptance bounds of the paper example: 5 mm, Psi <= 1e-4
    # Without them Delta_R tilts the thrust: e_R ~ Delta_R / k_R ~ 0.05 rad, about 4 cm of offset at k_x = 12.8.
    assert err_without > 0.02
    assert without.diagnostics["Psi"][-1] > 1e-3


def test_paper_example_result_does_not_depend_on_the_step_although_the_integral_loop_is_nonsmooth():
    # d/dt sat_sigma(e_x) jumps when e_x reaches +-sigma (it does here, and anti-windup then slides along it), so
    # Omega_c, dOmega_c and M jump: a fixed-step method is only O(h) accurate across those instants and the
    # transient differs by ~1e-4 m between steps (docs/paper-notes.md, item 31). The 10 s result must not.
    sc = load_scenario(PAPER)
    runs = {h: simulate(sc.with_overrides(**{"simulation.step": h})) for h in (1e-3, 5e-4)}
    final = {h: np.linalg.norm(tr.x[-1] - sc.controller.position_desired) for h, tr in runs.items()}
    print(f"|x - x_d| at 10 s: h = 1 ms {final[1e-3] * 1e3:.4f} mm, h = 0.5 ms {final[5e-4] * 1e3:.4f} mm; "
          f"largest difference on the way {np.max(np.abs(runs[1e-3].x - runs[5e-4].x)):.1e} m")
    assert np.max(np.abs(runs[1e-3].z[:, :3])) >= sc.controller.sigma  # the saturation is reached
    assert abs(final[1e-3] - final[5e-4]) < 2e-5  # 0.02 mm: the printed figure (3.42 mm) is step-independent
    # Without the integral terms the loop is smooth and RKMK4 shows its order 4 on the closed loop.
    smooth = {h: simulate(sc.with_overrides(**{"simulation.step": h, "controller.integral": False}))
              for h in (2e-3, 1e-3, 5e-4)}
    d1 = np.max(np.abs(smooth[2e-3].x - smooth[5e-4].x))
    d2 = np.max(np.abs(smooth[1e-3].x - smooth[5e-4].x))
    # Order 4: (16 - 1/16)/(1 - 1/16) = 17; order 3 would give 9 and order 5 33, outside the band.
    assert 10.0 < d1 / d2 < 25.0


def test_lqr_gains_settle_an_unequal_three_link_cable_from_a_30_degree_swing():
    p = Params(mass=0.6, inertia=[0.006, 0.006, 0.011], link_masses=[0.05, 0.1, 0.15],
               link_lengths=[0.3, 0.2, 0.1], force_disturbance=[0.02, -0.01, 0.01],
               moment_disturbance=[0.01, -0.01, 0.005])
    th = np.radians(30.0)
    s0 = State(x=[0, 0, 0], v=[0, 0, 0], R=np.eye(3), Omega=[0, 0, 0],
               q=np.tile([np.sin(th), 0.0, np.cos(th)], (3, 1)), omega=np.zeros((3, 3)))
    tr = run(p, s0, Geometric(gains="lqr", k_R=None, k_Omega=None), duration=10.0, step=1e-3,
             output_interval=1e-2)
    err = np.linalg.norm(tr.x, axis=1)
    print(f"LQR n = 3: |x| at 5 s {err[500] * 1e3:.2f} mm, at 10 s {err[-1] * 1e3:.2f} mm")
    assert tr.termination is TerminationReason.COMPLETED
    assert np.max(err[500:]) <= 5e-3  # settled to 5 mm from t = 5 s on
    deflection = np.degrees(np.arccos(np.clip(tr.q[-1, :, 2], -1, 1)))
    assert np.max(deflection) < 0.5  # the links hang straight again


@pytest.mark.parametrize("model,expect_exact", [("plant", True), ("nominal", False)])
def test_omega_c_and_its_derivative_equal_finite_differences_of_R_c(model, expect_exact):
    # Along the paper's manoeuvre (integral terms off, so A is smooth), R_c is rebuilt from the recorded A and
    # differenced. With the plant's accelerations the derivatives are exact; with the disturbance-free model
    # they are not (Delta_x is unknown to it), which shows the check can fail.
    p = paper_params()
    tr = run(p, _paper_start(), Geometric(integral=False, derivative_model=model), duration=1.5, step=1e-4,
             output_interval=1e-4)
    d = tr.diagnostics
    b1 = np.array([1.0, 0.0, 0.0])
    Rc = np.array([commanded_attitude(a, np.zeros(3), np.zeros(3), b1, 9.81)[1] for a in d["A"]])
    h = tr.t[1] - tr.t[0]
    W_fd = np.array([so3_log(Rc[i].T @ Rc[i + 1]) - so3_log(Rc[i].T @ Rc[i - 1])
                     for i in range(1, len(Rc) - 1)]) / (2 * h)
    Wd_fd = (d["Omega_c"][2:] - d["Omega_c"][:-2]) / (2 * h)
    err = np.max(np.abs(W_fd - d["Omega_c"][1:-1])) / np.max(np.abs(d["Omega_c"]))
    errd = np.max(np.abs(Wd_fd - d["dOmega_c"][1:-1])) / np.max(np.abs(d["dOmega_c"]))
    print(f"{model}: relative error of Omega_c {err:.1e}, of dOmega_c {errd:.1e}")
    if expect_exact:
        # Central differences at h = 1e-4 s err by h^2 |d3 R_c/dt3| / 6 ~ 1e-6 of the peak rates (measured 8e-7).
        assert err < 1e-5 and errd < 1e-4
    else:
        assert err > 1e-3


def test_printed_gain_structure_does_not_stabilise_the_paper_example():
    p = paper_params()
    tr = run(p, _paper_start(), Geometric(gain_structure="printed", integral=False, max_link_angle=179.0),
             duration=10.0, step=1e-3, output_interval=1e-2)
    err = np.linalg.norm(tr.x, axis=1)
    # Unstable closed loop (spectral abscissa +0.73): it leaves the domain or ends far from x_d.
    assert tr.termination is not TerminationReason.COMPLETED or err[-1] > 1.0


def test_zero_order_hold_at_120_hz_holds_inputs_and_converges():
    p = paper_params()
    h = 1.0 / 1200.0
    short = run(p, _paper_start(), Geometric(rate=120.0), duration=0.5, step=h, output_interval=h)
    f = short.f[:600].reshape(60, 10)
    # Inputs are held for exactly one control period (10 steps) and change from one period to the next.
    assert np.all(f == f[:, :1]) and np.all(np.diff(f[:, 0]) != 0.0)
    tr = run(p, _paper_start(), Geometric(rate=120.0), duration=10.0, step=h, output_interval=10 * h)
    ref = run(p, _paper_start(), Geometric(), duration=10.0, step=h, output_interval=10 * h)
    assert tr.termination is TerminationReason.COMPLETED
    assert np.linalg.norm(tr.x[-1]) < 5e-3 and np.linalg.norm(ref.x[-1]) < 5e-3
    # 120 Hz is ~10x the fastest closed-loop pole: the sampled run stays within centimetres of the continuous one.
    assert np.max(np.abs(tr.x - ref.x)) < 0.02


def test_simplified_model_controller_of_section_3_converges():
    p = paper_params()
    tr = run(p, _paper_start(), LinearSimplified(), duration=10.0, step=1e-3, output_interval=1e-2)
    assert tr.termination is TerminationReason.COMPLETED
    assert np.linalg.norm(tr.x[-1]) < 5e-3
    # The force u acts directly: the recorded control force is A, and no moment is applied.
    assert np.allclose(tr.u, tr.diagnostics["A"]) and np.all(tr.M == 0.0)


def test_dop853_reference_integrates_the_closed_loop():
    p = paper_params()
    a = run(p, _paper_start(), Geometric(integral=False), duration=1.0, step=2.5e-4, output_interval=0.05)
    b = run(p, _paper_start(), Geometric(integral=False), duration=1.0, step=2.5e-4, output_interval=0.05,
            integrator="dop853")
    assert np.max(np.abs(a.x - b.x)) < 1e-7  # RKMK4 at h = 2.5e-4 on the closed loop vs DOP853 at 1e-12


def _hover_state(x, q=None, R=None):
    n = 5
    return State(x=x, v=[0, 0, 0], R=np.eye(3) if R is None else R, Omega=[0, 0, 0],
                 q=np.tile([0, 0, 1.0], (n, 1)) if q is None else q, omega=np.zeros((n, 3)))


@pytest.mark.parametrize("case", ["thrust_vanishes", "b1d_parallel", "link_up", "psi_bound"])
def test_leaving_the_controller_domain_stops_with_a_reason_and_no_nan(case):
    p = paper_params(force_disturbance=np.zeros(3), moment_disturbance=np.zeros(3))
    z_zero = -p.M00 * p.gravity / 12.8  # height above x_d where -k_x dx cancels the hover term exactly
    config = Geometric(integral=False)
    if case == "thrust_vanishes":
        s0, want = _hover_state([0.0, 0.0, z_zero]), "|A| -> 0"
    elif case == "b1d_parallel":
        s0, want = _hover_state([1.0, 0.0, z_zero]), "parallel"  # A = -k_x e1: b3c = e1 = b1d
    elif case == "link_up":
        q = np.tile([0, 0, 1.0], (5, 1))
        q[4] = [np.sin(np.radians(175)), 0.0, np.cos(np.radians(175))]
        s0, want = _hover_state([0.0, 0.0, 0.0], q=q), "points up"
    else:
        config = Geometric(integral=False, psi_max=0.01)
        s0, want = _hover_state([0.0, 0.0, 0.0], R=so3_exp(np.array([0.3, 0.0, 0.0]))), "Psi"
    tr = run(p, s0, config, duration=1.0, step=1e-3, output_interval=1e-2)
    assert tr.termination is TerminationReason.CONTROLLER_DOMAIN
    assert want in tr.message and "at t = 0 s" in tr.message
    assert len(tr) == 0 or np.all(np.isfinite(tr.x))


def test_tangent_jerk_matches_complex_step():
    """The forward-mode jerk of the accelerations equals the complex-step derivative to round-off."""
    from cablequad.model.dynamics.fast import accelerations_tangent, accelerations_ws, pack_params
    from cablequad.model.params import Params
    from cablequad.model.state import LINKS_START

    rng = np.random.default_rng(7)
    for n in (1, 2, 5, 13):
        A = rng.normal(size=(3, 3)) * 0.01
        P = pack_params(Params(mass=rng.uniform(0.2, 1.0), inertia=A @ A.T + 0.01 * np.eye(3),
                               link_masses=rng.uniform(0.05, 0.5, n), link_lengths=rng.uniform(0.05, 0.5, n),
                               force_disturbance=rng.normal(size=3) * 0.1, moment_disturbance=rng.normal(size=3) * 0.1))
        y = rng.normal(size=LINKS_START + 6 * n)
        q = y[LINKS_START:LINKS_START + 3 * n].reshape(n, 3)
        q /= np.linalg.norm(q, axis=1)[:, None]
        Fth = rng.normal(size=3) * 5.0
        dF = rng.normal(size=3)
        acc, ws = np.empty(6 + 3 * n), np.empty(8 * n)
        accelerations_ws(y, Fth, np.zeros(3), P, n, acc, ws)
        jerk = np.empty(6 + 3 * n)
        accelerations_tangent(y, Fth, (dF[0], dF[1], dF[2]), acc, P, n, jerk, ws)
        hstep = 1e-30
        yc = y.astype(complex)
        w = y[LINKS_START + 3 * n:].reshape(n, 3)
        yc[LINKS_START:LINKS_START + 3 * n] += 1j * hstep * np.cross(w, q).ravel()
        yc[LINKS_START + 3 * n:] += 1j * hstep * acc[6:]
        accc = np.empty(6 + 3 * n, complex)
        accelerations_ws(yc, Fth + 1j * hstep * dF, np.zeros(3, complex), P, n, accc, np.empty(4 * n, complex))
        ref = accc.imag / hstep
        sel = np.r_[0:3, 6:6 + 3 * n]
        scale = np.max(np.abs(ref[sel]))
        assert np.max(np.abs(jerk[sel] - ref[sel])) <= 1e-14 * scale
