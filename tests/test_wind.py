"""Wind and drag: dense vs O(n) with drag, the analytic cable angle in steady wind, a falling chain's terminal
velocity, Dryden gust statistics and spectrum, the work-energy balance and RKMK4's order with drag."""

import numpy as np
import pytest
import scipy.linalg
import scipy.signal
from hypothesis import given
from hypothesis import strategies as st

from cablequad.control import OpenLoop
from cablequad.model.dynamics import accelerations, accelerations_dense, energies, system_matrix
from cablequad.model.dynamics.fast import accelerations_into, pack_params
from cablequad.model.params import Params
from cablequad.model.state import State
from cablequad.model.wind import (
    Turbulence,
    Wind,
    dryden_filters,
    dryden_spectrum,
    exact_discretization,
    gust_samples,
)
from cablequad.simulation.io import energy_report
from cablequad.simulation.loop import run
from conftest import curved_cable, random_params, random_state

E3 = np.array([0.0, 0.0, 1.0])
EPS = np.finfo(float).eps


def _windy(p: Params, rng) -> Params:
    return p.with_(vehicle_drag=rng.uniform(0.0, 1.0, 3), cable_drag=rng.uniform(0.0, 0.2, p.n),
                   wind=Wind(mean=rng.normal(size=3) * 5.0))


@given(n=st.integers(1, 12), seed=st.integers(0, 2 ** 32 - 1))
def test_dense_rows_with_drag_forces_agree_with_the_on_tension_solve(n, seed):
    # The dense rows get drag as generalized forces (virtual work on delta x_i); the O(n) solve as forces on the
    # bodies: two derivations of the same equations.
    rng = np.random.default_rng(seed)
    p = _windy(random_params(n, rng), rng)
    s = random_state(n, rng)
    u = (rng.uniform(0, 20), rng.normal(size=3) * 0.1)
    fast = accelerations(0.0, s, u, p)
    dense = accelerations_dense(0.0, s, u, p)
    # Round-off of the dense solve grows with its condition number; 100 eps per unit, as without drag.
    tol = 100 * EPS * np.linalg.cond(system_matrix(s, p))
    for a, b in zip(fast, dense):
        assert np.max(np.abs(a - b)) <= tol * max(1.0, np.max(np.abs(b)))


def test_drag_changes_the_accelerations_and_still_air_without_drag_is_the_old_model(rng):
    p = random_params(4, rng)
    s = random_state(4, rng)
    u = (9.0, np.zeros(3))
    calm = accelerations(0.0, s, u, p)
    windy = accelerations(0.0, s, u, _windy(p, rng))
    assert np.max(np.abs(calm[0] - windy[0])) > 1e-3
    # Wind without drag coefficients acts on nothing: bit for bit the drag-free model.
    for a, b in zip(calm, accelerations(0.0, s, u, p.with_(wind=Wind(mean=[3.0, -1.0, 0.5])))):
        assert np.array_equal(a, b)


def _steady_chain():
    """Three links in a 5 m/s wind along e1, with quadrotor drag (a heavy damping of its drift)."""
    return Params(mass=0.5, inertia=[0.557e-2, 0.557e-2, 1.05e-2], link_masses=[0.1, 0.05, 0.1],
                  link_lengths=[0.3, 0.2, 0.3], vehicle_drag=[2.0, 2.0, 3.0], cable_drag=[0.02, 0.01, 0.05],
                  wind=Wind(mean=[5.0, 0.0, 0.0]))


def _lean(p: Params):
    """The analytic cable at rest in the steady wind w: T_i q_i = sum_{j>=i} (m_j g e3 + c_j |w| w), so
    tan(theta_i) = sum_{j>=i} c_j |w|^2 / (g sum_{j>=i} m_j), leaning downwind."""
    w = p.wind.mean
    tail_c = np.cumsum(p.cable_drag[::-1])[::-1]
    theta = np.arctan(tail_c * np.linalg.norm(w) ** 2 / (p.gravity * p.tail_masses))
    return theta, np.stack([np.sin(theta), np.zeros(p.n), np.cos(theta)], axis=1)


def test_steady_wind_cable_angle_is_an_equilibrium():
    p = _steady_chain()
    _, q = _lean(p)
    s = State(x=np.zeros(3), v=np.zeros(3), R=np.eye(3), Omega=np.zeros(3), q=q, omega=np.zeros((p.n, 3)))
    w = p.wind.mean
    # The quadrotor (level, at rest) carries its weight, its drag D w and the cable's load: the force it must
    # apply is the total of the weights and drags, reversed.
    F_links = p.cable_drag[:, None] * np.linalg.norm(w) * w
    Fth = -(p.M00 * p.gravity * E3 + p.vehicle_drag * w + F_links.sum(axis=0))
    out = np.empty(6 + 3 * p.n)
    accelerations_into(s.pack(), Fth, np.zeros(3), pack_params(p), p.n, out)
    # Forces of O(10 N) cancel: round-off of a few eps per unit force.
    assert np.max(np.abs(out)) <= 100 * EPS * np.max(np.abs(Fth)) / p.link_masses.min()


def test_damped_run_in_steady_wind_converges_to_the_analytic_cable_angle():
    p = _steady_chain()
    theta, _ = _lean(p)
    w = p.wind.mean
    # A level quadrotor at hover thrust; Delta_x cancels the horizontal load at the equilibrium, so the state
    # of the previous test is the rest point. Started hanging straight down, the links' drag damps the swing
    # and the quadrotor's drag its drift.
    load = p.vehicle_drag * w + (p.cable_drag[:, None] * np.linalg.norm(w) * w).sum(axis=0)
    p = p.with_(force_disturbance=-load, moment_disturbance=np.zeros(3))
    tr = run(p, State.hanging(p.n), OpenLoop(thrust=p.hover_thrust), duration=30.0, step=1e-3, output_interval=0.1)
    got = np.arctan2(tr.q[-1, :, 0], tr.q[-1, :, 2])
    err = np.max(np.abs(got - theta))
    print(f"steady-wind cable angles {np.degrees(got)} deg, analytic {np.degrees(theta)} deg, error {err:.2e} rad")
    # The slowest mode (the drift, damping time M00 / D ~ 0.4 s) has decayed by e^-70 after 30 s; what is left
    # is the integrator's and round-off's.
    assert err < 1e-9
    assert np.max(np.abs(tr.v[-1])) < 1e-9
    assert np.array_equal(tr.extra["wind"], np.tile(w, (len(tr), 1)))


def test_falling_chain_reaches_the_terminal_velocity_of_weight_equals_drag():
    # f = 0, no wind, level: the chain falls straight, all bodies at one speed V(t) with
    # M00 dV/dt = M00 g - D_3 V - C V^2 (C = sum c_i): a Riccati equation with the closed form below.
    p = Params(mass=0.5, inertia=[0.557e-2, 0.557e-2, 1.05e-2], link_masses=[0.1] * 3, link_lengths=[0.2] * 3,
               vehicle_drag=[0.3, 0.3, 0.4], cable_drag=[0.001] * 3)
    D3, C, M = p.vehicle_drag[2], p.cable_drag.sum(), p.M00
    roots = np.roots([C, D3, -M * p.gravity])  # the terminal velocity V+ > 0 and V- < 0
    Vp, Vm = roots.max(), roots.min()
    tr = run(p, State.hanging(p.n), OpenLoop(thrust=0.0), duration=60.0, step=1e-3, output_interval=0.1)
    r = (Vp / Vm) * np.exp(-(C / M) * (Vp - Vm) * tr.t)
    V = (Vp - r * Vm) / (1.0 - r)
    err = np.max(np.abs(tr.v[:, 2] - V))
    print(f"terminal velocity {tr.v[-1, 2]:.12f} m/s, weight = drag gives {Vp:.12f} m/s, max error along the "
          f"fall {err:.2e} m/s")
    # RK4 at h = 1e-3 on a time scale M00 / (D_3 + 2 C V) ~ 1.6 s: truncation ~1e-13; round-off of 6e4 steps.
    assert err < 1e-10 * Vp
    # reached from rest: the approach decays as exp(-(C / M00)(V+ - V-) t), e^-38 after 60 s
    assert abs(tr.v[-1, 2] - Vp) < 1e-10 * Vp
    assert np.max(np.abs(tr.q - E3)) < 1e-12  # it falls straight: the links stay vertical


def test_dryden_filters_have_the_stationary_variance_sigma_squared():
    sigma, L, V = np.array([1.0, 0.7, 0.5]), np.array([200.0, 150.0, 50.0]), 6.0
    A, B, C = dryden_filters(sigma, L, V)
    P = scipy.linalg.solve_continuous_lyapunov(A, -B @ B.T)
    assert np.allclose(np.diag(C @ P @ C.T), sigma ** 2, rtol=1e-12)
    # and the Dryden spectra integrate to sigma^2 (the same normalisation, by quadrature)
    w = np.concatenate([[0.0], np.logspace(-6, 4, 200001)])
    S = dryden_spectrum(w, sigma, L, V)
    assert np.allclose(np.trapezoid(S, w, axis=0), sigma ** 2, rtol=1e-3)  # tail beyond 1e4 rad/s ~ 1e-4


def test_van_loan_discretization_is_exact():
    A, B, _ = dryden_filters([1.0, 1.0, 0.5], [20.0, 20.0, 5.0], 5.0)
    dt = 0.3
    Phi, Q = exact_discretization(A, B, dt)
    assert np.allclose(Phi, scipy.linalg.expm(A * dt), rtol=0, atol=1e-14)
    # Q = P - Phi P Phi^T for the stationary covariance P (one step keeps a stationary process stationary)
    P = scipy.linalg.solve_continuous_lyapunov(A, -B @ B.T)
    assert np.allclose(Q, P - Phi @ P @ Phi.T, rtol=0, atol=1e-12 * np.max(np.abs(P)))


def _long_gusts():
    turb = Turbulence(sigma=[1.0, 0.8, 0.5], length_scale=[20.0, 20.0, 10.0], seed=7)
    return turb, 5.0, 0.05, 800_000  # V = 5 m/s: tau = 4, 4, 2 s; 40 000 s, 10 000 correlation times


def test_gust_rms_per_axis_matches_sigma_within_the_estimators_standard_error():
    turb, V, dt, N = _long_gusts()
    g = gust_samples(turb, V, dt, N)
    A, B, C = dryden_filters(turb.sigma, turb.length_scale, V)
    P = scipy.linalg.solve_continuous_lyapunov(A, -B @ B.T)
    Phi, _ = exact_discretization(A, B, dt)
    # Standard error of the sample variance of a Gaussian process: Var = (2/N) sum_k C_k^2 over all lags, with
    # the exact autocovariance C_k = C Phi^k P C^T; 40 correlation times' worth of lags is the whole sum.
    lags = int(40 * turb.length_scale.max() / V / dt)
    Ck = np.empty((lags, 3))
    M = P.copy()
    for k in range(lags):
        Ck[k] = np.diag(C @ M @ C.T)
        M = Phi @ M
    se_var = np.sqrt(2.0 / N * (Ck[0] ** 2 + 2.0 * np.sum(Ck[1:] ** 2, axis=0)))
    rms = np.sqrt(np.mean(g ** 2, axis=0))
    se_rms = se_var / (2.0 * turb.sigma)
    print(f"gust RMS {rms} m/s, sigma {turb.sigma} m/s, standard errors {se_rms} m/s")
    assert np.all(np.abs(rms - turb.sigma) < 4.0 * se_rms)  # 4 standard errors: fails by chance ~1e-4
    assert np.all(se_rms < 0.02 * turb.sigma)  # and the run is long enough for that to mean something


def test_gust_spectrum_matches_the_dryden_form():
    turb, V, dt, N = _long_gusts()
    g = gust_samples(turb, V, dt, N)
    nper = 2 ** 14
    f, S = scipy.signal.welch(g, fs=1.0 / dt, nperseg=nper, axis=0)  # one-sided, per Hz
    omega = 2 * np.pi * f
    model = 2 * np.pi * dryden_spectrum(omega, turb.sigma, turb.length_scale, V)  # Phi d omega = S df
    segments = 2 * N // nper - 1  # Welch's 50 % overlap
    tau = turb.length_scale / V
    for axis in range(3):
        edges = np.logspace(np.log10(0.5 / tau[axis]), np.log10(20.0 / tau[axis]), 6)  # around the corner 1/tau
        for lo, hi in zip(edges[:-1], edges[1:]):
            band = (omega >= lo) & (omega < hi)
            ratio = np.mean(S[band, axis]) / np.mean(model[band, axis])
            # Each band averages >= 10 bins of ~97 segments: relative standard error <= 1/sqrt(970) ~ 3.2 %
            # (adjacent Hann bins correlate: count half); 15 % is ~3 of those. Sampling at 20 Hz aliases < 1 % there.
            assert band.sum() >= 10 and segments > 90
            assert abs(ratio - 1.0) < 0.15, (axis, lo, hi, ratio)


def test_same_seed_same_gusts_and_a_longer_table_begins_with_a_shorter_one():
    turb = Turbulence(sigma=[1.0, 1.0, 0.5], length_scale=[200.0, 200.0, 50.0], seed=3)
    wind = Wind(mean=[5.0, 0.0, 0.0], turbulence=turb)
    a = wind.nodes(5e-4, 2001)
    assert np.array_equal(a, Wind(mean=[5.0, 0.0, 0.0], turbulence=turb).nodes(5e-4, 2001))
    assert np.array_equal(a, wind.nodes(5e-4, 5001)[:2001])
    other = Wind(mean=[5.0, 0.0, 0.0], turbulence=Turbulence(sigma=turb.sigma, length_scale=turb.length_scale,
                                                             seed=4)).nodes(5e-4, 2001)
    assert not np.allclose(a, other)


def test_turbulence_axes_follow_the_mean_winds_horizontal_direction():
    w = Wind(mean=[3.0, 4.0, 1.0], turbulence=Turbulence(sigma=[1, 0, 0], length_scale=[100, 100, 100]))
    ax = w.axes()
    assert np.allclose(ax @ ax.T, np.eye(3), atol=1e-15)
    assert np.allclose(ax[0], [0.6, 0.8, 0.0]) and np.allclose(ax[2], E3)
    # only a longitudinal gust: the wind moves along e_u only
    d = w.nodes(0.1, 100) - w.mean
    assert np.allclose(np.cross(d, ax[0]), 0.0, atol=1e-14)
    assert np.allclose(Wind(mean=[5.0, 0.0, 0.0]).axes(), np.eye(3))


def _gusty(p: Params) -> Params:
    return p.with_(vehicle_drag=[0.1, 0.1, 0.2], cable_drag=np.full(p.n, 0.05),
                   wind=Wind(mean=[5.0, 0.0, 0.0], turbulence=Turbulence(sigma=[1.0, 1.0, 0.5],
                                                                         length_scale=[20.0, 20.0, 5.0])))


def _swinging(p: Params) -> State:
    q = curved_cable(p.n)
    w = np.cross(np.tile([0.0, 3.0, 0.0], (p.n, 1)), q)
    w -= np.sum(w * q, 1)[:, None] * q
    return State(x=np.zeros(3), v=[0.5, 0.0, -0.2], R=np.eye(3), Omega=[0.5, -0.3, 0.2], q=q, omega=w)


def test_work_energy_balance_includes_the_drag_work():
    p = _gusty(Params(mass=0.5, inertia=[0.557e-2, 0.557e-2, 1.05e-2], link_masses=[0.1] * 5,
                      link_lengths=[0.1] * 5))
    s0 = _swinging(p)
    tr = run(p, s0, OpenLoop(thrust=8.0, moment=[0.001, 0.0, 0.0]), duration=2.0, step=1e-3, output_interval=1e-3)
    rep = energy_report(tr, p)
    E = energies(tr, p)[2]
    drag_work = tr.work[-1] - run(p.without_drag(), s0, OpenLoop(thrust=8.0, moment=[0.001, 0.0, 0.0]),
                                  duration=2.0, step=1e-3, output_interval=1e-3).work[-1]
    half = energy_report(run(p, s0, OpenLoop(thrust=8.0, moment=[0.001, 0.0, 0.0]), duration=2.0, step=5e-4,
                             output_interval=1e-3), p)
    print(f"energy residual with drag in gusts: {rep['max_energy_balance_error_J']:.2e} J "
          f"({rep['max_energy_balance_error_relative']:.2e} relative) at h = 1e-3, "
          f"{half['max_energy_balance_error_J']:.2e} J at 5e-4; the run's W differs from the drag-free one's by "
          f"{drag_work:.3f} J")
    # The drag's work is O(10 J) and the balance holds to the integrator's error: RKMK4 on a rough input
    # (the Dryden gust's increments ~ sqrt(dt)) is of order 2 (measured 1.4e-7 J, 3e-8 relative, at h = 1e-3;
    # 3.6x less at h / 2); without the gusts it is of order 4 (the next test).
    assert abs(drag_work) > 1e-2
    assert rep["max_energy_balance_error_J"] < 1e-7 * np.max(np.abs(E))
    assert rep["max_energy_balance_error_J"] / half["max_energy_balance_error_J"] > 3
    assert tr.extra["wind"].shape == (len(tr), 3) and np.std(tr.extra["wind"][:, 1]) > 0


def test_work_energy_residual_with_drag_and_steady_wind_shrinks_at_order_four():
    p = _gusty(Params(mass=0.5, inertia=[0.557e-2, 0.557e-2, 1.05e-2], link_masses=[0.1] * 5,
                      link_lengths=[0.1] * 5))
    p = p.with_(wind=Wind(mean=p.wind.mean))
    s0 = _swinging(p)
    res = []
    for h in (1e-3, 5e-4):
        tr = run(p, s0, OpenLoop(thrust=8.0), duration=2.0, step=h, output_interval=1e-2)
        res.append(energy_report(tr, p)["max_energy_balance_error_J"])
    print(f"energy residual with drag in steady wind: {res} J at h = 1e-3, 5e-4")
    assert res[0] / res[1] > 12  # 16 for order 4, less the pre-asymptotic spread


def test_rkmk4_converges_with_order_four_with_drag_and_steady_wind():
    p = _gusty(Params(mass=0.5, inertia=[0.557e-2, 0.557e-2, 1.05e-2], link_masses=[0.1] * 5,
                      link_lengths=[0.1] * 5))
    p = p.with_(wind=Wind(mean=p.wind.mean))
    s0 = _swinging(p)
    args = dict(duration=1.0, output_interval=0.1)
    ref = run(p, s0, OpenLoop(thrust=9.0), step=1e-3, integrator="dop853", **args)
    hs = np.array([1e-2, 5e-3, 2.5e-3, 1.25e-3])
    errs = []
    for h in hs:
        tr = run(p, s0, OpenLoop(thrust=9.0), step=h, **args)
        errs.append(max(np.max(np.abs(tr.x - ref.x)), np.max(np.abs(tr.q - ref.q)), np.max(np.abs(tr.R - ref.R))))
    slope = np.polyfit(np.log(hs), np.log(errs), 1)[0]
    print(f"with drag: global errors {errs}, measured order {slope:.3f}")
    assert 3.8 < slope < 4.2  # order 4 up to the pre-asymptotic spread of four step sizes (as without drag)


def test_dop853_and_rkmk4_agree_in_gusts():
    p = _gusty(Params(mass=0.5, inertia=[0.557e-2, 0.557e-2, 1.05e-2], link_masses=[0.1] * 3,
                      link_lengths=[0.2] * 3))
    s0 = _swinging(p)
    a = run(p, s0, OpenLoop(thrust=8.0), duration=1.0, step=2.5e-4, output_interval=0.05)
    b = run(p, s0, OpenLoop(thrust=8.0), duration=1.0, step=2.5e-4, output_interval=0.05, integrator="dop853")
    assert np.array_equal(a.extra["wind"], b.extra["wind"])  # one table, one wind
    # DOP853 integrates the lines between the nodes; RKMK4 weighs each step's three nodes as Simpson does, h/12
    # (w0 - 2 w_half + w1) apart from the lines' integral. The Dryden gust is rough (increments ~ sigma
    # sqrt(dt / tau)): that second difference is ~1e-2 m/s here, times the drag's gain 2 c |w| / m = 5 /s, a
    # random 1e-6 m/s per step, ~7e-5 m/s after 4000 steps and ~4e-5 m in position: 2e-4 m is 5x that. A wrong
    # wind in either (another time base, another table) would be off by ~drag gain x sigma x T^2 ~ 1 m.
    assert np.max(np.abs(a.x - b.x)) < 2e-4


@pytest.mark.parametrize("bad", [dict(vehicle_drag=[-0.1, 0, 0]), dict(cable_drag=[0.1, -0.1]),
                                 dict(cable_drag=[0.1, 0.1, 0.1])])
def test_params_refuse_negative_or_misshapen_drag(bad):
    with pytest.raises(ValueError):
        Params(mass=1.0, inertia=[1, 1, 1], link_masses=[0.1, 0.1], link_lengths=[1, 1], **bad)


def test_turbulence_needs_a_mean_wind():
    with pytest.raises(ValueError, match="non-zero mean wind"):
        Wind(turbulence=Turbulence(sigma=[1, 1, 1], length_scale=[1, 1, 1]))


def test_the_integrated_work_is_the_quadrature_of_the_power_with_the_drags_share():
    """In steady wind (smooth inputs) the work the integrator carries equals Simpson's quadrature of
    ``external_power`` over the samples, the drag's power computed in NumPy from the recorded wind (independent of
    the compiled ``drag_power``); the drag-free power alone misses the drag's work by far more."""
    from cablequad.model.dynamics import external_power

    p = _gusty(Params(mass=0.5, inertia=[0.557e-2, 0.557e-2, 1.05e-2], link_masses=[0.1] * 5,
                      link_lengths=[0.1] * 5))
    p = p.with_(wind=Wind(mean=p.wind.mean))
    tr = run(p, _swinging(p), OpenLoop(thrust=8.0, moment=[0.001, 0.0, 0.0]), duration=1.0, step=1e-3,
             output_interval=1e-3)

    def simpson(power):
        h = tr.t[1] - tr.t[0]
        return h / 3 * (power[0] + power[-1] + 4 * power[1:-1:2].sum() + 2 * power[2:-1:2].sum())

    with_drag = simpson(external_power(tr, tr.f, tr.M, p, tr.extra["wind"]))
    still = simpson(external_power(tr, tr.f, tr.M, p.without_drag()))
    assert tr.work[-1] == pytest.approx(with_drag, rel=1e-7)  # Simpson's h^4 error at h = 1e-3
    assert abs(tr.work[-1] - still) > 1e3 * abs(tr.work[-1] - with_drag)
