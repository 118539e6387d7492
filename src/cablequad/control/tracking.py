"""Following a payload reference: the bound path, the feed-forward table of the flat map, the feasibility check.

A reference is a payload path ``y(t)`` (:mod:`cablequad.model.paths`) bound to a chain of ``n`` links
(:class:`~cablequad.model.flatness.Reference`). Its feed-forward depends on time only, so it is computed once before
the run, at every time the law will be evaluated (the integrator's stage times ``k h / 2``, or the samples ``k /
rate`` of a zero-order hold), by the flat map (:func:`cablequad.model.flatness.flat_series`) on the disturbance-free
model, and packed into a table that compiled laws read with :func:`ref_node` and :func:`ref_value` (layout below).
Off those times (the adaptive ``dop853``), a node's Taylor polynomial is evaluated: the table then carries
:data:`EXTRA_ORDERS` more orders, so that the highest order used is still accurate to ``O((spacing / 2)^3)``.

The same pass checks the path: a link tension or the thrust that reaches zero (the pull ``t_i q_i`` passes through
zero and the direction flips), a link further from e3 than the controller's domain, or a thrust axis along the
heading is refused before the run with the quantity, the link and the time (:func:`feedforward_table`). Between two
nodes ``t_j``, ``t_j + spacing`` a vector ``r(t)`` (the pull, or ``f b3``) is bounded below by the linear Taylor
model of the nearer node less the second-order term: ``|r(t_j + s)| >= min_|s|<=spacing/2 |r_j + r'_j s| -
|r''_j| spacing^2 / 8`` (the third-order remainder neglected, ``O(spacing^3)``; the spacing is 0.5 ms at the
default step): a zero between nodes is seen, not only at them.

Table layout (floats, in a law's ``cp`` from offset ``o``): a header of :data:`REF_HEADER` floats
(``[spacing, nodes, stride, P, links]``), then one block of ``stride`` floats per node ``j`` (time ``j spacing``):
derivatives of orders ``0..P-1`` of the quadrotor's desired position ``x_d`` (3 each), of orders ``0..P-2`` of
the ideal thrust ``A = -f b3`` (eqn:A's sign: the force on the quadrotor), of orders ``0..P-4`` of ``f`` and of
``M``, then per link (when ``links = 1``) orders ``0..P-1`` of the first two columns ``u1, u2`` of the minimal
rotation taking e3 to ``q_d,i`` (6 each) and ``q_d,i`` itself (3). ``P = 4 + extra``.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numba import njit

from ..errors import ScenarioError
from ..model.flatness import FlatSeries, Reference, Taylor, flat_series
from ..model.params import Params
from ..schema import MEMORY_BUDGET, size_text

E3 = np.array([0.0, 0.0, 1.0])
EXTRA_ORDERS = 2  # orders beyond those used, where the law is evaluated between nodes (dop853)
CHUNK = 2048  # nodes per pass of the flat map (bounds its temporary memory)
REF_HEADER = 5
R_SPACING, R_NODES, R_STRIDE, R_ORDERS, R_LINKS = range(REF_HEADER)
# Slack detection: a tension below this fraction of the link's own weight counts as zero (the flat map divides by
# it; far below any tension a real cable carries, far above round-off).
TENSION_FLOOR = 1e-6


def nominal(params: Params) -> Params:
    """The model a controller blind to the disturbances designs its feed-forward on (``Delta_x = Delta_R = 0``, no
    drag, still air: the wind is not measured, ``docs/tracking.md``).

    Parameters
    ----------
    params : Params
        The plant's model.

    Returns
    -------
    Params
        The same model without ``force_disturbance``, ``moment_disturbance``, drag and wind.
    """
    return params.without_drag().with_(force_disturbance=np.zeros(3), moment_disturbance=np.zeros(3))


def _grid(duration: float, spacing: float) -> np.ndarray:
    return np.arange(int(round(duration / spacing)) + 1) * spacing


def _columns(q: Taylor) -> tuple[Taylor, Taylor]:
    """First two columns of the minimal rotation taking e3 to ``q`` (defined for ``q != -e3``).

    ``Q = I + hat(w) + hat(w)^2 / (1 + c)`` with ``w = e3 x q``, ``c = e3 . q``; since ``|w|^2 = 1 - c^2`` this is
    ``c I + hat(w) + w w^T / (1 + c)``, whose columns are ``Q e1 = (1 - q_x^2 s, -q_x q_y s, -q_x)`` and
    ``Q e2 = (-q_x q_y s, 1 - q_y^2 s, -q_y)`` with ``s = 1 / (1 + q_z)``: six scalar products of series.
    """
    qx, qy, qz = (Taylor(q.c[..., k:k + 1]) for k in range(3))
    s = (qz + 1.0).reciprocal()
    xy = qx * qy * s
    u1 = np.concatenate([(-(qx * qx * s) + 1.0).c, (-xy).c, (-qx).c], axis=-1)
    u2 = np.concatenate([(-xy).c, (-(qy * qy * s) + 1.0).c, (-qy).c], axis=-1)
    return Taylor(u1), Taylor(u2)


def _first_below(r: Taylor, floor, spacing: float, t: np.ndarray):
    """Index and time (of the bound's lowest point) of the first node where ``|r|`` may fall to ``floor`` within
    half a spacing (module docstring), or None. ``floor`` broadcasts against the nodes."""
    r0, r1 = r.value(0), r.value(1)
    r2 = r.value(2) if r.order >= 2 else np.zeros_like(r0)
    rate2 = np.sum(r1 * r1, axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(rate2 > 0, -np.sum(r0 * r1, axis=-1) / rate2, 0.0)
    s = np.clip(s, -spacing / 2, spacing / 2)
    low = np.linalg.norm(r0 + r1 * s[..., None], axis=-1) - np.linalg.norm(r2, axis=-1) * spacing ** 2 / 8
    bad = np.flatnonzero(~(low > floor))
    if bad.size == 0:
        return None
    j = int(bad[0])
    return j, float(t[j] + s[j])


def _check(fs: FlatSeries, params: Params, t: np.ndarray, spacing: float, heading: np.ndarray,
           max_link_angle: float | None) -> None:
    """Refuse the first infeasible node of one pass (module docstring); ``ScenarioError("reference", ...)``."""
    g = params.gravity
    found = []
    for i in range(params.n - 1, -1, -1):
        hit = _first_below(fs.pulls[i], TENSION_FLOOR * params.link_masses[i] * g, spacing, t)
        if hit is not None:
            found.append((hit[0], f"link {i + 1} tension reaches 0 at t = {hit[1]:.4g} s (cable would go slack)"))
    hit = _first_below(fs.thrust_vector, TENSION_FLOOR * params.M00 * g, spacing, t)
    if hit is not None:
        found.append((hit[0], f"thrust reaches 0 at t = {hit[1]:.4g} s (the rotors would have to pull down)"))
    if max_link_angle is not None:
        for i in range(params.n):
            angle = np.degrees(np.arccos(np.clip(fs.q[i].value(0)[:, 2], -1.0, 1.0)))
            bad = np.flatnonzero(~(angle < max_link_angle))
            if bad.size:
                j = int(bad[0])
                found.append((j, f"link {i + 1} reaches {angle[j]:.1f} deg from e3 at t = {t[j]:.4g} s, beyond "
                                    f"controller.max_link_angle = {max_link_angle:g} deg"))
    side = np.linalg.norm(np.cross(fs.b3.value(0), heading), axis=-1)
    bad = np.flatnonzero(~(side > 1e-6))  # sin of the angle between b3 and b1d; R_c needs it nonzero (eqn:b3c)
    if bad.size:
        j = int(bad[0])
        found.append((j, f"the thrust axis b3 turns parallel to reference.heading at t = {t[j]:.4g} s "
                            f"(the attitude R_c is undefined there)"))
    if found:  # the earliest node; at the same node the first found (slack links from the payload up, then thrust)
        raise ScenarioError("reference", min(found, key=lambda item: item[0])[1])


def feedforward_table(params: Params, reference: Reference, duration: float, spacing: float, *,
                      feedforward: bool = True, links: bool | None = None, extra: int = 0,
                      max_link_angle: float | None = None) -> np.ndarray:
    """The packed feed-forward of ``reference`` at the nodes ``j spacing`` of ``[0, duration]`` (module docstring).

    Parameters
    ----------
    params : Params
        The model the feed-forward is designed on (a blind controller's: :func:`nominal`).
    reference : Reference
        The payload path.
    duration : float
        Last time (s) the law is evaluated at.
    spacing : float
        Node spacing (s): every time the law is evaluated at is a multiple, or lies between nodes.
    feedforward : bool, optional
        True: the flat state and inputs (``x_d`` the flat quadrotor position, ``A`` the flat ``-f b3``). False: the
        baseline that knows only the payload's path, ``x_d = y - L e3`` (the point the length ``L`` of the cable
        above it), ``A = -M00 g e3``. ``f`` and ``M`` are the flat inputs either way.
    links : bool, optional
        Store the frames of the flat ``q_i`` (the links' references); default ``feedforward`` (without them the
        links are fed back toward e3).
    extra : int, optional
        Orders carried beyond those used, for evaluation between nodes.
    max_link_angle : float, optional
        The controller's link domain (deg from e3); the reference's links must stay inside it.

    Returns
    -------
    ndarray
        The table, header first.

    Raises
    ------
    ScenarioError
        ``reference``: where the path needs a slack link, a non-positive thrust, a link beyond ``max_link_angle``
        or a thrust axis along the heading (always checked, also when ``feedforward`` is false); or
        ``reference.function`` where a user's curve fails.
    """
    key = (_params_key(params), duration, spacing, feedforward, links, extra, max_link_angle)
    last = _LAST_TABLE.get("entry")
    if last is not None and last[0] is reference and last[1] == key:
        return last[2]
    table = _table(params, reference, duration, spacing, feedforward, links, extra, max_link_angle)
    table.flags.writeable = False
    _LAST_TABLE["entry"] = (reference, key, table)
    return table


# The last table made (a scenario's load-time check and its run make the same one): (reference, key, table).
_LAST_TABLE: dict = {}


def _params_key(params: Params) -> tuple:
    # the numeric fields; the wind is left out: the feed-forward's model (nominal) is in still air
    return tuple(np.asarray(getattr(params, f.name), dtype=float).tobytes() for f in dataclasses.fields(params)
                 if f.name != "wind")


def _table(params, reference, duration, spacing, feedforward, links, extra, max_link_angle) -> np.ndarray:
    n = params.n
    order = reference.orders(extra)
    P = 4 + max(0, order - (2 * n + 4))
    links = feedforward if links is None else links
    stride = 3 * P + 3 * (P - 1) + 4 * (P - 3) + (n * (6 * P + 3) if links else 0)
    rows = int(round(duration / spacing)) + 1
    if 8 * rows * stride > MEMORY_BUDGET:
        raise ScenarioError("simulation.step", f"the reference's feed-forward table of {rows:.3g} times "
                            f"({spacing!r} s apart for {duration!r} s) takes {size_text(8 * rows * stride)}; the "
                            f"limit is {size_text(MEMORY_BUDGET)} (raise step or shorten duration)")
    times = _grid(duration, spacing)
    out = np.empty(REF_HEADER + times.size * stride)
    out[:REF_HEADER] = [spacing, times.size, stride, P, 1.0 if links else 0.0]
    body = out[REF_HEADER:].reshape(times.size, stride)
    heading = reference.heading
    for a in range(0, times.size, CHUNK):
        t = times[a:a + CHUNK]
        fs = flat_series(params, reference.series(t, order), heading)
        _check(fs, params, t, spacing, heading, max_link_angle)
        if feedforward:
            parts = [fs.x.derivatives()[:P], -fs.thrust_vector.derivatives()[:P - 1]]
        else:
            y = fs.positions[-1].derivatives()[:P].copy()
            y[0] -= params.link_lengths.sum() * E3
            A = np.zeros((P - 1, t.size, 3))
            A[0] = -params.M00 * params.gravity * E3
            parts = [y, A]
        parts += [fs.thrust.derivatives()[:P - 3], fs.moment.derivatives()[:P - 3]]
        if links:
            for qi in fs.q:
                u1, u2 = _columns(qi)
                parts += [np.concatenate([u1.derivatives()[:P], u2.derivatives()[:P]], axis=-1), qi.c[:1]]
        body[a:a + t.size] = np.concatenate([np.moveaxis(p, 0, 1).reshape(t.size, -1) for p in parts], axis=1)
    return out


def desired_outputs(params: Params, reference: Reference, t, feedforward: bool = True) -> dict:
    """What a tracking run records of its reference at the sample times ``t``.

    Parameters
    ----------
    params : Params
        The model the feed-forward is designed on.
    reference : Reference
        The payload path.
    t : ndarray, shape (N,)
        Sample times (s).
    feedforward : bool, optional
        As in :func:`feedforward_table`: the flat quadrotor position, or the point ``L e3`` above the payload.

    Returns
    -------
    dict
        ``payload_desired`` (N, 3) and ``x_desired`` (N, 3) (m, inertial) and ``settle_time`` (s).
    """
    t = np.asarray(t, dtype=float)
    y = reference.payload(t)
    if feedforward:
        xd = np.concatenate([flat_series(params, reference.series(t[a:a + CHUNK], 2 * params.n + 4),
                                         reference.heading).x.value(0) for a in range(0, t.size, CHUNK)]
                            ) if t.size else np.zeros((0, 3))
    else:
        xd = y - params.link_lengths.sum() * E3
    return {"payload_desired": y, "x_desired": xd, "settle_time": reference.settle_time}


# ---- compiled access -----------------------------------------------------------------------------------------
@njit(inline="always")
def ref_node(cp, o, t):
    """The node block nearest ``t`` in the table at ``cp[o:]``: ``(offset of its block, t - node time)``, the offset
    zeroed within round-off of the node (so that on-grid evaluation reads the stored derivatives exactly)."""
    spacing = cp[o + R_SPACING]
    j = int(t / spacing + 0.5)
    last = int(cp[o + R_NODES]) - 1
    j = min(max(j, 0), last)
    dt = t - j * spacing
    if abs(dt) <= 1e-9 * spacing:
        dt = 0.0
    return o + REF_HEADER + j * int(cp[o + R_STRIDE]), dt


@njit(inline="always")
def ref_value(cp, at, P, width, comp, k, dt):
    """Derivative ``k`` at ``node + dt`` of component ``comp`` of a quantity stored from ``cp[at]`` as orders
    ``0..P-1`` of ``width`` components: ``sum_{m>=k} d_m dt^(m-k) / (m-k)!`` (Horner)."""
    if dt == 0.0 or k == P - 1:
        return cp[at + k * width + comp]
    s = cp[at + (P - 1) * width + comp]
    for m in range(P - 2, k - 1, -1):
        s = cp[at + m * width + comp] + s * dt / (m + 1 - k)
    return s


@njit(cache=True)
def ref_vec3(cp, at, P, width, first, k, dt):
    """Components ``first .. first + 2`` of derivative ``k`` (a tuple), see :func:`ref_value`."""
    return (ref_value(cp, at, P, width, first, k, dt), ref_value(cp, at, P, width, first + 1, k, dt),
            ref_value(cp, at, P, width, first + 2, k, dt))


@njit(inline="always")
def ref_offsets(cp, o):
    """Offsets inside a node block: ``(P, links, at_A, at_f, at_M, at_links, link_stride)``."""
    P = int(cp[o + R_ORDERS])
    at_A = 3 * P
    at_f = at_A + 3 * (P - 1)
    at_M = at_f + (P - 3)
    at_links = at_M + 3 * (P - 3)
    return P, cp[o + R_LINKS] > 0.5, at_A, at_f, at_M, at_links, 6 * P + 3
