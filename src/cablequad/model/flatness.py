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

import numpy as np

from .params import Params
from .state import State

E3 = np.array([0.0, 0.0, 1.0])


class Taylor:
    """A truncated Taylor series of a scalar or a 3-vector in time, exact in its ``K`` coefficients.

    Parameters
    ----------
    coeffs : array_like, shape (K,) or (K, 3)
        Normalized coefficients ``c_k = u^(k)(t0) / k!`` for ``k = 0..K-1``.

    Attributes
    ----------
    c : ndarray, shape (K,) or (K, 3)
        The coefficients.
    """

    def __init__(self, coeffs):
        self.c = np.asarray(coeffs, dtype=float)

    # ---- construction and read-out ----------------------------------------------------------------------
    @classmethod
    def from_derivatives(cls, derivs) -> "Taylor":
        """The series whose ``k``-th derivative is ``derivs[k]``.

        Parameters
        ----------
        derivs : array_like, shape (K,) or (K, 3)
            ``u(t0), u'(t0), ..., u^(K-1)(t0)``.

        Returns
        -------
        Taylor
            The series (coefficients ``derivs[k] / k!``).
        """
        d = np.asarray(derivs, dtype=float)
        return cls(d / _factorials(d))

    @classmethod
    def constant(cls, value, order: int) -> "Taylor":
        """A constant carried to ``order`` (``order + 1`` coefficients, all but the first zero).

        Parameters
        ----------
        value : float or array_like, shape (3,)
            The constant.
        order : int
            Highest derivative order carried.

        Returns
        -------
        Taylor
            The constant series.
        """
        v = np.asarray(value, dtype=float)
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
        ndarray, shape (K,) or (K, 3)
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
        float or ndarray, shape (3,)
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
        if a.ndim == 1:
            return Taylor(_cauchy(a, b))
        if b.ndim == 1:
            return Taylor(_cauchy(b, a))
        raise TypeError("Taylor * Taylor needs a scalar factor; use dot or cross for two vectors")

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
        return Taylor(sum(_cauchy(a[:, j], b[:, j]) for j in range(3)))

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
        comp = [_cauchy(a[:, (j + 1) % 3], b[:, (j + 2) % 3]) - _cauchy(a[:, (j + 2) % 3], b[:, (j + 1) % 3])
                for j in range(3)]
        return Taylor(np.stack(comp, axis=1))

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
            w[k] = -np.dot(u[1:k + 1], w[k - 1::-1]) / u[0]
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
            s[k] = (u[k] - np.dot(s[1:k], s[k - 1:0:-1])) / (2.0 * s[0])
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
    """``k!`` for ``k = 0..K-1``, shaped to broadcast against coefficients ``c`` of shape (K,) or (K, 3)."""
    fact = np.array([float(factorial(k)) for k in range(c.shape[0])])
    return fact.reshape((-1,) + (1,) * (c.ndim - 1))


def _cauchy(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cauchy product ``(a b)_k = sum_{j<=k} a_j b_{k-j}`` of scalar ``a`` (K,) and ``b`` (K,) or (K, 3)."""
    K = a.shape[0]
    idx = np.subtract.outer(np.arange(K), np.arange(K))
    toeplitz = np.where(idx >= 0, a[np.clip(idx, 0, None)], 0.0)
    return toeplitz @ b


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


def _unit(vec: Taylor, what: str, scale: float) -> tuple[Taylor, Taylor]:
    """``(|vec|, vec / |vec|)``; ``ValueError`` naming ``what`` when ``|vec| <= 1e-9 scale`` (not positive)."""
    square = vec.dot(vec)
    if not square.c[0] > (1e-9 * scale) ** 2:
        raise ValueError(f"{what}: {np.sqrt(square.c[0]):.3g} N is not positive (the flat map needs it > 0)")
    mag = square.sqrt()
    return mag, vec * mag.reciprocal()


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
    g = params.gravity
    masses, lengths = params.link_masses, params.link_lengths
    x = Taylor.from_derivatives(yd)  # x_i, starting at the payload
    pull: Taylor | None = None  # t_{i+1} q_{i+1}
    tensions = np.zeros(n)
    q_series: list[Taylor] = [None] * n  # type: ignore[list-item]
    positions = np.zeros((n, 3))
    for i in range(n - 1, -1, -1):
        positions[i] = x.c[0]
        rhs = x.deriv().deriv() * (-masses[i]) + masses[i] * g * E3
        if pull is not None:
            rhs = rhs + pull
        t_i, q_i = _unit(rhs, f"tension of link {i + 1}", masses[i] * g)
        tensions[i] = t_i.c[0]
        q_series[i] = q_i
        pull = q_i * t_i
        x = x - q_i * lengths[i]
    assert pull is not None
    # Quadrotor (eqn:xddot): f b3 = m g e3 + Delta_x + t_1 q_1 - m x_0''.
    A = x.deriv().deriv() * (-params.mass) + pull + (params.mass * g * E3 + params.force_disturbance)
    f, b3 = _unit(A, "thrust f", params.M00 * g)  # order 2
    if b1d_derivs is None:
        b1d_derivs = np.asarray(b1d, dtype=float).reshape(1, 3)
    hd = np.zeros((3, 3))
    bd = np.asarray(b1d_derivs, dtype=float)[:3]
    hd[:bd.shape[0]] = bd
    heading = Taylor.from_derivatives(hd)
    side = b3.cross(heading)  # |b3 x b1d| b2
    if not np.linalg.norm(side.c[0]) > 1e-9 * np.linalg.norm(hd[0]):
        raise ValueError("b1d: parallel to b3 = R e3, the heading is undefined")
    b2 = side * side.norm().reciprocal()
    b1 = b2.cross(b3)  # = -hat(b3)^2 b1d / |hat(b3)^2 b1d| (eqn:b3c's R_c)
    # Omega = (R^T dR/dt)^vee: Omega_1 = b3 . b2', Omega_2 = b1 . b3', Omega_3 = b2 . b1' (order 1).
    Omega = [b3.dot(b2.deriv()), b1.dot(b3.deriv()), b2.dot(b1.deriv())]
    W = np.array([w.c[0] for w in Omega])
    dW = np.array([w.value(1) for w in Omega])
    J = params.inertia
    moment = J @ dW + np.cross(W, J @ W) - params.moment_disturbance
    R = np.column_stack([b1.c[0], b2.c[0], b3.c[0]])
    q = np.array([s.c[0] for s in q_series])
    omega = np.array([np.cross(s.c[0], s.value(1)) for s in q_series])  # q' = omega x q, omega . q = 0
    quad = x.derivatives()
    state = State(x=quad[0], v=quad[1], R=R, Omega=W, q=q, omega=omega)
    return FlatState(state=state, thrust=float(f.c[0]), moment=moment, tensions=tensions,
                     quadrotor_derivatives=quad, mass_positions=positions)
