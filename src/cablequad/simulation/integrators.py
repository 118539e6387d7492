"""Fixed-step Lie-group Runge-Kutta (RKMK4) on R^6 x SO(3) x R^3 x (TS^2)^n, and a DOP853 reference.

RKMK4 (Munthe-Kaas) applies the classical RK4 tableau to the Lie-algebra coordinates of each manifold factor:
``R = R0 exp(hat(theta))`` with ``dtheta/dt = Jr(theta)^-1 Omega`` (``eqn:Rdot``) and
``q_i = exp(hat(phi_i)) q_i0`` with ``dphi_i/dt = Jl(phi_i)^-1 omega_i`` (``eqn:qidot``); the Euclidean factors
(``x, v, Omega, omega_i`` and the controller states) take the same tableau directly. Every stage point lies on
SO(3) x (S^2)^n, and the inputs are evaluated at every stage (or held, for a sampled controller).

The link velocities live in the tangent bundle: ``omega_i . q_i = 0``. The vector field depends only on the
tangent part of ``omega_i`` (``dq/dt = omega x q``) and ``domega_i`` is tangent, so ``q_i . omega_i`` is a first
integral of the field extended off TS^2; RK4 does not conserve that bilinear invariant exactly, and the step
ends with the orthogonal projection ``omega_i <- omega_i - (q_i . omega_i) q_i``, which moves the solution by
no more than the local error and keeps the order 4 (Hairer, Lubich & Wanner, GNI IV.4). ``q_i`` is then
renormalised and ``R`` given one polar Newton step: both only remove round-off.

The step also integrates the work ``W`` done on the system by the inputs and disturbances,
``dW/dt = (Fth + Delta_x) . v + (M + Delta_R) . Omega``, with the same tableau; ``E(t) - E(0) - W(t)`` then measures
the integrator's energy error whatever the inputs (``eqn:estef``).

Flat layouts: the state ``y`` as in :mod:`cablequad.model.state`; the algebra vector (increments and stage slopes)
``[x (3) | v (3) | theta (3) | Omega (3) | phi (3n) | omega (3n) | z (nz) | W (1)]``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..control.compiled import control_law
from ..control.kinds import DIAG_SIZE
from ..model.dynamics.fast import P_DR, P_DX, accelerations_ws
from ..model.geometry import _dexpinv_coefficient, _rodrigues_coefficients, reorthonormalize_flat
from ..model.state import LINKS_START


def algebra_size(n: int, nz: int) -> int:
    return 13 + 6 * n + nz


@njit(cache=True)
def retract(y0, z0, th, n, nz, ys, zs):
    """Stage point ``y0 (+) th``: translate the Euclidean parts, rotate R and every q_i by exponentials."""
    for k in range(6):
        ys[k] = y0[k] + th[k]
    # R = R0 exp(hat(theta)), exp by Rodrigues: E = I + a W + b W^2 (scalar arithmetic, no allocation)
    tx, ty, tz = th[6], th[7], th[8]
    sa, sb = _rodrigues_coefficients(tx * tx + ty * ty + tz * tz)
    e00 = 1.0 - sb * (ty * ty + tz * tz)
    e11 = 1.0 - sb * (tx * tx + tz * tz)
    e22 = 1.0 - sb * (tx * tx + ty * ty)
    e01 = -sa * tz + sb * tx * ty
    e10 = sa * tz + sb * tx * ty
    e02 = sa * ty + sb * tx * tz
    e20 = -sa * ty + sb * tx * tz
    e12 = -sa * tx + sb * ty * tz
    e21 = sa * tx + sb * ty * tz
    for a in range(3):
        r0, r1, r2 = y0[6 + 3 * a], y0[7 + 3 * a], y0[8 + 3 * a]
        ys[6 + 3 * a] = r0 * e00 + r1 * e10 + r2 * e20
        ys[7 + 3 * a] = r0 * e01 + r1 * e11 + r2 * e21
        ys[8 + 3 * a] = r0 * e02 + r1 * e12 + r2 * e22
    for k in range(3):
        ys[15 + k] = y0[15 + k] + th[9 + k]
    qb = LINKS_START
    wb = LINKS_START + 3 * n
    for i in range(n):
        a0 = 12 + 3 * i
        px, py, pz = th[a0], th[a0 + 1], th[a0 + 2]
        sa, sb = _rodrigues_coefficients(px * px + py * py + pz * pz)
        j = qb + 3 * i
        qx, qy, qz = y0[j], y0[j + 1], y0[j + 2]
        # exp(hat(phi)) q = q + a phi x q + b phi x (phi x q)
        cx = py * qz - pz * qy
        cy = pz * qx - px * qz
        cz = px * qy - py * qx
        ys[j] = qx + sa * cx + sb * (py * cz - pz * cy)
        ys[j + 1] = qy + sa * cy + sb * (pz * cx - px * cz)
        ys[j + 2] = qz + sa * cz + sb * (px * cy - py * cx)
        for k in range(3):
            ys[wb + 3 * i + k] = y0[wb + 3 * i + k] + th[12 + 3 * n + 3 * i + k]
    for k in range(nz):
        zs[k] = z0[k] + th[12 + 6 * n + k]


@njit(cache=True)
def algebra_field(th, ys, acc, n, nz, zdot, K):
    """Slope in algebra coordinates at the stage point ``ys`` reached by increment ``th``.

    ``acc`` holds ``[ddx, dOmega, domega_i]`` at ``ys``; ``zdot`` the controller-state derivative.
    """
    for k in range(3):
        K[k] = ys[3 + k]
        K[3 + k] = acc[k]
        K[9 + k] = acc[3 + k]
    # theta: Jr(theta)^-1 Omega = Omega + 1/2 theta x Omega + c theta x (theta x Omega)
    tx, ty, tz = th[6], th[7], th[8]
    Ox, Oy, Oz = ys[15], ys[16], ys[17]
    c = _dexpinv_coefficient(tx * tx + ty * ty + tz * tz)
    ux = ty * Oz - tz * Oy
    uy = tz * Ox - tx * Oz
    uz = tx * Oy - ty * Ox
    K[6] = Ox + 0.5 * ux + c * (ty * uz - tz * uy)
    K[7] = Oy + 0.5 * uy + c * (tz * ux - tx * uz)
    K[8] = Oz + 0.5 * uz + c * (tx * uy - ty * ux)
    wb = LINKS_START + 3 * n
    for i in range(n):
        a0 = 12 + 3 * i
        px, py, pz = th[a0], th[a0 + 1], th[a0 + 2]
        j = wb + 3 * i
        wx, wy, wz = ys[j], ys[j + 1], ys[j + 2]
        c = _dexpinv_coefficient(px * px + py * py + pz * pz)
        # phi: Jl(phi)^-1 omega = omega - 1/2 phi x omega + c phi x (phi x omega)
        ux = py * wz - pz * wy
        uy = pz * wx - px * wz
        uz = px * wy - py * wx
        K[a0] = wx - 0.5 * ux + c * (py * uz - pz * uy)
        K[a0 + 1] = wy - 0.5 * uy + c * (pz * ux - px * uz)
        K[a0 + 2] = wz - 0.5 * uz + c * (px * uy - py * ux)
        for k in range(3):
            K[12 + 3 * n + 3 * i + k] = acc[6 + 3 * i + k]
    for k in range(nz):
        K[12 + 6 * n + k] = zdot[k]


@njit(cache=True)
def input_power(y, Fth, M, P):
    """Power (W) of the control force, the moment and the disturbances at state ``y``."""
    p = 0.0
    for k in range(3):
        p += (Fth[k] + P[P_DX + k]) * y[3 + k] + (M[k] + P[P_DR + k]) * y[15 + k]
    return p


@njit(cache=True)
def project(y, n):
    """Remove round-off from R and |q_i|, and the normal component of omega_i (see the module docstring)."""
    reorthonormalize_flat(y, 6)
    qb = LINKS_START
    wb = LINKS_START + 3 * n
    for i in range(n):
        j = qb + 3 * i
        k = wb + 3 * i
        nq = np.sqrt(y[j] * y[j] + y[j + 1] * y[j + 1] + y[j + 2] * y[j + 2])
        qx, qy, qz = y[j] / nq, y[j + 1] / nq, y[j + 2] / nq
        y[j], y[j + 1], y[j + 2] = qx, qy, qz
        s = qx * y[k] + qy * y[k + 1] + qz * y[k + 2]
        y[k] -= s * qx
        y[k + 1] -= s * qy
        y[k + 2] -= s * qz


def make_workspace(n, nz, n_law):
    """Scratch arrays for :func:`rkmk4_step` (the last, ``n_law`` floats, the control law's), allocated once
    per run so that the step allocates nothing."""
    ny = LINKS_START + 6 * n
    na = 13 + 6 * n + nz
    return (np.empty(ny), np.empty(max(nz, 1)), np.empty(na), np.empty((4, na)), np.empty(6 + 3 * n),
            np.empty(max(nz, 1)), np.empty(3 * n), np.empty(3), np.empty(3), np.empty(DIAG_SIZE),
            np.empty(max(n_law, 1)))


@njit(cache=True)
def rkmk4_step(t, h, y, z, work, P, n, nz, kind, cp, hold, Fh, Mh, ws):
    """Advance ``(y, z, work[0])`` in place by one RKMK4 step of size ``h`` (s) from time ``t``.

    With ``hold`` the inputs ``(Fh, Mh)`` are held (zero-order hold) and ``z`` is left alone; otherwise the
    control law is evaluated at every stage and ``z`` integrated with the plant. Returns the control status
    (``0`` = ok); on a non-zero status ``y`` and ``z`` are unchanged.
    """
    ys, zs, th, K, acc, zdot, tws, Fth, M, diag, cws = ws
    c_stage = (0.0, 0.5, 0.5, 1.0)
    na = 13 + 6 * n + nz
    for s in range(4):
        if s == 0:
            for k in range(na):
                th[k] = 0.0
        else:
            for k in range(na):
                th[k] = c_stage[s] * h * K[s - 1, k]
        retract(y, z, th, n, nz, ys, zs)
        if hold:
            for k in range(3):
                Fth[k] = Fh[k]
                M[k] = Mh[k]
            for k in range(nz):
                zdot[k] = 0.0
        else:
            status, _ = control_law(kind, cp, t + c_stage[s] * h, ys, zs, P, n, zdot, Fth, M, diag, cws)
            if status != 0:
                return status
        accelerations_ws(ys, Fth, M, P, n, acc, tws)
        algebra_field(th, ys, acc, n, nz, zdot, K[s])
        K[s, na - 1] = input_power(ys, Fth, M, P)
    for k in range(na):
        th[k] = h / 6.0 * (K[0, k] + 2.0 * K[1, k] + 2.0 * K[2, k] + K[3, k])
    retract(y, z, th, n, nz, ys, zs)
    for k in range(y.shape[0]):
        y[k] = ys[k]
    for k in range(nz):
        z[k] = zs[k]
    work[0] += th[na - 1]
    project(y, n)
    return 0
