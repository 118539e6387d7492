"""The `[reference]` table and `[initial] from_reference` through the scenario and the CLI, as a user runs them:
the shipped tracking scenarios, their one-line refusals, and a user's python reference."""

from __future__ import annotations

import json
import tomllib

import numpy as np
import pytest

from cablequad import load_scenario, simulate
from cablequad.errors import ScenarioError
from cablequad.model.flatness import flat_state
from cablequad.scenario.load import scenario_from_dict
from helpers import ROOT, cablequad

FIGURE8 = ROOT / "scenarios" / "track_figure8.toml"
DELIVER = ROOT / "scenarios" / "deliver_waypoints.toml"


def raw(path) -> dict:
    return tomllib.loads(path.read_text())


def refused(d: dict, match: str):
    with pytest.raises(ScenarioError, match=match):
        scenario_from_dict(d)


def test_from_reference_starts_on_the_whole_flat_state():
    sc = load_scenario(FIGURE8)
    fs = flat_state(sc.params, sc.reference.curve(np.zeros(1), 2 * sc.params.n + 4)[:, 0], b1d=sc.reference.heading)
    np.testing.assert_array_equal(sc.initial.pack(), fs.state.pack())
    assert scenario_from_dict(sc.data) == sc  # the validated data give the scenario back


def test_the_figure8_is_demanding_and_tracked_to_a_centimetre_under_the_papers_disturbances():
    sc = load_scenario(FIGURE8)
    assert np.any(sc.params.force_disturbance) and np.any(sc.params.moment_disturbance)
    traj = simulate(sc)
    yd = traj.extra["payload_desired"]
    speed = np.linalg.norm(np.gradient(yd, traj.t, axis=0), axis=1)
    tilt = np.degrees(np.arccos(np.clip(traj.R[:, 2, 2], -1.0, 1.0)))
    assert speed.max() >= 1.0 and tilt.max() >= 25.0  # the figure-8: >= 1 m/s, >= 25 deg of tilt
    err = np.linalg.norm(traj.payload - yd, axis=1)[traj.t >= sc.reference.settle_time]
    assert np.sqrt(np.mean(err ** 2)) <= 0.01


def test_the_delivery_goes_three_metres_and_arrives_at_rest():
    sc = load_scenario(DELIVER)
    traj = simulate(sc)
    yd = traj.extra["payload_desired"]
    assert np.linalg.norm(yd[-1] - yd[0]) >= 3.0
    np.testing.assert_allclose(yd[-1], raw(DELIVER)["reference"]["points"][-1], atol=1e-12)  # exact rest point
    assert np.linalg.norm(traj.payload[-1] - yd[-1]) <= 5e-3  # delivered to 5 mm, 4 s after the path ends
    assert np.abs(traj.v[-1]).max() <= 0.01 and np.abs(traj.omega[-1]).max() <= 0.05  # and nearly at rest


def test_bad_reference_and_initial_keys_are_refused_in_one_line():
    d = raw(FIGURE8)
    d["initial"] = {"from_reference": True, "position": [0.0, 0.0, 0.0]}
    refused(d, r"^scenario.initial.position: not used with from_reference = true")
    d = raw(FIGURE8)
    del d["reference"]
    refused(d, r"^scenario.initial.from_reference: needs a \[reference\] table")
    d = raw(FIGURE8)
    d["reference"]["amplitude"] = [1.0, "a", 0.0]
    refused(d, r"^scenario.reference.amplitude\[1\]: ")
    d = raw(FIGURE8)
    d["controller"] = {"kind": "open_loop"}
    refused(d, r"^scenario.reference: controller kind 'open_loop' does not follow a reference")
    d = raw(DELIVER)
    d["reference"]["times"] = [0.0, 3.0, 2.0]
    refused(d, r"^scenario.reference.times\[2\]: ")
    d = raw(FIGURE8)
    del d["reference"]
    d["initial"] = {}
    d["controller"] = {"kind": "flat_feedforward"}
    refused(d, r"^scenario.reference: required by controller kind 'flat_feedforward'")


def test_an_infeasible_reference_exits_2_with_the_link_and_the_time_and_writes_nothing(tmp_path):
    d = raw(FIGURE8).copy()
    text = FIGURE8.read_text().replace("amplitude = [1.2, 0.6, 0.0]", "amplitude = [0.0, 0.0, 0.5]").replace(
        "angular_frequency = [1.6, 3.2, 0.0]", "angular_frequency = [0.0, 0.0, 6.0]")
    assert text != FIGURE8.read_text() and d
    bad = tmp_path / "bad.toml"
    bad.write_text(text)
    r = cablequad("simulate", str(bad), "--out", str(tmp_path / "out"))
    assert r.returncode == 2
    assert r.stderr.strip() == (f"cablequad: {bad}: scenario.reference: link 5 tension reaches 0 at t = 0.6197 s "
                                f"(cable would go slack)")  # (pi + arcsin(g / (0.5 * 36))) / 6 = 0.6197 s
    assert not (tmp_path / "out").exists()


def test_simulate_a_tracking_scenario_from_the_cli(tmp_path):
    r = cablequad("simulate", str(DELIVER), "--out", str(tmp_path / "run"))
    assert r.returncode == 0, r.stderr
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["tracking"]["payload_rms_after_settle"] <= 5e-3
    assert summary["tension_min"]["value"] > 0
    with np.load(tmp_path / "run" / "trajectory.npz") as f:
        assert f["payload_desired"].shape == f["x_desired"].shape == (1001, 3)
        assert f["tension"].shape == (1001, 5)


def test_a_users_python_reference_is_flown(tmp_path):
    (tmp_path / "my_path.py").write_text(
        "import numpy as np\n\n"
        "def circle(t):\n"
        "    k = np.arange(15).reshape(-1, 1)\n"  # 2 n + 5 orders for n = 5
        "    w = 1.5\n"
        "    return np.hstack([w ** k * np.cos(w * t + k * np.pi / 2), w ** k * np.sin(w * t + k * np.pi / 2),\n"
        "                      np.zeros((15, 1))])\n")
    text = FIGURE8.read_text()
    start, end = text.index("[reference]"), text.index("[initial]")
    scenario = tmp_path / "mine.toml"
    scenario.write_text(text[:start] + '[reference]\nkind = "python"\nfunction = "my_path.py:circle"\n\n' + text[end:])
    sc = load_scenario(scenario)
    traj = simulate(sc.with_overrides(**{"simulation.duration": 4.0}))
    assert traj.termination.value == "completed", traj.message
    t = traj.t
    np.testing.assert_allclose(traj.extra["payload_desired"][:, 0], np.cos(1.5 * t), atol=1e-12)
    err = np.linalg.norm(traj.payload - traj.extra["payload_desired"], axis=1)
    assert err.max() <= 0.01
