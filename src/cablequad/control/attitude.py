"""The attitude part shared by the geometric controllers (Sec. 4.1; Lee, Leok & McClamroch).

From an ideal thrust vector ``A`` (N, inertial frame; the thrust is ``-f R e3``, so ``b3c = -A / |A|``,
``eqn:b3c``) and a desired first body axis ``b1d``, the commanded attitude ``R_c`` and its exact angular velocity
and acceleration ``Omega_c = (R_c^T dR_c/dt)^v`` and ``dOmega_c/dt`` follow from ``dA/dt`` and ``d2A/dt2`` by
differentiating the normalisations in closed form (no finite differences). The tracking errors ``e_R``,
``e_Omega``, ``Psi`` and the moment of ``eqn:Mi`` are computed here too.

All functions are compiled. :func:`commanded_attitude` takes NumPy arrays (for tests and callers outside the hot
path); :func:`attitude_loop` and the ``_*_s`` kernels work on tuples of floats and allocate nothing. The kernels
without a branch of their own (``_unit_s``, ``_vee_skew``, ``_thrust_axis_s``, ``_axes_s``, ``_errors_s``,
``_moment_s``, ``stop_outward``) are inlined into their callers, so that the structure-of-arrays law
(:mod:`cablequad.control._soa_geometric`) runs the same operations in lane loops the compiler vectorises, with the
statuses as selects.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..model.geometry import cross3, dot3
from ..model.state import OMEGA_AT, R_AT, vec3
from ..simulation.kinds import DIAG_DOMEGA_C, DIAG_E_OMEGA, DIAG_E_R, DIAG_OMEGA_C, DIAG_PSI

STATUS_THRUST_VANISHES = 10  # |A| -> 0: no thrust direction to align with
STATUS_B1D_PARALLEL = 11  # b1d parallel to b3c: the heading is undefined
STATUS_PSI_BOUND = 13  # Psi reached the bound psi_1 of the domain D1

# Below these the normalisations are singular (relative to M00 g for A; |b3c x b1d| is a sine).
MIN_THRUST_FRACTION = 1e-6
MIN_HEADING_SINE = 1e-6

STATUS_MESSAGES = {
    STATUS_THRUST_VANISHES: "the ideal thrust vanishes (|A| -> 0)",
    STATUS_B1D_PARALLEL: "b1_desired is parallel to the commanded thrust axis b3c",
    STATUS_PSI_BOUND: "the attitude error Psi reached the bound psi_max of the domain D1",
}


# Scalar kernels: 3-vectors are tuples of floats, so the hot path allocates nothing.
@njit(inline="always")
def _unit_s(u, ud, udd):
    """``n = u / |u|`` and its first two time derivatives from those of ``u`` (tuples)."""
    nu = np.sqrt(dot3(u, u))
    r1 = 1.0 / nu
    uud = dot3(u, ud)
    c1 = uud * r1 ** 3
    c2 = (dot3(ud, ud) + dot3(u, udd)) * r1 ** 3
    c3 = 3.0 * uud * uud * r1 ** 5
    n = (u[0] * r1, u[1] * r1, u[2] * r1)
    nd = (ud[0] * r1 - u[0] * c1, ud[1] * r1 - u[1] * c1, ud[2] * r1 - u[2] * c1)
    ndd = (udd[0] * r1 - 2.0 * ud[0] * c1 - u[0] * c2 + u[0] * c3,
           udd[1] * r1 - 2.0 * ud[1] * c1 - u[1] * c2 + u[1] * c3,
           udd[2] * r1 - 2.0 * ud[2] * c1 - u[2] * c2 + u[2] * c3)
    return n, nd, ndd


@njit(inline="always")
def _vee_skew(a0, a1, a2, b0, b1, b2):
    """``vee`` of the 3x3 matrix ``X[i, j] = a_i . b_j`` (its skew part)."""
    return (0.5 * (dot3(a2, b1) - dot3(a1, b2)), 0.5 * (dot3(a0, b2) - dot3(a2, b0)),
            0.5 * (dot3(a1, b0) - dot3(a0, b1)))


@njit(cache=True)
def _commanded_s(A, Ad, Add, b1d, thrust_scale):
    """:func:`commanded_attitude` on tuples: ``(status, b1, b2, b3, Omega_c, dOmega_c)`` (``R_c = [b1 b2 b3]``)."""
    z3 = (0.0, 0.0, 0.0)
    if np.sqrt(dot3(A, A)) < MIN_THRUST_FRACTION * thrust_scale:
        return STATUS_THRUST_VANISHES, (1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0), z3, z3
    b3, b3d, b3dd = _thrust_axis_s(A, Ad, Add)
    c = cross3(b3, b1d)
    if np.sqrt(dot3(c, c)) < MIN_HEADING_SINE:
        return STATUS_B1D_PARALLEL, (1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0), z3, z3
    b1, b2, b3, Wc, Wcd = _axes_s(b3, b3d, b3dd, b1d, c)
    return 0, b1, b2, b3, Wc, Wcd


@njit(inline="always")
def _thrust_axis_s(A, Ad, Add):
    """``b3c = -A / |A|`` and its two time derivatives (``eqn:b3c``)."""
    n3, n3d, n3dd = _unit_s(A, Ad, Add)
    return (-n3[0], -n3[1], -n3[2]), (-n3d[0], -n3d[1], -n3d[2]), (-n3dd[0], -n3dd[1], -n3dd[2])


@njit(inline="always")
def _axes_s(b3, b3d, b3dd, b1d, c):
    """``(b1, b2, b3, Omega_c, dOmega_c)`` of :func:`_commanded_s` past its two checks, from ``b3c`` and its
    rates and ``c = b3c x b1d``."""
    b2, b2d, b2dd = _unit_s(c, cross3(b3d, b1d), cross3(b3dd, b1d))
    b1 = cross3(b2, b3)
    u1, u2 = cross3(b2d, b3), cross3(b2, b3d)
    b1d_ = (u1[0] + u2[0], u1[1] + u2[1], u1[2] + u2[2])
    v1, v2, v3 = cross3(b2dd, b3), cross3(b2d, b3d), cross3(b2, b3dd)
    b1dd = (v1[0] + 2.0 * v2[0] + v3[0], v1[1] + 2.0 * v2[1] + v3[1], v1[2] + 2.0 * v2[2] + v3[2])
    # What = R_c^T dR_c/dt, entries b_i . db_j/dt; Omega_c = vee(What), dOmega_c = vee(R_c^T d2R_c - What^2).
    Wc = _vee_skew(b1, b2, b3, b1d_, b2d, b3d)
    W00, W01, W02 = dot3(b1, b1d_), dot3(b1, b2d), dot3(b1, b3d)
    W10, W11, W12 = dot3(b2, b1d_), dot3(b2, b2d), dot3(b2, b3d)
    W20, W21, W22 = dot3(b3, b1d_), dot3(b3, b2d), dot3(b3, b3d)
    S = _vee_skew(b1, b2, b3, b1dd, b2dd, b3dd)
    # vee(What^2): (What^2)[i, j] = sum_k W[i, k] W[k, j]
    q21 = W20 * W01 + W21 * W11 + W22 * W21
    q12 = W10 * W02 + W11 * W12 + W12 * W22
    q02 = W00 * W02 + W01 * W12 + W02 * W22
    q20 = W20 * W00 + W21 * W10 + W22 * W20
    q10 = W10 * W00 + W11 * W10 + W12 * W20
    q01 = W00 * W01 + W01 * W11 + W02 * W21
    Wcd = (S[0] - 0.5 * (q21 - q12), S[1] - 0.5 * (q02 - q20), S[2] - 0.5 * (q10 - q01))
    return b1, b2, b3, Wc, Wcd


@njit(cache=True)
def _columns(c1, c2, c3):
    R = np.empty((3, 3))
    for k in range(3):
        R[k, 0] = c1[k]
        R[k, 1] = c2[k]
        R[k, 2] = c3[k]
    return R


@njit(cache=True)
def commanded_attitude(A, Ad, Add, b1d, thrust_scale):
    """``(status, R_c, Omega_c, dOmega_c)`` for ideal thrust ``A`` with derivatives ``Ad``, ``Add``; ``b1d`` fixed.

    ``R_c = [b2c x b3c, b2c, b3c]`` with ``b3c = -A/|A|`` and ``b2c = b3c x b1d / |b3c x b1d|`` (the paper's
    ``R_c`` of Sec. 4.1, whose first column ``-hat(b3c)^2 b1d / |.|`` equals ``b2c x b3c``). ``thrust_scale`` (N)
    sets the threshold below which ``|A|`` counts as vanished.
    """
    status, b1, b2, b3, Wc, Wcd = _commanded_s(vec3(A, 0), vec3(Ad, 0), vec3(Add, 0), vec3(b1d, 0), thrust_scale)
    return status, _columns(b1, b2, b3), np.array(Wc), np.array(Wcd)


@njit(inline="always")
def _errors_s(R, Om, b1, b2, b3, Wc):
    """``(e_R, e_Omega, Psi, R^T R_c Omega_c)`` on tuples; ``R`` is a 9-tuple (row-major)."""
    r0 = (R[0], R[3], R[6])  # columns of R
    r1 = (R[1], R[4], R[7])
    r2 = (R[2], R[5], R[8])
    # X = R_c^T R, X[i, j] = b_i . r_j; e_R = vee(X - X^T) / 2
    eR = (0.5 * (dot3(b3, r1) - dot3(b2, r2)), 0.5 * (dot3(b1, r2) - dot3(b3, r0)),
          0.5 * (dot3(b2, r0) - dot3(b1, r1)))
    psi = 0.5 * (3.0 - (dot3(b1, r0) + dot3(b2, r1) + dot3(b3, r2)))
    a = (b1[0] * Wc[0] + b2[0] * Wc[1] + b3[0] * Wc[2], b1[1] * Wc[0] + b2[1] * Wc[1] + b3[1] * Wc[2],
         b1[2] * Wc[0] + b2[2] * Wc[1] + b3[2] * Wc[2])  # R_c Omega_c
    ab = (dot3(r0, a), dot3(r1, a), dot3(r2, a))  # R^T R_c Omega_c
    eW = (Om[0] - ab[0], Om[1] - ab[1], Om[2] - ab[2])
    return eR, eW, psi, ab


@njit(inline="always")
def _moment_s(R, Om, b1, b2, b3, ab, Wcd, J, kR, kW, kI, eI, eR, eW):
    """The moment of ``eqn:Mi`` on tuples (``ab = R^T R_c Omega_c``; ``J`` a 9-tuple, row-major)."""
    r0 = (R[0], R[3], R[6])
    r1 = (R[1], R[4], R[7])
    r2 = (R[2], R[5], R[8])
    c = (b1[0] * Wcd[0] + b2[0] * Wcd[1] + b3[0] * Wcd[2], b1[1] * Wcd[0] + b2[1] * Wcd[1] + b3[1] * Wcd[2],
         b1[2] * Wcd[0] + b2[2] * Wcd[1] + b3[2] * Wcd[2])  # R_c dOmega_c
    cb = (dot3(r0, c), dot3(r1, c), dot3(r2, c))
    JO = (J[0] * Om[0] + J[1] * Om[1] + J[2] * Om[2], J[3] * Om[0] + J[4] * Om[1] + J[5] * Om[2],
          J[6] * Om[0] + J[7] * Om[1] + J[8] * Om[2])
    g = cross3(Om, JO)
    h = cross3(Om, ab)
    u = (h[0] - cb[0], h[1] - cb[1], h[2] - cb[2])
    Ju = (J[0] * u[0] + J[1] * u[1] + J[2] * u[2], J[3] * u[0] + J[4] * u[1] + J[5] * u[2],
          J[6] * u[0] + J[7] * u[1] + J[8] * u[2])
    return (-kR * eR[0] - kW * eW[0] - kI * eI[0] + g[0] - Ju[0],
            -kR * eR[1] - kW * eW[1] - kI * eI[1] + g[1] - Ju[1],
            -kR * eR[2] - kW * eW[2] - kI * eI[2] + g[2] - Ju[2])


@njit(inline="always")
def stop_outward(value, rate, bound):
    """Anti-windup by conditional integration: no integration outward once ``|value| >= bound``."""
    if (value >= bound and rate > 0.0) or (value <= -bound and rate < 0.0):
        return 0.0
    return rate


@njit(cache=True)
def attitude_loop(A, Ad, Add, b1d, thrust_scale, y, J, kR, kW, kI, c2, z, zdot, io, use_i, antiwindup,
                  eI_max, psi_max, diag, M):
    """The attitude half of every geometric controller, from the ideal thrust ``A`` and its derivatives.

    Vectors are tuples of floats (``J`` a row-major 9-tuple); ``R`` and ``Omega`` are read from the flat state
    ``y`` (layout of :mod:`cablequad.model.state`). Commanded attitude and its exact rates, errors, the moment of
    ``eqn:Mi`` into ``M`` and the attitude integral ``d e_I/dt = e_Omega + c2 e_R`` into ``zdot[io:io + 3]``
    (``e_I = z[io:io + 3]``; bounded by ``eI_max`` with ``antiwindup``); fills the attitude diagnostics
    (``Psi, e_R, e_Omega, Omega_c, dOmega_c``). ``psi_max > 0`` stops at ``Psi >= psi_max``. Returns the status
    (0 or a ``STATUS_*`` code).
    """
    status, b1, b2, b3, Wc, Wcd = _commanded_s(A, Ad, Add, b1d, thrust_scale)
    if status != 0:
        return status
    R = (y[R_AT], y[R_AT + 1], y[R_AT + 2], y[R_AT + 3], y[R_AT + 4], y[R_AT + 5], y[R_AT + 6], y[R_AT + 7],
         y[R_AT + 8])
    Om = vec3(y, OMEGA_AT)
    eR, eW, psi, ab = _errors_s(R, Om, b1, b2, b3, Wc)
    diag[DIAG_PSI] = psi
    for k in range(3):
        diag[DIAG_E_R + k] = eR[k]
        diag[DIAG_E_OMEGA + k] = eW[k]
        diag[DIAG_OMEGA_C + k] = Wc[k]
        diag[DIAG_DOMEGA_C + k] = Wcd[k]
    if psi_max > 0.0 and psi >= psi_max:
        return STATUS_PSI_BOUND
    eI = (z[io], z[io + 1], z[io + 2]) if use_i else (0.0, 0.0, 0.0)
    Mv = _moment_s(R, Om, b1, b2, b3, ab, Wcd, J, kR, kW, kI if use_i else 0.0, eI, eR, eW)
    for k in range(3):
        M[k] = Mv[k]
        r = (eW[k] + c2 * eR[k]) if use_i else 0.0
        zdot[io + k] = stop_outward(z[io + k], r, eI_max) if antiwindup else r
    return 0
