"""Performance measures of a run (paper Sec. 5 and the experiment of Sec. 6), computed from a Trajectory.

- ``e_q = sum_i |q_i - e3|`` and ``e_omega = sum_i |omega_i|``: the paper's link error functions (Sec. 5).
- link deflection from the vertical, ``theta_i = arccos(q_i . e3)`` (deg; Sec. 6, Fig. 6).
- settling time of a signal: the first time after which it stays within a threshold (s).
"""

from __future__ import annotations

import numpy as np

E3 = np.array([0.0, 0.0, 1.0])


def link_direction_error(traj) -> np.ndarray:
    """``e_q(t) = sum_i |q_i - e3|`` (dimensionless), shape (N,).

    Parameters
    ----------
    traj : Trajectory
        A run: its link directions ``q_i`` (inertial frame), N samples.

    Returns
    -------
    numpy.ndarray, shape (N,)
        ``e_q`` at each sample.
    """
    return np.sum(np.linalg.norm(traj.q - E3, axis=-1), axis=-1)


def link_rate_error(traj) -> np.ndarray:
    """``e_omega(t) = sum_i |omega_i|`` (rad/s), shape (N,).

    Parameters
    ----------
    traj : Trajectory
        A run: its link angular velocities ``omega_i`` (rad/s, inertial frame), N samples.

    Returns
    -------
    numpy.ndarray, shape (N,)
        ``e_omega`` at each sample, rad/s.
    """
    return np.sum(np.linalg.norm(traj.omega, axis=-1), axis=-1)


def deflection_deg(traj) -> np.ndarray:
    """Angle of each link from the vertical e3 (deg), shape (N, n).

    Parameters
    ----------
    traj : Trajectory
        A run of n links (``q_i`` in the inertial frame, e3 down), N samples.

    Returns
    -------
    numpy.ndarray, shape (N, n)
        ``arccos(q_i . e3)`` of each link at each sample, deg.
    """
    return np.degrees(np.arccos(np.clip(traj.q[..., 2], -1.0, 1.0)))


def position_error(traj, x_desired) -> np.ndarray:
    """``|x - x_d|`` (m), shape (N,).

    Parameters
    ----------
    traj : Trajectory
        A run: its quadrotor positions ``x`` (m, inertial frame), N samples.
    x_desired : array_like, shape (3,)
        Desired quadrotor position ``x_d``, m, inertial frame.

    Returns
    -------
    numpy.ndarray, shape (N,)
        The distance at each sample, m.
    """
    return np.linalg.norm(traj.x - np.asarray(x_desired, dtype=float), axis=-1)


def settling_time(t, signal, threshold: float) -> float:
    """First time after which ``|signal| <= threshold`` for good (s); ``nan`` if it never settles.

    Parameters
    ----------
    t : array_like, shape (N,)
        Sample times, s, increasing.
    signal : array_like, shape (N,)
        The signal sampled at ``t`` (any unit).
    threshold : float
        The band ``|signal| <= threshold``, in the signal's unit.

    Returns
    -------
    float
        The settling time, s (``t[0]`` when the signal is inside the band throughout), or ``nan``.
    """
    outside = np.nonzero(np.abs(np.asarray(signal)) > threshold)[0]
    if outside.size == 0:
        return float(t[0])
    if outside[-1] == len(t) - 1:
        return float("nan")
    return float(t[outside[-1] + 1])


def final_errors(traj, x_desired) -> dict:
    """Errors at the last sample: ``|x - x_d|`` (m), ``e_q``, ``e_omega`` (rad/s), ``Psi``.

    Parameters
    ----------
    traj : Trajectory
        A run of n links; its diagnostics carry ``Psi``.
    x_desired : array_like, shape (3,)
        ``x_d``, m, inertial frame (e3 down).

    Returns
    -------
    dict
        ``position_error_m`` (m), ``e_q`` (dimensionless), ``e_omega_rad_s`` (rad/s) and ``Psi`` (the attitude error
        function of Sec. 4.1, dimensionless), all floats.
    """
    return {
        "position_error_m": float(position_error(traj, x_desired)[-1]),
        "e_q": float(link_direction_error(traj)[-1]),
        "e_omega_rad_s": float(link_rate_error(traj)[-1]),
        "Psi": float(traj.diagnostics["Psi"][-1]),
    }
