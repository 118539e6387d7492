"""Scenario files: the shipped scenarios load as the paper describes, validated data round-trips, and every kind
of bad input is refused with one line naming the field path and what is wrong."""

from __future__ import annotations

import copy
import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from cablequad.control import OpenLoop
from cablequad.errors import CablequadInputError, ScenarioError
from cablequad.scenario import (
    Scenario,
    load_scenario,
    scenario_from_dict,
    scenario_from_toml_text,
)

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"
PAPER = SCENARIOS / "paper_5link_open_loop.toml"
PENDULUM = SCENARIOS / "single_pendulum.toml"

# A complete scenario with every table and key written out (3 links), the starting point of the bad-input cases.
BASE = {
    "vehicle": {"mass": 0.5, "inertia": [0.557e-2, 0.557e-2, 1.05e-2]},
    "cable": {"link_masses": [0.1, 0.1, 0.2], "link_lengths": [0.1, 0.2, 0.3]},
    "environment": {"gravity": 9.81, "force_disturbance": [0.0, 0.0, 0.0], "moment_disturbance": [0.0, 0.0, 0.0]},
    "initial": {
        "position": [0.0, 0.0, 0.0],
        "velocity": [0.0, 0.0, 0.0],
        "attitude": [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        "angular_velocity": [0.0, 0.0, 0.0],
        "link_directions": [[0.0, 0.0, 1.0], [0.6, 0.0, 0.8], [0.0, 0.6, 0.8]],
        "link_angular_velocities": [[0.0, 1.0, 0.0], [0.0, 2.0, 0.0], [1.0, 0.0, 0.0]],
    },
    "controller": {"kind": "open_loop", "thrust": 9.0, "moment": [0.0, 0.0, 0.0]},
    "simulation": {"duration": 1.0, "step": 1e-3, "output_interval": 1e-2, "integrator": "rkmk4",
                   "rtol": 1e-12, "atol": 1e-12},
}
DELETE = object()


# ---- helpers: write a mapping as TOML, edit a mapping at a dotted path ------------------------------------------
def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float) and not math.isfinite(v):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf")
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    return "[" + ", ".join(_toml_value(x) for x in v) + "]"


def to_toml(d: dict) -> str:
    lines = [f"{k} = {_toml_value(v)}" for k, v in d.items() if not isinstance(v, dict)]
    for table, body in d.items():
        if isinstance(body, dict):
            lines.append(f"[{table}]")
            lines += [f"{k} = {_toml_value(v)}" for k, v in body.items()]
    return "\n".join(lines) + "\n"


def edited(path: str, value) -> dict:
    """A copy of BASE with the value at ``path`` (``a.b[1][0]``) replaced, or removed when ``value`` is DELETE."""
    d = copy.deepcopy(BASE)
    parts = [int(p) if p.isdigit() else p for p in re.findall(r"[^.\[\]]+", path)]
    node = d
    for p in parts[:-1]:
        node = node[p]
    if value is DELETE:
        del node[parts[-1]]
    else:
        node[parts[-1]] = value
    return d


def load_written(tmp_path: Path, text: str) -> Scenario:
    f = tmp_path / "scenario.toml"
    f.write_text(text)
    return load_scenario(f)


def refusal(tmp_path: Path, text: str) -> str:
    """The one-line message refusing ``text`` written to a file, without its ``<file>: `` prefix (checked)."""
    with pytest.raises(CablequadInputError) as info:
        load_written(tmp_path, text)
    message = str(info.value)
    assert "\n" not in message and not message.startswith("cablequad:")
    prefix = f"{tmp_path / 'scenario.toml'}: "
    assert message.startswith(prefix), message
    return message.removeprefix(prefix)


# ---- the shipped scenarios ---------------------------------------------------------------------------------------
def test_paper_scenario_is_the_5_link_system_of_section_5():
    sc = load_scenario(PAPER)
    p, s = sc.params, sc.initial
    assert p.n == 5
    assert p.mass == 0.5 and p.M00 == pytest.approx(1.0, abs=1e-15)
    np.testing.assert_array_equal(p.inertia, np.diag([0.557e-2, 0.557e-2, 1.05e-2]))
    np.testing.assert_array_equal(p.link_masses, [0.1] * 5)
    np.testing.assert_array_equal(p.link_lengths, [0.1] * 5)
    np.testing.assert_array_equal(p.force_disturbance, [-0.0125, 0.0125, 0.01])
    np.testing.assert_array_equal(p.moment_disturbance, [0.03, -0.02, 0.01])
    np.testing.assert_array_equal(s.x, [0.6, -0.7, 0.2])
    np.testing.assert_array_equal(s.R, np.eye(3))
    assert not s.v.any() and not s.Omega.any() and not s.omega.any()
    assert isinstance(sc.controller, OpenLoop)
    assert sc.controller.thrust == 9.81 and not np.any(sc.controller.moment)
    assert sc.controller.thrust == pytest.approx(p.hover_thrust, rel=1e-15)
    assert (sc.simulation.duration, sc.simulation.step, sc.simulation.output_interval) == (10.0, 1e-3, 1e-2)
    assert (sc.simulation.n_steps, sc.simulation.steps_per_output, sc.simulation.integrator) == (10000, 10, "rkmk4")


def test_paper_scenario_cable_is_the_documented_curve():
    """Unit to 1e-12; in the x-z plane; link i at i * 18 deg from e3, so the cable bends out to horizontal."""
    q = load_scenario(PAPER).initial.q
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, rtol=0, atol=1e-12)
    assert not q[:, 1].any()
    angles = np.degrees(np.arctan2(q[:, 0], q[:, 2]))
    np.testing.assert_allclose(angles, [18, 36, 54, 72, 90], rtol=0, atol=1e-12)


def test_single_pendulum_scenario_is_one_link_swung_20_degrees_at_hover_thrust():
    sc = load_scenario(PENDULUM)
    p, q = sc.params, sc.initial.q
    assert p.n == 1 and p.M00 == pytest.approx(0.791 + 0.036, rel=1e-15)
    assert abs(np.linalg.norm(q[0]) - 1.0) <= 1e-12
    assert q[0, 1] == 0.0 and np.degrees(np.arccos(q[0, 2])) == pytest.approx(20.0, abs=1e-12)
    assert sc.controller.thrust == p.hover_thrust == pytest.approx(0.827 * 9.81, rel=1e-15)


@pytest.mark.parametrize("path", [PAPER, PENDULUM], ids=lambda p: p.stem)
def test_validated_data_round_trips_to_the_same_scenario(path):
    sc = load_scenario(path)
    again = scenario_from_dict(json.loads(json.dumps(sc.data)))  # data is JSON: what summary.json echoes
    assert again == sc and again.data == sc.data
    for name in ("mass", "gravity", "inertia", "link_masses", "link_lengths", "force_disturbance",
                 "moment_disturbance"):
        np.testing.assert_array_equal(getattr(again.params, name), getattr(sc.params, name))
    np.testing.assert_array_equal(again.initial.pack(), sc.initial.pack())
    assert again.controller.thrust == sc.controller.thrust
    np.testing.assert_array_equal(again.controller.moment, sc.controller.moment)
    assert again.simulation == sc.simulation
    assert sc.source == path and again.source is None


# ---- defaults and conversions --------------------------------------------------------------------------------------
MINIMAL = """
[vehicle]
mass = 1
inertia = [1, 2, 3]
[cable]
link_masses = [0.25, 0.5]
link_lengths = [1, 2]
[simulation]
duration = 2
"""


def test_minimal_scenario_starts_hanging_at_rest_in_open_loop_at_hover_thrust():
    sc = scenario_from_toml_text(MINIMAL)
    s = sc.initial
    np.testing.assert_array_equal(s.pack(), type(s).hanging(2).pack())
    assert sc.params.gravity == 9.81 and not sc.params.force_disturbance.any()
    assert not sc.params.moment_disturbance.any()
    assert isinstance(sc.controller, OpenLoop) and sc.controller.kind == "open_loop"
    assert sc.controller.thrust == sc.params.hover_thrust == 1.75 * 9.81 and not np.any(sc.controller.moment)
    sim = sc.simulation
    assert (sim.step, sim.output_interval, sim.integrator, sim.rtol, sim.atol) == (1e-3, 1e-2, "rkmk4", 1e-12, 1e-12)
    assert sc.data["controller"] == {"kind": "open_loop", "thrust": 1.75 * 9.81, "moment": [0.0, 0.0, 0.0]}
    assert sc.data["vehicle"]["inertia"] == [[1.0, 0.0, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, 3.0]]


def test_toml_integers_become_floats():
    data = scenario_from_toml_text(MINIMAL).data
    assert type(data["vehicle"]["mass"]) is float and type(data["simulation"]["duration"]) is float
    assert all(type(v) is float for v in data["cable"]["link_lengths"])


def test_output_interval_defaults_to_step_when_ten_steps_do_not_divide_duration():
    sc = scenario_from_toml_text(MINIMAL.replace("duration = 2", "duration = 0.005"))
    assert sc.simulation.output_interval == 1e-3 and sc.simulation.n_steps == 5


def test_multiples_forgive_binary_round_off_of_decimal_times():
    # 0.3 / 0.003 = 99.99999999999999 in binary floating point
    sc = scenario_from_toml_text(MINIMAL.replace("duration = 2", "duration = 0.3\noutput_interval = 0.003"))
    assert (sc.simulation.n_steps, sc.simulation.steps_per_output) == (300, 3)


def test_full_inertia_matrix_and_zero_gravity_are_accepted():
    d = edited("vehicle.inertia", [[2.0, 0.1, 0.0], [0.1, 2.0, 0.0], [0.0, 0.0, 3.0]])
    d["environment"]["gravity"] = 0
    sc = scenario_from_dict(d)
    np.testing.assert_array_equal(sc.params.inertia, d["vehicle"]["inertia"])
    assert sc.params.gravity == 0.0


def test_tolerances_accept_round_off_in_link_directions_and_angular_velocities():
    d = edited("initial.link_directions[0]", [0.0, 0.0, 1.0 + 1e-10])
    # |omega| = 1e3 with q . omega = 1e-7: within 1e-9 * |omega|, the tolerance is relative
    d["initial"]["link_angular_velocities"][0] = [1e3, 0.0, 1e-7]
    scenario_from_dict(d)


def test_with_overrides_revalidates_and_recomputes_defaults():
    sc = scenario_from_toml_text(MINIMAL)
    heavier = sc.with_overrides(vehicle__mass=2.0, **{"simulation.duration": 0.5})
    assert heavier.controller.thrust == pytest.approx(2.75 * 9.81, rel=1e-15)  # hover thrust follows the mass
    assert heavier.simulation.n_steps == 500
    assert sc.params.mass == 1.0  # the original is untouched
    with pytest.raises(CablequadInputError, match=r"^scenario\.simulation\.step: must be > 0, got -1\.0$"):
        sc.with_overrides(simulation__step=-1.0)


OVERRIDES = [  # good and bad, on existing tables, new tables and keys below a value
    {"vehicle.mass": 2.0}, {"simulation.step": -1.0}, {"cable.link_masses": [0.1, -0.2]},
    {"environment.gravty": 9.81}, {"initial.velocity": [0.0, 1.0]}, {"vehicle.mass.x": 1.0},
    {"vehicel.mass": 1.0}, {"simulation.duration": 0.5, "controller.thrust": 3.0}, {},
]


@pytest.mark.parametrize("dotted", OVERRIDES, ids=lambda d: ",".join(d) or "none")
def test_check_overrides_raises_what_with_overrides_raises_and_leaves_the_scenario_as_it_was(dotted):
    sc = scenario_from_toml_text(MINIMAL)
    before = copy.deepcopy(sc.raw)

    def outcome(call):
        try:
            call(**copy.deepcopy(dotted))
        except ScenarioError as e:
            return str(e)
        return None

    assert outcome(sc.check_overrides) == outcome(sc.with_overrides)
    assert sc.raw == before  # the check shares the unchanged tables and modifies none


# ---- bad input: each is refused with the field path and the reason ------------------------------------------------
BAD = [
    # id, field to change, new value (or DELETE), expected field path, expected reason (substring)
    ("mass-not-positive", "vehicle.mass", 0.0, "scenario.vehicle.mass", "must be > 0, got 0.0"),
    ("link-mass-not-positive", "cable.link_masses[2]", -0.1, "scenario.cable.link_masses[2]",
     "must be > 0, got -0.1"),
    ("link-length-not-positive", "cable.link_lengths[0]", 0, "scenario.cable.link_lengths[0]", "must be > 0, got 0"),
    ("unknown-key-suggested", "environment.gravty", 9.81, "scenario.environment.gravty",
     "unknown key; did you mean 'gravity'?"),
    ("unknown-key-listed", "simulation.colour", "red", "scenario.simulation.colour",
     "unknown key; expected one of 'duration', 'step', 'output_interval', 'integrator', 'rtol', 'atol'"),
    ("unknown-table", "vehicel", {"mass": 1.0}, "scenario.vehicel", "unknown key; did you mean 'vehicle'?"),
    ("unknown-controller-key", "controller.gain", 1.0, "scenario.controller.gain",
     "unknown key; expected one of 'kind', 'thrust', 'moment'"),
    ("missing-key", "vehicle.mass", DELETE, "scenario.vehicle.mass", "missing required key"),
    ("missing-duration", "simulation.duration", DELETE, "scenario.simulation.duration", "missing required key"),
    ("missing-table", "cable", DELETE, "scenario.cable", "missing required table"),
    ("string-for-number", "vehicle.mass", "0.5", "scenario.vehicle.mass", "expected a number, got string '0.5'"),
    ("boolean-for-number", "environment.gravity", True, "scenario.environment.gravity",
     "expected a number, got boolean True"),
    ("number-for-array", "initial.position", 1.0, "scenario.initial.position", "expected an array, got float 1.0"),
    ("number-for-table", "vehicle", 5, "scenario.vehicle", "expected a table, got integer 5"),
    ("nan-mass", "vehicle.mass", math.nan, "scenario.vehicle.mass", "must be finite, got nan"),
    ("inf-position", "initial.position[1]", math.inf, "scenario.initial.position[1]", "must be finite, got inf"),
    ("inf-disturbance", "environment.moment_disturbance[2]", -math.inf,
     "scenario.environment.moment_disturbance[2]", "must be finite, got -inf"),
    ("nan-link-direction", "initial.link_directions[1][0]", math.nan, "scenario.initial.link_directions[1][0]",
     "must be finite, got nan"),
    ("nan-thrust", "controller.thrust", math.nan, "scenario.controller.thrust", "must be finite, got nan"),
    ("vector-too-short", "environment.force_disturbance", [1.0, 2.0], "scenario.environment.force_disturbance",
     "must have exactly 3 entries, got 2"),
    ("vector-too-long", "initial.velocity", [0.0, 0.0, 0.0, 0.0], "scenario.initial.velocity",
     "must have exactly 3 entries, got 4"),
    ("attitude-row-short", "initial.attitude[2]", [0.0, 1.0], "scenario.initial.attitude[2]",
     "must have exactly 3 entries, got 2"),
    ("link-lengths-count", "cable.link_lengths", [0.1, 0.2], "scenario.cable.link_lengths",
     "must have one entry per link (n = 3, the length of scenario.cable.link_masses), got 2"),
    ("no-links", "cable.link_masses", [], "scenario.cable.link_masses", "must have at least one entry"),
    ("link-directions-count", "initial.link_directions", [[0.0, 0.0, 1.0]] * 2, "scenario.initial.link_directions",
     "must have one entry per link (n = 3, the length of scenario.cable.link_masses), got 2"),
    ("link-angular-velocities-count", "initial.link_angular_velocities", [[0.0, 0.0, 0.0]] * 4,
     "scenario.initial.link_angular_velocities", "must have one entry per link (n = 3"),
    ("link-direction-not-unit", "initial.link_directions[1]", [0.6, 0.0, 0.8 + 1e-8],
     "scenario.initial.link_directions[1]", "must be a unit vector (|q| = 1 to 1e-9), got |q| = 1.000000008"),
    ("angular-velocity-not-perpendicular", "initial.link_angular_velocities[2]", [1.0, 0.0, 1e-6],
     "scenario.initial.link_angular_velocities[2]", "must be perpendicular to link_directions[2]"),
    ("attitude-reflection", "initial.attitude", [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]],
     "scenario.initial.attitude", "must be a rotation matrix (R^T R = I and det R = +1 to 1e-9)"),
    ("attitude-not-orthogonal", "initial.attitude[0]", [1.0, 1e-6, 0.0], "scenario.initial.attitude",
     "got max|R^T R - I| = 1e-06"),
    ("inertia-diagonal-not-positive", "vehicle.inertia[1]", -1e-3, "scenario.vehicle.inertia[1]",
     "must be > 0, got -0.001"),
    ("inertia-two-values", "vehicle.inertia", [1.0, 1.0], "scenario.vehicle.inertia",
     "must have exactly 3 entries, got 2"),
    ("inertia-not-symmetric", "vehicle.inertia", [[1.0, 0.1, 0.0], [0.2, 1.0, 0.0], [0.0, 0.0, 1.0]],
     "scenario.vehicle.inertia", "must be symmetric, got [0][1] = 0.1 but [1][0] = 0.2"),
    ("inertia-not-positive-definite", "vehicle.inertia", [[1.0, 2.0, 0.0], [2.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
     "scenario.vehicle.inertia", "must be positive-definite, got smallest eigenvalue -1"),
    ("inertia-bad-row", "vehicle.inertia", [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], 1.0], "scenario.vehicle.inertia[2]",
     "expected an array, got float 1.0"),
    ("gravity-negative", "environment.gravity", -9.81, "scenario.environment.gravity", "must be >= 0, got -9.81"),
    ("step-not-positive", "simulation.step", 0.0, "scenario.simulation.step", "must be > 0, got 0.0"),
    ("duration-not-positive", "simulation.duration", -1.0, "scenario.simulation.duration", "must be > 0, got -1.0"),
    ("output-interval-not-positive", "simulation.output_interval", 0.0, "scenario.simulation.output_interval",
     "must be > 0, got 0.0"),
    ("output-interval-not-multiple-of-step", "simulation.output_interval", 0.0015,
     "scenario.simulation.output_interval",
     "must be an integer multiple of step = 0.001 s, got 0.0015 s (1.5 steps)"),
    ("duration-not-multiple-of-output-interval", "simulation.duration", 1.005, "scenario.simulation.duration",
     "must be an integer multiple of output_interval = 0.01 s, got 1.005 s (100.5 output intervals)"),
    ("unknown-integrator", "simulation.integrator", "euler", "scenario.simulation.integrator",
     "must be 'rkmk4' or 'dop853', got string 'euler'"),
    ("unknown-controller-kind", "controller.kind", "pid", "scenario.controller.kind",
     "unknown controller kind 'pid'; known kinds: 'open_loop'"),
    ("misspelt-controller-kind", "controller.kind", "open-loop", "scenario.controller.kind",
     "did you mean 'open_loop'?"),
    ("missing-controller-kind", "controller.kind", DELETE, "scenario.controller.kind",
     "missing required key; known kinds: 'open_loop', 'geometric'"),
]


@pytest.mark.parametrize("change, value, field, reason", [case[1:] for case in BAD], ids=[c[0] for c in BAD])
def test_bad_input_is_refused_naming_the_field_and_the_reason(tmp_path, change, value, field, reason):
    message = refusal(tmp_path, to_toml(edited(change, value)))
    assert message.startswith(field + ": ") and reason in message


def test_scenario_error_carries_field_and_reason():
    with pytest.raises(ScenarioError) as info:
        scenario_from_dict(edited("cable.link_masses[2]", -0.1))
    e = info.value
    assert isinstance(e, CablequadInputError)
    assert (e.field, e.reason) == ("scenario.cable.link_masses[2]", "must be > 0, got -0.1")
    assert str(e) == "scenario.cable.link_masses[2]: must be > 0, got -0.1"


def test_first_error_in_file_order_is_reported(tmp_path):
    simulation = "[simulation]\nduration = 1.0\nstep = 0.0\n"
    vehicle = "[vehicle]\ninertia = [1.0, 1.0, 1.0]\nmass = -1.0\n"
    cable = "[cable]\nlink_masses = [1.0]\nlink_lengths = [-2.0]\n"
    assert refusal(tmp_path, simulation + vehicle + cable) == "scenario.simulation.step: must be > 0, got 0.0"
    assert refusal(tmp_path, cable + vehicle + simulation) == "scenario.cable.link_lengths[0]: must be > 0, got -2.0"
    assert refusal(tmp_path, vehicle + simulation + cable) == "scenario.vehicle.mass: must be > 0, got -1.0"


def test_toml_syntax_error_keeps_line_and_column(tmp_path):
    message = refusal(tmp_path, "[vehicle]\nmass = 0.5\ninertia [1, 2, 3]\n")
    assert message.startswith("scenario: invalid TOML: ")
    assert message.endswith("(at line 3, column 9)")


def test_missing_file_is_refused_with_the_os_reason(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(CablequadInputError) as info:
        load_scenario("x.toml")
    assert str(info.value) == "scenario: cannot read 'x.toml': No such file or directory"
    with pytest.raises(CablequadInputError, match=r"^scenario: cannot read '.*': Is a directory$"):
        load_scenario(tmp_path)
