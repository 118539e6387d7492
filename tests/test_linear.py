"""Linear analysis of Sec. 3.3: Prop. 2 matrices, controllability, gains of eqn:delu, LQR, Lyapunov P."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla

from cablequad.analysis import controllability as ctrb
from cablequad.control import design
from cablequad.model import linearization as lin
from cablequad.model.dynamics.energy import kinetic_energy, potential_energy
from cablequad.model.geometry import rotate
from cablequad.model.params import Params


def paper_params(n: int = 5) -> Params:
    """Sec. 5 example: m = 0.5 kg, identical links 0.1 kg / 0.1 m, g = 9.81."""
    return Params(mass=0.5, inertia=np.diag([0.557, 0.557, 1.05]) * 1e-2, link_masses=[0.1] * n,
                  link_lengths=[0.1] * n, gravity=9.81)


def unequal_params(n: int, seed: int, spread: float = 0.3) -> Params:
    """Links within +-spread of 0.1 kg / 0.1 m, random quadrotor mass."""
    rng = np.random.default_rng(seed)
    return Params(mass=rng.uniform(0.3, 1.5), inertia=np.eye(3) * 1e-2,
                  link_masses=0.1 * rng.uniform(1 - spread, 1 + spread, n),
                  link_lengths=0.1 * rng.uniform(1 - spread, 1 + spread, n))


# ---------------------------------------------------------------------------------------------------------------
# Charts and the sign of du
# ---------------------------------------------------------------------------------------------------------------
def test_chart_is_exp_map_of_xi_about_e3_and_gives_tangent_velocities():
    rng = np.random.default_rng(3)
    for _ in range(20):
        eta = rng.uniform(-1.0, 1.0, 2)
        # Both sides are closed forms of the same rotation; only round-off separates them.
        assert np.allclose(lin.chart_point(eta), rotate(lin.C @ eta, lin.E3), atol=1e-14)
    n = 3
    z = rng.uniform(-0.5, 0.5, 4 * n + 6)
    s = lin.chart_to_state(z, n)
    # Unit directions and tangent angular velocities, to round-off.
    assert np.allclose(np.linalg.norm(s.q, axis=1), 1.0, atol=1e-14)
    assert np.allclose(np.sum(s.q * s.omega, axis=1), 0.0, atol=1e-14)
    # omega x q is the time derivative of the chart along eta(t) = eta + t eta_dot (central difference,
    # h = 1e-6: error h^2 ~ 1e-12 plus round-off eps/h ~ 1e-10).
    N, h = 2 * n + 3, 1e-6
    for i in range(n):
        eta, etad = z[3 + 2 * i:5 + 2 * i], z[N + 3 + 2 * i:N + 5 + 2 * i]
        qd = (lin.chart_point(eta + h * etad) - lin.chart_point(eta - h * etad)) / (2 * h)
        assert np.allclose(np.cross(s.omega[i], s.q[i]), qd, atol=1e-9)


def test_linear_deflection_of_link_is_quarter_turn_of_C_eta():
    """q = e3 + xi x e3 + O(2) with xi = C eta, i.e. q - e3 ~ S eta = -hat(e3) C eta, not C eta."""
    eta = np.array([1.0, 0.0]) * 1e-6
    # The neglected terms are O(|eta|^2) = 1e-12 against a 1e-6 deflection.
    assert np.allclose(lin.chart_point(eta) - lin.E3, [0.0, -1e-6, 0.0], atol=1e-11)
    assert np.allclose(lin.DEFLECTION, [[0, 1], [-1, 0], [0, 0]])
    # e3 x q = (sin t / t) xi: C^T (e3 x q) is the chart coordinate itself up to O(|eta|^3).
    eta = np.array([0.02, -0.03])
    assert np.allclose((np.cross(lin.E3, lin.chart_point(eta)))[:2], eta, atol=1e-5)  # |eta|^3 / 6 ~ 8e-6


def test_equilibrium_input_is_minus_M00_g_e3_so_delta_u_is_u_plus_M00_g_e3():
    p = paper_params()
    dim = 4 * p.n + 6
    assert np.allclose(lin.hover_input(p), [0.0, 0.0, -p.M00 * p.gravity])
    # du = 0 (u = -M00 g e3) holds the hanging equilibrium: exact balance up to round-off of g-sized terms.
    assert np.allclose(lin.chart_vector_field(p, np.zeros(dim), np.zeros(3)), 0.0, atol=1e-12)
    # The printed du = u - M00 g e3 = 0 would mean u = +M00 g e3: the whole system then falls at 2 g.
    zd = lin.chart_vector_field(p, np.zeros(dim), np.array([0.0, 0.0, 2 * p.M00 * p.gravity]))
    assert np.allclose(zd[p.n * 2 + 3:p.n * 2 + 6], [0.0, 0.0, 2 * p.gravity], atol=1e-12)  # round-off only


# ---------------------------------------------------------------------------------------------------------------
# Prop. 2
# ---------------------------------------------------------------------------------------------------------------
def test_prop2_matrices_have_the_printed_blocks_for_paper_n5():
    p = paper_params()
    m = lin.linearize(p)
    N = 13
    assert m.M.shape == m.G.shape == (N, N) and m.B.shape == (N, 3)
    assert m.A_ol.shape == (2 * N, 2 * N) and m.B_ol.shape == (2 * N, 3)
    tail = np.array([0.5, 0.4, 0.3, 0.2, 0.1])
    M0 = tail * 0.1
    hat_e3_C = np.array([[0.0, -1.0], [1.0, 0.0], [0.0, 0.0]])
    # Exact arithmetic on small decimals: only representation round-off (1e-15) separates the two.
    tol = 1e-14
    assert np.allclose(m.M[:3, :3], 1.0 * np.eye(3), atol=tol)
    for j in range(5):
        assert np.allclose(m.M[:3, 3 + 2 * j:5 + 2 * j], -M0[j] * hat_e3_C, atol=tol)
        for i in range(5):
            assert np.allclose(m.M[3 + 2 * i:5 + 2 * i, 3 + 2 * j:5 + 2 * j], tail[max(i, j)] * 0.01 * np.eye(2),
                               atol=tol)
        assert np.allclose(m.G[3 + 2 * j:5 + 2 * j, 3 + 2 * j:5 + 2 * j], tail[j] * 9.81 * 0.1 * np.eye(2),
                           atol=tol)
    assert np.allclose(m.M[3:, :3], m.M[:3, 3:].T, atol=0)
    assert np.allclose(m.B, np.vstack([np.eye(3), np.zeros((10, 3))]), atol=0)
    assert np.linalg.eigvalsh(m.M)[0] > 0
    assert np.allclose(m.C, np.eye(3)[:, :2])


@pytest.mark.parametrize("p", [paper_params(5), unequal_params(3, seed=7)], ids=["paper_n5", "unequal_n3"])
def test_prop2_M_and_G_are_hessians_of_kinetic_and_potential_energy_in_the_chart(p):
    """T = 1/2 zd^T M zd at the equilibrium configuration and V = V0 + 1/2 x^T G x + O(3) (eqn:KE, eqn:PE)."""
    n, m = p.n, lin.linearize(p)
    N = 2 * n + 3
    E = np.eye(N)

    def T(xd):
        return float(kinetic_energy(lin.chart_to_state(np.concatenate([np.zeros(N), xd]), n), p))

    def V(x):
        return float(potential_energy(lin.chart_to_state(np.concatenate([x, np.zeros(N)]), n), p))

    Mnum = np.array([[T(E[a] + E[b]) - T(E[a]) - T(E[b]) for b in range(N)] for a in range(N)])
    # T is exactly quadratic in the velocities: polarisation is exact up to round-off.
    assert np.allclose(Mnum, m.M, atol=1e-12)
    h = 1e-4
    Gnum = np.array([[(V(h * (E[a] + E[b])) - V(h * (E[a] - E[b])) - V(h * (E[b] - E[a])) + V(-h * (E[a] + E[b])))
                      / (4 * h * h) for b in range(N)] for a in range(N)])
    # Second difference at h = 1e-4: truncation h^2 |V''''| ~ 1e-8, round-off eps |V| / h^2 ~ 1e-8 (|V| ~ 1 J).
    assert np.allclose(Gnum, m.G, atol=1e-6)


@pytest.mark.parametrize("p", [paper_params(5), unequal_params(3, seed=11)], ids=["paper_n5", "unequal_n3"])
def test_prop2_matrices_match_chart_jacobian_of_simplified_model(p):
    m = lin.linearize(p)
    A, B = lin.chart_jacobian(p, h=1e-5)
    scaleA, scaleB = np.abs(m.A_ol).max(), np.abs(m.B_ol).max()
    # Central differences at h = 1e-5: truncation h^2 |f'''| / 6 with |f'''| ~ |A| (sin-type restoring terms)
    # gives ~1e-10 relative, round-off eps |f| / h ~ 1e-11 relative; 1e-8 relative leaves a 25x margin.
    assert np.abs(A - m.A_ol).max() <= 1e-8 * scaleA
    assert np.abs(B - m.B_ol).max() <= 1e-8 * scaleB


def test_closed_loop_is_jacobian_of_nonlinear_simplified_model_under_feedback():
    p = paper_params()
    m = lin.linearize(p)
    Kx, Kxd = design.paper_gains(p, structure="consistent")
    K = np.hstack([Kx, Kxd])
    dim, h = 4 * p.n + 6, 1e-5
    J = np.empty((dim, dim))
    for k in range(dim):
        dz = np.zeros(dim)
        dz[k] = h
        J[:, k] = (lin.chart_vector_field(p, dz, -K @ dz) - lin.chart_vector_field(p, -dz, K @ dz)) / (2 * h)
    A = design.closed_loop(m, Kx, Kxd)
    # Same central-difference error budget as the open-loop Jacobian test (1e-10 relative, 25x margin at 1e-8).
    assert np.abs(J - A).max() <= 1e-8 * np.abs(A).max()


def test_neglected_terms_are_second_order():
    p = paper_params()
    m = lin.linearize(p)
    rng = np.random.default_rng(5)
    z = rng.standard_normal(4 * p.n + 6)
    w = rng.standard_normal(3)
    z, w = z / np.linalg.norm(z), w / np.linalg.norm(w)
    eps = np.logspace(-5, -3, 5)
    res = [np.linalg.norm(lin.chart_vector_field(p, e * z, e * w) - m.A_ol @ (e * z) - m.B_ol @ (e * w)) for e in eps]
    slope = np.polyfit(np.log(eps), np.log(res), 1)[0]
    # g(x, xd) = O(|z|^2) (centrifugal and input-tilt terms): slope 2; the range stops at 1e-3 because the cubic
    # terms carry |M^-1 G| ~ 800 and would bend the fit above it, and starts at 1e-5 where the residual (~1e-10)
    # is still 1e4 above round-off.
    assert 1.9 <= slope <= 2.1, slope


# ---------------------------------------------------------------------------------------------------------------
# Controllability
# ---------------------------------------------------------------------------------------------------------------
def test_kalman_rank_fails_but_pbh_proves_controllability_paper_n5():
    m = lin.linearize(paper_params())
    assert m.A_ol.shape[0] == 26
    # The controllability matrix spans ~1e38 to ~1e-5 in singular values: numpy's rank is 12, not 26.
    assert ctrb.kalman_rank(m.A_ol, m.B_ol) == 12
    margin = ctrb.pbh_margin(m.A_ol, m.B_ol)
    # Measured 2.25e-3; 1e-3 is 1e12 above round-off and still pins the value's order.
    assert margin > 1e-3
    assert ctrb.is_controllable(m.A_ol, m.B_ol)
    assert ctrb.controllable_dimension(m.A_ol, m.B_ol) == 26


@pytest.mark.parametrize("n", range(1, 21))
def test_pbh_controllable_n1_to_20(n):
    for p in (paper_params(n), unequal_params(n, seed=n)):
        m = lin.linearize(p)
        margin = ctrb.pbh_margin(m.A_ol, m.B_ol)
        # Measured >= 1.7e-4 over this set; 1e-6 is 1e10 above round-off (an uncontrollable mode gives ~1e-16).
        assert margin > 1e-6, (n, margin)
        assert ctrb.is_controllable(m.A_ol, m.B_ol)
        assert ctrb.controllable_dimension(m.A_ol, m.B_ol) == 4 * n + 6


def test_pbh_detects_uncontrollable_pairs():
    m = lin.linearize(paper_params())
    # Without the e2 force the whole y-plane (6 of 13 double modes, with the defective 0 of delta-y) is unreachable.
    Bxz = np.asarray(m.B_ol)[:, [0, 2]]
    assert ctrb.pbh_margin(m.A_ol, Bxz) < 1e-14  # round-off level (measured 5e-17)
    assert not ctrb.is_controllable(m.A_ol, Bxz)
    assert ctrb.controllable_dimension(m.A_ol, Bxz) == 14
    # A Jordan block hidden by a rotation: computed eigenvalues split by ~1e-9, the cluster mean is exact.
    rng = np.random.default_rng(0)
    T, _ = np.linalg.qr(rng.standard_normal((3, 3)))
    J = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
    assert not ctrb.is_controllable(T @ J @ T.T, T @ np.array([[1.0], [0.0], [1.0]]))
    assert ctrb.is_controllable(T @ J @ T.T, T @ np.array([[0.0], [1.0], [1.0]]))
    # A repeated semisimple eigenvalue cannot be reached by one input.
    assert not ctrb.is_controllable(np.diag([-1.0, -1.0, 2.0]), np.ones((3, 1)))


# ---------------------------------------------------------------------------------------------------------------
# Gains of eqn:delu
# ---------------------------------------------------------------------------------------------------------------
def test_paper_printed_gain_structure_is_not_hurwitz():
    p = paper_params()
    m = lin.linearize(p)
    Kx, Kxd = design.paper_gains(p, structure="printed")
    assert np.allclose(Kx[:, 3:5], 11.01 * np.eye(3)[:, :2]) and np.allclose(Kxd[:, 3:5], 0.93 * np.eye(3)[:, :2])
    a = design.spectral_abscissa(design.closed_loop(m, Kx, Kxd))
    # Measured 0.7340 (pair 0.734 +- 2.502j); a wrong model or gain would move it by far more than 1e-3.
    assert a == pytest.approx(0.7340, abs=1e-3)
    with pytest.raises(ValueError, match="not Hurwitz"):
        design.lyapunov(m, Kx, Kxd)


def test_consistent_gain_structure_with_paper_values_is_hurwitz():
    p = paper_params()
    m = lin.linearize(p)
    Kx, Kxd = design.paper_gains(p, structure="consistent")
    A = design.closed_loop(m, Kx, Kxd)
    a = design.spectral_abscissa(A)
    # Measured -0.5052 (double pair -0.505 +- 1.950j); 1e-3 as above.
    assert a == pytest.approx(-0.5052, abs=1e-3)
    # The consistent feedback pushes the quadrotor toward each link's horizontal deflection S eta (and its rate).
    x = np.zeros(13)
    x[5:7] = [0.01, -0.02]  # link 2
    assert np.allclose(-Kx @ x, 6.67 * lin.DEFLECTION @ x[5:7], atol=1e-15)  # exact up to round-off
    # Every other sign/rotation of I_3x2 on the link terms is unstable with the paper's numbers.
    for sq in (lin.C, -lin.C, lin.HAT_E3_C, -lin.HAT_E3_C):
        for sw in (lin.C, -lin.C, lin.HAT_E3_C, -lin.HAT_E3_C):
            if sq is lin.HAT_E3_C and sw is lin.HAT_E3_C:
                continue
            Kx2 = np.hstack([design.PAPER_KX * np.eye(3)] + [k * sq for k in design.PAPER_KQ])
            Kxd2 = np.hstack([design.PAPER_KV * np.eye(3)] + [k * sw for k in design.PAPER_KOMEGA])
            assert design.spectral_abscissa(design.closed_loop(m, Kx2, Kxd2)) > 0.1  # smallest measured: 0.188


def test_paper_gains_rejects_unknown_structure():
    with pytest.raises(ValueError, match="structure"):
        design.paper_gains(paper_params(), structure="transposed")


def test_scalar_lqr_matches_closed_form():
    for a, b, q, r in [(1.0, 2.0, 3.0, 0.5), (-2.0, 0.7, 1.0, 4.0), (0.0, 1.0, 1.0, 1.0)]:
        K, P = design.lqr([[a]], [[b]], [[q]], [[r]])
        # 2 a P - b^2 P^2 / r + q = 0, positive root: P = (a r + sqrt(a^2 r^2 + b^2 q r)) / b^2, K = b P / r.
        P_exact = (a * r + np.sqrt(a * a * r * r + b * b * q * r)) / b ** 2
        # The Riccati solver is backward stable: agreement to a few ulps of P.
        assert P[0, 0] == pytest.approx(P_exact, rel=1e-12)
        assert K[0, 0] == pytest.approx(b * P_exact / r, rel=1e-12)


def test_double_integrator_lqr_matches_closed_form():
    q1, q2, r = 4.0, 2.0, 0.25
    K, P = design.lqr([[0, 1], [0, 0]], [[0], [1]], np.diag([q1, q2]), [[r]])
    p2 = np.sqrt(q1 * r)
    p3 = np.sqrt(r * (q2 + 2 * p2))
    P_exact = np.array([[p2 * p3 / r, p2], [p2, p3]])
    # Backward-stable Riccati solve on a 2x2 well-conditioned problem: ulps.
    assert np.allclose(P, P_exact, rtol=1e-12, atol=1e-12)
    assert np.allclose(K, [[np.sqrt(q1 / r), np.sqrt((q2 + 2 * np.sqrt(q1 * r)) / r)]], rtol=1e-12)


@pytest.mark.parametrize("n", [1, 5, 10])
def test_lqr_gains_default_weights_stabilize_and_solve_riccati(n):
    p = paper_params(n)
    m = lin.linearize(p)
    Kx, Kxd = design.lqr_gains(p)
    assert Kx.shape == Kxd.shape == (3, 2 * n + 3)
    assert design.spectral_abscissa(design.closed_loop(m, Kx, Kxd)) < 0
    Q, R = design.bryson_weights(p)
    K, P = design.lqr(m.A_ol, m.B_ol, Q, R)
    res = m.A_ol.T @ P + P @ m.A_ol - P @ m.B_ol @ np.linalg.solve(R, m.B_ol.T @ P) + Q
    # Riccati residual relative to its largest term |P B R^-1 B^T P|: backward error of the Schur solver.
    assert np.abs(res).max() <= 1e-8 * np.abs(P @ m.B_ol @ np.linalg.solve(R, m.B_ol.T @ P)).max()
    assert np.allclose(np.hstack([Kx, Kxd]), K)


def test_lqr_gains_have_the_consistent_block_structure():
    """Independent evidence for the consistent I_3x2 = hat(e3) C: the optimal gain has exactly that block form.

    The model is symmetric under rotations about e3 and under mirror reflections; xi is an axial vector (a rotation
    vector), so a mirror-symmetric force can depend on it only through the polar deflection xi x e3 = -hat(e3) xi.
    """
    for p in (paper_params(5), unequal_params(4, seed=2)):
        Kx, Kxd = design.lqr_gains(p)
        for K in (Kx, Kxd):
            for i in range(p.n):
                blk = K[:, 3 + 2 * i:5 + 2 * i]
                k = blk[1, 0]  # coefficient of hat(e3) C = [[0, -1], [1, 0], [0, 0]]
                # Riccati solution accurate to ~1e-12 relative; 1e-8 of the largest gain allows for it.
                assert np.allclose(blk, k * lin.HAT_E3_C, atol=1e-8 * np.abs(K).max())
                assert abs(k) > 1e-3 * np.abs(K).max()  # a genuine, nonzero link feedback


def test_lqr_gains_accept_custom_weights():
    p = paper_params(2)
    Q = np.eye(14)
    Kx, Kxd = design.lqr_gains(p, Q=Q, R=np.eye(3))
    K, _ = design.lqr(lin.linearize(p).A_ol, lin.linearize(p).B_ol, Q, np.eye(3))
    assert np.allclose(np.hstack([Kx, Kxd]), K)


@pytest.mark.filterwarnings("ignore:Convergence was not reached")  # YT robustness loop only, poles are placed
def test_place_gains_places_requested_poles():
    p = paper_params(2)
    m = lin.linearize(p)
    poles = -np.linspace(1.0, 14.0, 14)
    Kx, Kxd = design.place_gains(p, poles)
    got = np.sort(np.linalg.eigvals(design.closed_loop(m, Kx, Kxd)).real)
    # place_poles (YT) is accurate to ~1e-8 relative on this well-separated real set; 1e-6 absolute allows it.
    assert np.allclose(got, np.sort(poles), atol=1e-6)


# ---------------------------------------------------------------------------------------------------------------
# Lyapunov
# ---------------------------------------------------------------------------------------------------------------
def test_lyapunov_P_solves_equation_and_is_positive_definite():
    p = paper_params()
    m = lin.linearize(p)
    Kx, Kxd = design.paper_gains(p, structure="consistent")
    cert = design.lyapunov(m, Kx, Kxd)
    A, P = cert.A, cert.P
    assert A.shape == P.shape == (26, 26)
    assert np.allclose(P, P.T, atol=0)
    res = A.T @ P + P @ A + np.eye(26)
    # Bartels-Stewart backward error ~ eps |A| |P|; 1e-10 of |A||P| leaves a wide margin.
    assert np.abs(res).max() <= 1e-10 * np.abs(A).max() * np.abs(P).max()
    ev = np.linalg.eigvalsh(P)
    assert ev[0] > 0
    assert cert.condition_number == pytest.approx(ev[-1] / ev[0])
    assert cert.lambda_min_Q == 1.0
    assert cert.BB.shape == (26, 13)
    assert np.allclose(cert.BB[:13], 0) and np.allclose(cert.BB[13:] @ m.M, np.eye(13), atol=1e-10)  # inverse
    assert cert.PB.shape == (26, 13)
    # Custom Q.
    Q = np.diag(np.linspace(1.0, 3.0, 26))
    c2 = design.lyapunov(m, Kx, Kxd, Q=Q)
    assert c2.lambda_min_Q == pytest.approx(1.0)
    assert np.abs(c2.A.T @ c2.P + c2.P @ c2.A + Q).max() <= 1e-10 * np.abs(c2.A).max() * np.abs(c2.P).max()


def test_lyapunov_matrix_is_scipys_solution_bit_for_bit_and_its_abscissa_the_eigenvalues():
    # design.lyapunov runs scipy's Bartels-Stewart steps itself, to read the spectral abscissa off the same Schur
    # form: P must be scipy's to the bit, and the abscissa it reports the eigenvalues' (the message prints it to 4
    # significant digits)
    for n, gains in ((5, "paper"), (5, "lqr"), (1, "lqr"), (3, "lqr")):  # (the paper's gains are for 5 links)
        p = paper_params(n)
        m = lin.linearize(p)
        Kx, Kxd = design.paper_gains(p, structure="consistent") if gains == "paper" else design.lqr_gains(p)
        A = design.closed_loop(m, Kx, Kxd)
        for Q in (None, np.diag(np.linspace(1.0, 3.0, 4 * n + 6))):
            cert = design.lyapunov(m, Kx, Kxd, Q=Q)
            P = sla.solve_continuous_lyapunov(A.T, -(np.eye(4 * n + 6) if Q is None else Q))
            assert np.array_equal(cert.P, 0.5 * (P + P.T))
    Kx, Kxd = design.paper_gains(paper_params(), structure="printed")
    A = design.closed_loop(lin.linearize(paper_params()), Kx, Kxd)
    with pytest.raises(ValueError, match="spectral abscissa") as refused:
        design.lyapunov(lin.linearize(paper_params()), Kx, Kxd)
    reported = float(str(refused.value).split("spectral abscissa ")[1].split(")")[0])
    assert reported == pytest.approx(design.spectral_abscissa(A), rel=1e-3)


def test_lyapunov_reports_the_least_eigenvalue_of_a_diagonal_or_full_Q_and_refuses_one_not_positive():
    # a diagonal Q's eigenvalues are read off its diagonal, a full one's computed: both lambda_min(Q)
    p = paper_params(1)
    m = lin.linearize(p)
    Kx, Kxd = design.lqr_gains(p)
    rng = np.random.default_rng(3)
    D = np.diag(rng.uniform(0.5, 2.0, 10))
    U = np.linalg.qr(rng.normal(size=(10, 10)))[0]
    full = U @ D @ U.T
    full = 0.5 * (full + full.T)
    assert design.lyapunov(m, Kx, Kxd, Q=D).lambda_min_Q == D.diagonal().min()
    # eigvalsh of the rotated matrix: its least eigenvalue to a few ulps of the largest
    assert design.lyapunov(m, Kx, Kxd, Q=full).lambda_min_Q == pytest.approx(D.diagonal().min(), rel=1e-12)
    for bad in (0.0, -1.0, np.nan):
        Q = D.copy()
        Q[4, 4] = bad
        with pytest.raises(ValueError, match="positive definite|symmetric"):
            design.lyapunov(m, Kx, Kxd, Q=Q)


def test_lyapunov_rejects_indefinite_Q_and_non_hurwitz_closed_loop():
    p = paper_params(1)
    m = lin.linearize(p)
    Kx, Kxd = design.lqr_gains(p)
    with pytest.raises(ValueError, match="positive definite"):
        design.lyapunov(m, Kx, Kxd, Q=-np.eye(10))
    with pytest.raises(ValueError, match="not Hurwitz"):
        design.lyapunov(m, np.zeros((3, 5)), np.zeros((3, 5)))  # open loop: marginal at best


def test_spectral_abscissa_and_closed_loop_shapes():
    assert design.spectral_abscissa(np.diag([-1.0, -3.0])) == -1.0
    m = lin.linearize(paper_params(2))
    with pytest.raises(ValueError, match="3 x 7"):
        design.closed_loop(m, np.zeros((3, 5)), np.zeros((3, 7)))
