"""What the experiment reports of a case: the cable's deflection, settling, RMS, and the summary of both.
"""

from __future__ import annotations

import numpy as np

from ...analysis import metrics
from ...model.dynamics.energy import mass_positions
from .config import ExperimentConfig
from .loop import ExperimentRun


def cable_direction(tr) -> np.ndarray:
    """Unit vector from the quadrotor to the payload (what the motion capture gives the controller).

    It is ``q_1`` for one link and the chord of a flexible cable.

    Parameters
    ----------
    tr : Trajectory
        The run, with its model parameters.

    Returns
    -------
    ndarray, shape (N, 3)
        Unit vectors, inertial frame (e3 down).
    """
    d = mass_positions(tr, tr.params)[:, -1] - tr.x
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def cable_deflection_deg(tr) -> np.ndarray:
    """Angle of the quadrotor-to-payload direction from the vertical e3.

    Parameters
    ----------
    tr : Trajectory
        The run, with its model parameters (link lengths).

    Returns
    -------
    ndarray, shape (N,)
        Deflection (deg); 0 when the payload hangs straight below.
    """
    return np.degrees(np.arccos(np.clip(cable_direction(tr)[:, 2], -1.0, 1.0)))


def case_metrics(run: ExperimentRun, threshold_deg: float = 3.0) -> dict:
    """The metrics of one experiment case: deflection, position and payload errors, settling, rotors, estimator.

    Parameters
    ----------
    run : ExperimentRun
        The case's run and its estimates.
    threshold_deg : float, optional
        Deflection band (deg) for the swing settling time.

    Returns
    -------
    dict
        Named scalars (deg, m, s, N, m/s); ``swing_settling_time_s`` is None when still swinging at the end.
        ``tracking`` is :func:`cablequad.analysis.metrics.payload_tracking` (payload RMS and max ``|x_n - y_d|``,
        m, over the whole run and after the reference's ``settle_time``), None without a reference.
    """
    tr = run.trajectory
    defl = cable_deflection_deg(tr)
    xd = tr.extra["x_desired"]
    perr = np.linalg.norm(tr.x - xd, axis=1)
    e = run.estimates
    settle = metrics.settling_time(tr.t, defl, threshold_deg)
    return {
        "termination": tr.termination.value,
        "message": tr.message,
        "rms_deflection_deg": float(np.sqrt(np.mean(defl ** 2))),
        "max_deflection_deg": float(np.max(defl)),
        "rms_position_error_m": float(np.sqrt(np.mean(perr ** 2))),
        "final_position_error_m": float(perr[-1]),
        "swing_settling_time_s": None if np.isnan(settle) else settle,  # None: still swinging at the end
        "max_rotor_command_N": float(np.nanmax(e["T_cmd"])),
        "min_rotor_command_N": float(np.nanmin(e["T_cmd"])),
        "rms_velocity_estimate_error_m_s": float(np.sqrt(np.nanmean(np.sum((e["v"] - tr.v) ** 2, axis=1)))),
        "rms_link_direction_estimate_error_deg": float(np.degrees(np.sqrt(np.nanmean(
            np.arccos(np.clip(np.sum(e["q"] * cable_direction(tr), axis=1), -1, 1)) ** 2)))),
        "tracking": metrics.payload_tracking(tr),
    }

def summary(config: ExperimentConfig, runs: dict) -> dict:
    """The content of the experiment's ``summary.json``: its settings and the metrics of every case.

    Parameters
    ----------
    config : ExperimentConfig
        The experiment (rates in Hz, duration in s, seed, manoeuvre).
    runs : dict
        ``{case name: ExperimentRun}``.

    Returns
    -------
    dict
        Settings (the manoeuvre's, or the ``reference`` table), :func:`case_metrics` per case and, with both cases,
        the ratio of their RMS deflections and, with a reference, of their payload RMS errors (whole run and after
        ``settle_time``).
    """
    m = {name: r.metrics(config.settle_threshold_deg) for name, r in runs.items()}
    out = {
        "control_rate_hz": config.control_rate_hz,
        "mocap_rate_hz": config.mocap.rate_hz,
        "imu_rate_hz": config.imu.rate_hz,
        "integrator_step_s": 1.0 / config.integrator_rate_hz,
        "duration_s": config.duration,
        "seed": config.seed,
        **({"initial_swing_deg": config.manoeuvre.initial_swing_deg,
            "x_desired_steps": [[t, list(p)] for t, p in config.manoeuvre.steps]} if config.reference is None else
           {"reference": config.reference.model_dump(mode="json")}),
        "swing_settling_threshold_deg": config.settle_threshold_deg,
        **m,
    }
    if "case_I" in m and "case_II" in m:
        I, II = m["case_I"], m["case_II"]
        out["rms_deflection_ratio_II_over_I"] = II["rms_deflection_deg"] / I["rms_deflection_deg"]
        if I["tracking"] is not None and II["tracking"] is not None:
            for key in ("payload_rms", "payload_rms_after_settle"):
                out[f"{key}_ratio_II_over_I"] = _ratio(II["tracking"][key], I["tracking"][key])
    return out


def _ratio(a, b) -> float | None:
    """``a / b`` of two errors; None where either is missing (no settling time) or ``b`` is zero."""
    return None if a is None or b is None or b == 0 else float(a / b)

