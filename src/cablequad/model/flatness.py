"""Differential flatness of the quadrotor with an n-link cable: the payload position is a flat output.

From the payload position ``y(t) = x_n(t)`` and its derivatives up to order ``2 n + 4`` at one instant, the whole
state on ``R^3 x R^3 x SO(3) x R^3 x (TS^2)^n`` and the inputs ``(f, M)`` that produce that motion follow by
algebra and differentiation alone (derivation: ``docs/flatness.md``). Working from the payload inward, with
``t_{n+1} = 0`` and the signs of :mod:`cablequad.model.dynamics.fast` (``q_i`` from mass ``i-1`` toward mass
``i``, e3 down, rod i pulls mass i by ``-t_i q_i``)::

    t_i q_i = m_i g e3 + t_{i+1} q_{i+1} - m_i x_i''       (t_i = |rhs|, q_i = rhs / t_i)
    x_{i-1} = x_i - l_i q_i
    f R e3  = m g e3 + Delta_x + t_1 q_1 - m x_0''          (eqn:xddot; f = |rhs|, b3 = R e3 = rhs / f)
    R = [b1, b2, b3] from b1d as R_c of Sec. 4 (eqn:b3c),  Omega = (R^T dR/dt)^vee,
    M = J dOmega/dt + Omega x J Omega - Delta_R             (eqn:Wdot)

Every time derivative is carried exactly by truncated Taylor series (:class:`Taylor`): a series holds the
normalized coefficients ``c_k = u^(k)(t) / k!``; products are Cauchy products, ``1/u`` and ``sqrt(u)`` are the
standard recurrences, and differentiation shifts the coefficients (dropping the last one), so each series knows how
many orders it still carries exactly. No finite differences anywhere. Not in the simulation hot path.
"""

from __future__ import annotations

from dataclasses import dataclass
from math import factorial
from pathlib import Path
from typing import Any

import numpy as np

from .params import Params
from .state import State

E3 = np.array([0.0, 0.0, 1.0])


class Taylor:
    """Truncated Taylor series in time of a scalar or a 3-vector, at one instant or at a batch of instants.

    Exact in its ``K`` coefficients. The coefficients are stored with the orders first and the components last:
    shape ``(K, *batch, d)`` with ``d = 1`` for a scalar and ``d = 3`` for a vector; ``batch`` is ``()`` for one
    instant or e.g. ``(T,)`` for ``T`` instants, every operation acting on all of them at once.

    Parameters
    ----------
    coeffs : array_like, shape (K,), (K, 3) or (K, *batch, d)
        Normalized coefficients ``c_k = u^(k)(t0) / k!`` for ``k = 0..K-1``: a 1-D array is one scalar series,
        otherwise the last axis holds the components (1 or 3).

    Attributes
    ----------
    c : ndarray, shape (K, *batch, d)
        The coefficients.

    Raises
    ------
    ValueError
        If the last axis is neither 1 nor 3.
    """

    def __init__(self, coeffs):
        c = np.asarray(coeffs, dtype=float)
        if c.ndim == 1:
            c = c[:, None]
        if c.shape[-1] not in (1, 3):
            raise ValueError(f"Taylor: the last axis holds 1 or 3 components, got shape {c.shape}")
        self.c = c

    # ---- construction and read-out ----------------------------------------------------------------------
    @classmethod
    def from_derivatives(cls, derivs) -> "Taylor":
        """The series whose ``k``-th derivative is ``derivs[k]``.

        Parameters
        ----------
        derivs : array_like, shape (K,), (K, 3) or (K, *batch, d)
            ``u(t0), u'(t0), ..., u^(K-1)(t0)`` (layout of :class:`Taylor`).

        Returns
        -------
        Taylor
            The series (coefficients ``derivs[k] / k!``).
        """
        c = Taylor(derivs).c
        return cls(c / _factorials(c))

    @classmethod
    def constant(cls, value, order: int) -> "Taylor":
        """A constant carried to ``order`` (``order + 1`` coefficients, all but the first zero).

        Parameters
        ----------
        value : float or array_like, shape (3,) or (*batch, d)
            The constant.
        order : int
            Highest derivative order carried.

        Returns
        -------
        Taylor
            The constant series.
        """
        v = np.atleast_1d(np.asarray(value, dtype=float))
        c = np.zeros((order + 1,) + v.shape)
        c[0] = v
        return cls(c)

    @property
    def order(self) -> int:
        """Highest derivative order carried exactly (``K - 1``).

        Returns
        -------
        int
            ``K - 1``.
        """
        return self.c.shape[0] - 1

    def derivatives(self) -> np.ndarray:
        """The derivatives ``u^(k)(t0) = k! c_k`` for ``k = 0..K-1``.

        Returns
        -------
        ndarray, shape (K, *batch, d)
            The derivatives.
        """
        return self.c * _factorials(self.c)

    def value(self, k: int = 0) -> np.ndarray:
        """The ``k``-th derivative at ``t0``.

        Parameters
        ----------
        k : int, optional
            Derivative order (``<= order``). Default 0.

        Returns
        -------
        ndarray, shape (*batch, d)
            ``k! c_k``.
        """
        return self.c[k] * float(factorial(k))

    # ---- calculus -------------------------------------------------------------------------------------------
    def deriv(self) -> "Taylor":
        """The time derivative (one order fewer: ``c'_k = (k + 1) c_{k+1}``).

        Returns
        -------
        Taylor
            ``du/dt``.
        """
        k = np.arange(1, self.c.shape[0], dtype=float).reshape((-1,) + (1,) * (self.c.ndim - 1))
        return Taylor(self.c[1:] * k)

    # ---- arithmetic (results carry the smaller of the two orders) ---------------------------------------------
    def _pair(self, other):
        b = other.c if isinstance(other, Taylor) else None
        if b is None:
            return self.c, None
        K = min(self.c.shape[0], b.shape[0])
        return self.c[:K], b[:K]

    def __add__(self, other) -> "Taylor":
        a, b = self._pair(other)
        if b is None:
            c = a.copy()
            c[0] = c[0] + np.asarray(other, dtype=float)
            return Taylor(c)
        return Taylor(a + b)

    def __neg__(self) -> "Taylor":
        return Taylor(-self.c)

    def __sub__(self, other) -> "Taylor":
        return self + (-other)

    def __mul__(self, other) -> "Taylor":
        """Product with a float, or with a series of which at least one factor is scalar (Cauchy product)."""
        a, b = self._pair(other)
        if b is None:
            return Taylor(a * float(other))
        if a.shape[-1] == 3 and b.shape[-1] == 3:
            raise TypeError("Taylor * Taylor needs a scalar factor; use dot or cross for two vectors")
        return Taylor(_cauchy(a, b, np.multiply))

    __rmul__ = __mul__

    def dot(self, other: "Taylor") -> "Taylor":
        """Scalar product of two vector series.

        Parameters
        ----------
        other : Taylor
            A vector series.

        Returns
        -------
        Taylor
            ``u . w`` (scalar series).
        """
        a, b = self._pair(other)
        return Taylor(_cauchy(a, b, _dot3))

    def cross(self, other: "Taylor") -> "Taylor":
        """Cross product ``u x w`` (a vector series) of this vector series ``u`` and ``other`` = ``w``.

        Parameters
        ----------
        other : Taylor
            The right factor ``w``, a vector series.

        Returns
        -------
        Taylor
            ``(u x w)_k = sum_{j<=k} u_j x w_{k-j}``, as many orders as the shorter factor.
        """
        a, b = self._pair(other)
        return Taylor(_cauchy(a, b, _cross3))

    def reciprocal(self) -> "Taylor":
        """``1 / u`` of a scalar series with ``u(t0) != 0``: ``w_k = -(sum_{j=1..k} u_j w_{k-j}) / u_0``.

        Returns
        -------
        Taylor
            ``1 / u``.
        """
        u = self.c
        w = np.zeros_like(u)
        w[0] = 1.0 / u[0]
        for k in range(1, u.shape[0]):
            w[k] = -np.einsum("j...,j...->...", u[1:k + 1], w[k - 1::-1]) / u[0]
        return Taylor(w)

    def sqrt(self) -> "Taylor":
        """``sqrt(u)`` of a scalar series with ``u(t0) > 0``: ``s_k = (u_k - sum_{j=1..k-1} s_j s_{k-j}) / (2 s_0)``.

        Returns
        -------
        Taylor
            ``sqrt(u)``.
        """
        u = self.c
        s = np.zeros_like(u)
        s[0] = np.sqrt(u[0])
        for k in range(1, u.shape[0]):
            s[k] = (u[k] - np.einsum("j...,j...->...", s[1:k], s[k - 1:0:-1])) / (2.0 * s[0])
        return Taylor(s)

    def norm(self) -> "Taylor":
        """Euclidean norm ``|u| = sqrt(u . u)`` of a vector series with ``u(t0) != 0``.

        Returns
        -------
        Taylor
            ``|u|`` (scalar series).
        """
        return self.dot(self).sqrt()


def _factorials(c: np.ndarray) -> np.ndarray:
    """``k!`` for ``k = 0..K-1``, shaped to broadcast against coefficients ``c`` whose first axis is the order."""
    fact = np.array([float(factorial(k)) for k in range(c.shape[0])])
    return fact.reshape((-1,) + (1,) * (c.ndim - 1))


def _dot3(u: np.ndarray, w: np.ndarray) -> np.ndarray:
    """``u . w`` over the last axis, kept as a length-1 axis (broadcasting)."""
    return (u[..., 0] * w[..., 0] + u[..., 1] * w[..., 1] + u[..., 2] * w[..., 2])[..., None]


def _cross3(u: np.ndarray, w: np.ndarray) -> np.ndarray:
    """``u x w`` over the last axis (broadcasting; cheaper than ``np.cross`` on many small blocks)."""
    return np.stack([u[..., 1] * w[..., 2] - u[..., 2] * w[..., 1], u[..., 2] * w[..., 0] - u[..., 0] * w[..., 2],
                     u[..., 0] * w[..., 1] - u[..., 1] * w[..., 0]], axis=-1)


def _cauchy(a: np.ndarray, b: np.ndarray, product) -> np.ndarray:
    """``(a * b)_k = sum_{j<=k} product(a_j, b_{k-j})`` for coefficient arrays with the order first."""
    K = a.shape[0]
    first = product(a[0], b)
    out = first.copy()
    for j in range(1, K):
        out[j:] += product(a[j], b[:K - j])
    return out


@dataclass(frozen=True)
class FlatState:
    """State and inputs that realize a given payload motion (the result of :func:`flat_state`).

    Parameters
    ----------
    state : State
        Full state ``(x, v, R, Omega, q_i, omega_i)`` (SI, inertial frame with e3 down; ``Omega`` body frame).
    thrust : float
        ``f`` (N, along ``-R e3``), positive.
    moment : ndarray, shape (3,)
        ``M`` (N m, body frame), ``eqn:Wdot``.
    tensions : ndarray, shape (n,)
        Rod tensions ``t_i`` (N), positive (taut).
    quadrotor_derivatives : ndarray, shape (5, 3)
        Quadrotor position ``x`` and its derivatives of orders 0..4 (m, m/s, ... inertial).
    mass_positions : ndarray, shape (n, 3)
        Positions ``x_i`` of the link masses (m, inertial), the last being the payload.
    """

    state: State
    thrust: float
    moment: np.ndarray
    tensions: np.ndarray
    quadrotor_derivatives: np.ndarray
    mass_positions: np.ndarray


@dataclass(frozen=True)
class FlatSeries:
    """The flat map as truncated Taylor series (the result of :func:`flat_series`), at one or a batch of instants.

    Every entry is a :class:`Taylor` with the batch of the payload series it came from; each carries the orders
    its construction leaves exact (the payload's order ``K - 1`` less two per link for ``q_i``, ``K - 1 - 2 n``
    for ``x``, two fewer for ``thrust_vector``, ``f`` and ``R``'s columns, three fewer for ``Omega``, four fewer for
    ``moment``). Where a tension or the thrust is zero the entries are not finite (see :func:`flat_state`).

    Parameters
    ----------
    x : Taylor
        Quadrotor position (m, inertial, e3 down).
    thrust_vector : Taylor
        ``f b3 = f R e3 = m g e3 + Delta_x + t_1 q_1 - m x''`` (N, inertial; eqn:xddot).
    thrust : Taylor
        ``f = |f b3|`` (N).
    b1, b2, b3 : Taylor
        Columns of ``R`` (``R_c`` of Sec. 4 built from the heading).
    Omega : Taylor
        Angular velocity ``(R^T R')^vee`` (rad/s, body frame).
    moment : Taylor
        ``M = J Omega' + Omega x J Omega - Delta_R`` (N m, body frame; eqn:Wdot).
    q : tuple of Taylor
        Link directions ``q_1 .. q_n``.
    pulls : tuple of Taylor
        ``t_i q_i`` of every link (N, inertial): the tension's vector, through zero where a link goes slack.
    tensions : tuple of Taylor
        ``t_i = |t_i q_i|`` (N).
    positions : tuple of Taylor
        Mass positions ``x_1 .. x_n`` (m, inertial), the last the payload.
    """

    x: Taylor
    thrust_vector: Taylor
    thrust: Taylor
    b1: Taylor
    b2: Taylor
    b3: Taylor
    Omega: Taylor
    moment: Taylor
    q: tuple
    pulls: tuple
    tensions: tuple
    positions: tuple


def _unit(vec: Taylor) -> tuple[Taylor, Taylor]:
    """``(|vec|, vec / |vec|)`` as series (not finite where ``vec = 0``)."""
    mag = vec.dot(vec).sqrt()
    return mag, vec * mag.reciprocal()


def flat_series(params: Params, y: Taylor, heading=(1.0, 0.0, 0.0)) -> FlatSeries:
    """The flat map of the payload series ``y = x_n``: every state, input and tension as a series (no checks).

    Parameters
    ----------
    params : Params
        The model (any ``n``, unequal masses and lengths; ``Delta_x`` and ``Delta_R`` are taken into account).
    y : Taylor
        Payload position (m, inertial, e3 down) as a vector series of ``K >= 2 n + 5`` coefficients, at one instant
        or a batch of them.
    heading : array_like, shape (3,) or Taylor, optional
        Desired first body axis ``b1d`` (constant, or a vector series with the batch of ``y``); projected onto the
        plane normal to ``b3`` as ``R_c`` of Sec. 4. Default ``e1``.

    Returns
    -------
    FlatSeries
        The series; entries are not finite where a tension or the thrust vanishes, or ``b1d`` is parallel to
        ``b3``: :func:`flat_state` checks one instant, ``cablequad.control.tracking`` a whole path.
    """
    g = params.gravity
    masses, lengths = params.link_masses, params.link_lengths
    n = params.n
    x = y
    pull: Taylor | None = None  # t_{i+1} q_{i+1}
    q: list[Taylor] = [None] * n  # type: ignore[list-item]
    pulls, tensions, positions = list(q), list(q), list(q)
    with np.errstate(divide="ignore", invalid="ignore"):
        for i in range(n - 1, -1, -1):
            positions[i] = x
            rhs = x.deriv().deriv() * (-masses[i]) + masses[i] * g * E3
            if pull is not None:
                rhs = rhs + pull
            tensions[i], q[i] = _unit(rhs)
            pulls[i] = pull = rhs
            x = x - q[i] * lengths[i]
        assert pull is not None
        # Quadrotor (eqn:xddot): f b3 = m g e3 + Delta_x + t_1 q_1 - m x_0''.
        A = x.deriv().deriv() * (-params.mass) + pull + (params.mass * g * E3 + params.force_disturbance)
        f, b3 = _unit(A)
        hd = heading if isinstance(heading, Taylor) else Taylor.constant(
            np.broadcast_to(np.asarray(heading, dtype=float), b3.c.shape[1:]), b3.order)
        side = b3.cross(hd)  # |b3 x b1d| b2
        b2 = side * side.norm().reciprocal()
        b1 = b2.cross(b3)  # = -hat(b3)^2 b1d / |hat(b3)^2 b1d| (eqn:b3c's R_c)
        # Omega = (R^T dR/dt)^vee: Omega_1 = b3 . b2', Omega_2 = b1 . b3', Omega_3 = b2 . b1'.
        Omega = Taylor(np.concatenate([b3.dot(b2.deriv()).c, b1.dot(b3.deriv()).c, b2.dot(b1.deriv()).c], axis=-1))
        J = params.inertia
        JW = Taylor(Omega.c @ J.T)
        moment = Taylor(Omega.deriv().c @ J.T) + Omega.cross(JW) - params.moment_disturbance
    return FlatSeries(x=x, thrust_vector=A, thrust=f, b1=b1, b2=b2, b3=b3, Omega=Omega, moment=moment, q=tuple(q),
                      pulls=tuple(pulls), tensions=tuple(tensions), positions=tuple(positions))


def flat_state(params: Params, y_derivs, b1d=(1.0, 0.0, 0.0), b1d_derivs=None) -> FlatState:
    """State and inputs of ``eqn:ELwm``/``eqn:Wdot`` realizing a payload motion: the flat map from ``y = x_n``.

    Parameters
    ----------
    params : Params
        The model (any ``n``, unequal masses and lengths; ``Delta_x`` and ``Delta_R`` are taken into account).
    y_derivs : array_like, shape (2 n + 5, 3)
        Payload position ``y = x_n`` (m, inertial, e3 down) and its time derivatives of orders ``0..2 n + 4``.
    b1d : array_like, shape (3,), optional
        Desired first body axis (heading), projected onto the plane normal to ``b3`` as ``R_c`` of Sec. 4.
        Default ``e1``. Ignored when ``b1d_derivs`` is given.
    b1d_derivs : array_like, shape (k, 3), optional
        ``b1d`` and its derivatives of orders ``0..k-1`` (``k <= 3`` is used; missing orders are zero).
        Default: ``b1d`` constant.

    Returns
    -------
    FlatState
        The state, ``f``, ``M``, the tensions, the quadrotor position's derivatives and the mass positions.

    Raises
    ------
    ValueError
        If ``y_derivs`` has the wrong shape, a rod tension or the thrust is not positive (the link is named), or
        ``b1d`` is parallel to ``b3``.
    """
    n = params.n
    N = 2 * n + 4
    yd = np.asarray(y_derivs, dtype=float)
    if yd.shape != (N + 1, 3):
        raise ValueError(f"y_derivs: shape {yd.shape}, expected ({N + 1}, 3) (orders 0..2n+4 for n = {n})")
    if b1d_derivs is None:
        b1d_derivs = np.asarray(b1d, dtype=float).reshape(1, 3)
    hd = np.zeros((5, 3))
    bd = np.asarray(b1d_derivs, dtype=float)[:3]
    hd[:bd.shape[0]] = bd
    fs = flat_series(params, Taylor.from_derivatives(yd), Taylor.from_derivatives(hd))
    g = params.gravity
    for i in range(n - 1, -1, -1):  # from the payload inward: the first slack link met is named
        if not fs.pulls[i].c[0] @ fs.pulls[i].c[0] > (1e-9 * params.link_masses[i] * g) ** 2:
            raise ValueError(f"tension of link {i + 1}: {fs.tensions[i].c[0, 0]:.3g} N is not positive "
                             f"(the flat map needs it > 0)")
    if not fs.thrust.c[0, 0] > 1e-9 * params.M00 * g:
        raise ValueError(f"thrust f: {fs.thrust.c[0, 0]:.3g} N is not positive (the flat map needs it > 0)")
    if not np.linalg.norm(np.cross(fs.b3.c[0], hd[0])) > 1e-9 * np.linalg.norm(hd[0]):
        raise ValueError("b1d: parallel to b3 = R e3, the heading is undefined")
    R = np.column_stack([fs.b1.c[0], fs.b2.c[0], fs.b3.c[0]])
    q = np.array([s.c[0] for s in fs.q])
    omega = np.array([np.cross(s.c[0], s.value(1)) for s in fs.q])  # q' = omega x q, omega . q = 0
    quad = fs.x.derivatives()
    state = State(x=quad[0], v=quad[1], R=R, Omega=fs.Omega.c[0], q=q, omega=omega)
    return FlatState(state=state, thrust=float(fs.thrust.c[0, 0]), moment=fs.moment.c[0],
                     tensions=np.array([s.c[0, 0] for s in fs.tensions]), quadrotor_derivatives=quad,
                     mass_positions=np.array([s.c[0] for s in fs.positions]))


@dataclass(frozen=True)
class Reference:
    """A payload reference path bound to a chain of ``n`` links.

    Parameters
    ----------
    path : object
        Its configuration (a ``[reference]`` table of :mod:`cablequad.model.paths`), with ``heading`` and
        ``settle_time``.
    curve : callable
        ``curve(t, order) -> (order + 1, T, 3)``: the payload position (m, inertial, e3 down) and its derivatives
        at the times ``t`` (s); ``curve.max_order`` is the highest order it gives (None: any).
    n : int
        The number of links it was bound for (the orders it needs depend on it: ``2 n + 4``).
    """

    path: Any
    curve: Any
    n: int

    @classmethod
    def bind(cls, path, n: int, base_dir: Path | None = None) -> Reference:
        """Bind a path configuration to ``n`` links.

        Parameters
        ----------
        path : object
            A path configuration with ``curve(n, base_dir)``.
        n : int
            Number of links.
        base_dir : Path, optional
            Folder that relative file names of the path are read from (the scenario file's).

        Returns
        -------
        Reference
            The bound reference.
        """
        return cls(path=path, curve=path.curve(n, base_dir), n=n)

    @property
    def heading(self) -> np.ndarray:
        """The desired first body axis ``b1d`` (unit, inertial).

        Returns
        -------
        ndarray, shape (3,)
            ``heading / |heading|``.
        """
        h = np.asarray(self.path.heading, dtype=float)
        return h / np.linalg.norm(h)

    @property
    def settle_time(self) -> float:
        """Time after which the tracking metrics are also reported (s).

        Returns
        -------
        float
            The path's ``settle_time``.
        """
        return float(self.path.settle_time)

    def orders(self, extra: int) -> int:
        """Payload derivative orders the feed-forward takes, ``2 n + 4`` plus up to ``extra`` the curve has.

        Parameters
        ----------
        extra : int
            Wanted orders beyond ``2 n + 4``.

        Returns
        -------
        int
            The highest order to ask the curve for.
        """
        top = 2 * self.n + 4 + extra
        limit = getattr(self.curve, "max_order", None)
        return top if limit is None else min(top, int(limit))

    def series(self, t, order: int) -> Taylor:
        """The payload's Taylor series at the times ``t``.

        Parameters
        ----------
        t : ndarray, shape (T,)
            Times (s).
        order : int
            Highest derivative order.

        Returns
        -------
        Taylor
            Coefficients of shape ``(order + 1, T, 3)``.
        """
        return Taylor.from_derivatives(self.curve(np.asarray(t, dtype=float), order))

    def payload(self, t) -> np.ndarray:
        """The payload's reference position at the times ``t``.

        Parameters
        ----------
        t : ndarray, shape (T,)
            Times (s).

        Returns
        -------
        ndarray, shape (T, 3)
            ``y(t)`` (m, inertial).
        """
        return self.curve(np.asarray(t, dtype=float), 0)[0]

    def payload_at(self, t: float, order: int = 2) -> np.ndarray:
        """The payload's reference position and its derivatives at one time.

        Parameters
        ----------
        t : float
            Time (s).
        order : int, optional
            Highest derivative order, at most ``2 n + 4`` (the curve's exact orders); default 2.

        Returns
        -------
        ndarray, shape (order + 1, 3)
            ``y(t), y'(t), ..., y^(order)(t)`` (m, m/s, m/s^2, ..., inertial, e3 down).
        """
        return self.curve(np.array([float(t)]), order)[:, 0]

    def at(self, t: float, params: Params) -> FlatState:
        """The whole flat state and inputs of the reference at one time: what a tracking controller follows.

        :func:`flat_state` of the payload's derivatives of orders ``0 .. 2 n + 4`` at ``t`` with the path's heading:
        ``state`` holds ``x_d, v_d, R_d, Omega_d, q_d, omega_d``, ``thrust`` and ``moment`` the flat ``f_d`` and
        ``M_d`` (``eqn:xddot``, ``eqn:Wdot``), ``tensions`` the links' (Prop. 1). One instant costs about a
        millisecond (a few hundred small array operations); a whole path at once: :func:`flat_series`.

        Parameters
        ----------
        t : float
            Time (s).
        params : Params
            The model the inputs realize the motion on; the built-in tracking laws use the disturbance-free one
            (``params.with_(force_disturbance=(0, 0, 0), moment_disturbance=(0, 0, 0))``).

        Returns
        -------
        FlatState
            The flat state, inputs and tensions at ``t``.

        Raises
        ------
        ValueError
            If ``params`` has another number of links than the reference was bound for, or the flat map is
            undefined at ``t`` (a slack link, no thrust, the heading along ``b3``: :func:`flat_state`).
        """
        if params.n != self.n:
            raise ValueError(f"the reference was bound for {self.n} links, the model has {params.n}")
        return flat_state(params, self.payload_at(t, 2 * self.n + 4), b1d=self.heading)


def as_reference(reference, n: int) -> Reference | None:
    """``reference`` as a :class:`Reference` for ``n`` links (a path configuration is bound; None stays None).

    Parameters
    ----------
    reference : Reference, path configuration or None
        What a caller gave.
    n : int
        Number of links.

    Returns
    -------
    Reference or None
        The bound reference.

    Raises
    ------
    ValueError
        If a bound reference was bound for another ``n``.
    """
    if reference is None or isinstance(reference, Reference):
        if reference is not None and reference.n != n:
            raise ValueError(f"the reference was bound for {reference.n} links, the model has {n}")
        return reference
    return Reference.bind(reference, n)
