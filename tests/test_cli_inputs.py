"""Damaged trajectory files given to ``plot`` and ``view``, viewer pages with ``<!--`` in them, runs of the same
folder name, and command-line values: each refused with one ``cablequad: ...`` line and status 2, nothing written;
the project's own output (a run that stopped at t = 0, one of two samples) is always accepted."""

from __future__ import annotations

import io
import json
import re
import socket

import numpy as np
import pytest

from cablequad.control import Geometric
from cablequad.model.params import Params
from cablequad.model.state import State
from cablequad.simulation.io import read_npz
from cablequad.simulation.loop import run
from cablequad.simulation.trajectory import Trajectory
from cablequad.viz.viewer import viewer_html
from helpers import ROOT, cablequad

PARAMS = Params(mass=0.791, inertia=[0.56e-2, 0.56e-2, 1.05e-2], link_masses=[0.036], link_lengths=[0.7])
SWING = State(x=np.zeros(3), v=np.zeros(3), R=np.eye(3), Omega=np.zeros(3), q=[[0.6, 0.0, 0.8]],
              omega=np.zeros((1, 3)))


@pytest.fixture(scope="module")
def good(tmp_path_factory) -> bytes:
    """The bytes of a trajectory.npz as simulate writes it (11 samples, n = 1)."""
    path = tmp_path_factory.mktemp("good") / "trajectory.npz"
    run(PARAMS, SWING, duration=0.1, step=1e-3, output_interval=1e-2).save_npz(path)
    return path.read_bytes()


def _npz(arrays: dict) -> bytes:
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    return buffer.getvalue()


def _middle_of_member(archive: bytes, name: str) -> int:
    """The offset of the middle byte of member ``name``'s stored data in a zip archive."""
    import zipfile

    with zipfile.ZipFile(io.BytesIO(archive)) as z:
        info = z.getinfo(name)
    off = info.header_offset  # the local header: 30 bytes, then its file name and extra field, then the data
    start = off + 30 + int.from_bytes(archive[off + 26:off + 28], "little") + int.from_bytes(archive[off + 28:off + 30],
                                                                                             "little")
    return start + info.compress_size // 2


def damaged(good: bytes) -> dict[str, bytes]:
    """Files that are not a cablequad trajectory, by what is wrong with them."""
    arrays = dict(np.load(io.BytesIO(good)))
    flipped = bytearray(good)
    flipped[_middle_of_member(good, "x.npy")] ^= 0xFF  # inside the positions' data (a byte of a local header
    # that zipfile does not read, e.g. a size it takes from the central directory, would damage nothing)
    npy = io.BytesIO()
    np.save(npy, arrays["t"])
    out = {"empty": b"", "truncated": good[: len(good) // 2], "flipped byte": bytes(flipped),
           "npy": npy.getvalue(), "csv": b"t,x_1\n0,0\n"}
    for name, change in {"short x": {"x": arrays["x"][:-1]}, "strings for times": {"t": np.array(["a"] * 11)},
                         "no R": {"R": None}, "7 link masses": {"param_link_masses": np.ones(7)},
                         "bad termination": {"termination": np.array(["x\nTraceback", ""])},
                         "no links": {"q": np.zeros((11, 0, 3))}}.items():
        changed = {**arrays, **change}
        out[name] = _npz({k: v for k, v in changed.items() if v is not None})
    return out


@pytest.mark.parametrize("name", ["empty", "truncated", "flipped byte", "npy", "csv", "short x", "strings for times",
                                  "no R", "7 link masses", "bad termination", "no links"])
def test_a_damaged_trajectory_is_refused_by_the_reader_with_a_value_error(good, tmp_path, name):
    path = tmp_path / "trajectory.npz"
    path.write_bytes(damaged(good)[name])
    with pytest.raises(ValueError) as info:
        Trajectory.load_npz(path)
    assert "\n" not in str(info.value)


@pytest.mark.parametrize("command", ["plot", "view"])
def test_plot_and_view_refuse_damaged_files_in_one_line_and_write_nothing(good, tmp_path, command):
    for name, data in damaged(good).items():
        folder = tmp_path / name.replace(" ", "_")
        folder.mkdir()
        (folder / "trajectory.npz").write_bytes(data)
        out = cablequad(command, folder / "trajectory.npz")
        assert out.returncode == 2, (name, out.stderr)
        assert re.fullmatch(r"cablequad: trajectory: '.*' is not a cablequad trajectory\.npz \(.+\)\n", out.stderr), \
            (name, out.stderr)
        assert sorted(p.name for p in folder.iterdir()) == ["trajectory.npz"], name  # no figure.png, no viewer


def test_a_csv_is_refused_without_numpys_pickle_advice(good, tmp_path):
    path = tmp_path / "run.csv"
    path.write_bytes(damaged(good)["csv"])
    with pytest.raises(ValueError, match=r"^not an \.npz archive") as info:
        read_npz(path)
    assert "pickle" not in str(info.value)


def test_a_run_stopped_by_its_law_at_t0_keeps_the_initial_state_and_plot_and_view_accept_it(tmp_path):
    up = State(x=np.zeros(3), v=np.zeros(3), R=np.eye(3), Omega=np.zeros(3), q=[[0.0, 0.0, -1.0]],
               omega=np.zeros((1, 3)))  # the link points up: the law refuses at t = 0
    traj = run(PARAMS, up, Geometric(gains="lqr"), duration=0.1, step=1e-3, output_interval=1e-2)
    assert traj.termination.value == "controller_domain" and traj.message.endswith("at t = 0 s")
    assert len(traj) == 1
    np.testing.assert_array_equal(traj.q[0], up.q)
    assert np.isnan(traj.f[0])  # no input was computed
    traj.save_npz(tmp_path / "trajectory.npz")
    assert cablequad("plot", tmp_path / "trajectory.npz").returncode == 0
    assert cablequad("view", tmp_path / "trajectory.npz").returncode == 0


def test_one_step_one_interval_one_second_keeps_both_samples(tmp_path):
    (tmp_path / "s.toml").write_text((ROOT / "scenarios" / "single_pendulum.toml").read_text()
                                     .replace("duration = 10.0", "duration = 1.0").replace("step = 1e-3", "step = 1.0")
                                     .replace("output_interval = 1e-2", "output_interval = 1.0"))
    out = cablequad("simulate", tmp_path / "s.toml", "--out", tmp_path / "run")
    assert out.returncode == 0, out.stderr
    assert len(Trajectory.load_npz(tmp_path / "run" / "trajectory.npz")) == 2
    assert cablequad("plot", tmp_path / "run" / "trajectory.npz").returncode == 0


# ---- item 7: the viewer ---------------------------------------------------------------------------------------------
def test_html_comment_openers_in_names_and_messages_keep_the_embedded_json_valid():
    traj = run(PARAMS, SWING, duration=0.02, step=1e-3, output_interval=1e-2)
    traj = Trajectory(**{**traj.__dict__, "message": "<!-- </script> <script>"})
    page = viewer_html({"a <!-- b": traj})
    blocks = re.findall(r'<script type="application/json" id="cablequad-data">(.*?)</script>', page, re.S)
    assert len(blocks) == 1 and "<" not in blocks[0]
    data = json.loads(blocks[0])
    assert data["cases"][0]["name"] == "a <!-- b"
    assert data["cases"][0]["message"] == "<!-- </script> <script>"


def test_view_of_two_runs_in_folders_of_one_name_shows_both(good, tmp_path):
    for parent in ("a", "b"):
        (tmp_path / parent / "run").mkdir(parents=True)
        (tmp_path / parent / "run" / "trajectory.npz").write_bytes(good)
    out = cablequad("view", "a/run/trajectory.npz", "b/run/trajectory.npz", "--out", "v.html", cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    block = re.search(r'id="cablequad-data">(.*?)</script>', (tmp_path / "v.html").read_text(), re.S)
    assert block is not None
    names = [c["name"] for c in json.loads(block.group(1))["cases"]]
    assert names == ["a/run/trajectory.npz", "b/run/trajectory.npz"]


# ---- item 8: command-line values ------------------------------------------------------------------------------------
def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.parametrize(("args", "line"), [
    (["--seed", "-1"], "cablequad: --seed: must be an integer >= 0, got -1"),
    (["--seed", "1", "--scheduler", "nonsense"], "cablequad: --scheduler: expected tcp://HOST:PORT, got 'nonsense'"),
    (["--seed", "1", "--scheduler", "tcp://127.0.0.1:<port>"],
     "cablequad: --scheduler: cannot reach 'tcp://127.0.0.1:<port>': Connection refused"),
])
def test_montecarlo_values_that_cannot_work_are_one_line(tmp_path, args, line):
    port = str(_free_port())
    args = [a.replace("<port>", port) for a in args]
    out = cablequad("montecarlo", ROOT / "scenarios" / "montecarlo_swing.toml", "--samples", "2", *args,
                    "--out", tmp_path / "mc")
    assert (out.returncode, out.stderr) == (2, line.replace("<port>", port) + "\n")
    assert not (tmp_path / "mc").exists()


# ---- item 9: a run whose energy balance fails -----------------------------------------------------------------------
def test_a_run_whose_energy_balance_fails_warns_that_the_step_is_too_large(tmp_path):
    # Omega(0) = 1000 rad/s turns 10 rad per step of 1e-2 s: RKMK4 misses the energy balance by ~8 %.
    text = (ROOT / "scenarios" / "single_pendulum.toml").read_text()
    text = (text.replace("duration = 10.0", "duration = 1.0").replace("step = 1e-3", "step = 1e-2")
            .replace("output_interval = 1e-2", "output_interval = 1e-1\non_slack = \"continue\"")  # it spins the rod
            .replace("position = [0.0, 0.0, 0.0]", "position = [0.0, 0.0, 0.0]\nangular_velocity = [1000.0, 0.0, 0.0]"))
    (tmp_path / "spin.toml").write_text(text)
    out = cablequad("simulate", tmp_path / "spin.toml", "--out", tmp_path / "run")
    assert out.returncode == 0, out.stderr
    warning = out.stderr.splitlines()[0]
    assert re.fullmatch(r"cablequad: warning: the energy balance fails by [0-9.]+ % of the energy change \(max "
                        r"\|E - E\(0\) - W\| = [0-9.e-]+ J\): step = 0\.01 s is too large for this motion; try a "
                        r"smaller step", warning), warning
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["warnings"] == [warning.removeprefix("cablequad: warning: ")]
    assert summary["energy"]["max_energy_balance_error_relative"] > 1e-2


def test_a_run_at_rest_has_no_energy_warning(tmp_path):
    # The hanging equilibrium changes E by round-off only: relative to that change the error is large, but not
    # above round-off of E itself.
    text = (ROOT / "scenarios" / "single_pendulum.toml").read_text().replace("duration = 10.0", "duration = 0.1")
    text = text.replace("[[0.3420201433256687, 0.0, 0.9396926207859084]]", "[[0.0, 0.0, 1.0]]")
    (tmp_path / "rest.toml").write_text(text)
    out = cablequad("simulate", tmp_path / "rest.toml", "--out", tmp_path / "run")
    assert (out.returncode, "warning" in out.stderr) == (0, False), out.stderr
    assert json.loads((tmp_path / "run" / "summary.json").read_text())["warnings"] == []


@pytest.mark.parametrize(("change", "why"), [
    ({"q": "huge"}, r"array 'q' or 'R' is off its manifold"),  # made plot's 3-D projection fail after figure.png
    ({"x": "nan at 0"}, r"array 'x' is not finite at t = 0 \(the initial state\)"),  # view had no finite sample
    ({"param_link_lengths": "zero"}, r"the model has a mass or a length <= 0"),
])
def test_a_state_or_model_that_no_run_writes_is_refused_by_the_reader(good, tmp_path, change, why):
    # Found by tests/test_fuzz_trajectories.py.
    arrays = dict(np.load(io.BytesIO(good)))
    (name, how), = change.items()
    a = np.array(arrays[name], dtype=float)
    a.flat[{"huge": 3, "nan at 0": 0, "zero": 0}[how]] = {"huge": 1e300, "nan at 0": np.nan, "zero": 0.0}[how]
    (tmp_path / "trajectory.npz").write_bytes(_npz({**arrays, name: a}))
    with pytest.raises(ValueError, match=why):
        read_npz(tmp_path / "trajectory.npz")
    out = cablequad("plot", tmp_path / "trajectory.npz")
    assert out.returncode == 2 and len(out.stderr.splitlines()) == 1, out.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["trajectory.npz"]


def test_view_of_a_file_without_its_model_is_one_line_and_plot_still_draws_it(good, tmp_path):
    # Found by tests/test_fuzz_trajectories.py: the viewer's ValueError (no model parameters) was a traceback.
    arrays = {k: v for k, v in np.load(io.BytesIO(good)).items() if not k.startswith("param_")}
    (tmp_path / "trajectory.npz").write_bytes(_npz(arrays))
    out = cablequad("view", tmp_path / "trajectory.npz")
    assert out.returncode == 2
    assert out.stderr == (f"cablequad: trajectory: '{tmp_path / 'trajectory.npz'}' has no model (param_* arrays); "
                          "the viewer needs the link lengths and masses\n")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["trajectory.npz"]
    assert cablequad("plot", tmp_path / "trajectory.npz").returncode == 0
