"""Structure-of-arrays RKMK4: B drag-free plants of the same n links under held inputs, vectorised across the batch.

:func:`advance_held` is :func:`~cablequad.simulation.integrators.rkmk4_step` with the open-loop kind (thrust ``f``
along ``-R e3`` at every stage, ``eqn:xddot``; body moment ``M``, ``eqn:Wdot``), applied to B lanes at once. The
state is stored component-major, ``Y[j, b]`` = component ``j`` of the flat layout of :mod:`cablequad.model.state`
for lane ``b``, so that every arithmetic line of the step runs over a contiguous run of lanes: the innermost loop
of every kernel below is ``for b in range(nb)`` over straight-line arithmetic, which LLVM vectorises across lanes
(the links, the stages and the Thomas recurrence of the tensions, Prop. 1, are the outer loops).

The lanes are advanced in blocks of :data:`BLOCK`. A block copies its lanes into one workspace array ``Z[rows,
BLOCK]`` (its state, stage point, slopes, model, inputs and the tension solve's rows), advances them all ``k``
steps there, and copies them back: every kernel touches that one array only, so the vectoriser needs no run-time
alias checks between arrays (it gives up on loops with many of them), and a block's rows stay in L1/L2.

Branches become selects: the small-angle series of the exponential's and dexpinv's coefficients
(:func:`~cablequad.model.geometry._rodrigues_coefficients`, ``_dexpinv_coefficient``, the same functions compiled
inline here) is evaluated for every lane, and the rare lanes whose angle needs the closed form (``|theta|^2 >=
_SERIES_ANGLE_SQ``, a rotation of more than 0.1 rad in a step) are redone in a scalar fix-up loop with the same
formulas. The slack check and the non-finite check are vectorised reductions; a lane that trips one is handled
in scalar code (the tolerance is :func:`~cablequad.model.dynamics.fast.slack_tolerance` on that lane).

Equality with the scalar step: every lane performs the same IEEE operations in the same order as the scalar
code (no fast-math, so no fused multiply-adds or reassociation; vector division and square root are correctly
rounded, and the closed-form coefficients call the same ``sin``/``cos``), so the lanes agree with
:func:`~cablequad.simulation.integrators.rkmk4_step` bit for bit.

Only ``on_slack = "stop"`` is implemented: a lane whose stage finds a compressed rod stops there (its state that
of the step's start). Runs under ``"continue"`` (slack intervals logged) stay on the scalar path.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from ..model.dynamics.fast import (
    P_DR,
    P_DX,
    P_G,
    P_INVM,
    P_J,
    P_JINV,
    P_LINKS,
    P_MASS,
    _drag_offsets,
    _link_offsets,
    slack_tolerance,
)
from ..model.geometry import _SERIES_ANGLE_SQ, _dexpinv_coefficient, _rodrigues_coefficients, cross3
from ..model.state import LINKS_START, OMEGA_AT, R_AT, V_AT, X_AT
from .integrators import A_OMEGA, A_PHI, A_THETA, A_V, A_X, CABLE_SLACK
from .stepper import NONFINITE

#: Lanes per block. A block's workspace is ``110 + 35 n`` rows of ``BLOCK`` floats (290 KB at n = 5, 830 KB at
#: n = 20), within a core's L2 (2 MB here); measured at n = 5, B = 512: 128 lanes run 1.2x faster than 64 (the
#: loop overhead of each row is spread over more lanes), 16 lanes 1.5x slower, 256 no faster.
BLOCK = 128


@njit(inline="always")
def block_workspace(rows, lanes):
    """A zeroed block workspace ``Z[rows, lanes']`` for blocks of up to ``lanes`` lanes: ``lanes`` rounded up to
    an odd number of 64-byte cache lines (8 float64), so that rows fewer than 64 apart never share an L1 set.

    With a row stride of a power of two bytes (``BLOCK`` lanes: 1 kB; ``RUN_BLOCK``: 2 kB) the rows a lane loop
    reads at one lane fall in 4 (2) of the 64 sets of the 48 kB, 12-way L1, and the loops of the closed loop read
    a few dozen rows each. The padded columns are never read. Measured (``benchmarks/batch_engine.py``'s block
    table, docs/batch.md): the closed loop's lane-step in full blocks of 64, 128, 192 and 256 lanes took 1.85,
    1.64, 1.56 and 1.48 us padded against 2.20-2.31, 1.79-1.98, 1.68-1.81 and 1.53-1.73 us unpadded.
    """
    lines = (lanes + 7) // 8
    return np.zeros((rows, 8 * (lines + 1 - lines % 2)))

# The coefficient functions of geometry.py, compiled inline with IEEE division (no ZeroDivisionError branch), so
# that a loop calling them with an argument on the series branch vectorises (the closed-form branch folds away).
# (Under NUMBA_DISABLE_JIT the dispatchers are the Python functions themselves.)
_rodrigues = njit(inline="always", error_model="numpy")(getattr(_rodrigues_coefficients, "py_func",
                                                                _rodrigues_coefficients))
_dexpinv_c = njit(inline="always", error_model="numpy")(getattr(_dexpinv_coefficient, "py_func", _dexpinv_coefficient))
_C_STAGE = (0.0, 0.5, 0.5, 1.0)  # RK4's nodes c_s (integrators.rkmk4_step)

#: Kind code -> the structure-of-arrays run of that kind's closed loop (``run_lanes(k0, k1, k_final, h, spo, n,
#: Y, Z, WORK, P, CP, outs, active, status, k_stop, slack, parallel)``, :func:`~cablequad.simulation.batch.run_batch`'s
#: loop for continuous, drag-free lanes under ``on_slack = "stop"``), filled in by the layer that defines the law
#: (``control._soa_geometric`` for the geometric set-point law); simulation cannot import control.
CLOSED_LOOPS: dict = {}


@njit(inline="always")
def _model_rows(n):
    """Rows of the packed model a lane needs: everything before the drag block, and its flag (``has_drag``)."""
    return P_LINKS + 5 * n + 1


@njit(inline="always")
def _layout(n):
    """Row offsets in a block's workspace: state, stage point, last slope, slope sum, the rotation increments
    (theta, phi_i), the model, inputs ``[f, M]``, ``Fth``, ``a_{i-1}``, the tension system ``e, r, T`` and the
    Thomas recurrence's carried ``e``, coefficient rows, the work, the live mask and a check row; then the total."""
    ny = LINKS_START + 6 * n
    na = A_PHI + 6 * n + 1
    yb = 0
    ys = yb + ny
    kp = ys + ny
    ks = kp + na
    th = ks + na
    pb = th + 3 + 3 * n
    fm = pb + _model_rows(n)
    ft = fm + 4
    ap = ft + 3
    ee = ap + 3
    rr = ee + n
    tt = rr + n
    ep = tt + n
    c1 = ep + 1
    wk = c1 + 3
    live = wk + 1
    chk = live + 1
    return yb, ys, kp, ks, th, pb, fm, ft, ap, ee, rr, tt, ep, c1, wk, live, chk, chk + 1


@njit(inline="always")
def _v3(Z, r, b):
    """Rows ``r, r + 1, r + 2`` of lane ``b`` as a tuple."""
    return (Z[r, b], Z[r + 1, b], Z[r + 2, b])


@njit(inline="always")
def rows_shared(Z, nb, r0, r1):
    """Whether the lanes ``0 .. nb - 1`` hold the same values in rows ``r0 .. r1 - 1`` (lane 0's, compared with
    ``==``: a NaN in a row of two lanes or more is not shared), so that a kernel may read them from lane 0 as
    scalars."""
    for r in range(r0, r1):
        v = Z[r, 0]
        for b in range(1, nb):
            if Z[r, b] != v:
                return False
    return True


@njit(inline="always")
def _series_arg(t2):
    """``t2`` where the coefficient functions take their series branch, else 0 (that lane is fixed up after)."""
    return t2 if t2 < _SERIES_ANGLE_SQ else 0.0


@njit(inline="always")
def _sq(Z, r, b):
    """``|p|^2`` of the 3-vector at rows ``r..r + 2`` of lane ``b`` (``dot3(p, p)``'s order)."""
    return Z[r, b] * Z[r, b] + Z[r + 1, b] * Z[r + 1, b] + Z[r + 2, b] * Z[r + 2, b]


@njit(inline="always")
def _turn(a, c, w, q):
    """``q + a w x q + c w x (w x q)``: Rodrigues on a vector given its coefficients (``geometry.rotate3``)."""
    u = cross3(w, q)
    d = cross3(w, u)
    return (q[0] + a * u[0] + c * d[0], q[1] + a * u[1] + c * d[1], q[2] + a * u[2] + c * d[2])


@njit(inline="always")
def _exp_matrix(sa, sb, t):
    """``exp(hat(t)) = I + sa hat(t) + sb hat(t)^2`` as nine floats, row-major, from the Rodrigues coefficients
    (``integrators.retract``'s expressions, so that the attitudes agree bit for bit)."""
    tx, ty, tz = t
    return (1.0 - sb * (ty * ty + tz * tz), -sa * tz + sb * tx * ty, sa * ty + sb * tx * tz,
            sa * tz + sb * tx * ty, 1.0 - sb * (tx * tx + tz * tz), -sa * tx + sb * ty * tz,
            -sa * ty + sb * tx * tz, sa * tx + sb * ty * tz, 1.0 - sb * (tx * tx + ty * ty))


@njit(cache=True, error_model="numpy")
def _exp_coefficients(Z, nb, r, c1):
    """Rows ``c1, c1 + 1`` get ``(sin t / t, (1 - cos t) / t^2)`` of the angle at rows ``r..r + 2``, every lane."""
    need = False
    for b in range(nb):
        t2 = _sq(Z, r, b)
        Z[c1, b], Z[c1 + 1, b] = _rodrigues(_series_arg(t2))
        need |= not t2 < _SERIES_ANGLE_SQ
    if need:  # the lanes past the series' range (or NaN): the closed form, one by one
        for b in range(nb):
            t2 = _sq(Z, r, b)
            if not t2 < _SERIES_ANGLE_SQ:
                Z[c1, b], Z[c1 + 1, b] = _rodrigues(t2)


@njit(cache=True, error_model="numpy")
def _dexpinv_rows(Z, nb, half, r, v, out, c1):
    """Rows ``out..out + 2`` get ``v + half p x v + c(p) p x (p x v)`` (``geometry.dexpinv3`` with ``sign = 2
    half``) of ``p`` at rows ``r`` and ``v`` at rows ``v``; row ``c1`` is scratch for ``c(p)``."""
    need = False
    for b in range(nb):
        t2 = _sq(Z, r, b)
        Z[c1, b] = _dexpinv_c(_series_arg(t2))
        need |= not t2 < _SERIES_ANGLE_SQ
    if need:
        for b in range(nb):
            t2 = _sq(Z, r, b)
            if not t2 < _SERIES_ANGLE_SQ:
                Z[c1, b] = _dexpinv_c(t2)
    for b in range(nb):
        p, w = _v3(Z, r, b), _v3(Z, v, b)
        c = Z[c1, b]
        u = cross3(p, w)
        x = cross3(p, u)
        Z[out, b] = w[0] + half * u[0] + c * x[0]
        Z[out + 1, b] = w[1] + half * u[1] + c * x[1]
        Z[out + 2, b] = w[2] + half * u[2] + c * x[2]


@njit(cache=True, error_model="numpy")
def _retract(Z, nb, n, K, scale):
    """Stage point ``y (+) th`` with ``th = scale K`` (``K`` the row of a slope): ``integrators.retract``.

    Writes the stage point and the rotation increments ``th`` of theta and every phi_i (kept for dexpinv)."""
    yb, ys, _, _, th, _, _, _, _, _, _, _, _, c1, _, _, _, _ = _layout(n)
    for k in range(3):
        for b in range(nb):
            Z[ys + X_AT + k, b] = Z[yb + X_AT + k, b] + scale * Z[K + A_X + k, b]
            Z[ys + V_AT + k, b] = Z[yb + V_AT + k, b] + scale * Z[K + A_V + k, b]
            Z[ys + OMEGA_AT + k, b] = Z[yb + OMEGA_AT + k, b] + scale * Z[K + A_OMEGA + k, b]
            Z[th + k, b] = scale * Z[K + A_THETA + k, b]
    # R = R0 exp(hat(theta)), exp by Rodrigues: E = I + a W + b W^2
    _exp_coefficients(Z, nb, th, c1)
    for b in range(nb):
        t = _v3(Z, th, b)
        e00, e01, e02, e10, e11, e12, e20, e21, e22 = _exp_matrix(Z[c1, b], Z[c1 + 1, b], t)
        for a in range(3):
            r0, r1, r2 = _v3(Z, yb + R_AT + 3 * a, b)
            Z[ys + R_AT + 3 * a, b] = r0 * e00 + r1 * e10 + r2 * e20
            Z[ys + R_AT + 3 * a + 1, b] = r0 * e01 + r1 * e11 + r2 * e21
            Z[ys + R_AT + 3 * a + 2, b] = r0 * e02 + r1 * e12 + r2 * e22
    wb, ab = LINKS_START + 3 * n, A_PHI + 3 * n  # omega_1 in y, in K
    for i in range(n):
        j, p = LINKS_START + 3 * i, th + 3 + 3 * i
        for k in range(3):
            for b in range(nb):
                Z[p + k, b] = scale * Z[K + A_PHI + 3 * i + k, b]
                Z[ys + wb + 3 * i + k, b] = Z[yb + wb + 3 * i + k, b] + scale * Z[K + ab + 3 * i + k, b]
        _exp_coefficients(Z, nb, p, c1)  # q_i <- exp(hat(phi_i)) q_i
        for b in range(nb):
            Z[ys + j, b], Z[ys + j + 1, b], Z[ys + j + 2, b] = _turn(Z[c1, b], Z[c1 + 1, b], _v3(Z, p, b),
                                                                     _v3(Z, yb + j, b))


@njit(cache=True, error_model="numpy")
def _accelerations(Z, nb, n):
    """``fast.accelerations_ws`` at the stage point under ``Fth = -f R e3`` and ``M``, into the slope rows.

    Writes ``Fth`` (the open-loop law), then ``ddx`` (``eqn:xddot``), ``dOmega`` (``eqn:Wdot``) and
    ``domega_i`` (``eqn:qidot``) into the ``A_V``, ``A_OMEGA`` and omega_i rows of the last-slope block
    (:func:`_accelerations_rows`)."""
    _, ys, kp, _, _, pb, fm, ft, ap, ee, rr, tt, ep, _, _, _, _, _ = _layout(n)
    for b in range(nb):  # open_loop_law: Fth = -f R e3
        f = Z[fm, b]
        for k in range(3):
            Z[ft + k, b] = -f * Z[ys + R_AT + 2 + 3 * k, b]
    _accelerations_rows(Z, nb, n, ys, pb, ft, fm + 1, kp + A_V, kp + A_OMEGA, kp + A_PHI + 3 * n, ap, ee, rr, tt,
                       ep)


@njit(cache=True, error_model="numpy")
def _accelerations_rows(Z, nb, n, ys, pb, ft, mo, ox, oO, ow, ap, ee, rr, tt, ep):
    """``fast.accelerations_ws`` for the lanes ``0 .. nb - 1`` of a block workspace ``Z``.

    The state at rows ``ys``, the drag-free packed model at rows ``pb``, ``Fth`` (N, inertial) at rows ``ft`` and
    the body moment ``M`` (N m) at rows ``mo``; writes ``ddx`` (``eqn:xddot``) into rows ``ox``, ``dOmega``
    (``eqn:Wdot``) into ``oO`` and ``domega_i`` (``eqn:qidot``) into ``ow + 3 i``: the tridiagonal tension
    system of Prop. 1 by the Thomas algorithm (rows ``ee, rr, tt`` of ``n`` and ``ep`` of one; the tensions are
    left in ``tt``), the recurrence along the links and the lanes in the inner loop; ``ap`` (3 rows) is
    scratch."""
    _, ll0, im0, il0, dd0 = _link_offsets(n)
    q0 = ys + LINKS_START
    for i in range(n):  # the system d_i T_i - e_i T_{i+1} - e_{i-1} T_{i-1} = r_i
        j = q0 + 3 * i
        for b in range(nb):
            c = cross3(_v3(Z, j + 3 * n, b), _v3(Z, j, b))  # dq/dt = omega x q
            Z[rr + i, b] = Z[pb + ll0 + i, b] * (c[0] * c[0] + c[1] * c[1] + c[2] * c[2])
        if i + 1 < n:
            for b in range(nb):
                Z[ee + i, b] = (Z[j, b] * Z[j + 3, b] + Z[j + 1, b] * Z[j + 4, b] + Z[j + 2, b] * Z[j + 5, b]) * \
                    Z[pb + im0 + i, b]
        else:
            for b in range(nb):
                Z[ee + i, b] = 0.0
    for b in range(nb):
        F0x = Z[ft, b] + Z[pb + P_DX, b]
        F0y = Z[ft + 1, b] + Z[pb + P_DX + 1, b]
        F0z = Z[ft + 2, b] + Z[pb + P_DX + 2, b] + Z[pb + P_MASS, b] * Z[pb + P_G, b]
        Z[rr, b] += Z[pb + P_G, b] * Z[q0 + 2, b] - (Z[q0, b] * F0x + Z[q0 + 1, b] * F0y + Z[q0 + 2, b] * F0z) * \
            Z[pb + P_INVM, b]
        iden = 1.0 / Z[pb + dd0, b]
        Z[tt, b] = Z[rr, b] * iden
        Z[ep, b] = Z[ee, b]
        Z[ee, b] = -Z[ee, b] * iden
    for i in range(1, n):  # Thomas: forward elimination (e becomes the modified upper diagonal)
        for b in range(nb):
            iden = 1.0 / (Z[pb + dd0 + i, b] + Z[ep, b] * Z[ee + i - 1, b])
            Z[tt + i, b] = (Z[rr + i, b] + Z[ep, b] * Z[tt + i - 1, b]) * iden
            Z[ep, b] = Z[ee + i, b]
            Z[ee + i, b] = -Z[ee + i, b] * iden
    for i in range(n - 2, -1, -1):
        for b in range(nb):
            Z[tt + i, b] -= Z[ee + i, b] * Z[tt + i + 1, b]
    for b in range(nb):  # a_0 = (F0 + T_1 q_1) / m
        inv_m = Z[pb + P_INVM, b]
        Z[ap, b] = (Z[ft, b] + Z[pb + P_DX, b] + Z[tt, b] * Z[q0, b]) * inv_m
        Z[ap + 1, b] = (Z[ft + 1, b] + Z[pb + P_DX + 1, b] + Z[tt, b] * Z[q0 + 1, b]) * inv_m
        Z[ap + 2, b] = (Z[ft + 2, b] + Z[pb + P_DX + 2, b] + Z[pb + P_MASS, b] * Z[pb + P_G, b]
                        + Z[tt, b] * Z[q0 + 2, b]) * inv_m
        for k in range(3):
            Z[ox + k, b] = Z[ap + k, b]
    for i in range(n):  # a_i = g e3 + (-T_i q_i + T_{i+1} q_{i+1}) / m_i, ddq_i = (a_i - a_{i-1}) / l_i
        j = q0 + 3 * i
        o = ow + 3 * i
        tn = tt + i + 1  # T_{i+1} (none past the last link: T_{n+1} = 0)
        for b in range(nb):
            inv_mi = Z[pb + im0 + i, b]
            q = _v3(Z, j, b)
            Ti = Z[tt + i, b]
            aix = -Ti * q[0] * inv_mi
            aiy = -Ti * q[1] * inv_mi
            aiz = -Ti * q[2] * inv_mi + Z[pb + P_G, b]
            if i + 1 < n:
                aix += Z[tn, b] * Z[j + 3, b] * inv_mi
                aiy += Z[tn, b] * Z[j + 4, b] * inv_mi
                aiz += Z[tn, b] * Z[j + 5, b] * inv_mi
            inv_l = Z[pb + il0 + i, b]
            dd = ((aix - Z[ap, b]) * inv_l, (aiy - Z[ap + 1, b]) * inv_l, (aiz - Z[ap + 2, b]) * inv_l)
            Z[o, b], Z[o + 1, b], Z[o + 2, b] = cross3(q, dd)  # domega_i = q_i x ddq_i
            Z[ap, b], Z[ap + 1, b], Z[ap + 2, b] = aix, aiy, aiz
    _body_rate_rows(Z, nb, ys, pb, mo, oO)


@njit(cache=True, error_model="numpy")
def _body_rate_rows(Z, nb, ys, pb, mo, oO):
    """``dOmega`` of ``eqn:Wdot`` (``J dOmega = M + Delta_R - Omega x J Omega``, rad/s^2, body frame) into rows
    ``oO`` for the lanes ``0 .. nb - 1``: the state at rows ``ys``, the model at ``pb``, ``M`` (N m) at ``mo``
    (the last part of :func:`_accelerations_rows`, which alone depends on ``M``)."""
    for b in range(nb):
        Om = _v3(Z, ys + OMEGA_AT, b)
        J = pb + P_J
        JO = (Z[J, b] * Om[0] + Z[J + 1, b] * Om[1] + Z[J + 2, b] * Om[2],
              Z[J + 3, b] * Om[0] + Z[J + 4, b] * Om[1] + Z[J + 5, b] * Om[2],
              Z[J + 6, b] * Om[0] + Z[J + 7, b] * Om[1] + Z[J + 8, b] * Om[2])
        g3 = cross3(Om, JO)
        tx = Z[mo, b] + Z[pb + P_DR, b] - g3[0]
        ty = Z[mo + 1, b] + Z[pb + P_DR + 1, b] - g3[1]
        tz = Z[mo + 2, b] + Z[pb + P_DR + 2, b] - g3[2]
        Ji = pb + P_JINV
        for a in range(3):
            Z[oO + a, b] = Z[Ji + 3 * a, b] * tx + Z[Ji + 3 * a + 1, b] * ty + Z[Ji + 3 * a + 2, b] * tz


@njit(cache=True, error_model="numpy")
def _slack_check(Z, nb, n, t0, i_step, h, ch, b0, status, slack_t, slack_link, yv, Fv, Pv):
    """``integrators.flag_slack`` under ``stop`` for every live lane: a lane with a rod below ``-slack_tolerance``
    stops (status :data:`CABLE_SLACK`, its most compressed rod and the stage time ``t0 + i_step h + ch`` kept, s);
    ``yv, Fv, Pv`` are one lane's scratch for the tolerance."""
    _, ys, _, _, _, pb, _, ft, _, _, _, tt, _, _, _, live, chk, _ = _layout(n)
    for b in range(nb):
        Z[chk, b] = 0.0
    for i in range(n):  # a vectorised reduction: the most negative tension of each lane (NaN never selected)
        for b in range(nb):
            T = Z[tt + i, b]
            Z[chk, b] = T if T < Z[chk, b] else Z[chk, b]
    for b in range(nb):
        if Z[live, b] != 0.0 and Z[chk, b] < 0.0:
            for j in range(yv.shape[0]):
                yv[j] = Z[ys + j, b]
            for j in range(Pv.shape[0]):
                Pv[j] = Z[pb + j, b]
            for k in range(3):
                Fv[k] = Z[ft + k, b]
            worst, at = -slack_tolerance(yv, Fv, Pv, n), -1
            for i in range(n):
                if Z[tt + i, b] < worst:
                    worst, at = Z[tt + i, b], i
            if at >= 0:
                Z[live, b] = 0.0
                status[b0 + b] = CABLE_SLACK
                slack_t[b0 + b] = t0[b0 + b] + i_step * h + ch
                slack_link[b0 + b] = at


@njit(cache=True, error_model="numpy")
def _slopes(Z, nb, n, first):
    """The rest of the stage's slope (``integrators.algebra_field`` and ``input_power``): ``x``, theta and phi_i
    (dexpinv of the increments; at the first stage the increments are 0 and the slope is the velocity itself),
    and the work's ``dW/dt = (Fth + Delta_x) . v + (M + Delta_R) . Omega`` (W)."""
    _, ys, kp, _, th, pb, fm, ft, _, _, _, _, _, c1, _, _, _, _ = _layout(n)
    wb, ab = LINKS_START + 3 * n, A_PHI + 3 * n
    for b in range(nb):
        p = 0.0
        for k in range(3):
            Z[kp + A_X + k, b] = Z[ys + V_AT + k, b]
            p += (Z[ft + k, b] + Z[pb + P_DX + k, b]) * Z[ys + V_AT + k, b] + \
                (Z[fm + 1 + k, b] + Z[pb + P_DR + k, b]) * Z[ys + OMEGA_AT + k, b]
        Z[kp + ab + 3 * n, b] = p
    if first:
        for k in range(3):
            for b in range(nb):
                Z[kp + A_THETA + k, b] = Z[ys + OMEGA_AT + k, b]
        for k in range(3 * n):
            for b in range(nb):
                Z[kp + A_PHI + k, b] = Z[ys + wb + k, b]
        return
    _dexpinv_rows(Z, nb, 0.5, th, ys + OMEGA_AT, kp + A_THETA, c1)  # Jr(theta)^-1 Omega
    for i in range(n):  # Jl(phi_i)^-1 omega_i
        _dexpinv_rows(Z, nb, -0.5, th + 3 + 3 * i, ys + wb + 3 * i, kp + A_PHI + 3 * i, c1)


@njit(cache=True, error_model="numpy")
def _finish(Z, nb, n, h):
    """End of the step: the stage point of ``th = h / 6 (K_1 + 2 K_2 + 2 K_3 + K_4)``, its work, and
    ``integrators.project`` (one polar Newton step of R, |q_i| = 1, omega_i . q_i = 0), in the stage-point rows;
    row ``chk`` gets 0 for a finite lane and NaN for one that is not."""
    _, ys, _, ks, _, _, _, _, _, _, _, _, _, _, _, _, chk, _ = _layout(n)
    ny = LINKS_START + 6 * n
    _retract(Z, nb, n, ks, h / 6.0)
    o = ys + R_AT
    for b in range(nb):  # reorthonormalize_flat: R <- R (3I - R^T R) / 2
        s00 = Z[o, b] * Z[o, b] + Z[o + 3, b] * Z[o + 3, b] + Z[o + 6, b] * Z[o + 6, b]
        s11 = Z[o + 1, b] * Z[o + 1, b] + Z[o + 4, b] * Z[o + 4, b] + Z[o + 7, b] * Z[o + 7, b]
        s22 = Z[o + 2, b] * Z[o + 2, b] + Z[o + 5, b] * Z[o + 5, b] + Z[o + 8, b] * Z[o + 8, b]
        s01 = Z[o, b] * Z[o + 1, b] + Z[o + 3, b] * Z[o + 4, b] + Z[o + 6, b] * Z[o + 7, b]
        s02 = Z[o, b] * Z[o + 2, b] + Z[o + 3, b] * Z[o + 5, b] + Z[o + 6, b] * Z[o + 8, b]
        s12 = Z[o + 1, b] * Z[o + 2, b] + Z[o + 4, b] * Z[o + 5, b] + Z[o + 7, b] * Z[o + 8, b]
        for a in range(3):
            r0, r1, r2 = _v3(Z, o + 3 * a, b)
            Z[o + 3 * a, b] = 0.5 * (r0 * (3.0 - s00) - r1 * s01 - r2 * s02)
            Z[o + 3 * a + 1, b] = 0.5 * (-r0 * s01 + r1 * (3.0 - s11) - r2 * s12)
            Z[o + 3 * a + 2, b] = 0.5 * (-r0 * s02 - r1 * s12 + r2 * (3.0 - s22))
    for i in range(n):
        j = ys + LINKS_START + 3 * i
        w = j + 3 * n
        for b in range(nb):
            nq = np.sqrt(_sq(Z, j, b))
            qx, qy, qz = Z[j, b] / nq, Z[j + 1, b] / nq, Z[j + 2, b] / nq
            Z[j, b], Z[j + 1, b], Z[j + 2, b] = qx, qy, qz
            s = qx * Z[w, b] + qy * Z[w + 1, b] + qz * Z[w + 2, b]
            Z[w, b] -= s * qx
            Z[w + 1, b] -= s * qy
            Z[w + 2, b] -= s * qz
    for b in range(nb):
        Z[chk, b] = 0.0
    for j in range(ny):  # x * 0 is 0 for finite x and NaN for inf or NaN
        for b in range(nb):
            Z[chk, b] += Z[ys + j, b] * 0.0


@njit(inline="always")
def _accumulate(Z, nb, s, src, dst, rows):
    """RK4's slope sum at stage ``s``: rows ``dst .. dst + rows - 1`` get rows ``src`` at the first stage, then
    ``dst + w src`` with the weights ``w`` = 2, 2, 1 of the later stages."""
    w = 1.0 if s == 3 else 2.0
    for j in range(rows):
        if s == 0:
            for b in range(nb):
                Z[dst + j, b] = Z[src + j, b]
        else:
            for b in range(nb):
                Z[dst + j, b] = Z[dst + j, b] + w * Z[src + j, b]


@njit(cache=True, error_model="numpy")
def _step_block(Z, nb, n, h, t0, i, b0, status, slack_t, slack_link, yv, Fv, Pv):
    """One RKMK4 step (``integrators.rkmk4_step``) of the block's live lanes, step ``i`` of the call (lane b's time
    ``t0[b0 + b] + i h``, s); returns the number of lanes still live."""
    yb, ys, kp, ks, _, _, _, _, _, _, _, _, _, _, wk, live, chk, _ = _layout(n)
    ny = LINKS_START + 6 * n
    na = A_PHI + 6 * n + 1
    for s in range(4):
        ch = _C_STAGE[s] * h
        if s == 0:  # th = 0: the stage point is the state itself
            for j in range(ny):
                for b in range(nb):
                    Z[ys + j, b] = Z[yb + j, b]
        else:
            _retract(Z, nb, n, kp, ch)
        _accelerations(Z, nb, n)
        _slack_check(Z, nb, n, t0, i, h, ch, b0, status, slack_t, slack_link, yv, Fv, Pv)
        _slopes(Z, nb, n, s == 0)
        _accumulate(Z, nb, s, kp, ks, na)
    _finish(Z, nb, n, h)
    alive = 0
    for b in range(nb):
        if Z[live, b] != 0.0:
            if Z[chk, b] == 0.0:
                alive += 1
            else:  # stepper.advance: a step to a non-finite state is undone and the lane stops
                Z[live, b] = 0.0
                status[b0 + b] = NONFINITE
    for j in range(ny):  # the live lanes take the new state, the others keep theirs
        for b in range(nb):
            Z[yb + j, b] = Z[ys + j, b] if Z[live, b] != 0.0 else Z[yb + j, b]
    for b in range(nb):
        Z[wk, b] = Z[wk, b] + h / 6.0 * Z[ks + na - 1, b] if Z[live, b] != 0.0 else Z[wk, b]
    return alive


@njit(cache=True, error_model="numpy")
def advance_held(k, h, t0, Y, W, F, M, PL, n, active, status, done, slack_t, slack_link):
    """Advance the active lanes of a batch ``k`` RKMK4 steps of ``h`` (s) under held inputs, in place.

    Lane ``b`` is one drag-free plant of ``n`` links: ``eqn:xddot`` with the thrust ``F[b]`` along ``-R e3`` at
    every stage (the open-loop kind's law), ``eqn:Wdot`` with the body moment ``M[:, b]``, the links by
    ``eqn:qidot`` and Prop. 1 (the rod tensions of the tridiagonal system). Each active lane's result equals
    :func:`~cablequad.simulation.integrators.rkmk4_step` with the open-loop kind and ``cp = [F[b], M[:, b]]`` on
    its own packed model, applied ``k`` times as :func:`~cablequad.simulation.stepper.advance_for`'s loop does
    (``on_slack = "stop"``), to round-off.

    Parameters
    ----------
    k : int
        Steps to take.
    h : float
        The step, s.
    t0 : ndarray, shape (B,)
        Each lane's time at the start, s (used only for the slack stage times: the model is autonomous).
    Y : ndarray, shape (18 + 6 n, B)
        The states, component-major: ``Y[:, b]`` is lane b's flat state (:mod:`cablequad.model.state`; SI units,
        ``x, v, omega`` inertial with e3 down, ``Omega`` body). Updated in place.
    W : ndarray, shape (B,)
        Each lane's work done by the inputs and disturbances, J (``integrators``' ``dW/dt``). Updated in place.
    F : ndarray, shape (B,)
        Thrust magnitudes, N, along ``-R e3``.
    M : ndarray, shape (3, B)
        Body moments, N m, body frame.
    PL : ndarray, shape (P, B)
        Each lane's packed model (:func:`~cablequad.model.dynamics.fast.pack_params`) as a column, without drag;
        at least the first ``P_LINKS + 5 n + 1`` rows (see :func:`stack_params`).
    n : int
        Number of links, the same in every lane.
    active : ndarray of bool, shape (B,)
        Which lanes to advance; a lane that stops is set False.
    status : ndarray of int, shape (B,)
        Set for each lane that stops: :data:`~cablequad.simulation.integrators.CABLE_SLACK` (a stage found a rod
        compressed beyond round-off; the lane keeps the state at the start of that step) or
        :data:`~cablequad.simulation.stepper.NONFINITE` (the step gave NaN/inf; the lane keeps its last finite
        state and work). Other lanes' entries are left as they are.
    done : ndarray of int, shape (B,)
        Set to the steps each lane completed in this call (``k`` for a lane that went through, 0 for one
        inactive from the start).
    slack_t : ndarray, shape (B,)
        For a lane stopped by slack: the stage time (s) at which the rod was found, ``t0 + i h + c_s h``.
    slack_link : ndarray of int, shape (B,)
        For a lane stopped by slack: its most compressed rod, from 0.

    Raises
    ------
    ValueError
        If the arrays' shapes disagree with ``n`` and ``B``, or an active lane's model has drag.
    """
    B, ny, npb = _checked(t0, Y, W, F, M, PL, n, active, status, done, slack_t, slack_link)
    rows = _layout(n)[-1]
    Z = block_workspace(rows, BLOCK)
    yv, Fv, Pv = np.empty(ny), np.empty(3), np.empty(npb)
    _check_drag(PL, npb, active, done)
    for b0 in range(0, B, BLOCK):
        _advance_block(k, h, t0, Y, W, F, M, PL, n, active, status, done, slack_t, slack_link, b0, Z, yv, Fv, Pv)


@njit(cache=True, parallel=True, error_model="numpy")
def advance_held_parallel(k, h, t0, Y, W, F, M, PL, n, active, status, done, slack_t, slack_link):
    """:func:`advance_held` with its blocks of lanes shared among Numba's threads (``prange``; each block has its
    own workspace, and a lane's results are the same as in the serial call, bit for bit).

    Parameters
    ----------
    k, h, t0, Y, W, F, M, PL, n, active, status, done, slack_t, slack_link
        As for :func:`advance_held`.

    Raises
    ------
    ValueError
        As :func:`advance_held`.
    """
    B, ny, npb = _checked(t0, Y, W, F, M, PL, n, active, status, done, slack_t, slack_link)
    rows = _layout(n)[-1]
    _check_drag(PL, npb, active, done)
    for block in prange((B + BLOCK - 1) // BLOCK):
        Z = block_workspace(rows, BLOCK)
        _advance_block(k, h, t0, Y, W, F, M, PL, n, active, status, done, slack_t, slack_link, block * BLOCK, Z,
                       np.empty(ny), np.empty(3), np.empty(npb))


@njit(cache=True, error_model="numpy")
def _checked(t0, Y, W, F, M, PL, n, active, status, done, slack_t, slack_link):
    """The batch size, state length and model rows of :func:`advance_held`'s arguments, their shapes checked."""
    B = Y.shape[1]
    ny = LINKS_START + 6 * n
    npb = _model_rows(n)
    if Y.shape[0] != ny or PL.shape[0] < npb or PL.shape[1] != B or M.shape[0] != 3 or M.shape[1] != B:
        raise ValueError("advance_held: Y must be (18 + 6 n, B), M (3, B) and PL (>= P_LINKS + 5 n + 1, B)")
    if W.shape[0] != B or F.shape[0] != B or t0.shape[0] != B or active.shape[0] != B or status.shape[0] != B \
            or done.shape[0] != B or slack_t.shape[0] != B or slack_link.shape[0] != B:
        raise ValueError("advance_held: every per-lane array must have B entries")
    return B, ny, npb


@njit(cache=True, error_model="numpy")
def _check_drag(PL, npb, active, done):
    for b in range(PL.shape[1]):
        done[b] = 0
        if active[b] and PL[npb - 1, b] != 0.0:
            raise ValueError("advance_held: a lane's model has drag (the batched step is drag-free)")


@njit(cache=True, error_model="numpy")
def _advance_block(k, h, t0, Y, W, F, M, PL, n, active, status, done, slack_t, slack_link, b0, Z, yv, Fv, Pv):
    """The lanes ``b0 .. b0 + BLOCK - 1`` of :func:`advance_held`, in the workspace ``Z``."""
    B = Y.shape[1]
    ny = LINKS_START + 6 * n
    npb = _model_rows(n)
    yb, _, _, _, _, pb, fm, _, _, _, _, _, _, _, wk, live, _, _ = _layout(n)
    nb = min(BLOCK, B - b0)
    alive = 0
    for b in range(nb):
        alive += 1 if active[b0 + b] else 0
    if alive == 0:
        return
    for j in range(ny):
        for b in range(nb):
            Z[yb + j, b] = Y[j, b0 + b]
    for j in range(npb):
        for b in range(nb):
            Z[pb + j, b] = PL[j, b0 + b]
    for b in range(nb):
        Z[fm, b] = F[b0 + b]
        for a in range(3):
            Z[fm + 1 + a, b] = M[a, b0 + b]
        Z[wk, b] = W[b0 + b]
        Z[live, b] = 1.0 if active[b0 + b] else 0.0
    for i in range(k):
        alive = _step_block(Z, nb, n, h, t0, i, b0, status, slack_t, slack_link, yv, Fv, Pv)
        for b in range(nb):
            done[b0 + b] += 1 if Z[live, b] != 0.0 else 0
        if alive == 0:
            break
    for b in range(nb):
        active[b0 + b] = Z[live, b] != 0.0
    for j in range(ny):
        for b in range(nb):
            Y[j, b0 + b] = Z[yb + j, b]
    for b in range(nb):
        W[b0 + b] = Z[wk, b]


def stack_params(Ps, n: int) -> np.ndarray:
    """The per-lane model rows of :func:`advance_held`: each packed model's drag-free part as one column.

    Parameters
    ----------
    Ps : sequence of ndarray
        Packed models (:func:`~cablequad.model.dynamics.fast.pack_params`) of ``n`` links each, without drag.
    n : int
        Number of links.

    Returns
    -------
    ndarray, shape (P_LINKS + 5 n + 1, B)
        Column ``b`` holds the first ``P_LINKS + 5 n + 1`` entries of ``Ps[b]`` (masses, gravity, ``J``,
        ``J^-1``, disturbances, the per-link rows and the drag flag).

    Raises
    ------
    ValueError
        If a model is not a packed model of ``n`` links, or has drag.
    """
    rows = _model_rows(n)
    spacing = _drag_offsets(n)[4]  # then the wind table's node count and its nodes (3 floats each)
    cols = []
    for b, P in enumerate(Ps):
        P = np.asarray(P, dtype=float)
        if P.ndim != 1 or P.shape[0] < spacing + 2 or P.shape[0] != spacing + 2 + 3 * int(P[spacing + 1]):
            raise ValueError(f"model {b} is not a packed model of {n} links")
        if P[rows - 1] != 0.0:
            raise ValueError(f"model {b} has drag; the batched step is drag-free")
        cols.append(P[:rows])
    return np.ascontiguousarray(np.stack(cols, axis=1)) if cols else np.empty((rows, 0))
