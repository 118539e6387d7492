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

from .arrays import readonly

X, V, R_, OMEGA = slice(0, 3), slice(3, 6), slice(6, 15), slice(15, 18)
LINKS_START = 18


def flat_size(n: int) -> int:
    """Length of the flat state for n links."""
    return LINKS_START + 6 * n


def q_slice(n: int) -> slice:
    return slice(LINKS_START, LINKS_START + 3 * n)


def omega_slice(n: int) -> slice:
    return slice(LINKS_START + 3 * n, LINKS_START + 6 * n)


@dataclass(frozen=True)
class State:
    """One state of the system; fields are read-only arrays."""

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
        return int(self.q.shape[0])

    def pack(self) -> np.ndarray:
        """Flat vector in the layout of the module docstring."""
        return np.concatenate([self.x, self.v, self.R.ravel(), self.Omega, self.q.ravel(), self.omega.ravel()])

    @classmethod
    def unpack(cls, y: np.ndarray, n: int) -> "State":
        y = np.asarray(y, dtype=float)
        return cls(
            x=y[X], v=y[V], R=y[R_].reshape(3, 3), Omega=y[OMEGA],
            q=y[q_slice(n)].reshape(n, 3), omega=y[omega_slice(n)].reshape(n, 3),
        )

    @classmethod
    def hanging(cls, n: int, x=(0.0, 0.0, 0.0)) -> "State":
        """The hanging equilibrium: level quadrotor at ``x``, every link straight down (q_i = e3), at rest."""
        return cls(x=x, v=np.zeros(3), R=np.eye(3), Omega=np.zeros(3),
                   q=np.tile([0.0, 0.0, 1.0], (n, 1)), omega=np.zeros((n, 3)))
