"""Outputs of a run that tracks a payload reference: npz arrays, summary metrics, figures and the viewer.

The lead's tracking runs put ``payload_desired`` (N, 3), ``x_desired`` ((3,) or (N, 3)) and ``settle_time`` into
``Trajectory.extra``; here such runs are built from a closed-loop run with a payload path of our own.
"""

import dataclasses
import json
import re

import numpy as np
import pytest
import scipy.io

from cablequad import cli
from cablequad.analysis import metrics
from cablequad.control import Geometric
from cablequad.model.state import State
from cablequad.simulation import loop
from cablequad.simulation.io import ARRAY_FIELDS, write_trajectory
from cablequad.simulation.loop import run
from cablequad.simulation.trajectory import Trajectory
from cablequad.viz.viewer import viewer_html, write_viewer
from conftest import curved_cable, paper_params
from helpers import cablequad, read_json
from test_cli import BASE

E3 = np.array([0.0, 0.0, 1.0])
SETTLE = 0.5  # s


def _reference(t):
    """A horizontal circle of radius 0.2 m at 2 rad/s through the origin's payload point (0, 0, 0.5) m."""
    return np.stack([0.2 * np.sin(2 * t), 0.2 * (1 - np.cos(2 * t)), np.full_like(t, 0.5)], axis=1)


def _with_tracking(traj, settle=SETTLE):
    yd = _reference(traj.t)
    extra = {"payload_desired": yd, "x_desired": yd - 0.5 * E3}
    if settle is not None:
        extra["settle_time"] = settle
    return dataclasses.replace(traj, extra=extra)


@pytest.fixture(scope="module")
def base():
    p = paper_params()
    s0 = State(x=[0.1, -0.1, 0.0], v=[0, 0, 0], R=np.eye(3), Omega=[0, 0, 0], q=curved_cable(5, 0.2, 0.6),
               omega=np.zeros((5, 3)))
    return run(p, s0, Geometric(), duration=1.0, step=1e-3, output_interval=1e-2)


@pytest.fixture(scope="module")
def tracked(base):
    return _with_tracking(base)


@pytest.fixture(scope="module")
def tracked_npz(tracked, tmp_path_factory):
    path = tmp_path_factory.mktemp("tracked") / "trajectory.npz"
    tracked.save_npz(path)
    return path


# ------------------------------------------------------------------------------------------------ trajectory files

def test_npz_has_payload_tension_and_the_tracking_extras_and_loads_them_back(tracked, tracked_npz):
    N, n = len(tracked), tracked.n
    with np.load(tracked_npz) as d:
        assert d["payload"].shape == (N, 3) and d["tension"].shape == (N, n)
        np.testing.assert_array_equal(d["payload"], tracked.payload)
        np.testing.assert_array_equal(d["tension"], tracked.tension)
        np.testing.assert_array_equal(d["payload_desired"], tracked.extra["payload_desired"])
        np.testing.assert_array_equal(d["x_desired"], tracked.extra["x_desired"])
        assert float(d["settle_time"]) == SETTLE
    loaded = Trajectory.load_npz(tracked_npz)
    assert set(loaded.extra) == {"payload_desired", "x_desired", "settle_time"}
    assert isinstance(loaded.extra["settle_time"], float) and loaded.extra["settle_time"] == SETTLE
    np.testing.assert_array_equal(loaded.extra["payload_desired"], tracked.extra["payload_desired"])
    np.testing.assert_array_equal(loaded.extra["x_desired"], tracked.extra["x_desired"])
    np.testing.assert_array_equal(loaded.tension, tracked.tension)  # recomputed from the same samples
    assert np.all(tracked.tension > 0)  # this run keeps every rod taut


def test_a_constant_set_point_is_kept_as_it_was(base, tmp_path):
    path = tmp_path / "t.npz"
    base.save_npz(path)
    loaded = Trajectory.load_npz(path)
    assert set(loaded.extra) == {"x_desired"}
    np.testing.assert_array_equal(loaded.extra["x_desired"], base.extra["x_desired"])
    assert loaded.extra["x_desired"].shape == (3,)


def test_files_of_older_versions_without_the_new_arrays_still_load(tracked, tracked_npz, tmp_path):
    with np.load(tracked_npz) as d:
        old = {k: d[k] for k in d.files if k not in ("payload", "tension", "payload_desired", "settle_time")}
        oldest = {k: d[k] for k in ARRAY_FIELDS}
    np.savez(tmp_path / "old.npz", **old)
    np.savez(tmp_path / "oldest.npz", **oldest)
    loaded = Trajectory.load_npz(tmp_path / "old.npz")
    assert set(loaded.extra) == {"x_desired"}
    np.testing.assert_array_equal(loaded.tension, tracked.tension)  # derived: recomputed from state and model
    bare = Trajectory.load_npz(tmp_path / "oldest.npz")
    assert bare.extra == {} and bare.params is None


def test_mat_files_carry_payload_tension_and_the_reference(tracked, tmp_path):
    mat = scipy.io.loadmat(write_trajectory(tracked, tmp_path / "t.mat", "mat"))
    np.testing.assert_array_equal(mat["payload"], tracked.payload)
    np.testing.assert_array_equal(mat["tension"], tracked.tension)
    np.testing.assert_array_equal(mat["payload_desired"], tracked.extra["payload_desired"])


# ------------------------------------------------------------------------------------------------------ metrics

def test_tracking_metrics_of_a_known_error_profile(base):
    # Offset the reference from the payload by 30 mm before the settling time and 4 mm after it, in directions
    # that turn with time: |x_n - y_d| is then exactly that profile, and its RMS and maximum are closed forms.
    t = base.t
    big, small = 0.03, 0.004
    size = np.where(t < SETTLE, big, small)
    direction = np.stack([np.cos(3 * t), np.sin(3 * t), np.zeros_like(t)], axis=1)
    traj = dataclasses.replace(base, extra={"payload_desired": base.payload + size[:, None] * direction,
                                            "settle_time": SETTLE})
    np.testing.assert_allclose(metrics.payload_tracking_error(traj), size, rtol=1e-12)  # round-off of a norm
    k = int(np.sum(t < SETTLE))
    r = metrics.payload_tracking(traj)
    assert r["payload_rms"] == pytest.approx(np.sqrt((k * big**2 + (len(t) - k) * small**2) / len(t)), rel=1e-12)
    assert r["payload_max"] == pytest.approx(big, rel=1e-12)
    assert r["payload_rms_after_settle"] == pytest.approx(small, rel=1e-12)
    assert r["payload_max_after_settle"] == pytest.approx(small, rel=1e-12)
    assert r["settle_time"] == SETTLE


def test_tracking_metrics_without_a_settling_time_or_a_reference(base, tracked):
    r = metrics.payload_tracking(_with_tracking(base, settle=None))
    assert r["settle_time"] is None and r["payload_rms_after_settle"] is None and r["payload_max_after_settle"] is None
    assert r["payload_rms"] == metrics.payload_tracking(tracked)["payload_rms"]
    assert metrics.payload_tracking(base) is None
    late = metrics.payload_tracking(_with_tracking(base, settle=5.0))  # after the run's end: nothing to measure
    assert np.isnan(late["payload_rms_after_settle"]) and np.isnan(late["payload_max_after_settle"])


def test_min_tension_names_the_smallest_finite_tension_its_time_and_link(base):
    T = base.tension
    m = metrics.min_tension(base)
    k = int(np.argmin(np.abs(base.t - m["t"])))
    assert m["value"] == T.min() and T[k, m["link"] - 1] == m["value"] and 1 <= m["link"] <= base.n
    # A non-finite sample (a run that blew up) is left out; with no finite sample at all there is no minimum.
    q = base.q.copy()
    q[k] = np.nan
    poisoned = dataclasses.replace(base, q=q, tension=None)  # tensions computed again from the poisoned states
    assert np.all(np.isnan(poisoned.tension[k]))
    assert metrics.min_tension(poisoned)["value"] == np.delete(T, k, axis=0).min()
    q[:] = np.nan
    assert metrics.min_tension(dataclasses.replace(base, q=q, tension=None)) == {
        "value": None, "t": None, "link": None, "per_link": [None] * base.n}
    assert metrics.min_tension(base)["per_link"] == list(T.min(axis=0))


# ---------------------------------------------------------------------------------------------- command line

SCENARIO = BASE  # the command-line tests' two-link open-loop swing


def test_simulate_summary_reports_the_minimum_tension_and_no_tracking_without_a_reference(tmp_path):
    (tmp_path / "s.toml").write_text(SCENARIO)
    r = cablequad("simulate", tmp_path / "s.toml", "--out", tmp_path / "run")
    assert r.returncode == 0, r.stderr
    s = read_json(tmp_path / "run" / "summary.json")
    assert "tracking" not in s
    with np.load(tmp_path / "run" / "trajectory.npz") as d:
        T, t = d["tension"], d["t"]
    low = s["tension_min"]
    assert low["value"] == T.min() and 0 < low["value"] and low["link"] in (1, 2)  # the run keeps both rods taut
    assert T[int(np.argmin(np.abs(t - low["t"]))), low["link"] - 1] == low["value"]


def test_simulate_summary_reports_tracking_when_the_run_has_a_reference(tmp_path, monkeypatch, capsys):
    (tmp_path / "s.toml").write_text(SCENARIO)
    real = loop.simulate
    monkeypatch.setattr(loop, "simulate", lambda scenario, progress=False: _with_tracking(real(scenario, progress)))
    assert cli.main(["simulate", str(tmp_path / "s.toml"), "--out", str(tmp_path / "run"), "--no-progress"]) == 0
    s = read_json(tmp_path / "run" / "summary.json")
    loaded = Trajectory.load_npz(tmp_path / "run" / "trajectory.npz")
    assert s["tracking"] == pytest.approx(metrics.payload_tracking(loaded), rel=1e-15)
    assert s["tracking"]["settle_time"] == SETTLE and s["tracking"]["payload_rms"] > 0
    assert s["tension_min"] == metrics.min_tension(loaded)


DPI = 200  # plots.RC savefig.dpi


def _png_size(path):
    Image = pytest.importorskip("PIL.Image")
    with Image.open(path) as im:
        return im.size


def test_plot_adds_the_tracking_row_for_a_run_with_a_reference(tracked_npz, base, tmp_path):
    pytest.importorskip("matplotlib")
    r = cablequad("plot", tracked_npz, "--out", tmp_path / "figs")
    assert r.returncode == 0, r.stderr
    # Four rows of panels instead of three: (g) the tracking error and (h) the payload's path against y_d.
    assert _png_size(tmp_path / "figs" / "figure.png") == (round(7.0 * DPI), round(11.45 * DPI))
    assert (tmp_path / "figs" / "figure.pdf").stat().st_size > 10_000
    plain = tmp_path / "plain.npz"
    base.save_npz(plain)
    assert cablequad("plot", plain, "--out", tmp_path / "plain").returncode == 0
    assert _png_size(tmp_path / "plain" / "figure.png") == (round(7.0 * DPI), round(8.6 * DPI))


def test_tracking_panels_draw_the_error_in_mm_and_both_paths(tracked, tmp_path, monkeypatch):
    pytest.importorskip("matplotlib")
    from cablequad.viz import plots

    drawn = {}
    real = plots._tracking_row

    def spy(left, right, traj, t, caption):
        real(left, right, traj, t, caption)
        drawn["error"] = left.axes[0].lines[0].get_ydata()
        drawn["paths"] = [np.column_stack(line.get_data()) for line in right.axes[0].lines[:2]]

    monkeypatch.setattr(plots, "_tracking_row", spy)
    plots.paper_figure(tracked, tmp_path / "f")
    err_mm = 1e3 * np.linalg.norm(tracked.payload - tracked.extra["payload_desired"], axis=1)
    low = drawn["error"].min()
    np.testing.assert_allclose(drawn["error"], np.maximum(err_mm, low), rtol=1e-12)  # floor of the log axis only
    ref, pay = drawn["paths"]
    np.testing.assert_allclose(ref, tracked.extra["payload_desired"][:, :2] * [1, -1], rtol=1e-12)  # seen from above
    np.testing.assert_allclose(pay, tracked.payload[:, :2] * [1, -1], rtol=1e-12)


# ---------------------------------------------------------------------------------------------------- viewer

def _embedded(text):
    blocks = re.findall(r'<script type="application/json" id="cablequad-data">(.*?)</script>', text, re.S)
    assert len(blocks) == 1
    return json.loads(blocks[0])


def test_view_embeds_the_reference_path_and_the_payload_error(tracked, tracked_npz, tmp_path):
    page = tmp_path / "viewer.html"
    r = cablequad("view", tracked_npz, "--out", page)
    assert r.returncode == 0, r.stderr
    c = _embedded(page.read_text(encoding="utf-8"))["cases"][0]
    N = len(c["t"])
    assert N == len(tracked) and len(c["yd"]) == 3 * N and len(c["xd"]) == 3 * N
    np.testing.assert_allclose(np.reshape(c["yd"], (N, 3)), tracked.extra["payload_desired"], atol=1e-5)  # 5 digits
    err = np.linalg.norm(tracked.payload - tracked.extra["payload_desired"], axis=1)
    np.testing.assert_allclose(c["series"]["pay_err"], err, rtol=1e-4)  # 5 significant digits
    plain = _embedded(viewer_html({"plain": dataclasses.replace(tracked, extra={})}))["cases"][0]
    assert "yd" not in plain and "pay_err" not in plain["series"]


from test_viewer import CHROMIUM, _headless, _load, needs_chromium  # noqa: E402  (the headless helpers)


@pytest.fixture(scope="module")
def pages(tracked, tmp_path_factory):
    folder = tmp_path_factory.mktemp("pages")
    return (write_viewer({"tracked": tracked}, folder / "tracked.html"),
            write_viewer({"tracked": dataclasses.replace(tracked, extra={"x_desired": tracked.extra["x_desired"]})},
                         folder / "plain.html"))


@needs_chromium
def test_the_tracking_page_renders_and_every_control_works(pages, tmp_path):
    assert CHROMIUM
    body, console = _load(pages[0].as_uri() + "#selftest=1", tmp_path)
    assert body.get("data-selftest") == "ok", body.get("data-errors")
    assert "data-errors" not in body and console == [], (body.get("data-errors"), console)
    plain, _ = _load(pages[1].as_uri() + "#t=0.8&paused=1", tmp_path)
    ref, _ = _load(pages[0].as_uri() + "#t=0.8&paused=1", tmp_path)
    # The reference polyline (about 100 segments), the y_d(t) ring and the payload's path add primitives.
    assert int(ref["data-primitives"]) >= int(plain["data-primitives"]) + 100


@needs_chromium
def test_the_reference_path_is_drawn_in_green(pages, tmp_path):
    Image = pytest.importorskip("PIL.Image")

    def green_pixels(page):
        png = tmp_path / f"{page.stem}.png"
        _headless(page.as_uri() + "#t=0.8&paused=1", tmp_path, f"--screenshot={png}")
        img = np.asarray(Image.open(png).convert("RGB")).astype(int)[:480]  # the 3-D scene, above the plots
        r, g, b = img[..., 0], img[..., 1], img[..., 2]
        return int(((g - r > 50) & (g - b > 30)).sum())

    with_ref, without = green_pixels(pages[0]), green_pixels(pages[1])
    print(f"green pixels: {with_ref} with the reference, {without} without")
    assert with_ref > without + 300  # a ~0.4 m circle drawn 1.6 px wide, far more than the x_d marker alone
