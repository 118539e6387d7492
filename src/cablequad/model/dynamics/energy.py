"""Energy, Lagrangian, momentum and mass positions (``eqn:TQ``, ``eqn:TL``, ``eqn:KE``, ``eqn:PE``).

Every function takes any object with fields ``x, v, R, Omega, q, omega`` (a
:class:`~cablequad.model.state.State` or a :class:`~cablequad.simulation.trajectory.Trajectory`); arrays may
carry leading sample dimensions, so the same call gives a value per sample along a trajectory. Units: J, kg m/s, m.
"""

from __future__ import annotations

import numpy as np

from ..params import Params
from ..wind import drag_forces

E3 = np.array([0.0, 0.0, 1.0])


def mass_positions(s, params: Params) -> np.ndarray:
    """Positions of the link masses, ``x_i = x + sum_{a<=i} l_a q_a`` (``posvec33``).

    Parameters
    ----------
    s : State or Trajectory
        Quadrotor position ``x`` (m, inertial frame, e3 down) and link directions ``q`` (unit vectors).
    params : Params
        The model; its link lengths ``l_a`` (m) are used.

    Returns
    -------
    ndarray, shape (..., n, 3)
        ``x_i`` in m, inertial frame, one row per link mass.
    """
    return np.asarray(s.x)[..., None, :] + np.cumsum(params.link_lengths[:, None] * np.asarray(s.q), axis=-2)


def mass_velocities(s, params: Params) -> np.ndarray:
    """Velocities of the link masses, ``dx_i/dt = v + sum_{a<=i} l_a omega_a x q_a``.

    Parameters
    ----------
    s : State or Trajectory
        Velocity ``v`` (m/s), link directions ``q`` and link angular velocities ``omega`` (rad/s), inertial frame.
    params : Params
        Supplies the link lengths (m).

    Returns
    -------
    ndarray, shape (..., n, 3)
        ``dx_i/dt`` in m/s, inertial frame.
    """
    qd = np.cross(np.asarray(s.omega), np.asarray(s.q))
    return np.asarray(s.v)[..., None, :] + np.cumsum(params.link_lengths[:, None] * qd, axis=-2)


def kinetic_energy(s, params: Params) -> np.ndarray:
    """Kinetic energy ``T_Q + T_L``, summed mass by mass (``eqn:TQ``, first line of ``eqn:TL``).

    Parameters
    ----------
    s : State or Trajectory
        Velocities ``v`` (m/s), ``Omega`` (rad/s, body frame), ``omega`` (rad/s, inertial) and directions ``q``.
    params : Params
        Masses (kg), inertia ``J`` (kg m^2, body frame) and link lengths (m).

    Returns
    -------
    ndarray, shape (...)
        ``T`` in J.
    """
    v, Om = np.asarray(s.v), np.asarray(s.Omega)
    vi = mass_velocities(s, params)
    JOm = Om @ params.inertia.T
    return (0.5 * params.mass * np.sum(v * v, -1) + 0.5 * np.sum(params.link_masses * np.sum(vi * vi, -1), -1)
            + 0.5 * np.sum(Om * JOm, -1))


def kinetic_energy_inertia_form(s, params: Params) -> np.ndarray:
    """The same kinetic energy through the inertia coefficients of ``eqn:KE`` / ``eqn:Mij`` (a cross-check).

    Parameters
    ----------
    s : State or Trajectory
        The motion: ``v``, ``Omega`` (body), ``q`` and ``omega`` (inertial), SI units.
    params : Params
        Gives ``M00``, ``M0i``, ``Mij`` (kg) and the inertia ``J`` (kg m^2).

    Returns
    -------
    ndarray, shape (...)
        ``T`` in J; equals :func:`kinetic_energy` to rounding.
    """
    v, Om = np.asarray(s.v), np.asarray(s.Omega)
    qd = np.cross(np.asarray(s.omega), np.asarray(s.q))
    cross_term = np.sum(v * np.einsum("i,...ik->...k", params.M0, qd), -1)
    link_term = np.einsum("ij,...ik,...jk->...", params.Mlinks, qd, qd)
    return (0.5 * params.M00 * np.sum(v * v, -1) + cross_term + 0.5 * link_term
            + 0.5 * np.sum(Om * (Om @ params.inertia.T), -1))


def potential_energy(s, params: Params) -> np.ndarray:
    """Potential energy ``V = -m g x.e3 - sum m_i g x_i.e3`` (``eqn:PE``; e3 points down, so V falls as masses descend).

    Parameters
    ----------
    s : State or Trajectory
        Position ``x`` (m, inertial, e3 down) and link directions ``q``.
    params : Params
        Masses (kg), gravity ``g`` (m/s^2) and link lengths (m).

    Returns
    -------
    ndarray, shape (...)
        ``V`` in J.
    """
    xi = mass_positions(s, params)
    g = params.gravity
    return -params.mass * g * np.asarray(s.x)[..., 2] - g * np.sum(params.link_masses * xi[..., 2], -1)


def energies(s, params: Params):
    """Kinetic, potential and total energy.

    Parameters
    ----------
    s : State or Trajectory
        A state, or a trajectory for one value per sample.
    params : Params
        The model the energies are measured in.

    Returns
    -------
    tuple of ndarray
        ``(T, V, T + V)`` in J (:func:`kinetic_energy`, :func:`potential_energy`).
    """
    T, V = kinetic_energy(s, params), potential_energy(s, params)
    return T, V, T + V


def lagrangian(s, params: Params) -> np.ndarray:
    """Lagrangian ``L = T - V`` (``eqn:TL``, ``eqn:PE``).

    Parameters
    ----------
    s : State or Trajectory
        The configuration and velocities (SI units, e3 down).
    params : Params
        Model parameters.

    Returns
    -------
    ndarray, shape (...)
        ``L`` in J.
    """
    return kinetic_energy(s, params) - potential_energy(s, params)


def linear_momentum(s, params: Params) -> np.ndarray:
    """Total linear momentum ``m v + sum m_i dx_i/dt``.

    Parameters
    ----------
    s : State or Trajectory
        Velocity ``v`` (m/s), directions ``q`` and link rates ``omega`` (rad/s), inertial frame.
    params : Params
        Quadrotor and link masses (kg), link lengths (m).

    Returns
    -------
    ndarray, shape (..., 3)
        Momentum in kg m/s, inertial frame.
    """
    vi = mass_velocities(s, params)
    return params.mass * np.asarray(s.v) + np.einsum("i,...ik->...k", params.link_masses, vi)


def external_power(s, f, M, params: Params, wind=None) -> np.ndarray:
    """Power of the non-conservative inputs and of the drag (W).

    ``(-f R e3 + Delta_x) . v + (M + Delta_R) . Omega``, plus the drag's ``F_0 . v + sum_i F_i . v_i`` when the
    model has drag (``docs/wind-and-drag.md``).

    Along any motion ``d(T + V)/dt`` equals this (Lagrange-d'Alembert, ``eqn:estef``).

    Parameters
    ----------
    s : State or Trajectory
        Velocity ``v`` (m/s, inertial), attitude ``R`` (body to inertial), ``Omega`` (rad/s, body) and the links.
    f : float or ndarray, shape (...)
        Thrust magnitude (N), along ``-R e3``.
    M : ndarray, shape (..., 3)
        Control moment (N m, body frame).
    params : Params
        Supplies the constant disturbances ``Delta_x`` (N, inertial) and ``Delta_R`` (N m, body), and the drag.
    wind : array_like, shape (..., 3), optional
        The wind at each state (m/s, inertial; a run records it as ``extra["wind"]``); default the model's mean
        wind. Used only when the model has drag.

    Returns
    -------
    ndarray, shape (...)
        Power in W.
    """
    R = np.asarray(s.R)
    thrust = -np.asarray(f)[..., None] * R[..., :, 2]
    power = (np.sum((thrust + params.force_disturbance) * np.asarray(s.v), -1)
             + np.sum((np.asarray(M) + params.moment_disturbance) * np.asarray(s.Omega), -1))
    if not params.has_drag:
        return power
    vel = np.concatenate([np.asarray(s.v, dtype=float)[..., None, :], mass_velocities(s, params)], axis=-2)
    F = drag_forces(R, vel, params.wind.mean if wind is None else wind, params.vehicle_drag, params.cable_drag)
    return power + np.sum(F * vel, axis=(-1, -2))
