"""The offline HTML viewer: self-contained and small, faithful data, and it renders in headless Chromium."""

import dataclasses
import json
import os
import re
import shutil
import subprocess
from html.parser import HTMLParser

import numpy as np
import pytest

from cablequad.analysis.metrics import link_direction_error
from cablequad.control import Geometric
from cablequad.model.dynamics.energy import mass_positions
from cablequad.model.state import State
from cablequad.simulation.loop import run
from cablequad.viz.viewer import viewer_data, viewer_html, write_viewer
from conftest import curved_cable, paper_params

CASES = ("with integral", "without integral")


def _start(n=5):
    return State(x=[0.6, -0.7, 0.2], v=[0, 0, 0], R=np.eye(3), Omega=[0, 0, 0],
                 q=curved_cable(n, np.radians(18), np.radians(90)), omega=np.zeros((n, 3)))


@pytest.fixture(scope="module")
def cases():
    # 1 s of the paper's example sampled every 0.5 ms: 2001 samples per case, more than the paper's 10 s at 10 ms,
    # so the default downsampling (<= 1500 frames) and the size bound are both exercised.
    p = paper_params()
    return {name: run(p, _start(), Geometric(integral=integral), duration=1.0, step=5e-4, output_interval=5e-4)
            for name, integral in zip(CASES, (True, False))}


@pytest.fixture(scope="module")
def page(cases, tmp_path_factory):
    return write_viewer(cases, tmp_path_factory.mktemp("viewer") / "viewer.html", title="test <viewer> & co",
                        x_desired=[0.0, 0.0, 0.0])


def _embedded(text):
    blocks = re.findall(r'<script type="application/json" id="cablequad-data">(.*?)</script>', text, re.S)
    assert len(blocks) == 1
    return json.loads(blocks[0])


def test_the_page_is_self_contained_small_and_carries_every_case(page, cases):
    text = page.read_text(encoding="utf-8")
    size = page.stat().st_size
    print(f"viewer: 2 cases x 1500 frames, {size / 1e3:.0f} kB")
    assert size < 1_000_000  # 2 x 1500 frames of 5 links; the paper's 2 x 1001 frames are ~0.55 MB
    for bad in ("http://", "https://", "src=", "<link", "@import", "url(", "fetch(", "XMLHttpRequest", "//cdn"):
        assert bad not in text, f"external reference {bad!r} in the page"
    assert "__CABLEQUAD_" not in text
    assert "<title>test &lt;viewer&gt; &amp; co</title>" in text
    data = _embedded(text)
    assert data["title"] == "test <viewer> & co"
    assert [c["name"] for c in data["cases"]] == list(CASES)
    for c, traj in zip(data["cases"], cases.values()):
        N, n = len(c["t"]), c["n"]
        assert n == 5 and 1000 < N <= 1500
        assert c["t"][0] == 0.0 and c["t"][-1] == pytest.approx(traj.t[-1])
        assert len(c["x"]) == 3 * N and len(c["R"]) == 9 * N and len(c["masses"]) == 3 * n * N
        assert set(c["series"]) == {"pos_err", "e_q", "psi"}
        # The frame nearest t = 0.5 s matches the trajectory to the rounding (5 digits).
        i = int(np.argmin(np.abs(np.array(c["t"]) - 0.5)))
        k = int(np.argmin(np.abs(traj.t - c["t"][i])))
        assert traj.t[k] == pytest.approx(c["t"][i], abs=1e-9)
        np.testing.assert_allclose(np.reshape(c["masses"], (N, n, 3))[i], mass_positions(traj, traj.params)[k],
                                   atol=1e-5)
        np.testing.assert_allclose(np.reshape(c["R"], (N, 3, 3))[i], traj.R[k], atol=1e-5)
        assert c["series"]["e_q"][i] == pytest.approx(link_direction_error(traj)[k], rel=1e-4)
        assert c["series"]["pos_err"][i] == pytest.approx(np.linalg.norm(traj.x[k]), rel=1e-4)


def test_downsampling_keeps_the_ends_and_psi_is_left_out_without_a_controller(cases):
    traj = cases[CASES[0]]
    data = json.loads(viewer_data({"a": traj}, max_frames=40))
    c = data["cases"][0]
    assert len(c["t"]) == 40 and c["t"][0] == 0.0 and c["t"][-1] == pytest.approx(traj.t[-1])
    assert c["xd_assumed"] is False  # the run recorded its set point in traj.extra
    open_loop = run(paper_params(), _start(), None, duration=0.05, step=1e-3)
    c = json.loads(viewer_data({"open loop": open_loop}))["cases"][0]
    assert "psi" not in c["series"] and set(c["series"]) == {"pos_err", "e_q"}
    assert c["xd_assumed"] is True  # open loop has no set point: the origin is assumed, and the page says so
    with pytest.raises(ValueError, match="non-empty"):
        viewer_data({})
    # A name that would close the <script> element early is escaped, and still reads back.
    text = viewer_html({"a </script><b>": traj}, "t", max_frames=10)
    assert "</script><b>" not in text
    assert _embedded(text)["cases"][0]["name"] == "a </script><b>"


# ------------------------------------------------------------------------------------------- headless Chromium

def _chromium():
    for cand in (os.environ.get("CABLEQUAD_CHROMIUM"), shutil.which("chromium"), shutil.which("chromium-browser"),
                 "/usr/bin/chromium"):
        if cand and os.path.isfile(cand) and os.access(cand, os.X_OK):
            return cand
    return None


CHROMIUM = _chromium()
needs_chromium = pytest.mark.skipif(
    CHROMIUM is None, reason="headless Chromium not found (apt-get install -y chromium, or set CABLEQUAD_CHROMIUM)")


def _headless(url, tmp_path, *extra):
    """Run headless Chromium on ``url``; returns (stdout, stderr)."""
    profile = tmp_path / f"profile-{len(list(tmp_path.iterdir()))}"
    profile.mkdir()
    cmd = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
           "--disable-background-networking", "--disable-component-update", "--disable-sync",
           "--disable-default-apps", "--disable-extensions", "--hide-scrollbars", "--mute-audio",
           f"--user-data-dir={profile}", "--window-size=1200,800", "--virtual-time-budget=5000",
           *extra, url]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=90)
    assert proc.returncode == 0, f"chromium failed ({proc.returncode}):\n{proc.stderr[-3000:]}"
    return proc.stdout, proc.stderr


class _BodyAttrs(HTMLParser):
    def __init__(self):
        super().__init__()
        self.attrs = None

    def handle_starttag(self, tag, attrs):
        if tag == "body" and self.attrs is None:
            self.attrs = dict(attrs)


def _load(url, tmp_path):
    dom, log = _headless(url, tmp_path, "--enable-logging=stderr", "--v=0", "--dump-dom")
    parser = _BodyAttrs()
    parser.feed(dom)
    assert parser.attrs is not None, f"no <body> in the dumped DOM:\n{dom[:2000]}"
    console = [line for line in log.splitlines() if "CONSOLE" in line or "Uncaught" in line]
    return parser.attrs, console


@needs_chromium
def test_the_page_renders_in_headless_chromium_without_errors(page, tmp_path):
    body, console = _load(page.as_uri(), tmp_path)
    print("body:", body)
    assert "data-errors" not in body, body.get("data-errors")
    assert console == [], "\n".join(console)
    assert body.get("data-rendered") == "1"
    assert body.get("data-frames") == "1500,1500"
    # The 3-D canvas (about 1200 x 490 px) shows the grid, quadrotor, cable and plots: thousands of pixels.
    assert int(body["data-nonblank"]) > 10_000
    # Arms, hubs, rotor discs, body, cable, masses, x_d marker, trail: the scene has all its primitives.
    assert int(body["data-primitives"]) >= 30


@needs_chromium
def test_every_control_works_under_synthetic_events(page, tmp_path):
    # #selftest=1: the page drives orbit, pan, zoom, plot click-to-seek, arrow keys, slider, case selector, speed,
    # follow, trail, play/pause, reset and resize with synthetic events, checking each effect, then plays on.
    body, console = _load(page.as_uri() + "#selftest=1", tmp_path)
    assert body.get("data-selftest") == "ok", body.get("data-errors")
    assert "data-errors" not in body, body.get("data-errors")
    assert console == [], "\n".join(console)


@needs_chromium
def test_the_headless_check_sees_script_errors(page, tmp_path):
    # The same page with a script error injected: the DOM and the console log both report it.
    broken = tmp_path / "broken.html"
    text = page.read_text(encoding="utf-8").replace("applyHash();\n", "applyHash(); noSuchFunction();\n", 1)
    assert "noSuchFunction" in text
    broken.write_text(text, encoding="utf-8")
    body, console = _load(broken.as_uri(), tmp_path)
    assert "noSuchFunction" in body.get("data-errors", "")
    assert any("Uncaught" in line for line in console)
    assert "data-rendered" not in body


@needs_chromium
def test_screenshot_of_the_scene_and_plots(page, tmp_path):
    png = tmp_path / "viewer.png"
    _headless(page.as_uri() + "#case=1&t=0.4&paused=1", tmp_path, f"--screenshot={png}")
    data = png.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000
    print(f"screenshot: {png}")
    Image = pytest.importorskip("PIL.Image")
    img = np.asarray(Image.open(png).convert("RGB")).astype(int)
    assert img.shape[:2] == (800, 1200)
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    payload = (r > 170) & (g < 120) & (b < 100)  # the payload ball and the red front arm/rotor
    rotor_blue = (b > 170) & (r < 150) & (b - r > 60)  # rotor discs and the curves of case 1
    print(f"payload/red pixels {payload.sum()}, blue {rotor_blue.sum()}")
    assert payload[:500].sum() > 100 and rotor_blue[:500].sum() > 100
    assert (np.abs(img[560:] - 255).sum(axis=-1) > 60).sum() > 5_000  # the plot panel has curves and labels


# ------------------------------------------------------------------------------------- tensions and wind
def _loaded(traj):
    """``traj`` with a synthetic wind record and, in its second half, a downward push on the quadrotor that puts
    link 1 in compression (``u`` larger than the whole weight along +e3)."""
    N = len(traj)
    wind = np.zeros((N, 3))
    wind[:, 0] = np.linspace(0.0, 6.0, N)
    u = np.array(traj.u, dtype=float)
    u[N // 2:, 2] += 3.0 * traj.params.hover_thrust
    return dataclasses.replace(traj, u=u, tension=None, extra={**traj.extra, "wind": wind})  # tensions: solved anew


def test_the_page_carries_each_links_tension_against_its_weight_at_rest_and_the_wind(cases):
    traj = _loaded(cases["with integral"])
    c = json.loads(viewer_data({"loaded": traj}, max_frames=len(traj)))["cases"][0]
    p = traj.params
    rest = p.gravity * np.cumsum(np.asarray(p.link_masses)[::-1])[::-1]
    np.testing.assert_allclose(c["tension_rest"], rest, rtol=1e-5)  # 5 significant digits are embedded
    T = np.array(c["tension"], dtype=float).reshape(len(traj), traj.n)
    # TENSION_DIGITS = 3 significant digits are embedded: half a unit in the third digit, plus the weight's scale
    np.testing.assert_allclose(T, traj.tension, rtol=5e-3, atol=1e-3 * rest[0])
    assert T[-1, 0] < 0 < T[0, 0]  # the push compresses link 1 in the second half
    np.testing.assert_allclose(np.array(c["wind"]).reshape(-1, 3), traj.extra["wind"], atol=1e-4 * 6.0)
    still = json.loads(viewer_data({"calm": cases["with integral"]}, max_frames=40))["cases"][0]
    assert "wind" not in still and len(still["tension"]) == 40 * traj.n


@needs_chromium
def test_compressed_links_and_the_wind_arrow_are_drawn(cases, tmp_path):
    page = write_viewer({"loaded": _loaded(cases["with integral"])}, tmp_path / "loaded.html")
    body, console = _load(page.as_uri() + "#t=0.9&paused=1", tmp_path)
    assert "data-errors" not in body and console == [], body.get("data-errors")
    png = tmp_path / "loaded.png"
    _headless(page.as_uri() + "#t=0.9&paused=1", tmp_path, f"--screenshot={png}")
    Image = pytest.importorskip("PIL.Image")
    img = np.asarray(Image.open(png).convert("RGB")).astype(int)[:500]
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    magenta = (r > 180) & (g < 90) & (b > 160)  # rgb(214, 40, 200): link 1 in compression
    teal = (r < 60) & (g > 110) & (g < 170) & (b > 120) & (b < 180)  # rgba(20, 140, 150): the wind arrow
    print(f"magenta {magenta.sum()}, teal {teal.sum()}")
    assert magenta.sum() > 30 and teal.sum() > 30
