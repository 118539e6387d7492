"""Reference paths of the payload (:mod:`cablequad.model.paths`): closed forms, exact derivatives checked by
quadrature, the waypoint curve's constraints, continuity, two-point closed form and optimality, the python kind's
contract and its one-line errors, and the schema's errors."""

from __future__ import annotations

from fractions import Fraction
from math import comb, factorial
from typing import Annotated, Union

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pydantic import Field

from cablequad.errors import ScenarioError
from cablequad.model.paths import (
    PATH_CONFIGS,
    WAYPOINT_ACCURACY,
    Circle,
    Curve,
    Lissajous,
    PythonPath,
    Waypoints,
    WaypointSpline,
)
from cablequad.schema import Table, validate
from cablequad.userobjects import load_object

E1, E2, E3 = np.eye(3)
LISSAJOUS = Lissajous(offset=(0.5, -0.2, 1.0), amplitude=(0.25, 0.2, 0.1), angular_frequency=(1.1, 1.7, 0.8),
                      phase=(0.3, -0.4, 1.0))
WAYPOINTS = Waypoints(points=((0.0, 0.0, 1.0), (1.0, 0.5, 1.2), (2.5, -0.5, 0.8), (3.0, 0.0, 1.0)),
                      times=(0.5, 1.5, 3.25, 4.0))


def gauss(f, a: float, b: float, points: int) -> np.ndarray:
    """Gauss-Legendre quadrature of ``f`` (vectorised over times, values (T, ...)) on [a, b]."""
    x, w = np.polynomial.legendre.leggauss(points)
    t = 0.5 * (b - a) * x + 0.5 * (a + b)
    return 0.5 * (b - a) * np.tensordot(w, f(t), axes=1)


# ---- closed forms -------------------------------------------------------------------------------------------------
def test_lissajous_derivatives_are_the_shifted_sines():
    t = np.linspace(-1.0, 7.0, 9)
    y = LISSAJOUS.curve(3)(t, 10)
    A, w, phi = (np.array(v) for v in (LISSAJOUS.amplitude, LISSAJOUS.angular_frequency, LISSAJOUS.phase))
    for k in range(11):
        expected = A * w ** k * np.sin(np.outer(t, w) + phi + k * np.pi / 2) + (np.array(LISSAJOUS.offset)
                                                                                  if k == 0 else 0.0)
        np.testing.assert_allclose(y[k], expected, rtol=0, atol=1e-13)  # the same formula, rounded alike


@pytest.mark.parametrize("normal", [(0.0, 0.0, 1.0), (0.3, -0.5, 0.8), (2.0, 0.0, 0.0), (0.0, 1.0, 1e-3)])
def test_circle_is_a_circle_in_its_plane_at_constant_speed_counter_clockwise_about_its_normal(normal):
    c = Circle(center=(1.0, -2.0, 0.5), radius=0.7, period=2.5, normal=normal, phase=0.4)
    t = np.linspace(0.0, 3.0, 31)
    y = c.curve(2)(t, 2)
    nhat = np.array(normal) / np.linalg.norm(normal)
    rel = y[0] - np.array(c.center)
    np.testing.assert_allclose(np.linalg.norm(rel, axis=1), 0.7, rtol=1e-14)  # round-off of cos^2 + sin^2
    np.testing.assert_allclose(rel @ nhat, 0.0, atol=1e-15)  # u, v orthogonal to n to round-off
    np.testing.assert_allclose(np.linalg.norm(y[1], axis=1), 2 * np.pi * 0.7 / 2.5, rtol=1e-14)
    np.testing.assert_allclose(np.cross(rel, y[1]) @ nhat, 0.7 * 2 * np.pi * 0.7 / 2.5, rtol=1e-14)  # CCW about n
    np.testing.assert_allclose(y[2], -(2 * np.pi / 2.5) ** 2 * rel, atol=1e-14)  # centripetal


def test_circle_starts_at_the_in_plane_direction_closest_to_e1_or_e2_when_normal_is_e1():
    horizontal = Circle(radius=2.0, period=1.0)
    np.testing.assert_allclose(horizontal.curve(1)(np.array([0.0, 0.25]), 0)[0], [2 * E1, 2 * E2], atol=1e-15)
    u, _ = Circle(radius=1.0, period=1.0, normal=(1.0, 0.0, 0.0)).axes()
    np.testing.assert_allclose(u, E2)
    tilted = np.array([1.0, 0.0, 1.0]) / np.sqrt(2)
    u, v = Circle(radius=1.0, period=1.0, normal=tuple(tilted)).axes()
    np.testing.assert_allclose(u, [1 / np.sqrt(2), 0.0, -1 / np.sqrt(2)], atol=1e-15)
    np.testing.assert_allclose(np.cross(u, v), tilted, atol=1e-15)


def _curves():
    n = 2
    return [("lissajous", LISSAJOUS.curve(n), 0.3, 4.1, 40),  # 40 Gauss points: exact to 1e-15 on trig
            ("circle", Circle(radius=0.5, period=1.3, normal=(0.2, 0.1, 1.0)).curve(n), -0.2, 1.9, 40),
            ("waypoints", WAYPOINTS.curve(n), 0.0, 4.5, 0)]


@pytest.mark.parametrize("name, curve, a, b, points", _curves(), ids=lambda v: v if isinstance(v, str) else "")
def test_each_derivative_integrates_to_the_difference_of_the_one_below(name, curve, a, b, points):
    """int_a^b y^(k+1) dt = y^(k)(b) - y^(k)(a), by Gauss-Legendre (exact on the spline's polynomial pieces)."""
    top = curve.max_order if curve.max_order is not None else 12
    ends = curve(np.array([a, b]), top)
    if points:
        pieces, count = [(a, b)], points
    else:  # split at the knots; r = 9 points integrate degree 2r - 1 = 17 exactly
        knots = np.concatenate([[a], WAYPOINTS.times, [b]])
        pieces, count = list(zip(knots[:-1], knots[1:])), 9
    for k in range(top):
        integral = sum(gauss(lambda t, k=k: curve(t, k + 1)[k + 1], lo, hi, count) for lo, hi in pieces)
        size = np.abs(curve(np.linspace(a, b, 200), k + 1)[k + 1]).max() * (b - a)
        np.testing.assert_allclose(integral, ends[k, 1] - ends[k, 0], rtol=0, atol=1e-12 * size)  # round-off


def test_curve_refuses_orders_beyond_what_it_gives_exactly_and_non_1d_times():
    curve = WAYPOINTS.curve(1)
    assert curve.max_order == 6
    with pytest.raises(ValueError, match="order"):
        curve(np.array([1.0]), 7)
    with pytest.raises(ValueError, match="shape"):
        curve(np.zeros((2, 2)), 1)
    assert isinstance(LISSAJOUS.curve(1), Curve) and LISSAJOUS.curve(1).max_order is None


# ---- waypoints --------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("n", range(1, 9))
def test_waypoints_interpolate_rest_to_order_2n_plus_4_and_are_constant_outside(n):
    curve = WAYPOINTS.curve(n)
    times, points = np.array(WAYPOINTS.times), np.array(WAYPOINTS.points)
    y = curve(times, 2 * n + 4)
    np.testing.assert_allclose(y[0], points, rtol=0, atol=1e-12)  # round-off bound of the evaluation
    size = np.abs(curve(np.linspace(times[0], times[-1], 101), 2 * n + 4)).max(axis=(1, 2))
    for end in (0, -1):
        np.testing.assert_array_less(np.abs(y[1:, end]).max(axis=1), 1e-12 * size[1:])  # at rest, to round-off
    outside = curve(np.array([-1.0, 0.0, 0.49, 4.01, 10.0]), 2 * n + 4)
    np.testing.assert_array_equal(outside[0], points[[0, 0, 0, -1, -1]])
    np.testing.assert_array_equal(outside[1:], 0.0)


@pytest.mark.parametrize("n", range(1, 9))
def test_waypoint_derivatives_0_to_2r_minus_2_are_continuous_at_interior_knots(n):
    r = 2 * n + 5
    spline = WAYPOINTS.spline(n)
    bound, _ = spline.accuracy(2 * r - 2)
    knots = np.array(WAYPOINTS.times[1:-1])
    left, right = spline.evaluate(knots, 2 * r - 1, "left"), spline.evaluate(knots, 2 * r - 1, "right")
    size = np.maximum(np.abs(left), np.abs(right)).max(axis=(1, 2))
    jump = np.abs(left - right).max(axis=(1, 2))
    # Each side errs by at most the round-off bound of its order: a larger jump is a real discontinuity.
    np.testing.assert_array_less(jump[:2 * r - 1], 2 * bound * size[:2 * r - 1] + 1e-300)
    assert np.all(jump[2 * r - 1] > 1e-3 * size[2 * r - 1])  # degree 2r-1 pieces: the top order does jump


def incomplete_beta_derivatives(r: int, s: Fraction, orders: int) -> list[Fraction]:
    """d^k/ds^k of the regularized incomplete beta I_s(r, r), k = 0..orders, exactly (monomial expansion)."""
    inv_beta = Fraction(factorial(2 * r - 1), factorial(r - 1) ** 2)
    # I_s = inv_beta * sum_j C(r-1, j) (-1)^j s^(r+j) / (r+j)
    coeffs = {r + j: inv_beta * comb(r - 1, j) * (-1) ** j / (r + j) for j in range(r)}
    out = []
    for _ in range(orders + 1):
        out.append(sum((c * s ** p for p, c in coeffs.items()), Fraction(0)))
        coeffs = {p - 1: c * p for p, c in coeffs.items() if p > 0}
    return out


@pytest.mark.parametrize("n", range(1, 9))
def test_two_waypoints_give_the_incomplete_beta_rest_to_rest_polynomial(n):
    r = 2 * n + 5
    p0, p1, t0, t1 = np.array([0.5, -1.0, 2.0]), np.array([3.0, 0.25, 1.0]), 1.25, 3.75
    spline = WaypointSpline([p0, p1], [t0, t1], r)
    t = np.array([1.25, 1.5, 2.0, 2.5, 3.0, 3.7, 3.75])
    got = spline.evaluate(t, r - 1, "left")
    h = Fraction(5, 2)
    expected = np.array([[float(dk / h ** k) for k, dk in enumerate(incomplete_beta_derivatives(
        r, (Fraction(x) - Fraction(t0)) / h, r - 1))] for x in t]).T  # (orders, T)
    expected = expected[:, :, None] * (p1 - p0) + np.concatenate([[p0], np.zeros((r - 1, 3))])[:, None, :]
    size = np.abs(expected).max(axis=(1, 2))
    bound, _ = spline.accuracy(r - 1)
    # The closed form is exact; the spline errs by its round-off bound (plus one rounding of the reference).
    np.testing.assert_array_less(np.abs(got - expected).max(axis=(1, 2)), (2 * bound + 1e-15) * size)


def piecewise_integral(f, breaks: np.ndarray) -> float:
    """int f dt over [breaks[0], breaks[-1]], Gauss-Legendre with 40 points on each piece between breaks (exact on
    polynomials of degree <= 79); ``f(t, side)`` evaluates a piece from its inside."""
    total = 0.0
    for lo, hi in zip(breaks[:-1], breaks[1:]):
        total += float(gauss(lambda t, lo=lo: f(t, "right" if np.all(t > lo) else "left"), lo, hi, 40).sum())
    return total


@settings(max_examples=12, deadline=None)
@given(steps=st.lists(st.integers(2, 8), min_size=2, max_size=4),
       coords=st.lists(st.integers(-8, 8), min_size=15, max_size=15),
       n=st.sampled_from([1, 2]), knot=st.integers(1, 3), before=st.floats(0.1, 0.9), after=st.floats(0.1, 0.9),
       eps=st.sampled_from([-0.5, -1e-3, 1e-3, 0.5]))
def test_a_bump_that_keeps_the_constraints_raises_the_energy(steps, coords, n, knot, before, after, eps):
    """Optimality: y + eps phi, phi a C^r bump on [a, b] around an interior waypoint time, zero there, has a larger
    int |y^(r)|^2 dt, and the first variation int y^(r) . phi^(r) dt vanishes (a bump inside one piece would prove
    nothing: there it vanishes for any polynomial of degree 2r-1; across a knot it needs the knot conditions)."""
    times = np.concatenate([[0.0], np.cumsum(np.array(steps) / 4)])
    points = np.array(coords[:3 * len(times)]).reshape(-1, 3) / 8
    spline = WaypointSpline(points, times, 2 * n + 5)
    r = spline.r
    k = min(knot, len(times) - 2)
    a = times[k] - before * (times[k] - times[k - 1])
    b = times[k] + after * (times[k + 1] - times[k])
    inside = [t for t in times if a < t < b]
    # Chebyshev form on [a, b] (well conditioned); roots of order r+1 at a, b make the bump C^r there.
    poly = np.polynomial.Chebyshev.fromroots([a] * (r + 1) + [b] * (r + 1) + inside, domain=[a, b])
    poly = poly / np.abs(poly(np.linspace(a, b, 50))).max()
    direction = np.array([0.6, -0.8, 0.3])

    def bump_r(t):  # phi^(r) (the bump is zero outside [a, b]), along a fixed direction
        return np.where((t > a) & (t < b), poly.deriv(r)(t), 0.0)[:, None] * direction

    breaks = np.unique(np.concatenate([times, [a, b]]))
    y_r = lambda t, side: spline.evaluate(t, r, side)[r]  # noqa: E731
    e0 = piecewise_integral(lambda t, side: np.sum(y_r(t, side) ** 2, axis=1), breaks)
    first = piecewise_integral(lambda t, side: np.sum(y_r(t, side) * bump_r(t), axis=1), breaks)
    second = piecewise_integral(lambda t, side: np.sum(bump_r(t) ** 2, axis=1), breaks)
    e_eps = piecewise_integral(lambda t, side: np.sum((y_r(t, side) + eps * bump_r(t)) ** 2, axis=1), breaks)
    assert e_eps > e0
    # The first variation vanishes: measured ~1e-15 of the Cauchy-Schwarz bound (round-off); a curve that is not
    # the minimiser gives ~1e-4 (test_first_variation_of_a_smoother_curve_does_not_vanish).
    assert abs(first) <= 1e-10 * np.sqrt(e0 * second)


def test_first_variation_of_a_smoother_curve_does_not_vanish():
    """The check above can fail: the r+2 minimiser meets the same constraints but does not minimise int |y^(r)|^2."""
    times, points = np.array([0.0, 0.5, 1.25, 2.0]), np.array([[0, 0, 0], [0.5, 0.25, -0.5], [1, 0, 0.125],
                                                                [0.25, 0.5, 0]])
    r, a, b = 7, 0.3, 0.9
    poly = np.polynomial.Chebyshev.fromroots([a] * (r + 1) + [b] * (r + 1) + [0.5], domain=[a, b])
    breaks = np.array([a, 0.5, b])
    ratios = []
    for order in (r, r + 2):
        spline = WaypointSpline(points, times, order)
        first = piecewise_integral(lambda t, side, s=spline: s.evaluate(t, r, side)[r][:, 0] * poly.deriv(r)(t),
                                   breaks)
        e0 = piecewise_integral(lambda t, side, s=spline: s.evaluate(t, r, side)[r][:, 0] ** 2, breaks)
        second = piecewise_integral(lambda t, side: poly.deriv(r)(t) ** 2, breaks)
        ratios.append(abs(first) / np.sqrt(e0 * second))
    assert ratios[0] <= 1e-10 < 1e-6 < ratios[1]


def test_waypoints_refuse_a_curve_they_cannot_evaluate_accurately():
    rng = np.random.default_rng(10)
    times = np.round(np.cumsum(rng.uniform(0.5, 2.0, 10)), 2)
    points = np.round(rng.normal(size=(10, 3)), 3)
    config = Waypoints(points=[tuple(p) for p in points], times=tuple(times))
    with pytest.raises(ScenarioError) as info:
        config.curve(10)
    assert str(info.value).startswith("reference.points: the smoothest curve through these 10 waypoints for "
                                      "n = 10 links (degree 49) cannot be evaluated accurately")
    assert config.spline(5).accuracy(14)[0] <= WAYPOINT_ACCURACY  # the same waypoints are fine for n = 5


# ---- the python kind ----------------------------------------------------------------------------------------------
GOOD = """
import numpy as np

def path(t):
    k = np.arange(ROWS)[:, None]
    return 0.3 * 1.5 ** k * np.sin(1.5 * t + k * np.pi / 2 + np.array([0.0, 1.0, 2.0]))
"""


def test_python_path_from_a_file_gives_the_functions_derivatives(tmp_path):
    (tmp_path / "my_path.py").write_text(GOOD.replace("ROWS", "9"))
    curve = PythonPath(function="my_path.py:path").curve(2, tmp_path)
    expected = Lissajous(amplitude=(0.3,) * 3, angular_frequency=(1.5,) * 3, phase=(0.0, 1.0, 2.0)).curve(2)
    t = np.linspace(0.0, 2.0, 5)
    assert curve.max_order == 8
    np.testing.assert_allclose(curve(t, 8), expected(t, 8), rtol=0, atol=1e-14)  # the same sines
    np.testing.assert_allclose(curve(t, 3), expected(t, 3), rtol=0, atol=1e-14)


def test_python_path_from_a_module(tmp_path, monkeypatch):
    (tmp_path / "pathpkg_for_test").mkdir()
    (tmp_path / "pathpkg_for_test" / "__init__.py").write_text("")
    (tmp_path / "pathpkg_for_test" / "figures.py").write_text(GOOD.replace("ROWS", "7"))
    monkeypatch.syspath_prepend(str(tmp_path))
    assert PythonPath(function="pathpkg_for_test.figures:path").curve(1)(np.array([0.5]), 6).shape == (7, 1, 3)


BAD = {
    "missing file": ("other.py:path", None, "file not found: "),
    "syntax error": ("bad.py:path", "def path(t:\n    return 1\n", "syntax error in "),
    "import error": ("bad.py:path", "import not_a_module_cablequad\n",
                     "failed: ModuleNotFoundError: No module named 'not_a_module_cablequad'"),
    "missing name": ("bad.py:paht", GOOD.replace("ROWS", "7"), "has no name 'paht'; did you mean 'path'?"),
    "not callable": ("bad.py:path", "path = 3\n", "bad.py:path is not callable (a int)"),
    "raises": ("bad.py:path", "def path(t):\n    raise RuntimeError('no path here')\n",
               "bad.py:path raised at t = 0.0: RuntimeError: no path here"),
    "wrong shape": ("bad.py:path", "import numpy as np\ndef path(t):\n    return np.zeros((5, 3))\n",
                    "returned shape (5, 3) at t = 0.0, expected (2n+5, 3) = (7, 3) for n = 1"),
    "not an array": ("bad.py:path", "def path(t):\n    return 'abc'\n", "returned str at t = 0.0"),
    "nan": ("bad.py:path", "import numpy as np\ndef path(t):\n    z = np.zeros((7, 3))\n    z[4, 1] = np.nan\n"
                           "    return z\n", "not finite at t = 0.0 (derivative order 4)"),
    "no module": ("no_such_module_cablequad.paths:path", None,
                  "cannot import module 'no_such_module_cablequad.paths': ModuleNotFoundError"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_python_path_problems_are_one_line_errors_on_reference_function(case, tmp_path):
    spec, text, message = BAD[case]
    if text is not None:
        (tmp_path / "bad.py").write_text(text)
    with pytest.raises(ScenarioError) as info:
        PythonPath(function=spec).curve(1, tmp_path)
    assert info.value.field == "reference.function"
    assert message in str(info.value) and "\n" not in str(info.value)


def test_python_path_errors_after_t0_name_the_time(tmp_path):
    (tmp_path / "late.py").write_text("import numpy as np\ndef path(t):\n    if t > 1:\n        raise ValueError('x')\n"
                                      "    return np.zeros((7, 3))\n")
    curve = PythonPath(function="late.py:path").curve(1, tmp_path)
    with pytest.raises(ScenarioError, match=r"^reference.function: late.py:path raised at t = 1.5: ValueError: x$"):
        curve(np.array([0.5, 1.5]), 2)


def test_load_object_loads_a_file_afresh_and_refuses_a_malformed_spec(tmp_path):
    (tmp_path / "obj.py").write_text("VALUE = 1\n")
    assert load_object("obj.py:VALUE", tmp_path, "controller.object") == 1
    (tmp_path / "obj.py").write_text("VALUE = 2\n")
    assert load_object(str(tmp_path / "obj.py") + ":VALUE", None, "controller.object") == 2  # absolute, re-read
    with pytest.raises(ScenarioError, match="^controller.object: expected 'file.py:name' or 'package.module:name'"):
        load_object("obj.py", tmp_path, "controller.object")


# ---- the schema ----------------------------------------------------------------------------------------------------
class Holder(Table):
    """A scenario-like root holding ``[reference]`` as the union the scenario uses."""

    reference: Annotated[Union[PATH_CONFIGS], Field(discriminator="kind")]  # type: ignore[valid-type]


def scenario_error(table: dict) -> str:
    with pytest.raises(ScenarioError) as info:
        validate(Holder, {"reference": table}, root="scenario")
    return str(info.value)


@pytest.mark.parametrize("table, message", [
    ({"kind": "waypoints", "points": [[0, 0, 0], [1, 0, 0], [2, 0, 0]], "times": [0.0, 1.5, 1.2]},
     "scenario.reference.times[2]: must be greater than times[1] = 1.5, got 1.2"),
    ({"kind": "waypoints", "points": [[0, 0, 0], [1, 0, 0]], "times": [0.0, 1.0, 2.0]},
     "scenario.reference.points: need the same count as times (3), got 2"),
    ({"kind": "waypoints", "points": [[0, 0, 0]], "times": [0.0]},
     "scenario.reference.points: need at least 2 points, got 1"),
    ({"kind": "waypoints", "points": [[0, 0, 0], [1, 0]], "times": [0.0, 1.0]},
     "scenario.reference.points[1]: must have exactly 3 entries, got 2"),
    ({"kind": "waypoints", "points": [[0, 0, 0], [1, 0, 0]], "times": [-1.0, 1.0]},
     "scenario.reference.times[0]: must be >= 0, got -1.0"),
    ({"kind": "circle", "radius": 0.0, "period": 1.0}, "scenario.reference.radius: must be > 0, got 0.0"),
    ({"kind": "circle", "radius": 1.0, "period": 1.0, "normal": [0, 0, 0]},
     "scenario.reference.normal: must be a nonzero vector (the normal of the circle's plane), got [0.0, 0.0, 0.0]"),
    ({"kind": "lissajous", "amplitude": [1, 1, 0]}, "scenario.reference.angular_frequency: missing required key"),
    ({"kind": "lissajous", "amplitude": [1, 1, 0], "angular_frequency": [1, 2, 0], "heading": [0, 0, 1]},
     "scenario.reference.heading: must not be parallel to e3"),
    ({"kind": "lissajous", "amplitude": [1, 1, 0], "angular_frequency": [1, 2, 0], "amplitudes": [1, 1, 1]},
     "scenario.reference.amplitudes: unknown key; did you mean 'amplitude'?"),
    ({"kind": "python", "function": "my_path.py"},
     "scenario.reference.function: expected 'file.py:name' or 'package.module:name', got 'my_path.py'"),
    ({"kind": "spiral"}, "scenario.reference.kind: unknown reference kind 'spiral'; known kinds: 'lissajous', "
                         "'circle', 'waypoints', 'python'"),
    ({"kind": "circle", "radius": 1.0, "period": 1.0, "settle_time": -1.0},
     "scenario.reference.settle_time: must be >= 0, got -1.0"),
])
def test_bad_reference_keys_give_one_line_errors(table, message):
    assert scenario_error(table).startswith(message)


def test_python_construction_reports_the_reference_root():
    with pytest.raises(ScenarioError, match=r"^reference.times\[1\]: must be greater than times\[0\] = 1.0, got 1.0$"):
        Waypoints(points=((0, 0, 0), (1, 0, 0)), times=(1.0, 1.0))
    assert Circle(radius=1.0, period=2.0).heading == (1.0, 0.0, 0.0) and Circle(radius=1, period=2).settle_time == 3
