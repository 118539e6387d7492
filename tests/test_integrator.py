"""RKMK4 on the manifold: measured order, invariants, energy and work balance, closed-form pendulum."""

import numpy as np
import pytest

from cablequad.control import OpenLoop
from cablequad.model.dynamics import energies, external_power
from cablequad.model.params import Params
from cablequad.model.state import State
from cablequad.simulation.loop import run, simulate_open_loop
from conftest import curved_cable, paper_params, random_params, random_state


def _paper_start(spin=True):
    p = paper_params()
    q = curved_cable(p.n)
    w = np.cross(np.tile([0.0, 3.0, 0.0], (p.n, 1)), q) if spin else np.zeros((p.n, 3))
    w -= np.sum(w * q, 1)[:, None] * q
    return p, State(x=[0.6, -0.7, 0.2], v=[0.1, 0, 0], R=np.eye(3), Omega=[1.0, -2.0, 3.0], q=q, omega=w)


def test_rkmk4_converges_with_order_four():
    p, s0 = _paper_start()
    ref = simulate_open_loop(p, s0, 9.0, [0.01, -0.02, 0.0], 1.0, 1e-3, 0.1, integrator="dop853")
    hs = np.array([1e-2, 5e-3, 2.5e-3, 1.25e-3])
    errs = []
    for h in hs:
        tr = simulate_open_loop(p, s0, 9.0, [0.01, -0.02, 0.0], 1.0, h, 0.1)
        errs.append(max(np.max(np.abs(tr.x - ref.x)), np.max(np.abs(tr.q - ref.q)), np.max(np.abs(tr.R - ref.R))))
    slope = np.polyfit(np.log(hs), np.log(errs), 1)[0]
    print(f"global errors {errs}, measured order {slope:.3f}")
    assert 3.8 < slope < 4.2  # order 4 up to the pre-asymptotic spread of four step sizes


def test_invariants_hold_to_1e_12_after_1e5_steps():
    p, s0 = _paper_start()
    tr = simulate_open_loop(p, s0, 10.0, [0.002, 0.001, -0.001], 100.0, 1e-3, 0.1)
    assert len(tr) == 1001 and tr.termination.value == "completed"
    assert np.max(np.abs(np.linalg.norm(tr.q, axis=2) - 1.0)) <= 1e-12
    assert np.max(np.abs(np.sum(tr.q * tr.omega, axis=2))) <= 1e-12
    RtR = np.einsum("nji,njk->nik", tr.R, tr.R)
    assert np.max(np.abs(RtR - np.eye(3))) <= 1e-12
    assert np.min(np.linalg.det(tr.R)) > 0


@pytest.mark.parametrize("case", ["paper_n5", "random_n8"])
def test_energy_is_conserved_in_free_fall(case, rng):
    if case == "paper_n5":
        p, s0 = _paper_start()
        p = p.with_(force_disturbance=np.zeros(3), moment_disturbance=np.zeros(3))
    else:
        p = random_params(8, rng, disturbances=False)
        s0 = random_state(8, rng, spin=2.0)
    drifts = []
    for h in (2e-3, 1e-3):
        # a random chain falling freely can push (rods bent past 90 deg): the rigid-rod model is what is checked
        tr = run(p, s0, OpenLoop(thrust=0.0), duration=5.0, step=h, output_interval=0.01, on_slack="continue")
        E = energies(tr, p)[2]
        T0 = energies(tr.state(0), p)[0]
        drifts.append(np.max(np.abs(E - E[0])) / T0)
    print(f"{case}: relative energy drift over 5 s: h=2e-3 {drifts[0]:.2e}, h=1e-3 {drifts[1]:.2e}")
    assert drifts[1] < 1e-6  # an O(h^4) method at h = 1e-3 on rates of a few rad/s
    assert drifts[0] / drifts[1] > 10  # the drift is truncation error of order ~4, not a modelling error


def test_work_energy_balance_with_thrust_and_moment():
    p, s0 = _paper_start()
    f, M = 7.0, np.array([0.003, -0.002, 0.001])
    residuals = []
    for h in (1e-3, 5e-4):
        tr = simulate_open_loop(p, s0, f, M, 2.0, h, 1e-3)
        E = energies(tr, p)[2]
        residuals.append(np.max(np.abs(E - E[0] - tr.work)))
    scale = np.max(np.abs(E))
    print(f"work-energy residual over 2 s: {residuals} J at h = 1e-3, 5e-4 (energy scale {scale:.1f} J)")
    # The balance E - E0 = W holds up to truncation error: small, and shrinking at order ~4 (16x per halving).
    assert residuals[1] < 1e-9 * scale
    assert residuals[0] / residuals[1] > 12
    # The integrated work equals the quadrature of the power of the inputs evaluated from the samples.
    power = external_power(tr, tr.f, tr.M, p)
    h = tr.t[1] - tr.t[0]
    simpson = h / 3 * (power[0] + power[-1] + 4 * power[1:-1:2].sum() + 2 * power[2:-1:2].sum())
    assert tr.work[-1] == pytest.approx(simpson, rel=1e-7)  # Simpson's h^4 error at h = 1e-3


def test_single_pendulum_period_matches_small_oscillation_formula():
    l, g, theta0 = 0.7, 9.81, 0.01
    # A quadrotor 1e6 times heavier than the bob: its reaction shifts the period by ~ m1/(2m) = 5e-7.
    p = Params(mass=1e6 * 0.036, inertia=[1, 1, 1], link_masses=[0.036], link_lengths=[l], gravity=g)
    s0 = State(x=[0, 0, 0], v=[0, 0, 0], R=np.eye(3), Omega=[0, 0, 0],
               q=[[np.sin(theta0), 0, np.cos(theta0)]], omega=[[0, 0, 0]])
    T_expected = 2 * np.pi * np.sqrt(l / g)
    tr = run(p, s0, OpenLoop(), duration=10 * T_expected // 0.001 * 0.001, step=1e-3, output_interval=1e-3)
    qx = tr.q[:, 0, 0]
    idx = np.nonzero((qx[:-1] > 0) & (qx[1:] <= 0))[0]
    crossings = tr.t[idx] + qx[idx] / (qx[idx] - qx[idx + 1]) * (tr.t[idx + 1] - tr.t[idx])
    T = np.mean(np.diff(crossings))
    # Finite amplitude lengthens T by theta0^2/16 = 6e-6; linear interpolation of crossings errs ~1e-7.
    assert T == pytest.approx(T_expected, rel=1.5e-5)


def test_dop853_reference_and_rkmk4_agree_at_fine_step():
    p, s0 = _paper_start()
    a = simulate_open_loop(p, s0, 9.5, [0.0, 0.0, 0.0], 1.0, 2.5e-4, 0.05)
    b = simulate_open_loop(p, s0, 9.5, [0.0, 0.0, 0.0], 1.0, 2.5e-4, 0.05, integrator="dop853")
    # RKMK4 errs 7e-9 at h = 1e-3 on this spinning start, so ~3e-11 at h/4; DOP853 runs at rtol = atol = 1e-12.
    assert np.max(np.abs(a.x - b.x)) < 1e-9


def test_samples_are_at_exact_multiples_of_the_output_interval():
    p, s0 = _paper_start(spin=False)
    tr = simulate_open_loop(p, s0, 9.81, [0, 0, 0], 0.3, 1e-3, 0.01)
    assert len(tr) == 31 and tr.t[-1] == pytest.approx(0.3, abs=0)
    assert np.array_equal(tr.t, np.arange(31) * 0.01)
