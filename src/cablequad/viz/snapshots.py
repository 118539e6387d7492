"""3-D snapshots of the quadrotor and its cable (the paper's Fig. 4), and the drawing shared with the animation.

Points are drawn in display coordinates ``(x_1, -x_2, -x_3)``: a rotation by pi about e1 of the model's frame
(e3 down), so that up is up on screen and nothing is mirrored. The quadrotor is a body with four arms along
``±b1, ±b2`` (the ``+b1`` arm red, for the heading) and a rotor disc at each tip; the cable is the polyline
``x, x_1, ..., x_n`` with a dot per link mass and a larger dot for the payload ``x_n``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..model.dynamics.energy import mass_positions
from .plots import RC, save_png_pdf

#: The paper's snapshot times (Fig. 4), s: the default of :func:`snapshot_figure`.
SNAPSHOT_TIMES = (0.0, 0.2, 0.35, 0.40, 0.42, 0.45, 0.5, 0.6, 0.7, 0.8, 0.9, 1.3, 1.5, 2.0, 10.0)

DISPLAY = np.array([1.0, -1.0, -1.0])  # model frame (e3 down) -> display frame (up is up)
AXIS_LABELS = (r"$x_1$ (m)", r"$-x_2$ (m)", r"$-x_3$ (m, up)")
REL_AXIS_LABELS = (r"$\Delta x_1$ (m)", r"$-\Delta x_2$ (m)", r"$-\Delta x_3$ (m, up)")  # relative to x(t)
FOLLOW_RATIO = 8.0  # view="auto" follows the quadrotor when its path spans more than this many system sizes
BODY, FRONT, CABLE, PAYLOAD, TRACE = "#1f4e9c", "#c8242b", "0.15", "#d98200", "0.6"
ROTOR_POINTS = 17
SNAP_ELEV, SNAP_AZIM = 18.0, -58.0  # deg, the view of the snapshots and the animation


def _params(traj, params):
    p = params if params is not None else traj.params
    if p is None:
        raise ValueError("the trajectory carries no model parameters (link lengths); pass params=")
    if p.n != traj.n:
        raise ValueError(f"params have {p.n} links, the trajectory {traj.n}")
    return p


def default_arm_length(params) -> float:
    """Drawn arm length (m): 30 % of the cable length, at least 0.1 m (a scale for the eye, not a model value)."""
    return float(max(0.1, 0.3 * np.sum(params.link_lengths)))


class Geometry:
    """Display-frame points of a trajectory: quadrotor, arms, rotor discs, cable; all samples at once."""

    def __init__(self, traj, params, arm_length=None):
        self.arm = default_arm_length(params) if arm_length is None else float(arm_length)
        self.x = np.asarray(traj.x) * DISPLAY  # (N,3)
        xi = mass_positions(traj, params)  # (N,n,3), model frame
        self.cable = np.concatenate([np.asarray(traj.x)[:, None, :], xi], axis=1) * DISPLAY  # (N,n+1,3)
        R = np.asarray(traj.R)
        b1, b2 = R[:, :, 0] * DISPLAY, R[:, :, 1] * DISPLAY  # body axes, display frame
        a = self.arm
        # tips in the order +b1, -b1, +b2, -b2
        self.tips = self.x[:, None, :] + a * np.stack([b1, -b1, b2, -b2], axis=1)  # (N,4,3)
        th = np.linspace(0.0, 2.0 * np.pi, ROTOR_POINTS)
        ring = 0.35 * a * (np.cos(th)[None, :, None] * b1[:, None, :] + np.sin(th)[None, :, None] * b2[:, None, :])
        self.rotors = self.tips[:, :, None, :] + ring[:, None, :, :]  # (N,4,P,3)
        self.size = float(np.sum(params.link_lengths)) + 2.0 * a  # m, the drawn system's size
        self.relative = False

    def follow(self) -> "Geometry":
        """The same points relative to the quadrotor (``x(t)`` at the origin of every sample)."""
        g = object.__new__(Geometry)
        g.__dict__.update(self.__dict__)
        off = self.x
        g.x = np.zeros_like(off)
        g.cable = self.cable - off[:, None, :]
        g.tips = self.tips - off[:, None, :]
        g.rotors = self.rotors - off[:, None, None, :]
        g.relative = True
        return g

    def choose(self, view: str) -> "Geometry":
        """``view``: "fixed" (inertial axes over the whole motion), "follow" (relative to the quadrotor) or
        "auto" (follow when the path spans more than FOLLOW_RATIO system sizes, e.g. a runaway open-loop run)."""
        if view not in ("auto", "fixed", "follow"):
            raise ValueError(f"view must be 'auto', 'fixed' or 'follow', not {view!r}")
        if view == "auto":
            fin = self.x[np.all(np.isfinite(self.x), axis=1)]
            extent = float(np.max(np.ptp(fin, axis=0))) if len(fin) else 0.0
            view = "follow" if extent > FOLLOW_RATIO * self.size else "fixed"
        return self.follow() if view == "follow" else self

    def limits(self, indices=None, pad=None):
        """Per-axis (lo, hi) covering the samples ``indices`` (all by default), with equal padding."""
        sel = slice(None) if indices is None else np.asarray(indices)
        pts = np.concatenate([self.cable[sel].reshape(-1, 3), self.rotors[sel].reshape(-1, 3)])
        pts = pts[np.all(np.isfinite(pts), axis=1)]
        if pts.size == 0:
            pts = np.zeros((1, 3))
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        pad = 0.15 * self.arm if pad is None else pad
        return lo - pad, hi + pad


class Artists:
    """The lines of one drawn configuration on a 3-D axes, updated in place (for the animation)."""

    def __init__(self, ax, n, small=False):
        lw = 1.0 if small else 1.6
        self.arms = [ax.plot([], [], [], color=FRONT if k == 0 else BODY, lw=lw * 1.4, solid_capstyle="round")[0]
                     for k in range(4)]
        self.rotors = [ax.plot([], [], [], color=FRONT if k == 0 else BODY, lw=lw * 0.7)[0] for k in range(4)]
        self.cable = ax.plot([], [], [], color=CABLE, lw=lw, marker="o", ms=2.0 if small else 3.0,
                             markevery=list(range(1, n)) if n > 1 else [], zorder=5)[0]
        self.payload = ax.plot([], [], [], ls="none", marker="o", ms=5.0 if small else 8.0, color=PAYLOAD,
                               mec="0.1", mew=0.5, zorder=6)[0]
        self.hub = ax.plot([], [], [], ls="none", marker="s", ms=3.0 if small else 4.5, color=BODY, zorder=6)[0]

    def update(self, g: Geometry, i: int):
        x = g.x[i]
        for k in range(4):
            seg = np.stack([x, g.tips[i, k]])
            self.arms[k].set_data_3d(seg[:, 0], seg[:, 1], seg[:, 2])
            r = g.rotors[i, k]
            self.rotors[k].set_data_3d(r[:, 0], r[:, 1], r[:, 2])
        c = g.cable[i]
        self.cable.set_data_3d(c[:, 0], c[:, 1], c[:, 2])
        self.payload.set_data_3d(c[-1:, 0], c[-1:, 1], c[-1:, 2])
        self.hub.set_data_3d(x[0:1], x[1:2], x[2:3])  # arrays: matplotlib masks NaN in arrays only
        return self.arms + self.rotors + [self.cable, self.payload, self.hub]


def setup_axes(ax, lo, hi, ticks=True, elev=SNAP_ELEV, azim=SNAP_AZIM, zoom=1.0, relative=False):
    """Fixed limits with equal data scale on all three axes, light panes, labelled (or bare) axes."""
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_zlim(lo[2], hi[2])
    ax.set_box_aspect(tuple(np.maximum(hi - lo, 1e-9)), zoom=zoom)
    ax.view_init(elev=elev, azim=azim)
    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        axis.set_pane_color((0.96, 0.96, 0.96, 1.0))
        axis._axinfo["grid"].update(linewidth=0.3, color="0.82")
    if ticks:
        labels = REL_AXIS_LABELS if relative else AXIS_LABELS
        ax.set_xlabel(labels[0], labelpad=-6)
        ax.set_ylabel(labels[1], labelpad=-6)
        ax.set_zlabel(labels[2], labelpad=-2)
        ax.tick_params(pad=-3)
        from matplotlib.ticker import MaxNLocator
        for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
            axis.set_major_locator(MaxNLocator(nbins=3))
    else:
        ax.set_xticklabels([])
        ax.set_yticklabels([])
        ax.set_zticklabels([])
        for axis in (ax.xaxis, ax.yaxis, ax.zaxis):  # grid lines for depth, no tick marks
            axis._axinfo["tick"].update(inward_factor=0.0, outward_factor=0.0)


def _projected_aspect(span, elev, azim) -> float:
    """Height / width of a box of sides ``span`` seen from ``(elev, azim)`` (deg), orthographic estimate."""
    e, a = np.radians(elev), np.radians(azim)
    width = span[0] * abs(np.sin(a)) + span[1] * abs(np.cos(a))
    depth = span[0] * abs(np.cos(a)) + span[1] * abs(np.sin(a))
    return float(np.clip((span[2] * np.cos(e) + depth * np.sin(e)) / max(width, 1e-12), 0.45, 1.6))


def nearest_samples(t, times):
    """Indices of the samples nearest to ``times``; times beyond the run (by more than half a sample) dropped."""
    t = np.asarray(t, dtype=float)
    half = 0.5 * (t[1] - t[0]) if len(t) > 1 else 0.0
    idx, kept = [], []
    for s in times:
        if s > t[-1] + half + 1e-12 or s < t[0] - half - 1e-12:
            continue
        idx.append(int(np.argmin(np.abs(t - s))))
        kept.append(float(s))
    return idx, kept


def snapshot_figure(traj, times=None, path_stem="snapshots", *, params=None, ncols=5, arm_length=None,
                    x_desired=None, title=None, trace=True, view="auto") -> list[Path]:
    """Fig. 4: a grid of small 3-D views of the quadrotor and cable at ``times`` (s; default the paper's,
    :data:`SNAPSHOT_TIMES`).

    Each view uses the nearest sample (its time is in the panel title); times beyond the run are skipped. All
    views share the same fixed limits (the whole motion) and equal scale, so they compare directly; the drawn
    arm length is :func:`default_arm_length` unless given. With ``trace`` the quadrotor's path so far is drawn
    faint grey; ``x_desired`` (model frame) is marked with a '+'. ``view="follow"`` draws every view relative to
    the quadrotor instead (no path, no x_d); "auto" (default) picks it when the motion dwarfs the vehicle (see
    :meth:`Geometry.choose`). Writes ``path_stem.png`` and ``.pdf``.
    """
    import matplotlib
    from matplotlib.figure import Figure

    p = _params(traj, params)
    idx, kept = nearest_samples(traj.t, SNAPSHOT_TIMES if times is None else times)
    if not idx:
        raise ValueError(f"no requested time lies within the run (0 .. {traj.t[-1]:.3g} s)")
    g = Geometry(traj, p, arm_length).choose(view)
    lo, hi = g.limits()
    xd = None if x_desired is None or g.relative else np.asarray(x_desired, dtype=float).reshape(-1, 3)[0] * DISPLAY
    trace = trace and not g.relative
    nrows = -(-len(idx) // ncols)
    ncols_used = min(ncols, len(idx))
    span = hi - lo
    # Cell height from the projected proportions of the box (3-D axes leave much blank space in square cells).
    cell_w, strip = 7.0 / ncols, 0.17  # in; strip: the time title above each view
    aspect = _projected_aspect(span, SNAP_ELEV, SNAP_AZIM)
    cell_h = cell_w * 0.92 * aspect + strip
    zoom = 1.12 if aspect < 0.8 else 1.0  # a tall box already fills its axes' height
    top, bottom = (0.35 if title else 0.05), 0.45
    with matplotlib.rc_context(RC):
        fig = Figure(figsize=(7.0, cell_h * nrows + top + bottom))
        W, H = fig.get_size_inches()
        for j, i in enumerate(idx):
            r, c = divmod(j, ncols)
            left = (c + 0.5 * (ncols - ncols_used)) * cell_w
            low = bottom + (nrows - 1 - r) * cell_h
            # the 3-D axes fill the cell below its title strip and overlap the neighbours beside and below by
            # ``grow``: a 3-D axes keeps a wide blank margin around its box
            grow = 0.1 if aspect < 0.8 else 0.03
            box_h = cell_h - strip
            ax = fig.add_axes(((left - grow * cell_w) / W, (low - grow * box_h) / H,
                               (1 + 2 * grow) * cell_w / W, (1 + grow) * box_h / H),
                              projection="3d", computed_zorder=False)
            ax.set_facecolor((1, 1, 1, 0))
            setup_axes(ax, lo, hi, ticks=False, zoom=zoom, elev=SNAP_ELEV, azim=SNAP_AZIM)
            if trace and i > 0:
                ax.plot(g.x[:i + 1, 0], g.x[:i + 1, 1], g.x[:i + 1, 2], color=TRACE, lw=0.6, zorder=1)
            if xd is not None:
                ax.plot([xd[0]], [xd[1]], [xd[2]], ls="none", marker="+", ms=6, color="0.3", mew=0.8, zorder=2)
            for a in Artists(ax, traj.n, small=True).update(g, i):
                a.set_clip_on(False)
            fig.text((left + 0.5 * cell_w) / W, (low + cell_h - 0.01) / H, f"t = {traj.t[i]:.2f} s",
                     ha="center", va="top", fontsize=8)
        if g.relative:
            note = (f"Each box: {span[0]:.2f} × {span[1]:.2f} × {span[2]:.2f} m along "
                    r"($x_1$, $-x_2$, $-x_3$) relative to the quadrotor (it moves too far for fixed axes)," "\n"
                    "up is up (the model's $e_3$ points down). Red arm: $+b_1$; orange: payload.")
        else:
            note = (f"Each box: {span[0]:.2f} × {span[1]:.2f} × {span[2]:.2f} m along "
                    r"($x_1$, $-x_2$, $-x_3$), up is up (the model's $e_3$ points down)." "\n"
                    "Red arm: $+b_1$; orange: payload; grey: quadrotor path" + ("; +: $x_d$." if xd is not None
                                                                               else "."))
        fig.text(0.5, 0.04 / H, note, ha="center", va="bottom", fontsize=8, linespacing=1.3)
        if title:
            fig.suptitle(title, y=1 - 0.05 / H, va="top")
        return save_png_pdf(fig, path_stem)
