"""Internal: the geometric set-point law of Sec. 4 for a block of lanes, structure of arrays (docs/batch.md).

:func:`law_block` is :func:`~cablequad.control.geometric.geometric_law` without a reference and not simplified
(``eqn:A`` with the hover term's sign fixed, ``eqn:exterm``, ``eqn:b3c``, ``eqn:fi``, ``eqn:Mi``,
``eqn:integralterm``) evaluated for the lanes ``0 .. nb - 1`` of a block workspace ``Z[rows, BLOCK]``
(:mod:`cablequad.simulation.soa`'s layout idea: every row a component, the lanes along a row). Each lane has its
own controller parameters (its ``cp`` as a column: gains, set point, ``(P BB)^T`` rows, flags, the model behind
``dA/dt``), its own state ``y`` and integral states ``z = [e_x, e_I]``.

Equality with the scalar law: every lane performs the same IEEE operations in the same order (the sums of
``_gain_terms`` and ``_rate_pb`` accumulate in the same order from the same ``0.0``; ``x - 0.0`` and ``0.0 + x``
are kept where the scalar law subtracts a zero derivative of the set point or adds a zero feed-forward, since they
turn ``-0.0`` into ``0.0``; no fast-math), the model's accelerations are
:func:`~cablequad.simulation.soa._accelerations_rows` (``fast.accelerations_ws``'s order) and their time derivative
:func:`_tangent_rows` (``fast.accelerations_tangent``'s), and the attitude half inlines the scalar tuple kernels
(``_thrust_axis_s``, ``_axes_s``, ``_errors_s``, ``_moment_s``, ``stop_outward``) into four branch-free lane
loops. The flags (``use_ex``, ``use_ei``, ``anti_windup``) are per lane (selects). The statuses are the scalar law's: a
lane with a link up beyond ``max_link_angle`` gets ``STATUS_LINK_UP`` with ``f = 0`` and none of its outputs
written; the attitude statuses (thrust vanishing, ``b1d`` parallel, ``Psi`` bound) leave what the scalar law leaves
(the moment and ``de_I/dt`` untouched, and for the first two the attitude diagnostics too).
"""

from __future__ import annotations

import numba
import numpy as np
from numba import njit, prange

from .._numba_cache import variant
from ..model.dynamics.fast import P_DX, P_G, P_INVM, P_MASS, _link_offsets, _solve_tensions
from ..model.geometry import cross3, dot3, link_acceleration, link_jerk, link_velocity
from ..model.state import LINKS_START, OMEGA_AT, R_AT, V_AT, X_AT
from ..simulation.integrators import A_OMEGA, A_PHI, A_V, CABLE_SLACK, SL_FLAGGED, SL_TIMES
from ..simulation.kinds import DIAG_A, DIAG_DOMEGA_C, DIAG_E_OMEGA, DIAG_E_R, DIAG_OMEGA_C, DIAG_PSI, DIAG_SIZE
from ..simulation.soa import (
    _C_STAGE,
    BLOCK,
    CLOSED_LOOPS,
    _accelerations_rows,
    _accumulate,
    _body_rate_rows,
    _finish,
    _layout,
    _model_rows,
    _retract,
    _slack_check,
    _slopes,
    _v3,
    block_workspace,
    rows_shared,
)
from ..simulation.stepper import NONFINITE
from .attitude import (
    MIN_HEADING_SINE,
    MIN_THRUST_FRACTION,
    STATUS_B1D_PARALLEL,
    STATUS_PSI_BOUND,
    STATUS_THRUST_VANISHES,
    _axes_s,
    _errors_s,
    _moment_s,
    _thrust_axis_s,
    stop_outward,
)
from .geometric import (
    GEOMETRIC,
    H_ANTIWINDUP,
    H_B1D,
    H_C2,
    H_COS_LINK,
    H_EI_MAX,
    H_J,
    H_KI,
    H_KR,
    H_KW,
    H_KZ,
    H_M00G,
    H_PSI_MAX,
    H_SIGMA,
    H_THRUST,
    H_USE_EI,
    H_USE_EX,
    H_XD,
    STATUS_LINK_UP,
    _offsets,
)

# Indices into the tuple of row offsets of :func:`law_layout`.
(L_XS, L_XD, L_XDD, L_XDDD, L_ACC, L_JERK, L_AP, L_E, L_R, L_T, L_EP, L_DE, L_DR, L_DT, L_DEP, L_DAP, L_ZERO, L_A,
 L_AD, L_ADD, L_S, L_IN, L_DF, L_RATE, L_T1, L_T2, L_ZDOT, L_FTH, L_M, L_F, L_DIAG, L_STATUS, L_UP, L_ATT,
 L_END) = range(35)
# Offsets inside the attitude half's rows (L_ATT): R_c's columns b1, b2, b3, Omega_c, dOmega_c, e_R, e_Omega,
# R^T R_c Omega_c, Psi.
(AT_B1, AT_B2, AT_B3, AT_WC, AT_WCD, AT_ER, AT_EW, AT_AB, AT_PSI, AT_SIZE) = (0, 3, 6, 9, 12, 15, 18, 21, 24, 25)


@njit(inline="always")
def law_layout(n, L):
    """Row offsets of the law's rows from row ``L`` of a block workspace (indices ``L_*``), the last one the end.

    The linear state ``x = [x - x_d; C^T(e3 x q_i)]`` and its three derivatives (``N = 2 n + 3`` rows each), the
    model's accelerations and jerk (``6 + 3 n`` each, ``fast.accelerations_ws``'s layout), the tension solve's
    rows and its tangent's, a zero moment, ``A, dA/dt, d2A/dt2``, ``sat_sigma(e_x)`` (then its rates),
    ``inside``, ``dFth/dt``, ``(P BB)^T z1`` and two accumulators; then the outputs ``zdot (6), Fth (3), M (3),
    f, diag, status``, the link-up mark and the attitude half's intermediate rows (``AT_*``)."""
    N = 2 * n + 3
    na = 6 + 3 * n
    sizes = (N, N, N, N, na, na, 3, n, n, n, 1, n, n, n, 1, 3, 3, 3, 3, 3, 3, 3, 3, 3, 1, 1, 6, 3, 3, 1, DIAG_SIZE,
             1, 1, AT_SIZE)
    out = [L]
    for s in sizes:
        out.append(out[-1] + s)
    return (out[0], out[1], out[2], out[3], out[4], out[5], out[6], out[7], out[8], out[9], out[10], out[11],
            out[12], out[13], out[14], out[15], out[16], out[17], out[18], out[19], out[20], out[21], out[22],
            out[23], out[24], out[25], out[26], out[27], out[28], out[29], out[30], out[31], out[32], out[33],
            out[34])


@njit(cache=True, error_model="numpy")
def _rate_rows(Z, nb, o_pb, N, u, v, out):
    """``_rate_pb``: rows ``out .. out + 2`` get the first three components of ``(P BB)^T [u; v]`` (the rows of
    ``(P BB)^T`` at rows ``o_pb`` of the lanes' ``cp``; ``u, v`` rows of ``N``)."""
    for a in range(3):
        for b in range(nb):
            Z[out + a, b] = 0.0
    for j in range(N):
        for a in range(3):
            k1, k2 = o_pb + 2 * a * N + j, o_pb + (2 * a + 1) * N + j
            for b in range(nb):
                Z[out + a, b] += Z[k1, b] * Z[u + j, b] + Z[k2, b] * Z[v + j, b]


@njit(cache=True, error_model="numpy")
def _gain_rows(Z, nb, n, cpb, u, v, s, hover, out, t1, t2, shared):
    """``_gain_terms`` plus the feed-forward: rows ``out .. out + 2`` get ``F + (-K_x u - K_xd v - k_z s)`` with
    ``F = (0, 0, -M00 g)`` when ``hover`` (``eqn:A``), else 0 (its derivatives); ``t1, t2`` are accumulators.
    ``shared``: every lane's ``K_x, K_xd`` are lane 0's (:func:`shared_gains`), read once as scalars (the same
    products and sums; the lanes' gain rows, 6 N of them, are not streamed through the cache)."""
    N, o_kx, o_kxd, _, _ = _offsets(n)
    for a in range(3):
        for b in range(nb):
            Z[t1, b] = 0.0
            Z[t2, b] = 0.0
        k1, k2 = cpb + o_kx + a * N, cpb + o_kxd + a * N
        j = 0
        if shared:  # four terms a pass, added one by one in j's order (the same sums), the partial sums in registers
            while j + 4 <= N:
                g10, g11, g12, g13 = Z[k1 + j, 0], Z[k1 + j + 1, 0], Z[k1 + j + 2, 0], Z[k1 + j + 3, 0]
                g20, g21, g22, g23 = Z[k2 + j, 0], Z[k2 + j + 1, 0], Z[k2 + j + 2, 0], Z[k2 + j + 3, 0]
                for b in range(nb):
                    p1 = Z[t1, b] + g10 * Z[u + j, b]
                    p2 = Z[t2, b] + g20 * Z[v + j, b]
                    p1 = p1 + g11 * Z[u + j + 1, b]
                    p2 = p2 + g21 * Z[v + j + 1, b]
                    p1 = p1 + g12 * Z[u + j + 2, b]
                    p2 = p2 + g22 * Z[v + j + 2, b]
                    Z[t1, b] = p1 + g13 * Z[u + j + 3, b]
                    Z[t2, b] = p2 + g23 * Z[v + j + 3, b]
                j += 4
        while j < N:
            for b in range(nb):
                Z[t1, b] += (Z[k1 + j, 0] if shared else Z[k1 + j, b]) * Z[u + j, b]
                Z[t2, b] += (Z[k2 + j, 0] if shared else Z[k2 + j, b]) * Z[v + j, b]
            j += 1
        for b in range(nb):
            val = -Z[t1, b] - Z[t2, b] - Z[cpb + H_KZ, b] * Z[s + a, b]
            c = -Z[cpb + H_M00G, b] if hover and a == 2 else 0.0
            Z[out + a, b] = c + val


@njit(inline="always")
def shared_gains(Z, nb, n, cpb):
    """Whether the lanes ``0 .. nb - 1`` of a block share lane 0's ``K_x, K_xd`` (``cp`` at rows ``cpb``): the
    campaigns' usual case (gains fixed, or designed on the nominal model), which :func:`_gain_rows` then reads as
    scalars."""
    _, o_kx, _, o_pb, _ = _offsets(n)
    return rows_shared(Z, nb, cpb + o_kx, cpb + o_pb)


@njit(cache=True, error_model="numpy")
def _coordinate_rows(Z, nb, n, ys, cpb, order, acc, jerk, out):
    """Derivative ``order`` (0..3) of the linear state into rows ``out .. out + N - 1``: ``x - x_d`` (or the
    velocity, the model's acceleration, its jerk) and each link's ``C^T(e3 x q_i^(order))`` (``_plain``), ``q_i``'s
    derivatives by ``link_velocity``, ``link_acceleration`` and ``link_jerk`` from ``omega_i``'s (rows ``acc``,
    ``jerk``)."""
    for k in range(3):
        for b in range(nb):
            if order == 0:
                Z[out + k, b] = Z[ys + X_AT + k, b] - Z[cpb + H_XD + k, b]
            elif order == 1:
                Z[out + k, b] = Z[ys + V_AT + k, b] - 0.0
            elif order == 2:
                Z[out + k, b] = Z[acc + k, b] - 0.0
            else:
                Z[out + k, b] = Z[jerk + k, b] - 0.0
    for i in range(n):
        jq = ys + LINKS_START + 3 * i
        jw = jq + 3 * n
        for b in range(nb):
            q, w = _v3(Z, jq, b), _v3(Z, jw, b)
            dq = link_velocity(q, w)
            d = q if order == 0 else dq
            if order >= 2:
                dw = _v3(Z, acc + 6 + 3 * i, b)
                ddq = link_acceleration(q, w, dw, dq)
                d = ddq if order == 2 else link_jerk(q, w, dw, _v3(Z, jerk + 6 + 3 * i, b), dq, ddq)
            Z[out + 3 + 2 * i, b] = -d[1]
            Z[out + 4 + 2 * i, b] = d[0]


@njit(inline="always")
def _first_link(Z, b, pb, ft, qb, wb):
    """Lane ``b``'s non-rod force on the quadrotor ``F0 = Fth + m g e3 + Delta_x`` (N, ``fast._quadrotor_force``),
    ``q_1`` and ``dq_1/dt = omega_1 x q_1`` (tuples; ``Fth`` at rows ``ft``, the model at ``pb``, ``q_1`` at
    ``qb``, ``omega_1`` at ``wb``)."""
    F0 = (Z[ft, b] + Z[pb + P_DX, b], Z[ft + 1, b] + Z[pb + P_DX + 1, b],
          Z[ft + 2, b] + Z[pb + P_DX + 2, b] + Z[pb + P_MASS, b] * Z[pb + P_G, b])
    q1 = _v3(Z, qb, b)
    return F0, q1, link_velocity(q1, _v3(Z, wb, b))


@njit(cache=True, error_model="numpy")
def _tangent_rows(Z, nb, n, ys, pb, ft, dF, acc, out, lay):
    """``fast.accelerations_tangent`` for the lanes of a block: the jerk of the drag-free model (rows ``pb``) at
    the state (rows ``ys``) under ``Fth`` (rows ``ft``) along the motion (``dq_i/dt = omega_i x q_i``,
    ``domega_i/dt`` from rows ``acc``, ``dFth/dt`` from rows ``dF``) into rows ``out`` (``dout[3:6]`` zeroed): the
    Thomas algorithm and its tangent, step by step in the scalar code's order, on the law's solve rows."""
    _, ll0, im0, il0, dd0 = _link_offsets(n)
    e, r, T, ep, de, dr, dT, dep = (lay[L_E], lay[L_R], lay[L_T], lay[L_EP], lay[L_DE], lay[L_DR], lay[L_DT],
                                    lay[L_DEP])
    ap, dap = lay[L_AP], lay[L_DAP]
    qb = ys + LINKS_START
    wb = qb + 3 * n
    for i in range(n):
        j, k, v = qb + 3 * i, wb + 3 * i, acc + 6 + 3 * i
        for b in range(nb):
            q, w = _v3(Z, j, b), _v3(Z, k, b)
            qx, qy, qz = q
            cx, cy, cz = link_velocity(q, w)  # dq/dt = omega x q
            a = cross3(_v3(Z, v, b), q)  # d2q/dt2 = domega x q + omega x dq/dt, in the scalar code's order
            dcx = a[0] + w[1] * cz - w[2] * cy
            dcy = a[1] + w[2] * cx - w[0] * cz
            dcz = a[2] + w[0] * cy - w[1] * cx
            li = Z[pb + ll0 + i, b]
            Z[r + i, b] = li * (cx * cx + cy * cy + cz * cz)
            Z[dr + i, b] = li * (2.0 * (cx * dcx + cy * dcy + cz * dcz))
            if i + 1 < n:
                inv_mi = Z[pb + im0 + i, b]
                px, py, pz = _v3(Z, j + 3, b)
                ux, uy, uz = _v3(Z, k + 3, b)
                dpx = uy * pz - uz * py
                dpy = uz * px - ux * pz
                dpz = ux * py - uy * px
                Z[e + i, b] = (qx * px + qy * py + qz * pz) * inv_mi
                Z[de + i, b] = (cx * px + cy * py + cz * pz + qx * dpx + qy * dpy + qz * dpz) * inv_mi
            else:
                Z[e + i, b] = 0.0
                Z[de + i, b] = 0.0
    for b in range(nb):
        g, inv_m = Z[pb + P_G, b], Z[pb + P_INVM, b]
        F0, q1, d1 = _first_link(Z, b, pb, ft, qb, wb)
        F0x, F0y, F0z = F0
        q1x, q1y, q1z = q1
        d1x, d1y, d1z = d1
        Z[r, b] += g * q1z - (q1x * F0x + q1y * F0y + q1z * F0z) * inv_m
        Z[dr, b] += g * d1z - (d1x * F0x + d1y * F0y + d1z * F0z + q1x * Z[dF, b] + q1y * Z[dF + 1, b]
                               + q1z * Z[dF + 2, b]) * inv_m
        iden = 1.0 / Z[pb + dd0, b]
        Z[T, b] = Z[r, b] * iden
        Z[dT, b] = Z[dr, b] * iden
        Z[ep, b] = Z[e, b]
        Z[dep, b] = Z[de, b]
        Z[e, b] = -Z[e, b] * iden
        Z[de, b] = -Z[de, b] * iden
    for i in range(1, n):
        for b in range(nb):
            iden = 1.0 / (Z[pb + dd0 + i, b] + Z[ep, b] * Z[e + i - 1, b])
            ddenom = Z[dep, b] * Z[e + i - 1, b] + Z[ep, b] * Z[de + i - 1, b]
            Ti = (Z[r + i, b] + Z[ep, b] * Z[T + i - 1, b]) * iden
            Z[T + i, b] = Ti
            Z[dT + i, b] = (Z[dr + i, b] + Z[dep, b] * Z[T + i - 1, b] + Z[ep, b] * Z[dT + i - 1, b]
                            - Ti * ddenom) * iden
            epn, depn = Z[e + i, b], Z[de + i, b]
            Z[ep, b] = epn
            Z[dep, b] = depn
            ei = -epn * iden
            Z[e + i, b] = ei
            Z[de + i, b] = (-depn - ei * ddenom) * iden
    for i in range(n - 2, -1, -1):
        for b in range(nb):
            Z[dT + i, b] -= Z[de + i, b] * Z[T + i + 1, b] + Z[e + i, b] * Z[dT + i + 1, b]
            Z[T + i, b] -= Z[e + i, b] * Z[T + i + 1, b]
    for b in range(nb):
        inv_m = Z[pb + P_INVM, b]
        F0, q1, d1 = _first_link(Z, b, pb, ft, qb, wb)
        F0x, F0y, F0z = F0
        q1x, q1y, q1z = q1
        d1x, d1y, d1z = d1
        T0, dT0 = Z[T, b], Z[dT, b]
        Z[ap, b] = (F0x + T0 * q1x) * inv_m
        Z[ap + 1, b] = (F0y + T0 * q1y) * inv_m
        Z[ap + 2, b] = (F0z + T0 * q1z) * inv_m
        Z[dap, b] = (Z[dF, b] + dT0 * q1x + T0 * d1x) * inv_m
        Z[dap + 1, b] = (Z[dF + 1, b] + dT0 * q1y + T0 * d1y) * inv_m
        Z[dap + 2, b] = (Z[dF + 2, b] + dT0 * q1z + T0 * d1z) * inv_m
        for a in range(3):
            Z[out + a, b] = Z[dap + a, b]
            Z[out + 3 + a, b] = 0.0
    for i in range(n):
        j, k = qb + 3 * i, wb + 3 * i
        for b in range(nb):
            inv_mi = Z[pb + im0 + i, b]
            g = Z[pb + P_G, b]
            qx, qy, qz = _v3(Z, j, b)
            wx, wy, wz = _v3(Z, k, b)
            cx = wy * qz - wz * qy
            cy = wz * qx - wx * qz
            cz = wx * qy - wy * qx
            Ti, dTi = Z[T + i, b], Z[dT + i, b]
            aix = -Ti * qx * inv_mi
            aiy = -Ti * qy * inv_mi
            aiz = -Ti * qz * inv_mi + g
            daix = (-dTi * qx - Ti * cx) * inv_mi
            daiy = (-dTi * qy - Ti * cy) * inv_mi
            daiz = (-dTi * qz - Ti * cz) * inv_mi
            if i + 1 < n:
                px, py, pz = _v3(Z, j + 3, b)
                ux, uy, uz = _v3(Z, k + 3, b)
                dpx = uy * pz - uz * py
                dpy = uz * px - ux * pz
                dpz = ux * py - uy * px
                Tn, dTn = Z[T + i + 1, b], Z[dT + i + 1, b]
                aix += Tn * px * inv_mi
                aiy += Tn * py * inv_mi
                aiz += Tn * pz * inv_mi
                daix += (dTn * px + Tn * dpx) * inv_mi
                daiy += (dTn * py + Tn * dpy) * inv_mi
                daiz += (dTn * pz + Tn * dpz) * inv_mi
            inv_l = Z[pb + il0 + i, b]
            ddx = (aix - Z[ap, b]) * inv_l
            ddy = (aiy - Z[ap + 1, b]) * inv_l
            ddz = (aiz - Z[ap + 2, b]) * inv_l
            dddx = (daix - Z[dap, b]) * inv_l
            dddy = (daiy - Z[dap + 1, b]) * inv_l
            dddz = (daiz - Z[dap + 2, b]) * inv_l
            o = out + 6 + 3 * i
            Z[o, b] = cy * ddz - cz * ddy + qy * dddz - qz * dddy
            Z[o + 1, b] = cz * ddx - cx * ddz + qz * dddx - qx * dddz
            Z[o + 2, b] = cx * ddy - cy * ddx + qx * dddy - qy * dddx
            Z[ap, b], Z[ap + 1, b], Z[ap + 2, b] = aix, aiy, aiz
            Z[dap, b], Z[dap + 1, b], Z[dap + 2, b] = daix, daiy, daiz


@njit(cache=True, error_model="numpy")
def _integral_rows(Z, nb, cpb, zr, lay):
    """``e_x``'s part (``eqn:exterm``): ``sat_sigma(e_x)``, ``inside`` and ``de_x/dt`` (stopped outward beyond
    ``sigma`` with anti-windup) from the rate at rows ``L_RATE``, per lane as the scalar law (``use_ex`` a
    select); a lane marked link-up keeps its ``zdot``."""
    s, ins, rt, zd, up = lay[L_S], lay[L_IN], lay[L_RATE], lay[L_ZDOT], lay[L_UP]
    for b in range(nb):
        sigma = Z[cpb + H_SIGMA, b]
        use_ex = Z[cpb + H_USE_EX, b] > 0.5
        antiwindup = Z[cpb + H_ANTIWINDUP, b] > 0.5
        keep = Z[up, b] != 0.0
        for k in range(3):
            zk, rk = Z[zr + k, b], Z[rt + k, b]
            if use_ex:
                Z[s + k, b] = min(sigma, max(-sigma, zk))
                Z[ins + k, b] = 1.0 if -sigma < zk < sigma else 0.0
                v = stop_outward(zk, rk, sigma) if antiwindup else rk
            else:
                Z[s + k, b] = 0.0
                Z[ins + k, b] = 0.0
                v = 0.0
            Z[zd + k, b] = Z[zd + k, b] if keep else v


@njit(cache=True, error_model="numpy")
def _thrust_rows(Z, nb, ys, lay):
    """``diag``'s ``A``, the thrust ``f = -A . R e3`` (``eqn:fi``) and ``Fth = -f R e3``, for the lanes not marked
    link-up (whose ``Fth`` and ``diag`` are kept; their ``f`` is 0, the scalar law's return)."""
    A, ft, fr, dg, up = lay[L_A], lay[L_FTH], lay[L_F], lay[L_DIAG], lay[L_UP]
    for b in range(nb):
        keep = Z[up, b] != 0.0
        Av = _v3(Z, A, b)
        b3 = (Z[ys + R_AT + 2, b], Z[ys + R_AT + 5, b], Z[ys + R_AT + 8, b])
        f = -dot3(Av, b3)
        Z[fr, b] = 0.0 if keep else f
        for k in range(3):
            Z[dg + DIAG_A + k, b] = Z[dg + DIAG_A + k, b] if keep else Av[k]
            Z[ft + k, b] = Z[ft + k, b] if keep else -f * b3[k]


@njit(cache=True, error_model="numpy")
def _thrust_rate_rows(Z, nb, ys, lay):
    """``dFth/dt = -(df/dt) R e3 - f d(R e3)/dt`` with ``df/dt = -dA/dt . R e3 - A . d(R e3)/dt``."""
    A, Ad, dF = lay[L_A], lay[L_AD], lay[L_DF]
    for b in range(nb):
        b3 = (Z[ys + R_AT + 2, b], Z[ys + R_AT + 5, b], Z[ys + R_AT + 8, b])
        Ox, Oy = Z[ys + OMEGA_AT, b], Z[ys + OMEGA_AT + 1, b]
        b3d = (Z[ys + R_AT, b] * Oy - Z[ys + R_AT + 1, b] * Ox, Z[ys + R_AT + 3, b] * Oy - Z[ys + R_AT + 4, b] * Ox,
               Z[ys + R_AT + 6, b] * Oy - Z[ys + R_AT + 7, b] * Ox)
        f = -dot3(_v3(Z, A, b), b3)
        fd = -dot3(_v3(Z, Ad, b), b3) - dot3(_v3(Z, A, b), b3d)
        for k in range(3):
            Z[dF + k, b] = -fd * b3[k] - f * b3d[k]


@njit(inline="always")
def _put3(Z, r, b, v):
    Z[r, b], Z[r + 1, b], Z[r + 2, b] = v[0], v[1], v[2]


@njit(inline="always")
def _select3(Z, r, b, v, write):
    """Rows ``r .. r + 2`` of lane ``b`` get the 3-tuple ``v`` if ``write``, else keep theirs."""
    o0, o1, o2 = Z[r, b], Z[r + 1, b], Z[r + 2, b]
    Z[r, b] = v[0] if write else o0
    Z[r + 1, b] = v[1] if write else o1
    Z[r + 2, b] = v[2] if write else o2


@njit(cache=True, error_model="numpy")
def _attitude_rows(Z, nb, ys, zr, cpb, lay):
    """``attitude_loop`` for every lane, branch-free: ``R_c`` and its exact rates, the errors, the moment of
    ``eqn:Mi`` and ``de_I/dt`` (``eqn:integralterm``), the attitude diagnostics and the status.

    Every lane evaluates the whole attitude half (the inlined scalar kernels ``_thrust_axis_s``, ``_axes_s``,
    ``_errors_s``, ``_moment_s``, ``stop_outward``: the same operations in the same order) and the statuses select
    what is written, as ``attitude_loop``'s early returns do: link up, thrust vanishing or ``b1d`` parallel write
    the status only; the ``Psi`` bound writes the diagnostics too, not the moment or ``de_I/dt``. A lane past a
    status may compute NaN or inf (divisions by a vanishing norm, ``error_model="numpy"``), never selected. Four
    lane loops, the intermediate values in the rows ``AT_*``: one loop doing it all is not vectorised by LLVM (its
    dependence analysis gives up on so many rows), each of these is (with the vectoriser thresholds that
    :mod:`cablequad._numba_cache` sets)."""
    A, Ad, Add, zd, mo, dg, st, up, at = (lay[L_A], lay[L_AD], lay[L_ADD], lay[L_ZDOT], lay[L_M], lay[L_DIAG],
                                          lay[L_STATUS], lay[L_UP], lay[L_ATT])
    o, j = ys + R_AT, cpb + H_J
    for b in range(nb):  # R_c and its rates; the statuses of the link domain, the thrust and the heading
        Av = _v3(Z, A, b)
        b1d = _v3(Z, cpb + H_B1D, b)
        b3, b3d, b3dd = _thrust_axis_s(Av, _v3(Z, Ad, b), _v3(Z, Add, b))
        c = cross3(b3, b1d)
        b1, b2, b3, Wc, Wcd = _axes_s(b3, b3d, b3dd, b1d, c)
        _put3(Z, at + AT_B1, b, b1)
        _put3(Z, at + AT_B2, b, b2)
        _put3(Z, at + AT_B3, b, b3)
        _put3(Z, at + AT_WC, b, Wc)
        _put3(Z, at + AT_WCD, b, Wcd)
        Z[st, b] = (STATUS_LINK_UP if Z[up, b] != 0.0
                    else STATUS_THRUST_VANISHES if np.sqrt(dot3(Av, Av)) < MIN_THRUST_FRACTION * Z[cpb + H_THRUST, b]
                    else STATUS_B1D_PARALLEL if np.sqrt(dot3(c, c)) < MIN_HEADING_SINE else 0)
    for b in range(nb):  # the errors
        R = (Z[o, b], Z[o + 1, b], Z[o + 2, b], Z[o + 3, b], Z[o + 4, b], Z[o + 5, b], Z[o + 6, b], Z[o + 7, b],
             Z[o + 8, b])
        eR, eW, psi, ab = _errors_s(R, _v3(Z, ys + OMEGA_AT, b), _v3(Z, at + AT_B1, b), _v3(Z, at + AT_B2, b),
                                    _v3(Z, at + AT_B3, b), _v3(Z, at + AT_WC, b))
        _put3(Z, at + AT_ER, b, eR)
        _put3(Z, at + AT_EW, b, eW)
        _put3(Z, at + AT_AB, b, ab)
        Z[at + AT_PSI, b] = psi
    for b in range(nb):  # the diagnostics where no status came before; the Psi bound
        seen = Z[st, b] == 0.0
        psi, old = Z[at + AT_PSI, b], Z[dg + DIAG_PSI, b]
        Z[dg + DIAG_PSI, b] = psi if seen else old
        _select3(Z, dg + DIAG_E_R, b, _v3(Z, at + AT_ER, b), seen)
        _select3(Z, dg + DIAG_E_OMEGA, b, _v3(Z, at + AT_EW, b), seen)
        _select3(Z, dg + DIAG_OMEGA_C, b, _v3(Z, at + AT_WC, b), seen)
        _select3(Z, dg + DIAG_DOMEGA_C, b, _v3(Z, at + AT_WCD, b), seen)
        psi_max, status = Z[cpb + H_PSI_MAX, b], Z[st, b]
        Z[st, b] = STATUS_PSI_BOUND if seen and psi_max > 0.0 and psi >= psi_max else status
    for b in range(nb):  # the moment and de_I/dt where no status came before
        R = (Z[o, b], Z[o + 1, b], Z[o + 2, b], Z[o + 3, b], Z[o + 4, b], Z[o + 5, b], Z[o + 6, b], Z[o + 7, b],
             Z[o + 8, b])
        use_i = Z[cpb + H_USE_EI, b] > 0.5
        antiwindup = Z[cpb + H_ANTIWINDUP, b] > 0.5
        zI = _v3(Z, zr + 3, b)
        eI = (zI[0] if use_i else 0.0, zI[1] if use_i else 0.0, zI[2] if use_i else 0.0)
        J = (Z[j, b], Z[j + 1, b], Z[j + 2, b], Z[j + 3, b], Z[j + 4, b], Z[j + 5, b], Z[j + 6, b], Z[j + 7, b],
             Z[j + 8, b])
        eR, eW = _v3(Z, at + AT_ER, b), _v3(Z, at + AT_EW, b)
        kI = Z[cpb + H_KI, b]
        Mv = _moment_s(R, _v3(Z, ys + OMEGA_AT, b), _v3(Z, at + AT_B1, b), _v3(Z, at + AT_B2, b),
                       _v3(Z, at + AT_B3, b), _v3(Z, at + AT_AB, b), _v3(Z, at + AT_WCD, b), J, Z[cpb + H_KR, b],
                       Z[cpb + H_KW, b], kI if use_i else 0.0, eI, eR, eW)
        c2, eI_max = Z[cpb + H_C2, b], Z[cpb + H_EI_MAX, b]
        done = Z[st, b] == 0.0
        _select3(Z, mo, b, Mv, done)
        r = ((eW[0] + c2 * eR[0]) if use_i else 0.0, (eW[1] + c2 * eR[1]) if use_i else 0.0,
             (eW[2] + c2 * eR[2]) if use_i else 0.0)
        _select3(Z, zd + 3, b, (stop_outward(zI[0], r[0], eI_max) if antiwindup else r[0],
                                stop_outward(zI[1], r[1], eI_max) if antiwindup else r[1],
                                stop_outward(zI[2], r[2], eI_max) if antiwindup else r[2]), done)


@njit(cache=True, error_model="numpy")
def law_block(Z, nb, n, ys, zr, cpb, L, shared):
    """The geometric set-point law for the lanes ``0 .. nb - 1`` of the block workspace ``Z``.

    The state at rows ``ys`` (:mod:`cablequad.model.state`'s flat layout), ``z = [e_x, e_I]`` at rows ``zr``,
    the lanes' ``cp`` (``control.geometric._pack``'s layout, at least its first ``o_p + P_LINKS + 5 n + 1``
    entries) at rows ``cpb``, the law's rows from ``L`` (:func:`law_layout`). Writes the outputs rows (``zdot,
    Fth, M, f, diag, status``) as :func:`~cablequad.control.geometric.geometric_law` writes its outputs and
    returns, lane by lane, and leaves the model's accelerations under ``Fth`` (``M = 0``) at rows ``L_ACC`` and its
    tensions at rows ``L_T`` (what :func:`_closed_step` reuses as the plant's when the model is the plant's).
    ``shared``: the lanes share lane 0's gains (:func:`shared_gains`)."""
    lay = law_layout(n, L)
    N, _, _, o_pb, o_p = _offsets(n)
    up = lay[L_UP]
    xs, xd, xdd, xddd, acc, jerk = lay[L_XS], lay[L_XD], lay[L_XDD], lay[L_XDDD], lay[L_ACC], lay[L_JERK]
    for b in range(nb):
        Z[up, b] = 0.0
    for i in range(n):  # the links' domain (max_link_angle): cos of q_i's angle to e3
        for b in range(nb):
            Z[up, b] = 1.0 if Z[ys + LINKS_START + 3 * i + 2, b] < Z[cpb + H_COS_LINK, b] else Z[up, b]
    _coordinate_rows(Z, nb, n, ys, cpb, 0, acc, jerk, xs)
    _coordinate_rows(Z, nb, n, ys, cpb, 1, acc, jerk, xd)
    _rate_rows(Z, nb, cpb + o_pb, N, xs, xd, lay[L_RATE])
    _integral_rows(Z, nb, cpb, zr, lay)
    _gain_rows(Z, nb, n, cpb, xs, xd, lay[L_S], True, lay[L_A], lay[L_T1], lay[L_T2], shared)
    _thrust_rows(Z, nb, ys, lay)
    z3 = lay[L_ZERO]
    for k in range(3):
        for b in range(nb):
            Z[z3 + k, b] = 0.0
    _accelerations_rows(Z, nb, n, ys, cpb + o_p, lay[L_FTH], z3, acc, acc + 3, acc + 6, lay[L_AP], lay[L_E],
                        lay[L_R], lay[L_T], lay[L_EP])
    _coordinate_rows(Z, nb, n, ys, cpb, 2, acc, jerk, xdd)
    s, ins, zd = lay[L_S], lay[L_IN], lay[L_ZDOT]
    for k in range(3):  # d sat(e_x)/dt = inside de_x/dt
        for b in range(nb):
            Z[s + k, b] = Z[ins + k, b] * Z[zd + k, b]
    _gain_rows(Z, nb, n, cpb, xd, xdd, s, False, lay[L_AD], lay[L_T1], lay[L_T2], shared)
    _thrust_rate_rows(Z, nb, ys, lay)
    _tangent_rows(Z, nb, n, ys, cpb + o_p, lay[L_FTH], lay[L_DF], acc, jerk, lay)
    _coordinate_rows(Z, nb, n, ys, cpb, 3, acc, jerk, xddd)
    rt = lay[L_RATE]
    _rate_rows(Z, nb, cpb + o_pb, N, xd, xdd, rt)
    for k in range(3):  # d2 sat(e_x)/dt2 = inside d2e_x/dt2 (zero without e_x)
        for b in range(nb):
            Z[s + k, b] = Z[ins + k, b] * Z[rt + k, b] if Z[cpb + H_USE_EX, b] > 0.5 else 0.0
    _gain_rows(Z, nb, n, cpb, xdd, xddd, s, False, lay[L_ADD], lay[L_T1], lay[L_T2], shared)
    _attitude_rows(Z, nb, ys, zr, cpb, lay)


@njit(inline="always")
def _cp_rows(n):
    return _offsets(n)[4] + _model_rows(n)


def cp_rows(n: int) -> int:
    """Rows of a lane's ``cp`` the block law reads: the header, gains, ``(P BB)^T`` and the drag-free model."""
    return int(_cp_rows(n))


@njit(cache=True, error_model="numpy")
def geometric_law_soa(CP, Y, Zs, n, ZDOT, FTH, MOM, F, DIAG, STATUS):
    """The geometric set-point law for ``B`` lanes, component-major arrays (column ``b`` is lane ``b``).

    ``CP`` (at least :func:`cp_rows` rows), ``Y`` (``18 + 6 n``), ``Zs`` (6) are read; ``ZDOT`` (6), ``FTH``
    (3), ``MOM`` (3), ``DIAG`` (``DIAG_SIZE``) are written where the scalar law writes (their other entries
    kept), ``F`` and ``STATUS`` always: lane ``b`` as ``geometric_law(CP[:, b], t, Y[:, b], Zs[:, b], n, ...,
    False, ...)``, bit for bit, in blocks of ``BLOCK`` lanes."""
    B = Y.shape[1]
    ny = Y.shape[0]
    ncp = CP.shape[0]
    zr, cpb = ny, ny + 6
    L = cpb + ncp
    lay = law_layout(n, L)
    Z = block_workspace(lay[L_END], BLOCK)
    zd, ft, mo, fr, dg, st = lay[L_ZDOT], lay[L_FTH], lay[L_M], lay[L_F], lay[L_DIAG], lay[L_STATUS]
    for b0 in range(0, B, BLOCK):
        nb = min(BLOCK, B - b0)
        for j in range(ny):
            for b in range(nb):
                Z[j, b] = Y[j, b0 + b]
        for j in range(ncp):
            for b in range(nb):
                Z[cpb + j, b] = CP[j, b0 + b]
        for b in range(nb):
            for k in range(6):
                Z[zr + k, b] = Zs[k, b0 + b]
                Z[zd + k, b] = ZDOT[k, b0 + b]
            for k in range(3):
                Z[ft + k, b] = FTH[k, b0 + b]
                Z[mo + k, b] = MOM[k, b0 + b]
            for k in range(DIAG_SIZE):
                Z[dg + k, b] = DIAG[k, b0 + b]
        law_block(Z, nb, n, 0, zr, cpb, L, shared_gains(Z, nb, n, cpb))
        for b in range(nb):
            for k in range(6):
                ZDOT[k, b0 + b] = Z[zd + k, b]
            for k in range(3):
                FTH[k, b0 + b] = Z[ft + k, b]
                MOM[k, b0 + b] = Z[mo + k, b]
            for k in range(DIAG_SIZE):
                DIAG[k, b0 + b] = Z[dg + k, b]
            F[b0 + b] = Z[fr, b]
            STATUS[b0 + b] = int(Z[st, b])


# ---- the closed loop: RKMK4 with the law at every stage, and the run loop of simulation.loop._run_steps -------------
@njit(inline="always")
def closed_layout(n, ncp):
    """Rows after the plant's (:func:`cablequad.simulation.soa._layout`): ``z`` at the step's start, the stage's
    ``z``, its last slope and the slopes' sum (6 each), the first stage's tensions (``n``), the lanes' ``cp``
    (``ncp``), then the law's rows (:func:`law_layout`) and the end."""
    zb = _layout(n)[-1]
    zs, kz, kzs, t0r = zb + 6, zb + 12, zb + 18, zb + 24
    cpb = t0r + n
    L = cpb + ncp
    return zb, zs, kz, kzs, t0r, cpb, L, law_layout(n, L)[L_END]


@njit(inline="always")
def model_is_plant(Z, nb, n, pb, cpb):
    """Whether every lane of a block runs the law on its plant's own model (``derivative_model = "plant"`` on a
    drag-free plant: the model rows of its ``cp``, at rows ``cpb``, equal the plant's at rows ``pb``, bit for bit),
    so that the law's accelerations and tensions at a stage are the plant's there (:func:`_closed_step`)."""
    o_p = _offsets(n)[4]
    for j in range(_model_rows(n)):
        for b in range(nb):
            if Z[cpb + o_p + j, b] != Z[pb + j, b]:
                return False
    return True


@njit(cache=True, error_model="numpy")
def _closed_step(Z, nb, n, ncp, h, k, b0, status, slack_t, slack_link, t0, yv, Fv, Pv, shared, same, fresh):
    """One RKMK4 step (``integrators.rkmk4_step`` with the law at every stage, ``z`` and the work integrated with
    the plant) of the block's live lanes from ``t = k h``. A lane whose law returns a status at a stage, or whose
    stage finds a compressed rod (``stop``), stops there with its state, ``z`` and work those of the step's start
    (``status``, and for slack ``slack_t, slack_link``); the others take the step (a non-finite result too: row
    ``chk`` is 0 for a lane whose new state and ``z`` are finite, NaN otherwise, and the caller checks it).

    ``shared``: the lanes share their gains (:func:`shared_gains`). ``same``: every lane's law model is its plant
    (:func:`model_is_plant`), so the plant's accelerations are the law's (the same function on the same rows and
    ``Fth``), copied, and only ``dOmega`` (which alone depends on ``M``) is computed. ``fresh``: the law's rows
    already hold the law at the step's start (the caller evaluated it there to record a sample), so the first
    stage does not evaluate it again. Either way every lane's numbers are those of the full computation."""
    yb, ys, kp, ks, _, pb, fm, ft, ap, ee, rr, tt, ep, _, wk, live, chk, _ = _layout(n)
    zb, zs, kz, kzs, t0r, cpb, L, _ = closed_layout(n, ncp)
    lay = law_layout(n, L)
    lzd, lft, lmo, lst, lacc, lT = lay[L_ZDOT], lay[L_FTH], lay[L_M], lay[L_STATUS], lay[L_ACC], lay[L_T]
    ny = LINKS_START + 6 * n
    na = A_PHI + 6 * n + 1
    for s in range(4):
        ch = _C_STAGE[s] * h
        if s == 0:
            for j in range(ny):
                for b in range(nb):
                    Z[ys + j, b] = Z[yb + j, b]
        else:
            _retract(Z, nb, n, kp, ch)
        for j in range(6):  # retract's z0 + th (th = 0 at the first stage)
            for b in range(nb):
                Z[zs + j, b] = Z[zb + j, b] + (0.0 if s == 0 else ch * Z[kz + j, b])
        if not (fresh and s == 0):
            law_block(Z, nb, n, ys, zs, cpb, L, shared)
        for b in range(nb):
            if Z[live, b] != 0.0 and Z[lst, b] != 0.0:  # the law left its domain: the step is not taken
                Z[live, b] = 0.0
                status[b0 + b] = int(Z[lst, b])
            for j in range(3):
                Z[ft + j, b] = Z[lft + j, b]
                Z[fm + 1 + j, b] = Z[lmo + j, b]
        if same:
            for j in range(3):
                for b in range(nb):
                    Z[kp + A_V + j, b] = Z[lacc + j, b]
            for j in range(3 * n):
                for b in range(nb):
                    Z[kp + A_PHI + 3 * n + j, b] = Z[lacc + 6 + j, b]
            for i in range(n):
                for b in range(nb):
                    Z[tt + i, b] = Z[lT + i, b]
            _body_rate_rows(Z, nb, ys, pb, fm + 1, kp + A_OMEGA)
        else:
            _accelerations_rows(Z, nb, n, ys, pb, ft, fm + 1, kp + A_V, kp + A_OMEGA, kp + A_PHI + 3 * n, ap, ee,
                                rr, tt, ep)
        if s == 0:  # stage 1's tensions: those of a sample taken at t
            for i in range(n):
                for b in range(nb):
                    Z[t0r + i, b] = Z[tt + i, b]
        _slack_check(Z, nb, n, t0, k, h, ch, b0, status, slack_t, slack_link, yv, Fv, Pv)
        _slopes(Z, nb, n, s == 0)
        for j in range(6):
            for b in range(nb):
                Z[kz + j, b] = Z[lzd + j, b]
        _accumulate(Z, nb, s, kz, kzs, 6)
        _accumulate(Z, nb, s, kp, ks, na)
    _finish(Z, nb, n, h)
    for j in range(ny):  # the live lanes take the new state, the others keep theirs
        for b in range(nb):
            Z[yb + j, b] = Z[ys + j, b] if Z[live, b] != 0.0 else Z[yb + j, b]
    for j in range(6):
        for b in range(nb):
            Z[zb + j, b] = Z[zb + j, b] + h / 6.0 * Z[kzs + j, b] if Z[live, b] != 0.0 else Z[zb + j, b]
    for j in range(6):  # row chk (0 for a finite stage point, NaN otherwise, by _finish): z's too
        for b in range(nb):
            Z[chk, b] += Z[zb + j, b] * 0.0
    for b in range(nb):
        Z[wk, b] = Z[wk, b] + h / 6.0 * Z[ks + na - 1, b] if Z[live, b] != 0.0 else Z[wk, b]


#: Lanes a block of the closed-loop run holds at most (its workspace ``Z[rows, RUN_BLOCK]``, 767 rows for n = 5:
#: 1.6 MB, within a core's L2 on this machine).
RUN_BLOCK = 256


@njit(cache=True, error_model="numpy")
def _run_block(k0, k1, k_final, h, spo, n, Y, ZC, WORK, PL, CP, oy, oz, ow, of, ou, oM, od, oT, status, k_stop,
               slack, lanes, Z, yv, Fv, Pv, tws):
    """``simulation.loop._run_steps`` with ``ctrl_every = 0`` for the running lanes ``lanes`` (at most ``RUN_BLOCK``
    of them, in order; rows of the batch's arrays, lane-major as :func:`~cablequad.simulation.batch.run_batch`
    stacks them).

    The block's slots hold its running lanes only: when lanes stop, the others move down to fill the gaps (their
    columns copied whole), so that a stopped lane costs nothing in the steps after (``slot`` maps a slot to its
    lane)."""
    ny, npb, ncp = Y.shape[1], _model_rows(n), _cp_rows(n)
    yb, _, _, _, _, pb, _, _, _, _, _, _, _, _, wk, live, chk, _ = _layout(n)
    zb, _, _, _, t0r, cpb, L, rows = closed_layout(n, ncp)
    lay = law_layout(n, L)
    lft, lmo, lf, ldg, lst = lay[L_FTH], lay[L_M], lay[L_F], lay[L_DIAG], lay[L_STATUS]
    nb = 0
    slot = np.empty(RUN_BLOCK, dtype=np.int64)
    for g in lanes:
        slot[nb] = g
        Z[live, nb] = 1.0
        for j in range(ny):
            Z[yb + j, nb] = Y[g, j]
        for j in range(6):
            Z[zb + j, nb] = ZC[g, j]
        for j in range(npb):
            Z[pb + j, nb] = PL[g, j]
        for j in range(ncp):
            Z[cpb + j, nb] = CP[g, j]
        Z[wk, nb] = WORK[g, 0]
        k_stop[g] = min(k1, k_final)
        nb += 1
    # what the block's lanes share, checked once: the lanes left after a compaction are a subset, for which it holds
    shared, same = shared_gains(Z, nb, n, cpb), model_is_plant(Z, nb, n, pb, cpb)
    st = np.zeros(RUN_BLOCK, dtype=np.int64)  # the step's stops, by slot
    slack_t = np.full(RUN_BLOCK, np.nan)
    slack_link = np.full(RUN_BLOCK, -1)
    t0 = np.zeros(RUN_BLOCK)
    was = np.empty(RUN_BLOCK)
    pending = -1
    for k in range(k0, min(k1, k_final) + 1):
        if nb == 0:
            break
        fresh = k % spo == 0
        if fresh:
            law_block(Z, nb, n, yb, zb, cpb, L, shared)
            i = k // spo
            for b in range(nb):
                g = slot[b]
                if Z[lst, b] != 0.0:
                    Z[live, b] = 0.0
                    status[g], k_stop[g] = int(Z[lst, b]), k
                    continue
                for j in range(ny):
                    oy[g, i, j] = Z[yb + j, b]
                for j in range(DIAG_SIZE):
                    od[g, i, j] = Z[ldg + j, b]
                ow[g, i] = Z[wk, b]
                for j in range(6):
                    oz[g, i, j] = Z[zb + j, b]
                of[g, i] = Z[lf, b]
                for j in range(3):
                    ou[g, i, j] = Z[lft + j, b]
                    oM[g, i, j] = Z[lmo + j, b]
            pending = i
        if k == k1 or k == k_final:
            if pending >= 0:  # no step follows in this call: the tensions by the dynamics' own solve
                for b in range(nb):
                    if Z[live, b] != 0.0:
                        for j in range(ny):
                            yv[j] = Z[yb + j, b]
                        for j in range(npb):
                            Pv[j] = Z[pb + j, b]
                        for j in range(3):
                            Fv[j] = Z[lft + j, b]
                        _, T = _solve_tensions(yv, Fv, Pv, n, tws)
                        for j in range(n):
                            oT[slot[b], pending, j] = T[j]
            break
        for b in range(nb):
            was[b] = Z[live, b]
        _closed_step(Z, nb, n, ncp, h, k, 0, st, slack_t, slack_link, t0, yv, Fv, Pv, shared, same, fresh)
        for b in range(nb):
            g = slot[b]
            if was[b] == 0.0:
                continue
            if pending >= 0:
                for j in range(n):
                    oT[g, pending, j] = Z[t0r + j, b]
            if Z[live, b] == 0.0:  # stopped in this step (law or slack), at its start
                status[g], k_stop[g] = st[b], k
                if st[b] == CABLE_SLACK:
                    slack[g, SL_TIMES + slack_link[b]] = slack_t[b]
                    slack[g, SL_FLAGGED] = 1.0
                continue
            if Z[chk, b] != 0.0:  # the new state or z is not finite (_closed_step's check row)
                Z[live, b] = 0.0
                status[g], k_stop[g] = NONFINITE, k + 1
        pending = -1
        nb = _compact(Z, nb, rows, live, slot, yb, zb, wk, ny, Y, ZC, WORK)
    _compact(Z, nb, rows, live, slot, yb, zb, wk, ny, Y, ZC, WORK)
    for b in range(nb):
        _store(Z, b, slot[b], yb, zb, wk, ny, Y, ZC, WORK)


@njit(inline="always")
def _store(Z, b, g, yb, zb, wk, ny, Y, ZC, WORK):
    """Slot ``b``'s state, ``z`` and work into lane ``g``'s rows of the batch's arrays."""
    for j in range(ny):
        Y[g, j] = Z[yb + j, b]
    for j in range(6):
        ZC[g, j] = Z[zb + j, b]
    WORK[g, 0] = Z[wk, b]


@njit(cache=True, error_model="numpy")
def _compact(Z, nb, rows, live, slot, yb, zb, wk, ny, Y, ZC, WORK):
    """Store the stopped lanes of slots ``0 .. nb - 1`` and move the running ones down over them (whole columns,
    in order); returns the running lanes' count."""
    p = 0
    for b in range(nb):
        if Z[live, b] == 0.0:
            _store(Z, b, slot[b], yb, zb, wk, ny, Y, ZC, WORK)
            continue
        if p != b:
            for j in range(rows):
                Z[j, p] = Z[j, b]
            slot[p] = slot[b]
        p += 1
    return p


def _closed_entry(parallel: bool):
    def run(k0, k1, k_final, h, spo, n, Y, ZC, WORK, PL, CP, oy, oz, ow, of, ou, oM, od, oT, active, status,
            k_stop, slack, threads):
        rows = closed_layout(n, _cp_rows(n))[-1]
        ny = Y.shape[1]
        running = np.nonzero(active)[0]
        count = running.size
        # the running lanes, regrouped at every call into the fewest blocks: on one thread full ones (the last
        # holds the rest: a lane-step costs less in a fuller block), else at least one a thread, shared evenly
        blocks = max(min(threads, count), (count + RUN_BLOCK - 1) // RUN_BLOCK)
        size = RUN_BLOCK if threads == 1 else (count + blocks - 1) // max(blocks, 1)
        for block in prange(blocks):
            _run_block(k0, k1, k_final, h, spo, n, Y, ZC, WORK, PL, CP, oy, oz, ow, of, ou, oM, od, oT, status,
                       k_stop, slack, running[block * size:min(count, (block + 1) * size)],
                       block_workspace(rows, RUN_BLOCK), np.empty(ny), np.empty(3), np.empty(_model_rows(n)),
                       np.empty(3 * n))

    name = f"soa_geometric_run{'_parallel' if parallel else ''}"
    return njit(cache=True, parallel=parallel, error_model="numpy")(variant(run, name))


_RUNS = {False: _closed_entry(False), True: _closed_entry(True)}


def run_lanes(k0, k1, k_final, h, spo, n, Y, ZC, WORK, P, CP, outs, active, status, k_stop, slack, parallel):
    """Internal: steps ``k0 .. k1`` of :func:`~cablequad.simulation.batch.run_batch`'s loop for every active lane
    of the geometric set-point law (``ctrl_every = 0``, drag-free, ``on_slack = "stop"``), structure of arrays,
    each lane as ``simulation.loop._run_steps`` (the recorded samples, tensions, statuses, stop steps and slack
    records). ``P`` and ``CP`` are the stacked lane-major models and parameters (at least ``P_LINKS + 5 n + 1``
    and :func:`cp_rows` columns)."""
    threads = numba.get_num_threads() if parallel else 1
    _RUNS[bool(parallel)](k0, k1, k_final, h, spo, n, Y, ZC, WORK, P, CP, outs.y, outs.z, outs.work, outs.f, outs.u,
                          outs.M, outs.diag, outs.tension, active, status, k_stop, slack, threads)


CLOSED_LOOPS[GEOMETRIC.code] = run_lanes
