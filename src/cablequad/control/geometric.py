"""The paper's controllers for the quadrotor with a flexible cable (Secs. 3 and 4).

``Geometric`` (Sec. 4): the ideal thrust

    A = -K_x x - K_xd xdot - k_z sat_sigma(e_x) - M00 g e3                                       (eqn:A, sign fixed)

with the linear state ``x = [x - x_d; C^T xi_1; ...; C^T xi_n]``, ``xi_i = e3 x q_i`` (see below), the integral
``e_x = int (P BB)^T z1 dt`` (``eqn:exterm``), ``b3c = -A/|A|`` (``eqn:b3c``), ``R_c`` from ``b1d``, the thrust
``f = -A . R e3`` (``eqn:fi``) and the moment of ``eqn:Mi`` with ``e_I = int (e_Omega + c2 e_R) dt``
(``eqn:integralterm``). ``Omega_c`` and ``dOmega_c/dt`` are exact: ``dA/dt`` and ``d2A/dt2`` use the model's
accelerations at the current thrust and their time derivative (the jerk), evaluated by exact forward-mode
(tangent) differentiation of the compiled O(n) accelerations
(:func:`~cablequad.model.dynamics.fast.accelerations_tangent`), not a finite difference; it equals the complex-step
derivative ``Im f(y + i s dy) / s`` (``s = 1e-30``) to round-off (tested).
``derivative_model = "plant"`` (default) takes the plant's own parameters, so ``Omega_c`` is the exact rate
of ``R_c`` along the motion; ``"nominal"`` drops the disturbances, as a controller blind to ``Delta_x`` would,
and then leaves a standing ``Omega_c`` at rest (``docs/paper-notes.md``, item 14).

Integral terms: ``anti_windup`` (default) stops integrating ``e_x`` outward beyond ``sigma`` and ``e_I`` beyond
``integral_R_max``; defaults of ``k_z``, ``sigma`` and ``lyapunov_Q`` were chosen from evidence on the paper's
example (item 12 of the notes).

Tracking (a ``[reference]``, ``docs/tracking.md``): ``A = A_d(t) - K_x x - K_xd xdot - k_z sat_sigma(e_x)`` with
``A_d = -f_d R_d e3`` the flat feed-forward, ``x - x_d(t)`` and each link's coordinate ``C^T(e3 x Q_i(t)^T q_i)`` in
the frame of its reference (``Q_i`` the minimal rotation taking e3 to the flat ``q_d,i``), all read from the table
of :mod:`cablequad.control.tracking`; on the reference the law returns the flat inputs exactly. It is a compiled
variant of its own (kind codes 6 and 7, picked by the compile function), so the set-point loop is unchanged.

``LinearSimplified`` (Sec. 3): the same ``A`` applied directly as the fictitious force ``u`` on the simplified
model ``eqn:xddot_sim`` (attitude assumed instantaneous).

Departures from the printed paper (``docs/paper-notes.md``): the hover term enters ``A`` with a minus sign
(``e3`` points down); the link gains act through ``hat(e3) C`` (``design.paper_gains(structure="consistent")``);
``K_z = [k_z I3, 0, ..., 0]`` so that the integral term of the Lyapunov function is path-independent (only the
first three components of ``e_x`` enter, and only those are integrated).

Link coordinates: ``xi_i = e3 x q_i`` (so ``C^T xi_i = (-q_iy, q_ix)``), equal to the exact chart coordinate of
``linearization.chart_point`` to first order. It is a polynomial in ``q_i``, smooth on all of S^2 with simple exact
derivatives, whereas the appendix's ``arcsin`` form is undefined beyond 90 degrees (the paper's own initial cable
has a horizontal link) and singular at ``q_i = -e3``.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

import numpy as np
from numba import njit

from .._numba_cache import variant
from ..errors import ScenarioError
from ..model.dynamics.fast import accelerations_tangent, accelerations_ws, pack_params
from ..model.geometry import dot3, link_acceleration, link_jerk, link_velocity
from ..model.linearization import linearize
from ..model.state import LINKS_START, V_AT, X_AT, link_vectors, thrust_axis, thrust_axis_rate, vec3
from ..schema import (
    MEMORY_BUDGET,
    Flag,
    Gains,
    Heading,
    NonNegative,
    Number,
    Positive,
    Vec3,
    exactly,
    setting,
    size_text,
)
from ..simulation.kinds import DIAG_A, CompiledController, KindRecord, register_kind
from . import design
from .attitude import STATUS_MESSAGES, attitude_loop, stop_outward
from .base import ControllerConfig
from .tracking import EXTRA_ORDERS, desired_outputs, feedforward_table, nominal, ref_node, ref_offsets, ref_value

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
H_REF = 29  # offset of the reference table (control.tracking) in cp, or -1 without a reference
HEADER = 30


@njit(cache=True)
def _offsets(n):
    N = 2 * n + 3
    o_kx = HEADER
    o_kxd = o_kx + 3 * N
    o_pb = o_kxd + 3 * N  # the first three rows of (P BB)^T: 3 x 2N
    o_p = o_pb + 3 * 2 * N  # the model behind dA/dt (pack_params layout)
    return N, o_kx, o_kxd, o_pb, o_p


# The tracking law's scratch (one flat slice of its workspace): x_d's derivatives 0..3 (3 each), A_d's 0..2, q_i's
# 0..3 of the link at hand, and per link the derivatives 0..3 of its frame's columns u1, u2 (6 each).
T_X, T_F, T_D, T_U = 0, 12, 21, 33


@njit(inline="always")
def _targets(cp, t, T, n):
    """What the errors are measured from at ``t`` (control.tracking), into the scratch ``T`` (layout ``T_*``):
    the derivatives ``k = 0..3`` of the reference's ``x_d``, ``0..2`` of its feed-forward ``A_d``, ``0..3`` of the
    columns ``u1, u2`` of each link's frame (when stored). Returns whether link frames are stored, and where the
    node's link blocks start and their stride (for ``q_d,i``)."""
    o_ref = int(cp[H_REF])
    at, dt = ref_node(cp, o_ref, t)
    P, frames, at_A, _, _, at_links, link_stride = ref_offsets(cp, o_ref)
    for k in range(4):
        for j in range(3):
            T[T_X + 3 * k + j] = ref_value(cp, at, P, 3, j, k, dt)
            if k < 3:
                T[T_F + 3 * k + j] = ref_value(cp, at + at_A, P - 1, 3, j, k, dt)
    if frames:
        for i in range(n):
            lat = at + at_links + i * link_stride
            for k in range(4):
                for j in range(6):
                    T[T_U + 24 * i + 6 * k + j] = ref_value(cp, lat, P, 6, j, k, dt)
    return frames, at + at_links + 6 * P, link_stride


@njit(inline="always")
def _set_coordinates(out, i, k, T, frames):
    """Derivative ``k`` (0..3) of link ``i``'s coordinates from ``q_i``'s derivatives in ``T``: ``C^T(e3 x p)`` with
    ``p = Q_i^T q_i`` in its reference's frame (``frames``: the derivatives of ``Q_i``'s columns ``u1, u2`` in
    ``T``), by Leibniz' rule ``(u . q)^(k) = sum_a C(k, a) u^(a) . q^(k-a)``; else ``C^T(e3 x q_i^(k))``."""
    if not frames:
        out[3 + 2 * i] = -T[T_D + 3 * k + 1]
        out[4 + 2 * i] = T[T_D + 3 * k]
        return
    p0 = p1 = 0.0
    for a in range(k + 1):
        c = 1.0 if a == 0 or a == k else (2.0 if k == 2 else 3.0)  # C(k, a) for k <= 3
        for j in range(3):
            d = T[T_D + 3 * (k - a) + j]
            p0 += c * T[T_U + 24 * i + 6 * a + j] * d
            p1 += c * T[T_U + 24 * i + 6 * a + 3 + j] * d
    out[3 + 2 * i] = -p1
    out[4 + 2 * i] = p0


@njit(inline="always")
def _plain(out, i, d):
    """The paper's link coordinates ``C^T(e3 x d) = (-d_y, d_x)`` of link ``i`` (``d``: ``q_i`` or one of its
    derivatives; eqn:delu)."""
    out[3 + 2 * i] = -d[1]
    out[4 + 2 * i] = d[0]


@njit(inline="always")
def _store(T, m, v):
    """Derivative ``m`` of the link's ``q`` into the tracking scratch."""
    T[T_D + 3 * m], T[T_D + 3 * m + 1], T[T_D + 3 * m + 2] = v[0], v[1], v[2]


@njit(cache=True)
def _gain_terms(cp, o_kx, o_kxd, N, u, v, kz, s):
    """``-K_x u - K_xd v - k_z s`` (a tuple) for the 3 x N row-major blocks of ``cp`` at ``o_kx``, ``o_kxd``."""
    r0 = r1 = r2 = 0.0
    for a in range(3):
        s1 = 0.0
        for b in range(N):
            s1 += cp[o_kx + a * N + b] * u[b]
        s2 = 0.0
        for b in range(N):
            s2 += cp[o_kxd + a * N + b] * v[b]
        val = -s1 - s2 - kz * s[a]
        if a == 0:
            r0 = val
        elif a == 1:
            r1 = val
        else:
            r2 = val
    return (r0, r1, r2)


@njit(cache=True)
def _rate_pb(cp, o_pb, N, xs, xd):
    """First three components of ``(P BB)^T z1`` with ``z1 = [x; xdot]`` (a tuple; rows of ``2N`` at ``o_pb``)."""
    r0 = r1 = r2 = 0.0
    for b in range(N):
        r0 += cp[o_pb + b] * xs[b] + cp[o_pb + N + b] * xd[b]
        r1 += cp[o_pb + 2 * N + b] * xs[b] + cp[o_pb + 3 * N + b] * xd[b]
        r2 += cp[o_pb + 4 * N + b] * xs[b] + cp[o_pb + 5 * N + b] * xd[b]
    return (r0, r1, r2)


def workspace_size(n: int) -> int:
    """Floats of scratch space :func:`geometric_law` needs for ``n`` links."""
    return 4 * (2 * n + 3) + 2 * (6 + 3 * n) + 30 * n + 33


def _make_law(tracking: bool):
    """The controller's compiled law; ``tracking`` selects the variant that follows a reference."""

    def law(cp, t, y, z, n, zdot, Fth, M, simplified, diag, buf):
        """Evaluate the controller (layout of ``cp`` in :func:`_pack`); ``z = [e_x (3), e_I (3)]``.

        Writes ``Fth``, ``M``, ``zdot`` and ``diag``; returns ``(status, f)``. 3-vectors are tuples of floats; the
        length-N and length-n quantities live in the scratch array ``buf`` (:func:`workspace_size` floats): the law
        allocates nothing. ``tracking`` (a constant of the closure, so that the other variant's branches are pruned
        before typing and the set-point law compiles without the reference's code): the errors are measured from
        the reference table at ``cp[H_REF]`` (control.tracking).
        """
        N, o_kx, o_kxd, o_pb, o_p = _offsets(n)
        Pm = cp[o_p:]
        kz, sigma = cp[H_KZ], cp[H_SIGMA]
        use_ex, use_ei = cp[H_USE_EX] > 0.5, cp[H_USE_EI] > 0.5
        antiwindup = cp[H_ANTIWINDUP] > 0.5
        zero = (0.0, 0.0, 0.0)
        na = 6 + 3 * n
        if tracking:  # the reference's x_d (orders 0..3), A_d (0..2) and link frames at t
            T = buf[4 * N + 2 * na + 6 * n:4 * N + 2 * na + 30 * n + 33]
            frames, at_qd, link_stride = _targets(cp, t, T, n)
            X0, X1 = (T[T_X], T[T_X + 1], T[T_X + 2]), (T[T_X + 3], T[T_X + 4], T[T_X + 5])
            X2, X3 = (T[T_X + 6], T[T_X + 7], T[T_X + 8]), (T[T_X + 9], T[T_X + 10], T[T_X + 11])
            F0, F1 = (T[T_F], T[T_F + 1], T[T_F + 2]), (T[T_F + 3], T[T_F + 4], T[T_F + 5])
            F2 = (T[T_F + 6], T[T_F + 7], T[T_F + 8])
        else:  # the set point and the hover thrust (eqn:A with the hover term's sign fixed)
            frames, at_qd, link_stride = False, 0, 0
            X0, X1, X2, X3 = (cp[H_XD], cp[H_XD + 1], cp[H_XD + 2]), zero, zero, zero
            F0, F1, F2 = (0.0, 0.0, -cp[H_M00G]), zero, zero
        for i in range(n):
            if tracking and frames:  # the angle to the link's reference direction q_d,i
                o = at_qd + i * link_stride
                cos_link = dot3(link_vectors(y, n, i)[0], (cp[o], cp[o + 1], cp[o + 2]))
            else:
                cos_link = y[LINKS_START + 3 * i + 2]
            if cos_link < cp[H_COS_LINK]:
                return STATUS_LINK_UP, 0.0

        xs = buf[0:N]
        xd = buf[N:2 * N]
        xdd = buf[2 * N:3 * N]
        xddd = buf[3 * N:4 * N]
        acc = buf[4 * N:4 * N + na]
        jerk = buf[4 * N + na:4 * N + 2 * na]
        ws = buf[4 * N + 2 * na:4 * N + 2 * na + 6 * n]

        # Linear state [x - x_d; C^T(e3 x p_i)] and its rate (p_i = q_i, or q_i in its reference's frame).
        for k in range(3):
            xs[k] = y[X_AT + k] - X0[k]
            xd[k] = y[V_AT + k] - X1[k]
        for i in range(n):
            q, w = link_vectors(y, n, i)
            dq = link_velocity(q, w)
            if tracking:
                _store(T, 0, q)
                _store(T, 1, dq)
                _set_coordinates(xs, i, 0, T, frames)
                _set_coordinates(xd, i, 1, T, frames)
            else:
                _plain(xs, i, q)
                _plain(xd, i, dq)

        # Integral e_x (first three components) and its saturated value.
        rate = _rate_pb(cp, o_pb, N, xs, xd)
        if use_ex:
            s = (min(sigma, max(-sigma, z[0])), min(sigma, max(-sigma, z[1])), min(sigma, max(-sigma, z[2])))
            inside = (1.0 if -sigma < z[0] < sigma else 0.0, 1.0 if -sigma < z[1] < sigma else 0.0,
                      1.0 if -sigma < z[2] < sigma else 0.0)
            for k in range(3):
                # Anti-windup: stop integrating outward once sat is active (it has no effect beyond sigma).
                zdot[k] = stop_outward(z[k], rate[k], sigma) if antiwindup else rate[k]
        else:
            s = (0.0, 0.0, 0.0)
            inside = (0.0, 0.0, 0.0)
            for k in range(3):
                zdot[k] = 0.0

        # Ideal thrust A (eqn:A): the feed-forward (the hover thrust without a reference) and the feedback.
        A0 = _gain_terms(cp, o_kx, o_kxd, N, xs, xd, kz, s)
        A = (F0[0] + A0[0], F0[1] + A0[1], F0[2] + A0[2])

        b3 = thrust_axis(y)
        for k in range(3):
            diag[DIAG_A + k] = A[k]
        if simplified:
            for k in range(3):
                Fth[k] = A[k]
                M[k] = 0.0
            for k in range(3, 6):
                zdot[k] = 0.0
            return 0, np.sqrt(A[0] ** 2 + A[1] ** 2 + A[2] ** 2)
        f = -dot3(A, b3)
        for k in range(3):
            Fth[k] = -f * b3[k]

        # The model's accelerations at this thrust (``derivative_model``: the plant's, or the disturbance-free one).
        zero3 = jerk[0:3]  # zeros for the moment (jerk is written only later)
        for k in range(3):
            zero3[k] = 0.0
        accelerations_ws(y, Fth, zero3, Pm, n, acc, ws)
        for k in range(3):
            xdd[k] = acc[k] - X2[k]
        for i in range(n):
            q, w = link_vectors(y, n, i)
            dq = link_velocity(q, w)
            ddq = link_acceleration(q, w, vec3(acc, 6 + 3 * i), dq)
            if tracking:
                _store(T, 0, q)
                _store(T, 1, dq)
                _store(T, 2, ddq)
                _set_coordinates(xdd, i, 2, T, frames)
            else:
                _plain(xdd, i, ddq)
        sd = (inside[0] * zdot[0], inside[1] * zdot[1], inside[2] * zdot[2])
        Ad0 = _gain_terms(cp, o_kx, o_kxd, N, xd, xdd, kz, sd)
        Ad = (F1[0] + Ad0[0], F1[1] + Ad0[1], F1[2] + Ad0[2])

        # Jerk of the model: forward-mode derivative of the accelerations along (dq/dt, domega/dt, dFth/dt).
        b3d = thrust_axis_rate(y)
        fd = -dot3(Ad, b3) - dot3(A, b3d)
        dF = (-fd * b3[0] - f * b3d[0], -fd * b3[1] - f * b3d[1], -fd * b3[2] - f * b3d[2])
        accelerations_tangent(y, Fth, dF, acc, Pm, n, jerk, ws)
        for k in range(3):
            xddd[k] = jerk[k] - X3[k]
        for i in range(n):
            q, w = link_vectors(y, n, i)
            dw, ddw = vec3(acc, 6 + 3 * i), vec3(jerk, 6 + 3 * i)
            dq = link_velocity(q, w)
            ddq = link_acceleration(q, w, dw, dq)
            dddq = link_jerk(q, w, dw, ddw, dq, ddq)
            if tracking:
                _store(T, 0, q)
                _store(T, 1, dq)
                _store(T, 2, ddq)
                _store(T, 3, dddq)
                _set_coordinates(xddd, i, 3, T, frames)
            else:
                _plain(xddd, i, dddq)
        if use_ex:
            rate_d = _rate_pb(cp, o_pb, N, xd, xdd)
            sdd = (inside[0] * rate_d[0], inside[1] * rate_d[1], inside[2] * rate_d[2])
        else:
            sdd = zero
        Add0 = _gain_terms(cp, o_kx, o_kxd, N, xdd, xddd, kz, sdd)
        Add = (F2[0] + Add0[0], F2[1] + Add0[1], F2[2] + Add0[2])

        J = (cp[H_J], cp[H_J + 1], cp[H_J + 2], cp[H_J + 3], cp[H_J + 4], cp[H_J + 5], cp[H_J + 6], cp[H_J + 7],
             cp[H_J + 8])
        b1d = (cp[H_B1D], cp[H_B1D + 1], cp[H_B1D + 2])
        status = attitude_loop(A, Ad, Add, b1d, cp[H_THRUST], y, J, cp[H_KR], cp[H_KW], cp[H_KI], cp[H_C2], z, zdot, 3,
                               use_ei, antiwindup, cp[H_EI_MAX], cp[H_PSI_MAX], diag, M)
        return status, f

    return njit(cache=True)(variant(law, "geometric_tracking_law" if tracking else "geometric_law"))


geometric_law = _make_law(False)  # the set point of Sec. 4 (and of Sec. 3 with simplified)
geometric_tracking_law = _make_law(True)  # the same, following a reference (docs/tracking.md)


# ------------------------------------------------------------------------------------------------------------
# Configuration
# ------------------------------------------------------------------------------------------------------------
class Geometric(ControllerConfig):
    """``[controller]`` with ``kind = "geometric"``: the full geometric controller of Sec. 4 (eqn:A, eqn:Mi).

    SI units, inertial frame with e3 down; the gain defaults are the paper's Sec. 5 values.

    ``gains``: ``"paper"`` uses ``k_x, k_v, k_q, k_omega`` in ``gain_structure`` (``"consistent"``: the link gains
    act through ``hat(e3) C``, Hurwitz with the paper's numbers; ``"printed"``: the literal ``C``, unstable, kept
    to reproduce the finding); ``"lqr"`` replaces them by LQR gains on the linear model with Bryson weights
    (``lqr_*``, see ``design.bryson_weights``), and then the attitude gains default to a loop 4x faster than the
    position loop (:func:`default_attitude_gains`). Model-dependent defaults are filled in by :meth:`resolve`.
    """

    kind: Literal["geometric"] = setting("geometric", doc="the controller", title="controller kind")
    position_desired: Vec3 = setting((0.0, 0.0, 0.0), unit="m", doc="set point x_d, inertial frame (without a "
                                     "[reference]; with one, x_d follows it)")
    b1_desired: Heading = setting((1.0, 0.0, 0.0), doc="desired direction b1d of the first body axis (Sec. 4.1; "
                                  "with a [reference], its heading)")
    feedforward: Flag = setting(True, doc="with a [reference]: the flat state and inputs as feed-forward, the "
                                "feedback on the errors from them; false: track the point the cable's length above "
                                "the payload's reference, links fed back toward e3 (the baseline)")
    gains: Literal["paper", "lqr"] = setting("paper", doc="translational gains: the paper's structure from "
                                             "k_x, k_v, k_q, k_omega, or LQR with Bryson weights")
    gain_structure: Literal["consistent", "printed"] = setting(
        "consistent", doc="how the link gains enter with gains = 'paper': through hat(e3) C, or the printed C")
    k_x: Positive = setting(design.PAPER_KX, unit="N/m", doc="position gain")
    k_v: Positive = setting(design.PAPER_KV, unit="N s/m", doc="velocity gain")
    k_q: Gains | None = setting(None, unit="N/rad", doc="link angle gains, one per link; none: the paper's five "
                                "(n = 5 only)")
    k_omega: Gains | None = setting(None, unit="N s/rad", doc="link rate gains, one per link; none: the paper's "
                                    "five (n = 5 only)")
    k_R: Positive | None = setting(None, unit="N m/rad", doc="attitude gain; none: 0.65 with gains = 'paper', "
                                   "derived with 'lqr'")
    k_Omega: Positive | None = setting(None, unit="N m s/rad", doc="angular velocity gain; none: 0.11 with gains = "
                                       "'paper', derived with 'lqr'")
    k_I: NonNegative = setting(design.PAPER_KI, unit="N m/(rad s)", doc="gain of the attitude integral e_I "
                               "(eqn:Mi)")
    c_2: Positive = setting(design.PAPER_C2, unit="1/s", doc="e_I = int (e_Omega + c_2 e_R) dt "
                            "(eqn:integralterm)")
    k_z: NonNegative = setting(0.2, unit="N", doc="gain of the position integral sat_sigma(e_x) (eqn:A)")
    sigma: Positive = setting(0.3, doc="saturation level of sat_sigma(e_x); k_z sigma bounds the compensable "
                              "|Delta_x|_inf")
    lyapunov_Q: Annotated[tuple[Positive, ...], exactly(4)] = setting(
        (1000.0, 1.0, 1.0, 1.0), doc="block weights of Q in A^T P + P A = -Q on z1 = [dx, link angles, dx rate, "
        "link rates]")
    integral: Flag = setting(True, doc="both integral terms (e_x and e_I)")
    anti_windup: Flag = setting(True, doc="stop integrating e_x outward beyond sigma, and e_I beyond "
                                "integral_R_max")
    integral_R_max: Positive = setting(0.1, unit="rad s", doc="bound on the |e_I| components with anti-windup")
    max_link_angle: Number = setting(170.0, unit="deg", gt=0, le=180, doc="the run stops when a link is further "
                                     "than this from e3 (links pointing up)")
    psi_max: Number | None = setting(None, gt=0, lt=2, doc="bound psi_1 on Psi (domain D1); none: no bound")
    rate: Positive | None = setting(None, unit="Hz", doc="zero-order-hold rate; none: evaluated at every "
                                    "integrator stage")
    derivative_model: Literal["plant", "nominal"] = setting(
        "plant", doc="accelerations behind dA/dt, d2A/dt2: the plant's, or without the disturbances")
    lqr_position: Positive = setting(0.1, unit="m", doc="Bryson weight: largest position error")
    lqr_link_angle: Positive = setting(0.1, unit="rad", doc="Bryson weight: largest link angle")
    lqr_velocity: Positive = setting(0.5, unit="m/s", doc="Bryson weight: largest velocity")
    lqr_link_rate: Positive = setting(1.0, unit="rad/s", doc="Bryson weight: largest link rate")
    lqr_force: Positive | None = setting(None, unit="N", doc="Bryson weight: largest force change; none: "
                                         "0.3 M00 g")

    def resolve(self, params) -> Geometric:
        """Fill in the gains that depend on the number of links and on the model.

        With ``gains = "paper"``: ``k_q``, ``k_omega`` default to the paper's five values (n = 5 only; otherwise they
        are required) and must have one entry per link; ``k_R``, ``k_Omega`` default to the paper's 0.65 N m/rad and
        0.11 N m s/rad. With ``"lqr"``: ``k_R``, ``k_Omega`` default to :func:`default_attitude_gains` of the LQR gains.

        Parameters
        ----------
        params : cablequad.model.params.Params
            The model: its number of links ``n``, masses (kg), lengths (m) and inertia (kg m^2).

        Returns
        -------
        Geometric
            ``self`` when nothing was left unset, else a validated copy with the defaults filled in.

        Raises
        ------
        ScenarioError
            ``controller.k_q`` / ``controller.k_omega`` when missing for n != 5 or not one per link;
            ``controller.gains`` when the LQR problem has no stabilising solution.
        """
        n = params.n
        changes: dict[str, Any] = {}
        if self.gains == "paper":
            for name, paper in (("k_q", design.PAPER_KQ), ("k_omega", design.PAPER_KOMEGA)):
                given = getattr(self, name)
                if given is None and n != len(paper):
                    raise ScenarioError(f"controller.{name}", f"required with gains = 'paper' for n = {n} links "
                                        f"(one per link; the paper's defaults are for n = 5), or set gains = 'lqr'")
                if given is not None and len(given) != n:
                    raise ScenarioError(f"controller.{name}", f"must have one entry per link (n = {n}), "
                                        f"got {len(given)}")
                if given is None:
                    changes[name] = paper
            attitude = (design.PAPER_KR, design.PAPER_KOMEGA_R)
        elif self.k_R is None or self.k_Omega is None:
            try:
                Kx, _ = translational_gains(self, params)
            except ValueError as exc:  # LQR without a stabilising solution
                raise ScenarioError("controller.gains", str(exc)) from None
            attitude = default_attitude_gains(params, Kx)
        else:
            attitude = (self.k_R, self.k_Omega)
        for name, value in zip(("k_R", "k_Omega"), attitude):
            if getattr(self, name) is None:
                changes[name] = value
        return self.with_(**changes) if changes else self


class LinearSimplified(Geometric):
    """``[controller]`` with ``kind = "linear_simplified"``: the fictitious force ``u = A`` (eqn:A) acts directly.

    Sec. 3: the attitude is assumed instantaneous, with the keys of ``geometric``. The attitude dynamics are not
    part of this model: the moment is zero and ``Delta_R`` is not applied.
    """

    # Its own tag for the scenario's tagged union, with Geometric's keys (a narrower Literal than the base's).
    kind: Literal["linear_simplified"] = setting(  # type: ignore[assignment]
        "linear_simplified", doc="the controller", title="controller kind")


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
    if config.gains == "lqr":
        states = 2 * (2 * params.n + 3)  # z1 = [x; xdot] of prop:FDMM
        need = design.riccati_bytes(states, 3)
        if need > MEMORY_BUDGET:
            raise ScenarioError("controller.gains", f"'lqr' for n = {params.n} links solves a Riccati equation of "
                                f"{states} states ({size_text(need)}); the limit is {size_text(MEMORY_BUDGET)} "
                                "(give the paper's gains k_x, k_v, k_q, k_omega)")
        Q, R = design.bryson_weights(params, position=config.lqr_position, link_angle=config.lqr_link_angle,
                                     velocity=config.lqr_velocity, link_rate=config.lqr_link_rate,
                                     force=config.lqr_force)
        return design.lqr_gains(params, Q, R)
    return design.paper_gains(params, config.k_x, config.k_v, config.k_q, config.k_omega,
                              structure=config.gain_structure)


def attitude_gains(config: Geometric, params, Kx):
    """``(k_R, k_Omega)``: as configured, or :func:`default_attitude_gains` where left as None."""
    kR0, kW0 = default_attitude_gains(params, Kx)
    return (kR0 if config.k_R is None else config.k_R), (kW0 if config.k_Omega is None else config.k_Omega)


def lyapunov_weight_matrix(weights, n: int) -> np.ndarray:
    """``Q = diag(w_x I3, w_q I_2n, w_v I3, w_w I_2n)`` from the four block weights."""
    wx, wq, wv, ww = (float(w) for w in weights)
    return np.diag(np.concatenate([np.full(3, wx), np.full(2 * n, wq), np.full(3, wv), np.full(2 * n, ww)]))


def _pack(config: Geometric, params, horizon, simplified: bool):
    config = config.resolve(params)
    n = params.n
    Kx, Kxd = translational_gains(config, params)
    if config.integral:
        model = linearize(params)
        try:
            cert = design.lyapunov(model, Kx, Kxd, Q=lyapunov_weight_matrix(config.lyapunov_Q, n))
        except ValueError as exc:
            raise ScenarioError("controller.integral", f"the integral term e_x needs the Lyapunov matrix P of a "
                                f"Hurwitz closed loop, but {exc}; set integral = false to simulate these "
                                "gains") from None
        PBt = cert.PB.T[:3]  # (P BB)^T, first three rows (K_z = [k_z I3, 0])
    else:
        PBt = np.zeros((3, 2 * (2 * n + 3)))
    kR, kW = attitude_gains(config, params, Kx)
    # The model behind dA/dt knows no drag (the wind is not measured): docs/tracking.md.
    if config.derivative_model == "plant":
        model_params = params.without_drag()
    elif config.derivative_model == "nominal":
        model_params = params.without_drag().with_(force_disturbance=np.zeros(3), moment_disturbance=np.zeros(3))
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
    parts = [head, Kx.ravel(), Kxd.ravel(), PBt.ravel(), pack_params(model_params)]
    reference = None if horizon is None else horizon.reference
    outputs = None
    head[H_REF] = -1.0
    if reference is not None:  # the feed-forward on the disturbance-free model (control.tracking)
        spacing, on_nodes = horizon.spacing(config.rate)
        design_model = nominal(params)
        head[H_REF] = sum(p.size for p in parts)
        head[H_B1D:H_B1D + 3] = reference.heading
        parts.append(feedforward_table(design_model, reference, horizon.duration, spacing,
                                       feedforward=config.feedforward, extra=0 if on_nodes else EXTRA_ORDERS,
                                       max_link_angle=config.max_link_angle))
        feedforward = config.feedforward

        def outputs(t):
            return desired_outputs(design_model, reference, t, feedforward)
    cp = np.concatenate(parts)
    variants = (LINEAR_SIMPLIFIED_TRACKING, GEOMETRIC_TRACKING) if reference is not None else (LINEAR_SIMPLIFIED,
                                                                                                GEOMETRIC)
    return CompiledController(kind=variants[0 if simplified else 1].code, cp=cp, z0=np.zeros(6),
                              rate_hz=config.rate, simplified=simplified, workspace=workspace_size(n),
                              outputs=outputs)


@njit(cache=True, inline="always")
def _geometric_call(cp, t, y, z, P, n, zdot, Fth, M, diag, ws):
    return geometric_law(cp, t, y, z, n, zdot, Fth, M, False, diag, ws)


@njit(cache=True, inline="always")
def _linear_simplified_call(cp, t, y, z, P, n, zdot, Fth, M, diag, ws):
    return geometric_law(cp, t, y, z, n, zdot, Fth, M, True, diag, ws)


@njit(cache=True, inline="always")
def _geometric_tracking_call(cp, t, y, z, P, n, zdot, Fth, M, diag, ws):
    return geometric_tracking_law(cp, t, y, z, n, zdot, Fth, M, False, diag, ws)


@njit(cache=True, inline="always")
def _linear_simplified_tracking_call(cp, t, y, z, P, n, zdot, Fth, M, diag, ws):
    return geometric_tracking_law(cp, t, y, z, n, zdot, Fth, M, True, diag, ws)


GEOMETRIC = register_kind(KindRecord(
    name="geometric", code=1, law=_geometric_call, config=Geometric,
    compile=lambda config, params, horizon: _pack(config, params, horizon, simplified=False),
    status_messages=GEOMETRIC_STATUS, setpoint=H_XD, tracks=True))
LINEAR_SIMPLIFIED = register_kind(KindRecord(
    name="linear_simplified", code=2, law=_linear_simplified_call, config=LinearSimplified,
    compile=lambda config, params, horizon: _pack(config, params, horizon, simplified=True),
    status_messages=GEOMETRIC_STATUS, setpoint=H_XD, tracks=True))
# The two laws following a reference: their own codes, so their own compiled loops (the set-point loops above stay
# as they were). Internal variants that the compile function above picks, not configured on their own.
GEOMETRIC_TRACKING = register_kind(KindRecord(
    name="geometric (tracking)", code=6, law=_geometric_tracking_call, status_messages=GEOMETRIC_STATUS))
LINEAR_SIMPLIFIED_TRACKING = register_kind(KindRecord(
    name="linear_simplified (tracking)", code=7, law=_linear_simplified_tracking_call,
    status_messages=GEOMETRIC_STATUS))
