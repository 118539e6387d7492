"""Figures and animations (cablequad.viz): files exist, have the expected size, are not blank; open loop plots."""

import logging
import subprocess
import sys

import numpy as np
import pytest

from conftest import curved_cable, paper_params

pytest.importorskip("matplotlib", reason="the viz extra (matplotlib) is not installed")
from PIL import Image  # noqa: E402  (matplotlib depends on Pillow)

from cablequad import viz  # noqa: E402
from cablequad.control import Geometric, OpenLoop  # noqa: E402
from cablequad.model.state import State  # noqa: E402
from cablequad.simulation.loop import run  # noqa: E402
from cablequad.simulation.trajectory import Trajectory  # noqa: E402
from cablequad.studies.paper import SNAPSHOT_TIMES  # noqa: E402
from cablequad.viz import animation, snapshots  # noqa: E402

DPI = 200  # plots.RC savefig.dpi


def _initial():
    return State(x=[0.6, -0.7, 0.2], v=[0, 0, 0], R=np.eye(3), Omega=[0, 0, 0], q=curved_cable(5),
                 omega=np.zeros((5, 3)))


@pytest.fixture(scope="module")
def closed_loop():
    return run(paper_params(), _initial(), Geometric(), duration=1.0, step=1e-3, output_interval=1e-2)


@pytest.fixture(scope="module")
def open_loop():
    # hover thrust and a small roll moment: the quadrotor tips and drifts, the cable swings
    return run(paper_params(), _initial(), OpenLoop(moment=np.array([2e-3, 0.0, 0.0])), duration=1.0, step=1e-3,
               output_interval=1e-2)


@pytest.fixture(scope="module")
def closed_files(closed_loop, tmp_path_factory):
    out = tmp_path_factory.mktemp("closed")
    files = viz.plot_run(closed_loop, out, stem="figure", x_desired=[0, 0, 0], title="closed loop", animation=True)
    return {f.name: f for f in files}


def assert_png(path, size=None, min_std=10.0):
    with Image.open(path) as im:
        assert im.format == "PNG"
        if size is not None:
            assert im.size == size
        a = np.asarray(im.convert("RGB"))
    assert a.std() > min_std, "image looks blank"
    packed = (a[::3, ::3].astype(np.int32) * [65536, 256, 1]).sum(axis=-1)
    assert len(np.unique(packed)) > 10, "image has almost no colours"


def assert_pdf(path):
    data = path.read_bytes()
    assert data.startswith(b"%PDF") and len(data) > 5000


def test_import_cablequad_needs_no_matplotlib():
    code = "import sys, cablequad, cablequad.viz; sys.exit('matplotlib' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code], check=False).returncode == 0


def test_plot_run_writes_every_artefact(closed_files):
    names = set(closed_files)
    assert {"figure.png", "figure.pdf", "figure_snapshots.png", "figure_snapshots.pdf", "figure_animation.gif"} <= names
    assert all(f.is_file() and f.stat().st_size > 0 for f in closed_files.values())


def test_paper_figure_png_and_pdf(closed_files):
    assert_png(closed_files["figure.png"], size=(round(7.0 * DPI), round(8.6 * DPI)))
    assert_pdf(closed_files["figure.pdf"])


def test_snapshot_figure_png_and_pdf(closed_files):
    png = closed_files["figure_snapshots.png"]
    assert_png(png)
    with Image.open(png) as im:
        assert im.size[0] == round(7.0 * DPI)
    assert_pdf(closed_files["figure_snapshots.pdf"])


def test_gif_has_frames(closed_files):
    with Image.open(closed_files["figure_animation.gif"]) as im:
        assert im.format == "GIF" and im.size == (480, 480)
        assert im.n_frames > 10
        im.seek(im.n_frames // 2)
        assert np.asarray(im.convert("L")).std() > 5.0


def test_mp4_when_ffmpeg_available(closed_files):
    imageio_ffmpeg = pytest.importorskip("imageio_ffmpeg", reason="imageio-ffmpeg not installed: MP4 not written")
    mp4 = closed_files.get("figure_animation.mp4")
    assert mp4 is not None and mp4.stat().st_size > 1000
    frames, _ = imageio_ffmpeg.count_frames_and_secs(str(mp4))
    assert frames > 10


def test_mp4_skipped_cleanly_without_ffmpeg(closed_loop, tmp_path, monkeypatch, caplog):
    monkeypatch.setattr(animation, "find_ffmpeg", lambda: (None, "no ffmpeg (test)"))
    with caplog.at_level(logging.INFO, logger="cablequad.viz.animation"):
        files = viz.animate(closed_loop, tmp_path / "a.gif", duration=0.5)
    assert [f.name for f in files] == ["a.gif"]
    assert "MP4 skipped" in caplog.text and "no ffmpeg (test)" in caplog.text
    assert not (tmp_path / "a.mp4").exists()


def test_open_loop_plots(open_loop, tmp_path):
    assert np.all(np.isnan(open_loop.diagnostics["Psi"]))
    files = viz.plot_run(open_loop, tmp_path)  # no x_d, NaN diagnostics
    assert [f.name for f in files] == ["figure.png", "figure.pdf", "figure_snapshots.png", "figure_snapshots.pdf"]
    assert_png(files[0], size=(round(7.0 * DPI), round(8.6 * DPI)))
    assert_png(files[2])
    gif = viz.animate(open_loop, tmp_path / "open", duration=0.4, mp4=False)
    assert [f.name for f in gif] == ["open.gif"]
    with Image.open(gif[0]) as im:
        assert im.n_frames == 12


def test_saved_trajectory_without_params_plots_time_panels_only(open_loop, tmp_path, caplog):
    path = tmp_path / "traj.npz"
    open_loop.save_npz(path)
    loaded = Trajectory.load_npz(path)
    assert loaded.params is not None
    bare = Trajectory(**{**loaded.__dict__, "params": None})
    with caplog.at_level(logging.WARNING, logger="cablequad.viz"):
        files = viz.plot_run(bare, tmp_path / "out", stem="bare")
    assert [f.name for f in files] == ["bare.png", "bare.pdf"]
    assert "no model parameters" in caplog.text
    with pytest.raises(ValueError, match="no model parameters"):
        viz.snapshot_figure(bare, None, tmp_path / "s")


def test_snapshot_times_nearest_and_beyond_run_skipped():
    t = np.arange(101) * 0.01  # 0 .. 1 s
    idx, kept = snapshots.nearest_samples(t, SNAPSHOT_TIMES)
    assert kept == [0.0, 0.2, 0.35, 0.40, 0.42, 0.45, 0.5, 0.6, 0.7, 0.8, 0.9]  # 1.3 s and later are beyond
    assert idx == [0, 20, 35, 40, 42, 45, 50, 60, 70, 80, 90]


def test_frame_indices_cap_and_duration():
    t = np.arange(1001) * 0.01  # 10 s
    idx = animation.frame_indices(t, fps=30)
    assert len(idx) == animation.MAX_FRAMES and idx[0] == 0 and idx[-1] == 1000
    assert np.all(np.diff(idx) > 0)
    assert len(animation.frame_indices(t, fps=30, duration=2.0)) == 60
    assert len(animation.frame_indices(t[:11], fps=30)) == 3  # 0.1 s of real time at 30 fps
    assert len(animation.frame_indices(t, fps=30, duration=100.0)) == 1001  # never more frames than samples


def test_view_follows_a_runaway_quadrotor(open_loop, tmp_path):
    import dataclasses
    g = snapshots.Geometry(open_loop, open_loop.params)
    assert not g.choose("auto").relative  # about 2 m of drift: inertial axes
    far = dataclasses.replace(open_loop, x=open_loop.x * 200.0)  # hundreds of metres: follow the vehicle
    gf = snapshots.Geometry(far, far.params).choose("auto")
    assert gf.relative and np.allclose(gf.cable[:, 0], 0.0)
    with pytest.raises(ValueError, match="view"):
        g.choose("sideways")
    files = viz.snapshot_figure(far, [0.0, 0.5], tmp_path / "far")
    assert_png(files[0])


def test_run_that_stopped_early_with_nan_tail_plots(closed_loop, tmp_path):
    import dataclasses

    from cablequad.simulation.trajectory import TerminationReason
    bad = np.arange(len(closed_loop)) >= 80
    nan = {k: np.where(bad.reshape((-1,) + (1,) * (getattr(closed_loop, k).ndim - 1)), np.nan, getattr(closed_loop, k))
           for k in ("x", "v", "R", "Omega", "q", "omega", "diag")}
    stopped = dataclasses.replace(closed_loop, **nan, termination=TerminationReason.NONFINITE_STATE, t_end=0.8)
    files = viz.plot_run(stopped, tmp_path, animation=False)
    assert len(files) == 4
    assert_png(files[0])
    one = Trajectory(**{k: (v[:1] if isinstance(v, np.ndarray) else v) for k, v in closed_loop.__dict__.items()})
    assert len(viz.paper_figure(one, tmp_path / "one")) == 2


# ---- every file is written atomically: a write that fails part-way leaves the previous file ----------------------
class _Crash(Exception):
    pass


def _crash_after(monkeypatch, owner, name):
    """Make ``owner.name`` write its file in full and then fail, as an interrupted write would."""
    original = getattr(owner, name)

    def write_then_fail(*args, **kwargs):
        original(*args, **kwargs)
        raise _Crash

    monkeypatch.setattr(owner, name, write_then_fail)


def _only_previous_files(folder, names):
    assert sorted(p.name for p in folder.iterdir()) == sorted(names)  # no temporary file left behind
    assert all((folder / n).read_bytes() == b"previous" for n in names)


def test_figures_are_written_atomically(closed_loop, tmp_path, monkeypatch):
    from matplotlib.figure import Figure

    for name in ("f.png", "f.pdf"):
        (tmp_path / name).write_bytes(b"previous")
    _crash_after(monkeypatch, Figure, "savefig")
    with pytest.raises(_Crash):
        viz.paper_figure(closed_loop, tmp_path / "f")
    _only_previous_files(tmp_path, ["f.png", "f.pdf"])


def test_gif_is_written_atomically(closed_loop, tmp_path, monkeypatch):
    (tmp_path / "a.gif").write_bytes(b"previous")
    _crash_after(monkeypatch, Image.Image, "save")
    with pytest.raises(_Crash):
        animation.animate(closed_loop, tmp_path / "a", mp4=False, max_frames=3, size_px=(120, 120))
    _only_previous_files(tmp_path, ["a.gif"])


def test_mp4_is_written_under_a_temporary_name(closed_loop, tmp_path, monkeypatch):
    written = []

    def fake_ffmpeg(cmd, **kwargs):  # what ffmpeg would do: write the file it is given last
        written.append(cmd[-1])
        open(cmd[-1], "wb").write(b"mp4")
        return subprocess.CompletedProcess(cmd, 0, b"", b"")

    monkeypatch.setattr(animation, "find_ffmpeg", lambda: ("ffmpeg", ""))
    monkeypatch.setattr(animation.subprocess, "run", fake_ffmpeg)
    files = animation.animate(closed_loop, tmp_path / "a", max_frames=3, size_px=(120, 120))
    assert [f.name for f in files] == ["a.gif", "a.mp4"] and (tmp_path / "a.mp4").read_bytes() == b"mp4"
    assert written[0] != str(tmp_path / "a.mp4") and written[0].endswith(".mp4")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.gif", "a.mp4"]


def test_viewer_page_is_written_atomically(closed_loop, tmp_path, monkeypatch):
    from pathlib import Path

    from cablequad.viz.viewer import write_viewer

    (tmp_path / "v.html").write_bytes(b"previous")
    _crash_after(monkeypatch, Path, "write_text")
    with pytest.raises(_Crash):
        write_viewer({"run": closed_loop}, tmp_path / "v.html")
    _only_previous_files(tmp_path, ["v.html"])


def test_paper_summary_is_written_atomically(tmp_path, monkeypatch):
    from pathlib import Path

    from cablequad.studies.paper import reproduce

    (tmp_path / "summary.md").write_bytes(b"previous")
    original = Path.write_text

    def crash_on_markdown(self, *args, **kwargs):
        original(self, *args, **kwargs)
        if self.suffix == ".md":
            raise _Crash

    monkeypatch.setattr(Path, "write_text", crash_on_markdown)
    with pytest.raises(_Crash):
        reproduce(tmp_path, duration=0.05, animation=False)
    assert (tmp_path / "summary.md").read_bytes() == b"previous"
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temporary file left behind
