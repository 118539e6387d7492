"""Rod tensions of a run (``Trajectory.tension``, the dynamics' own O(n) solve) and the payload position."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cablequad.control import OpenLoop
from cablequad.model.dynamics.fast import pack_params, tensions_into, thrust_force
from cablequad.model.dynamics.reference import accelerations_dense
from cablequad.model.params import Params
from cablequad.model.state import State
from cablequad.simulation.loop import run
from conftest import random_params, random_state

E3 = np.array([0.0, 0.0, 1.0])


def _tensions(state: State, Fth, params: Params) -> np.ndarray:
    out = np.empty((1, state.n))
    tensions_into(state.pack()[None, :], np.asarray(Fth, dtype=float)[None, :], pack_params(params), state.n, out)
    return out[0]


@given(masses=st.lists(st.floats(0.01, 2.0), min_size=1, max_size=6), quad=st.floats(0.1, 3.0),
       thrust_ratio=st.floats(0.0, 3.0))
def test_a_hanging_chain_under_vertical_thrust_carries_its_share_of_the_thrust_below_each_rod(masses, quad,
                                                                                            thrust_ratio):
    # At rest with every q_i = e3 and a vertical thrust F, the chain moves as one body (a = g - F / M00, e3 down):
    # m_a a = m_a g - t_a + t_{a+1} summed from the payload up gives t_i = (F / M00) sum_{a>=i} m_a; at hover
    # (F = M00 g) each rod carries the weight below it.
    n = len(masses)
    p = Params(mass=quad, inertia=[0.01, 0.01, 0.02], link_masses=masses, link_lengths=np.linspace(0.1, 0.5, n),
               gravity=9.81)
    F = thrust_ratio * p.M00 * p.gravity
    t = _tensions(State.hanging(n, x=[0.3, -1.0, 2.0]), -F * E3, p)
    # Round-off of O(n) operations on forces of the weight's size (g - g cancels when F -> 0).
    np.testing.assert_allclose(t, F / p.M00 * p.tail_masses, rtol=1e-12, atol=1e-12 * p.M00 * p.gravity)


def _balance_tensions(state: State, f: float, params: Params):
    """Tensions from Newton's law of each mass, with the accelerations of the DENSE solver (eqn:ELwm).

    From the payload inward ``t_i q_i = m_i g e3 + t_{i+1} q_{i+1} - m_i a_i``; returns the tensions and the largest
    part of those vectors off ``q_i`` (zero when the dense motion is the rods' motion).
    """
    ddx, _, domega = accelerations_dense(0.0, state, (f, np.zeros(3)), params)
    q, w = state.q, state.omega
    ddq = np.cross(domega, q) + np.cross(w, np.cross(w, q))  # eqn:qidot differentiated
    a = ddx + np.cumsum(params.link_lengths[:, None] * ddq, axis=0)  # accelerations of the masses
    n, g = state.n, params.gravity
    t, off, below = np.zeros(n), 0.0, np.zeros(3)
    for i in range(n - 1, -1, -1):
        vec = params.link_masses[i] * (g * E3 - a[i]) + below
        t[i] = vec @ q[i]
        off = max(off, float(np.linalg.norm(vec - t[i] * q[i])))
        below = t[i] * q[i]
    quad = params.mass * ddx - (thrust_force(f, state.R) + params.mass * g * E3 + params.force_disturbance + below)
    return t, off, float(np.linalg.norm(quad))


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5, 6])
def test_tensions_balance_each_mass_under_the_dense_solvers_accelerations(n, rng):
    for _ in range(10):
        p, s = random_params(n, rng), random_state(n, rng, spin=2.0)
        f = float(rng.uniform(0.0, 3.0) * p.M00 * p.gravity)
        ref, off, quad = _balance_tensions(s, f, p)
        scale = p.M00 * p.gravity + float(np.max(np.abs(ref)))
        # Two O(n^3) dense solves against the O(n) one: agreement to round-off of the force scale (N).
        assert off < 1e-10 * scale and quad < 1e-10 * scale
        np.testing.assert_allclose(_tensions(s, thrust_force(f, s.R), p), ref, rtol=0, atol=1e-10 * scale)


def _one_link_run(quad_mass, duration):
    p = Params(mass=quad_mass, inertia=[0.01, 0.01, 0.02], link_masses=[0.1], link_lengths=[0.4], gravity=9.81)
    theta0 = np.radians(40.0)
    s0 = State(x=np.zeros(3), v=np.zeros(3), R=np.eye(3), Omega=np.zeros(3),
               q=[[np.sin(theta0), 0.0, np.cos(theta0)]], omega=np.zeros((1, 3)))
    return p, theta0, run(p, s0, OpenLoop(), duration=duration, step=1e-3, output_interval=1e-2)


def test_one_link_tension_is_the_newton_closed_form_at_every_sample():
    # n = 1: m a_0 = u + m g e3 + t q, m_1 a_1 = m_1 g e3 - t q and q . (a_1 - a_0) = -l |dq/dt|^2 give
    # t = mu (l |omega|^2 - q . u / m) with mu = m m_1 / (m + m_1) (omega tangent).
    p, _, traj = _one_link_run(0.5, 2.0)
    q, w, m, m1 = traj.q[:, 0], traj.omega[:, 0], p.mass, p.link_masses[0]
    closed = m * m1 / (m + m1) * (p.link_lengths[0] * np.sum(w * w, axis=1) - np.sum(q * traj.u, axis=1) / m)
    np.testing.assert_allclose(traj.tension[:, 0], closed, rtol=1e-12)  # the same formula, round-off apart
    assert np.all(traj.tension > 0)  # a swinging pendulum under hover thrust stays taut


def test_a_pendulum_under_a_heavy_quadrotor_has_the_energy_closed_form_tension():
    # A quadrotor 1e5 times heavier than the bob at hover thrust is a fixed pivot to O(m_1 / m): then
    # l thetadot^2 = 2 g (cos(theta) - cos(theta_0)) (energy) and t = m_1 g cos(theta) + m_1 l thetadot^2
    # = m_1 g (3 cos(theta) - 2 cos(theta_0)) along the swing.
    p, theta0, traj = _one_link_run(1e4, 3.0)
    cos_theta = traj.q[:, 0, 2]
    m1 = p.link_masses[0]
    expected = m1 * p.gravity * (3.0 * cos_theta - 2.0 * np.cos(theta0))
    swing = np.degrees(np.arccos(cos_theta))
    assert swing.min() < 1.0 and swing.max() > 39.0  # the run sweeps the whole swing
    # O(m_1 / m) = 1e-5 from the moving pivot, plus the RKMK4 energy error at h = 1 ms (far smaller).
    np.testing.assert_allclose(traj.tension[:, 0], expected, rtol=1e-4)


def test_payload_is_the_last_mass_of_the_chain(rng):
    p = random_params(4, rng)
    traj = run(p, random_state(4, rng, spin=0.5), OpenLoop(), duration=0.05, step=1e-3, on_slack="continue")
    expected = traj.x + np.einsum("i,nij->nj", p.link_lengths, traj.q)  # x + sum_i l_i q_i
    np.testing.assert_allclose(traj.payload, expected, rtol=0, atol=1e-12)


def test_payload_needs_the_model_and_tension_without_record_or_model_is_nan(rng):
    import dataclasses

    p = random_params(2, rng)
    traj = dataclasses.replace(run(p, State.hanging(2), None, duration=0.01, step=1e-3), params=None)
    assert np.all(np.isfinite(traj.tension))  # recorded by the run: kept without the model
    with pytest.raises(ValueError, match="no model parameters"):
        _ = traj.payload
    unrecorded = dataclasses.replace(traj, tension=None)
    assert unrecorded.tension.shape == (len(traj), 2) and np.all(np.isnan(unrecorded.tension))
    computed = dataclasses.replace(traj, tension=None, params=p)  # e.g. an old file: the same solve afterwards
    np.testing.assert_array_equal(computed.tension, traj.tension)
    with pytest.raises(ValueError, match="tension has shape"):
        dataclasses.replace(traj, tension=traj.tension[:, :1])


# ---- the tensions a run records ----------------------------------------------------------------------------------
def _solved_along(traj) -> np.ndarray:
    """``tensions_into`` (the same solve, run afterwards) at the samples' states and inputs (and, with drag, in the
    recorded wind of each sample)."""
    N, n = len(traj), traj.n
    Y = np.concatenate([traj.x, traj.v, traj.R.reshape(N, 9), traj.Omega, traj.q.reshape(N, -1),
                        traj.omega.reshape(N, -1)], axis=1)
    out = np.empty((N, n))
    W = traj.extra.get("wind")
    tensions_into(np.ascontiguousarray(Y), np.ascontiguousarray(traj.u), pack_params(traj.params), n, out,
                  *(() if W is None else (np.ascontiguousarray(W),)))
    return out


def _gusty(p: Params) -> Params:
    """``p`` in a 4 m/s wind with Dryden gusts, with drag on the quadrotor and on every mass."""
    from cablequad.model.wind import Turbulence, Wind

    gusts = Turbulence(sigma=np.array([1.0, 0.8, 0.5]), length_scale=np.array([20.0, 20.0, 5.0]), seed=3)
    return p.with_(vehicle_drag=np.array([0.1, 0.1, 0.2]), cable_drag=np.full(p.n, 0.05),
                   wind=Wind(mean=np.array([4.0, 0.0, 0.0]), turbulence=gusts))


def _recorded_runs(rng, air=lambda p: p):
    from cablequad import Simulator
    from cablequad.control import Geometric
    from cablequad.studies.experiment import ExperimentConfig, run_experiment

    p = air(random_params(3, rng))
    s0 = random_state(3, rng, spin=0.5)  # some rods may push: the rigid-rod model goes on
    kw = dict(duration=0.05, step=1e-3, output_interval=1e-2, on_slack="continue")
    yield "rkmk4", run(p, s0, OpenLoop(), **kw)
    yield "dop853", run(p, s0, OpenLoop(), integrator="dop853", **kw)
    yield "sampled", run(p, State.hanging(3, x=[0.1, 0.0, 0.0]), Geometric(rate=100.0, gains="lqr"), **kw)
    sim = Simulator.of(p, s0, 1e-3, on_slack="continue")
    for _ in range(5):
        sim.step(p.hover_thrust * 1.1, np.zeros(3), 0.01)
    yield "simulator", sim.trajectory()
    if air(p) is p:  # the experiment's own plant is calm
        cfg = ExperimentConfig(timing={"duration": 0.1})
        yield "experiment", run_experiment(cfg, cfg.case_II).trajectory


@pytest.mark.parametrize("air", [lambda p: p, _gusty], ids=["calm", "gusts and drag"])
def test_every_path_records_the_solve_at_each_sample_state_under_its_inputs(rng, air):
    for name, traj in _recorded_runs(rng, air):
        assert ("wind" in traj.extra) == (air is _gusty), name  # the gusty runs record their wind
        assert traj.tension.shape == (len(traj), traj.n), name
        # the same compiled solve on the same numbers: identical, NaN only where no input was applied yet
        np.testing.assert_array_equal(traj.tension, _solved_along(traj), err_msg=name)
        assert np.all(np.isfinite(traj.tension[:-1])), name


@pytest.mark.parametrize("masses", [[0.1], [0.3, 0.05], [0.02, 0.2, 0.07, 0.11, 0.4]])
def test_hovering_at_rest_each_recorded_tension_is_the_weight_below_its_rod(masses):
    n = len(masses)
    p = Params(mass=0.8, inertia=[0.01, 0.01, 0.02], link_masses=masses, link_lengths=np.linspace(0.1, 0.3, n),
               gravity=9.81)
    traj = run(p, State.hanging(n), OpenLoop(), duration=0.2, step=1e-3, output_interval=1e-2)
    expected = p.gravity * np.cumsum(np.asarray(masses)[::-1])[::-1]  # T_i = g sum_{j >= i} m_j
    # The equilibrium holds exactly; the solve's round-off on forces of the weight's size.
    np.testing.assert_allclose(traj.tension, np.broadcast_to(expected, traj.tension.shape), rtol=1e-13,
                               atol=1e-13 * p.M00 * p.gravity)


def test_single_pendulum_under_a_free_quadrotor_has_the_two_body_closed_form_tension():
    # Hover thrust F = -M00 g e3 with R = I held: the relative coordinate r = l q obeys mu r'' = mu g' e3 - T q
    # (reduced mass mu = m m1 / M00, field g' = g M00 / m), a pendulum; released at rest from theta_0, energy gives
    # l thetadot^2 = 2 g' (cos(theta) - cos(theta_0)) and T = mu (g' cos(theta) + l thetadot^2)
    # = mu g' (3 cos(theta) - 2 cos(theta_0)) = m1 g (3 cos(theta) - 2 cos(theta_0)), for any quadrotor mass.
    p, theta0, traj = _one_link_run(0.3, 3.0)
    expected = p.link_masses[0] * p.gravity * (3.0 * traj.q[:, 0, 2] - 2.0 * np.cos(theta0))
    assert np.degrees(np.arccos(traj.q[:, 0, 2])).min() < 1.0  # the run sweeps the whole swing
    # RKMK4's energy error at h = 1 ms over 3 s (order 4): measured 2e-12 relative.
    np.testing.assert_allclose(traj.tension[:, 0], expected, rtol=1e-9)


@settings(max_examples=20)
@given(n=st.integers(1, 5), seed=st.integers(0, 2 ** 32 - 1))
def test_recorded_tensions_balance_each_mass_under_the_dense_solvers_accelerations(n, seed):
    rng = np.random.default_rng(seed)
    p = random_params(n, rng)
    traj = run(p, random_state(n, rng, spin=2.0), OpenLoop(thrust=float(rng.uniform(0.0, 2.0)) * p.hover_thrust),
               duration=0.02, step=1e-3, output_interval=1e-2, on_slack="continue")  # rods may push: both models
    assert len(traj) == 3
    for k in range(len(traj)):
        ref, _, _ = _balance_tensions(traj.state(k), float(traj.f[k]), p)
        scale = p.M00 * p.gravity + float(np.max(np.abs(ref)))
        # Two O(n^3) dense solves against the O(n) one: agreement to round-off of the force scale (N).
        np.testing.assert_allclose(traj.tension[k], ref, rtol=0, atol=1e-10 * scale)


def _exact_tensions(state: State, Fth, params: Params) -> np.ndarray:
    """The tension system of the module docstring of ``fast`` solved in exact rational arithmetic from the same
    floats (``fractions``): the reference for the round-off of the float64 solve."""
    from fractions import Fraction as Fr

    n = state.n
    m, g = Fr(params.mass), Fr(params.gravity)
    mi, li = [Fr(v) for v in params.link_masses], [Fr(v) for v in params.link_lengths]
    q = [[Fr(c) for c in row] for row in state.q]
    w = [[Fr(c) for c in row] for row in state.omega]
    F0 = [Fr(Fth[k]) + Fr(params.force_disturbance[k]) for k in range(3)]
    F0[2] += m * g
    mu = [m] + mi[:-1]
    d, e, r = [], [], []
    for i in range(n):
        c = [w[i][1] * q[i][2] - w[i][2] * q[i][1], w[i][2] * q[i][0] - w[i][0] * q[i][2],
             w[i][0] * q[i][1] - w[i][1] * q[i][0]]
        r.append(li[i] * sum(x * x for x in c))
        d.append(1 / mi[i] + 1 / mu[i])
        e.append(sum(q[i][k] * q[i + 1][k] for k in range(3)) / mi[i] if i + 1 < n else Fr(0))
    r[0] += g * q[0][2] - sum(q[0][k] * F0[k] for k in range(3)) / m
    up, rp = [Fr(0)] * n, [Fr(0)] * n  # d_i T_i - e_i T_{i+1} - e_{i-1} T_{i-1} = r_i, eliminated downwards
    for i in range(n):
        den = d[i] + (e[i - 1] * up[i - 1] if i else 0)
        up[i], rp[i] = -e[i] / den, (r[i] + (e[i - 1] * rp[i - 1] if i else 0)) / den
    T = [Fr(0)] * n
    for i in range(n - 1, -1, -1):
        T[i] = rp[i] - (up[i] * T[i + 1] if i + 1 < n else 0)
    return np.array([float(v) for v in T])


@settings(max_examples=60)
@given(n=st.integers(1, 8), seed=st.integers(0, 2 ** 32 - 1), aligned=st.booleans(), falling=st.booleans())
def test_the_solves_round_off_stays_a_hundred_times_below_the_slack_tolerance(n, seed, aligned, falling):
    # The worst cases: link masses spread over four decades, nearly aligned rods (the system's worst
    # conditioning) and free fall (g q1.e3 - q1.F0 / m cancels). SLACK_ROUNDOFF = 100 keeps a factor 100 over the
    # error bound n eps kappa M00 a_s, itself 5x over the worst measured (0.18 of it, 3000 random states).
    from cablequad.model.dynamics.fast import slack_tolerance

    rng = np.random.default_rng(seed)
    p = random_params(n, rng, disturbances=not falling).with_(link_masses=10 ** rng.uniform(-4.0, 0.5, n),
                                                               mass=10 ** rng.uniform(-1.0, 1.0))
    s = random_state(n, rng, spin=float(10 ** rng.uniform(-3.0, 1.5)))
    if aligned:
        q = np.array([0.0, 0.0, 1.0]) + rng.normal(size=(n, 3)) * 10 ** rng.uniform(-8.0, -1.0)
        q /= np.linalg.norm(q, axis=1)[:, None]
        w = s.omega - np.sum(s.omega * q, axis=1)[:, None] * q
        s = State(x=s.x, v=s.v, R=s.R, Omega=s.Omega, q=q, omega=w)
    F = np.zeros(3) if falling else thrust_force(float(rng.uniform(0.0, 3.0)) * p.hover_thrust, s.R)
    err = np.max(np.abs(_tensions(s, F, p) - _exact_tensions(s, F, p)))
    assert err <= slack_tolerance(np.ascontiguousarray(s.pack()), F, pack_params(p), n) / 100.0


def test_the_npz_keeps_the_recorded_tensions_and_an_old_file_without_them_gets_the_same_solve(tmp_path, rng):
    from cablequad.simulation.trajectory import Trajectory

    p = random_params(3, rng)
    traj = run(p, random_state(3, rng, spin=0.5), OpenLoop(), duration=0.05, step=1e-3, on_slack="continue")
    traj.save_npz(tmp_path / "run.npz")
    back = Trajectory.load_npz(tmp_path / "run.npz")
    np.testing.assert_array_equal(back.tension, traj.tension)
    np.testing.assert_array_equal(back.extra["slack_intervals"], traj.extra["slack_intervals"])
    with np.load(tmp_path / "run.npz") as d:  # a file of an earlier version: no tension, no slack intervals
        old = {k: d[k] for k in d.files if k not in ("tension", "slack_intervals")}
    np.savez(tmp_path / "old.npz", **old)
    np.testing.assert_array_equal(Trajectory.load_npz(tmp_path / "old.npz").tension, traj.tension)
