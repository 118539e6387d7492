"""One definition of every setting: the controller configurations are their own schema (Python and TOML validate
alike and resolve model-dependent defaults in one place), every input error reads ``[<file>: ]<field>: <reason>``,
and the key reference ``docs/scenario-keys.md`` is generated from the models.

Regenerate the reference with ``PYTHONPATH=src python tests/test_schema.py``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cablequad.control import CONTROLLER_CONFIGS, Geometric, GeometricPID, OpenLoop, compile_controller
from cablequad.control import geometric as geo
from cablequad.errors import CablequadInputError, ScenarioError
from cablequad.model.params import Params
from cablequad.model.state import State
from cablequad.scenario import scenario_from_toml_text
from cablequad.scenario.model import ScenarioModel
from cablequad.schema import keys, reference
from cablequad.simulation.loop import run
from cablequad.studies.campaigns.spec import MonteCarloTable
from cablequad.studies.experiment import ExperimentConfig, load_experiment

DOC = Path(__file__).resolve().parents[1] / "docs" / "scenario-keys.md"
THREE = Params(mass=0.5, inertia=[0.557e-2, 0.557e-2, 1.05e-2], link_masses=[0.1, 0.1, 0.2],
               link_lengths=[0.1, 0.2, 0.3])
SCENARIO_3 = """
[vehicle]
mass = 0.5
inertia = [0.557e-2, 0.557e-2, 1.05e-2]
[cable]
link_masses = [0.1, 0.1, 0.2]
link_lengths = [0.1, 0.2, 0.3]
[controller]
kind = "geometric"
gains = "lqr"
[simulation]
duration = 0.01
"""


def generated_reference() -> str:
    header = ("# Scenario and experiment keys\n\nGenerated from the models by `tests/test_schema.py` (run it as a "
              "script to regenerate); do not edit by hand. Units are SI, frames as in the paper (e3 points down).\n\n")
    return header + reference([
        ("Scenario file (`cablequad simulate`, `analyze`, `montecarlo`)", "", ScenarioModel),
        ("The `[montecarlo]` table of a scenario (read by `cablequad montecarlo`)", "montecarlo", MonteCarloTable),
        ("Experiment file (`cablequad experiment`)", "", ExperimentConfig),
    ])


def test_key_reference_is_the_generated_one():
    assert DOC.read_text() == generated_reference(), "regenerate: PYTHONPATH=src python tests/test_schema.py"


def test_every_key_has_a_one_line_doc():
    for model in (*CONTROLLER_CONFIGS, MonteCarloTable, ExperimentConfig,
                  *(f.annotation for f in ScenarioModel.model_fields.values() if isinstance(f.annotation, type))):
        for k in keys(model):
            assert k.doc and "\n" not in k.doc, (model.__name__, k.name)



def test_a_tables_parameters_section_is_generated_from_its_fields():
    """Each table's numpydoc ``Parameters`` (as numpydoc parses it) names every field, with its unit and doc, after
    the hand-written prose; no field is documented a second time by hand."""
    numpydoc = pytest.importorskip("numpydoc.docscrape")  # the `test` extra installs it
    for model in (*CONTROLLER_CONFIGS, MonteCarloTable, ExperimentConfig, ScenarioModel):
        parsed = numpydoc.NumpyDocString(model.__doc__)
        assert parsed["Summary"], model.__name__
        assert [p.name for p in parsed["Parameters"]] == list(model.model_fields), model.__name__
        assert model.__doc__.count("Parameters\n----------") == 1, model.__name__
    k_x = next(p for p in numpydoc.NumpyDocString(Geometric.__doc__)["Parameters"] if p.name == "k_x")
    assert k_x.type == f"number, > 0, default {Geometric().k_x!r}"
    assert k_x.desc == ["Position gain. Unit: N/m."]

# ---- controller configurations: Python and TOML alike --------------------------------------------------------------
def test_python_construction_is_validated_with_the_one_line_error():
    with pytest.raises(ScenarioError, match=r"^controller\.k_x: must be > 0, got -1\.0$"):
        Geometric(k_x=-1.0)
    with pytest.raises(ScenarioError, match=r"^controller\.integral: expected a boolean \(true or false\), got "
                                            r"integer 1$"):
        GeometricPID(integral=1)
    with pytest.raises(ScenarioError, match=r"^controller\.kx: unknown key; did you mean 'k_x'\?$"):
        Geometric(kx=1.0)
    with pytest.raises(ScenarioError, match=r"^controller\.sigma: must be > 0"):
        Geometric().with_(sigma=0.0)


def test_default_link_gains_on_a_three_link_chain_name_controller_k_q():
    """Geometric() used to carry the paper's five k_q, so n = 3 failed inside NumPy."""
    start = State.hanging(3)
    with pytest.raises(CablequadInputError, match=r"^controller\.k_q: required with gains = 'paper' for n = 3"):
        run(THREE, start, Geometric(), duration=0.01, step=1e-3, output_interval=1e-3)
    with pytest.raises(CablequadInputError, match=r"^controller\.k_q: must have one entry per link \(n = 3\), got 2"):
        run(THREE, start, Geometric(k_q=(1.0, 2.0), k_omega=(1.0, 1.0, 1.0)), duration=0.01, step=1e-3,
            output_interval=1e-3)


def test_lqr_from_python_compiles_the_derived_attitude_gains_of_the_toml_path():
    """Geometric(gains="lqr") used to keep k_R = 0.65 from Python; only the TOML path derived them."""
    python = compile_controller(Geometric(gains="lqr"), THREE).cp
    toml = compile_controller(scenario_from_toml_text(SCENARIO_3).controller, THREE).cp
    Kx, _ = geo.translational_gains(Geometric(gains="lqr"), THREE)
    derived = geo.default_attitude_gains(THREE, Kx)
    np.testing.assert_array_equal(python, toml)
    assert (python[geo.H_KR], python[geo.H_KW]) == derived and derived[0] != 0.65


def test_resolved_defaults_are_the_papers_and_hover():
    paper5 = Params(mass=0.5, inertia=[1.0, 1.0, 1.0], link_masses=[0.1] * 5, link_lengths=[0.1] * 5)
    g = Geometric().resolve(paper5)
    assert (g.k_q, g.k_omega, g.k_R, g.k_Omega) == ((11.01, 6.67, 1.97, 0.41, 0.069),
                                                    (0.93, 0.24, 0.032, 0.030, 0.025), 0.65, 0.11)
    assert OpenLoop().resolve(paper5).thrust == paper5.hover_thrust
    assert OpenLoop(thrust=1.0).resolve(paper5).thrust == 1.0


def test_toml_booleans_only(tmp_path):
    text = SCENARIO_3.replace('gains = "lqr"', 'gains = "lqr"\nintegral = 1')
    with pytest.raises(ScenarioError, match=r"^scenario\.controller\.integral: expected a boolean"):
        scenario_from_toml_text(text)


# ---- the experiment file through the same path ---------------------------------------------------------------------
def test_experiment_errors_are_prefixed_by_the_file_and_name_the_case(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[case_I]\nmass = -1.0\n")  # used to be reported as experiment.case_II
    with pytest.raises(CablequadInputError) as info:
        load_experiment(bad)
    assert str(info.value) == f"{bad}: experiment.case_I.mass: must be > 0, got -1.0"
    bad.write_text("[case_I]\nk_x = -1\n")  # used to be accepted
    with pytest.raises(CablequadInputError, match=r": experiment\.case_I\.k_x: must be > 0, got -1$"):
        load_experiment(bad)
    bad.write_text("[case_II]\nk_q = [1.0, 2.0]\n")
    with pytest.raises(CablequadInputError, match=r": experiment\.case_II\.k_q: must have one entry per link"):
        load_experiment(bad)
    bad.write_text("[case_II]\nrate = 100.0\n")  # the experiment sets the rate itself
    with pytest.raises(CablequadInputError, match=r": experiment\.case_II\.rate: unknown key"):
        load_experiment(bad)


def test_experiment_defaults_are_the_shipped_file_s():
    shipped, default = load_experiment(), ExperimentConfig()
    assert shipped.case_II == default.case_II and shipped.case_I == default.case_I
    assert shipped.vehicle == default.vehicle and shipped.cable == default.cable and shipped.timing == default.timing


if __name__ == "__main__":
    DOC.write_text(generated_reference())
    print(f"wrote {DOC}")
