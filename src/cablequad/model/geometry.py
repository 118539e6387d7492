"""Geometry of SO(3) and S^2: hat/vee, exponential and logarithm, their Jacobians, retractions.

Everything here is compiled with Numba (``njit(cache=True)``) so that the dynamics, the integrator and the
controllers call it in their hot loops; every function is also callable from Python with NumPy arrays.

Conventions (paper, Sec. 2):
- ``hat(x) @ y == cross(x, y)``; ``vee`` is its inverse (``eqn:Rdot`` uses ``R hat(Omega)``).
- Attitude kinematics ``dR/dt = R hat(Omega)`` with ``Omega`` in the body frame (``eqn:Rdot``).
- Link kinematics ``dq/dt = omega x q`` with ``omega`` in the inertial frame (``eqn:qidot``).

Jacobians of the exponential (used by the Lie-group integrator):
- ``R(t) = R0 exp(hat(theta(t)))`` solves ``dR/dt = R hat(Omega)`` iff ``dtheta/dt = Jr(theta)^-1 Omega``;
- ``q(t) = exp(hat(phi(t))) q0`` solves ``dq/dt = omega x q`` iff ``dphi/dt = Jl(phi)^-1 omega``
  (up to the component of ``omega`` along ``q``, which does not move ``q``).
"""

from __future__ import annotations

import numpy as np
from numba import njit

# Below this angle (rad) the logarithm's coefficient is evaluated by its Taylor series: at 1e-3 the first
# neglected term is ~1e-19 relative, while the closed form would lose ~1e-10 to cancellation.
_SMALL_ANGLE = 1e-3
# Below this *squared* angle (rad^2; angle 0.1 rad) the exponential's coefficients are evaluated as polynomials in
# t^2 (no square root, no trigonometry): five terms leave a first neglected term below 3e-18 relative, under
# round-off. An integrator step rotates by |Omega| h, so at h = 1e-3 this covers rates up to 100 rad/s.
_SERIES_ANGLE_SQ = 1e-2


# Scalar kernels on 3-vectors (tuples or arrays): results are tuples of floats, so compiled callers allocate
# nothing. Inlined where they are called.
@njit(cache=True)
def dot3(a, b):
    """``a . b``."""
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@njit(cache=True)
def cross3(a, b):
    """``a x b`` as a tuple."""
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


# Link kinematics (``eqn:qidot``): dq/dt = omega x q and its time derivatives, on tuples.
@njit(inline="always")
def link_velocity(q, w):
    """``dq/dt = omega x q`` (rad/s times a unit vector; ``omega`` inertial)."""
    return cross3(w, q)


@njit(inline="always")
def link_acceleration(q, w, dw, dq):
    """``d2q/dt2 = domega x q + omega x dq`` from ``dq = dq/dt`` and ``dw = domega/dt``."""
    a, b = cross3(dw, q), cross3(w, dq)
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


@njit(inline="always")
def link_jerk(q, w, dw, ddw, dq, ddq):
    """``d3q/dt3 = d2omega x q + 2 domega x dq + omega x d2q``."""
    a, b, c = cross3(ddw, q), cross3(dw, dq), cross3(w, ddq)
    return (a[0] + 2.0 * b[0] + c[0], a[1] + 2.0 * b[1] + c[1], a[2] + 2.0 * b[2] + c[2])


@njit(cache=True)
def hat(x):
    """Hat map R^3 -> so(3), ``hat(x) y = x x y`` (paper eqn. after ``eqn:qidot``)."""
    out = np.zeros((3, 3))
    out[0, 1] = -x[2]
    out[0, 2] = x[1]
    out[1, 0] = x[2]
    out[1, 2] = -x[0]
    out[2, 0] = -x[1]
    out[2, 1] = x[0]
    return out


@njit(cache=True)
def vee(X):
    """Vee map so(3) -> R^3, inverse of :func:`hat` (reads the skew part of ``X``)."""
    out = np.empty(3)
    out[0] = 0.5 * (X[2, 1] - X[1, 2])
    out[1] = 0.5 * (X[0, 2] - X[2, 0])
    out[2] = 0.5 * (X[1, 0] - X[0, 1])
    return out


@njit(cache=True)
def _rodrigues_coefficients(t2):
    """Return ``(sin t / t, (1 - cos t) / t^2)`` of the angle ``t = sqrt(t2)``, without cancellation."""
    if t2 < _SERIES_ANGLE_SQ:
        a = 1.0 + t2 * (-1.0 / 6.0 + t2 * (1.0 / 120.0 + t2 * (-1.0 / 5040.0 + t2 * (1.0 / 362880.0))))
        b = 0.5 + t2 * (-1.0 / 24.0 + t2 * (1.0 / 720.0 + t2 * (-1.0 / 40320.0 + t2 * (1.0 / 3628800.0))))
        return a, b
    theta = np.sqrt(t2)
    s = np.sin(0.5 * theta)
    return np.sin(theta) / theta, 2.0 * s * s / t2


@njit(cache=True)
def so3_exp(w):
    """Exponential map so(3) -> SO(3): ``exp(hat(w))`` by Rodrigues' formula."""
    a, b = _rodrigues_coefficients(dot3(w, w))
    W = hat(w)
    return np.eye(3) + a * W + b * (W @ W)


@njit(cache=True)
def so3_log(R):
    """Logarithm SO(3) -> R^3 with ``so3_exp(so3_log(R)) == R``; angle in [0, pi].

    Near ``pi`` the axis is read from the symmetric part of ``R`` (the skew part vanishes there).
    """
    c = 0.5 * (R[0, 0] + R[1, 1] + R[2, 2] - 1.0)
    c = min(1.0, max(-1.0, c))
    theta = np.arccos(c)
    skew = np.empty(3)
    skew[0] = R[2, 1] - R[1, 2]
    skew[1] = R[0, 2] - R[2, 0]
    skew[2] = R[1, 0] - R[0, 1]
    if theta < _SMALL_ANGLE:
        # theta / (2 sin theta) = 1/2 + theta^2/12 + 7 theta^4/720
        t2 = theta * theta
        return (0.5 + t2 / 12.0 + 7.0 * t2 * t2 / 720.0) * skew
    if theta < np.pi - 1e-4:
        return (theta / (2.0 * np.sin(theta))) * skew
    # Near pi the axis comes from the symmetric part, (R + R^T)/2 - cos(theta) I = (1 - cos(theta)) a a^T, read off
    # its best-conditioned column (the skew part, 2 sin(theta) hat(a), would tilt the axis by O(sin theta)).
    S = 0.5 * (R + R.T) - c * np.eye(3)
    k = 0
    if S[1, 1] > S[k, k]:
        k = 1
    if S[2, 2] > S[k, k]:
        k = 2
    axis = S[:, k] / np.sqrt(max(S[k, k] * (1.0 - c), 1e-300))
    axis = axis / np.sqrt(dot3(axis, axis))
    # Fix the sign of the axis with the (small) skew part, which is 2 sin(theta) a.
    if dot3(axis, skew) < 0.0:
        axis = -axis
    # Refine the angle from both parts: sin from the skew part, cos from the trace.
    s = 0.5 * dot3(axis, skew)
    theta = np.arctan2(s, c)
    return theta * axis


@njit(cache=True)
def _dexpinv_coefficient(t2):
    """``1/t^2 - (1 + cos t) / (2 t sin t)`` of ``t = sqrt(t2)``, the hat^2 coefficient of Jr^-1 and Jl^-1.

    Series: ``sum_k |B_2k| t^(2k-2) / (2k)!`` (Bernoulli numbers) = 1/12 + t^2/720 + t^4/30240 + ...
    """
    if t2 < _SERIES_ANGLE_SQ:
        return 1.0 / 12.0 + t2 * (1.0 / 720.0 + t2 * (1.0 / 30240.0 + t2 * (1.0 / 1209600.0 + t2 * (1.0 / 47900160.0))))
    theta = np.sqrt(t2)
    return 1.0 / t2 - (1.0 + np.cos(theta)) / (2.0 * theta * np.sin(theta))


@njit(inline="always")
def dexpinv3(sign, p, v):
    """``v + sign/2 p x v + c(p) p x (p x v)`` on tuples: ``Jr(p)^-1 v`` for ``sign = 1``, ``Jl(p)^-1 v`` for
    ``sign = -1`` (valid for |p| < pi)."""
    c = _dexpinv_coefficient(dot3(p, p))
    u = cross3(p, v)
    w = cross3(p, u)
    return (v[0] + sign * 0.5 * u[0] + c * w[0], v[1] + sign * 0.5 * u[1] + c * w[1],
            v[2] + sign * 0.5 * u[2] + c * w[2])


@njit(inline="always")
def rotate3(w, q):
    """``exp(hat(w)) q = q + a w x q + b w x (w x q)`` on tuples (Rodrigues on a vector): the S^2 retraction."""
    a, b = _rodrigues_coefficients(dot3(w, w))
    c = cross3(w, q)
    d = cross3(w, c)
    return (q[0] + a * c[0] + b * d[0], q[1] + a * c[1] + b * d[1], q[2] + a * c[2] + b * d[2])


@njit(cache=True)
def rotate(w, q):
    """``exp(hat(w)) q`` without forming the matrix: :func:`rotate3` on arrays."""
    return np.array(rotate3(w, q))


@njit(cache=True)
def reorthonormalize_flat(y, o):
    """One Newton step of the polar decomposition, ``R <- R (3I - R^T R) / 2``, in place on the row-major 3x3
    block ``y[o:o + 9]`` (no allocation).

    For ``R`` within round-off of SO(3) this removes the accumulated round-off (quadratic convergence), so it
    changes ``R`` by O(|R^T R - I|) only: it never alters the integrator's order.
    """
    # S = R^T R, then R <- R (3I - S) / 2
    s00 = y[o] * y[o] + y[o + 3] * y[o + 3] + y[o + 6] * y[o + 6]
    s11 = y[o + 1] * y[o + 1] + y[o + 4] * y[o + 4] + y[o + 7] * y[o + 7]
    s22 = y[o + 2] * y[o + 2] + y[o + 5] * y[o + 5] + y[o + 8] * y[o + 8]
    s01 = y[o] * y[o + 1] + y[o + 3] * y[o + 4] + y[o + 6] * y[o + 7]
    s02 = y[o] * y[o + 2] + y[o + 3] * y[o + 5] + y[o + 6] * y[o + 8]
    s12 = y[o + 1] * y[o + 2] + y[o + 4] * y[o + 5] + y[o + 7] * y[o + 8]
    for a in range(3):
        r0, r1, r2 = y[o + 3 * a], y[o + 3 * a + 1], y[o + 3 * a + 2]
        y[o + 3 * a] = 0.5 * (r0 * (3.0 - s00) - r1 * s01 - r2 * s02)
        y[o + 3 * a + 1] = 0.5 * (-r0 * s01 + r1 * (3.0 - s11) - r2 * s12)
        y[o + 3 * a + 2] = 0.5 * (-r0 * s02 - r1 * s12 + r2 * (3.0 - s22))


@njit(cache=True)
def sat(sigma, y):
    """Element-wise saturation ``sat_sigma`` of the paper (Sec. 4.1) onto [-sigma, sigma]."""
    out = np.empty_like(y)
    for i in range(y.shape[0]):
        out[i] = min(sigma, max(-sigma, y[i]))
    return out


def is_rotation(R, tol: float = 1e-9) -> bool:
    """True when ``R`` is a 3x3 rotation matrix to within ``tol`` (orthogonality and det = +1)."""
    R = np.asarray(R, dtype=float)
    if R.shape != (3, 3) or not np.all(np.isfinite(R)):
        return False
    return bool(np.max(np.abs(R.T @ R - np.eye(3))) <= tol and abs(np.linalg.det(R) - 1.0) <= tol)
