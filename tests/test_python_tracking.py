"""A controller written in Python that follows the scenario's ``[reference]`` (cablequad.control.python): the
reference passed as ``reference=``, ``Reference.at``, the recorded tracking outputs, the refusals."""

import textwrap

import numpy as np
import pytest

import cablequad
from cablequad import ScenarioError, run
from cablequad.control import PythonController
from cablequad.control.tracking import desired_outputs, nominal
from cablequad.flatness import flat_state
from cablequad.simulation.kinds import Horizon
from helpers import ROOT, read_json
from helpers import cablequad as cli

POLICY = "cablequad.control.objects:CompiledPolicy"


@pytest.fixture(scope="module")
def figure8():
    return cablequad.load_scenario(ROOT / "scenarios" / "track_figure8.toml")


def _pair(scenario, rate, duration):
    """The compiled tracking kind at ``rate`` and the python kind flying it as a CompiledPolicy, same settings."""
    config = scenario.controller.model_copy(update={"rate": rate})
    kw = dict(duration=duration, step=1e-3, output_interval=1 / rate, reference=scenario.reference)
    compiled = run(scenario.params, scenario.initial, config, **kw)
    python = run(scenario.params, scenario.initial,
                 PythonController(object=POLICY, rate=rate, options=config.model_dump()), **kw)
    assert compiled.termination.value == python.termination.value == "completed"
    return config, compiled, python


def test_reference_at_is_the_flat_state_of_the_payloads_derivatives(figure8):
    """``Reference.at(t, params)`` is :func:`flat_state` of the curve's orders ``0..2n+4`` at ``t`` with the path's
    heading (the same computation: equal), its ``x`` the ``x_desired`` a tracking run records (the batched flat map
    of the same series: 1e-12 m, round-off), and at t = 0 the scenario's ``from_reference`` start."""
    ref, params = figure8.reference, nominal(figure8.params)
    for t in (0.0, 0.37, 5.0):
        at = ref.at(t, params)
        direct = flat_state(params, ref.curve(np.array([t]), 2 * params.n + 4)[:, 0], b1d=ref.heading)
        assert at.thrust == direct.thrust and np.array_equal(at.moment, direct.moment)
        assert np.array_equal(at.state.pack(), direct.state.pack())
        np.testing.assert_allclose(at.state.x, desired_outputs(params, ref, [t])["x_desired"][0], atol=1e-12)
        np.testing.assert_array_equal(ref.payload_at(t, 2), ref.curve(np.array([t]), 2)[:, 0])
    np.testing.assert_array_equal(ref.at(0.0, figure8.params).state.pack(), figure8.initial.pack())
    with pytest.raises(ValueError, match="bound for 5 links"):
        ref.at(0.0, params.with_(link_masses=[0.1], link_lengths=[0.5]))


def test_the_python_kinds_policy_gives_the_compiled_tracking_inputs_on_its_states(figure8):
    """The built-in tracking law wrapped as ``CompiledPolicy`` and constructed by the python kind with the
    scenario's reference (``reference=``), fed the compiled tracking run's states at its 100 Hz samples, returns
    the inputs that run held, over the whole 12 s figure-8 (past the policy's first 10 s table: it is rebuilt):
    1e-9, the same compiled law on the same state and table nodes; only the integral states' Euler sums may
    round differently."""
    rate = 100.0
    config = figure8.controller.model_copy(update={"rate": rate})
    duration = figure8.simulation.duration
    batch = run(figure8.params, figure8.initial, config, duration=duration, step=1e-3, output_interval=1 / rate,
                reference=figure8.reference)
    law = PythonController(object=POLICY, rate=rate, options=config.model_dump()).python_law(
        figure8.params, None, Horizon(duration=duration, step=1e-3, reference=figure8.reference))
    assert law.controller._reference is figure8.reference
    for i in range(len(batch)):
        f, M = law.start(batch.state(i)) if i == 0 else law(batch.t[i], batch.state(i))
        assert f == pytest.approx(batch.f[i], rel=1e-9, abs=1e-9), i
        np.testing.assert_allclose(M, batch.M[i], rtol=1e-9, atol=1e-9, err_msg=str(i))
    assert law.controller._until >= duration


def test_flown_by_the_python_kind_it_converges_to_the_compiled_tracking_kind(figure8):
    """The two runs differ only by what the hold keeps between samples (the python kind the thrust magnitude
    along the turning -R e3, the compiled kind the inertial vector): first order in the sample period, 2.2 cm at
    100 Hz over 3 s of the figure-8 (bound 4 cm) and at 500 Hz at least 3 times smaller (5 expected). Both
    record the same reference outputs, which the compiled kind computes in the same function: equal."""
    gaps = []
    for rate in (100.0, 500.0):
        _, compiled, python = _pair(figure8, rate, 3.0)
        gaps.append(np.max(np.abs(python.x - compiled.x)))
        for key in ("payload_desired", "x_desired"):
            np.testing.assert_array_equal(python.extra[key], compiled.extra[key])
        assert python.extra["settle_time"] == compiled.extra["settle_time"] == 3.0
    assert 0 < gaps[0] < 4e-2 and gaps[1] < gaps[0] / 3, gaps


def test_the_shipped_tracking_example_follows_the_figure8(tmp_path):
    """``scenarios/examples/python_tracking.toml``: a 30-line PD law with ``Reference.at`` as feed-forward keeps
    the payload within 2.6 mm of the figure-8 (measured; bound 5 mm, about 1 % of the 0.6 m amplitude), and
    ``cablequad simulate`` writes the ``tracking`` block of summary.json from the recorded reference."""
    r = cli("simulate", ROOT / "scenarios" / "examples" / "python_tracking.toml", "--out", tmp_path / "out")
    assert r.returncode == 0, r.stderr
    tracking = read_json(tmp_path / "out" / "summary.json")["tracking"]
    assert tracking["payload_max"] < 5e-3 and tracking["settle_time"] == 3.0
    assert tracking["payload_rms"] <= tracking["payload_max"]


CONTROLLERS = '''
import numpy as np

class NoReference:
    def __init__(self, params):
        self.f = (params.mass + float(np.sum(params.link_masses))) * params.gravity

    def __call__(self, t, state):
        return self.f, np.zeros(3)

class Anything(NoReference):
    def __init__(self, params, **options):
        super().__init__(params)
        self.reference = options["reference"]
'''


def _scenario(tmp_path, obj, options=""):
    (tmp_path / "ctrl.py").write_text(textwrap.dedent(CONTROLLERS))
    text = (ROOT / "scenarios" / "track_figure8.toml").read_text()
    head = text[:text.index("[controller]")]
    path = tmp_path / "s.toml"
    path.write_text(head + f'[controller]\nkind = "python"\nobject = "{obj}"\nrate = 100\n{options}\n'
                    '[simulation]\nduration = 0.1\nstep = 1e-3\n')
    return path


def test_a_controller_that_takes_kwargs_gets_the_reference(tmp_path):
    scenario = cablequad.load_scenario(_scenario(tmp_path, "ctrl.py:Anything"))
    law = scenario.controller.python_law(scenario.params, tmp_path, Horizon(duration=0.1, step=1e-3,
                                                                              reference=scenario.reference))
    assert law.controller.reference is scenario.reference


@pytest.mark.parametrize("obj, options, field, reason", [
    ("ctrl.py:NoReference", "", "scenario.controller.object", "does not take the keyword 'reference'"),
    ("ctrl.py:Anything", "[controller.options]\nreference = 1\n", "scenario.controller.options",
     "rename this option"),
    (POLICY, "", "scenario.controller.object", "needs the rate it is called at"),  # a table needs its times
])
def test_refusals_are_one_line_with_exit_2(tmp_path, obj, options, field, reason):
    r = cli("simulate", _scenario(tmp_path, obj, options), "--out", tmp_path / "out")
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("cablequad: ") and f"{field}: " in lines[0], lines
    assert reason in lines[0], lines


def test_an_infeasible_reference_is_refused_as_the_run_starts(figure8):
    """The same feasibility check as the compiled kinds': a figure-8 fast enough to need a pushing link."""
    path = figure8.reference.path.model_copy(update={"angular_frequency": (16.0, 32.0, 0.0)})
    with pytest.raises(ScenarioError, match=r"^reference: link \d tension reaches 0"):
        run(figure8.params, figure8.initial, PythonController(object=POLICY, rate=100.0, options={"rate": 100.0}),
            duration=1.0, reference=path)
