"""Running and judging one sample, in a worker process.
"""

from __future__ import annotations

import time

import numpy as np

from .spec import OUTCOME_COLUMNS

# ---- running one sample (in a worker) ----------------------------------------------------------------------------
_BASE_CACHE: dict = {}


def _base(raw: dict):
    from ...scenario import scenario_from_dict

    key = repr(raw)
    if key not in _BASE_CACHE:
        _BASE_CACHE.clear()
        _BASE_CACHE[key] = scenario_from_dict(raw)
    return _BASE_CACHE[key]


def evaluate(traj, x_desired, position_tolerance: float, deflection_tolerance_deg: float) -> dict:
    """The outcome columns of one trajectory (see :data:`OUTCOME_COLUMNS`).

    Parameters
    ----------
    traj : cablequad.simulation.Trajectory
        The simulated run.
    x_desired : array_like, shape (3,)
        The set point x_d, m, inertial frame (e3 down).
    position_tolerance : float
        Largest ``|x - x_d|`` (m) at the end of a converged run, and the band of the settling time.
    deflection_tolerance_deg : float
        Largest link deflection from e3 (deg) at the end of a converged run.

    Returns
    -------
    dict
        Column name -> value; NaN for the metrics of an empty trajectory.
    """
    from ...analysis import metrics

    nan = float("nan")
    out = {"termination": traj.termination.value, "message": traj.message, "t_end_s": float(traj.t_end),
           "wall_time_s": float(traj.wall_time)}
    if len(traj) == 0:
        out.update(converged=False, settling_time_s=nan, peak_link_deflection_deg=nan, peak_tilt_deg=nan,
                   final_position_error_m=nan, final_e_q=nan, final_e_omega_rad_s=nan, final_Psi=nan,
                   final_link_deflection_deg=nan, min_tension_N=nan)
        return out
    pos = metrics.position_error(traj, x_desired)
    defl = metrics.deflection_deg(traj)
    tilt = np.degrees(np.arccos(np.clip(traj.R[:, 2, 2], -1.0, 1.0)))
    final = metrics.final_errors(traj, x_desired)
    completed = traj.termination.value == "completed"
    out.update(
        converged=bool(completed and final["position_error_m"] <= position_tolerance
                       and float(defl[-1].max()) <= deflection_tolerance_deg),
        settling_time_s=metrics.settling_time(traj.t, pos, position_tolerance) if completed else nan,
        peak_link_deflection_deg=float(defl.max()), peak_tilt_deg=float(tilt.max()),
        final_position_error_m=final["position_error_m"], final_e_q=final["e_q"],
        final_e_omega_rad_s=final["e_omega_rad_s"], final_Psi=final["Psi"],
        final_link_deflection_deg=float(defl[-1].max()))
    low = metrics.min_tension(traj)["value"]
    out["min_tension_N"] = nan if low is None else low
    return out


def run_sample(base, overrides: dict, position_tolerance: float, deflection_tolerance_deg: float) -> dict:
    """Simulate one sample and judge it; never raises, so one bad sample cannot end a campaign.

    Parameters
    ----------
    base : cablequad.scenario.Scenario
        The base scenario.
    overrides : dict
        The sample's dotted keys and values (:attr:`Samples.overrides`).
    position_tolerance : float
        Convergence band on ``|x - x_d|``, m.
    deflection_tolerance_deg : float
        Convergence bound on the final link deflection from e3, deg.

    Returns
    -------
    dict
        The outcome columns (:func:`evaluate`); on an exception ``termination = "error"`` with the message, and
        ``wall_time_s`` the sample's wall time, s.
    """
    from ...simulation.loop import simulate

    t0 = time.perf_counter()
    try:
        sc = base.with_overrides(**overrides)
        traj = simulate(sc)
        xd = traj.extra.get("x_desired", np.zeros(3))
        out = evaluate(traj, xd, position_tolerance, deflection_tolerance_deg)
    except Exception as e:  # one bad sample must not end a campaign: recorded, and counted in the summary
        out = _failed_outcome("error", f"{type(e).__name__}: {e}")
    out["wall_time_s"] = time.perf_counter() - t0
    return out


def _failed_outcome(termination: str, message: str) -> dict:
    """The outcome columns of a sample that gave no trajectory: NaN metrics, not converged.

    Parameters
    ----------
    termination : str
        ``"error"`` (the sample raised) or ``"worker_lost"`` (its worker process died, see
        :mod:`~cablequad.studies.campaigns.engines`).
    message : str
        The reason, one line.

    Returns
    -------
    dict
        Every column of :data:`OUTCOME_COLUMNS`.
    """
    out: dict = {c: float("nan") for c, t in OUTCOME_COLUMNS.items() if t == "float64"}
    out.update(converged=False, termination=termination, message=message)
    return out


def _lost_chunk(items: list, reason: str) -> list:
    """The results of a chunk ``[(index, overrides), ...]`` whose worker died: ``[(index, outcome), ...]``."""
    return [(i, _failed_outcome("worker_lost", reason)) for i, _ in items]


def _single_samples(items: list) -> list:
    """A chunk ``[(index, overrides), ...]`` split into chunks of one sample (for retrying a lost chunk)."""
    return [[item] for item in items]


def run_chunk(base_raw: dict, tolerances: tuple, batch_size: int | None, items: list) -> list:
    """Run ``items`` = ``[(index, overrides), ...]``; returns ``[(index, outcome), ...]``.

    The samples that share a chain size, a controller kind and rate and the ``[simulation]`` timing run as lanes
    of one batched compiled loop (:func:`~cablequad.simulation.batch.run_batch`, at most ``batch_size`` lanes; None:
    all of them), whose lanes are the single runs bit for bit: the outcomes are those of :func:`run_sample` on
    each sample (``wall_time_s``: the batch's wall time shared out). ``batch_size = 1`` runs every sample alone. A
    controller written in Python, the ``dop853`` integrator, and the samples of a batch that raises (one bad sample
    must not end the others) run alone, so that each failure is recorded as :func:`run_sample` records it.
    """
    base = _base(base_raw)
    if batch_size == 1:
        return [(i, run_sample(base, ov, *tolerances)) for i, ov in items]
    done: dict = {}
    groups: dict = {}
    for i, ov in items:
        try:
            sc = base.with_overrides(**ov)
        except Exception:  # noqa: BLE001  (recorded by run_sample, as every failure of one sample)
            sc = None
        key = None if sc is None else _batch_key(sc)
        if key is None:
            done[i] = run_sample(base, ov, *tolerances)
        else:
            groups.setdefault(key, []).append((i, ov, sc))
    for members in groups.values():
        size = batch_size or len(members)
        for k in range(0, len(members), size):
            done.update(_run_lanes(base, members[k:k + size], tolerances))
    return [(i, done[i]) for i, _ in items]


def _batch_key(sc):
    """What the samples of one batch share (None: the sample runs alone)."""
    sim, ctrl = sc.simulation, sc.controller
    if sim.integrator != "rkmk4" or getattr(ctrl, "python_law", None) is not None:
        return None
    return (sc.params.n, ctrl.kind, getattr(ctrl, "rate", None), sim.duration, sim.step, sim.output_interval,
            sim.on_slack)


def _run_lanes(base, members: list, tolerances: tuple) -> dict:
    """The outcomes of ``members`` = ``[(index, overrides, scenario), ...]`` run as one batch; a sample the batch
    refuses (a drawn mass can leave the gains' closed loop not Hurwitz: its controller has no design) runs alone
    and records its own failure, the others stay batched."""
    from ...simulation.batch import run_batch

    t0 = time.perf_counter()
    sim = members[0][2].simulation
    refused: dict = {}
    try:
        trajs = run_batch([sc.params for *_, sc in members], [sc.initial for *_, sc in members],
                          [sc.controller for *_, sc in members], reference=[sc.reference for *_, sc in members],
                          duration=sim.duration, step=sim.step, output_interval=sim.output_interval,
                          on_slack=sim.on_slack, threads=1, refused=refused)
    except Exception:  # noqa: BLE001  (refused for no one lane's reason: every sample alone records its own)
        return {i: run_sample(base, ov, *tolerances) for i, ov, _ in members}
    out = {}
    for (i, _, _), traj in zip(members, trajs):
        if traj is None:
            continue
        try:
            out[i] = evaluate(traj, traj.extra.get("x_desired", np.zeros(3)), *tolerances)
        except Exception as e:  # noqa: BLE001  (as run_sample records it)
            out[i] = _failed_outcome("error", f"{type(e).__name__}: {e}")
    share = (time.perf_counter() - t0) / max(len(out), 1)
    for o in out.values():
        o["wall_time_s"] = share
    for b in refused:
        i, ov, _ = members[b]
        out[i] = run_sample(base, ov, *tolerances)
    return out


def _ignore_sigint():
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent handles Ctrl-C and stops the pool


