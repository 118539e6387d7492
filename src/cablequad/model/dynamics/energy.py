"""Energy, Lagrangian, momentum and mass positions (``eqn:TQ``, ``eqn:TL``, ``eqn:KE``, ``eqn:PE``).

Every function takes any object with fields ``x, v, R, Omega, q, omega`` (a
:class:`~cablequad.model.state.State` or a :class:`~cablequad.simulation.trajectory.Trajectory`); arrays may
carry leading sample dimensions, so the same call gives a value per sample along a trajectory. Units: J, kg m/s, m.
"""

from __future__ import annotations

import numpy as np

from ..params import Params

E3 = np.array([0.0, 0.0, 1.0])


def mass_positions(s, params: Params) -> np.ndarray:
    """``x_i = x + sum_{a<=i} l_a q_a`` (``posvec33``), shape (..., n, 3)."""
    return np.asarray(s.x)[..., None, :] + np.cumsum(params.link_lengths[:, None] * np.asarray(s.q), axis=-2)


def mass_velocities(s, params: Params) -> np.ndarray:
    """``dx_i/dt = v + sum_{a<=i} l_a omega_a x q_a``, shape (..., n, 3)."""
    qd = np.cross(np.asarray(s.omega), np.asarray(s.q))
    return np.asarray(s.v)[..., None, :] + np.cumsum(params.link_lengths[:, None] * qd, axis=-2)


def kinetic_energy(s, params: Params) -> np.ndarray:
    """``T_Q + T_L`` summed mass by mass (``eqn:TQ``, first line of ``eqn:TL``)."""
    v, Om = np.asarray(s.v), np.asarray(s.Omega)
    vi = mass_velocities(s, params)
    JOm = Om @ params.inertia.T
    return (0.5 * params.mass * np.sum(v * v, -1) + 0.5 * np.sum(params.link_masses * np.sum(vi * vi, -1), -1)
            + 0.5 * np.sum(Om * JOm, -1))


def kinetic_energy_inertia_form(s, params: Params) -> np.ndarray:
    """The same kinetic energy through the inertia coefficients of ``eqn:KE`` / ``eqn:Mij``."""
    v, Om = np.asarray(s.v), np.asarray(s.Omega)
    qd = np.cross(np.asarray(s.omega), np.asarray(s.q))
    cross_term = np.sum(v * np.einsum("i,...ik->...k", params.M0, qd), -1)
    link_term = np.einsum("ij,...ik,...jk->...", params.Mlinks, qd, qd)
    return (0.5 * params.M00 * np.sum(v * v, -1) + cross_term + 0.5 * link_term
            + 0.5 * np.sum(Om * (Om @ params.inertia.T), -1))


def potential_energy(s, params: Params) -> np.ndarray:
    """``V = -m g x.e3 - sum m_i g x_i.e3`` (``eqn:PE``; e3 points down, so V falls as masses descend)."""
    xi = mass_positions(s, params)
    g = params.gravity
    return -params.mass * g * np.asarray(s.x)[..., 2] - g * np.sum(params.link_masses * xi[..., 2], -1)


def energies(s, params: Params):
    """``(T, V, T + V)``."""
    T, V = kinetic_energy(s, params), potential_energy(s, params)
    return T, V, T + V


def lagrangian(s, params: Params) -> np.ndarray:
    """``L = T - V``."""
    return kinetic_energy(s, params) - potential_energy(s, params)


def linear_momentum(s, params: Params) -> np.ndarray:
    """Total linear momentum ``m v + sum m_i dx_i/dt`` (kg m/s), shape (..., 3)."""
    vi = mass_velocities(s, params)
    return params.mass * np.asarray(s.v) + np.einsum("i,...ik->...k", params.link_masses, vi)


def external_power(s, f, M, params: Params) -> np.ndarray:
    """Power of the non-conservative inputs, ``(-f R e3 + Delta_x) . v + (M + Delta_R) . Omega`` (W).

    Along any motion ``d(T + V)/dt`` equals this (Lagrange-d'Alembert, ``eqn:estef``).
    """
    R = np.asarray(s.R)
    thrust = -np.asarray(f)[..., None] * R[..., :, 2]
    return (np.sum((thrust + params.force_disturbance) * np.asarray(s.v), -1)
            + np.sum((np.asarray(M) + params.moment_disturbance) * np.asarray(s.Omega), -1))
