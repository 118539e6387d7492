"""Reproduce the paper's numerical example (Sec. 5, Figs. 2-4) with one call: :func:`reproduce`.

The 5-link example is flown twice under the geometric controller — without the integral terms (Fig. 2) and with
them (Fig. 3) — from the scenario shipped in ``cablequad/data/paper_5link.toml`` (or a user's file). Written to
``out_dir``: both trajectories in the simulate format, the two six-panel figures, the snapshots (Fig. 4), an
animation, the interactive viewer with both cases, and ``summary.json`` / ``summary.md``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from .. import __version__
from ..analysis import metrics
from ..control import Geometric, GeometricPID
from ..scenario import Scenario, load_scenario
from ..simulation.io import RunFolder, atomic_path, write_json, write_trajectory
from ..simulation.loop import simulate
from ..viz.snapshots import SNAPSHOT_TIMES

CASES = {"without_integral": False, "with_integral": True}
POSITION_SETTLED_M = 0.01  # |x - x_d| band for the settling time, m
DEFLECTION_SETTLED_DEG = 1.0  # largest link deflection band for the settling time, deg


def paper_scenario_path() -> Path:
    """The shipped scenario of the paper's example."""
    return Path(str(resources.files("cablequad") / "data" / "paper_5link.toml"))


@dataclass(frozen=True)
class PaperResult:
    """What :func:`reproduce` wrote.

    Parameters
    ----------
    out_dir : Path
        The output folder.
    summary : dict
        The content of ``summary.json`` (per-case errors, settling times, peak deflection).
    files : list of Path
        Every file written.
    """
    out_dir: Path
    summary: dict
    files: list


def _position_desired(scenario: Scenario) -> tuple[float, ...]:
    """The set point ``x_d`` (m, inertial frame) of the scenario's controller."""
    controller = scenario.controller
    if not isinstance(controller, (Geometric, GeometricPID)):
        raise ValueError(f"the {type(controller).__name__} controller has no position set point x_d")
    return controller.position_desired


def case_summary(traj, scenario: Scenario) -> dict:
    """Errors at the end, settling times and peak link deflection of one run."""
    xd = _position_desired(scenario)
    defl = metrics.deflection_deg(traj)
    return {
        "termination": traj.termination.value,
        "message": traj.message,
        "final_time_s": float(traj.t[-1]) if len(traj) else 0.0,
        **metrics.final_errors(traj, xd),
        "position_settling_time_s": metrics.settling_time(traj.t, metrics.position_error(traj, xd),
                                                          POSITION_SETTLED_M),
        "deflection_settling_time_s": metrics.settling_time(traj.t, defl.max(axis=1), DEFLECTION_SETTLED_DEG),
        "peak_link_deflection_deg": float(defl.max()),
        "wall_time_s": traj.wall_time,
    }


def _markdown(summary: dict) -> str:
    rows = [("\\|x - x_d\\| at the end (m)", "position_error_m", "{:.3e}"), ("e_q at the end", "e_q", "{:.3e}"),
            ("e_omega at the end (rad/s)", "e_omega_rad_s", "{:.3e}"), ("Psi at the end", "Psi", "{:.3e}"),
            (f"settling time, \\|x - x_d\\| <= {POSITION_SETTLED_M} m (s)", "position_settling_time_s", "{:.2f}"),
            (f"settling time, deflection <= {DEFLECTION_SETTLED_DEG} deg (s)", "deflection_settling_time_s",
             "{:.2f}"),
            ("peak link deflection (deg)", "peak_link_deflection_deg", "{:.1f}")]
    cases = summary["cases"]
    out = [f"# The paper's numerical example (Sec. 5), reproduced by cablequad {summary['cablequad_version']}", "",
           f"Scenario: `{summary['scenario_file']}`, {summary['duration_s']:g} s.", "",
           "| | " + " | ".join(cases) + " |", "| --- |" + " --- |" * len(cases)]
    for label, key, fmt in rows:
        out.append(f"| {label} | " + " | ".join(fmt.format(cases[c][key]) for c in cases) + " |")
    out += ["", "Departures from the printed paper: docs/paper-notes.md.", ""]
    return "\n".join(out)


def reproduce(out_dir="paper-results", scenario_path=None, duration: float | None = None, progress: bool = False,
              animation: bool = True) -> PaperResult:
    """Run both cases of the paper's example and write every artefact under ``out_dir`` (see the module docstring).

    Parameters
    ----------
    out_dir : str or Path or RunFolder, optional
        Output folder, created if needed (checked before the runs); the files are committed together
        (:class:`~cablequad.simulation.io.RunFolder`; Ctrl-C while they are drawn keeps them in its stage folder).
    scenario_path : str or Path, optional
        Scenario file; the shipped ``paper_5link.toml`` by default.
    duration : float, optional
        Shortens the runs (s; for a quick look or tests); the figures, snapshots (those within the horizon) and
        viewer are made all the same.
    progress : bool, optional
        Show a progress bar over the stages.
    animation : bool, optional
        Also write the animation.

    Returns
    -------
    PaperResult
        The folder, the summary and the files.
    """
    scenario_path = Path(scenario_path) if scenario_path else paper_scenario_path()
    base = load_scenario(scenario_path)
    if duration is not None:
        base = base.with_overrides(**{"simulation.duration": float(duration)})
    folder = out_dir if isinstance(out_dir, RunFolder) else RunFolder(out_dir, "out_dir")
    stages = ["simulate"] * len(CASES) + ["figures", "snapshots", "animation", "viewer"]
    bar = _bar(len(stages), progress)
    t0 = time.perf_counter()
    trajs = {}
    try:
        for name, integral in CASES.items():
            trajs[name] = simulate(base.with_overrides(**{"controller.integral": integral}))
            _step(bar, f"simulated {name}")
    except BaseException:
        folder.discard()
        raise
    with folder.writing(hold_sigint=False) as out:
        summary = _write_paper(out, base, trajs, bar, animation, scenario_path, t0)
    if bar is not None:
        bar.close()
    return PaperResult(out_dir=folder.out, summary=summary, files=folder.files)


def _write_paper(out: Path, base, trajs: dict, bar, animation: bool, scenario_path, t0: float) -> dict:
    from ..viz import animation as anim
    from ..viz import plots, snapshots, viewer

    files = []
    for name, traj in trajs.items():
        (out / name).mkdir(exist_ok=True)
        files.append(write_trajectory(traj, out / name / "trajectory.npz"))
    xd = _position_desired(base)
    files += plots.paper_figure(trajs["without_integral"], out / "fig2_without_integral",
                                title="Fig. 2: without integral terms", x_desired=xd)
    files += plots.paper_figure(trajs["with_integral"], out / "fig3_with_integral",
                                title="Fig. 3: with integral terms", x_desired=xd)
    _step(bar, "figures")
    files += snapshots.snapshot_figure(trajs["with_integral"], SNAPSHOT_TIMES, out / "fig4_snapshots")
    _step(bar, "snapshots")
    if animation:
        files += anim.animate(trajs["with_integral"], out / "animation.gif")
    _step(bar, "animation")
    files.append(viewer.write_viewer({"with integral terms": trajs["with_integral"],
                                      "without integral terms": trajs["without_integral"]}, out / "viewer.html",
                                     title="cablequad: the paper's 5-link example"))
    _step(bar, "viewer")
    summary = {
        "cablequad_version": __version__,
        "scenario_file": str(scenario_path),
        "duration_s": base.simulation.duration,
        "cases": {name: case_summary(trajs[name], base) for name in CASES},
        "scenario": base.data,
        "wall_time_s": time.perf_counter() - t0,
    }
    md = out / "summary.md"
    with atomic_path(md) as tmp:
        tmp.write_text(_markdown(summary))
    files.append(md)
    summary["files"] = [str(Path(f).relative_to(out)) for f in files] + ["summary.json"]
    write_json(summary, out / "summary.json")
    return summary


def _bar(total, enabled):
    if not enabled:
        return None
    from tqdm import tqdm
    return tqdm(total=total, unit="stage", leave=False, desc="paper")


def _step(bar, what):
    if bar is not None:
        bar.set_postfix_str(what)
        bar.update(1)


__all__ = ["SNAPSHOT_TIMES", "PaperResult", "case_summary", "paper_scenario_path", "reproduce"]
