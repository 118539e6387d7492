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

from ..geometry import cross, dot3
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
    m = P[P_MASS]
    g = P[P_G]
    lm = P[P_LINKS:P_LINKS + n]
    ll = P[P_LINKS + n:P_LINKS + 2 * n]
    # Force on the quadrotor other than the rod: F0 = Fth + m g e3 + Delta_x.
    F0 = np.empty(3)
    for k in range(3):
        F0[k] = Fth[k] + P[P_DX + k]
    F0[2] += m * g

    qb = LINKS_START
    wb = LINKS_START + 3 * n
    # Tridiagonal system: diag d, off-diagonal e_i couples T_i and T_{i+1}; right-hand side r.
    d = np.empty(n)
    e = np.empty(n)
    r = np.empty(n)
    for i in range(n):
        q = y[qb + 3 * i:qb + 3 * i + 3]
        w = y[wb + 3 * i:wb + 3 * i + 3]
        qd = cross(w, q)
        mu_prev = m if i == 0 else lm[i - 1]
        d[i] = 1.0 / lm[i] + 1.0 / mu_prev
        r[i] = ll[i] * dot3(qd, qd)
        if i + 1 < n:
            e[i] = dot3(q, y[qb + 3 * i + 3:qb + 3 * i + 6]) / lm[i]
        else:
            e[i] = 0.0
    q1 = y[qb:qb + 3]
    r[0] += g * q1[2] - dot3(q1, F0) / m
    # Thomas algorithm for  d_i T_i - e_i T_{i+1} - e_{i-1} T_{i-1} = r_i  (SPD, no pivoting needed).
    cp = np.empty(n)
    T = np.empty(n)
    denom = d[0]
    cp[0] = -e[0] / denom
    T[0] = r[0] / denom
    for i in range(1, n):
        denom = d[i] + e[i - 1] * cp[i - 1]
        cp[i] = -e[i] / denom
        T[i] = (r[i] + e[i - 1] * T[i - 1]) / denom
    for i in range(n - 2, -1, -1):
        T[i] -= cp[i] * T[i + 1]

    # Quadrotor acceleration a_0, then each link's relative acceleration.
    a_prev = np.empty(3)
    for k in range(3):
        a_prev[k] = (F0[k] + T[0] * q1[k]) / m
        out[k] = a_prev[k]
    a_i = np.empty(3)
    for i in range(n):
        q = y[qb + 3 * i:qb + 3 * i + 3]
        for k in range(3):
            a_i[k] = -T[i] * q[k] / lm[i]
            if i + 1 < n:
                a_i[k] += T[i + 1] * y[qb + 3 * i + 3 + k] / lm[i]
        a_i[2] += g
        ddq = (a_i - a_prev) / ll[i]
        wd = cross(q, ddq)
        for k in range(3):
            out[6 + 3 * i + k] = wd[k]
            a_prev[k] = a_i[k]

    # Attitude, eqn:Wdot.
    Om = y[15:18]
    JOm = np.empty(3)
    for a in range(3):
        JOm[a] = P[P_J + 3 * a] * Om[0] + P[P_J + 3 * a + 1] * Om[1] + P[P_J + 3 * a + 2] * Om[2]
    tau = cross(JOm, Om)  # -Omega x J Omega
    for a in range(3):
        tau[a] += M[a] + P[P_DR + a]
    for a in range(3):
        out[3 + a] = P[P_JINV + 3 * a] * tau[0] + P[P_JINV + 3 * a + 1] * tau[1] + P[P_JINV + 3 * a + 2] * tau[2]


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
