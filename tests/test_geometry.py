"""Property tests of the geometry module (hypothesis): hat/vee, SO(3) exp/log, Jacobians, the S^2 step."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from cablequad.model.geometry import (
    dexpinv3,
    hat,
    is_rotation,
    rotate,
    sat,
    so3_exp,
    so3_log,
    vee,
)
from cablequad.model.state import LINKS_START, State
from cablequad.simulation.integrators import project

finite = st.floats(-10.0, 10.0, allow_nan=False)
vec3 = st.tuples(finite, finite, finite).map(np.array)
# Rotation vectors with angle below pi - 1e-6 (log returns angles in [0, pi], so the round trip needs < pi).
small = st.tuples(*[st.floats(-1.0, 1.0)] * 3).map(np.array).filter(lambda v: 1e-12 < np.linalg.norm(v) <= 1.0)
angles = st.floats(0.0, np.pi - 1e-6)
ball = st.tuples(small, angles).map(lambda a: a[0] / np.linalg.norm(a[0]) * a[1])


@given(vec3, vec3)
def test_hat_is_cross_product_and_vee_inverts_it(x, y):
    assert np.allclose(hat(x) @ y, np.cross(x, y), atol=1e-12)
    assert np.array_equal(vee(hat(x)), x)
    assert np.array_equal(hat(x), -hat(x).T)


@given(vec3)
def test_exp_is_a_rotation(w):
    R = so3_exp(w)
    # 1e-14: a handful of rounding errors on entries of size 1.
    assert np.max(np.abs(R.T @ R - np.eye(3))) < 1e-14
    assert abs(np.linalg.det(R) - 1.0) < 1e-14


@given(ball)
def test_log_inverts_exp_up_to_pi(w):
    # 1e-9 near pi: the angle is recovered from cos, whose derivative vanishes there (error ~ eps / sin).
    tol = 1e-12 if np.linalg.norm(w) < 3.0 else 1e-9
    assert np.allclose(so3_log(so3_exp(w)), w, atol=tol)


@given(vec3)
def test_exp_of_log_returns_the_rotation(w):
    R = so3_exp(w)
    # 1e-12: log near pi goes through the symmetric part; rounding there is ~1e-13.
    assert np.allclose(so3_exp(so3_log(R)), R, atol=1e-12)


def test_log_at_exactly_pi_and_identity():
    for axis in np.eye(3):
        R = so3_exp(np.pi * axis)
        assert np.allclose(so3_exp(so3_log(R)), R, atol=1e-12)
        assert abs(np.linalg.norm(so3_log(R)) - np.pi) < 1e-12
    assert np.array_equal(so3_log(np.eye(3)), np.zeros(3))
    # Just below pi about a skewed axis: the skew part must not tilt the axis (found by hypothesis).
    w = (np.pi - 1e-6) * np.array([0.0, 1.0, 1.0]) / np.sqrt(2.0)
    assert np.allclose(so3_log(so3_exp(w)), w, atol=1e-9)


@given(ball, vec3)
@settings(max_examples=60)
def test_dexpinv_right_inverts_right_jacobian(theta, v):
    # d/de exp(theta + e Jr^-1 v) at e = 0 equals exp(theta) hat(v)  (R0 exp(theta(t)) with body rate v).
    if np.linalg.norm(theta) > 3.0:
        return  # Jr^-1 is singular at pi; the integrator uses it for |theta| = O(h) only.
    eps = 1e-6
    d = np.array(dexpinv3(1.0, theta, v))  # the kernel of the integrator's R update
    num = (so3_exp(theta + eps * d) - so3_exp(theta - eps * d)) / (2 * eps)
    # 1e-7: central difference truncation eps^2 |v|^3 ~ 1e-9 plus rounding 1e-16/eps ~ 1e-10, times |v| <= 17.
    assert np.allclose(so3_exp(theta).T @ num, hat(v), atol=1e-7)


@given(ball, vec3)
@settings(max_examples=60)
def test_dexpinv_left_inverts_left_jacobian(phi, v):
    # d/de exp(phi + e Jl^-1 v) at e = 0 equals hat(v) exp(phi)  (exp(phi(t)) q0 with inertial rate v).
    if np.linalg.norm(phi) > 3.0:
        return
    eps = 1e-6
    d = np.array(dexpinv3(-1.0, phi, v))  # the kernel of the integrator's q_i updates
    num = (so3_exp(phi + eps * d) - so3_exp(phi - eps * d)) / (2 * eps)
    assert np.allclose(num @ so3_exp(phi).T, hat(v), atol=1e-7)  # same budget as the right Jacobian


@given(vec3, vec3.filter(lambda q: np.linalg.norm(q) > 1e-3))
def test_s2_step_stays_on_sphere_and_equals_exp(w, q):
    q = q / np.linalg.norm(q)
    r = rotate(w, q)
    assert abs(np.linalg.norm(r) - 1.0) < 1e-14  # rounding on a unit vector
    assert np.allclose(r, so3_exp(w) @ q, atol=1e-13)


@given(vec3.filter(lambda q: np.linalg.norm(q) > 1e-3), vec3)
def test_step_projection_puts_link_on_sphere_and_rate_in_tangent_plane(q, w):
    # The end of every RKMK4 step: q_i renormalised, omega_i <- omega_i - (q_i . omega_i) q_i = -hat(q_i)^2 omega_i.
    y = State.hanging(1).pack()
    iq, iw = slice(LINKS_START, LINKS_START + 3), slice(LINKS_START + 3, LINKS_START + 6)
    y[iq], y[iw] = q, w
    project(y, 1)
    qn, t = y[iq].copy(), y[iw].copy()
    assert abs(np.linalg.norm(qn) - 1.0) < 1e-14  # rounding on a unit vector
    assert abs(np.dot(qn, t)) < 1e-12 * (1 + np.linalg.norm(w))
    assert np.allclose(t, -hat(qn) @ hat(qn) @ w, atol=1e-12)
    project(y, 1)
    assert np.allclose(y[iw], t, atol=1e-12)  # idempotent


def test_sat_clips_elementwise():
    assert np.array_equal(sat(1.0, np.array([-3.0, 0.5, 2.0])), np.array([-1.0, 0.5, 1.0]))


def test_is_rotation_rejects_reflections_and_shears():
    assert is_rotation(so3_exp(np.array([0.3, -1.0, 2.0])))
    assert not is_rotation(np.diag([1.0, 1.0, -1.0]))
    assert not is_rotation(np.eye(3) + 1e-6)


def test_series_coefficients_match_closed_forms_on_both_sides_of_the_switch():
    # The exponential's coefficients switch from a polynomial in t^2 to sin/cos at t^2 = _SERIES_ANGLE_SQ; both
    # must agree with the closed forms evaluated in extended precision (x87 long double, eps ~1e-19, so even
    # c's cancellation of 1/t^2 against a term of the same size leaves the reference good to < 1e-16).
    from cablequad.model.geometry import _SERIES_ANGLE_SQ, _dexpinv_coefficient, _rodrigues_coefficients

    t_switch = np.sqrt(_SERIES_ANGLE_SQ)
    for t in np.concatenate([np.geomspace(0.03, t_switch, 20), t_switch * (1.0 + np.array([-1e-9, 1e-9])),
                             [0.2, 1.0, 2.5]]):
        a, b = _rodrigues_coefficients(t * t)
        c = _dexpinv_coefficient(t * t)
        T = np.longdouble(t)
        ea, eb = np.sin(T) / T, 2.0 * np.sin(T / 2) ** 2 / T ** 2
        ec = 1.0 / T ** 2 - (1.0 + np.cos(T)) / (2.0 * T * np.sin(T))
        # 4e-16: a few ulps of O(1) numbers. c's closed form cancels 1/t^2 against a term of the same size, so
        # it carries an absolute error ~ eps/t^2: the reference's (long double) below the switch, the
        # implementation's own (double) beyond it, where the integrator only goes for steps over 0.1 rad.
        assert abs(a - ea) <= 4e-16 and abs(b - eb) <= 4e-16, t
        eps = np.finfo(float).eps if t * t >= _SERIES_ANGLE_SQ else np.finfo(np.longdouble).eps
        assert abs(c - ec) <= 4e-16 + 2.0 * float(eps) / (t * t), t
    # At zero the coefficients are exactly their limits 1, 1/2 and 1/12.
    assert _rodrigues_coefficients(0.0) == (1.0, 0.5) and _dexpinv_coefficient(0.0) == 1.0 / 12.0
