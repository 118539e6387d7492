"""Figures and animations of a run: the paper's six panels (Figs. 2/3), 3-D snapshots (Fig. 4), a GIF/MP4.

Importing this package is cheap and needs no matplotlib; each function imports it when called (install the
``viz`` extra: ``pip install cablequad[viz]``). Everything renders off-screen (Agg canvases, no pyplot state),
so it works on headless machines and never touches the user's matplotlib backend.

Display convention: the model's inertial frame has e3 pointing *down*. Time plots show the third components of
``x, v, u`` as ``-x_3, -v_3, -u_3`` (positive up); 3-D views draw ``(x_1, -x_2, -x_3)``, a rotation by pi about
e1, so up is up on screen and shapes are not mirrored. Axis labels say so.

    from cablequad import viz
    viz.plot_run(traj, "out/")             # figure.png/.pdf + figure_snapshots.png/.pdf
    viz.animate(traj, "out/animation")     # animation.gif (+ animation.mp4 when an ffmpeg is available)
"""

from __future__ import annotations

import logging
from pathlib import Path

log = logging.getLogger(__name__)

__all__ = ["animate", "paper_figure", "plot_run", "snapshot_figure"]


def paper_figure(traj, path_stem, title=None, x_desired=None) -> list[Path]:
    """The paper's six panels (Figs. 2/3) to ``path_stem.png`` and ``.pdf``; see :func:`.plots.paper_figure`.

    Parameters
    ----------
    traj : Trajectory
        The run (SI units, e3 down).
    path_stem : str or Path
        Output path without suffix.
    title : str, optional
        Figure title.
    x_desired : array_like, shape (3,), optional
        Position set point (m, inertial), drawn dashed on the position panel.

    Returns
    -------
    list of Path
        The files written.
    """
    from .plots import paper_figure as _f
    return _f(traj, path_stem, title=title, x_desired=x_desired)


def snapshot_figure(traj, times=None, path_stem="snapshots", **kwargs) -> list[Path]:
    """3-D snapshots (Fig. 4) to ``path_stem.png`` and ``.pdf``; see :func:`.snapshots.snapshot_figure`.

    Parameters
    ----------
    traj : Trajectory
        The run; it must carry its model parameters (link lengths) unless ``params=`` is passed.
    times : sequence of float, optional
        Snapshot times (s); the paper's by default.
    path_stem : str or Path, optional
        Output path without suffix.
    **kwargs
        Passed on (``params``, ``ncols``, ``arm_length``, ``x_desired``, ``title``, ``trace``, ``view``).

    Returns
    -------
    list of Path
        The PNG and PDF written.
    """
    from .snapshots import snapshot_figure as _f
    return _f(traj, times, path_stem, **kwargs)


def animate(traj, path, fps=30, duration=None, mp4=True, **kwargs) -> list[Path]:
    """``path.gif`` (always) and ``path.mp4`` (when ffmpeg is found); see :func:`.animation.animate`.

    Parameters
    ----------
    traj : Trajectory
        The run, with its model parameters.
    path : str or Path
        Output path without suffix.
    fps : int, optional
        Frames per second (of simulated time).
    duration : float, optional
        Seconds of the run to animate; the whole run by default.
    mp4 : bool, optional
        Also write an MP4 when ffmpeg is available.
    **kwargs
        Passed on to :func:`.animation.animate` (e.g. ``x_desired``).

    Returns
    -------
    list of Path
        The animation files written.
    """
    from .animation import animate as _f
    return _f(traj, path, fps=fps, duration=duration, mp4=mp4, **kwargs)


def plot_run(traj, out_dir, stem: str = "figure", *, x_desired=None, title=None, animation: bool = False,
             fps: int = 30) -> list[Path]:
    """Write every figure of a run into ``out_dir``.

    ``{stem}.png/.pdf``: the six panels; ``{stem}_snapshots.png/.pdf``: 3-D snapshots at the paper's times
    (skipped with a logged warning when the trajectory carries no model parameters, which the cable geometry
    needs); with ``animation=True`` also ``{stem}_animation.gif`` (and ``.mp4`` when possible).

    Parameters
    ----------
    traj : Trajectory
        The run.
    out_dir : str or Path
        Folder, created if needed.
    stem : str, optional
        Base name of the files.
    x_desired : array_like, shape (3,), optional
        Set point (m, inertial, e3 down), drawn dashed on the position panel and marked in the 3-D views.
    title : str, optional
        Title of the figures.
    animation : bool, optional
        Also write the animation.
    fps : int, optional
        Frames per second of the animation.

    Returns
    -------
    list of Path
        The files written.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files = paper_figure(traj, out / stem, title=title, x_desired=x_desired)
    if traj.params is None:
        log.warning("trajectory has no model parameters (link lengths): 3-D snapshots and animation skipped")
        return files
    files += snapshot_figure(traj, None, out / f"{stem}_snapshots", x_desired=x_desired, title=title)
    if animation:
        files += animate(traj, out / f"{stem}_animation", fps=fps, x_desired=x_desired)
    return files
