"""Wind: the mean wind, Dryden turbulence and its exact sampled realization, and the drag force laws.

The wind field is uniform in space: every body of the chain sees the same wind ``w(t)`` (m/s, inertial frame, e3
down) at time ``t``: the mean wind plus, optionally, a gust ``g(t)`` (``docs/wind-and-drag.md``).

Turbulence follows the continuous Dryden forms of MIL-F-8785C (Sec. 3.7.2) / MIL-HDBK-1797, with Taylor's frozen
turbulence hypothesis at the airspeed ``V = |mean wind|`` (a hovering vehicle moves through the air at the mean
wind's speed). With ``tau = L / V``, the shaping filters are

    longitudinal   H_u(s) = sigma_u sqrt(2 L_u / (pi V)) / (1 + tau_u s)
    lateral        H_v(s) = sigma_v sqrt(L_v / (pi V)) (1 + sqrt(3) tau_v s) / (1 + tau_v s)^2
    vertical       H_w(s) = sigma_w sqrt(L_w / (pi V)) (1 + sqrt(3) tau_w s) / (1 + tau_w s)^2,

whose one-sided spectra ``Phi(omega) = |H(j omega)|^2`` (m^2/s^2 per rad/s, ``omega >= 0``) integrate to
``sigma^2``: the filters are driven by white noise of intensity ``pi`` (``E[eta(t) eta(s)] = pi delta(t - s)``).
The axes are the longitudinal ``e_u`` (the mean wind's horizontal direction; ``e1`` when it has none), the lateral
``e_v = e3 x e_u`` (horizontal) and the vertical ``e3``; ``sigma`` and ``length_scale`` are given in that order,
so for a mean wind along ``e1`` they are the inertial x, y, z.

The realization is sampled on a grid of spacing ``dt`` by the exact discretization of the filters' state-space
form (Van Loan's method: the transition ``expm(A dt)`` and the covariance of the noise over one interval),
starting from the stationary covariance, with standard normal draws of ``numpy.random.Generator(PCG64(seed))``:
the same seed gives the same gusts on every machine, and a longer table begins with a shorter one.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.linalg
from numba import njit

from .arrays import readonly

#: The turbulence models known.
TURBULENCE_MODELS = ("dryden",)
#: Filter states per axis (longitudinal first order, lateral and vertical second order).
STATES_PER_AXIS = (1, 2, 2)


@dataclass(frozen=True)
class Turbulence:
    """Dryden turbulence on top of the mean wind (MIL-F-8785C continuous forms, module docstring).

    Parameters
    ----------
    sigma : array_like, shape (3,)
        RMS gust along the longitudinal, lateral and vertical axes, m/s (each >= 0).
    length_scale : array_like, shape (3,)
        Scale lengths ``L_u, L_v, L_w``, m (each > 0).
    seed : int, optional
        Seed of ``numpy.random.Generator(PCG64(seed))``. Default 0.
    model : str, optional
        ``"dryden"`` (the only one).
    """

    sigma: np.ndarray
    length_scale: np.ndarray
    seed: int = 0
    model: str = "dryden"

    def __post_init__(self):
        object.__setattr__(self, "sigma", readonly(self.sigma, (3,)))
        object.__setattr__(self, "length_scale", readonly(self.length_scale, (3,)))
        object.__setattr__(self, "seed", int(self.seed))
        if self.model not in TURBULENCE_MODELS:
            raise ValueError(f"unknown turbulence model {self.model!r}; known: {TURBULENCE_MODELS}")
        if np.any(self.sigma < 0) or np.any(self.length_scale <= 0):
            raise ValueError("turbulence needs sigma >= 0 and length_scale > 0")


@dataclass(frozen=True)
class Wind:
    """The wind, uniform in space: a mean wind and optional turbulence.

    Parameters
    ----------
    mean : array_like, shape (3,), optional
        The mean wind, m/s, inertial frame (e3 down). Default calm.
    turbulence : Turbulence, optional
        Gusts on top of the mean; they need a non-zero mean wind (the filters' airspeed ``V = |mean|``).

    Raises
    ------
    ValueError
        If turbulence is given with a zero mean wind.
    """

    mean: np.ndarray = field(default_factory=lambda: np.zeros(3))
    turbulence: Turbulence | None = None

    def __post_init__(self):
        object.__setattr__(self, "mean", readonly(self.mean, (3,)))
        if self.turbulence is not None and not np.any(self.mean):
            raise ValueError("turbulence needs a non-zero mean wind (Taylor's hypothesis: airspeed |mean wind|)")

    @property
    def active(self) -> bool:
        """Whether there is any wind (a non-zero mean or turbulence).

        Returns
        -------
        bool
            False for calm air.
        """
        return bool(np.any(self.mean)) or self.turbulence is not None

    def axes(self) -> np.ndarray:
        """The turbulence axes ``e_u, e_v, e_w`` as rows (inertial frame): see the module docstring.

        Returns
        -------
        ndarray, shape (3, 3)
            Orthonormal rows: longitudinal (horizontal, along the mean wind), lateral ``e3 x e_u``, vertical e3.
        """
        h = np.array([self.mean[0], self.mean[1], 0.0])
        nh = np.linalg.norm(h)
        e_u = h / nh if nh > 0 else np.array([1.0, 0.0, 0.0])
        e3 = np.array([0.0, 0.0, 1.0])
        return np.stack([e_u, np.cross(e3, e_u), e3])

    def nodes(self, spacing: float, count: int) -> np.ndarray:
        """The wind at ``t = k spacing``, ``k = 0 .. count - 1``: the mean plus the sampled gust.

        Parameters
        ----------
        spacing : float
            Time between nodes, s (> 0).
        count : int
            Number of nodes (>= 1).

        Returns
        -------
        ndarray, shape (count, 3)
            m/s, inertial frame. Without turbulence every row is the mean wind.
        """
        if self.turbulence is None:
            return np.tile(self.mean, (count, 1))
        return self.mean + gust_samples(self.turbulence, float(np.linalg.norm(self.mean)), spacing, count,
                                        axes=self.axes())


def dryden_filters(sigma, length_scale, airspeed: float):
    """State-space form of the three Dryden filters driven by unit-intensity white noise.

    ``dx/dt = A x + B eta`` with ``E[eta(t) eta(s)^T] = I delta(t - s)`` and gust ``C x`` along
    (longitudinal, lateral, vertical): the transfer functions of the module docstring times ``sqrt(pi)``.

    Parameters
    ----------
    sigma : array_like, shape (3,)
        RMS gust per axis, m/s.
    length_scale : array_like, shape (3,)
        Scale lengths, m.
    airspeed : float
        ``V``, m/s (> 0).

    Returns
    -------
    tuple of ndarray
        ``A (5, 5)`` (1/s), ``B (5, 3)``, ``C (3, 5)``: block-diagonal, states ``[u, v, v', w, w']``.
    """
    A = np.zeros((5, 5))
    B = np.zeros((5, 3))
    C = np.zeros((3, 5))
    tau = np.asarray(length_scale, dtype=float) / airspeed
    s = np.asarray(sigma, dtype=float)
    # longitudinal: sqrt(pi) H_u = sigma sqrt(2 tau) / (1 + tau s) = (sigma sqrt(2 / tau)) / (s + 1/tau)
    A[0, 0] = -1.0 / tau[0]
    B[0, 0] = 1.0
    C[0, 0] = s[0] * np.sqrt(2.0 / tau[0])
    # lateral, vertical: sqrt(pi) H = sigma sqrt(tau) (1 + sqrt(3) tau s) / (tau s + 1)^2, controllable form
    for axis, o in ((1, 1), (2, 3)):
        t = tau[axis]
        A[o, o + 1] = 1.0
        A[o + 1, o] = -1.0 / t ** 2
        A[o + 1, o + 1] = -2.0 / t
        B[o + 1, axis] = 1.0
        k = s[axis] * np.sqrt(t) / t ** 2
        C[axis, o] = k
        C[axis, o + 1] = k * np.sqrt(3.0) * t
    return A, B, C


def dryden_spectrum(omega, sigma, length_scale, airspeed: float) -> np.ndarray:
    """The one-sided Dryden spectra ``Phi(omega)`` per axis (MIL-F-8785C, temporal form at airspeed ``V``).

    ``Phi_u = sigma_u^2 (2 L_u / (pi V)) / (1 + (L_u omega / V)^2)`` and, lateral and vertical,
    ``Phi = sigma^2 (L / (pi V)) (1 + 3 (L omega / V)^2) / (1 + (L omega / V)^2)^2``.

    Parameters
    ----------
    omega : array_like, shape (N,)
        Angular frequencies, rad/s (>= 0).
    sigma, length_scale : array_like, shape (3,)
        RMS gusts (m/s) and scale lengths (m), longitudinal, lateral, vertical.
    airspeed : float
        ``V``, m/s.

    Returns
    -------
    ndarray, shape (N, 3)
        m^2/s^2 per rad/s; each column integrates over ``[0, inf)`` to ``sigma^2``.
    """
    w = np.asarray(omega, dtype=float)[:, None]
    s2 = np.asarray(sigma, dtype=float) ** 2
    L = np.asarray(length_scale, dtype=float)
    x2 = (L * w / airspeed) ** 2
    lateral = s2 * L / (np.pi * airspeed) * (1.0 + 3.0 * x2) / (1.0 + x2) ** 2
    longitudinal = s2 * 2.0 * L / (np.pi * airspeed) / (1.0 + x2)
    return np.concatenate([longitudinal[:, :1], lateral[:, 1:]], axis=1)


def exact_discretization(A, B, dt: float):
    """The exact sampled form of ``dx/dt = A x + B eta`` (unit-intensity white noise) at spacing ``dt``.

    Van Loan (1978): ``expm([[-A, B B^T], [0, A^T]] dt) = [[., G], [0, F]]`` gives the transition
    ``Phi = F^T = expm(A dt)`` and the covariance ``Q = Phi G = int_0^dt expm(A s) B B^T expm(A^T s) ds`` of the
    noise added over one interval.

    Parameters
    ----------
    A : ndarray, shape (d, d)
        The system matrix, 1/s.
    B : ndarray, shape (d, m)
        The noise input matrix.
    dt : float
        The spacing, s.

    Returns
    -------
    tuple of ndarray
        ``Phi (d, d)`` and ``Q (d, d)`` (symmetric).
    """
    d = A.shape[0]
    M = np.zeros((2 * d, 2 * d))
    M[:d, :d] = -A
    M[:d, d:] = B @ B.T
    M[d:, d:] = A.T
    E = scipy.linalg.expm(M * dt)
    Phi = E[d:, d:].T
    Q = Phi @ E[:d, d:]
    return Phi, 0.5 * (Q + Q.T)


def gust_samples(turbulence: Turbulence, airspeed: float, spacing: float, count: int, axes=None) -> np.ndarray:
    """A sampled Dryden gust along the turbulence axes at ``t = k spacing``, stationary from ``t = 0``.

    The filter state starts from ``N(0, P)`` with ``P`` the stationary covariance (``A P + P A^T + B B^T = 0``)
    and steps by ``x_{k+1} = Phi x_k + chol(Q) xi_{k+1}`` (:func:`exact_discretization`); row ``k`` of
    ``Generator(PCG64(seed)).standard_normal((count, 5))`` is ``xi_k`` (``xi_0`` draws the initial state).

    Parameters
    ----------
    turbulence : Turbulence
        ``sigma``, ``length_scale``, ``seed``.
    airspeed : float
        ``V``, m/s (> 0).
    spacing : float
        Time between samples, s.
    count : int
        Number of samples.
    axes : array_like, shape (3, 3), optional
        The turbulence axes as rows (:meth:`Wind.axes`): the gust is then returned in the frame they are written
        in, ``g_u e_u + g_v e_v + g_w e_w``.

    Returns
    -------
    ndarray, shape (count, 3)
        Longitudinal, lateral, vertical gust, m/s (or, with ``axes``, its components along their frame).
    """
    A, B, C = dryden_filters(turbulence.sigma, turbulence.length_scale, airspeed)
    if axes is not None:
        C = np.asarray(axes, dtype=float).T @ C
    Phi, Q = exact_discretization(A, B, spacing)
    S0 = np.linalg.cholesky(scipy.linalg.solve_continuous_lyapunov(A, -B @ B.T))
    Sq = np.linalg.cholesky(Q)
    xi = np.random.Generator(np.random.PCG64(turbulence.seed)).standard_normal((count, 5))
    out = np.empty((count, C.shape[0]))
    _propagate(np.ascontiguousarray(Phi), np.ascontiguousarray(Sq), np.ascontiguousarray(C), S0 @ xi[0], xi, out)
    return out


@njit(cache=True)
def _propagate(Phi, Sq, C, x, xi, out):
    """``out[k] = C x_k`` with ``x_0 = x`` and ``x_k = Phi x_{k-1} + Sq xi[k]`` (compiled, one pass)."""
    d = Phi.shape[0]
    nxt = np.empty(d)
    for k in range(xi.shape[0]):
        if k > 0:
            for a in range(d):
                acc = 0.0
                for b in range(d):
                    acc += Phi[a, b] * x[b] + Sq[a, b] * xi[k, b]
                nxt[a] = acc
            x[:] = nxt
        for a in range(C.shape[0]):
            acc = 0.0
            for b in range(d):
                acc += C[a, b] * x[b]
            out[k, a] = acc


def drag_forces(R, velocities, wind, vehicle_drag, cable_drag):
    """The drag forces on the quadrotor and on each point mass (N, inertial frame), at one state or many.

    ``F_0 = -R diag(D) R^T (v - w)`` (linear, body-frame coefficients ``D`` in N s/m) and
    ``F_i = -c_i |v_i - w| (v_i - w)`` (quadratic, ``c_i`` in kg/m).

    Parameters
    ----------
    R : array_like, shape (..., 3, 3)
        The attitude, body to inertial.
    velocities : array_like, shape (..., n + 1, 3)
        The quadrotor's velocity then each mass's, m/s, inertial frame.
    wind : array_like, shape (..., 3)
        The wind, m/s, inertial frame.
    vehicle_drag : array_like, shape (3,)
        ``D``, N s/m, body frame.
    cable_drag : array_like, shape (n,)
        ``c_i``, kg/m.

    Returns
    -------
    ndarray, shape (..., n + 1, 3)
        ``F_0`` then ``F_1 .. F_n``.
    """
    R = np.asarray(R, dtype=float)
    rel = np.asarray(velocities, dtype=float) - np.asarray(wind, dtype=float)[..., None, :]
    out = np.empty_like(rel)
    body = np.asarray(vehicle_drag, dtype=float) * np.einsum("...ji,...j->...i", R, rel[..., 0, :])  # D R^T (v - w)
    out[..., 0, :] = -np.einsum("...ij,...j->...i", R, body)
    out[..., 1:, :] = (-np.asarray(cable_drag, dtype=float)[:, None] * np.linalg.norm(rel[..., 1:, :], axis=-1,
                                                                                      keepdims=True)
                       * rel[..., 1:, :])
    return out
