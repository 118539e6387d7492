"""The flat map of :mod:`cablequad.model.flatness`: its Taylor arithmetic, the one-link closed form, the manifold,
and open-loop reproduction of a payload path through the plant's own accelerations (n = 1..8)."""

from __future__ import annotations

from math import factorial

import numpy as np
import pytest

from cablequad.model import FlatState, Params, State, flat_state
from cablequad.model.dynamics.fast import accelerations
from cablequad.model.flatness import Taylor
from cablequad.model.geometry import hat

E3 = np.array([0.0, 0.0, 1.0])

# Lissajous payload path: amplitudes (m), angular frequencies (rad/s), phases (rad), centre (m; e3 down).
AMP = np.array([0.25, 0.2, 0.1])
FREQ = np.array([1.1, 1.7, 0.8])
PHASE = np.array([0.3, -0.4, 1.0])
CENTRE = np.array([0.5, -0.2, 1.0])


def lissajous(t: float, orders: int) -> np.ndarray:
    """Exact derivatives of orders 0..orders-1 of the Lissajous path at ``t``, shape (orders, 3)."""
    k = np.arange(orders).reshape(-1, 1)
    out = AMP * FREQ ** k * np.sin(FREQ * t + PHASE + k * np.pi / 2)
    out[0] += CENTRE
    return out


def random_params(n: int, seed: int) -> Params:
    rng = np.random.default_rng(seed)
    return Params(mass=rng.uniform(1.0, 2.0), inertia=rng.uniform(0.02, 0.06, 3),
                  link_masses=rng.uniform(0.05, 0.3, n), link_lengths=rng.uniform(0.1, 0.4, n),
                  force_disturbance=rng.normal(0.0, 0.2, 3), moment_disturbance=rng.normal(0.0, 0.01, 3))


def payload(state: State, params: Params) -> np.ndarray:
    return state.x + params.link_lengths @ state.q


def _rate(y: np.ndarray, t: float, inputs, params: Params) -> np.ndarray:
    """Time derivative of the packed state (embedded equations: ``dR = R hat(Omega)``, ``dq_i = omega_i x q_i``)."""
    st = State.unpack(y, params.n)
    ddx, dW, dom = accelerations(t, st, inputs, params)
    return np.concatenate([st.v, ddx, (st.R @ hat(st.Omega)).ravel(), dW, np.cross(st.omega, st.q).ravel(),
                           dom.ravel()])


def reproduce(n: int, h: float, duration: float = 1.0) -> float:
    """Max payload error (m) over ``duration`` of RK4 (step ``h``) driven open loop by the flat inputs."""
    params = random_params(n, seed=n)
    orders = 2 * n + 5
    flats = [flat_state(params, lissajous(k * h / 2, orders)) for k in range(int(round(2 * duration / h)) + 1)]
    y = flats[0].state.pack()
    err = 0.0
    for s in range(len(flats) // 2):
        t = s * h
        u0, u1, u2 = ((fs.thrust, fs.moment) for fs in flats[2 * s:2 * s + 3])
        k1 = _rate(y, t, u0, params)
        k2 = _rate(y + h / 2 * k1, t + h / 2, u1, params)
        k3 = _rate(y + h / 2 * k2, t + h / 2, u1, params)
        k4 = _rate(y + h * k3, t + h, u2, params)
        y = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        err = max(err, float(np.linalg.norm(payload(State.unpack(y, n), params) - lissajous(t + h, 1)[0])))
    return err


# RK4 step: the fastest mode of these chains (light masses on short rods) is below ~40 rad/s, so h = 2 ms gives
# h omega <= 0.08, where RK4's global error ~ (h omega)^4 is far below the 1 mm budget; the exact flat inputs barely
# excite those modes (measured: 3e-14 m at 1 ms, 2e-10 m at 10 ms for n = 3); test_rk4_step_is_converged checks it.
STEP = 2e-3


@pytest.mark.parametrize("n", range(1, 9))
def test_flat_inputs_reproduce_the_payload_path_open_loop(n):
    err = reproduce(n, STEP)
    print(f"n={n}: max payload error {err:.3e} m")
    assert err <= 1e-3  # the brief's budget: 1 mm over 1 s


def test_rk4_step_is_converged():
    # Halving the step changes the error by far less than the budget, so the error measured is the flat map's.
    assert abs(reproduce(3, STEP, 0.5) - reproduce(3, STEP / 2, 0.5)) <= 1e-5  # 1 % of the 1 mm budget


def test_flat_initial_accelerations_match_the_plant():
    # Exact at one instant: the plant's accelerations under the flat inputs are the flat path's (round-off tol).
    n = 4
    params = random_params(n, seed=11)
    fs = flat_state(params, lissajous(0.2, 2 * n + 5))
    ddx, _, _ = accelerations(0.0, fs.state, (fs.thrust, fs.moment), params)
    np.testing.assert_allclose(ddx, fs.quadrotor_derivatives[2], atol=1e-9)  # round-off of O(10) m/s^2 terms


def test_one_link_closed_form():
    params = random_params(1, seed=5)
    yd = lissajous(0.7, 7)
    fs = flat_state(params, yd)
    m1, l1, g = params.link_masses[0], params.link_lengths[0], params.gravity
    v = m1 * (g * E3 - yd[2])
    np.testing.assert_allclose(fs.tensions[0], np.linalg.norm(v), rtol=1e-13)  # one norm: round-off
    np.testing.assert_allclose(fs.state.q[0], v / np.linalg.norm(v), atol=1e-14)
    np.testing.assert_allclose(fs.state.x, yd[0] - l1 * v / np.linalg.norm(v), atol=1e-14)


def test_hover_and_constant_acceleration_closed_forms():
    params = random_params(2, seed=2).with_(force_disturbance=np.zeros(3), moment_disturbance=np.zeros(3))
    g, M00 = params.gravity, params.M00
    yd = np.zeros((9, 3))
    yd[0] = [1.0, 2.0, 3.0]
    fs = flat_state(params, yd)
    np.testing.assert_allclose(fs.thrust, M00 * g, rtol=1e-14)  # round-off
    np.testing.assert_allclose(fs.state.R, np.eye(3), atol=1e-15)
    np.testing.assert_allclose(fs.moment, 0.0, atol=1e-15)
    np.testing.assert_allclose(fs.tensions, params.tail_masses * g, rtol=1e-14)
    # Constant acceleration a: every rod along g e3 - a, the thrust M00 |g e3 - a|, no rotation.
    a = np.array([1.0, -0.5, 0.3])
    yd[2] = a
    fs = flat_state(params, yd)
    d = (g * E3 - a) / np.linalg.norm(g * E3 - a)
    np.testing.assert_allclose(fs.state.q, np.tile(d, (2, 1)), atol=1e-14)
    np.testing.assert_allclose(fs.thrust, M00 * np.linalg.norm(g * E3 - a), rtol=1e-14)
    np.testing.assert_allclose(fs.state.R[:, 2], d, atol=1e-14)
    np.testing.assert_allclose(fs.state.Omega, 0.0, atol=1e-13)
    np.testing.assert_allclose(fs.state.omega, 0.0, atol=1e-13)


@pytest.mark.parametrize("n", [1, 5, 12, 50])
def test_state_lies_on_the_manifold(n):
    params = random_params(n, seed=100 + n)
    fs = flat_state(params, lissajous(0.35, 2 * n + 5), b1d=(1.0, 1.0, 0.0))
    assert isinstance(fs, FlatState)
    st = fs.state
    np.testing.assert_allclose(np.linalg.norm(st.q, axis=1), 1.0, atol=1e-14)  # round-off
    np.testing.assert_allclose(np.einsum("ij,ij->i", st.q, st.omega), 0.0, atol=1e-12)
    np.testing.assert_allclose(st.R.T @ st.R, np.eye(3), atol=1e-14)
    assert np.linalg.det(st.R) > 0
    assert fs.thrust > 0 and np.all(fs.tensions > 0)
    np.testing.assert_allclose(fs.mass_positions[-1], lissajous(0.35, 1)[0], atol=0)
    np.testing.assert_allclose(payload(st, params), fs.mass_positions[-1], atol=1e-14)


def test_slack_link_and_parallel_heading_raise():
    params = random_params(2, seed=3)
    yd = np.zeros((9, 3))
    yd[2] = params.gravity * E3  # payload in free fall: the last rod is slack
    with pytest.raises(ValueError, match="tension of link 2"):
        flat_state(params, yd)
    with pytest.raises(ValueError, match="b1d"):
        flat_state(params.with_(force_disturbance=np.zeros(3)), np.zeros((9, 3)), b1d=(0.0, 0.0, 1.0))
    with pytest.raises(ValueError, match="y_derivs"):
        flat_state(params, np.zeros((8, 3)))


# ---- the Taylor arithmetic against closed forms -----------------------------------------------------------------
K = 12
EXP = Taylor.from_derivatives(np.ones(K))  # e^t at t = 0


def test_taylor_sqrt_and_reciprocal_of_exp():
    k = np.arange(K)
    fact = np.array([float(factorial(j)) for j in k])
    np.testing.assert_allclose(EXP.sqrt().c[:, 0], 0.5 ** k / fact, rtol=1e-11)  # e^{t/2}; round-off grows ~k eps
    # e^{-t}: order k sums terms 1/(j! (k-j)!) of alternating sign, |terms| / |result| = 2^k, so the round-off
    # bound is k 2^k eps (5e-12 at k = 11), order by order.
    err = np.abs(EXP.reciprocal().c[:, 0] * fact * (-1.0) ** k - 1.0)
    assert np.all(err <= np.maximum(k, 1) * 2.0 ** k * np.finfo(float).eps)


def test_taylor_of_a_polynomial():
    # u = 1 + 2 t + 3 t^2 at t = 0: (1/u)' = -u'/u^2 = -2, (1/u)'' = (2 u'^2 - u u'')/u^3 = 8 - 6 = 2;
    # sqrt(u)' = u'/(2 sqrt u) = 1, sqrt(u)'' = u''/(2 sqrt u) - u'^2/(4 u^1.5) = 3 - 1 = 2.
    u = Taylor([1.0, 2.0, 3.0, 0.0])
    np.testing.assert_allclose(u.reciprocal().derivatives()[:3, 0], [1.0, -2.0, 2.0], atol=1e-14)
    np.testing.assert_allclose(u.sqrt().derivatives()[:3, 0], [1.0, 1.0, 2.0], atol=1e-14)


def test_taylor_vector_operations():
    t0 = 0.4
    k = np.arange(K).reshape(-1, 1)
    circle = Taylor.from_derivatives(np.hstack([np.cos(t0 + k * np.pi / 2), np.sin(t0 + k * np.pi / 2),
                                                np.zeros((K, 1))]))
    helix_d = np.zeros((K, 3))
    helix_d[:, :2] = circle.derivatives()[:, :2]
    helix_d[0, 2], helix_d[1, 2] = t0, 1.0
    helix = Taylor.from_derivatives(helix_d)
    # |helix| = sqrt(1 + t^2): value, first and second derivatives.
    s = np.sqrt(1 + t0 ** 2)
    np.testing.assert_allclose(helix.norm().derivatives()[:3, 0], [s, t0 / s, 1 / s ** 3], rtol=1e-13)
    # circle . circle = 1 (all higher derivatives vanish); circle x circle' = e3.
    np.testing.assert_allclose(circle.dot(circle).c[:, 0], np.r_[1.0, np.zeros(K - 1)], atol=1e-14)
    np.testing.assert_allclose(circle.cross(circle.deriv()).c, np.r_[[E3], np.zeros((K - 2, 3))], atol=1e-14)
    # A scalar times a vector, and a derivative: d/dt (t e^t) at 0 has k-th derivative k.
    t = Taylor([0.0, 1.0] + [0.0] * (K - 2))
    np.testing.assert_allclose((t * EXP).derivatives()[:, 0], np.arange(K), rtol=1e-12)
    np.testing.assert_allclose(EXP.deriv().c, EXP.c[:-1], rtol=1e-15)
    with pytest.raises(TypeError):
        circle * circle
