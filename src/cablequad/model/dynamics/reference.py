"""Dense reference evaluation of Prop. 1: the paper's coupled rows ``eqn:ELwm`` solved as one linear system.

Kept readable rather than fast (NumPy, O(n^3)); it is the referee for :mod:`cablequad.model.dynamics.fast`.
"""

from __future__ import annotations

import numpy as np

from ..geometry import hat
from ..params import Params
from ..state import State
from ..wind import drag_forces


def system_matrix(state: State, params: Params) -> np.ndarray:
    """Left-hand matrix of ``eqn:ELwm`` acting on ``[ddx; domega_1; ...; domega_n]``.

    Parameters
    ----------
    state : State
        Supplies the link directions ``q_i`` (unit vectors, inertial frame).
    params : Params
        Supplies the inertia coefficients ``M00``, ``M0i``, ``Mij`` (kg, ``eqn:Mij``).

    Returns
    -------
    ndarray, shape (3n+3, 3n+3)
        The dense matrix (kg, kg m).
    """
    n = params.n
    M0, Mij, M00 = params.M0, params.Mlinks, params.M00
    qh = [hat(q) for q in state.q]
    A = np.zeros((3 + 3 * n, 3 + 3 * n))
    A[0:3, 0:3] = M00 * np.eye(3)
    for j in range(n):
        A[0:3, 3 + 3 * j:6 + 3 * j] = -M0[j] * qh[j]
    for i in range(n):
        r = slice(3 + 3 * i, 6 + 3 * i)
        A[r, 0:3] = M0[i] * qh[i]
        for j in range(n):
            c = slice(3 + 3 * j, 6 + 3 * j)
            A[r, c] = Mij[i, i] * np.eye(3) if i == j else -Mij[i, j] * qh[i] @ qh[j]
    return A


def accelerations_dense(t: float, state: State, inputs, params: Params, wind=None):
    """Accelerations ``(ddx, dOmega, domega)`` from ``eqn:ELwm`` and ``eqn:Wdot`` by a dense solve (the reference).

    ``omega_i`` is first projected onto the tangent plane of ``q_i`` (the model's domain is ``omega_i . q_i = 0``).
    Drag enters as generalized forces: the virtual work ``F_0 . delta x + sum_i F_i . delta x_i`` with
    ``delta x_i = delta x + sum_{j<=i} l_j delta q_j`` adds ``F_0 + sum_i F_i`` to the row of ``x`` and
    ``l_i q_i x sum_{a>=i} F_a`` to the row of ``omega_i`` (as gravity's ``sum_{a>=i} m_a g l_i q_i x e3``).

    Parameters
    ----------
    t : float
        Time (s); the model is autonomous and ignores it.
    state : State
        Where to evaluate (SI units, inertial frame e3 down, ``Omega`` in the body frame).
    inputs : tuple
        ``(f, M)``: thrust (N) and body moment (N m).
    params : Params
        The model, disturbances and drag included.
    wind : array_like, shape (3,), optional
        The wind at ``t`` (m/s, inertial, uniform); default ``params.wind.mean``.

    Returns
    -------
    tuple of ndarray
        ``ddx`` (3,) m/s^2, ``dOmega`` (3,) rad/s^2 body frame, ``domega`` (n, 3) rad/s^2.
    """
    f, M = inputs
    n = params.n
    g, e3 = params.gravity, np.array([0.0, 0.0, 1.0])
    M0, Mij, M00 = params.M0, params.Mlinks, params.M00
    q = state.q
    w = state.omega - np.sum(state.omega * q, axis=1)[:, None] * q
    w2 = np.sum(w * w, axis=1)
    tail = params.tail_masses
    rhs = np.zeros(3 + 3 * n)
    rhs[0:3] = (M0 * w2) @ q - f * state.R @ e3 + M00 * g * e3 + params.force_disturbance
    for i in range(n):
        s = sum(Mij[i, j] * w2[j] * np.cross(q[i], q[j]) for j in range(n) if j != i)
        rhs[3 + 3 * i:6 + 3 * i] = s + tail[i] * g * params.link_lengths[i] * np.cross(q[i], e3)
    if params.has_drag:
        l = params.link_lengths
        vel = state.v + np.cumsum(l[:, None] * np.cross(w, q), axis=0)  # v_i = v + sum_{j<=i} l_j dq_j/dt
        F = drag_forces(state.R, np.vstack([state.v, vel]), params.wind.mean if wind is None else wind,
                        params.vehicle_drag, params.cable_drag)
        rhs[0:3] += F.sum(axis=0)
        tail_F = np.cumsum(F[1:][::-1], axis=0)[::-1]  # sum_{a>=i} F_a
        rhs[3:] += (l[:, None] * np.cross(q, tail_F)).ravel()
    sol = np.linalg.solve(system_matrix(state, params), rhs)
    J = params.inertia
    Om = state.Omega
    Wdot = np.linalg.solve(J, np.asarray(M, float) + params.moment_disturbance - np.cross(Om, J @ Om))
    return sol[0:3], Wdot, sol[3:].reshape(n, 3)
