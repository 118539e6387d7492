"""An interactive 3-D viewer of runs as ONE self-contained, offline HTML file.

:func:`write_viewer` embeds every case's samples (downsampled, rounded) as JSON in a copy of
``viewer_template.html``; the page's own small renderer (a 2-D ``<canvas>`` with a perspective camera, no
third-party JavaScript, no network requests, no fonts) draws the quadrotor from ``R`` (four arms, rotor discs,
the thrust arrow), the cable through the mass points, the link masses and the payload, the desired position
``x_d`` with the cable hanging straight below it, a fading payload trail, a ground grid with shadows, and a linked
panel of ``|x - x_d|``, ``e_q`` and ``Psi`` for every case (log axes where a signal spans decades) whose cursor
follows the playback; clicking the panel seeks. A run that follows a payload reference
(``extra["payload_desired"]``) also shows the reference path ``y_d`` as a fixed polyline with a marker at
``y_d(t)``, the payload's whole path so far, and ``|x_n - y_d|`` in the panel.

Each link is coloured by its tension ``t_i`` relative to the weight it carries at rest, ``g sum_{j>=i} m_j``:
red at 0 (about to go slack), dark grey at 1 (hanging at rest), blue at 2 and above, magenta where the rod is in
compression (``t_i < 0``: the rigid-rod model past the end of a cable's); the overlay gives the smallest tension
now and which link carries it. A run with wind (``wind``: the air velocity at the vehicle, m/s, inertial) shows
it as a teal arrow at the vehicle, scaled by the run's largest wind speed, with its speed in the overlay.

Controls: play/pause (space), previous/next frame (arrow keys), time slider, speed 0.1x-4x, case selector,
camera follow, trail on/off; drag to orbit, shift- or right-drag to pan, wheel or pinch to zoom, double-click to
reset the view. The address fragment sets the start: ``viewer.html#case=<name or index>&t=2.5&paused=1&speed=2``
(also ``follow=1``, ``az``/``el`` in rad, ``zoom``).

Display convention (as :mod:`cablequad.viz`): the model's e3 points down; the page draws ``(x1, -x2, -x3)`` so up
is up and nothing is mirrored; the axis gizmo labels e3 "(down)".

The page reports on its own ``<body>``: ``data-rendered="1"`` once the first frame is drawn, ``data-nonblank``
(pixels of the 3-D canvas that differ from the background), ``data-primitives`` (depth-sorted primitives of that
frame), ``data-frames`` (frames per case) and ``data-errors`` (every script error, recorded by ``window.onerror``;
absent when there was none). Headless checks read these from the dumped DOM.
"""

from __future__ import annotations

import html
import json
import math
from collections.abc import Mapping
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from ..analysis.metrics import link_direction_error, position_error
from ..model.dynamics.energy import mass_positions
from ..simulation.io import atomic_path

__all__ = ["write_viewer", "viewer_html", "viewer_data"]

TEMPLATE = "viewer_template.html"
#: Significant digits of the embedded tensions: they colour the links and give the overlay's minimum (3 digits
#: resolve the colour ramp 50 times finer than a screen shows; more would only grow the page).
TENSION_DIGITS = 3
DATA_PLACEHOLDER = "__CABLEQUAD_DATA__"
TITLE_PLACEHOLDER = "__CABLEQUAD_TITLE__"


def write_viewer(cases, path, title: str = "cablequad", *, x_desired=None, params=None, max_frames: int = 1500,
                 digits: int = 5, arm_length: float | None = None, trail_seconds: float = 2.0) -> Path:
    """Write the viewer of ``cases`` (``{name: Trajectory}``, or one Trajectory) to ``path``; returns the path.

    ``x_desired``: the desired position x_d (m, inertial, e3 down), shape (3,) or (N, 3), or a dict of those by
    case name; when None, each trajectory's ``extra["x_desired"]`` is used if present, else the origin (the page
    then says "x_d = 0 assumed"). ``params``: the model (link lengths, masses) for trajectories that carry none
    (a Params, or a dict by case name). Each case is downsampled to at most ``max_frames`` frames (evenly, keeping
    the first and last) and rounded to about ``digits`` significant digits (positions relative to the scene's
    size). ``arm_length`` (m): the drawn quadrotor arm, default from the cable length. ``trail_seconds``: length
    of the payload trail.
    """
    text = viewer_html(cases, title, x_desired=x_desired, params=params, max_frames=max_frames, digits=digits,
                       arm_length=arm_length, trail_seconds=trail_seconds)
    path = Path(path)
    if path.parent and not path.parent.exists():
        path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return path


def viewer_html(cases, title: str = "cablequad", **kwargs) -> str:
    """The viewer page as a string (see :func:`write_viewer` for the arguments)."""
    data = viewer_data(cases, title, **kwargs)
    template = resources.files(__package__).joinpath(TEMPLATE).read_text(encoding="utf-8")
    # JSON inside <script>: "</" would end the element early and "<!--" changes how it is parsed; "<" can only
    # stand inside a JSON string, where "\\u003c" is the same character.
    payload = data.replace("<", "\\u003c")
    return (template.replace(TITLE_PLACEHOLDER, html.escape(str(title), quote=True))
            .replace(DATA_PLACEHOLDER, payload))


def viewer_data(cases, title: str = "cablequad", *, x_desired=None, params=None, max_frames: int = 1500,
                digits: int = 5, arm_length: float | None = None, trail_seconds: float = 2.0) -> str:
    """The JSON text embedded in the page: ``{"title", "arm_length", "trail_seconds", "cases": [...]}``.

    Per case: ``name, n, link_lengths, hover_thrust, termination, message, xd_assumed`` and flat arrays in the
    model's frame (e3 down): ``t (N)``, ``x (N*3)``, ``R (N*9)`` row-major body to inertial, ``masses (N*n*3)``
    (``mass_positions``), ``f (N)``, ``xd (3 or N*3)``, ``series: {pos_err, e_q, psi, pay_err}`` (null where not
    finite; ``psi`` left out when the controller has none). A case whose trajectory has
    ``extra["payload_desired"]`` also gets ``yd (N*3)``, the payload reference (m), and ``series.pay_err``,
    ``|x_n - y_d|`` (m). ``tension (N*n)``: the rod tensions (N) and ``tension_rest (n)``, the weight each link
    carries at rest (N), when the trajectory can give them; ``wind (N*3)`` (m/s, inertial) for a run with wind.
    """
    from ..simulation.trajectory import Trajectory

    if isinstance(cases, Trajectory):
        cases = {"run": cases}
    if not isinstance(cases, Mapping) or not cases:
        raise ValueError("cases must be a non-empty {name: Trajectory} mapping")
    if max_frames < 2:
        raise ValueError("max_frames must be at least 2")
    prepared = []
    for name, traj in cases.items():
        p = _pick(params, name)
        p = traj.params if p is None else p
        if p is None:
            raise ValueError(f"case {name!r}: the trajectory carries no model parameters; pass params=")
        if len(traj) == 0:
            raise ValueError(f"case {name!r}: the trajectory has no samples")
        extra = traj.extra if isinstance(traj.extra, dict) else {}
        xd_given = _pick(x_desired, name)
        if xd_given is None:
            xd_given = extra.get("x_desired")
        prepared.append((str(name), traj, p, xd_given, extra.get("payload_desired")))

    geometry = []
    for name, traj, p, xd_given, yd_given in prepared:
        masses = mass_positions(traj, p)
        ok = (np.all(np.isfinite(traj.x), axis=1) & np.all(np.isfinite(traj.R.reshape(len(traj), -1)), axis=1)
              & np.all(np.isfinite(masses.reshape(len(traj), -1)), axis=1) & np.isfinite(traj.t))
        if not np.any(ok):
            raise ValueError(f"case {name!r}: no sample with a finite state")
        keep = np.nonzero(ok)[0]
        idx = keep[np.unique(np.round(np.linspace(0, len(keep) - 1, min(len(keep), max_frames))).astype(int))]
        xd_assumed = xd_given is None
        xd_full = np.broadcast_to(np.zeros(3) if xd_assumed else np.asarray(xd_given, dtype=float), traj.x.shape)
        yd_full = None if yd_given is None else np.broadcast_to(np.asarray(yd_given, dtype=float), traj.x.shape)
        geometry.append((name, traj, p, idx, masses, xd_full, xd_assumed, yd_full))

    # Positions are rounded to `digits` significant digits of the scene's size (a common absolute resolution).
    scale = max(float(np.nanmax(np.abs(np.concatenate([traj.x[idx].ravel(), masses[idx].ravel(), xd[idx].ravel()]
                                                       + ([] if yd is None else [yd[idx].ravel()])))))
                for _, traj, _, idx, masses, xd, _, yd in geometry)
    pos_decimals = max(0, digits - 1 - int(math.floor(math.log10(scale)))) if scale > 0 else digits
    out_cases: list[dict[str, Any]] = []
    for name, traj, p, idx, masses, xd_full, xd_assumed, yd_full in geometry:
        xd_s = xd_full[idx]
        varying = bool(np.ptp(xd_s, axis=0).max() > 0) if len(idx) > 1 else False
        psi = np.asarray(traj.diagnostics["Psi"], dtype=float)[idx]
        series = {
            "pos_err": _sig(position_error(traj, xd_full)[idx], digits),
            "e_q": _sig(link_direction_error(traj)[idx], digits),
        }
        if np.any(np.isfinite(psi)):
            series["psi"] = _sig(psi, digits)
        if yd_full is not None:
            series["pay_err"] = _sig(np.linalg.norm(masses[idx, -1] - yd_full[idx], axis=-1), digits)
        cable = float(np.sum(p.link_lengths))
        case: dict[str, Any] = {
            "name": name,
            "n": int(traj.n),
            "link_lengths": _fixed(np.asarray(p.link_lengths, dtype=float), 6),
            "hover_thrust": float(f"{(p.mass + float(np.sum(p.link_masses))) * p.gravity:.6g}"),
            "termination": str(getattr(traj.termination, "value", traj.termination)),
            "message": str(traj.message),
            "xd_assumed": xd_assumed,
            "t": _sig(traj.t[idx], 8),
            "x": _fixed(traj.x[idx], pos_decimals),
            "R": _fixed(traj.R[idx], digits),
            "masses": _fixed(masses[idx], pos_decimals),
            "f": _sig(traj.f[idx], digits),
            "xd": _fixed(xd_s if varying else xd_s[0], pos_decimals),
            "series": series,
            "_cable": cable,
        }
        if yd_full is not None:
            case["yd"] = _fixed(yd_full[idx], pos_decimals)
        case.update(_loads(traj, p, idx, digits))
        out_cases.append(case)
    if arm_length is None:
        cable = max(c["_cable"] for c in out_cases)
        arm_length = float(np.clip(0.3 * cable, 0.05, 0.6)) if cable > 0 else 0.15
    for c in out_cases:
        del c["_cable"]
    doc = {"title": str(title), "arm_length": float(arm_length), "trail_seconds": float(trail_seconds),
           "cases": out_cases}
    return _dumps(doc)


def _loads(traj, p, idx, digits: int) -> dict:
    """The tensions (with the weight each link carries at rest) and the wind of the samples ``idx``, as far as the
    trajectory has them."""
    out: dict[str, Any] = {}
    try:
        tension = np.asarray(traj.tension, dtype=float)
    except ValueError:  # no model parameters on the trajectory (the caller passed params=): nothing to colour by
        tension = None
    if tension is not None and tension.shape == (len(traj), traj.n):
        below = np.cumsum(np.asarray(p.link_masses, dtype=float)[::-1])[::-1]
        out["tension"] = _sig(tension[idx], TENSION_DIGITS)
        out["tension_rest"] = _sig(p.gravity * below, digits)
    wind = getattr(traj, "wind", None)
    if wind is None and isinstance(traj.extra, dict):
        wind = traj.extra.get("wind")
    if wind is not None:
        w = np.broadcast_to(np.asarray(wind, dtype=float), traj.x.shape)
        if np.any(w[idx] != 0.0):
            out["wind"] = _sig(w[idx], digits)
    return out


def _pick(value, name):
    """``value[name]`` for a per-case dict, ``value`` itself otherwise."""
    if isinstance(value, Mapping):
        return value.get(name)
    return value


class _Raw(str):
    """A pre-formatted JSON fragment (a list of numbers)."""


def _fixed(a, decimals: int) -> _Raw:
    """Flat JSON list of ``a`` rounded to ``decimals`` decimals (non-finite -> null)."""
    a = np.asarray(a, dtype=float).ravel()
    r = np.round(a, decimals)
    return _Raw("[" + ",".join(_num(v) for v in r.tolist()) + "]")


def _sig(a, digits: int) -> _Raw:
    """Flat JSON list of ``a`` to ``digits`` significant digits (non-finite -> null)."""
    a = np.asarray(a, dtype=float).ravel()
    fmt = f"%.{digits}g"
    return _Raw("[" + ",".join((_num(float(fmt % v)) if math.isfinite(v) else "null") for v in a.tolist()) + "]")


def _num(v: float) -> str:
    if not math.isfinite(v):
        return "null"
    if v == 0.0:
        return "0"
    if v == int(v) and abs(v) < 1e15:
        return str(int(v))
    return repr(v)  # the shortest text that reads back as v (JSON needs the leading "0" of "0.5")


def _dumps(obj) -> str:
    """JSON with the pre-formatted number lists inserted verbatim."""
    if isinstance(obj, _Raw):
        return str(obj)
    if isinstance(obj, Mapping):
        return "{" + ",".join(json.dumps(str(k)) + ":" + _dumps(v) for k, v in obj.items()) + "}"
    if isinstance(obj, (list, tuple)):
        return "[" + ",".join(_dumps(v) for v in obj) + "]"
    if isinstance(obj, float) and not math.isfinite(obj):
        return "null"
    return json.dumps(obj)
