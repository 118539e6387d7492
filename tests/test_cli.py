"""The command line as a user runs it: ``cablequad simulate`` output files and every bad-input case."""

import re
import subprocess

import numpy as np
import pytest
import scipy.io

from cablequad.simulation.io import csv_columns
from helpers import CLI, ENV, ROOT, cablequad, read_json

BASE = """\
[vehicle]
mass = 0.5
inertia = [0.557e-2, 0.557e-2, 1.05e-2]
[cable]
link_masses = [0.1, 0.1]
link_lengths = [0.1, 0.2]
[environment]
gravity = 9.81
force_disturbance = [0.0, 0.0, 0.0]
moment_disturbance = [0.0, 0.0, 0.0]
[initial]
position = [0.0, 0.0, 0.0]
velocity = [0.0, 0.0, 0.0]
attitude = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
angular_velocity = [0.0, 0.0, 0.0]
link_directions = [[0.0, 0.0, 1.0], [0.6, 0.0, 0.8]]
link_angular_velocities = [[0.0, 0.0, 0.0], [0.0, 1.0, 0.0]]
[controller]
kind = "open_loop"
thrust = 6.867
moment = [0.0, 0.0, 0.0]
[simulation]
duration = 0.5
step = 1e-3
output_interval = 1e-2
"""


def scenario_file(tmp_path, text=BASE, name="s.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_simulate_writes_trajectory_and_summary_sampled_exactly(tmp_path):
    out = tmp_path / "run"
    r = cablequad("simulate", scenario_file(tmp_path), "--out", out)
    assert r.returncode == 0, r.stderr
    d = np.load(out / "trajectory.npz")
    N, n = 51, 2
    shapes = {"t": (N,), "x": (N, 3), "v": (N, 3), "R": (N, 3, 3), "Omega": (N, 3), "q": (N, n, 3),
              "omega": (N, n, 3), "f": (N,), "M": (N, 3)}
    for k, shape in shapes.items():
        assert d[k].shape == shape, k
    assert np.array_equal(d["t"], np.arange(N) * 0.01) and d["t"][-1] == 0.5
    assert np.allclose(d["f"], 6.867)
    s = read_json(out / "summary.json")
    assert s["termination"] == "completed" and s["cablequad_version"]
    assert s["scenario"]["cable"]["link_lengths"] == [0.1, 0.2]
    assert s["energy"]["max_energy_balance_error_relative"] < 1e-8  # RKMK4 at h = 1e-3 over 0.5 s
    assert s["wall_time_s"] > 0


def test_csv_and_mat_formats_hold_the_same_samples(tmp_path):
    sc = scenario_file(tmp_path)
    assert cablequad("simulate", sc, "--out", tmp_path / "a").returncode == 0
    assert cablequad("simulate", sc, "--out", tmp_path / "b", "--format", "csv").returncode == 0
    assert cablequad("simulate", sc, "--out", tmp_path / "c", "--format", "mat").returncode == 0
    ref = np.load(tmp_path / "a" / "trajectory.npz")
    table = np.loadtxt(tmp_path / "b" / "trajectory.csv", delimiter=",", skiprows=1)
    header = (tmp_path / "b" / "trajectory.csv").read_text().splitlines()[0].split(",")
    assert header == csv_columns(2)
    assert np.array_equal(table[:, header.index("q2_1")], ref["q"][:, 1, 0])  # %.17g round-trips doubles
    mat = scipy.io.loadmat(tmp_path / "c" / "trajectory.mat")
    assert np.array_equal(mat["R"], ref["R"]) and np.array_equal(mat["t"].ravel(), ref["t"])


def test_shipped_scenarios_run(tmp_path):
    for sc in sorted((ROOT / "scenarios").glob("*open_loop*.toml")) + [ROOT / "scenarios" / "single_pendulum.toml"]:
        text = sc.read_text()
        short = scenario_file(tmp_path, text.replace("duration = 10.0", "duration = 0.2"), name=sc.name)
        r = cablequad("simulate", short, "--out", tmp_path / sc.stem)
        assert r.returncode == 0, (sc, r.stderr)


def test_run_that_diverges_stops_with_time_and_reason_and_keeps_samples(tmp_path):
    text = BASE.replace("thrust = 6.867", "thrust = 1e305")
    out = tmp_path / "nan"
    r = cablequad("simulate", scenario_file(tmp_path, text), "--out", out)
    assert r.returncode == 1
    assert "non-finite state at t = " in r.stderr and "Traceback" not in r.stderr
    s = read_json(out / "summary.json")
    d = np.load(out / "trajectory.npz")
    assert s["termination"] == "nonfinite_state" and 0 < s["samples"] == d["t"].size < 51
    assert np.all(np.isfinite(d["x"]))


def _replace(old, new):
    assert old in BASE, old
    return BASE.replace(old, new)


BAD = {
    "toml_syntax": (BASE.replace("mass = 0.5", "mass = = 0.5"), ["line 2", "column"]),
    "unknown_key": (_replace("gravity = 9.81", "gravty = 9.81"), ["scenario.environment.gravty", "gravity"]),
    "mass_zero": (_replace("mass = 0.5", "mass = 0.0"), ["scenario.vehicle.mass", "> 0"]),
    "link_mass_negative": (_replace("link_masses = [0.1, 0.1]", "link_masses = [0.1, -0.1]"),
                           ["scenario.cable.link_masses[1]", "> 0", "-0.1"]),
    "length_zero": (_replace("link_lengths = [0.1, 0.2]", "link_lengths = [0.1, 0.0]"),
                    ["scenario.cable.link_lengths[1]", "> 0"]),
    "nan": (_replace("position = [0.0, 0.0, 0.0]", "position = [0.0, nan, 0.0]"),
            ["scenario.initial.position[1]", "finite"]),
    "inf": (_replace("thrust = 6.867", "thrust = inf"), ["scenario.controller.thrust", "finite"]),
    "lists_differ": (_replace("link_lengths = [0.1, 0.2]", "link_lengths = [0.1, 0.2, 0.3]"),
                     ["scenario.cable.link_lengths", "2"]),
    "direction_not_unit": (_replace("[0.6, 0.0, 0.8]]", "[0.6, 0.0, 0.81]]"),
                           ["scenario.initial.link_directions[1]", "unit"]),
    "omega_not_perpendicular": (_replace("[0.0, 1.0, 0.0]]", "[0.0, 1.0, 0.1]]"),
                                ["scenario.initial.link_angular_velocities[1]", "perpendicular"]),
    "attitude_not_rotation": (_replace("[0.0, 0.0, 1.0]]\nangular", "[0.0, 0.0, -1.0]]\nangular"),
                              ["scenario.initial.attitude", "rotation"]),
    "inertia_not_spd": (_replace("inertia = [0.557e-2, 0.557e-2, 1.05e-2]",
                                 "inertia = [[1.0, 2.0, 0.0], [2.0, 1.0, 0.0], [0.0, 0.0, 1.0]]"),
                        ["scenario.vehicle.inertia", "positive-definite"]),
    "inertia_not_symmetric": (_replace("inertia = [0.557e-2, 0.557e-2, 1.05e-2]",
                                       "inertia = [[1.0, 0.1, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]"),
                              ["scenario.vehicle.inertia", "symmetric"]),
    "step_zero": (_replace("step = 1e-3", "step = 0.0"), ["scenario.simulation.step", "> 0"]),
    "step_negative": (_replace("step = 1e-3", "step = -1e-3"), ["scenario.simulation.step", "> 0"]),
    "output_not_multiple": (_replace("output_interval = 1e-2", "output_interval = 1.5e-3"),
                            ["scenario.simulation.output_interval", "multiple"]),
}


def _refused(text, expected, tmp_path):
    """simulate exits 2 with one ``cablequad: `` line holding every expected word, and writes nothing."""
    out = tmp_path / "out"
    r = cablequad("simulate", scenario_file(tmp_path, text), "--out", out)
    assert r.returncode == 2, (r.stdout, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("cablequad: "), r.stderr
    for word in expected:
        assert word in lines[0], (word, lines[0])
    assert not out.exists()


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_scenario_exits_2_naming_the_field_and_writes_nothing(case, tmp_path):
    _refused(*BAD[case], tmp_path)


@pytest.mark.parametrize("target", ["missing", "folder"])
def test_unreadable_scenario_file_exits_2(target, tmp_path):
    path = tmp_path / "nope.toml" if target == "missing" else tmp_path
    r = cablequad("simulate", path, "--out", tmp_path / "out")
    assert r.returncode == 2 and r.stderr.startswith("cablequad: scenario: cannot read")
    assert len(r.stderr.strip().splitlines()) == 1 and not (tmp_path / "out").exists()


def test_command_line_usage_errors_exit_2_in_one_line(tmp_path):
    for args in ([], ["simulate"], ["simulate", scenario_file(tmp_path), "--out", tmp_path / "o", "--format", "xls"],
                 ["frobnicate"]):
        r = cablequad(*args)
        assert r.returncode == 2, args
        assert r.stderr.startswith("cablequad: ") or r.stdout.startswith("usage")
        assert "Traceback" not in r.stderr


GEOMETRIC = BASE.replace('''[controller]
kind = "open_loop"
thrust = 6.867
moment = [0.0, 0.0, 0.0]''', '''[controller]
kind = "geometric"
gains = "paper"
k_q = [11.01, 6.67]
k_omega = [0.93, 0.24]''')

BAD_CONTROLLER = {
    "unknown_kind": (GEOMETRIC.replace('kind = "geometric"', 'kind = "geometrik"'),
                     ["scenario.controller.kind", "unknown controller kind", "did you mean 'geometric'"]),
    "gain_list_wrong_length": (GEOMETRIC.replace("k_q = [11.01, 6.67]", "k_q = [11.01, 6.67, 1.97]"),
                               ["scenario.controller.k_q", "one entry per link"]),
    "negative_gain": (GEOMETRIC.replace('gains = "paper"', 'gains = "paper"\nk_x = -12.8'),
                      ["scenario.controller.k_x", "> 0", "-12.8"]),
    "negative_link_gain": (GEOMETRIC.replace("k_omega = [0.93, 0.24]", "k_omega = [0.93, -0.24]"),
                           ["scenario.controller.k_omega[1]", ">= 0"]),
    "b1d_parallel_e3": (GEOMETRIC.replace('gains = "paper"', 'gains = "paper"\nb1_desired = [0.0, 0.0, 1.0]'),
                        ["scenario.controller.b1_desired", "parallel to e3"]),
    "rate_not_multiple_of_step": (GEOMETRIC.replace('gains = "paper"', 'gains = "paper"\nrate = 120'),
                                  ["scenario.controller.rate", "multiple"]),
}


@pytest.mark.parametrize("case", sorted(BAD_CONTROLLER))
def test_bad_controller_input_exits_2_naming_the_field(case, tmp_path):
    _refused(*BAD_CONTROLLER[case], tmp_path)


def test_geometric_scenario_with_per_link_gains_runs(tmp_path):
    r = cablequad("simulate", scenario_file(tmp_path, GEOMETRIC), "--out", tmp_path / "g")
    assert r.returncode == 0, r.stderr
    assert np.isfinite(np.load(tmp_path / "g" / "trajectory.npz")["Psi"]).all()


def _chunks_done(progress_text: str) -> int:
    """How many different non-zero step counts tqdm's "| done/total" field has shown."""
    return len({c for c in re.findall(r"\| *([0-9.]+[kMG]?)/", progress_text) if float(c.rstrip("kMG")) > 0})


def test_ctrl_c_stops_the_run_cleanly_and_keeps_the_samples(tmp_path):
    import signal
    import time

    text = BASE.replace("duration = 0.5", "duration = 3000.0")
    text = text.replace("output_interval = 1e-2", "output_interval = 1.0")
    out = tmp_path / "int"
    proc = subprocess.Popen([*CLI, "simulate", str(scenario_file(tmp_path, text)), "--out", str(out), "--progress"],
                            cwd=ROOT, stderr=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=ENV)
    # Wait until the progress bar has counted two chunks of steps: the compiled loop is running and at least one
    # chunk lies before the one the signal interrupts (whose samples are not kept), whatever the machine's load;
    # a fixed sleep only guessed at that.
    deadline = time.time() + 120
    seen = ""
    while _chunks_done(seen) < 2 and time.time() < deadline and proc.poll() is None:
        seen += proc.stderr.read(1)
    assert _chunks_done(seen) >= 2, seen
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 1, err
    s = read_json(out / "summary.json")
    d = np.load(out / "trajectory.npz")
    assert s["termination"] == "interrupted" and 0 < d["t"].size < 3001
    assert np.all(np.isfinite(d["x"])) and "Traceback" not in err
