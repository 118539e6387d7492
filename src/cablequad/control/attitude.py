"""The attitude part shared by the geometric controllers (Sec. 4.1; Lee, Leok & McClamroch).

From an ideal thrust vector ``A`` (N, inertial frame; the thrust is ``-f R e3``, so ``b3c = -A / |A|``,
``eqn:b3c``) and a desired first body axis ``b1d``, the commanded attitude ``R_c`` and its exact angular velocity
and acceleration ``Omega_c = (R_c^T dR_c/dt)^v`` and ``dOmega_c/dt`` follow from ``dA/dt`` and ``d2A/dt2`` by
differentiating the normalisations in closed form (no finite differences). The tracking errors ``e_R``,
``e_Omega``, ``Psi`` and the moment of ``eqn:Mi`` are computed here too.

All functions are compiled; vectors are NumPy arrays of length 3, matrices 3x3.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..geometry import cross, dot3, hat, vee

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


@njit(cache=True)
def unit_derivatives(u, ud, udd):
    """``n = u / |u|`` and its first two time derivatives from those of ``u``."""
    nu = np.sqrt(dot3(u, u))
    r1 = 1.0 / nu
    uud = dot3(u, ud)
    n = u * r1
    nd = ud * r1 - u * (uud * r1 ** 3)
    ndd = (udd * r1 - 2.0 * ud * (uud * r1 ** 3) - u * ((dot3(ud, ud) + dot3(u, udd)) * r1 ** 3)
           + u * (3.0 * uud * uud * r1 ** 5))
    return n, nd, ndd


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
    Rc = np.eye(3)
    Wc = np.zeros(3)
    Wcd = np.zeros(3)
    if np.sqrt(dot3(A, A)) < MIN_THRUST_FRACTION * thrust_scale:
        return STATUS_THRUST_VANISHES, Rc, Wc, Wcd
    n3, n3d, n3dd = unit_derivatives(A, Ad, Add)
    b3, b3d, b3dd = -n3, -n3d, -n3dd
    c = cross(b3, b1d)
    if np.sqrt(dot3(c, c)) < MIN_HEADING_SINE:
        return STATUS_B1D_PARALLEL, Rc, Wc, Wcd
    b2, b2d, b2dd = unit_derivatives(c, cross(b3d, b1d), cross(b3dd, b1d))
    b1 = cross(b2, b3)
    b1d_ = cross(b2d, b3) + cross(b2, b3d)
    b1dd = cross(b2dd, b3) + 2.0 * cross(b2d, b3d) + cross(b2, b3dd)
    Rc = _columns(b1, b2, b3)
    Rcd = _columns(b1d_, b2d, b3d)
    Rcdd = _columns(b1dd, b2dd, b3dd)
    What = Rc.T @ Rcd
    Wc = vee(What)
    Wcd = vee(Rc.T @ Rcdd - What @ What)
    return 0, Rc, Wc, Wcd


@njit(cache=True)
def attitude_errors(R, Omega, Rc, Wc):
    """``(e_R, e_Omega, Psi)``: ``e_R = (R_c^T R - R^T R_c)^v / 2``, ``e_Omega = Omega - R^T R_c Omega_c``,
    ``Psi = tr(I - R_c^T R) / 2`` (Sec. 4.1 and the proof of Prop. 3)."""
    RcR = Rc.T @ R
    eR = 0.5 * vee(RcR - RcR.T)
    eW = Omega - R.T @ (Rc @ Wc)
    psi = 0.5 * (3.0 - (RcR[0, 0] + RcR[1, 1] + RcR[2, 2]))
    return eR, eW, psi


@njit(cache=True)
def attitude_moment(R, Omega, Rc, Wc, Wcd, J, kR, kW, kI, eI, eR, eW):
    """The moment of ``eqn:Mi``:
    ``M = -k_R e_R - k_Omega e_Omega - k_I e_I + Omega x J Omega - J (hat(Omega) R^T R_c Omega_c - R^T R_c dOmega_c)``.
    """
    RtRc = R.T @ Rc
    a = RtRc @ Wc
    return (-kR * eR - kW * eW - kI * eI + cross(Omega, J @ Omega)
            - J @ (hat(Omega) @ a - RtRc @ Wcd))


@njit(cache=True)
def stop_outward(value, rate, bound):
    """Anti-windup by conditional integration: no integration outward once ``|value| >= bound``."""
    if (value >= bound and rate > 0.0) or (value <= -bound and rate < 0.0):
        return 0.0
    return rate


@njit(cache=True)
def attitude_loop(A, Ad, Add, b1d, thrust_scale, R, Omega, J, kR, kW, kI, c2, z, zdot, io, use_i, antiwindup,
                  eI_max, psi_max, diag, M):
    """The attitude half of every geometric controller, from the ideal thrust ``A`` and its derivatives.

    Commanded attitude and its exact rates, errors, the moment of ``eqn:Mi`` into ``M`` and the attitude integral
    ``d e_I/dt = e_Omega + c2 e_R`` into ``zdot[io:io + 3]`` (``e_I = z[io:io + 3]``; bounded by ``eI_max`` with
    ``antiwindup``); fills the attitude diagnostics (``Psi, e_R, e_Omega, Omega_c, dOmega_c``). ``psi_max > 0``
    stops at ``Psi >= psi_max``. Returns the status (0 or a ``STATUS_*`` code).
    """
    status, Rc, Wc, Wcd = commanded_attitude(A, Ad, Add, b1d, thrust_scale)
    if status != 0:
        return status
    eR, eW, psi = attitude_errors(R, Omega, Rc, Wc)
    diag[0] = psi
    for k in range(3):
        diag[1 + k] = eR[k]
        diag[4 + k] = eW[k]
        diag[7 + k] = Wc[k]
        diag[10 + k] = Wcd[k]
    if psi_max > 0.0 and psi >= psi_max:
        return STATUS_PSI_BOUND
    eI = z[io:io + 3].copy() if use_i else np.zeros(3)
    Mv = attitude_moment(R, Omega, Rc, Wc, Wcd, J, kR, kW, kI if use_i else 0.0, eI, eR, eW)
    for k in range(3):
        M[k] = Mv[k]
        r = (eW[k] + c2 * eR[k]) if use_i else 0.0
        zdot[io + k] = stop_outward(z[io + k], r, eI_max) if antiwindup else r
    return 0
