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
(tests compare it with :mod:`cablequad.model.dynamics.reference` at random states), obtained without forming the
paper's dense (3n+3)-square matrix.

The attitude obeys ``eqn:Wdot``: ``J dOmega/dt + Omega x J Omega = M + Delta_R``.

Drag (``docs/wind-and-drag.md``) adds external forces, ``F_0 = -R diag(D) R^T (v - w)`` on the quadrotor and
``F_i = -c_i |v_i - w| (v_i - w)`` on mass i (``v_i = v + sum_{j<=i} l_j dq_j/dt``, ``w`` the wind, the same at
every body). They enter like ``Delta_x``: ``F_0`` joins ``F_0`` above, ``a_i`` gains ``F_i / m_i`` and the
right-hand side of row i gains ``q_i . (F_i/m_i - F_{i-1}/m_{i-1})`` (with ``F_0/m`` for ``i = 1``: the same as
joining ``-q_1.F_0/m``). The matrix does not change, so the drag's share is added by superposition
(:func:`add_drag`: a second O(n) solve for the drag tensions ``dT``) after the drag-free evaluation; without drag it
is skipped, so drag-free runs are unchanged, bit for bit and in speed.

All model parameters travel to compiled code as one flat array (:func:`pack_params`):
``[m, g, J (9), J^-1 (9), Delta_x (3), Delta_R (3), 1/m, m_1..m_n, l_1..l_n, 1/m_1..1/m_n, 1/l_1..1/l_n,
d_1..d_n]`` with the constant diagonal ``d_i = 1/m_i + 1/mu_{i-1}`` of the tension system: the reciprocals are
computed once per run, so the hot path divides only in the elimination itself. The drag block follows at
``P_LINKS + 5 n`` (:func:`_drag_offsets`):
``[has drag (1 or 0), D (3), c_1..c_n, w (3), spacing, N_w, w(0), w(spacing), ... (3 N_w)]``: the coefficients,
the wind *now* ``w`` (the one part of ``P`` written during a run: :func:`set_wind` puts the wind of the time about
to be evaluated there, the integrators do so before every evaluation), then the wind table: ``N_w`` nodes at
``t = k spacing`` (``model.wind.Wind.nodes``), linear in between and constant past the ends; one node is a
constant wind.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..geometry import cross3, dot3, link_velocity
from ..params import Params
from ..state import LINKS_START, OMEGA_AT, R_AT, V_AT, State, link_vectors, vec3

# Offsets into the packed parameter array.
P_MASS, P_G, P_J, P_JINV, P_DX, P_DR, P_INVM, P_LINKS = 0, 1, 2, 11, 20, 23, 26, 27


@njit(cache=True)
def _link_offsets(n):
    """Offsets of ``m_i, l_i, 1/m_i, 1/l_i, d_i`` in the packed parameters."""
    return P_LINKS, P_LINKS + n, P_LINKS + 2 * n, P_LINKS + 3 * n, P_LINKS + 4 * n


@njit(inline="always")
def _drag_offsets(n):
    """Offsets of the drag block: the flag, ``D``, ``c_i``, the wind now, the table's spacing (then ``N_w`` and
    the nodes)."""
    o = P_LINKS + 5 * n
    return o, o + 1, o + 4, o + 4 + n, o + 7 + n


@njit(inline="always", cache=True)  # cached: Python calls it too (a DOP853 run's field)
def has_drag(P, n):
    """Whether the packed model ``P`` of ``n`` links has drag (the branch that keeps drag-free runs unchanged)."""
    return P[P_LINKS + 5 * n] != 0.0


def pack_params(params: Params, wind_nodes=None, spacing: float = 0.0) -> np.ndarray:
    """Flat float64 parameter array for compiled code (layout in the module docstring).

    Parameters
    ----------
    params : Params
        The model to pack.
    wind_nodes : array_like, shape (N_w, 3), optional
        The wind table (m/s, inertial) at ``t = k spacing``; default one node, ``params.wind``'s mean.
    spacing : float, optional
        Time between the nodes, s.

    Returns
    -------
    ndarray, shape (36 + 6 n + 3 N_w,)
        Masses, gravity, ``J`` and ``J^-1``, disturbances and the per-link masses, lengths and their inverses;
        then the drag coefficients and the wind (the wind now set to the first node).
    """
    J = np.asarray(params.inertia, dtype=float)
    mi = np.asarray(params.link_masses, dtype=float)
    mu_prev = np.concatenate([[params.mass], mi[:-1]])
    nodes = np.asarray(params.wind.mean[None, :] if wind_nodes is None else wind_nodes, dtype=float)
    return np.concatenate([
        [params.mass, params.gravity], J.ravel(), np.linalg.inv(J).ravel(),
        params.force_disturbance, params.moment_disturbance, [1.0 / params.mass], mi, params.link_lengths,
        1.0 / mi, 1.0 / np.asarray(params.link_lengths, dtype=float), 1.0 / mi + 1.0 / mu_prev,
        [1.0 if params.has_drag else 0.0], params.vehicle_drag, params.cable_drag, nodes[0],
        [float(spacing), float(nodes.shape[0])], nodes.ravel(),
    ]).astype(np.float64)


def stage_nodes(n_steps: int) -> int:
    """Nodes of a turbulent run's wind table: every RKMK4 stage time of ``n_steps`` steps (spacing ``step / 2``).

    Parameters
    ----------
    n_steps : int
        Steps of the run.

    Returns
    -------
    int
        ``2 n_steps + 1`` (3 float64 each: 24 bytes a node).
    """
    return 2 * int(n_steps) + 1


def pack_for_run(params: Params, step: float, n_steps: int) -> np.ndarray:
    """:func:`pack_params` with the wind table a fixed-step run needs: with turbulence, the nodes on the grid of
    the RKMK4 stage times (spacing ``step / 2``) for ``n_steps`` steps; without, the constant mean wind.

    Parameters
    ----------
    params : Params
        The model and its wind.
    step : float
        The integrator step, s.
    n_steps : int
        Steps the table must cover (later times keep the last node's wind).

    Returns
    -------
    ndarray
        The packed model.
    """
    if params.wind.turbulence is None:
        return pack_params(params)
    return pack_params(params, params.wind.nodes(0.5 * step, stage_nodes(n_steps)), 0.5 * step)


def winds(P: np.ndarray, n: int, times) -> np.ndarray:
    """The wind of the packed model ``P`` (:func:`set_wind`) at each of ``times``.

    Parameters
    ----------
    P : ndarray
        A packed model (:func:`pack_params`); its wind-now slot is left at the last time.
    n : int
        Number of links.
    times : array_like, shape (N,)
        Times, s.

    Returns
    -------
    ndarray, shape (N, 3)
        The wind, m/s, inertial frame (the same at every body).
    """
    t = np.ascontiguousarray(times, dtype=float)
    out = np.empty((t.size, 3))
    winds_at(P, n, t, out)
    return out


@njit(cache=True)
def set_wind(P, n, t):
    """Write the wind at time ``t`` (s) into the wind-now slot of ``P`` (linear between the table's nodes)."""
    _, _, _, ow, osp = _drag_offsets(n)
    count = int(P[osp + 1])
    base = osp + 2
    if count == 1 or P[osp] <= 0.0:
        k, frac = 0, 0.0
    else:
        s = t / P[osp]
        k = min(max(int(np.floor(s)), 0), count - 2)
        frac = min(max(s - k, 0.0), 1.0)
    k1 = min(k + 1, count - 1)
    for a in range(3):
        P[ow + a] = (1.0 - frac) * P[base + 3 * k + a] + frac * P[base + 3 * k1 + a]


@njit(cache=True)
def winds_at(P, n, times, out):
    """The wind (m/s, inertial) at each of ``times`` (s) into ``out`` (N, 3), by :func:`set_wind`; the wind-now
    slot of ``P`` is left at the last time."""
    _, _, _, ow, _ = _drag_offsets(n)
    for k in range(times.shape[0]):
        set_wind(P, n, times[k])
        for a in range(3):
            out[k, a] = P[ow + a]


@njit(inline="always")
def _vehicle_drag(y, P, n):
    """``F_0 = -R diag(D) R^T (v - w)`` (N, inertial): the quadrotor's linear drag in the wind now."""
    _, od, _, ow, _ = _drag_offsets(n)
    rx, ry, rz = y[V_AT] - P[ow], y[V_AT + 1] - P[ow + 1], y[V_AT + 2] - P[ow + 2]
    # body components of R^T (v - w), each scaled by -D_b, then back to the inertial frame by R (row-major in y)
    c0 = -P[od] * (y[R_AT] * rx + y[R_AT + 3] * ry + y[R_AT + 6] * rz)
    c1 = -P[od + 1] * (y[R_AT + 1] * rx + y[R_AT + 4] * ry + y[R_AT + 7] * rz)
    c2 = -P[od + 2] * (y[R_AT + 2] * rx + y[R_AT + 5] * ry + y[R_AT + 8] * rz)
    return (y[R_AT] * c0 + y[R_AT + 1] * c1 + y[R_AT + 2] * c2, y[R_AT + 3] * c0 + y[R_AT + 4] * c1
            + y[R_AT + 5] * c2, y[R_AT + 6] * c0 + y[R_AT + 7] * c1 + y[R_AT + 8] * c2)


@njit(inline="always")
def _mass_drag(vel, P, n, i):
    """``F_i / m_i = -c_i |v_i - w| (v_i - w) / m_i`` (m/s^2, inertial) of mass ``i`` (from 0) at velocity
    ``vel``."""
    _, _, oc, ow, _ = _drag_offsets(n)
    rx, ry, rz = vel[0] - P[ow], vel[1] - P[ow + 1], vel[2] - P[ow + 2]
    k = -P[oc + i] * np.sqrt(rx * rx + ry * ry + rz * rz) * P[P_LINKS + 2 * n + i]
    return k * rx, k * ry, k * rz


@njit(cache=True)
def accelerations_into(y, Fth, M, P, n, out):
    """Write ``[ddx (3), dOmega (3), domega_1..n (3n)]`` for flat state ``y`` into ``out``.

    ``Fth`` is the control force on the quadrotor in N, inertial frame: ``-f R e3`` for the full model
    (``eqn:xddot``), or the fictitious input ``u`` of the simplified model (``eqn:xddot_sim``). ``M`` is the body
    moment in N m. Only the tangent part of each ``omega_i`` enters (through ``dq_i/dt = omega_i x q_i``), so the
    field is defined off TS^2 as well. Drag (when ``P`` has it) acts in the wind of ``P``'s wind-now slot
    (:func:`set_wind`).
    """
    ws = np.empty(8 * n)
    accelerations_ws(y, Fth, M, P, n, out, ws)
    if has_drag(P, n):
        add_drag(y, P, n, out, ws)


@njit(inline="always")
def _quadrotor_force(Fth, P):
    """Force on the quadrotor other than the rod (N, inertial): ``F0 = Fth + m g e3 + Delta_x``."""
    return (Fth[0] + P[P_DX], Fth[1] + P[P_DX + 1], Fth[2] + P[P_DX + 2] + P[P_MASS] * P[P_G])


@njit(inline="always")
def _tension_system(Fth, P, n, ws):
    """``F0`` (:func:`_quadrotor_force`) and the workspace slices ``e, r, T`` of the tension system."""
    return _quadrotor_force(Fth, P), ws[0:n], ws[n:2 * n], ws[2 * n:3 * n]


@njit(inline="always")
def _link(y, n, i):
    """``(q_i, omega_i, dq_i/dt)`` of link ``i`` (tuples)."""
    q, w = link_vectors(y, n, i)
    return q, w, link_velocity(q, w)


@njit(inline="always")
def _solve_tensions(y, Fth, P, n, ws):
    """Internal: the rod tensions ``T_1..T_n`` (N) of flat state ``y`` under ``Fth``: the tridiagonal system of the
    module docstring without drag, solved by the Thomas algorithm in ``ws`` (at least ``3 n`` floats).

    Returns ``(F0, T)``: the quadrotor's non-rod force (a tuple) and the view ``ws[2 n:3 n]`` holding the tensions.
    """
    g, inv_m = P[P_G], P[P_INVM]
    _, ll0, im0, _, dd0 = _link_offsets(n)
    # Tridiagonal system  d_i T_i - e_i T_{i+1} - e_{i-1} T_{i-1} = r_i  (d_i constant, in P; workspace: e, r, T).
    F0, e, r, T = _tension_system(Fth, P, n, ws)
    for i in range(n):
        q, _, c = _link(y, n, i)
        r[i] = P[ll0 + i] * dot3(c, c)  # l_i |dq/dt|^2
        e[i] = dot3(q, vec3(y, LINKS_START + 3 * i + 3)) * P[im0 + i] if i + 1 < n else 0.0
    q1 = vec3(y, LINKS_START)
    r[0] += g * q1[2] - dot3(q1, F0) * inv_m
    # Thomas algorithm (SPD tridiagonal: no pivoting needed). e is overwritten by the modified upper diagonal.
    iden = 1.0 / P[dd0]
    T[0] = r[0] * iden
    e_prev = e[0]
    e[0] = -e[0] * iden
    for i in range(1, n):
        iden = 1.0 / (P[dd0 + i] + e_prev * e[i - 1])
        T[i] = (r[i] + e_prev * T[i - 1]) * iden
        e_prev = e[i]
        e[i] = -e[i] * iden
    for i in range(n - 2, -1, -1):
        T[i] -= e[i] * T[i + 1]
    return F0, T


@njit(cache=True)
def _drag_tensions(y, P, n, ws):
    """Internal: the drag's share of the tensions, by superposition (the tension system is linear in its
    right-hand side and its matrix does not depend on the forces).

    The drag adds ``q_i . (F_i/m_i - F_{i-1}/m_{i-1})`` to row i's right-hand side (``F_0`` enters row 1 as
    ``-q_1 . F_0 / m``); its solution ``dT`` is added to the tensions in ``ws[2 n:3 n]``. Workspace ``ws``
    (``8 n`` floats): ``F_i / m_i`` of each mass in ``ws[3 n:6 n]``, then the eliminated ``e`` and ``dT``;
    the Thomas elimination runs in the same pass as the right-hand side.
    Returns the quadrotor's drag ``F_0`` (N, a tuple) and the drag's power ``F_0 . v + sum_i F_i . v_i`` (W).
    """
    _, ll0, im0, _, dd0 = _link_offsets(n)
    e, dT = ws[6 * n:7 * n], ws[7 * n:8 * n]
    F0 = _vehicle_drag(y, P, n)
    vx, vy, vz = y[V_AT], y[V_AT + 1], y[V_AT + 2]
    power = F0[0] * vx + F0[1] * vy + F0[2] * vz
    Gx, Gy, Gz = F0[0] * P[P_INVM], F0[1] * P[P_INVM], F0[2] * P[P_INVM]  # F_{i-1} / m_{i-1}, from F_0 / m
    e_up = 0.0  # e_{i-1} of the row above, before elimination (none above row 1)
    for i in range(n):  # each row's right-hand side and its forward elimination in one pass
        q, _, c = _link(y, n, i)
        li = P[ll0 + i]
        vx, vy, vz = vx + li * c[0], vy + li * c[1], vz + li * c[2]  # v_i = v_{i-1} + l_i dq_i/dt
        Hx, Hy, Hz = _mass_drag((vx, vy, vz), P, n, i)
        ws[3 * n + 3 * i], ws[3 * n + 3 * i + 1], ws[3 * n + 3 * i + 2] = Hx, Hy, Hz
        power += P[P_LINKS + i] * (Hx * vx + Hy * vy + Hz * vz)
        rhs = q[0] * (Hx - Gx) + q[1] * (Hy - Gy) + q[2] * (Hz - Gz)
        Gx, Gy, Gz = Hx, Hy, Hz
        pivot = 1.0 / (P[dd0 + i] + (e_up * e[i - 1] if i > 0 else 0.0))
        dT[i] = (rhs + (e_up * dT[i - 1] if i > 0 else 0.0)) * pivot
        e_up = dot3(q, vec3(y, LINKS_START + 3 * i + 3)) * P[im0 + i] if i + 1 < n else 0.0
        e[i] = -e_up * pivot  # the modified upper diagonal
    for i in range(n - 2, -1, -1):
        dT[i] -= e[i] * dT[i + 1]
    for i in range(n):
        ws[2 * n + i] += dT[i]
    return F0, power


@njit(cache=True)
def drag_power(y, P, n):
    """Power (W) of the drag forces at flat state ``y`` in the wind now: ``F_0 . v + sum_i F_i . v_i``."""
    ws = np.zeros(8 * n)
    return _drag_tensions(y, P, n, ws)[1]


@njit(cache=True)
def add_drag(y, P, n, out, ws):
    """Add the drag's share to the accelerations ``out`` that :func:`accelerations_ws` left with its workspace
    ``ws`` (at least ``8 n`` floats), in the wind now of ``P``: superposition on Prop. 1's rod-tension form.

    With the drag tensions ``dT`` (:func:`_drag_tensions`), ``a_0`` gains ``(F_0 + dT_1 q_1) / m`` and mass i
    ``F_i / m_i + (-dT_i q_i + dT_{i+1} q_{i+1}) / m_i``; ``ddq_i = (a_i - a_{i-1}) / l_i`` and
    ``domega_i = q_i x ddq_i`` follow. ``ws[2 n:3 n]`` then holds the total tensions. Returns the drag's power (W).
    """
    _, _, im0, il0, _ = _link_offsets(n)
    F0, power = _drag_tensions(y, P, n, ws)
    dT = ws[7 * n:8 * n]
    inv_m = P[P_INVM]
    q1 = vec3(y, LINKS_START)
    apx = (F0[0] + dT[0] * q1[0]) * inv_m
    apy = (F0[1] + dT[0] * q1[1]) * inv_m
    apz = (F0[2] + dT[0] * q1[2]) * inv_m
    out[0] += apx
    out[1] += apy
    out[2] += apz
    for i in range(n):
        j = LINKS_START + 3 * i
        g = 3 * n + 3 * i
        inv_mi = P[im0 + i]
        nxt = dT[i + 1] if i + 1 < n else 0.0
        qn = vec3(y, j + 3) if i + 1 < n else (0.0, 0.0, 0.0)
        aix = ws[g] + (-dT[i] * y[j] + nxt * qn[0]) * inv_mi
        aiy = ws[g + 1] + (-dT[i] * y[j + 1] + nxt * qn[1]) * inv_mi
        aiz = ws[g + 2] + (-dT[i] * y[j + 2] + nxt * qn[2]) * inv_mi
        inv_l = P[il0 + i]
        d = cross3(vec3(y, j), ((aix - apx) * inv_l, (aiy - apy) * inv_l, (aiz - apz) * inv_l))
        o = 6 + 3 * i
        out[o] += d[0]
        out[o + 1] += d[1]
        out[o + 2] += d[2]
        apx, apy, apz = aix, aiy, aiz
    return power


@njit(cache=True)
def accelerations_ws(y, Fth, M, P, n, out, ws):
    """:func:`accelerations_into` *without drag*, with a caller-provided workspace ``ws`` of at least ``3 n`` floats;
    :func:`add_drag` then adds the drag's share (superposition), so the drag-free path is exactly the code without
    drag.

    Written in scalar arithmetic with no allocation: it is the innermost loop of every simulation.
    """
    g, inv_m = P[P_G], P[P_INVM]
    _, _, im0, il0, _ = _link_offsets(n)
    F0, T = _solve_tensions(y, Fth, P, n, ws)
    q1 = vec3(y, LINKS_START)

    # Quadrotor acceleration a_0 = (F0 + T_1 q_1) / m, then each link: ddq_i = (a_i - a_{i-1}) / l_i.
    apx = (F0[0] + T[0] * q1[0]) * inv_m
    apy = (F0[1] + T[0] * q1[1]) * inv_m
    apz = (F0[2] + T[0] * q1[2]) * inv_m
    out[0], out[1], out[2] = apx, apy, apz
    for i in range(n):
        j = LINKS_START + 3 * i
        inv_mi = P[im0 + i]
        qx, qy, qz = y[j], y[j + 1], y[j + 2]
        aix = -T[i] * qx * inv_mi
        aiy = -T[i] * qy * inv_mi
        aiz = -T[i] * qz * inv_mi + g
        if i + 1 < n:
            aix += T[i + 1] * y[j + 3] * inv_mi
            aiy += T[i + 1] * y[j + 4] * inv_mi
            aiz += T[i + 1] * y[j + 5] * inv_mi
        inv_l = P[il0 + i]
        dd = ((aix - apx) * inv_l, (aiy - apy) * inv_l, (aiz - apz) * inv_l)
        # domega_i = q_i x ddq_i
        o = 6 + 3 * i
        out[o], out[o + 1], out[o + 2] = cross3((qx, qy, qz), dd)
        apx, apy, apz = aix, aiy, aiz

    # Attitude, eqn:Wdot: J dOmega = M + Delta_R - Omega x J Omega.
    Om = vec3(y, OMEGA_AT)
    JO = (P[P_J] * Om[0] + P[P_J + 1] * Om[1] + P[P_J + 2] * Om[2], P[P_J + 3] * Om[0] + P[P_J + 4] * Om[1]
          + P[P_J + 5] * Om[2], P[P_J + 6] * Om[0] + P[P_J + 7] * Om[1] + P[P_J + 8] * Om[2])
    g3 = cross3(Om, JO)
    tx = M[0] + P[P_DR] - g3[0]
    ty = M[1] + P[P_DR + 1] - g3[1]
    tz = M[2] + P[P_DR + 2] - g3[2]
    for a in range(3):
        out[3 + a] = P[P_JINV + 3 * a] * tx + P[P_JINV + 3 * a + 1] * ty + P[P_JINV + 3 * a + 2] * tz


@njit(cache=True)
def tensions_into(Y, U, P, n, out, W=None):
    """Rod tensions along a run: row ``k`` of ``out`` gets ``T_1..T_n`` (N) of flat state ``Y[k]`` under ``U[k]``
    (and, when given, the wind ``W[k]``, m/s, inertial: with drag the tensions depend on it).

    The same O(n) solve as :func:`accelerations_ws` (Prop. 1's tridiagonal system, Thomas algorithm). ``U[k]`` is
    the control force on the quadrotor (N, inertial: ``-f R e3``, or the simplified model's ``u``); the moment
    ``M`` does not enter (the tensions see the attitude only through ``U``). Sign as in the module docstring: rod
    ``i`` pulls mass ``i`` by ``-T_i q_i`` and the body above it by ``+T_i q_i``, so ``T_i > 0`` is a taut rod.

    Parameters
    ----------
    Y : ndarray, shape (N, 18 + 6 n)
        Flat states (layout of :mod:`cablequad.model.state`).
    U : ndarray, shape (N, 3)
        Force on the quadrotor at each state, N, inertial frame (e3 down).
    P : ndarray
        The packed model (:func:`pack_params`).
    n : int
        Number of links.
    out : ndarray, shape (N, n)
        Filled with the tensions, N.
    W : ndarray, shape (N, 3), optional
        The wind at each state, written into ``P``'s wind-now slot before each solve; default: ``P``'s as it is.
    """
    ws = np.empty(8 * n)
    _, _, _, ow, _ = _drag_offsets(n)
    drag = has_drag(P, n)
    for k in range(Y.shape[0]):
        if W is not None:
            for a in range(3):
                P[ow + a] = W[k, a]
        _, T = _solve_tensions(Y[k], U[k], P, n, ws)
        if drag:
            _drag_tensions(Y[k], P, n, ws)
        for i in range(n):
            out[k, i] = T[i]


# Round-off of the tension solve in units of n eps kappa M00 a_s (docs/tension-and-slack.md): the worst of 3000
# random states against an exact rational solve is 0.18 (mass ratios kappa up to 1e5, aligned rods, free fall).
SLACK_ROUNDOFF = 100.0
_EPS = float(np.finfo(np.float64).eps)


@njit(cache=True)
def slack_tolerance(y, Fth, P, n):
    """The round-off bound (N) of the tensions that :func:`_solve_tensions` gives at ``y`` under ``Fth``.

    ``SLACK_ROUNDOFF * n * eps * kappa * M00 * a_s`` with ``a_s = g + |F0|_1 / m + sum_i l_i |dq_i/dt|^2`` (m/s^2;
    with drag also ``|D_0|_1 / m + sum_i |F_i / m_i|_1``, the drag's accelerations in the wind now of ``P``)
    and ``kappa`` the ratio of the largest to the smallest of ``m, m_1 .. m_n``: every term of the right-hand side
    of the tension system is an acceleration below ``a_s`` (before the cancellation of ``g q_1.e3 - q_1.F0 / m`` in
    free fall), each of the n eliminations adds a relative ``eps`` of it, amplified up to ``kappa`` where a light
    mass sits between heavy ones (``d_i - e_{i-1}^2 / den`` cancels terms of size ``1 / m_min``), and the inverse of
    the system's matrix (a mass, rod by rod the reduced mass of the chain cut there) is below ``M00``. A tension
    below ``-slack_tolerance`` is a compressed rod, not round-off (``docs/tension-and-slack.md``).
    """
    F0 = _quadrotor_force(Fth, P)
    mi0, ll0, _, _, _ = _link_offsets(n)
    a_s = P[P_G] + (abs(F0[0]) + abs(F0[1]) + abs(F0[2])) * P[P_INVM]
    M00 = m_max = m_min = P[P_MASS]
    drag = has_drag(P, n)
    if drag:  # the drag's accelerations are right-hand-side terms too (in the wind now of P)
        D0 = _vehicle_drag(y, P, n)
        a_s += (abs(D0[0]) + abs(D0[1]) + abs(D0[2])) * P[P_INVM]
    vx, vy, vz = y[V_AT], y[V_AT + 1], y[V_AT + 2]
    for i in range(n):
        _, _, c = _link(y, n, i)
        a_s += P[ll0 + i] * dot3(c, c)
        M00 += P[mi0 + i]
        m_max, m_min = max(m_max, P[mi0 + i]), min(m_min, P[mi0 + i])
        if drag:
            vx, vy, vz = vx + P[ll0 + i] * c[0], vy + P[ll0 + i] * c[1], vz + P[ll0 + i] * c[2]
            H = _mass_drag((vx, vy, vz), P, n, i)
            a_s += abs(H[0]) + abs(H[1]) + abs(H[2])
    return SLACK_ROUNDOFF * n * _EPS * (m_max / m_min) * M00 * a_s


@njit(cache=True)
def accelerations_tangent(y, Fth, dF, acc, P, n, dout, ws):
    """Forward-mode (tangent) derivative of :func:`~cablequad.model.dynamics.fast.accelerations_ws` with ``M = 0``.

    The tangent direction is the motion's own: ``dq_i/dt = omega_i x q_i``, ``domega_i/dt = acc[6 + 3 i:]`` (the
    accelerations at ``y`` under ``Fth``) and ``dFth/dt = dF`` (a 3-tuple). Writes the derivative of the
    accelerations (the jerk: ``dddx`` into ``dout[0:3]``, ``d2omega_i/dt2`` into ``dout[6 + 3 i:]``; ``dout[3:6]``
    is zeroed, unused) by differentiating the tension solve (Thomas algorithm) exactly, step by step; the result
    is the complex-step derivative's, to round-off. Workspace ``ws``: at least ``6 n`` floats. It is the
    derivative of the drag-free model (a controller's, :meth:`~cablequad.model.params.Params.without_drag`):
    drag in ``P`` is not seen.
    """
    g, inv_m = P[P_G], P[P_INVM]
    _, ll0, im0, il0, dd0 = _link_offsets(n)
    (F0x, F0y, F0z), e, r, T = _tension_system(Fth, P, n, ws)
    dF0x, dF0y, dF0z = dF[0], dF[1], dF[2]
    qb = LINKS_START
    wb = LINKS_START + 3 * n
    de = ws[3 * n:4 * n]
    dr = ws[4 * n:5 * n]
    dT = ws[5 * n:6 * n]
    for i in range(n):
        j = qb + 3 * i
        k = wb + 3 * i
        qx, qy, qz = y[j], y[j + 1], y[j + 2]
        wx, wy, wz = y[k], y[k + 1], y[k + 2]
        vx, vy, vz = acc[6 + 3 * i], acc[7 + 3 * i], acc[8 + 3 * i]  # d omega / dt
        # c = dq/dt = omega x q; dc = domega x q + omega x dq
        cx = wy * qz - wz * qy
        cy = wz * qx - wx * qz
        cz = wx * qy - wy * qx
        dcx = vy * qz - vz * qy + wy * cz - wz * cy
        dcy = vz * qx - vx * qz + wz * cx - wx * cz
        dcz = vx * qy - vy * qx + wx * cy - wy * cx
        r[i] = P[ll0 + i] * (cx * cx + cy * cy + cz * cz)
        dr[i] = P[ll0 + i] * (2.0 * (cx * dcx + cy * dcy + cz * dcz))
        if i + 1 < n:
            inv_mi = P[im0 + i]
            px, py, pz = y[j + 3], y[j + 4], y[j + 5]
            ux, uy, uz = y[k + 3], y[k + 4], y[k + 5]
            dpx = uy * pz - uz * py
            dpy = uz * px - ux * pz
            dpz = ux * py - uy * px
            e[i] = (qx * px + qy * py + qz * pz) * inv_mi
            de[i] = (cx * px + cy * py + cz * pz + qx * dpx + qy * dpy + qz * dpz) * inv_mi
        else:
            e[i] = 0.0
            de[i] = 0.0
    q1x, q1y, q1z = y[qb], y[qb + 1], y[qb + 2]
    w1x, w1y, w1z = y[wb], y[wb + 1], y[wb + 2]
    d1x = w1y * q1z - w1z * q1y
    d1y = w1z * q1x - w1x * q1z
    d1z = w1x * q1y - w1y * q1x
    r[0] += g * q1z - (q1x * F0x + q1y * F0y + q1z * F0z) * inv_m
    dr[0] += g * d1z - (d1x * F0x + d1y * F0y + d1z * F0z + q1x * dF0x + q1y * dF0y + q1z * dF0z) * inv_m
    # Thomas algorithm and its tangent (d is constant along the motion).
    iden = 1.0 / P[dd0]
    T[0] = r[0] * iden
    dT[0] = dr[0] * iden
    e_prev = e[0]
    de_prev = de[0]
    e[0] = -e[0] * iden
    de[0] = -de[0] * iden
    for i in range(1, n):
        iden = 1.0 / (P[dd0 + i] + e_prev * e[i - 1])
        ddenom = de_prev * e[i - 1] + e_prev * de[i - 1]
        T[i] = (r[i] + e_prev * T[i - 1]) * iden
        dT[i] = (dr[i] + de_prev * T[i - 1] + e_prev * dT[i - 1] - T[i] * ddenom) * iden
        e_prev = e[i]
        de_prev = de[i]
        e[i] = -e_prev * iden
        de[i] = (-de_prev - e[i] * ddenom) * iden
    for i in range(n - 2, -1, -1):
        dT[i] -= de[i] * T[i + 1] + e[i] * dT[i + 1]
        T[i] -= e[i] * T[i + 1]

    apx = (F0x + T[0] * q1x) * inv_m
    apy = (F0y + T[0] * q1y) * inv_m
    apz = (F0z + T[0] * q1z) * inv_m
    dapx = (dF0x + dT[0] * q1x + T[0] * d1x) * inv_m
    dapy = (dF0y + dT[0] * q1y + T[0] * d1y) * inv_m
    dapz = (dF0z + dT[0] * q1z + T[0] * d1z) * inv_m
    dout[0], dout[1], dout[2] = dapx, dapy, dapz
    dout[3] = dout[4] = dout[5] = 0.0
    for i in range(n):
        j = qb + 3 * i
        k = wb + 3 * i
        inv_mi = P[im0 + i]
        qx, qy, qz = y[j], y[j + 1], y[j + 2]
        wx, wy, wz = y[k], y[k + 1], y[k + 2]
        cx = wy * qz - wz * qy
        cy = wz * qx - wx * qz
        cz = wx * qy - wy * qx
        aix = -T[i] * qx * inv_mi
        aiy = -T[i] * qy * inv_mi
        aiz = -T[i] * qz * inv_mi + g
        daix = (-dT[i] * qx - T[i] * cx) * inv_mi
        daiy = (-dT[i] * qy - T[i] * cy) * inv_mi
        daiz = (-dT[i] * qz - T[i] * cz) * inv_mi
        if i + 1 < n:
            px, py, pz = y[j + 3], y[j + 4], y[j + 5]
            ux, uy, uz = y[k + 3], y[k + 4], y[k + 5]
            dpx = uy * pz - uz * py
            dpy = uz * px - ux * pz
            dpz = ux * py - uy * px
            aix += T[i + 1] * px * inv_mi
            aiy += T[i + 1] * py * inv_mi
            aiz += T[i + 1] * pz * inv_mi
            daix += (dT[i + 1] * px + T[i + 1] * dpx) * inv_mi
            daiy += (dT[i + 1] * py + T[i + 1] * dpy) * inv_mi
            daiz += (dT[i + 1] * pz + T[i + 1] * dpz) * inv_mi
        inv_l = P[il0 + i]
        ddx = (aix - apx) * inv_l
        ddy = (aiy - apy) * inv_l
        ddz = (aiz - apz) * inv_l
        dddx = (daix - dapx) * inv_l
        dddy = (daiy - dapy) * inv_l
        dddz = (daiz - dapz) * inv_l
        # d/dt (q x ddq) = dq x ddq + q x dddq
        o = 6 + 3 * i
        dout[o] = cy * ddz - cz * ddy + qy * dddz - qz * dddy
        dout[o + 1] = cz * ddx - cx * ddz + qz * dddx - qx * dddz
        dout[o + 2] = cx * ddy - cy * ddx + qx * dddy - qy * dddx
        apx, apy, apz = aix, aiy, aiz
        dapx, dapy, dapz = daix, daiy, daiz


def thrust_force(f: float, R) -> np.ndarray:
    """Inertial thrust force ``-f R e3`` (N) of thrust magnitude ``f`` at attitude ``R``."""
    return -float(f) * np.asarray(R, dtype=float)[:, 2]


def accelerations(t: float, state: State, inputs, params: Params, wind=None):
    """Accelerations of ``eqn:ELwm`` and ``eqn:Wdot`` at ``state`` under ``inputs``, by the compiled tridiagonal solve.

    Argument order ``(t, state, inputs, params)`` as everywhere in cablequad; drag (``params.vehicle_drag``,
    ``params.cable_drag``) acts in the wind ``wind``.

    Parameters
    ----------
    t : float
        Time (s); unused (the model is autonomous).
    state : State
        The state (SI units; ``x``, ``v``, ``omega`` inertial, e3 down; ``Omega`` body).
    inputs : tuple
        ``(f, M)``: thrust magnitude (N, along ``-R e3``, ``eqn:fi``) and body moment (N m, ``eqn:Mi``).
    params : Params
        The model.
    wind : array_like, shape (3,), optional
        The wind at ``t`` (m/s, inertial, the same at every body); default ``params.wind.mean``.

    Returns
    -------
    tuple of ndarray
        ``(ddx (3,), dOmega (3,), domega (n, 3))``: m/s^2 inertial, rad/s^2 body, rad/s^2 inertial.
    """
    f, M = inputs
    n = state.n
    out = np.empty(6 + 3 * n)
    P = pack_params(params, None if wind is None else np.asarray(wind, dtype=float).reshape(1, 3))
    accelerations_into(state.pack(), thrust_force(f, state.R), np.asarray(M, dtype=float), P, n, out)
    return out[0:3].copy(), out[3:6].copy(), out[6:].reshape(n, 3).copy()
