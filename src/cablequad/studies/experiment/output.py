"""The experiment's files: trajectories and estimates, figures like the paper's Figs. 5-6, the viewer, the summary.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ...model.dynamics.energy import mass_positions
from .config import ExperimentConfig
from .metrics import cable_deflection_deg, summary


# ------------------------------------------------------------------------------------------------------------
# Output
# ------------------------------------------------------------------------------------------------------------
def figures(runs: dict, out: Path) -> list[Path]:
    """Draw the experiment's figures in the style of the paper's Figs. 5-6.

    Per axis x_d (black), x (red) and the payload (blue, ``x + l_1 q_1`` for one link) and, with a reference, the
    payload's reference y_d (blue, dashed), m, inertial frame (e3 down); and the deflection of the
    quadrotor-to-payload direction from the vertical, deg.

    Parameters
    ----------
    runs : dict
        Case name -> :class:`ExperimentRun`, as :func:`run_cases` returns.
    out : pathlib.Path
        The output folder.

    Returns
    -------
    list of pathlib.Path
        The PNG and PDF files written.
    """
    import matplotlib
    from matplotlib.figure import Figure

    from ...viz.plots import RC, save_png_pdf

    names = list(runs)
    titles = {"case_I": "Case I: quadrotor-only geometric PID",
              "case_II": "Case II: proposed controller (with the cable)"}
    files = []
    with matplotlib.rc_context(RC):
        fig = Figure(figsize=(7.5, 5.5), layout="constrained")
        axs = fig.subplots(3, len(names), sharex=True, squeeze=False)
        for c, name in enumerate(names):
            tr = runs[name].trajectory
            pl = mass_positions(tr, tr.params)[:, -1]
            xd = tr.extra["x_desired"]
            for a in range(3):
                s = -1.0 if a == 2 else 1.0
                ax = axs[a, c]
                ax.plot(tr.t, s * xd[:, a], "k", label="$x_d$")
                ax.plot(tr.t, s * tr.x[:, a], color="#c8242b", label="$x$")
                ax.plot(tr.t, s * pl[:, a], color="#1f4e9c", label="payload")
                if "payload_desired" in tr.extra:
                    ax.plot(tr.t, s * tr.extra["payload_desired"][:, a], "--", color="#1f4e9c", label="$y_d$")
                ax.set_ylabel(["$x_1$ (m)", "$x_2$ (m)", "$-x_3$ (m, up)"][a])
            axs[0, c].set_title(titles.get(name, name))
            axs[-1, c].set_xlabel("t (s)")
        axs[0, 0].legend(loc="best")
        files += save_png_pdf(fig, out / "experiment_position")
        fig = Figure(figsize=(7.5, 2.6), layout="constrained")
        axs = fig.subplots(1, len(names), sharey=True, squeeze=False)
        for c, name in enumerate(names):
            tr = runs[name].trajectory
            ax = axs[0, c]
            ax.plot(tr.t, cable_deflection_deg(tr), color="#1f4e9c")
            ax.set_title(titles.get(name, name))
            ax.set_xlabel("t (s)")
        axs[0, 0].set_ylabel("link deflection from vertical (deg)")
        files += save_png_pdf(fig, out / "experiment_deflection")
    return files


def write_results(config: ExperimentConfig, runs: dict, out, figures_too: bool = True) -> dict:
    """Write the experiment's results: per case ``trajectory.npz`` and ``estimates.npz``, figures, viewer, summary.

    Parameters
    ----------
    config : ExperimentConfig
        The experiment (recorded in the summary).
    runs : dict
        Case name -> :class:`ExperimentRun`.
    out : str or os.PathLike or RunFolder
        The output folder, created when missing; the files are committed together
        (:class:`~cablequad.simulation.io.RunFolder`; Ctrl-C while they are drawn keeps them in its stage folder).
    figures_too : bool, default True
        Also draw :func:`figures`.

    Returns
    -------
    dict
        The summary, as written to ``summary.json`` (its ``files`` lists every file relative to ``out``).
    """
    from ...simulation.io import RunFolder

    folder = out if isinstance(out, RunFolder) else RunFolder(out, "out")
    with folder.writing(hold_sigint=False) as stage:
        return _write(config, runs, stage, figures_too)


def _write(config: ExperimentConfig, runs: dict, out: Path, figures_too: bool) -> dict:
    from ...simulation.io import write_json, write_trajectory
    from ...viz.viewer import write_viewer

    files = []
    for name, r in runs.items():
        (out / name).mkdir(exist_ok=True)
        files.append(write_trajectory(r.trajectory, out / name / "trajectory.npz"))
        est = out / name / "estimates.npz"
        np.savez_compressed(est, **r.estimates, mocap_times=r.mocap_times, mocap_delivered=r.mocap_delivered)
        files.append(est)
    if figures_too:
        files += figures(runs, out)
    files.append(write_viewer({n: r.trajectory for n, r in runs.items()}, out / "viewer.html",
                              title="cablequad: Sec. 6 experiment, Case I vs Case II"))
    s = summary(config, runs)
    s["files"] = [str(Path(f).relative_to(out)) for f in files] + ["summary.json"]
    write_json(s, out / "summary.json")
    return s

