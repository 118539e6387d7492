"""The paper's six-panel time plots (Goodarzi, Lee & Lee, Sec. 5, Figs. 2 and 3).

(a) attitude error function Psi; (b) link errors e_q = sum |q_i - e3| and e_omega = sum |omega_i|;
(c) Omega (blue) against Omega_c (red) per body axis; (d) control force u; (e) quadrotor position (x_d dashed);
(f) quadrotor velocity. Psi, e_q and e_omega span decades, so they are drawn on a log axis with a floor.
Third components of u, x and v are drawn negated (positive up; the model's e3 points down).

A run that follows a payload reference (``traj.extra["payload_desired"]``) gets a fourth row: (g) the payload
tracking error ``|x_n - y_d|`` in mm (log axis, the settling time marked) and (h) the payload's path against the
reference (dashed) in the horizontal plane, seen from above (``x_1`` right, ``-x_2`` up, as the 3-D views draw it).

A run in wind (``traj.extra["wind"]``), one stopped by a slack cable, or one that logged slack intervals
(``on_slack = "continue"``) gets a row of loads: (i) the wind at the vehicle ``w`` (m/s, inertial, third component
up) and (j) every rod's tension ``t_i`` (N, positive when taut) with the slack intervals shaded.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from ..analysis import metrics
from ..simulation.io import atomic_path

if TYPE_CHECKING:
    from matplotlib.typing import RcKeyType

BLUE, RED = "#1f4e9c", "#c8242b"  # actual / desired, as in the paper's panel (c)
LOG_SPAN_DECADES = 10.0  # a log panel shows at most this many decades below its peak

RC: dict[RcKeyType, Any] = {
    "font.size": 8, "axes.labelsize": 8, "axes.titlesize": 9, "xtick.labelsize": 8, "ytick.labelsize": 8,
    "legend.fontsize": 8, "figure.titlesize": 10, "lines.linewidth": 1.0, "axes.linewidth": 0.6,
    "xtick.major.width": 0.6, "ytick.major.width": 0.6, "axes.grid": True, "grid.linewidth": 0.4,
    "grid.alpha": 0.5, "legend.frameon": False, "legend.handlelength": 1.6, "pdf.fonttype": 42,
    "savefig.dpi": 200, "mathtext.fontset": "dejavusans",
}


def _stem(path_stem) -> Path:
    p = Path(path_stem)
    return p.with_suffix("") if p.suffix.lower() in (".png", ".pdf") else p


def save_png_pdf(fig, path_stem) -> list[Path]:
    """Write ``fig`` to ``path_stem.png`` and ``path_stem.pdf``, each atomically (parent folders created)."""
    stem = _stem(path_stem)
    stem.parent.mkdir(parents=True, exist_ok=True)
    out = []
    quiet = logging.getLogger("fontTools")  # its font subsetting for the PDF logs pages at INFO level
    level = quiet.level
    quiet.setLevel(max(level, logging.WARNING))
    try:
        for ext in (".png", ".pdf"):
            path = stem.parent / (stem.name + ext)
            with atomic_path(path) as tmp:  # the suffix of tmp is the format's
                fig.savefig(tmp)
            out.append(path)
            fig.set_layout_engine("none")  # keep the layout just computed: the next format need not redo it
    finally:
        quiet.setLevel(level)
    return out


def _log_floor(*series) -> tuple[float, float] | None:
    """``(floor, top)`` of a log axis for positive data spanning at most LOG_SPAN_DECADES; None if no data."""
    vals = np.concatenate([np.ravel(s) for s in series])
    pos = vals[np.isfinite(vals) & (vals > 0)]
    if pos.size == 0:
        return None
    top = 10.0 ** np.ceil(np.log10(pos.max()) + 1e-9)
    low = max(pos.min(), pos.max() * 10.0 ** -LOG_SPAN_DECADES)
    floor = 10.0 ** np.floor(np.log10(low))
    if top / floor < 100.0:  # at least two decades, so the log axis gets labelled ticks
        floor = top / 100.0
    return float(floor), float(top)


def _no_data(ax, text):
    ax.text(0.5, 0.5, text, transform=ax.transAxes, ha="center", va="center", color="0.35")
    ax.set_yticks([])
    ax.grid(False)


def _finite(a) -> bool:
    return bool(np.any(np.isfinite(a)))


def _vector_panel(subfig, t, series, ylabels, legend=None, sharey=False):
    """Three stacked axes (one per component); ``series`` is a list of ``(data (N,3), style dict)``."""
    axes = subfig.subplots(3, 1, sharex=True, sharey=sharey)
    for k, ax in enumerate(axes):
        for data, style in series:
            if data is not None and _finite(data[:, k]):
                ax.plot(t, data[:, k], **style)
        ax.set_ylabel(ylabels[k])
        _time_axis(ax, t)
        ax.margins(y=0.12)
        ax.yaxis.set_major_locator(_locator())
    axes[-1].set_xlabel("t (s)")
    for ax in axes[:-1]:
        ax.tick_params(labelbottom=False)
    if legend:
        axes[0].legend(loc="upper right", ncols=len(series), borderaxespad=0.2)
    subfig.align_ylabels(axes)
    return axes


def _time_axis(ax, t):
    if len(t) > 1 and t[-1] > t[0]:
        ax.set_xlim(t[0], t[-1])
    else:  # a single sample (a run that stopped at once)
        t0 = float(t[0]) if len(t) else 0.0
        ax.set_xlim(t0 - 0.5, t0 + 0.5)


def _locator():
    from matplotlib.ticker import MaxNLocator
    return MaxNLocator(nbins=3, min_n_ticks=2)


def paper_figure(traj, path_stem, title=None, x_desired=None) -> list[Path]:
    """Draw the paper's six panels for ``traj`` and write ``path_stem.png`` and ``path_stem.pdf``.

    ``x_desired``: the desired position x_d (m, shape (3,) or (N,3), inertial frame, e3 down), drawn dashed on
    panel (e); when None, ``traj.extra["x_desired"]`` is used if present, else no x_d line. Panels without data
    (Psi and Omega_c of an open-loop run) say so instead of plotting. A run with ``extra["payload_desired"]`` and
    its model also gets the tracking row (g), (h) of the module docstring. Returns the two paths.
    """
    import matplotlib
    from matplotlib.figure import Figure
    from matplotlib.layout_engine import ConstrainedLayoutEngine

    t = np.asarray(traj.t, dtype=float)
    d = traj.diagnostics
    if x_desired is None:
        x_desired = traj.extra.get("x_desired") if isinstance(traj.extra, dict) else None
    xd = None if x_desired is None else np.broadcast_to(np.asarray(x_desired, dtype=float), traj.x.shape)
    up = np.array([1.0, 1.0, -1.0])  # display the third component positive up
    extra = traj.extra if isinstance(traj.extra, dict) else {}
    tracking = "payload_desired" in extra and traj.params is not None
    stopped_slack = getattr(getattr(traj, "termination", None), "value", None) == "cable_slack"
    loads = "wind" in extra or "slack_intervals" in extra or stopped_slack
    rows = 3 + int(tracking) + int(loads)

    with matplotlib.rc_context(RC):
        fig = Figure(figsize=(7.0, 2.85 * rows + 0.05),
                     layout=ConstrainedLayoutEngine(w_pad=0.03, h_pad=0.03, wspace=0.04, hspace=0.04))
        sf = cast(np.ndarray, fig.subfigures(rows, 2, wspace=0.02, hspace=0.01))  # a rows x 2 grid is an array

        def caption(s, text):
            s.suptitle(text, fontsize=9, x=0.02, ha="left")

        # (a) attitude error function Psi
        caption(sf[0, 0], r"(a) Attitude error function $\Psi$")
        ax = sf[0, 0].subplots()
        _time_axis(ax, t)
        ax.set_xlabel("t (s)")
        ax.set_ylabel(r"$\Psi$ (–)")
        psi = np.asarray(d["Psi"], dtype=float)
        lim = _log_floor(psi)
        if lim is None:
            _no_data(ax, "no attitude controller\n(open-loop run: $\\Psi$ undefined)")
        else:
            ax.set_yscale("log")
            ax.plot(t[:len(psi)], np.maximum(psi, lim[0]), color=BLUE)
            ax.set_ylim(*lim)

        # (b) link errors e_q and e_omega
        caption(sf[0, 1], r"(b) Link errors $e_q$ and $e_\omega$")
        ax = sf[0, 1].subplots()
        eq, ew = metrics.link_direction_error(traj), metrics.link_rate_error(traj)
        _time_axis(ax, t)
        ax.set_xlabel("t (s)")
        ax.set_ylabel(r"$e_q$ (–),  $e_\omega$ (rad/s)")
        lim = _log_floor(eq, ew)
        if lim is None:
            _no_data(ax, "no link motion (e_q = e_ω = 0)")
        else:
            ax.set_yscale("log")
            ax.plot(t, np.maximum(eq, lim[0]), color=BLUE, label=r"$e_q=\sum\|q_i-e_3\|$")
            ax.plot(t, np.maximum(ew, lim[0]), color=RED, ls="--", label=r"$e_\omega=\sum\|\omega_i\|$")
            ax.set_ylim(*lim)
            ax.legend(loc="best")

        # (c) Omega against Omega_c (body frame)
        Om_c = np.asarray(d["Omega_c"], dtype=float)
        has_c = _finite(Om_c)
        caption(sf[1, 0], r"(c) Angular velocity $\Omega$ (blue), $\Omega_c$ (red)" if has_c
                else r"(c) Angular velocity $\Omega$ (no $\Omega_c$: open loop)")
        _vector_panel(sf[1, 0], t, [(traj.Omega, dict(color=BLUE, label=r"$\Omega$")),
                                    (Om_c if has_c else None, dict(color=RED, ls="--", label=r"$\Omega_c$"))],
                      [rf"$\Omega_{k}$ (rad/s)" for k in (1, 2, 3)])  # the caption gives the colours

        # (d) control force u (inertial)
        caption(sf[1, 1], r"(d) Control force $u$ (inertial)")
        _vector_panel(sf[1, 1], t, [(traj.u * up, dict(color=BLUE))],
                      [r"$u_1$ (N)", r"$u_2$ (N)", r"$-u_3$ (N, up)"])

        # (e) position with x_d dashed
        caption(sf[2, 0], r"(e) Quadrotor position $x$" + (r" ($x_d$ dashed)" if xd is not None else ""))
        _vector_panel(sf[2, 0], t, [(traj.x * up, dict(color=BLUE, label=r"$x$")),
                                    (None if xd is None else xd * up, dict(color=RED, ls="--", label=r"$x_d$"))],
                      [r"$x_1$ (m)", r"$x_2$ (m)", r"$-x_3$ (m, up)"], legend=xd is not None)

        # (f) velocity
        caption(sf[2, 1], r"(f) Quadrotor velocity $v=\dot x$")
        _vector_panel(sf[2, 1], t, [(traj.v * up, dict(color=BLUE))],
                      [r"$v_1$ (m/s)", r"$v_2$ (m/s)", r"$-v_3$ (m/s, up)"])

        if tracking:
            _tracking_row(sf[3, 0], sf[3, 1], traj, t, caption)
        if loads:
            _loads_row(sf[rows - 1, 0], sf[rows - 1, 1], traj, t, caption)

        head = title or ""
        term = getattr(traj, "termination", None)
        if term is not None and getattr(term, "value", term) != "completed":
            head = (head + "\n" if head else "") + f"run stopped at t = {traj.t_end:.3g} s ({term.value})"
        if head:
            fig.suptitle(head)
        return save_png_pdf(fig, path_stem)


def _loads_row(left, right, traj, t, caption):
    """Panels (i) the wind at the vehicle and (j) the rod tensions, slack intervals shaded."""
    wind = traj.extra.get("wind")
    caption(left, r"(i) Wind at the vehicle $w$ (inertial)" if wind is not None else r"(i) Wind: none (still air)")
    if wind is None:
        _no_data(left.subplots(), "no wind in this run")
    else:
        w = np.broadcast_to(np.asarray(wind, dtype=float), traj.x.shape) * np.array([1.0, 1.0, -1.0])
        _vector_panel(left, t, [(w, dict(color=BLUE))], [r"$w_1$ (m/s)", r"$w_2$ (m/s)", r"$-w_3$ (m/s, up)"])
    caption(right, r"(j) Rod tensions $t_i$ (positive when taut)")
    ax = right.subplots()
    _time_axis(ax, t)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("tension (N)")
    T = np.asarray(traj.tension, dtype=float)
    import matplotlib

    colors = matplotlib.colormaps["viridis"](np.linspace(0.0, 0.85, max(T.shape[1], 1)))
    for i in range(T.shape[1]):
        ax.plot(t, T[:, i], color=colors[i], label=f"$t_{{{i + 1}}}$" if T.shape[1] <= 8 else None)
    ax.axhline(0.0, color="0.3", lw=0.6)
    for k, (t0, t1, _) in enumerate(np.asarray(traj.extra.get("slack_intervals", np.zeros((0, 3)))).reshape(-1, 3)):
        ax.axvspan(t0, t1, color=RED, alpha=0.15, lw=0, label="slack" if k == 0 else None)
    if T.shape[1] <= 8 or "slack_intervals" in traj.extra:
        ax.legend(loc="best", ncol=2)


def _tracking_row(left, right, traj, t, caption):
    """Panels (g) ``|x_n - y_d|`` (mm, log) and (h) the payload's horizontal path against ``y_d`` (from above)."""
    # (g) tracking error, mm
    caption(left, r"(g) Payload tracking error $\|x_n - y_d\|$")
    ax = left.subplots()
    _time_axis(ax, t)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("error (mm)")
    err = 1e3 * metrics.payload_tracking_error(traj)
    lim = _log_floor(err)
    if lim is None:
        _no_data(ax, "no finite tracking error")
    else:
        ax.set_yscale("log")
        ax.plot(t, np.maximum(err, lim[0]), color=BLUE)
        ax.set_ylim(*lim)
        settle = traj.extra.get("settle_time")
        if settle is not None and np.isfinite(settle):
            ax.axvline(float(settle), color="0.4", ls=":", label=f"settle time {float(settle):g} s")
            ax.legend(loc="best")

    # (h) horizontal path, seen from above: (x_1, -x_2) as the 3-D views draw it
    caption(right, r"(h) Payload path $x_n$, reference $y_d$ dashed (from above)")
    ax = right.subplots()
    pay = np.asarray(traj.payload, dtype=float)
    ref = np.broadcast_to(np.asarray(traj.extra["payload_desired"], dtype=float), pay.shape)
    ax.plot(ref[:, 0], -ref[:, 1], color=RED, ls="--", label=r"$y_d$")
    ax.plot(pay[:, 0], -pay[:, 1], color=BLUE, label=r"$x_n$")
    if _finite(pay[0]):
        ax.plot(pay[0, 0], -pay[0, 1], "o", color=BLUE, ms=3.5, label="start")
    ax.set_xlabel(r"$x_1$ (m)")
    ax.set_ylabel(r"$-x_2$ (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.margins(0.08)
    ax.legend(loc="best")
