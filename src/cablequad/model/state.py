"""State of the quadrotor and cable on R^3 x R^3 x SO(3) x R^3 x (TS^2)^n, and its flat packing.

The flat vector is used only at the integrator boundary; its layout is fixed and written down here:

    y = [x (3) | v (3) | R (9, row-major) | Omega (3) | q (3n, link-major) | omega (3n, link-major)]

``x``, ``v``: quadrotor position and velocity, m and m/s, inertial frame (e3 down).
``R``: attitude, body -> inertial. ``Omega``: body angular velocity, rad/s, body frame.
``q[i]``: unit direction of link i, from the quadrotor toward the payload. ``omega[i]``: its angular
velocity, rad/s, inertial frame, with ``q[i] . omega[i] = 0`` (``eqn:qidot``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from .arrays import readonly

# Where each part starts in y (compiled code reads these as constants).
X_AT, V_AT, R_AT, OMEGA_AT = 0, 3, 6, 15
LINKS_START = 18  # q_i at LINKS_START + 3 i, omega_i at LINKS_START + 3 n + 3 i (links counted from 0)


@njit(inline="always")
def vec3(y, o):
    """The 3-vector ``y[o:o + 3]`` as a tuple (compiled code: no allocation)."""
    return (y[o], y[o + 1], y[o + 2])


@njit(inline="always")
def link_vectors(y, n, i):
    """``(q_i, omega_i)`` of link ``i`` (counted from 0) as tuples."""
    return vec3(y, LINKS_START + 3 * i), vec3(y, LINKS_START + 3 * n + 3 * i)


@njit(inline="always")
def thrust_axis(y):
    """``R e3`` (the third column of the row-major ``R`` in ``y``) as a tuple: the thrust acts along ``-R e3``."""
    return (y[R_AT + 2], y[R_AT + 5], y[R_AT + 8])


@njit(inline="always")
def thrust_axis_rate(y):
    """``d(R e3)/dt = R hat(Omega) e3 = R (Omega_2, -Omega_1, 0)`` (``eqn:Rdot``) as a tuple."""
    Ox, Oy = y[OMEGA_AT], y[OMEGA_AT + 1]
    return (y[R_AT] * Oy - y[R_AT + 1] * Ox, y[R_AT + 3] * Oy - y[R_AT + 4] * Ox, y[R_AT + 6] * Oy - y[R_AT + 7] * Ox)


def q_slice(n: int) -> slice:
    return slice(LINKS_START, LINKS_START + 3 * n)


def omega_slice(n: int) -> slice:
    return slice(LINKS_START + 3 * n, LINKS_START + 6 * n)


@dataclass(frozen=True)
class State:
    """One state of the system; fields are read-only arrays.

    Parameters
    ----------
    x : array_like, shape (3,)
        Quadrotor position (m, inertial frame, e3 down).
    v : array_like, shape (3,)
        Quadrotor velocity (m/s, inertial frame).
    R : array_like, shape (3, 3)
        Attitude, body to inertial (in SO(3)).
    Omega : array_like, shape (3,)
        Angular velocity (rad/s, body frame).
    q : array_like, shape (n, 3)
        Link directions, unit vectors from mass ``i-1`` to ``i`` (inertial frame).
    omega : array_like, shape (n, 3)
        Link angular velocities (rad/s, inertial frame, ``omega_i . q_i = 0``).
    """

    x: np.ndarray  # (3,) m
    v: np.ndarray  # (3,) m/s
    R: np.ndarray  # (3, 3)
    Omega: np.ndarray  # (3,) rad/s, body frame
    q: np.ndarray  # (n, 3) unit vectors
    omega: np.ndarray  # (n, 3) rad/s, inertial frame

    def __post_init__(self):
        q = np.array(self.q, dtype=float)
        n = q.reshape(-1, 3).shape[0]
        for name, shape in (("x", 3), ("v", 3), ("R", (3, 3)), ("Omega", 3), ("q", (n, 3)), ("omega", (n, 3))):
            object.__setattr__(self, name, readonly(getattr(self, name), shape))

    @property
    def n(self) -> int:
        """Number of links.

        Returns
        -------
        int
            Rows of ``q``.
        """
        return int(self.q.shape[0])

    def pack(self) -> np.ndarray:
        """Flat vector in the layout of the module docstring.

        Returns
        -------
        ndarray, shape (18 + 6 n,)
            ``x, v, R (row-major), Omega, q, omega``.
        """
        return np.concatenate([self.x, self.v, self.R.ravel(), self.Omega, self.q.ravel(), self.omega.ravel()])

    @classmethod
    def unpack(cls, y: np.ndarray, n: int) -> "State":
        """The state stored in a flat vector (the inverse of :meth:`pack`).

        Parameters
        ----------
        y : array_like, shape (18 + 6 n,)
            The packed state.
        n : int
            Number of links.

        Returns
        -------
        State
            A new state (copied into read-only arrays).
        """
        y = np.asarray(y, dtype=float)
        return cls(
            x=y[X_AT:V_AT], v=y[V_AT:R_AT], R=y[R_AT:OMEGA_AT].reshape(3, 3), Omega=y[OMEGA_AT:LINKS_START],
            q=y[q_slice(n)].reshape(n, 3), omega=y[omega_slice(n)].reshape(n, 3),
        )

    @classmethod
    def hanging(cls, n: int, x=(0.0, 0.0, 0.0)) -> "State":
        """The hanging equilibrium: level quadrotor at ``x``, every link straight down (q_i = e3), at rest.

        Parameters
        ----------
        n : int
            Number of links.
        x : array_like, shape (3,), optional
            Quadrotor position (m, inertial frame); the origin by default.

        Returns
        -------
        State
            ``R = I``, all velocities zero.
        """
        return cls(x=x, v=np.zeros(3), R=np.eye(3), Omega=np.zeros(3),
                   q=np.tile([0.0, 0.0, 1.0], (n, 1)), omega=np.zeros((n, 3)))
