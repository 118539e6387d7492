"""O(n) accelerations of Prop. 1 by rod tensions: the production (compiled) path.

The cable is n point masses on rigid massless rods. With ``mu_0 = m`` (quadrotor) and ``mu_i = m_i``, rod i
joins body i-1 to body i along ``q_i`` and carries the tension ``T_i`` (``T_{n+1} = 0``):

    a_0 = (F_0 + T_1 q_1) / m,            F_0 = -f R e3 + m g e3 + Delta_x
    a_i = g e3 + (-T_i q_i + T_{i+1} q_{i+1}) / m_i.

Differentiating the rod constraint ``|x_i - x_{i-1}| = l_i`` twice gives ``q_i . (a_i - a_{i-1}) = -l_i |dq_i/dt|^2``,
which is a symmetric positive-definite *tridiagonal* system for the tensions (this module's docstring in
``docs/architecture.md`` writes it out):

    (1/m_i + 1/mu_{i-1}) T_i - (q_i.q_{i+1}/m_i) T_{i+1} - (q_{i-1}.q_i/m_{i-1}) T_{i-1}
        = l_i |dq_i/dt|^2 + delta_{i1} (g q_1.e3 - q_1.F_0/m).

It is solved by the Thomas algorithm in O(n); then ``ddq_i = (a_i - a_{i-1}) / l_i`` and
``domega_i = q_i x ddq_i`` (tangent, since ``q_i . domega_i = 0``). This is the same motion as ``eqn:ELwm``
(tests compare it with :mod:`cablequad.dynamics.reference` at random states), obtained without forming the
paper's dense (3n+3)-square matrix.

The attitude obeys ``eqn:Wdot``: ``J dOmega/dt + Omega x J Omega = M + Delta_R``.

All model parameters travel to compiled code as one flat array (:func:`pack_params`):
``[m, g, J (9), J^-1 (9), Delta_x (3), Delta_R (3), m_1..m_n, l_1..l_n]``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..params import Params
from ..state import LINKS_START, State

# Offsets into the packed parameter array.
P_MASS, P_G, P_J, P_JINV, P_DX, P_DR, P_LINKS = 0, 1, 2, 11, 20, 23, 26


def pack_params(params: Params) -> np.ndarray:
    """Flat float64 parameter array for compiled code (layout in the module docstring)."""
    J = np.asarray(params.inertia, dtype=float)
    return np.concatenate([
        [params.mass, params.gravity], J.ravel(), np.linalg.inv(J).ravel(),
        params.force_disturbance, params.moment_disturbance, params.link_masses, params.link_lengths,
    ]).astype(np.float64)


@njit(cache=True)
def accelerations_into(y, Fth, M, P, n, out):
    """Write ``[ddx (3), dOmega (3), domega_1..n (3n)]`` for flat state ``y`` into ``out``.

    ``Fth`` is the control force on the quadrotor in N, inertial frame: ``-f R e3`` for the full model
    (``eqn:xddot``), or the fictitious input ``u`` of the simplified model (``eqn:xddot_sim``). ``M`` is the body
    moment in N m. Only the tangent part of each ``omega_i`` enters (through ``dq_i/dt = omega_i x q_i``), so the
    field is defined off TS^2 as well.
    """
    accelerations_ws(y, Fth, M, P, n, out, np.empty(4 * n))


@njit(cache=True)
def accelerations_ws(y, Fth, M, P, n, out, ws):
    """:func:`accelerations_into` with a caller-provided workspace ``ws`` of at least ``4 n`` floats.

    Written in scalar arithmetic with no allocation: it is the innermost loop of every simulation.
    """
    m = P[P_MASS]
    g = P[P_G]
    lm0 = P_LINKS
    ll0 = P_LINKS + n
    qb = LINKS_START
    wb = LINKS_START + 3 * n
    # Force on the quadrotor other than the rod: F0 = Fth + m g e3 + Delta_x.
    F0x = Fth[0] + P[P_DX]
    F0y = Fth[1] + P[P_DX + 1]
    F0z = Fth[2] + P[P_DX + 2] + m * g
    # Tridiagonal system  d_i T_i - e_i T_{i+1} - e_{i-1} T_{i-1} = r_i  (workspace: d, e, r, then T).
    d = ws[0:n]
    e = ws[n:2 * n]
    r = ws[2 * n:3 * n]
    T = ws[3 * n:4 * n]
    for i in range(n):
        j = qb + 3 * i
        k = wb + 3 * i
        qx, qy, qz = y[j], y[j + 1], y[j + 2]
        wx, wy, wz = y[k], y[k + 1], y[k + 2]
        # |dq/dt|^2 = |omega x q|^2
        cx = wy * qz - wz * qy
        cy = wz * qx - wx * qz
        cz = wx * qy - wy * qx
        mu_prev = m if i == 0 else P[lm0 + i - 1]
        d[i] = 1.0 / P[lm0 + i] + 1.0 / mu_prev
        r[i] = P[ll0 + i] * (cx * cx + cy * cy + cz * cz)
        if i + 1 < n:
            e[i] = (qx * y[j + 3] + qy * y[j + 4] + qz * y[j + 5]) / P[lm0 + i]
        else:
            e[i] = 0.0
    r[0] += g * y[qb + 2] - (y[qb] * F0x + y[qb + 1] * F0y + y[qb + 2] * F0z) / m
    # Thomas algorithm (SPD tridiagonal: no pivoting needed). e is overwritten by the modified upper diagonal.
    denom = d[0]
    T[0] = r[0] / denom
    e_prev = e[0]
    e[0] = -e[0] / denom
    for i in range(1, n):
        denom = d[i] + e_prev * e[i - 1]
        T[i] = (r[i] + e_prev * T[i - 1]) / denom
        e_prev = e[i]
        e[i] = -e[i] / denom
    for i in range(n - 2, -1, -1):
        T[i] -= e[i] * T[i + 1]

    # Quadrotor acceleration a_0 = (F0 + T_1 q_1) / m, then each link: ddq_i = (a_i - a_{i-1}) / l_i.
    apx = (F0x + T[0] * y[qb]) / m
    apy = (F0y + T[0] * y[qb + 1]) / m
    apz = (F0z + T[0] * y[qb + 2]) / m
    out[0], out[1], out[2] = apx, apy, apz
    for i in range(n):
        j = qb + 3 * i
        inv_mi = 1.0 / P[lm0 + i]
        qx, qy, qz = y[j], y[j + 1], y[j + 2]
        aix = -T[i] * qx * inv_mi
        aiy = -T[i] * qy * inv_mi
        aiz = -T[i] * qz * inv_mi + g
        if i + 1 < n:
            aix += T[i + 1] * y[j + 3] * inv_mi
            aiy += T[i + 1] * y[j + 4] * inv_mi
            aiz += T[i + 1] * y[j + 5] * inv_mi
        inv_l = 1.0 / P[ll0 + i]
        ddx = (aix - apx) * inv_l
        ddy = (aiy - apy) * inv_l
        ddz = (aiz - apz) * inv_l
        # domega_i = q_i x ddq_i
        o = 6 + 3 * i
        out[o] = qy * ddz - qz * ddy
        out[o + 1] = qz * ddx - qx * ddz
        out[o + 2] = qx * ddy - qy * ddx
        apx, apy, apz = aix, aiy, aiz

    # Attitude, eqn:Wdot: J dOmega = M + Delta_R - Omega x J Omega.
    Ox, Oy, Oz = y[15], y[16], y[17]
    Jx = P[P_J] * Ox + P[P_J + 1] * Oy + P[P_J + 2] * Oz
    Jy = P[P_J + 3] * Ox + P[P_J + 4] * Oy + P[P_J + 5] * Oz
    Jz = P[P_J + 6] * Ox + P[P_J + 7] * Oy + P[P_J + 8] * Oz
    tx = M[0] + P[P_DR] - (Oy * Jz - Oz * Jy)
    ty = M[1] + P[P_DR + 1] - (Oz * Jx - Ox * Jz)
    tz = M[2] + P[P_DR + 2] - (Ox * Jy - Oy * Jx)
    for a in range(3):
        out[3 + a] = P[P_JINV + 3 * a] * tx + P[P_JINV + 3 * a + 1] * ty + P[P_JINV + 3 * a + 2] * tz


def thrust_force(f: float, R) -> np.ndarray:
    """Inertial thrust force ``-f R e3`` (N) of thrust magnitude ``f`` at attitude ``R``."""
    return -float(f) * np.asarray(R, dtype=float)[:, 2]


def accelerations(t: float, state: State, inputs, params: Params):
    """Accelerations at ``state`` under ``inputs = (f, M)``: returns ``(ddx (3,), dOmega (3,), domega (n, 3))``.

    Argument order ``(t, state, input, params)`` as everywhere in cablequad; ``t`` is unused (autonomous model).
    """
    f, M = inputs
    n = state.n
    out = np.empty(6 + 3 * n)
    accelerations_into(state.pack(), thrust_force(f, state.R), np.asarray(M, dtype=float), pack_params(params), n,
                       out)
    return out[0:3].copy(), out[3:6].copy(), out[6:].reshape(n, 3).copy()
