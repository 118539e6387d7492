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

The step also integrates the work ``W`` done on the system by the inputs, disturbances and drag,
``dW/dt = (Fth + Delta_x) . v + (M + Delta_R) . Omega + F_0 . v + sum_i F_i . v_i``, with the same tableau;
``E(t) - E(0) - W(t)`` then measures the integrator's energy error whatever the inputs (``eqn:estef``).

Wind: with drag, each stage writes the wind at its time ``t + c_s h`` into the packed model
(:func:`~cablequad.model.dynamics.fast.set_wind`) and adds the drag's share to the drag-free accelerations
(:func:`~cablequad.model.dynamics.fast.add_drag`, which also gives the drag's power). The loops build the wind
table on the grid of the stage times (spacing ``h / 2``: stages 2 and 3 share ``t + h / 2``, stage 4 is the next
step's stage 1), so every stage reads a node of the sampled realization itself and no interpolated value
(``docs/wind-and-drag.md``).

Flat layouts: the state ``y`` as in :mod:`cablequad.model.state`; the algebra vector (increments and stage slopes)
``[x (3) | v (3) | theta (3) | Omega (3) | phi (3n) | omega (3n) | z (nz) | W (1)]``.

Slack: after every stage's tension solve the step compares the rod tensions with ``-tol``
(:func:`~cablequad.model.dynamics.fast.slack_tolerance`, the solve's round-off); a rod below it is compressed, and
the model is then a chain of rigid rods rather than a cable (``docs/tension-and-slack.md``). Under
``on_slack = "stop"`` the step returns :data:`CABLE_SLACK` at the first such stage, the state unchanged (the time
reported is that *stage's* time, ``t + c_s h``); under ``"continue"`` it finishes and flags the links, and the
loop that called it logs the intervals (:func:`log_slack`, :class:`SlackIntervals`).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from ..model.dynamics.fast import (
    P_DR,
    P_DX,
    accelerations_ws,
    add_drag,
    has_drag,
    set_wind,
    slack_tolerance,
)
from ..model.geometry import _rodrigues_coefficients, dexpinv3, reorthonormalize_flat, rotate3
from ..model.state import LINKS_START, OMEGA_AT, R_AT, V_AT, X_AT, vec3
from .kinds import DIAG_SIZE, control_law

# Where each part starts in an algebra vector: phi_i at A_PHI + 3 i, omega_i at A_PHI + 3 n + 3 i, then z at
# A_PHI + 6 n and W last.
A_X, A_V, A_THETA, A_OMEGA, A_PHI = 0, 3, 6, 9, 12
#: Status of :func:`rkmk4_step` (and of the loops around it) when a rod is compressed under ``on_slack = "stop"``.
CABLE_SLACK = 2
# The slack record ``Workspace.slack`` (floats): 1.0 to stop at a compressed rod (0.0 to continue), the number of
# links flagged in the last step, the number of open intervals, the closed intervals written into
# ``Workspace.intervals`` since it was last drained, then per link the stage time (s) at which the last step found
# it compressed (NaN if not) and the start (s) of its open interval (NaN when taut).
SL_STOP, SL_FLAGGED, SL_OPEN, SL_COUNT, SL_TIMES = 0, 1, 2, 3, 4
ON_SLACK = ("stop", "continue")


@njit(cache=True)
def retract(y0, z0, th, n, nz, ys, zs):
    """Stage point ``y0 (+) th``: translate the Euclidean parts, rotate R and every q_i by exponentials."""
    for k in range(3):
        ys[X_AT + k] = y0[X_AT + k] + th[A_X + k]
        ys[V_AT + k] = y0[V_AT + k] + th[A_V + k]
    # R = R0 exp(hat(theta)), exp by Rodrigues: E = I + a W + b W^2 (scalar arithmetic, no allocation)
    tx, ty, tz = vec3(th, A_THETA)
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
        r0, r1, r2 = vec3(y0, R_AT + 3 * a)
        ys[R_AT + 3 * a] = r0 * e00 + r1 * e10 + r2 * e20
        ys[R_AT + 3 * a + 1] = r0 * e01 + r1 * e11 + r2 * e21
        ys[R_AT + 3 * a + 2] = r0 * e02 + r1 * e12 + r2 * e22
    for k in range(3):
        ys[OMEGA_AT + k] = y0[OMEGA_AT + k] + th[A_OMEGA + k]
    wb, ab = LINKS_START + 3 * n, A_PHI + 3 * n  # omega_1 in y, in th
    for i in range(n):
        j = LINKS_START + 3 * i
        ys[j], ys[j + 1], ys[j + 2] = rotate3(vec3(th, A_PHI + 3 * i), vec3(y0, j))  # q_i <- exp(hat(phi_i)) q_i
        for k in range(3):
            ys[wb + 3 * i + k] = y0[wb + 3 * i + k] + th[ab + 3 * i + k]
    for k in range(nz):
        zs[k] = z0[k] + th[A_PHI + 6 * n + k]


@njit(cache=True)
def algebra_field(th, ys, acc, n, nz, zdot, K):
    """Slope in algebra coordinates at the stage point ``ys`` reached by increment ``th``.

    ``acc`` holds ``[ddx, dOmega, domega_i]`` at ``ys``; ``zdot`` the controller-state derivative.
    """
    for k in range(3):
        K[A_X + k] = ys[V_AT + k]
        K[A_V + k] = acc[k]
        K[A_OMEGA + k] = acc[3 + k]
    # theta: Jr(theta)^-1 Omega = Omega + 1/2 theta x Omega + c theta x (theta x Omega)
    K[A_THETA], K[A_THETA + 1], K[A_THETA + 2] = dexpinv3(1.0, vec3(th, A_THETA), vec3(ys, OMEGA_AT))
    wb, ab = LINKS_START + 3 * n, A_PHI + 3 * n  # omega_1 in y, in K
    for i in range(n):
        a0 = A_PHI + 3 * i
        # phi: Jl(phi)^-1 omega = omega - 1/2 phi x omega + c phi x (phi x omega)
        K[a0], K[a0 + 1], K[a0 + 2] = dexpinv3(-1.0, vec3(th, a0), vec3(ys, wb + 3 * i))
        for k in range(3):
            K[ab + 3 * i + k] = acc[6 + 3 * i + k]
    for k in range(nz):
        K[A_PHI + 6 * n + k] = zdot[k]


@njit(cache=True)
def input_power(y, Fth, M, P):
    """Power (W) of the control force, the moment and the disturbances at state ``y`` (the drag's:
    :func:`~cablequad.model.dynamics.fast.drag_power`)."""
    p = 0.0
    for k in range(3):
        p += (Fth[k] + P[P_DX + k]) * y[V_AT + k] + (M[k] + P[P_DR + k]) * y[OMEGA_AT + k]
    return p


@njit(cache=True)
def project(y, n):
    """Remove round-off from R and |q_i|, and the normal component of omega_i (see the module docstring)."""
    reorthonormalize_flat(y, R_AT)
    for i in range(n):
        j = LINKS_START + 3 * i
        k = LINKS_START + 3 * n + 3 * i
        nq = np.sqrt(y[j] * y[j] + y[j + 1] * y[j + 1] + y[j + 2] * y[j + 2])
        qx, qy, qz = y[j] / nq, y[j + 1] / nq, y[j + 2] / nq
        y[j], y[j + 1], y[j + 2] = qx, qy, qz
        s = qx * y[k] + qy * y[k + 1] + qz * y[k + 2]
        y[k] -= s * qx
        y[k + 1] -= s * qy
        y[k + 2] -= s * qz


class Workspace(NamedTuple):
    """Scratch arrays of :func:`rkmk4_step`, allocated once per run (:func:`make_workspace`) so that the step
    allocates nothing. ``na = 13 + 6 n + nz`` is the length of an algebra vector."""

    ys: np.ndarray  # (ny,) the stage point
    zs: np.ndarray  # (max(nz, 1),) its controller states
    th: np.ndarray  # (na,) the increment to the stage point
    K: np.ndarray  # (4, na) the stage slopes
    acc: np.ndarray  # (6 + 3n,) accelerations at the stage point
    zdot: np.ndarray  # (max(nz, 1),) dz/dt at the stage point
    tension: np.ndarray  # (8n,) workspace of accelerations_ws and add_drag (the tensions in [2n:3n])
    tension0: np.ndarray  # (n,) the tensions of the step's first stage: at its start state and inputs, N
    Fth: np.ndarray  # (3,) control force at the stage point, N
    M: np.ndarray  # (3,) body moment at the stage point, N m
    diag: np.ndarray  # (DIAG_SIZE,) the law's diagnostics at the stage point (not recorded)
    law: np.ndarray  # (max(n_law, 1),) the control law's scratch space
    slack: np.ndarray  # (4 + 2n,) the slack record (SL_* offsets)
    intervals: np.ndarray  # (capacity, 3) closed slack intervals (t_start s, t_end s, link 1-based), see log_slack


def make_workspace(n, nz, n_law, on_slack: str = "stop") -> Workspace:
    """A :class:`Workspace` for ``n`` links, ``nz`` controller states and a law needing ``n_law`` floats.

    ``on_slack`` is ``"stop"`` (a compressed rod ends the step with :data:`CABLE_SLACK`) or ``"continue"``.
    """
    if on_slack not in ON_SLACK:
        raise ValueError(f"on_slack must be one of {ON_SLACK}, got {on_slack!r}")
    ny = LINKS_START + 6 * n
    na = A_PHI + 6 * n + nz + 1
    slack = np.full(SL_TIMES + 2 * n, np.nan)
    slack[:SL_TIMES] = (1.0 if on_slack == "stop" else 0.0, 0.0, 0.0, 0.0)
    return Workspace(ys=np.empty(ny), zs=np.empty(max(nz, 1)), th=np.empty(na), K=np.empty((4, na)),
                     acc=np.empty(6 + 3 * n), zdot=np.empty(max(nz, 1)), tension=np.empty(8 * n),
                     tension0=np.empty(n), Fth=np.empty(3), M=np.empty(3), diag=np.empty(DIAG_SIZE),
                     law=np.empty(max(n_law, 1)), slack=slack, intervals=np.empty((1, 3)))


@njit(cache=True)
def flag_slack(t, y, Fth, P, n, tension, slack):
    """Flag the rods of stage point ``y`` (time ``t``, s) whose tension ``tension[2 n:3 n]`` is below ``-tol``.

    ``tol`` is :func:`~cablequad.model.dynamics.fast.slack_tolerance` (N). Under ``stop`` only the most compressed
    rod is flagged and the result is True when one is; under ``continue`` every compressed rod not yet flagged in
    this step gets the stage time, and the result is False.
    """
    tol = slack_tolerance(y, Fth, P, n)
    worst, at = -tol, -1
    for i in range(n):
        T = tension[2 * n + i]
        if T < -tol:
            if slack[SL_STOP] == 0.0:
                if np.isnan(slack[SL_TIMES + i]):
                    slack[SL_TIMES + i] = t
                    slack[SL_FLAGGED] += 1.0
            elif T < worst:
                worst, at = T, i
    if at >= 0:
        slack[SL_TIMES + at] = t
        slack[SL_FLAGGED] = 1.0
        return True
    return False


@njit(cache=True)
def clear_flags(slack, n):
    """Forget the rods flagged by the last step (or sample), before the next one is checked."""
    if slack[SL_FLAGGED] > 0.0:
        slack[SL_FLAGGED] = 0.0
        for i in range(n):
            slack[SL_TIMES + i] = np.nan


@njit(cache=True)
def log_slack(t, n, slack, intervals):
    """After a step from ``t`` (s) under ``continue``: open an interval for each rod flagged in it, and close the
    open interval of each rod that was not, at ``t`` (the end of its last compressed step) into ``intervals``."""
    since = SL_TIMES + n
    for i in range(n):
        flagged = not np.isnan(slack[SL_TIMES + i])
        if flagged and np.isnan(slack[since + i]):
            slack[since + i] = slack[SL_TIMES + i]
            slack[SL_OPEN] += 1.0
        elif not flagged and not np.isnan(slack[since + i]):
            c = int(slack[SL_COUNT])
            intervals[c, 0], intervals[c, 1], intervals[c, 2] = slack[since + i], t, i + 1.0
            slack[SL_COUNT] += 1.0
            slack[since + i] = np.nan
            slack[SL_OPEN] -= 1.0


class SlackIntervals:
    """The slack intervals of one run under ``on_slack = "continue"``, collected from a :class:`Workspace`.

    Before each compiled call of ``k`` steps, :meth:`room` makes space for the intervals they can close (each needs
    a compressed step before it: at most ``k // 2 + 2`` a link); after it, :meth:`drain` takes them; at the end,
    :meth:`close` ends the open ones.
    """

    def __init__(self):
        self.rows: list = []

    def room(self, ws: Workspace, k: int) -> Workspace:
        """``ws``, with room in ``ws.intervals`` for what ``k`` steps can close (a new workspace if it grew)."""
        n = (ws.slack.size - SL_TIMES) // 2
        need = n * (k // 2 + 2)
        if ws.slack[SL_STOP] == 0.0 and ws.intervals.shape[0] < need:
            return ws._replace(intervals=np.empty((need, 3)))
        return ws

    def drain(self, ws: Workspace) -> None:
        """Take the intervals closed since the last call out of ``ws``."""
        c = int(ws.slack[SL_COUNT])
        self.rows.extend(map(tuple, ws.intervals[:c]))
        ws.slack[SL_COUNT] = 0.0

    def close(self, ws: Workspace, t_end: float) -> np.ndarray:
        """All intervals ``(t_start, t_end, link)`` (s, s, 1-based), ordered by start; the open ones end at
        ``t_end`` (s)."""
        self.drain(ws)
        n = (ws.slack.size - SL_TIMES) // 2
        since = ws.slack[SL_TIMES + n:]
        rows = self.rows + [(since[i], t_end, i + 1.0) for i in range(n) if np.isfinite(since[i])]
        return np.array(sorted(rows), dtype=float).reshape(-1, 3)


def slack_stop(ws: Workspace) -> tuple[str, float]:
    """After :data:`CABLE_SLACK`: the message ``cable went slack: link i at t = ... s`` and that stage's time (s)."""
    n = (ws.slack.size - SL_TIMES) // 2
    times = ws.slack[SL_TIMES:SL_TIMES + n]
    i = int(np.nanargmin(times))
    return slack_message(i, float(times[i])), float(times[i])


def slack_message(link: int, t: float) -> str:
    """The message of a run stopped by a compressed rod: ``cable went slack: link i at t = ... s``.

    Parameters
    ----------
    link : int
        The rod, from 0 (the message counts from 1).
    t : float
        The time of the stage that found it (s).

    Returns
    -------
    str
        One line.
    """
    return f"cable went slack: link {link + 1} at t = {t:.6g} s"


@njit(cache=True)
def rkmk4_step(t, h, y, z, work, P, n, nz, kind, cp, hold, Fh, Mh, ws):
    """Advance ``(y, z, work[0])`` in place by one RKMK4 step of size ``h`` (s) from time ``t``.

    With ``hold`` the inputs ``(Fh, Mh)`` are held (zero-order hold) and ``z`` is left alone; otherwise the
    control law is evaluated at every stage and ``z`` integrated with the plant. ``ws`` is a :class:`Workspace`.
    Returns the control status (``0`` = ok), or :data:`CABLE_SLACK` when a stage finds a compressed rod under
    ``stop`` (module docstring); on a non-zero status ``y`` and ``z`` are unchanged. Once the first stage is
    evaluated, ``ws.tension0`` holds the rod tensions (N) at ``(t, y)`` under the inputs applied there.
    """
    ys, zs, th, K, acc, zdot, tension, tension0, Fth, M, diag, law, slack, _ = ws  # unpacked once (faster)
    c_stage = (0.0, 0.5, 0.5, 1.0)
    na = A_PHI + 6 * n + nz + 1
    if slack[SL_FLAGGED] > 0.0:
        clear_flags(slack, n)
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
            status, _ = control_law(kind, cp, t + c_stage[s] * h, ys, zs, P, n, zdot, Fth, M, diag, law)
            if status != 0:
                return status
        accelerations_ws(ys, Fth, M, P, n, acc, tension)
        p_drag = 0.0
        if has_drag(P, n):  # the wind at the stage's time, then the drag's share (superposition) and its power
            set_wind(P, n, t + c_stage[s] * h)
            p_drag = add_drag(ys, P, n, acc, tension)
        if s == 0:  # stage 1's tensions are kept: those of a sample taken at t
            for i in range(n):
                tension0[i] = tension[2 * n + i]
        for i in range(n):  # the tensions are in the workspace: a rod below 0 is checked against round-off
            if tension[2 * n + i] < 0.0:
                if flag_slack(t + c_stage[s] * h, ys, Fth, P, n, tension, slack):
                    return CABLE_SLACK
                break
        algebra_field(th, ys, acc, n, nz, zdot, K[s])
        K[s, na - 1] = input_power(ys, Fth, M, P) + p_drag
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
