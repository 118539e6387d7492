"""Performance measures of a run (paper Sec. 5 and the experiment of Sec. 6), computed from a Trajectory.

- ``e_q = sum_i |q_i - e3|`` and ``e_omega = sum_i |omega_i|``: the paper's link error functions (Sec. 5).
- link deflection from the vertical, ``theta_i = arccos(q_i . e3)`` (deg; Sec. 6, Fig. 6).
- settling time of a signal: the first time after which it stays within a threshold (s).
- payload tracking: ``|x_n - y_d|`` against a payload reference ``y_d(t)`` (m), its RMS and maximum over the run
  and after a settling time; the smallest rod tension of a run (N, where a cable comes closest to going slack).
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


def payload_tracking_error(traj, payload_desired=None) -> np.ndarray:
    """``|x_n - y_d|`` (m), the distance of the payload from its reference at each sample, shape (N,).

    Parameters
    ----------
    traj : Trajectory
        A run carrying its model (the payload ``x_n = x + sum_i l_i q_i``, m, inertial frame, e3 down).
    payload_desired : array_like, shape (N, 3) or (3,), optional
        The payload reference ``y_d`` at the sample times (m, inertial frame); by default
        ``traj.extra["payload_desired"]``.

    Returns
    -------
    numpy.ndarray, shape (N,)
        The distance at each sample, m (NaN where the state is not finite).

    Raises
    ------
    KeyError
        If no reference is given and the trajectory has none.
    """
    yd = traj.extra["payload_desired"] if payload_desired is None else payload_desired
    return np.linalg.norm(traj.payload - np.asarray(yd, dtype=float), axis=-1)


def _rms_max(error) -> tuple[float, float]:
    """RMS and maximum of the finite values of ``error`` (NaN, NaN when there are none)."""
    e = error[np.isfinite(error)]
    if e.size == 0:
        return float("nan"), float("nan")
    return float(np.sqrt(np.mean(e * e))), float(np.max(e))


def payload_tracking(traj) -> dict | None:
    """Payload tracking errors of a run that follows a reference; None for a run without one.

    RMS over the samples (they are evenly spaced in time) and maximum of :func:`payload_tracking_error`, over the
    whole run and over ``t >= settle_time`` (``traj.extra["settle_time"]``; the transient from the initial state
    left out). Samples where the state is not finite are left out (the trajectory's termination says why).

    Parameters
    ----------
    traj : Trajectory
        A run with ``extra["payload_desired"]`` (N, 3) (m, inertial frame) and optionally ``extra["settle_time"]``
        (s).

    Returns
    -------
    dict or None
        ``payload_rms``, ``payload_max``, ``payload_rms_after_settle``, ``payload_max_after_settle`` (m) and
        ``settle_time`` (s); the after-settle values and ``settle_time`` are None without a settling time, and NaN
        when no sample lies after it. None when the run has no payload reference.
    """
    if "payload_desired" not in traj.extra:
        return None
    error = payload_tracking_error(traj)
    rms, peak = _rms_max(error)
    settle = traj.extra.get("settle_time")
    if settle is None:
        rms_after = peak_after = None
    else:
        settle = float(settle)
        rms_after, peak_after = _rms_max(error[np.asarray(traj.t) >= settle])
    return {"payload_rms": rms, "payload_max": peak, "payload_rms_after_settle": rms_after,
            "payload_max_after_settle": peak_after, "settle_time": settle}


def min_tension(traj) -> dict:
    """The smallest rod tension of a run: how close the cable came to going slack (``t_i > 0`` is taut).

    Parameters
    ----------
    traj : Trajectory
        A run (its recorded :attr:`~cablequad.simulation.trajectory.Trajectory.tension`, N).

    Returns
    -------
    dict
        ``value`` (N), ``t`` (s) and ``link`` (1-based, link 1 at the quadrotor) of the smallest finite tension
        over the samples, all None when the run has no finite tension; ``per_link``: each link's smallest (N, None
        where it has no finite one).
    """
    tension = np.asarray(traj.tension, dtype=float)
    tension = np.where(np.isfinite(tension), tension, np.inf)
    per_link = [float(v) if np.isfinite(v) else None for v in tension.min(axis=0, initial=np.inf)]
    if tension.size == 0 or not np.isfinite(tension.min()):
        return {"value": None, "t": None, "link": None, "per_link": per_link}
    k, i = np.unravel_index(int(np.argmin(tension)), tension.shape)
    return {"value": float(tension[k, i]), "t": float(traj.t[k]), "link": int(i) + 1, "per_link": per_link}


def slack_intervals(traj) -> list | None:
    """The slack intervals of a run under ``on_slack = "continue"``, for ``summary.json``.

    Parameters
    ----------
    traj : Trajectory
        A run; its ``extra["slack_intervals"]`` (K, 3) rows are ``(t_start, t_end, link)``.

    Returns
    -------
    list of dict or None
        ``{"link": 1-based, "t_start": s, "t_end": s}`` per interval, by start; None when the run did not record
        them (``on_slack = "stop"``).
    """
    rows = traj.extra.get("slack_intervals")
    if rows is None:
        return None
    return [{"link": int(c), "t_start": float(a), "t_end": float(b)} for a, b, c in np.asarray(rows).reshape(-1, 3)]
