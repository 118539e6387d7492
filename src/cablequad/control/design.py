"""Gains for the linear law ``eqn:delu`` and the Lyapunov matrix of the integral term (paper, Sec. 3.3, Prop. 3).

- :func:`paper_gains`: the paper's printed structure and a structure consistent with the model; LQR
  (:func:`lqr_gains`, Bryson weights :func:`bryson_weights`), pole placement (:func:`place_gains`).
- The closed loop ``A`` (blackboard A of Sec. 3.3, used in ``eqn:A``), and the Lyapunov matrix ``P`` with the
  input matrix ``BB = [[0], [M^-1]]`` of the integral term ``eqn:exterm`` (:func:`lyapunov`).

Conventions (state, chart, input) are those of :mod:`cablequad.model.linearization`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from ..model.arrays import readonly
from ..model.linearization import HAT_E3_C, C, LinearModel, linearize
from ..model.params import Params

# Gains of the paper's numerical example (Sec. 5, n = 5), SI units.
PAPER_KX = 12.8  # N/m
PAPER_KV = 4.22  # N s/m
PAPER_KQ = (11.01, 6.67, 1.97, 0.41, 0.069)  # N per rad, one per link
PAPER_KOMEGA = (0.93, 0.24, 0.032, 0.030, 0.025)  # N s per rad, one per link
PAPER_KR = 0.65  # N m/rad, attitude
PAPER_KOMEGA_R = 0.11  # N m s/rad, attitude rate
PAPER_KI = 1.5  # N m/(rad s), attitude integral (eqn:Mi)
PAPER_C1 = 0.7  # 1/s (listed in Sec. 5; used by the quadrotor-only PID of Sec. 6, Case I)
PAPER_C2 = 0.7  # 1/s, e_I = int (e_Omega + c_2 e_R) dt (eqn:integralterm)


def spectral_abscissa(A) -> float:
    """``max Re(lambda)`` over the eigenvalues of ``A``; negative iff ``A`` is Hurwitz."""
    return float(np.max(np.linalg.eigvals(np.asarray(A, dtype=float)).real))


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

    Parameters
    ----------
    params : Params
        The model (:class:`cablequad.Params`); n links.
    k_x : float, optional
        Position gain, N/m (default the paper's 12.8).
    k_v : float, optional
        Velocity gain, N s/m (default 4.22).
    k_q : float or array_like, shape (n,), optional
        Link-direction gains, N (default the paper's five values; a scalar is used for every link).
    k_omega : float or array_like, shape (n,), optional
        Link-rate gains, N s (default the paper's five values).
    structure : {"consistent", "printed"}, optional
        Which ``I_3x2`` block to use (above).

    Returns
    -------
    Kx, Kxd : numpy.ndarray, shape (3, 2n+3)
        The gain matrices on ``x`` and ``xdot``.

    Raises
    ------
    ValueError
        For another ``structure``.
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


# Peak memory of scipy.linalg.solve_continuous_are, in matrices of its (2N + m)-square pencil (N states, m
# inputs): 13.6 measured with tracemalloc for N = 206 and 606, rounded up.
RICCATI_COPIES = 14


def riccati_bytes(n_states: int, n_inputs: int) -> int:
    """The memory :func:`lqr` needs for ``n_states`` states and ``n_inputs`` inputs, bytes (the peak of
    ``scipy.linalg.solve_continuous_are``: RICCATI_COPIES float64 matrices of its (2N + m)-square pencil)."""
    return RICCATI_COPIES * 8 * (2 * n_states + n_inputs) ** 2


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

    Parameters
    ----------
    params : Params
        The model (:class:`cablequad.Params`); n links.
    Q : array_like, shape (4n+6, 4n+6), optional
        State weight on ``z1`` (units 1/state unit^2); default :func:`bryson_weights`.
    R : array_like, shape (3, 3), optional
        Input weight on ``du``, 1/N^2; default :func:`bryson_weights`.

    Returns
    -------
    Kx, Kxd : numpy.ndarray, shape (3, 2n+3)
        The optimal gains, ``du = -Kx x - Kxd xdot`` (N per state unit).

    Raises
    ------
    ValueError
        If the closed loop is not Hurwitz (weights that leave an unstable mode undetectable).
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

    Solved as ``scipy.linalg.solve_continuous_lyapunov(A.T, -Q)`` solves it (Bartels-Stewart: the real Schur form of
    ``A^T``, LAPACK ``trsyl``), step by step, to the same bits. ``Q`` defaults to the identity of size 4n+6; it must be
    symmetric positive definite. Raises ``ValueError`` if ``A`` is not Hurwitz (no positive-definite ``P`` exists
    then), reporting its spectral abscissa (from the real Schur form the solve uses); an abscissa within
    ``1e-12 max(1, |A|_F)`` of zero counts as not Hurwitz (eigenvalues on the imaginary axis are computed with
    real parts of that size; the Frobenius norm bounds the 2-norm from above).
    """
    A = closed_loop(model, Kx, Kxd)
    dim = A.shape[0]
    if Q is None:  # the identity: symmetric, lambda_min 1 (no need to check it)
        Q, lq = np.eye(dim), 1.0
    else:
        Q = np.asarray(Q, dtype=float)
        if Q.shape != (dim, dim) or not (np.array_equal(Q, Q.T) or np.allclose(Q, Q.T)):
            raise ValueError(f"Q must be a symmetric {dim} x {dim} matrix")
        d = np.diag(Q)
        # a diagonal Q (lyapunov_weight_matrix's) has its diagonal for eigenvalues
        lq = float(d.min()) if np.count_nonzero(Q) == np.count_nonzero(d) else float(np.linalg.eigvalsh(Q)[0])
        if not lq > 0.0:  # (NaN too)
            raise ValueError(f"Q must be positive definite (lambda_min(Q) = {lq:.3g})")
    # Bartels-Stewart on the real Schur form of A^T (scipy.linalg.solve_continuous_lyapunov(A.T, -Q), step by step,
    # so P is the same to the bit), whose diagonal also gives the spectral abscissa: LAPACK standardises a complex
    # pair's 2 x 2 block to equal diagonal entries, the pair's real part.
    r, u = sla.schur(A.T, output="real")
    a = float(np.max(np.diag(r)))
    if a >= -1e-12 * max(1.0, float(np.linalg.norm(A))):
        raise ValueError(f"closed loop is not Hurwitz (spectral abscissa {a:.4g}): no Lyapunov matrix P exists")
    trsyl = sla.get_lapack_funcs("trsyl", (r, Q))
    y, scale, info = trsyl(r, r, u.T.dot((-Q).dot(u)), tranb="T")
    if info < 0:
        raise ValueError(f"LAPACK trsyl: illegal value in argument {-info}")
    y *= scale
    P = u.dot(y).dot(u.T)
    P = 0.5 * (P + P.T)
    ev = np.linalg.eigvalsh(P)
    if ev[0] <= 0.0:
        raise ValueError(f"Lyapunov solution is not positive definite (lambda_min(P) = {ev[0]:.3g})")
    return LyapunovCertificate(A=readonly(A), Q=readonly(Q), P=readonly(P), condition_number=float(ev[-1] / ev[0]),
                               lambda_min_Q=lq, BB=readonly(disturbance_input_matrix(model)))
