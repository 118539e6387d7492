"""The paper's controllers for the quadrotor with a flexible cable (Secs. 3 and 4).

``Geometric`` (Sec. 4): the ideal thrust

    A = -K_x x - K_xd xdot - k_z sat_sigma(e_x) - M00 g e3                                       (eqn:A, sign fixed)

with the linear state ``x = [x - x_d; C^T xi_1; ...; C^T xi_n]``, ``xi_i = e3 x q_i`` (see below), the integral
``e_x = int (P BB)^T z1 dt`` (``eqn:exterm``), ``b3c = -A/|A|`` (``eqn:b3c``), ``R_c`` from ``b1d``, the thrust
``f = -A . R e3`` (``eqn:fi``) and the moment of ``eqn:Mi`` with ``e_I = int (e_Omega + c2 e_R) dt``
(``eqn:integralterm``). ``Omega_c`` and ``dOmega_c/dt`` are exact: ``dA/dt`` and ``d2A/dt2`` use the model's
accelerations at the current thrust and their time derivative (the jerk), evaluated by complex-step
differentiation of the compiled O(n) accelerations, which is forward-mode differentiation to round-off
(``Im f(y + i s dy) / s`` at ``s = 1e-30``), not a finite difference. ``derivative_model = "plant"`` (default)
takes the plant's own parameters, so ``Omega_c`` is the exact rate of ``R_c`` along the motion; ``"nominal"``
drops the disturbances, as a controller blind to ``Delta_x`` would, and then leaves a standing ``Omega_c`` at
rest (``docs/paper-notes.md``, item 14).

Integral terms: ``anti_windup`` (default) stops integrating ``e_x`` outward beyond ``sigma`` and ``e_I`` beyond
``integral_R_max``; defaults of ``k_z``, ``sigma`` and ``lyapunov_Q`` were chosen from evidence on the paper's
example (item 12 of the notes).

``LinearSimplified`` (Sec. 3): the same ``A`` applied directly as the fictitious force ``u`` on the simplified
model ``eqn:xddot_sim`` (attitude assumed instantaneous).

Departures from the printed paper (``docs/paper-notes.md``): the hover term enters ``A`` with a minus sign
(``e3`` points down); the link gains act through ``hat(e3) C`` (``linear.paper_gains(structure="consistent")``);
``K_z = [k_z I3, 0, ..., 0]`` so that the integral term of the Lyapunov function is path-independent (only the
first three components of ``e_x`` enter, and only those are integrated).

Link coordinates: ``xi_i = e3 x q_i`` (so ``C^T xi_i = (-q_iy, q_ix)``), equal to the exact chart coordinate of
``linear.chart_point`` to first order. It is a polynomial in ``q_i``, smooth on all of S^2 with simple exact
derivatives, whereas the appendix's ``arcsin`` form is undefined beyond 90 degrees (the paper's own initial cable
has a horizontal link) and singular at ``q_i = -e3``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np
from numba import njit

from ..dynamics.fast import accelerations_ws, pack_params
from ..errors import CablequadInputError
from ..state import LINKS_START
from .attitude import STATUS_MESSAGES, attitude_loop, stop_outward
from .base import CompiledController, ControllerConfig, register
from .kinds import GEOMETRIC, LINEAR_SIMPLIFIED

STATUS_LINK_UP = 12
GEOMETRIC_STATUS = {
    **STATUS_MESSAGES,
    STATUS_LINK_UP: "a link points up beyond max_link_angle (the linear link coordinates lose meaning there)",
}

# Scalars at the head of the parameter array; arrays follow at the offsets of _offsets(n).
(H_KZ, H_SIGMA, H_KR, H_KW, H_KI, H_C2, H_USE_EX, H_USE_EI, H_ANTIWINDUP, H_COS_LINK, H_PSI_MAX, H_THRUST,
 H_M00G) = range(13)
H_XD, H_B1D, H_J = 13, 16, 19
H_EI_MAX = 28
HEADER = 29
COMPLEX_STEP = 1e-30


@njit(cache=True)
def _offsets(n):
    N = 2 * n + 3
    o_kx = HEADER
    o_kxd = o_kx + 3 * N
    o_pb = o_kxd + 3 * N  # the first three rows of (P BB)^T: 3 x 2N
    o_p = o_pb + 3 * 2 * N  # the model behind dA/dt (pack_params layout)
    return N, o_kx, o_kxd, o_pb, o_p


@njit(cache=True)
def _link_coordinates(y, n, N, xs, xd):
    """``x`` and ``dx/dt`` of the linear state: ``[dx; C^T(e3 x q_i)]`` and ``[v; C^T(e3 x dq_i/dt)]``."""
    qb = LINKS_START
    wb = LINKS_START + 3 * n
    for i in range(n):
        qx, qy, qz = y[qb + 3 * i], y[qb + 3 * i + 1], y[qb + 3 * i + 2]
        wx, wy, wz = y[wb + 3 * i], y[wb + 3 * i + 1], y[wb + 3 * i + 2]
        # dq/dt = omega x q
        dqx = wy * qz - wz * qy
        dqy = wz * qx - wx * qz
        xs[3 + 2 * i] = -qy
        xs[4 + 2 * i] = qx
        xd[3 + 2 * i] = -dqy
        xd[4 + 2 * i] = dqx


@njit(cache=True)
def _mat3(M, off, N, v):
    """``M v`` for the 3 x N row-major block of ``M`` at ``off``."""
    out = np.zeros(3)
    for a in range(3):
        s = 0.0
        for b in range(N):
            s += M[off + a * N + b] * v[b]
        out[a] = s
    return out


@njit(cache=True)
def _rate_pb(cp, o_pb, N, xs, xd):
    """First three components of ``(P BB)^T z1`` with ``z1 = [x; xdot]``."""
    out = np.zeros(3)
    for a in range(3):
        s = 0.0
        base = o_pb + a * 2 * N
        for b in range(N):
            s += cp[base + b] * xs[b] + cp[base + N + b] * xd[b]
        out[a] = s
    return out


@njit(cache=True)
def geometric_law(cp, t, y, z, n, zdot, Fth, M, simplified, diag):
    """Evaluate the controller (layout of ``cp`` in :func:`_pack`); ``z = [e_x (3), e_I (3)]``.

    Writes ``Fth``, ``M``, ``zdot`` and ``diag``; returns ``(status, f)``.
    """
    N, o_kx, o_kxd, o_pb, o_p = _offsets(n)
    Pm = cp[o_p:]
    kz, sigma = cp[H_KZ], cp[H_SIGMA]
    use_ex, use_ei = cp[H_USE_EX] > 0.5, cp[H_USE_EI] > 0.5
    qb = LINKS_START
    wb = LINKS_START + 3 * n
    for i in range(n):
        if y[qb + 3 * i + 2] < cp[H_COS_LINK]:
            return STATUS_LINK_UP, 0.0

    # Linear state and its rate.
    xs = np.empty(N)
    xd = np.empty(N)
    for k in range(3):
        xs[k] = y[k] - cp[H_XD + k]
        xd[k] = y[3 + k]
    _link_coordinates(y, n, N, xs, xd)

    # Integral e_x (first three components) and its saturated value.
    rate = _rate_pb(cp, o_pb, N, xs, xd)
    s = np.zeros(3)
    inside = np.zeros(3)
    for k in range(3):
        ex = z[k]
        if use_ex:
            s[k] = min(sigma, max(-sigma, ex))
            inside[k] = 1.0 if -sigma < ex < sigma else 0.0
            # Anti-windup: stop integrating outward once sat is active (it has no effect beyond sigma).
            zdot[k] = stop_outward(ex, rate[k], sigma) if cp[H_ANTIWINDUP] > 0.5 else rate[k]
        else:
            zdot[k] = 0.0

    # Ideal thrust A (eqn:A with the hover term's sign fixed).
    A = -_mat3(cp, o_kx, N, xs) - _mat3(cp, o_kxd, N, xd) - kz * s
    A[2] -= cp[H_M00G]

    R = np.empty((3, 3))
    for a in range(3):
        for b in range(3):
            R[a, b] = y[6 + 3 * a + b]
    b3 = R[:, 2].copy()
    for k in range(3):
        diag[13 + k] = A[k]
    if simplified:
        for k in range(3):
            Fth[k] = A[k]
            M[k] = 0.0
        for k in range(3, 6):
            zdot[k] = 0.0
        return 0, np.sqrt(A[0] ** 2 + A[1] ** 2 + A[2] ** 2)
    f = -(A[0] * b3[0] + A[1] * b3[1] + A[2] * b3[2])
    for k in range(3):
        Fth[k] = -f * b3[k]

    # The model's accelerations at this thrust (``derivative_model``: the plant's, or the disturbance-free one).
    ws = np.empty(4 * n)
    acc = np.empty(6 + 3 * n)
    zero3 = np.zeros(3)
    accelerations_ws(y, Fth, zero3, Pm, n, acc, ws)
    xdd = np.empty(N)
    for k in range(3):
        xdd[k] = acc[k]
    qdd = np.empty((n, 3))
    for i in range(n):
        q = y[qb + 3 * i:qb + 3 * i + 3]
        w = y[wb + 3 * i:wb + 3 * i + 3]
        wd = acc[6 + 3 * i:9 + 3 * i]
        dq = np.cross(w, q)
        qdd[i] = np.cross(wd, q) + np.cross(w, dq)
        xdd[3 + 2 * i] = -qdd[i, 1]
        xdd[4 + 2 * i] = qdd[i, 0]
    sd = np.zeros(3)
    for k in range(3):
        sd[k] = inside[k] * zdot[k]
    Ad = -_mat3(cp, o_kx, N, xd) - _mat3(cp, o_kxd, N, xdd) - kz * sd

    # Jerk of the model: complex-step derivative of the accelerations along (dq/dt, domega/dt, dFth/dt).
    Om = y[15:18]
    b3d = R @ np.cross(Om, np.array([0.0, 0.0, 1.0]))  # d(R e3)/dt = R hat(Omega) e3
    fd = -(Ad[0] * b3[0] + Ad[1] * b3[1] + Ad[2] * b3[2]) - (A[0] * b3d[0] + A[1] * b3d[1] + A[2] * b3d[2])
    yc = y.astype(np.complex128)
    for i in range(n):
        q = y[qb + 3 * i:qb + 3 * i + 3]
        w = y[wb + 3 * i:wb + 3 * i + 3]
        dq = np.cross(w, q)
        for k in range(3):
            yc[qb + 3 * i + k] += 1j * COMPLEX_STEP * dq[k]
            yc[wb + 3 * i + k] += 1j * COMPLEX_STEP * acc[6 + 3 * i + k]
    Fc = np.empty(3, dtype=np.complex128)
    for k in range(3):
        Fc[k] = Fth[k] + 1j * COMPLEX_STEP * (-fd * b3[k] - f * b3d[k])
    accc = np.empty(6 + 3 * n, dtype=np.complex128)
    wsc = np.empty(4 * n, dtype=np.complex128)
    accelerations_ws(yc, Fc, zero3, Pm, n, accc, wsc)
    jerk = accc.imag / COMPLEX_STEP
    xddd = np.empty(N)
    for k in range(3):
        xddd[k] = jerk[k]
    for i in range(n):
        q = y[qb + 3 * i:qb + 3 * i + 3]
        w = y[wb + 3 * i:wb + 3 * i + 3]
        wd = acc[6 + 3 * i:9 + 3 * i]
        wdd = jerk[6 + 3 * i:9 + 3 * i]
        dq = np.cross(w, q)
        # d3q/dt3 = domega2 x q + 2 domega x dq + omega x d2q
        qddd = np.cross(wdd, q) + 2.0 * np.cross(wd, dq) + np.cross(w, qdd[i])
        xddd[3 + 2 * i] = -qddd[1]
        xddd[4 + 2 * i] = qddd[0]
    sdd = np.zeros(3)
    if use_ex:
        rate_d = _rate_pb(cp, o_pb, N, xd, xdd)
        for k in range(3):
            sdd[k] = inside[k] * rate_d[k]
    Add = -_mat3(cp, o_kx, N, xdd) - _mat3(cp, o_kxd, N, xddd) - kz * sdd

    J = cp[H_J:H_J + 9].reshape(3, 3).copy()
    status = attitude_loop(A, Ad, Add, cp[H_B1D:H_B1D + 3], cp[H_THRUST], R, Om, J, cp[H_KR], cp[H_KW], cp[H_KI],
                           cp[H_C2], z, zdot, 3, use_ei, cp[H_ANTIWINDUP] > 0.5, cp[H_EI_MAX], cp[H_PSI_MAX], diag, M)
    return status, f


# ------------------------------------------------------------------------------------------------------------
# Configuration
# ------------------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Geometric(ControllerConfig):
    """The full geometric controller of Sec. 4 (gains in SI units; defaults are the paper's Sec. 5 values).

    ``gains``: ``"paper"`` uses ``k_x, k_v, k_q, k_omega`` in ``gain_structure`` (``"consistent"``: the link gains
    act through ``hat(e3) C``, Hurwitz with the paper's numbers; ``"printed"``: the literal ``C``, unstable, kept
    to reproduce the finding); ``"lqr"`` replaces them by LQR gains on the linear model with Bryson weights
    (``lqr_position`` m, ``lqr_link_angle`` rad, ``lqr_velocity`` m/s, ``lqr_link_rate`` rad/s, ``lqr_force`` N;
    see ``linear.bryson_weights``), and then the attitude gains default to a loop 4x faster than the position
    loop (see :func:`default_attitude_gains`).
    """

    kind: ClassVar[str] = "geometric"
    position_desired: np.ndarray = field(default_factory=lambda: np.zeros(3))  # m
    b1_desired: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0]))
    gains: str = "paper"  # "paper" or "lqr"
    gain_structure: str = "consistent"  # "consistent" or "printed"
    k_x: float = 12.8  # N/m
    k_v: float = 4.22  # N s/m
    k_q: tuple = (11.01, 6.67, 1.97, 0.41, 0.069)  # N per rad, one per link
    k_omega: tuple = (0.93, 0.24, 0.032, 0.030, 0.025)  # N s per rad
    k_R: float | None = 0.65  # N m/rad
    k_Omega: float | None = 0.11  # N m s/rad
    k_I: float = 1.5  # N m/(rad s)
    c_2: float = 0.7  # 1/s
    k_z: float = 0.2  # N per unit of e_x (the integral term's gain)
    sigma: float = 0.3  # saturation level of sat_sigma(e_x); k_z sigma (N) bounds the compensable |Delta_x|_inf
    # Q of A^T P + P A = -Q as diagonal block weights on z1 = [dx, link angles, dx rate, link rates]
    lyapunov_Q: tuple = (1000.0, 1.0, 1.0, 1.0)
    integral: bool = True  # both integral terms (e_x and e_I)
    anti_windup: bool = True  # stop integrating e_x outward beyond sigma, and e_I beyond integral_R_max
    integral_R_max: float = 0.1  # rad s, bound on |e_I| components with anti-windup (k_I e_I <= 0.15 N m)
    max_link_angle: float = 170.0  # deg from e3; beyond it the run stops (links pointing up)
    psi_max: float | None = None  # bound psi_1 on Psi (domain D1); None: no bound
    rate: float | None = None  # Hz, zero-order-hold rate; None: evaluated at every integrator stage
    derivative_model: str = "plant"  # accelerations behind dA/dt, d2A/dt2: "plant" or "nominal" (no disturbances)
    lqr_position: float = 0.1
    lqr_link_angle: float = 0.1
    lqr_velocity: float = 0.5
    lqr_link_rate: float = 1.0
    lqr_force: float | None = None


@dataclass(frozen=True)
class LinearSimplified(Geometric):
    """Sec. 3: the fictitious force ``u = A`` acts on the quadrotor directly (attitude assumed instantaneous).

    The attitude dynamics are not part of this model: the moment is zero and ``Delta_R`` is not applied.
    """

    kind: ClassVar[str] = "linear_simplified"


def default_attitude_gains(params, Kx, ratio: float = 4.0, damping: float = 0.9):
    """``(k_R, k_Omega)`` giving an attitude loop ``ratio`` times faster than the position loop.

    Position loop natural frequency ``w_x = sqrt(K_x[0, 0] / M00)``; attitude ``w_R = ratio w_x`` with
    ``k_R = lambda_max(J) w_R^2`` and ``k_Omega = 2 damping lambda_max(J) w_R``. (The paper's gains have
    ``w_R / w_x = 3.0`` and damping 0.9.)
    """
    wx = np.sqrt(Kx[0, 0] / params.M00)
    lam = float(np.linalg.eigvalsh(params.inertia)[-1])
    wR = ratio * wx
    return lam * wR ** 2, 2.0 * damping * lam * wR


def translational_gains(config: Geometric, params):
    """``(Kx, Kxd)`` for ``config`` (paper structure or LQR)."""
    from .. import linear

    if config.gains == "lqr":
        Q, R = linear.bryson_weights(params, position=config.lqr_position, link_angle=config.lqr_link_angle,
                                     velocity=config.lqr_velocity, link_rate=config.lqr_link_rate,
                                     force=config.lqr_force)
        return linear.lqr_gains(params, Q, R)
    return linear.paper_gains(params, config.k_x, config.k_v, config.k_q, config.k_omega,
                              structure=config.gain_structure)


def attitude_gains(config: Geometric, params, Kx):
    """``(k_R, k_Omega)``: as configured, or :func:`default_attitude_gains` where left as None."""
    kR0, kW0 = default_attitude_gains(params, Kx)
    return (kR0 if config.k_R is None else config.k_R), (kW0 if config.k_Omega is None else config.k_Omega)


def lyapunov_weight_matrix(weights, n: int) -> np.ndarray:
    """``Q = diag(w_x I3, w_q I_2n, w_v I3, w_w I_2n)`` from the four block weights."""
    wx, wq, wv, ww = (float(w) for w in weights)
    return np.diag(np.concatenate([np.full(3, wx), np.full(2 * n, wq), np.full(3, wv), np.full(2 * n, ww)]))


def _pack(config: Geometric, params, simplified: bool):
    from .. import linear

    n = params.n
    Kx, Kxd = translational_gains(config, params)
    if config.integral:
        model = linear.linearize(params)
        try:
            cert = linear.lyapunov(model, Kx, Kxd, Q=lyapunov_weight_matrix(config.lyapunov_Q, n))
        except ValueError as exc:
            raise CablequadInputError(f"scenario.controller.integral: the integral term e_x needs the Lyapunov "
                                      f"matrix P of a Hurwitz closed loop, but {exc}; set integral = false to "
                                      f"simulate these gains") from None
        PBt = cert.PB.T[:3]  # (P BB)^T, first three rows (K_z = [k_z I3, 0])
    else:
        PBt = np.zeros((3, 2 * (2 * n + 3)))
    kR, kW = attitude_gains(config, params, Kx)
    if config.derivative_model == "plant":
        model_params = params
    elif config.derivative_model == "nominal":
        model_params = params.with_(force_disturbance=np.zeros(3), moment_disturbance=np.zeros(3))
    else:
        raise ValueError(f"derivative_model must be 'plant' or 'nominal', not {config.derivative_model!r}")
    head = np.zeros(HEADER)
    head[H_KZ], head[H_SIGMA], head[H_KR], head[H_KW], head[H_KI], head[H_C2] = (
        config.k_z, config.sigma, kR, kW, config.k_I, config.c_2)
    head[H_USE_EX] = head[H_USE_EI] = 1.0 if config.integral else 0.0
    head[H_ANTIWINDUP] = 1.0 if config.anti_windup else 0.0
    head[H_COS_LINK] = np.cos(np.radians(config.max_link_angle))
    head[H_PSI_MAX] = config.psi_max if config.psi_max is not None else -1.0
    head[H_THRUST] = head[H_M00G] = params.M00 * params.gravity
    head[H_XD:H_XD + 3] = config.position_desired
    head[H_B1D:H_B1D + 3] = np.asarray(config.b1_desired, float) / np.linalg.norm(config.b1_desired)
    head[H_J:H_J + 9] = params.inertia.ravel()
    head[H_EI_MAX] = config.integral_R_max
    cp = np.concatenate([head, Kx.ravel(), Kxd.ravel(), PBt.ravel(), pack_params(model_params)])
    return CompiledController(kind=LINEAR_SIMPLIFIED if simplified else GEOMETRIC, cp=cp, z0=np.zeros(6),
                              rate_hz=config.rate, simplified=simplified, status_messages=GEOMETRIC_STATUS)


@register("geometric")
def compile_geometric(config, params) -> CompiledController:
    return _pack(config, params, simplified=False)


@register("linear_simplified")
def compile_linear_simplified(config, params) -> CompiledController:
    return _pack(config, params, simplified=True)
