"""`cablequad paper`, `plot` and `view` through the real command line, as a user runs them."""

import numpy as np
import pytest

from cablequad.simulation.trajectory import Trajectory
from helpers import ROOT, cablequad, read_json

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _png_ok(path, min_size=(300, 300)):
    from PIL import Image

    assert path.read_bytes()[:8] == PNG_SIGNATURE
    with Image.open(path) as im:
        assert im.size[0] >= min_size[0] and im.size[1] >= min_size[1], im.size
        px = np.asarray(im.convert("L"), dtype=float)
    # Not blank: plenty of ink and many grey levels (a blank or single-colour image fails both).
    assert px.std() > 10 and np.unique(px).size > 16


@pytest.fixture(scope="module")
def paper_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper")
    r = cablequad("paper", "--out", out, "--no-progress")
    assert r.returncode == 0, r.stderr
    return out, r


def test_paper_command_writes_every_artefact(paper_run):
    out, r = paper_run
    expected = ["with_integral/trajectory.npz", "without_integral/trajectory.npz", "fig2_without_integral.png",
                "fig2_without_integral.pdf", "fig3_with_integral.png", "fig3_with_integral.pdf",
                "fig4_snapshots.png", "fig4_snapshots.pdf", "animation.gif", "viewer.html", "summary.json",
                "summary.md"]
    for name in expected:
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    for name in ("fig2_without_integral.png", "fig3_with_integral.png", "fig4_snapshots.png"):
        _png_ok(out / name)
    for name in ("fig2_without_integral.pdf", "fig3_with_integral.pdf", "fig4_snapshots.pdf"):
        assert (out / name).read_bytes()[:4] == b"%PDF"
    from PIL import Image
    with Image.open(out / "animation.gif") as gif:
        assert gif.n_frames > 10
    html = (out / "viewer.html").read_text()
    assert "http://" not in html and "https://" not in html  # offline: nothing fetched
    s = read_json(out / "summary.json")
    assert set(s["cases"]) == {"with_integral", "without_integral"}
    for case in s["cases"].values():
        assert {"position_error_m", "e_q", "e_omega_rad_s", "Psi", "position_settling_time_s",
                "peak_link_deflection_deg"} <= set(case)
    assert s["scenario"]["controller"]["kind"] == "geometric"
    assert "with_integral" in (out / "summary.md").read_text()
    assert "with_integral: |x - x_d| = " in r.stdout


def test_integral_terms_remove_the_offset_in_the_paper_reproduction(paper_run):
    out, _ = paper_run
    with_i = Trajectory.load_npz(out / "with_integral" / "trajectory.npz")
    without = Trajectory.load_npz(out / "without_integral" / "trajectory.npz")
    assert with_i.t[-1] == 10.0 and without.t[-1] == 10.0
    assert np.linalg.norm(with_i.x[-1]) <= 5e-3  # the acceptance bound of the paper example (5 mm), x_d = 0
    assert np.linalg.norm(without.x[-1]) > 0.02  # the offset of Delta_R remains (41 mm)


def test_paper_command_on_a_short_horizon_and_bad_duration(tmp_path):
    r = cablequad("paper", "--out", tmp_path / "short", "--duration", "0.5", "--no-animation", "--no-progress")
    assert r.returncode == 0, r.stderr
    t = Trajectory.load_npz(tmp_path / "short" / "with_integral" / "trajectory.npz").t
    assert t[-1] == 0.5 and (tmp_path / "short" / "fig4_snapshots.png").is_file()
    s = read_json(tmp_path / "short" / "summary.json")  # strict: no NaN for the settling time 0.5 s never reaches
    assert s["cases"]["with_integral"]["position_settling_time_s"] is None
    bad = cablequad("paper", "--out", tmp_path / "bad", "--duration", "-1")
    assert bad.returncode == 2 and bad.stderr.startswith("cablequad: --duration") and not (tmp_path / "bad").exists()


def test_plot_and_view_work_for_any_simulate_run(tmp_path):
    run_dir = tmp_path / "run"
    assert cablequad("simulate", ROOT / "scenarios" / "single_pendulum.toml", "--out", run_dir).returncode == 0
    r = cablequad("plot", run_dir / "trajectory.npz")
    assert r.returncode == 0, r.stderr
    _png_ok(run_dir / "figure.png")
    _png_ok(run_dir / "figure_snapshots.png")
    v = cablequad("view", run_dir / "trajectory.npz", "--out", tmp_path / "v.html")
    assert v.returncode == 0 and (tmp_path / "v.html").stat().st_size > 10_000
    missing = cablequad("plot", tmp_path / "nope.npz")
    assert missing.returncode == 2 and "cannot read" in missing.stderr and "Traceback" not in missing.stderr
