"""The linearization of the simplified model about the hanging equilibrium (paper, Prop. 2, Sec. 3.3).

- :func:`linearize`: the matrices of ``prop:FDMM`` / ``eqn:Lin``, ``M xdd + G x = B du``, and the first-order
  form ``A_ol = [[0, I], [-M^-1 G, 0]]``, ``B_ol = [[0], [M^-1 B]]``.
- The S^2 charts that define the linear state, and the nonlinear simplified model ``eqn:xddot_sim`` +
  ``eqn:qddot`` written in those charts (:func:`chart_vector_field`), whose central-difference Jacobian
  (:func:`chart_jacobian`) is the independent check of the matrices.

Gains designed on this model are in :mod:`cablequad.control.design`; controllability tests in
:mod:`cablequad.analysis.controllability`.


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


# ------------------------------------------------------------------------------------------------------------
# Prop. 2: the linear model
# ------------------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class LinearModel:
    """Linearization ``eqn:Lin`` of the simplified model about the hanging equilibrium (``prop:FDMM``).

    ``M xdd + G x = B du`` with ``x = [dx; C^T xi_1; ...; C^T xi_n]`` (size ``N = 2n + 3``), and the first-order
    form ``d/dt [x; xd] = A_ol [x; xd] + B_ol du``. All arrays are read-only.

    Parameters
    ----------
    n : int
        Number of links.
    M : numpy.ndarray, shape (N, N)
        Symmetric positive-definite inertia matrix ``[[M00 I3, M_xq], [M_xq^T, M_qq]]`` (kg, kg m, kg m^2 blocks).
    G : numpy.ndarray, shape (N, N)
        Gravity stiffness ``diag(0_3, G_qq)``, N m.
    B : numpy.ndarray, shape (N, 3)
        Input matrix ``[I3; 0]``.
    A_ol : numpy.ndarray, shape (2N, 2N)
        ``[[0, I], [-M^-1 G, 0]]``.
    B_ol : numpy.ndarray, shape (2N, 3)
        ``[[0], [M^-1 B]]``.
    C : numpy.ndarray, shape (3, 2)
        ``[e1, e2]``.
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
    """The matrices ``(M, G, B)`` of ``prop:FDMM`` for any n, link masses and lengths.

    Derivation (rows of ``eqn:ELwm`` at ``q_i = e3 + S eta_i``, ``omega_i = C eta_i_dot``, first order):

    - x row: ``M00 dxdd - sum_j M0j hat(q_j) domega_j = du + O(2)``; ``hat(e3) domega_j = hat(e3) C eta_j_dd``, so
      ``M_xq = [-M01 hat(e3) C, ..., -M0n hat(e3) C] = [M0j S]`` (as printed).
    - link row i: ``M0i hat(e3) dxdd + sum_j M_ij domega_j + sum_{a>=i} m_a g l_i xi_i = O(2)`` because
      ``-hat(e3)^2`` is the identity on horizontal vectors and ``q_i x e3 = (xi_i x e3) x e3 = -xi_i``;
      projecting with ``C^T`` gives ``M_qx = [M0i C^T hat(e3)] = M_xq^T``, ``M_qq = [M_ij I2]`` and
      ``G_qq = diag(sum_{a>=i} m_a g l_i I2)`` (as printed).

    Parameters
    ----------
    params : Params
        Masses, lengths and gravity of the model, n links (the disturbances play no part).

    Returns
    -------
    M, G, B : numpy.ndarray
        Shapes (2n+3, 2n+3), (2n+3, 2n+3) and (2n+3, 3), as in :class:`LinearModel`.
    """
    n = params.n
    N = 2 * n + 3
    M = np.zeros((N, N))
    M[:3, :3] = params.M00 * np.eye(3)
    M[:3, 3:] = (-params.M0[:, None, None] * HAT_E3_C).transpose(1, 0, 2).reshape(3, 2 * n)  # [-M0j hat(e3) C]
    M[3:, :3] = M[:3, 3:].T
    for a in range(2):  # kron(Mlinks, I2) and kron(diag(...), I2), entry by entry
        M[3 + a::2, 3 + a::2] = params.Mlinks
    G = np.zeros((N, N))
    g = params.tail_masses * params.gravity * params.link_lengths
    G[3 + np.arange(2 * n), 3 + np.arange(2 * n)] = np.repeat(g, 2)
    B = np.zeros((N, 3))
    B[:3, :3] = np.eye(3)
    return M, G, B


def linearize(params: Params) -> LinearModel:
    """The linear model of ``prop:FDMM`` (``eqn:Lin``) and its first-order form.

    ``Delta_x`` plays no part (the simplified model ignores it).

    Parameters
    ----------
    params : Params
        The model, n links.

    Returns
    -------
    LinearModel
        The matrices, read-only.
    """
    M, G, B = linear_matrices(params)
    N = M.shape[0]
    MinvG = np.linalg.solve(M, G)
    MinvB = np.linalg.solve(M, B)
    A_ol = np.zeros((2 * N, 2 * N))
    A_ol[:N, N:] = np.eye(N)
    A_ol[N:, :N] = -MinvG
    B_ol = np.zeros((2 * N, 3))
    B_ol[N:] = MinvB
    return LinearModel(n=params.n, M=readonly(M), G=readonly(G), B=readonly(B), A_ol=readonly(A_ol),
                       B_ol=readonly(B_ol), C=readonly(C))


def hover_input(params: Params) -> np.ndarray:
    """Equilibrium fictitious input ``u0 = -M00 g e3`` (N); ``du = u - u0 = u + M00 g e3`` (cf. ``eqn:delxLin``).

    Parameters
    ----------
    params : Params
        Supplies ``M00`` (kg) and ``g`` (m/s^2).

    Returns
    -------
    numpy.ndarray, shape (3,)
        ``u0``, N, inertial frame (e3 down, so it points up).
    """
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

    The accelerations come from the compiled O(n) model :func:`cablequad.model.dynamics.fast.accelerations_into`
    with ``Fth = u = u0 + du`` (:func:`hover_input`), ``Delta_x = 0`` and no drag; the link accelerations are
    mapped back to the chart by ``ddq_i = domega_i x q_i + omega_i x (omega_i x q_i)`` and
    ``ddq_i = Dq(eta_i) etadd_i + b(eta_i, etad_i)`` (exact second derivative of the chart).
    """
    z = np.asarray(z, dtype=float)
    n = params.n
    N = 2 * n + 3
    P = pack_params(params.without_drag().with_(force_disturbance=np.zeros(3)))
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


