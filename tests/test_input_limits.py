"""Scenarios that look valid but could not run (too many steps, output buffers or a Riccati solve above the memory
budget, a sampled controller on dop853, tolerances the integrator cannot meet) and files that would crash or hang
the reader (a FIFO, /dev/zero, a huge file, deep nesting, a huge integer) are each refused at load with one line
naming the field; times that are multiples only up to round-off run on whole steps; error lines quote input values
escaped and short."""

from __future__ import annotations

import copy
import os
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

from cablequad.errors import ScenarioError
from cablequad.model.params import Params
from cablequad.model.state import State
from cablequad.scenario import load_scenario, scenario_from_dict, scenario_from_toml_text
from cablequad.scenario.load import MAX_DEPTH, MAX_FILE_BYTES
from cablequad.schema import MAX_STEPS, MEMORY_BUDGET, QUOTE_LIMIT, size_text, tol, whole_steps
from cablequad.simulation.loop import run, simulate

ROOT = Path(__file__).resolve().parents[1]
SMALL = {
    "vehicle": {"mass": 0.791, "inertia": [0.56e-2, 0.56e-2, 1.05e-2]},
    "cable": {"link_masses": [0.036], "link_lengths": [0.7]},
    "simulation": {"duration": 0.1},
}
TEXT = """
[vehicle]
mass = 0.791
inertia = [0.56e-2, 0.56e-2, 1.05e-2]
[cable]
link_masses = [0.036]
link_lengths = [0.7]
[simulation]
duration = 0.1
"""


def with_(**tables) -> dict:
    d = copy.deepcopy(SMALL)
    for name, table in tables.items():
        d.setdefault(name, {}).update(table)
    return d


def refusal(d) -> str:
    with pytest.raises(ScenarioError) as info:
        scenario_from_dict(d)
    message = str(info.value)
    assert "\n" not in message
    return message


# ---- item 3: valid-looking values that could not run ---------------------------------------------------------------
@pytest.mark.parametrize("sim", [{"duration": 1e300}, {"duration": 1.0, "step": 1e-300}])
def test_a_run_of_more_than_max_steps_is_refused_at_load(sim):
    message = refusal(with_(simulation=sim))
    assert message.startswith("scenario.simulation.step: ")
    assert message.endswith(f"steps; the limit is {tol(MAX_STEPS)} (raise step or shorten duration)")


@pytest.mark.parametrize(("sim", "field", "samples"), [
    ({"duration": 1.0, "step": 1e-9}, "step", "1e+08"),  # the default output_interval, 10 steps
    ({"duration": 1.0, "step": 1e-9, "output_interval": 1e-9}, "output_interval", "1e+09"),
])
def test_output_buffers_above_the_memory_budget_are_refused_at_load(sim, field, samples):
    message = refusal(with_(simulation=sim))
    assert message.startswith(f"scenario.simulation.{field}: ")
    assert f"keeps {samples} samples (" in message
    assert message.endswith(f"GiB); the limit is {size_text(MEMORY_BUDGET)} (raise output_interval)")


def test_a_gust_table_above_the_memory_budget_is_refused_at_load():
    # a wind node at every RKMK4 stage time: 24 bytes per half step; 2 days at 1 ms need 7.7 GiB (the output
    # buffer, one sample a second, is small)
    gusty = {"wind": [5.0, 0.0, 0.0], "turbulence": {"sigma": [1.0, 1.0, 0.5], "length_scale": [200.0, 200.0, 50.0]}}
    message = refusal(with_(environment=gusty, simulation={"duration": 172800.0, "output_interval": 1.0}))
    assert message.startswith("scenario.environment.turbulence: the gusts of 172800.0 s at step = 0.001 s take ")
    assert message.endswith(f"the limit is {size_text(MEMORY_BUDGET)} (raise step or shorten duration)")
    assert scenario_from_dict(with_(environment=gusty, simulation={"duration": 3600.0, "output_interval": 1.0}))


def test_an_lqr_design_above_the_memory_budget_is_refused_at_load():
    n = 2000  # a 16,015-square Riccati pencil, ~27 GiB
    d = with_(cable={"link_masses": [1e-3] * n, "link_lengths": [1e-2] * n},
              controller={"kind": "geometric", "gains": "lqr"})
    message = refusal(d)
    assert message.startswith("scenario.controller.gains: 'lqr' for n = 2000 links solves a Riccati equation of "
                              "8006 states (")
    assert message.endswith(f"the limit is {size_text(MEMORY_BUDGET)} (give the paper's gains k_x, k_v, k_q, "
                            "k_omega)")


def test_a_control_rate_far_below_the_step_is_refused_at_load():
    message = refusal(with_(controller={"kind": "geometric", "gains": "lqr", "rate": 1e-300}))
    assert message.startswith("scenario.controller.rate: the control period 1/rate = 1e+300 s is more than 1e12 "
                              "steps")


def test_a_sampled_controller_on_dop853_is_refused_at_load():
    d = with_(controller={"kind": "geometric", "gains": "lqr", "rate": 100.0}, simulation={"integrator": "dop853"})
    assert refusal(d) == ("scenario.controller.rate: a sampled controller runs on integrator 'rkmk4' only (the "
                          "dop853 reference integrates continuous-time laws), got simulation.integrator = 'dop853'")


@pytest.mark.parametrize(("key", "value", "bound"), [("rtol", 1e-300, ">= 1e-13"), ("rtol", 1.0, "< 1"),
                                                     ("atol", 1e-300, ">= 1e-20")])
def test_dop853_tolerances_are_bounded(key, value, bound):
    assert refusal(with_(simulation={"integrator": "dop853", key: value})) == \
        f"scenario.simulation.{key}: must be {bound}, got {value!r}"


@pytest.mark.filterwarnings("ignore::RuntimeWarning")  # SciPy's step-size search on the impossible tolerance
def test_dop853_failing_at_its_first_step_stops_with_what_it_has():
    # From Python the tolerances are not validated: atol = 1e-300 makes SciPy give up before the first sample.
    p = Params(mass=0.791, inertia=[0.56e-2, 0.56e-2, 1.05e-2], link_masses=[0.036], link_lengths=[0.7])
    traj = run(p, State.hanging(1), duration=0.1, step=1e-3, output_interval=1e-2, integrator="dop853", atol=1e-300)
    assert traj.termination.value != "completed"
    assert len(traj) == 1  # the initial state, kept as for any run that stops before its first sample
    np.testing.assert_array_equal(traj.q[0], State.hanging(1).q)


def test_times_that_are_multiples_only_to_round_off_run_on_whole_steps():
    # output_interval and duration each within MULTIPLE_TOL of a multiple, so their misfits add up to 1.8e-9:
    # the loop used to re-check n_steps * step against duration to 1e-9 and refuse with a traceback.
    e = 0.9e-9
    sc = scenario_from_dict(with_(simulation={"step": 1e-3, "output_interval": 1e-2 * (1 + e),
                                              "duration": 0.1 * (1 + e) ** 2}))
    assert whole_steps(sc.simulation.duration, sc.simulation.step, sc.simulation.output_interval) == (100, 10)
    traj = simulate(sc)
    assert traj.termination.value == "completed"
    assert len(traj) == 11
    np.testing.assert_array_equal(traj.t, np.arange(11) * (10 * 1e-3))  # snapped: whole steps of 1e-3 s


# ---- item 4: files that crash or hang the reader --------------------------------------------------------------------
def test_a_fifo_is_refused_without_waiting_for_a_writer(tmp_path):
    fifo = tmp_path / "run.toml"
    os.mkfifo(fifo)
    code = ("import sys; from cablequad.scenario import load_scenario\n"
            "try: load_scenario(sys.argv[1])\nexcept Exception as e: print(e)")
    out = subprocess.run([sys.executable, "-c", code, str(fifo)], capture_output=True, text=True, timeout=60)
    assert out.stdout.strip() == f"scenario: '{fifo}' is not a regular file"


def test_a_device_is_refused_without_reading_it():
    with pytest.raises(ScenarioError, match="^scenario: '/dev/zero' is not a regular file$"):
        load_scenario("/dev/zero")


def test_a_file_above_the_size_limit_is_refused_before_it_is_read(tmp_path):
    big = tmp_path / "big.toml"
    big.write_text(TEXT + "#" * MAX_FILE_BYTES)
    with pytest.raises(ScenarioError, match=rf"^scenario: '.*big.toml' has \d+ bytes; the limit is {MAX_FILE_BYTES}$"):
        load_scenario(big)


@pytest.mark.parametrize("text", [
    "x = " + "[" * 3000 + "]" * 3000,  # arrays
    "x = " + "{a = " * 3000 + "1" + "}" * 3000,  # inline tables
])
def test_deep_nesting_is_refused_before_the_toml_parser_recurses(text):
    with pytest.raises(ScenarioError) as info:
        scenario_from_toml_text(TEXT + text)
    assert str(info.value) == f"scenario: invalid TOML: arrays and tables nested more than {MAX_DEPTH} levels deep, " \
                              "the limit"


def test_brackets_inside_strings_and_comments_are_not_nesting():
    with pytest.raises(ScenarioError, match=r"^scenario\.simulation\.x: unknown key"):
        scenario_from_toml_text(TEXT + 'x = "' + "[" * 100 + '" # ' + "{" * 100 + "\ny = '''" + "[" * 100 + "'''")


@pytest.mark.parametrize("text", ["[vehicle]\n" + "a." * 3000 + "b = 1", "[" + "a." * 3000 + "b]\nc = 1"])
def test_deep_dotted_keys_are_refused_before_they_are_copied(text):
    with pytest.raises(ScenarioError) as info:
        scenario_from_toml_text(text)
    assert str(info.value) == f"scenario: arrays and tables nested more than {MAX_DEPTH} levels deep, the limit"


def test_a_deep_mapping_from_python_is_refused_before_it_is_copied():
    deep: dict = {}
    node = deep
    for _ in range(5000):
        node["a"] = {}
        node = node["a"]
    assert refusal({**SMALL, "x": deep}) == f"scenario: arrays and tables nested more than {MAX_DEPTH} levels " \
                                            "deep, the limit"


@pytest.mark.parametrize("key, levels", [("simulation.x", 5000), ("controller.k_x", MAX_DEPTH - 1),
                                         ("a.b.c.d", MAX_DEPTH - 3)])
def test_a_deep_override_is_refused_before_it_is_copied(key, levels):
    """``with_overrides`` counts only the new values' nesting (its base passed the limit): a value nested past the
    limit, counting the key's own tables, is refused with the loaders' message, never copied (no RecursionError)."""
    deep: list = []
    node = deep
    for _ in range(levels):
        node.append([])
        node = node[0]
    base = scenario_from_toml_text(TEXT)
    with pytest.raises(ScenarioError) as info:
        base.with_overrides(**{key: deep})
    assert str(info.value) == f"scenario: arrays and tables nested more than {MAX_DEPTH} levels deep, the limit"


def test_an_integer_of_thousands_of_digits_is_one_line():
    with pytest.raises(ScenarioError) as info:
        scenario_from_toml_text(TEXT.replace("duration = 0.1", "duration = 1" + "0" * 5000))
    assert str(info.value) == f"scenario: invalid TOML: an integer of more than {sys.get_int_max_str_digits()} digits"


# ---- item 9: error lines quote values escaped and short -------------------------------------------------------------
def test_a_huge_unknown_key_gives_a_short_line():
    message = refusal(with_(vehicle={"k" * 100_000: 1.0}))
    assert len(message) < 4 * QUOTE_LIMIT + 200  # the key quoted once, cut, and the list of known keys
    assert message.startswith('scenario.vehicle["kkkk') and '"...]: unknown key' in message


def test_a_key_with_a_newline_cannot_forge_a_line():
    message = refusal(with_(vehicle={"x\nTraceback (most recent call last):": 1.0}))
    assert message.startswith('scenario.vehicle["x\\nTraceback (most recent call last):"]: unknown key')


def test_a_long_unknown_kind_is_quoted_short():
    message = refusal(with_(controller={"kind": "g\n" * 10_000}))
    assert "\n" not in message and len(message) < 400
    assert re.match(r"^scenario\.controller\.kind: unknown controller kind 'g\\ng\\n.*\.\.\.; known kinds: ", message)


def test_a_feedforward_table_above_the_memory_budget_is_refused_at_load():
    # Found by tests/test_fuzz_scenarios.py: the figure-8 at step = 1e-9 s tabulates 1e8 times (MemoryError).
    d = tomllib.loads((ROOT / "scenarios" / "track_figure8.toml").read_text())
    d["simulation"].update(duration=0.05, output_interval=1e-2, step=1e-9)
    message = refusal(d)
    assert message.startswith("scenario.simulation.step: the reference's feed-forward table of 1e+08 times (")
    assert message.endswith(f"the limit is {size_text(MEMORY_BUDGET)} (raise step or shorten duration)")


def test_a_model_whose_linearization_is_singular_is_refused_at_load():
    # Found by tests/test_fuzz_scenarios.py: mass = 1e-300 kg made the figure-8's design raise LinAlgError.
    d = tomllib.loads((ROOT / "scenarios" / "track_figure8.toml").read_text())
    d["simulation"].update(duration=0.05, output_interval=1e-2)
    d["vehicle"]["mass"] = 1e-300
    assert refusal(d).startswith("scenario.controller: kind 'geometric' needs the linear model of prop:FDMM, which "
                                 "is singular to working precision for this model (")
