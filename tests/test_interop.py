"""python-control interop: Prop. 2's plant and the eqn:delu closed loop as StateSpace systems.

python-control's own LQR, Lyapunov solver, feedback and frequency responses are run on the systems and compared
with :mod:`cablequad.control.design` and with closed forms (the cart-pendulum for n = 1).
"""

from __future__ import annotations

import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import linear_sum_assignment

from cablequad.analysis import interop
from cablequad.control import design
from cablequad.model.linearization import linearize
from cablequad.model.params import Params

control = pytest.importorskip("control")  # the `test` extra installs it (the `control` extra)


def paper_params(n: int = 5) -> Params:
    """Sec. 5 example: m = 0.5 kg, identical links 0.1 kg / 0.1 m, g = 9.81."""
    return Params(mass=0.5, inertia=np.diag([0.557, 0.557, 1.05]) * 1e-2, link_masses=[0.1] * n,
                  link_lengths=[0.1] * n, gravity=9.81)


def pendulum_params(m: float, m1: float, length: float) -> Params:
    return Params(mass=m, inertia=np.eye(3) * 1e-2, link_masses=[m1], link_lengths=[length], gravity=9.81)


def relerr(a, b) -> float:
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b))) / np.max(np.abs(b)))


# ---------------------------------------------------------------------------------------------------------------
# The systems carry our matrices
# ---------------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("n", [1, 3, 5])
def test_plant_statespace_holds_the_prop2_matrices_and_named_signals(n):
    p = paper_params(n)
    model = linearize(p)
    sys_ = interop.plant_statespace(p)
    # A copy of the same arrays: equal exactly.
    np.testing.assert_array_equal(sys_.A, model.A_ol)
    np.testing.assert_array_equal(sys_.B, model.B_ol)
    np.testing.assert_array_equal(sys_.C, np.eye(4 * n + 6))
    np.testing.assert_array_equal(sys_.D, 0.0)
    names = interop.state_names(n)
    assert len(set(names)) == 4 * n + 6 and sys_.state_labels == names == sys_.output_labels
    assert names[3:5] == ["eta1[0]", "eta1[1]"] and names[2 * n + 3] == "v[0]" and names[-1] == f"eta{n}_dot[1]"
    assert sys_.input_labels == ["du[0]", "du[1]", "du[2]"]


def test_closed_loop_statespace_holds_our_closed_loop_matrix():
    p = paper_params()
    model = linearize(p)
    Kx, Kxd = design.paper_gains(p)
    cl = interop.closed_loop_statespace(p, Kx, Kxd)
    np.testing.assert_array_equal(cl.A, design.closed_loop(model, Kx, Kxd))
    assert cl.input_labels == ["r[0]", "r[1]", "r[2]", "w[0]", "w[1]", "w[2]"]
    # The default gains are the LQR's.
    np.testing.assert_array_equal(interop.closed_loop_statespace(p).A,
                                  design.closed_loop(model, *design.lqr_gains(p)))


# ---------------------------------------------------------------------------------------------------------------
# python-control's designs on our matrices equal ours
# ---------------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("n", [1, 5])
def test_python_control_lqr_on_our_plant_equals_design_lqr_gains(n):
    p = paper_params(n)
    Q, R = design.bryson_weights(p)
    K, S, E = control.lqr(interop.plant_statespace(p), Q, R)
    Kx, Kxd = design.lqr_gains(p)
    _, P = design.lqr(linearize(p).A_ol, linearize(p).B_ol, Q, R)
    # Both solve the same Riccati equation by backward-stable Schur methods (python-control by SciPy's solver, or
    # SLICOT's with slycot installed): they agree to its conditioning times eps, far below 1e-9 relative.
    assert relerr(K, np.hstack([Kx, Kxd])) < 1e-9
    assert relerr(S, P) < 1e-9
    # E: the closed-loop eigenvalues, which the LQR makes stable.
    assert np.max(E.real) < 0.0


def matched_distance(a, b) -> float:
    """Largest distance between two multisets of eigenvalues under the best one-to-one matching."""
    cost = np.abs(np.asarray(a)[:, None] - np.asarray(b)[None, :])
    rows, cols = linear_sum_assignment(cost)
    return float(cost[rows, cols].max())


@pytest.mark.parametrize("gains", ["paper", "lqr"])
def test_python_control_feedback_has_the_poles_and_response_of_our_closed_loop(gains):
    p = paper_params()
    model = linearize(p)
    Kx, Kxd = design.paper_gains(p) if gains == "paper" else design.lqr_gains(p)
    K = np.hstack([Kx, Kxd])
    ours = np.linalg.eigvals(design.closed_loop(model, Kx, Kxd))
    # python-control closes the loop itself: du = -K z1 + (external input).
    fb = control.feedback(interop.plant_statespace(p), K)
    # A_ol - B_ol K against [[0, I], -M^-1 [G + B Kx, B Kxd]]: equal but for round-off, which the eigenvalues of
    # this non-normal matrix amplify to ~1e-14 |lambda|max here; 1e-10 leaves room and still sees any wrong entry.
    assert matched_distance(control.poles(fb), ours) < 1e-10 * np.max(np.abs(ours))
    assert matched_distance(control.poles(interop.closed_loop_statespace(p, Kx, Kxd)), ours) < 1e-10 * np.max(
        np.abs(ours))
    # Inputs: r enters as du = Kx[:, :3] r, w as du = w.
    cl = interop.closed_loop_statespace(p, Kx, Kxd)
    for s in (0.3 + 1.0j, 2.0 + 20.0j):
        H = control.evalfr(fb, s)
        # Both resolvents are solved at a point 0.3 or more from every pole: round-off only.
        np.testing.assert_allclose(control.evalfr(cl, s), np.hstack([H @ Kx[:, :3], H]), rtol=1e-9,
                                   atol=1e-12 * np.max(np.abs(H)))


def test_python_control_lyap_agrees_with_our_lyapunov_P():
    p = paper_params()
    Kx, Kxd = design.paper_gains(p)
    cert = design.lyapunov(linearize(p), Kx, Kxd)
    # control.lyap(A, Q) solves A X + X A^T + Q = 0; ours is A^T P + P A + Q = 0, so X = P for A^T.
    X = control.lyap(cert.A.T, cert.Q)
    # A Lyapunov solution's relative error is ~cond(P) eps = 1.4e4 * 2.2e-16 ~ 3e-12 here; 1e-10 leaves room.
    assert relerr(X, cert.P) < 1e-10


# ---------------------------------------------------------------------------------------------------------------
# Closed forms
# ---------------------------------------------------------------------------------------------------------------
@settings(max_examples=30, deadline=None)
@given(m=st.floats(0.2, 2.0), m1=st.floats(0.01, 1.0), length=st.floats(0.05, 2.0),
       sigma=st.floats(0.1, 5.0), omega=st.floats(0.0, 50.0))
def test_one_link_plant_is_the_cart_pendulum(m, m1, length, sigma, omega):
    """n = 1 horizontally is a cart (the quadrotor, mass m) carrying a hanging pendulum (m1 on a rod of length l).

    With ``th`` the rod's angle, ``(m + m1) x'' + m1 l th'' = F`` and ``x'' + l th'' + g th = 0`` give
    ``X/F = (l s^2 + g) / (s^2 (m l s^2 + (m + m1) g))`` and, for the payload ``X + l th``,
    ``Xp/F = g / (s^2 (m l s^2 + (m + m1) g))``; vertically the rod is rigid: ``1 / ((m + m1) s^2)``.
    """
    g = 9.81
    s = sigma + 1j * omega
    H = control.evalfr(interop.plant_statespace(pendulum_params(m, m1, length), outputs="positions"), s)
    den = s ** 2 * (m * length * s ** 2 + (m + m1) * g)
    horizontal = np.diag([(length * s ** 2 + g) / den] * 2 + [1.0 / ((m + m1) * s ** 2)])
    payload = np.diag([g / den] * 2 + [1.0 / ((m + m1) * s ** 2)])
    # s lies at least 0.1 from the poles (all on the imaginary axis), so the resolvent is solved to round-off:
    # measured below 1e-14 of the largest entry over 300 random draws; 1e-12 leaves room.
    scale = np.max(np.abs(H))
    np.testing.assert_allclose(H[:3], horizontal, rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(H[3:], payload, rtol=0, atol=1e-12 * scale)


@pytest.mark.parametrize("n", [2, 5])
def test_vertical_channel_is_a_double_integrator_of_the_total_mass(n):
    """To first order the links do not move vertically: du[2] -> dx[2] is ``1 / (M00 s^2)`` at every s."""
    rng = np.random.default_rng(n)
    p = Params(mass=0.7, inertia=np.eye(3) * 1e-2, link_masses=rng.uniform(0.05, 0.3, n),
               link_lengths=rng.uniform(0.05, 0.5, n), gravity=9.81)
    sys_ = interop.plant_statespace(p)["dx[2]", "du[2]"]
    for s in (0.2 + 0.1j, 1.0 + 3.0j, 10.0 + 40.0j):
        # Off the imaginary axis, away from the poles: round-off only.
        assert abs(complex(control.evalfr(sys_, s)) * p.M00 * s ** 2 - 1.0) < 1e-10


@pytest.mark.parametrize("gains", ["paper", "lqr"])
def test_closed_loop_dc_gain_puts_the_payload_under_the_set_point(gains):
    """At rest ``G eta = 0`` gives ``eta = 0``: ``r`` moves quadrotor and payload by ``r``, ``w`` by Kx[:, :3]^-1 w."""
    p = paper_params()
    Kx, Kxd = design.paper_gains(p) if gains == "paper" else design.lqr_gains(p)
    dc = control.dcgain(interop.closed_loop_statespace(p, Kx, Kxd, outputs="positions"))
    # A linear solve with the Hurwitz closed-loop matrix (condition ~1e4): round-off only.
    np.testing.assert_allclose(dc[:, :3], np.vstack([np.eye(3)] * 2), atol=1e-10)
    np.testing.assert_allclose(dc[:, 3:], np.vstack([np.linalg.inv(Kx[:, :3])] * 2), atol=1e-10)
    if gains == "paper":
        # k_x = 12.8 N/m: a 1 N push moves the hovering system by 1/12.8 m.
        np.testing.assert_allclose(dc[:3, 3:], np.eye(3) / design.PAPER_KX, atol=1e-10)


# ---------------------------------------------------------------------------------------------------------------
# Errors
# ---------------------------------------------------------------------------------------------------------------
def test_bad_arguments_are_refused():
    p = paper_params()
    Kx, Kxd = design.paper_gains(p)
    with pytest.raises(ValueError, match="outputs must be one of state, positions"):
        interop.plant_statespace(p, outputs="payload")
    with pytest.raises(ValueError, match="give both Kx and Kxd"):
        interop.closed_loop_statespace(p, Kx=Kx)
    with pytest.raises(ValueError, match="must be 3 x 13"):
        interop.closed_loop_statespace(p, Kx[:, :5], Kxd)


def test_without_python_control_the_error_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "control", None)  # makes `import control` raise ImportError
    with pytest.raises(ImportError, match=r"pip install cablequad\[control\]"):
        interop.plant_statespace(paper_params())
