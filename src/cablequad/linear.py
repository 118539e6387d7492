"""Linear analysis of the simplified model about the hanging equilibrium (paper, Sec. 3.3).

Contents, with the paper's labels:

- :func:`linearize`: the matrices of ``prop:FDMM`` / ``eqn:Lin``, ``M xdd + G x = B du``, and the first-order
  form ``A_ol = [[0, I], [-M^-1 G, 0]]``, ``B_ol = [[0], [M^-1 B]]``.
- The S^2 charts that define the linear state, and the nonlinear simplified model ``eqn:xddot_sim`` +
  ``eqn:qddot`` written in those charts (:func:`chart_vector_field`), whose central-difference Jacobian
  (:func:`chart_jacobian`) is the independent check of the matrices.
- Controllability (:func:`pbh_margin`, :func:`is_controllable`, :func:`controllable_dimension`), and the naive
  Kalman rank (:func:`kalman_rank`), which fails in double precision for the paper's n = 5 example.
- Gains for ``eqn:delu``: the paper's printed structure and a structure consistent with the model
  (:func:`paper_gains`), LQR (:func:`lqr_gains`), pole placement (:func:`place_gains`).
- The closed loop ``A`` (blackboard A of Sec. 3.3, used in ``eqn:A``), and the Lyapunov matrix ``P`` with the
  input matrix ``BB = [[0], [M^-1]]`` of the integral term ``eqn:exterm`` (:func:`lyapunov`).

Conventions
-----------
Inertial frame with e3 pointing down (gravity is ``+g e3``). ``C = [e1, e2]``.

*Chart.* Link i is ``q_i = exp(hat(xi_i)) e3 = rotate(xi_i, e3)`` with ``xi_i = C eta_i``, ``eta_i`` in R^2;
to first order ``q_i = e3 + xi_i x e3`` (``eqn:delqLin``), i.e. the horizontal deflection of the link is
``xi_i x e3 = -hat(e3) C eta_i = S eta_i`` with ``S = [[0, 1], [-1, 0], [0, 0]]`` (:data:`DEFLECTION`), a
quarter turn away from ``C eta_i``. Also ``e3 x q_i = sin(theta)/theta * xi_i`` exactly, so
``C^T (e3 x q_i) = eta_i + O(|eta|^3)``: the paper's ``C^T(e3 x q_i)`` in ``eqn:delu`` *is* the state ``C^T xi_i``.

*State.* ``x = [dx; eta_1; ...; eta_n]`` in R^(2n+3), ``z1 = [x; xdot]`` in R^(4n+6); ``eta_i_dot = C^T omega_i``
to first order (``eqn:dotxii``).

*Input.* The fictitious force ``u`` replaces ``-f R e3`` in ``eqn:xddot``. At rest on the hanging equilibrium
``eqn:xddot_sim`` gives ``0 = u + M00 g e3``, so the equilibrium input is ``u0 = -M00 g e3`` (thrust up, against
+e3 gravity) and the variation is ``du = u - u0 = u + M00 g e3``. The paper prints ``du = u - M00 g e3``
(``eqn:delxLin``) and correspondingly ``A = M00 g e3 + du`` (``eqn:A``); with e3 down both signs of the
``M00 g e3`` term are wrong (they would put the hover thrust along +e3, i.e. downward). This module uses
``du = u + M00 g e3`` (:func:`hover_input`).

Departures from the printed paper found and tested here are listed in ``docs/paper-notes.md``.
"""

from __future__ import annotations

from dataclasses import dataclass
from math import factorial

import numpy as np
import scipy.linalg as sla

from .arrays import readonly
from .dynamics.fast import accelerations_into, pack_params
from .params import Params
from .state import State, omega_slice, q_slice

E3 = np.array([0.0, 0.0, 1.0])
#: ``C = [e1, e2]`` (3x2): embeds the chart coordinates ``eta`` as the horizontal vector ``xi = C eta``.
C = np.eye(3)[:, :2].copy()
#: ``hat(e3) C = [[0, -1], [1, 0], [0, 0]]`` (3x2): the block ``I_3x2`` of ``eqn:delu`` that is consistent with
#: the model (see :func:`paper_gains`). Written with NumPy's cross product: importing the module runs no compiled code.
HAT_E3_C = np.cross(E3, C.T).T.copy()
#: ``S = -hat(e3) C`` (3x2): ``S eta = (C eta) x e3``, the first-order horizontal deflection ``q - e3`` of a link.
DEFLECTION = -HAT_E3_C
for _a in (C, DEFLECTION, HAT_E3_C):
    _a.setflags(write=False)

# Gains of the paper's numerical example (Sec. 5, n = 5).
PAPER_KX = 12.8
PAPER_KV = 4.22
PAPER_KQ = (11.01, 6.67, 1.97, 0.41, 0.069)
PAPER_KOMEGA = (0.93, 0.24, 0.032, 0.030, 0.025)


# ------------------------------------------------------------------------------------------------------------
# Prop. 2: the linear model
# ------------------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class LinearModel:
    """Linearization ``eqn:Lin`` of the simplified model about the hanging equilibrium (``prop:FDMM``).

    ``M xdd + G x = B du`` with ``x = [dx; C^T xi_1; ...; C^T xi_n]`` (size ``N = 2n + 3``), and the first-order
    form ``d/dt [x; xd] = A_ol [x; xd] + B_ol du``. All arrays are read-only.

    Attributes:
        n: number of links.
        M: (N, N) symmetric positive-definite inertia matrix ``[[M00 I3, M_xq], [M_xq^T, M_qq]]``.
        G: (N, N) gravity stiffness ``diag(0_3, G_qq)``.
        B: (N, 3) input matrix ``[I3; 0]``.
        A_ol: (2N, 2N) ``[[0, I], [-M^-1 G, 0]]``.
        B_ol: (2N, 3) ``[[0], [M^-1 B]]``.
        C: (3, 2) ``[e1, e2]``.
    """

    n: int
    M: np.ndarray
    G: np.ndarray
    B: np.ndarray
    A_ol: np.ndarray
    B_ol: np.ndarray
    C: np.ndarray

    @property
    def size(self) -> int:
        """``N = 2n + 3``, the dimension of ``x``."""
        return 2 * self.n + 3

    @property
    def Minv(self) -> np.ndarray:
        """``M^-1`` (N, N)."""
        return np.linalg.inv(self.M)


def linear_matrices(params: Params):
    """``(M, G, B)`` of ``prop:FDMM`` for any n, link masses and lengths.

    Derivation (rows of ``eqn:ELwm`` at ``q_i = e3 + S eta_i``, ``omega_i = C eta_i_dot``, first order):

    - x row: ``M00 dxdd - sum_j M0j hat(q_j) domega_j = du + O(2)``; ``hat(e3) domega_j = hat(e3) C eta_j_dd``, so
      ``M_xq = [-M01 hat(e3) C, ..., -M0n hat(e3) C] = [M0j S]`` (as printed).
    - link row i: ``M0i hat(e3) dxdd + sum_j M_ij domega_j + sum_{a>=i} m_a g l_i xi_i = O(2)`` because
      ``-hat(e3)^2`` is the identity on horizontal vectors and ``q_i x e3 = (xi_i x e3) x e3 = -xi_i``;
      projecting with ``C^T`` gives ``M_qx = [M0i C^T hat(e3)] = M_xq^T``, ``M_qq = [M_ij I2]`` and
      ``G_qq = diag(sum_{a>=i} m_a g l_i I2)`` (as printed).
    """
    n = params.n
    N = 2 * n + 3
    M = np.zeros((N, N))
    M[:3, :3] = params.M00 * np.eye(3)
    for j in range(n):
        M[:3, 3 + 2 * j:5 + 2 * j] = -params.M0[j] * HAT_E3_C
    M[3:, :3] = M[:3, 3:].T
    M[3:, 3:] = np.kron(params.Mlinks, np.eye(2))
    G = np.zeros((N, N))
    G[3:, 3:] = np.kron(np.diag(params.tail_masses * params.gravity * params.link_lengths), np.eye(2))
    B = np.zeros((N, 3))
    B[:3, :3] = np.eye(3)
    return M, G, B


def linearize(params: Params) -> LinearModel:
    """The linear model of ``prop:FDMM`` (``eqn:Lin``) and its first-order form, for ``params``.

    ``Delta_x`` plays no part (the simplified model ignores it).
    """
    M, G, B = linear_matrices(params)
    N = M.shape[0]
    MinvG = np.linalg.solve(M, G)
    MinvB = np.linalg.solve(M, B)
    Z = np.zeros((N, N))
    A_ol = np.block([[Z, np.eye(N)], [-MinvG, Z]])
    B_ol = np.vstack([np.zeros((N, 3)), MinvB])
    return LinearModel(n=params.n, M=readonly(M), G=readonly(G), B=readonly(B), A_ol=readonly(A_ol),
                       B_ol=readonly(B_ol), C=readonly(C))


def hover_input(params: Params) -> np.ndarray:
    """Equilibrium fictitious input ``u0 = -M00 g e3`` (N); ``du = u - u0 = u + M00 g e3`` (cf. ``eqn:delxLin``)."""
    return -params.M00 * params.gravity * E3


# ------------------------------------------------------------------------------------------------------------
# The S^2 chart q = exp(hat(C eta)) e3 and the nonlinear simplified model in chart coordinates
# ------------------------------------------------------------------------------------------------------------
_SERIES_TERMS = 30
# Chart used only well inside its domain (theta < pi): at |eta| < 2 the 30-term series below are exact to
# round-off (the first omitted term is below 4^30 / 61! ~ 1e-65).
_CHART_MAX_ANGLE = 2.0


def _even_series(u: float, odd: bool):
    """Value and first two u-derivatives of ``sin(t)/t`` (odd=True) or ``cos(t)`` (odd=False), ``u = t^2``."""
    f0 = f1 = f2 = 0.0
    for k in range(_SERIES_TERMS):
        c = (-1.0) ** k / factorial(2 * k + 1 if odd else 2 * k)
        f0 += c * u ** k
        if k >= 1:
            f1 += c * k * u ** (k - 1)
        if k >= 2:
            f2 += c * k * (k - 1) * u ** (k - 2)
    return f0, f1, f2


def chart_point(eta) -> np.ndarray:
    """``q = exp(hat(C eta)) e3 = (sin t / t) S eta + cos t e3``, ``t = |eta|`` (equals ``rotate(C eta, e3)``)."""
    eta = np.asarray(eta, dtype=float)
    u = float(eta @ eta)
    F, _, _ = _even_series(u, True)
    Gc, _, _ = _even_series(u, False)
    return F * (DEFLECTION @ eta) + Gc * E3


def _chart_derivatives(eta, etad):
    """``(q, Dq, b)`` with ``q(eta)``, ``Dq = dq/deta`` (3x2) and ``b = d2q/dt2 - Dq etadd`` along ``eta(t)``."""
    u = float(eta @ eta)
    if u >= _CHART_MAX_ANGLE ** 2:
        raise ValueError(f"link angle {np.sqrt(u):.3g} rad is outside the chart used here (< {_CHART_MAX_ANGLE})")
    F, F1, F2 = _even_series(u, True)
    Gc, Gc1, Gc2 = _even_series(u, False)
    Se, Sed = DEFLECTION @ eta, DEFLECTION @ etad
    q = F * Se + Gc * E3
    Dq = F * DEFLECTION + 2.0 * F1 * np.outer(Se, eta) + 2.0 * Gc1 * np.outer(E3, eta)
    ud = 2.0 * float(eta @ etad)
    ee = float(etad @ etad)
    b = (F2 * ud * ud + 2.0 * F1 * ee) * Se + 2.0 * F1 * ud * Sed + (Gc2 * ud * ud + 2.0 * Gc1 * ee) * E3
    return q, Dq, b


def chart_to_state(z, n: int) -> State:
    """State of the simplified model at chart point ``z = [dx; eta_1..n; dxd; eta_1..n_dot]`` (size 4n+6).

    ``q_i = exp(hat(C eta_i)) e3``, ``omega_i = q_i x dq_i/dt`` (the tangent angular velocity), ``x_d = 0``,
    level attitude at rest (the attitude does not enter the simplified model).
    """
    z = np.asarray(z, dtype=float)
    N = 2 * n + 3
    q = np.empty((n, 3))
    w = np.empty((n, 3))
    for i in range(n):
        eta, etad = z[3 + 2 * i:5 + 2 * i], z[N + 3 + 2 * i:N + 5 + 2 * i]
        qi, Dq, _ = _chart_derivatives(eta, etad)
        q[i] = qi
        w[i] = np.cross(qi, Dq @ etad)
    return State(x=z[0:3], v=z[N:N + 3], R=np.eye(3), Omega=np.zeros(3), q=q, omega=w)


def chart_vector_field(params: Params, z, du) -> np.ndarray:
    """``dz/dt`` of the nonlinear simplified model (``eqn:xddot_sim`` + ``eqn:qddot``) in chart coordinates.

    The accelerations come from the compiled O(n) model :func:`cablequad.dynamics.fast.accelerations_into`
    with ``Fth = u = u0 + du`` (:func:`hover_input`) and ``Delta_x = 0``; the link accelerations are mapped back
    to the chart by ``ddq_i = domega_i x q_i + omega_i x (omega_i x q_i)`` and
    ``ddq_i = Dq(eta_i) etadd_i + b(eta_i, etad_i)`` (exact second derivative of the chart).
    """
    z = np.asarray(z, dtype=float)
    n = params.n
    N = 2 * n + 3
    P = pack_params(params.with_(force_disturbance=np.zeros(3)))
    y = chart_to_state(z, n).pack()
    out = np.empty(6 + 3 * n)
    Fth = hover_input(params) + np.asarray(du, dtype=float)
    accelerations_into(y, Fth, np.zeros(3), P, n, out)
    zd = np.empty(2 * N)
    zd[:N] = z[N:]
    zd[N:N + 3] = out[0:3]
    qs = y[q_slice(n)].reshape(n, 3)
    ws = y[omega_slice(n)].reshape(n, 3)
    for i in range(n):
        eta, etad = z[3 + 2 * i:5 + 2 * i], z[N + 3 + 2 * i:N + 5 + 2 * i]
        _, Dq, b = _chart_derivatives(eta, etad)
        q, w, wd = qs[i], ws[i], out[6 + 3 * i:9 + 3 * i]
        qdd = np.cross(wd, q) + np.cross(w, np.cross(w, q))
        zd[N + 3 + 2 * i:N + 5 + 2 * i] = np.linalg.solve(Dq.T @ Dq, Dq.T @ (qdd - b))
    return zd


def chart_jacobian(params: Params, h: float = 1e-5):
    """Central-difference Jacobians ``(A, B)`` of :func:`chart_vector_field` at ``z = 0, du = 0``.

    Independent of :func:`linear_matrices`: it differentiates the nonlinear O(n) model through the S^2 charts.
    Error per entry is ``O(h^2 |f'''|) + O(eps |f| / h)``.
    """
    n = params.n
    dim = 4 * n + 6
    A = np.empty((dim, dim))
    B = np.empty((dim, 3))
    z0, u0 = np.zeros(dim), np.zeros(3)
    for k in range(dim):
        dz = np.zeros(dim)
        dz[k] = h
        A[:, k] = (chart_vector_field(params, z0 + dz, u0) - chart_vector_field(params, z0 - dz, u0)) / (2 * h)
    for k in range(3):
        dv = np.zeros(3)
        dv[k] = h
        B[:, k] = (chart_vector_field(params, z0, u0 + dv) - chart_vector_field(params, z0, u0 - dv)) / (2 * h)
    return A, B


# ------------------------------------------------------------------------------------------------------------
# Spectra and controllability
# ------------------------------------------------------------------------------------------------------------
def spectral_abscissa(A) -> float:
    """``max Re(lambda)`` over the eigenvalues of ``A``; negative iff ``A`` is Hurwitz."""
    return float(np.max(np.linalg.eigvals(np.asarray(A, dtype=float)).real))


def kalman_rank(A, B, tol=None) -> int:
    """Rank of ``[B, AB, ..., A^(N-1) B]`` by ``numpy.linalg.matrix_rank`` (default tolerance).

    Kept to document its failure: for the paper's n = 5 example the singular values of that matrix run from
    ~2e38 down to ~1e5 (powers of link frequencies up to 35 rad/s), beyond what double precision resolves, and the
    numerical rank is 12 of 26 although the pair is controllable (see :func:`pbh_margin`).
    """
    A, B = np.asarray(A, dtype=float), np.asarray(B, dtype=float)
    blocks = [B]
    for _ in range(A.shape[0] - 1):
        blocks.append(A @ blocks[-1])
    return int(np.linalg.matrix_rank(np.hstack(blocks), tol=tol))


def _balance(A, B):
    """Similarity-balance ``A`` (diagonal scaling, exact in floating point) and carry ``B`` along.

    Controllability is invariant under ``(T^-1 A T, T^-1 B)``; balancing evens out the very different scales
    of the quadrotor and link rows so that a relative singular-value tolerance is meaningful.
    """
    _, (sca, _) = sla.matrix_balance(A, permute=False, separate=True)
    Ab = A * sca[None, :] / sca[:, None]
    Bb = B / sca[:, None]
    # Equilibrate the input columns as well (an input scaling does not change controllability).
    cn = np.linalg.norm(Bb, axis=0)
    cn[cn == 0.0] = 1.0
    return Ab, Bb / cn[None, :]


def _eigenvalue_cluster_means(lams, tol: float) -> list:
    """Means of the groups of two or more eigenvalues closer than ``tol`` (single linkage).

    A defective eigenvalue (a Jordan block of size k) is computed as k values spread by ``~eps^(1/k) |A|``, but
    their mean is accurate to ``~eps |A|`` (it is a trace over a well-separated invariant subspace).
    """
    lams = list(lams)
    groups: list[list] = []
    for lam in lams:
        hit = [g for g in groups if min(abs(lam - mu) for mu in g) <= tol]
        merged = [lam]
        for g in hit:
            merged.extend(g)
            groups.remove(g)
        groups.append(merged)
    return [np.mean(g) for g in groups if len(g) > 1]


def pbh_margin(A, B) -> float:
    """Smallest PBH singular-value ratio ``min_lambda s_min([lambda I - A, B]) / s_max([lambda I - A, B])``.

    Evaluated on the balanced pair (:func:`_balance`) at every computed eigenvalue of ``A`` and at the mean of
    every cluster of nearly equal eigenvalues (so that a defective eigenvalue, e.g. the double integrators of the
    quadrotor position, is tested at an accurate point). By Popov-Belevitch-Hautus the pair is controllable iff
    this is nonzero; an uncontrollable mode gives a ratio at round-off level (~1e-15).
    """
    A, B = _balance(np.asarray(A, dtype=float), np.asarray(B, dtype=float))
    N = A.shape[0]
    lams = np.linalg.eigvals(A)
    # 1e-5 |A| groups the spread of Jordan blocks up to size 3 (eps^(1/3) ~ 6e-6) and nothing else here.
    points = list(lams) + _eigenvalue_cluster_means(lams, 1e-5 * max(1.0, np.linalg.norm(A, 2)))
    # A and B are real: the ratio at conj(lambda) equals the one at lambda, so test the upper half-plane only.
    points = [lam for lam in points if lam.imag >= 0.0]
    worst = np.inf
    Bc = B.astype(complex)
    for lam in points:
        s = np.linalg.svd(np.hstack([lam * np.eye(N) - A, Bc]), compute_uv=False)
        worst = min(worst, s[-1] / s[0])
    return float(worst)


def is_controllable(A, B, rtol: float = 1e-10) -> bool:
    """PBH test: ``rank [lambda I - A, B] = N`` at every eigenvalue, decided as ``pbh_margin(A, B) > rtol``.

    ``rtol = 1e-10``: an uncontrollable mode leaves a ratio at the level of the eigenvalue's backward error
    (~1e-15 here, defective eigenvalues included, see :func:`pbh_margin`), 1e-10 is far above that and far below the
    margins of the cable models in the tests (measured >= 3e-5 for n <= 20 with links within 30% of each other).

    Caution: a chain of strongly unequal links can have a mode localised far down the cable whose amplitude at
    the quadrotor is exponentially small; its margin then falls to round-off (e.g. n = 20, masses 0.01-0.5 kg,
    lengths 0.05-0.5 m gives 1e-11 to 1e-15 depending on the draw) and no double-precision test can tell it
    from an uncontrollable one,
    although such a chain is controllable in exact arithmetic.
    """
    return pbh_margin(A, B) > rtol


def controllable_dimension(A, B, rtol: float = 1e-9) -> int:
    """Dimension of the controllable subspace by the orthogonal staircase (Van Dooren) reduction.

    Each step takes the SVD of the current input block, keeps the directions with singular value above
    ``rtol * max(|A|, |B|)`` and moves on to the coupling of the remaining directions; no powers of ``A`` are
    formed, so it is backward stable (unlike :func:`kalman_rank`). It measures *structural* reach, one coupling
    at a time: it can report full dimension while :func:`pbh_margin` is at round-off (a localised mode, see
    :func:`is_controllable`), so use the PBH margin to judge how controllable a pair is.
    """
    A, B = _balance(np.asarray(A, dtype=float), np.asarray(B, dtype=float))
    N = A.shape[0]
    tol = rtol * max(np.linalg.norm(A, 2), np.linalg.norm(B, 2))
    Ar, Bk, found = A.copy(), B.copy(), 0
    while found < N:
        U, s, _ = np.linalg.svd(Bk)
        r = int(np.sum(s > tol))
        if r == 0:
            return found
        found += r
        if found == N:
            return N
        T = U.T @ Ar @ U
        Bk, Ar = T[r:, :r], T[r:, r:]
    return found


# ------------------------------------------------------------------------------------------------------------
# Gains for eqn:delu
# ------------------------------------------------------------------------------------------------------------
def paper_gains(params: Params, k_x=PAPER_KX, k_v=PAPER_KV, k_q=PAPER_KQ, k_omega=PAPER_KOMEGA,
                structure: str = "consistent"):
    """``(Kx, Kxd)`` of ``eqn:delu``, ``du = -Kx x - Kxd xdot``, from scalar gains.

    ``Kx = [k_x I3, k_q1 I_3x2, ..., k_qn I_3x2]`` and ``Kxd = [k_v I3, k_w1 I_3x2, ..., k_wn I_3x2]`` with

    - ``structure="printed"``: ``I_3x2 = C = [e1, e2]``, the literal reading of the paper. Then
      ``du = -k_q C eta`` pushes the quadrotor a quarter turn away from the link's deflection ``S eta``; with the
      paper's numbers the closed loop is unstable.
    - ``structure="consistent"``: ``I_3x2 = hat(e3) C = -S`` (:data:`HAT_E3_C`). Then
      ``du = -k_x dx - k_v dxd + sum_i (k_qi S eta_i + k_wi S eta_i_dot)``, i.e. the quadrotor is pushed toward the
      horizontal deflection of each link and its rate (``S eta_i = (q_i - e3)_horizontal + O(2)``,
      ``S eta_i_dot = (dq_i/dt)_horizontal + O(2)``); in the paper's variables the term is
      ``-k_qi hat(e3)(e3 x q_i) - k_wi hat(e3) domega_i``. With the paper's numbers this closed loop is Hurwitz.

    ``k_q`` and ``k_omega`` have one entry per link.
    """
    n = params.n
    k_q = np.broadcast_to(np.asarray(k_q, dtype=float), (n,))
    k_omega = np.broadcast_to(np.asarray(k_omega, dtype=float), (n,))
    if structure == "printed":
        blk = C
    elif structure == "consistent":
        blk = HAT_E3_C
    else:
        raise ValueError(f"structure must be 'consistent' or 'printed', not {structure!r}")
    Kx = np.hstack([k_x * np.eye(3)] + [k * blk for k in k_q])
    Kxd = np.hstack([k_v * np.eye(3)] + [k * blk for k in k_omega])
    return Kx, Kxd


def closed_loop(model: LinearModel, Kx, Kxd) -> np.ndarray:
    """Closed loop of ``eqn:Lin`` under ``eqn:delu``: ``[[0, I], [-M^-1 (G + B Kx), -M^-1 B Kxd]]`` (size 4n+6)."""
    N = model.size
    Kx, Kxd = np.asarray(Kx, dtype=float), np.asarray(Kxd, dtype=float)
    if Kx.shape != (3, N) or Kxd.shape != (3, N):
        raise ValueError(f"Kx and Kxd must be 3 x {N}, got {Kx.shape} and {Kxd.shape}")
    Z = np.zeros((N, N))
    lower = -np.linalg.solve(model.M, np.hstack([model.G + model.B @ Kx, model.B @ Kxd]))
    return np.vstack([np.hstack([Z, np.eye(N)]), lower])


def lqr(A, B, Q, R):
    """Continuous LQR: ``(K, P)`` with ``A^T P + P A - P B R^-1 B^T P + Q = 0`` and ``K = R^-1 B^T P``.

    ``u = -K x`` minimises ``int x^T Q x + u^T R u dt``.
    """
    A, B = np.asarray(A, dtype=float), np.asarray(B, dtype=float)
    Q, R = np.atleast_2d(np.asarray(Q, dtype=float)), np.atleast_2d(np.asarray(R, dtype=float))
    P = sla.solve_continuous_are(A, B, Q, R)
    P = 0.5 * (P + P.T)
    K = np.linalg.solve(R, B.T @ P)
    return K, P


def bryson_weights(params: Params, position: float = 0.1, link_angle: float = 0.1, velocity: float = 0.5,
                   link_rate: float = 1.0, force: float | None = None):
    """Bryson's-rule weights ``Q = diag(1/max^2)``, ``R = I3 / force^2`` for ``z1 = [dx; eta; dxd; eta_dot]``.

    Defaults: 0.1 m quadrotor position error, 0.1 rad link angle, 0.5 m/s velocity, 1 rad/s link rate, and
    ``force = 0.3 M00 g`` (N) of force variation ``du`` (30% of the hover thrust).
    """
    n = params.n
    if force is None:
        force = 0.3 * params.M00 * params.gravity
    inv = np.concatenate([np.full(3, position), np.full(2 * n, link_angle), np.full(3, velocity),
                          np.full(2 * n, link_rate)]) ** -2.0
    return np.diag(inv), np.eye(3) / force ** 2


def lqr_gains(params: Params, Q=None, R=None):
    """LQR gains ``(Kx, Kxd)`` for ``eqn:delu`` on the linear model of ``prop:FDMM``, any n.

    ``Q`` ((4n+6)-square, on ``z1 = [x; xdot]``) and ``R`` (3x3) default to :func:`bryson_weights` (0.1 m, 0.1 rad,
    0.5 m/s, 1 rad/s, 0.3 M00 g). The Riccati equation is solved by ``scipy.linalg.solve_continuous_are``; the
    closed loop is checked to be Hurwitz.
    """
    model = linearize(params)
    Qd, Rd = bryson_weights(params)
    Q = Qd if Q is None else Q
    R = Rd if R is None else R
    K, _ = lqr(model.A_ol, model.B_ol, Q, R)
    N = model.size
    Kx, Kxd = K[:, :N], K[:, N:]
    if spectral_abscissa(closed_loop(model, Kx, Kxd)) >= 0.0:
        raise ValueError("LQR closed loop is not Hurwitz (is Q positive semidefinite with (A, Q) detectable?)")
    return Kx, Kxd


def place_gains(params: Params, poles, **kwargs):
    """Pole-placement gains ``(Kx, Kxd)`` by ``scipy.signal.place_poles`` (4n+6 poles, multiplicity <= 3).

    ``kwargs`` go to ``place_poles`` (``method``, ``rtol``, ``maxiter``); it warns when its robustness iteration
    stops early, which does not affect where the poles are placed.
    """
    from scipy.signal import place_poles

    model = linearize(params)
    K = place_poles(model.A_ol, model.B_ol, np.asarray(poles), **kwargs).gain_matrix
    N = model.size
    return K[:, :N], K[:, N:]


# ------------------------------------------------------------------------------------------------------------
# Lyapunov matrix for Prop. 3 and the integral term eqn:exterm
# ------------------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class LyapunovCertificate:
    """``P`` solving ``A^T P + P A = -Q`` for the Hurwitz closed loop ``A`` (Sec. 3.3), with what Prop. 3 needs.

    Attributes:
        A: closed loop (4n+6 square).
        Q: the chosen positive-definite right-hand side.
        P: symmetric positive-definite solution.
        condition_number: ``lambda_max(P) / lambda_min(P)``.
        lambda_min_Q: ``lambda_min(Q)`` (appears in ``eqn:eq1``).
        BB: ``[[0], [M^-1]]``, size (4n+6) x (2n+3), the blackboard B of ``z1_dot = A z1 + BB g(x, xdot)``.
    """

    A: np.ndarray
    Q: np.ndarray
    P: np.ndarray
    condition_number: float
    lambda_min_Q: float
    BB: np.ndarray

    @property
    def PB(self) -> np.ndarray:
        """``P BB`` ((4n+6) x (2n+3)): the integral term of ``eqn:exterm`` obeys ``d e_x/dt = (P BB)^T z1``."""
        return self.P @ self.BB


def disturbance_input_matrix(model: LinearModel) -> np.ndarray:
    """``BB = [[0_(2n+3)], [M^-1]]`` ((4n+6) x (2n+3)) of Sec. 3.3."""
    N = model.size
    return np.vstack([np.zeros((N, N)), np.linalg.inv(model.M)])


def lyapunov(model: LinearModel, Kx, Kxd, Q=None) -> LyapunovCertificate:
    """Solve ``A^T P + P A = -Q`` for the closed loop ``A`` of ``(Kx, Kxd)`` (Sec. 3.3, [Kha96, Thm 3.6]).

    Uses ``scipy.linalg.solve_continuous_lyapunov``. ``Q`` defaults to the identity of size 4n+6; it must be
    symmetric positive definite. Raises ``ValueError`` if ``A`` is not Hurwitz (no positive-definite ``P`` exists
    then), reporting its spectral abscissa; an abscissa within ``1e-12 max(1, |A|)`` of zero counts as not
    Hurwitz (eigenvalues on the imaginary axis are computed with real parts of that size).
    """
    A = closed_loop(model, Kx, Kxd)
    dim = A.shape[0]
    Q = np.eye(dim) if Q is None else np.asarray(Q, dtype=float)
    if Q.shape != (dim, dim) or not np.allclose(Q, Q.T):
        raise ValueError(f"Q must be a symmetric {dim} x {dim} matrix")
    lq = float(np.linalg.eigvalsh(Q)[0])
    if lq <= 0.0:
        raise ValueError(f"Q must be positive definite (lambda_min(Q) = {lq:.3g})")
    a = spectral_abscissa(A)
    if a >= -1e-12 * max(1.0, np.linalg.norm(A, 2)):
        raise ValueError(f"closed loop is not Hurwitz (spectral abscissa {a:.4g}): no Lyapunov matrix P exists")
    P = sla.solve_continuous_lyapunov(A.T, -Q)
    P = 0.5 * (P + P.T)
    ev = np.linalg.eigvalsh(P)
    if ev[0] <= 0.0:
        raise ValueError(f"Lyapunov solution is not positive definite (lambda_min(P) = {ev[0]:.3g})")
    return LyapunovCertificate(A=readonly(A), Q=readonly(Q), P=readonly(P), condition_number=float(ev[-1] / ev[0]),
                               lambda_min_Q=lq, BB=readonly(disturbance_input_matrix(model)))
