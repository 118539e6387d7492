"""Reference paths of the payload: ``y(t) = x_n(t)`` (m, inertial frame, e3 down) with exact derivatives.

The flat map (:mod:`cablequad.model.flatness`) needs the payload's derivatives of orders ``0..2n+4``; every kind
here gives them by closed forms, never by finite differences, vectorised over times. A kind is a configuration
(the ``[reference]`` table, tagged by ``kind``); its :meth:`~PathConfig.curve` for ``n`` links is the
:class:`Curve` that evaluates the derivatives::

    curve = Lissajous(amplitude=(1.0, 0.5, 0.0), angular_frequency=(0.8, 1.6, 0.0)).curve(n=5)
    y = curve(np.linspace(0.0, 10.0, 1001), order=14)      # shape (15, 1001, 3): y, y', ..., y^(14)

Kinds (formulas and the waypoints derivation: ``docs/reference-paths.md``):

- ``lissajous``: per axis ``offset + amplitude sin(angular_frequency t + phase)``;
- ``circle``: a circle of ``radius`` about ``center`` in the plane normal to ``normal``, one turn per ``period``;
- ``waypoints``: the rest-to-rest curve through ``points`` at ``times`` minimising ``int |y^(r)|^2 dt``,
  ``r = 2n+5`` (:class:`WaypointSpline`);
- ``python``: a user's function ``name(t) -> (2n+5, 3)`` array of derivatives (``function = "file.py:name"``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from fractions import Fraction
from pathlib import Path
from typing import Annotated, ClassVar, Literal

import numpy as np
from pydantic import AfterValidator, model_validator

from ..errors import ScenarioError
from ..schema import Config, Heading, NonNegative, Note, Number, Positive, Vec3, fail, setting
from ..userobjects import load_object, split_spec

# Relative accuracy a waypoint curve must reach in each derivative it gives (orders 0..2n+4), judged by the
# rigorous bound of its evaluation's round-off: a millionth of each derivative's size keeps the flat map's inputs
# accurate far below the tracking targets (1 cm) and the integrator's own error, yet accepts every well-posed case
# measured in docs/reference-paths.md.
WAYPOINT_ACCURACY = 1e-6
# Sample times per segment at which a waypoint curve's derivatives are sized for the accuracy check.
_SIZING_SAMPLES = 16


class Curve:
    """A payload path ``y(t)`` with its exact derivatives, as :meth:`PathConfig.curve` returns it.

    Parameters
    ----------
    derivatives : callable
        ``derivatives(t, order)`` with ``t`` an array of shape (T,) in s, returning an array of shape
        (order + 1, T, 3): ``y, y', ..., y^(order)`` (m, m/s, ..., inertial frame, e3 down).
    max_order : int or None
        The highest derivative order given exactly; None: any order.

    Attributes
    ----------
    max_order : int or None
        As given.
    """

    def __init__(self, derivatives: Callable[[np.ndarray, int], np.ndarray], max_order: int | None):
        self._derivatives = derivatives
        self.max_order = max_order

    def __call__(self, t, order: int) -> np.ndarray:
        """``y`` and its derivatives of orders ``0..order`` at the times ``t``.

        Parameters
        ----------
        t : array_like, shape (T,)
            Times, s.
        order : int
            The highest derivative order wanted, ``0 <= order <= max_order``.

        Returns
        -------
        ndarray, shape (order + 1, T, 3)
            ``out[k, j] = y^(k)(t[j])`` (m/s^k).

        Raises
        ------
        ValueError
            If ``t`` is not one-dimensional or ``order`` is out of range.
        """
        times = np.asarray(t, dtype=float)
        if times.ndim != 1:
            raise ValueError(f"t: expected times of shape (T,), got shape {times.shape}")
        if not (isinstance(order, (int, np.integer)) and 0 <= order
                and (self.max_order is None or order <= self.max_order)):
            raise ValueError(f"order: expected an integer in 0..{self.max_order}, got {order!r}")
        return self._derivatives(times, int(order))


def _nonzero(v: tuple) -> tuple:
    if math.sqrt(sum(c * c for c in v)) < 1e-9:
        raise fail(f"must be a nonzero vector (the normal of the circle's plane), got {list(v)!r}")
    return v


def _function_spec(spec: str) -> str:
    try:
        split_spec(spec)
    except ValueError as exc:
        raise fail(str(exc)) from None
    return spec


Normal = Annotated[Vec3, AfterValidator(_nonzero), Note("3 numbers, not all zero")]
Points = Annotated[tuple[Vec3, ...], Note("array of [x, y, z] points")]
Times = Annotated[tuple[NonNegative, ...], Note("array of numbers >= 0, increasing")]
FunctionSpec = Annotated[str, AfterValidator(_function_spec), Note('"file.py:name" or "package.module:name"')]


class PathConfig(Config):
    """The keys every ``[reference]`` kind has: the heading and the start of the steady-state metrics.

    A kind adds its own keys and ``kind = "<name>"``; its :meth:`curve` gives the payload path for ``n`` links.
    """

    error_root: ClassVar[str] = "reference"

    heading: Heading = setting((1.0, 0.0, 0.0), doc="b1d, the constant desired direction of the first body axis "
                               "(R_c of Sec. 4)")
    settle_time: NonNegative = setting(3.0, unit="s", doc="tracking metrics are also reported over "
                                       "t >= settle_time")

    def curve(self, n: int, base_dir: Path | None = None) -> Curve:
        """The payload path with its derivatives of the orders the flat map needs for ``n`` links (``2n+4``).

        Parameters
        ----------
        n : int
            Number of links, ``n >= 1``.
        base_dir : pathlib.Path or None, optional
            The scenario file's folder (a ``python`` path's file is found relative to it); None: the working
            directory.

        Returns
        -------
        Curve
            The path; its ``max_order`` is at least ``2n+4``.

        Raises
        ------
        NotImplementedError
            On the base class, which is no kind.
        """
        raise NotImplementedError(f"{type(self).__name__} is not a reference kind")


def _links(n: int) -> int:
    """``n`` checked to be a number of links (a programming error otherwise, not a user's)."""
    if not (isinstance(n, (int, np.integer)) and n >= 1):
        raise ValueError(f"n: expected a number of links >= 1, got {n!r}")
    return int(n)


def _harmonic(t: np.ndarray, order: int, amplitude: np.ndarray | float, omega: np.ndarray,
              phase: np.ndarray) -> np.ndarray:
    """``amplitude omega^k sin(omega t + phase + k pi/2)`` for ``k = 0..order``: shape (order+1, T, *)."""
    k = np.arange(order + 1).reshape(-1, 1, 1)
    return amplitude * omega ** k * np.sin(omega * t.reshape(1, -1, 1) + phase + k * (np.pi / 2))


class Lissajous(PathConfig):
    """``[reference]`` with ``kind = "lissajous"``: a sine per axis about ``offset``.

    Per axis ``j``, ``y_j(t) = offset_j + amplitude_j sin(angular_frequency_j t + phase_j)``; its ``k``-th
    derivative is ``amplitude_j angular_frequency_j^k sin(angular_frequency_j t + phase_j + k pi/2)``, exact for
    every order. An axis with zero amplitude or frequency stays at its offset.
    """

    kind: Literal["lissajous"] = setting("lissajous", doc="the reference path", title="reference kind")
    offset: Vec3 = setting((0.0, 0.0, 0.0), unit="m", doc="centre of the figure, inertial frame (e3 down)")
    amplitude: Vec3 = setting(unit="m", doc="amplitude per axis")
    angular_frequency: Vec3 = setting(unit="rad/s", doc="angular frequency per axis")
    phase: Vec3 = setting((0.0, 0.0, 0.0), unit="rad", doc="phase per axis at t = 0")

    def curve(self, n: int, base_dir: Path | None = None) -> Curve:
        """The Lissajous figure, exact to any order.

        Parameters
        ----------
        n : int
            Number of links (any order is exact, so only checked).
        base_dir : pathlib.Path or None, optional
            Not used.

        Returns
        -------
        Curve
            ``max_order`` None.
        """
        _links(n)
        offset, amp, omega, phase = (np.array(v) for v in (self.offset, self.amplitude, self.angular_frequency,
                                                           self.phase))

        def derivatives(t: np.ndarray, order: int) -> np.ndarray:
            out = _harmonic(t, order, amp, omega, phase)
            out[0] += offset
            return out

        return Curve(derivatives, None)


class Circle(PathConfig):
    """``[reference]`` with ``kind = "circle"``: a circle at constant speed in the plane normal to ``normal``.

    ``y(t) = center + radius (cos th u + sin th v)`` with ``th = 2 pi t / period + phase``, where ``u`` is the
    unit vector of the circle's plane closest to e1 (to e2 when ``normal`` is along e1, i.e. when e1 has less than
    1e-6 of its length in the plane) and ``v = nhat x u`` with ``nhat = normal / |normal|``: the motion is
    counter-clockwise about ``normal`` by the right-hand rule. With the default ``normal = e3`` (down) the circle is
    horizontal and runs from e1 toward e2 (clockwise seen from above). The ``k``-th derivative is
    ``radius w^k (cos(th + k pi/2) u + sin(th + k pi/2) v)``, ``w = 2 pi / period``.
    """

    kind: Literal["circle"] = setting("circle", doc="the reference path", title="reference kind")
    center: Vec3 = setting((0.0, 0.0, 0.0), unit="m", doc="centre, inertial frame (e3 down)")
    radius: Positive = setting(unit="m", doc="radius")
    period: Positive = setting(unit="s", doc="time of one turn")
    normal: Normal = setting((0.0, 0.0, 1.0), doc="normal of the circle's plane; the motion is counter-clockwise "
                             "about it (right-hand rule)")
    phase: Number = setting(0.0, unit="rad", doc="angle at t = 0 from u, the in-plane direction closest to e1")

    def axes(self) -> tuple[np.ndarray, np.ndarray]:
        """The circle's in-plane unit vectors ``u`` (angle 0) and ``v = nhat x u`` (angle pi/2).

        Returns
        -------
        tuple of ndarray, shape (3,)
            ``(u, v)``.
        """
        nhat = np.array(self.normal) / np.linalg.norm(self.normal)
        u = np.eye(3)[0] - nhat[0] * nhat
        if np.linalg.norm(u) < 1e-6:
            u = np.eye(3)[1] - nhat[1] * nhat
        u /= np.linalg.norm(u)
        return u, np.cross(nhat, u)

    def curve(self, n: int, base_dir: Path | None = None) -> Curve:
        """The circle: its closed form in the plane's axes (:meth:`axes`), exact for every derivative order.

        Parameters
        ----------
        n : int
            Number of links, checked to be >= 1 (the closed form serves any ``2n+4``).
        base_dir : pathlib.Path or None, optional
            Ignored: the circle needs no file.

        Returns
        -------
        Curve
            With ``max_order = None`` (any order).
        """
        _links(n)
        u, v = self.axes()
        omega = np.full(2, 2.0 * np.pi / self.period)
        phase = self.phase + np.array([np.pi / 2, 0.0])  # cos th = sin(th + pi/2)
        center = np.array(self.center)

        def derivatives(t: np.ndarray, order: int) -> np.ndarray:
            cs = _harmonic(t, order, self.radius, omega, phase)  # (order+1, T, 2): radius w^k (cos, sin)
            out = cs[..., :1] * u + cs[..., 1:] * v
            out[0] += center
            return out

        return Curve(derivatives, None)


class Waypoints(PathConfig):
    """``[reference]`` with ``kind = "waypoints"``: the smoothest rest-to-rest curve through the waypoints.

    For ``n`` links, with ``r = 2n+5``: the curve passes through ``points[k]`` at ``times[k]``, is at rest to
    order ``2n+4`` at ``times[0]`` and ``times[-1]`` (constant before and after) and minimises
    ``int |y^(r)|^2 dt`` under those constraints; it is a spline of degree ``2r-1 = 4n+9`` with simple knots at
    the interior times (:class:`WaypointSpline`, ``docs/reference-paths.md``).
    """

    kind: Literal["waypoints"] = setting("waypoints", doc="the reference path", title="reference kind")
    points: Points = setting(unit="m", doc="the waypoints, inertial frame (e3 down); at least 2")
    times: Times = setting(unit="s", doc="when each waypoint is passed, strictly increasing, first >= 0")

    @model_validator(mode="after")
    def _points_fit_times(self) -> Waypoints:
        if len(self.points) < 2:
            raise fail(f"need at least 2 points, got {len(self.points)}", at=("points",))
        if len(self.points) != len(self.times):
            raise fail(f"need the same count as times ({len(self.times)}), got {len(self.points)}", at=("points",))
        for k in range(1, len(self.times)):
            if not self.times[k] > self.times[k - 1]:
                raise fail(f"must be greater than times[{k - 1}] = {self.times[k - 1]!r}, got {self.times[k]!r}",
                           at=("times", k))
        return self

    def spline(self, n: int) -> WaypointSpline:
        """The minimising spline for ``n`` links, checked to be evaluated accurately.

        Parameters
        ----------
        n : int
            Number of links; the spline minimises ``int |y^(2n+5)|^2 dt``.

        Returns
        -------
        WaypointSpline
            The spline.

        Raises
        ------
        ScenarioError
            ``reference.points: ...`` when round-off in evaluating the curve's derivatives of orders ``0..2n+4``
            may exceed :data:`WAYPOINT_ACCURACY` of their size (too many waypoints, or durations too unequal, for
            this ``n``).
        """
        r = 2 * _links(n) + 5
        spline = WaypointSpline(self.points, self.times, r)
        error, order = spline.accuracy(r - 1)
        if not error <= WAYPOINT_ACCURACY:
            raise ScenarioError(f"{self.error_root}.points",
                                f"the smoothest curve through these {len(self.times)} waypoints for n = {n} links "
                                f"(degree {2 * r - 1}) cannot be evaluated accurately: round-off may reach "
                                f"{error:.1e} of derivative {order} (limit {WAYPOINT_ACCURACY:.0e}); use fewer "
                                "waypoints or more even durations")
        return spline

    def curve(self, n: int, base_dir: Path | None = None) -> Curve:
        """The rest-to-rest curve for ``n`` links, exact to order ``2n+4`` everywhere (constant outside).

        Parameters
        ----------
        n : int
            Number of links.
        base_dir : pathlib.Path or None, optional
            Not used.

        Returns
        -------
        Curve
            ``max_order = 2n+4`` (the curve is ``C^(2n+4)`` at the end points, ``C^(4n+8)`` inside).

        Raises
        ------
        ScenarioError
            As :meth:`spline`.
        """
        spline = self.spline(n)
        return Curve(spline.evaluate, spline.r - 1)


class WaypointSpline:
    """The minimiser of ``int |y^(r)|^2 dt`` through waypoints, at rest to order ``r-1`` at both ends.

    A spline of degree ``d = 2r-1`` in the B-spline basis on the knots ``times[0]`` (``d+1`` times), the interior
    times (once each) and ``times[-1]`` (``d+1`` times). Rest at the ends makes the first and the last ``r``
    coefficients equal to the end points; the ``K-2`` others solve the interpolation at the interior times. The
    solve and the coefficients of every derivative (de Boor's difference recursion) are done in exact rational
    arithmetic from the inputs' decimal values and rounded once; evaluation is the Cox-de Boor recursion (positive
    weights), so round-off is bounded by :meth:`accuracy`.

    Parameters
    ----------
    points : array_like, shape (K, 3)
        Waypoints, m, ``K >= 2``.
    times : array_like, shape (K,)
        Strictly increasing times, s.
    r : int
        The order of the derivative whose square is minimised, ``r >= 1``.

    Attributes
    ----------
    r : int
        As given.
    points : ndarray, shape (K, 3)
        The waypoints, m.
    degree : int
        ``2r - 1``.
    knots : ndarray
        The knot vector, s.
    coefficients : list of ndarray
        ``coefficients[m]``: the B-spline coefficients of ``y^(m)`` (degree ``d - m``), shape ``(K + 2r - 2 - m,
        3)``, for ``m = 0..d``.
    """

    def __init__(self, points, times, r: int):
        self.r = int(r)
        d = self.degree = 2 * self.r - 1
        exact_t = [Fraction(repr(float(x))) for x in times]  # the decimal the user wrote
        P = [[Fraction(repr(float(c))) for c in p] for p in points]
        T = [exact_t[0]] * (d + 1) + exact_t[1:-1] + [exact_t[-1]] * (d + 1)
        c: list = [P[0]] * self.r + _interior_coefficients(T, exact_t, P, self.r) + [P[-1]] * self.r
        self.knots = np.array([float(x) for x in T])
        self.coefficients = []
        for m in range(d + 1):
            self.coefficients.append(np.array([[float(x) for x in row] for row in c]))
            c = _derivative_coefficients(c, T, d, m)
        self.points = np.array([[float(x) for x in p] for p in P])
        self._range = (float(exact_t[0]), float(exact_t[-1]))

    def evaluate(self, t, order: int, side: Literal["right", "left"] = "right") -> np.ndarray:
        """``y`` and its derivatives of orders ``0..order`` at the times ``t``.

        Parameters
        ----------
        t : array_like, shape (T,)
            Times, s. Before ``times[0]`` and after ``times[-1]`` the curve is constant.
        order : int
            Highest order, ``0 <= order <= 2r - 1`` (orders above ``2r-2`` jump at the interior times, orders
            above ``r-1`` at the end times).
        side : {"right", "left"}, optional
            At a knot, the limit from the right (the later piece) or from the left.

        Returns
        -------
        ndarray, shape (order + 1, T, 3)
            ``out[k, j] = y^(k)(t[j])``.

        Raises
        ------
        ValueError
            If ``order`` or ``side`` is out of range.
        """
        d = self.degree
        if not 0 <= order <= d or side not in ("right", "left"):
            raise ValueError(f"order must be in 0..{d} and side 'right' or 'left', got {order!r}, {side!r}")
        t = np.asarray(t, dtype=float).reshape(-1)
        start, end = self._range
        before = (t < start) | ((t == start) & (side == "left"))
        after = (t > end) | ((t == end) & (side == "right"))
        inside = ~(before | after)
        out = np.zeros((order + 1, t.size, 3))
        out[0, before] = self.points[0]
        out[0, after] = self.points[-1]
        ti = t[inside]
        span = np.searchsorted(self.knots, ti, side=side) - 1
        span = np.clip(span, d, len(self.knots) - d - 2)
        basis = _basis(self.knots, span, ti, d)
        for m in range(order + 1):
            p = d - m  # y^(m) = sum_i c^(m)_i N_{i+m, p}: the nonzero ones are i = span-d .. span-m
            rows = span[:, None] - d + np.arange(p + 1)
            out[m, inside] = np.einsum("tj,tjc->tc", np.stack(basis[p], axis=1), self.coefficients[m][rows])
        return out

    def accuracy(self, order: int) -> tuple[float, int]:
        """Bound on the round-off of :meth:`evaluate`, relative to each derivative's size, for orders ``0..order``.

        A B-spline sum with nonnegative weights of sum 1 errs by at most about ``(d + 2) u max_j |c^(m)_j|``
        (``u`` the unit round-off). The size of ``y^(m)``, ``m >= 1``, is its largest magnitude on the knots and
        ``_SIZING_SAMPLES`` points per segment; the size of ``y`` itself is the waypoints' extent (their largest
        coordinate difference; their largest coordinate when they coincide), so that a curve which swings far
        beyond its waypoints (large ``r``, many uneven segments) is judged against the waypoints it must hit. An
        order whose size is zero is exact (its coefficients are).

        Parameters
        ----------
        order : int
            Highest order checked.

        Returns
        -------
        tuple
            ``(bound, order)``: the largest relative bound (float) and the order (int) where it occurs.
        """
        grid = np.unique(np.concatenate([np.linspace(a, b, _SIZING_SAMPLES + 1) for a, b in
                                         zip(self.knots[self.degree:-self.degree - 1],
                                             self.knots[self.degree + 1:-self.degree])]))
        sizes = np.maximum(np.abs(self.evaluate(grid, order, "left")).max(axis=(1, 2)),
                           np.abs(self.evaluate(grid, order, "right")).max(axis=(1, 2)))
        extent = np.ptp(self.points, axis=0).max()
        sizes[0] = extent if extent > 0 else np.abs(self.points).max()
        unit = np.finfo(float).eps / 2
        bounds = [(self.degree + 2) * unit * np.abs(self.coefficients[m]).max() / sizes[m] if sizes[m] > 0 else 0.0
                  for m in range(order + 1)]
        worst = int(np.argmax(bounds))
        return float(bounds[worst]), worst


def _basis(T, k, t, d: int) -> list[list]:
    """The Cox-de Boor triangle: ``N[p][j] = N_{k-p+j, p}(t)`` for ``p = 0..d`` (NURBS book, A2.2).

    Works on Fractions (``T`` a list, ``k`` an int) and on arrays (``k`` and ``t`` arrays of equal shape), with
    ``T[k] < T[k+1]`` (the denominators are then positive).
    """
    N = [[t * 0 + 1]]
    for p in range(1, d + 1):
        left = [t - T[k + 1 - j] for j in range(1, p + 1)]
        right = [T[k + j] - t for j in range(1, p + 1)]
        row, saved = [], t * 0
        for i, value in enumerate(N[-1]):
            temp = value / (right[i] + left[p - 1 - i])
            row.append(saved + right[i] * temp)
            saved = left[p - 1 - i] * temp
        N.append(row + [saved])
    return N


def _derivative_coefficients(c: list, T: list, d: int, m: int) -> list:
    """De Boor's recursion from the coefficients of ``y^(m)`` to those of ``y^(m+1)``:
    ``c^(m+1)_i = (d - m) (c^(m)_{i+1} - c^(m)_i) / (T[i+d+1] - T[i+m+1])`` (0 where the span is empty)."""
    out = []
    for i in range(len(c) - 1):
        span = T[i + d + 1] - T[i + m + 1]
        out.append([(d - m) * (b - a) / span for a, b in zip(c[i], c[i + 1])] if span else [Fraction(0)] * 3)
    return out


def _interior_coefficients(T: list, times: list, P: list, r: int) -> list:
    """The ``K-2`` middle B-spline coefficients: interpolation at the interior times, solved exactly."""
    d, K = 2 * r - 1, len(times)
    A, B = [], []
    for i in range(1, K - 1):
        k = d + i  # T[k] = times[i] < T[k+1]
        row, rhs = [Fraction(0)] * (K - 2), list(P[i])
        for j, value in enumerate(_basis(T, k, times[i], d)[d], start=k - d):
            if r <= j < r + K - 2:
                row[j - r] += value
            else:
                end = P[0] if j < r else P[-1]
                rhs = [b - value * e for b, e in zip(rhs, end)]
        A.append(row)
        B.append(rhs)
    return _solve_exact(A, B)


def _solve_exact(A: list, B: list) -> list:
    """``A X = B`` in Fractions by Gaussian elimination (``A`` nonsingular: Schoenberg-Whitney)."""
    n = len(A)
    for col in range(n):
        pivot = next(i for i in range(col, n) if A[i][col] != 0)
        A[col], A[pivot], B[col], B[pivot] = A[pivot], A[col], B[pivot], B[col]
        for i in range(col + 1, n):
            f = A[i][col] / A[col][col]
            if f:
                A[i] = [a - f * b for a, b in zip(A[i], A[col])]
                B[i] = [a - f * b for a, b in zip(B[i], B[col])]
    X: list = [None] * n
    for i in reversed(range(n)):
        s = B[i]
        for j in range(i + 1, n):
            s = [a - A[i][j] * x for a, x in zip(s, X[j])]
        X[i] = [a / A[i][i] for a in s]
    return X


class PythonPath(PathConfig):
    """``[reference]`` with ``kind = "python"``: a function of the user's gives the derivatives.

    ``function = "file.py:name"`` (the file relative to the scenario's folder) or ``"package.module:name"``;
    ``name(t)`` takes the time ``t`` (float, s) and returns an array of shape ``(2n+5, 3)``: ``y, y', ...,
    y^(2n+4)`` at ``t`` (m, inertial frame, e3 down). It is called once per time.
    """

    kind: Literal["python"] = setting("python", doc="the reference path", title="reference kind")
    function: FunctionSpec = setting(doc="the function: 'file.py:name' (relative to the scenario's folder) or "
                                     "'package.module:name'")

    def curve(self, n: int, base_dir: Path | None = None) -> Curve:
        """The user's path: the function loaded and checked at ``t = 0``.

        Parameters
        ----------
        n : int
            Number of links; the function must return ``2n+5`` rows.
        base_dir : pathlib.Path or None, optional
            The scenario file's folder; None: the working directory.

        Returns
        -------
        Curve
            ``max_order = 2n+4``; evaluating it raises the same one-line errors at a later time.

        Raises
        ------
        ScenarioError
            ``reference.function: ...`` when the function cannot be loaded (see
            :func:`cablequad.userobjects.load_object`), is not callable, or at ``t = 0`` raises, returns the wrong
            shape or a value that is not finite.
        """
        rows = 2 * _links(n) + 5
        field = f"{self.error_root}.function"
        func = load_object(self.function, base_dir, field)
        if not callable(func):
            raise ScenarioError(field, f"{self.function} is not callable (a {type(func).__name__})")

        def at(t: float) -> np.ndarray:
            try:
                value = func(t)
            except Exception as exc:  # noqa: BLE001  (the user's code: reported in one line)
                raise ScenarioError(field, f"{self.function} raised at t = {t!r}: {type(exc).__name__}: {exc}"
                                    ) from None
            try:
                out = np.asarray(value, dtype=float)
            except (TypeError, ValueError):
                raise ScenarioError(field, f"{self.function} returned {type(value).__name__} at t = {t!r}, "
                                           f"expected an array of shape ({rows}, 3)") from None
            if out.shape != (rows, 3):
                raise ScenarioError(field, f"{self.function} returned shape {out.shape} at t = {t!r}, expected "
                                           f"(2n+5, 3) = ({rows}, 3) for n = {n}")
            if not np.all(np.isfinite(out)):
                order = int(np.argwhere(~np.isfinite(out))[0, 0])
                raise ScenarioError(field, f"{self.function} returned a value that is not finite at t = {t!r} "
                                           f"(derivative order {order})")
            return out

        at(0.0)

        def derivatives(t: np.ndarray, order: int) -> np.ndarray:
            values = np.stack([at(float(s)) for s in t], axis=1) if t.size else np.zeros((rows, 0, 3))
            return values[:order + 1]

        return Curve(derivatives, rows - 1)


#: The reference kinds, for the scenario's ``[reference]`` union (discriminated by ``kind``).
PATH_CONFIGS: tuple[type[PathConfig], ...] = (Lissajous, Circle, Waypoints, PythonPath)
