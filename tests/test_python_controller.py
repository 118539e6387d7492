"""Controllers written in Python (``[controller] kind = "python"``): the contract of cablequad.control.python."""

import textwrap

import numpy as np
import pytest

from cablequad import OpenLoop, ScenarioError, TerminationReason, load_scenario, run, simulate
from cablequad.control import PythonController
from conftest import paper_params, random_state
from helpers import ROOT, cablequad

# A PD law on height and attitude rate, with a moment that depends on the state (so M is exercised too).
PD = '''
import numpy as np

class PD:
    def __init__(self, params, k_x=4.0, k_v=3.0, k_W=0.02):
        self.m = params.mass + float(np.sum(params.link_masses))
        self.g, self.k_x, self.k_v, self.k_W = params.gravity, k_x, k_v, k_W
        self.resets = 0

    def reset(self, state):
        self.resets += 1

    def __call__(self, t, state):
        return self.m * (self.g + self.k_x * state.x[2] + self.k_v * state.v[2]), -self.k_W * state.Omega
'''

SCENARIO = '''
[vehicle]
mass = 0.5
inertia = [0.557e-2, 0.557e-2, 1.05e-2]
[cable]
link_masses = [0.1, 0.1]
link_lengths = [0.2, 0.2]
[initial]
position = [0.0, 0.0, 0.3]
angular_velocity = [0.5, -0.3, 0.2]
[controller]
kind = "python"
object = "{object}"
rate = 100
[controller.options]
k_x = 5.0
[simulation]
duration = 1.0
step = 1e-3
output_interval = 0.02
'''


def _write(tmp_path, code=PD, obj="ctrl.py:PD", name="s.toml"):
    (tmp_path / "ctrl.py").write_text(textwrap.dedent(code))
    path = tmp_path / name
    path.write_text(SCENARIO.format(object=obj))
    return path


def test_a_user_controller_is_the_zero_order_hold_integrated_by_hand(tmp_path):
    """The python kind equals chained batch runs of OpenLoop(f, M) over each 10 ms period, (f, M) computed by the
    same law on the state at the period's start: the compiled open-loop loop is independent of the Python loop,
    and both apply f along -R e3 at every stage, so they agree to round-off."""
    scenario = load_scenario(_write(tmp_path))
    traj = simulate(scenario)
    assert traj.termination is TerminationReason.COMPLETED and len(traj) == 51
    params, state = scenario.params, scenario.initial
    m, g = params.mass + params.link_masses.sum(), params.gravity
    states, inputs = [state], []
    for _ in range(100):
        f, M = m * (g + 5.0 * state.x[2] + 3.0 * state.v[2]), -0.02 * state.Omega
        inputs.append(f)
        state = run(params, state, OpenLoop(thrust=f, moment=M), duration=0.01, step=1e-3).state(-1)
        states.append(state)
    by_hand = states[::2]  # every output interval (2 periods)
    for name in ("x", "v", "R", "Omega", "q", "omega"):
        np.testing.assert_allclose(getattr(traj, name), [getattr(s, name) for s in by_hand], rtol=0, atol=1e-12,
                                   err_msg=name)
    np.testing.assert_allclose(traj.f, inputs[::2] + [traj.f[-1]], rtol=0, atol=1e-12)
    assert traj.t == pytest.approx(np.arange(51) * 0.02, abs=1e-12)


def test_the_object_is_constructed_with_the_options_and_reset_once(tmp_path, monkeypatch):
    """From Python, a "package.module:Name" object: constructed once per run with the options, reset once."""
    (tmp_path / "user_pd_module.py").write_text(PD + "\nMADE = []\n\ndef make(params, **kw):\n"
                                                "    MADE.append(PD(params, **kw))\n    return MADE[-1]\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    config = PythonController(object="user_pd_module:make", rate=50.0, options={"k_v": 2.0})
    params = paper_params()
    traj = run(params, random_state(5, np.random.default_rng(1), spin=0.2), config, duration=0.2, step=1e-3,
               output_interval=0.01, on_slack="continue")  # the random start has rods that push
    import user_pd_module
    assert len(user_pd_module.MADE) == 1 and user_pd_module.MADE[0].k_v == 2.0
    assert user_pd_module.MADE[0].resets == 1
    # zero-order hold at 50 Hz: f changes only every second output sample
    steps = np.flatnonzero(np.diff(traj.f) != 0) + 1
    assert set(steps % 2) == {0} and len(traj) == 21


def test_a_raising_controller_stops_the_run_and_keeps_its_samples(tmp_path):
    code = PD.replace("        return self.m", "        if t >= 0.5 - 1e-9:\n            raise RuntimeError('boom')\n"
                                             "        return self.m")
    path = _write(tmp_path, code)
    traj = simulate(load_scenario(path))
    assert traj.termination is TerminationReason.CONTROLLER_ERROR
    assert traj.message == "RuntimeError: boom at t = 0.5 s"
    assert len(traj) == 25 and traj.t[-1] == pytest.approx(0.48)  # the sample at 0.5 s has no inputs: not kept
    assert np.all(np.isfinite(traj.f)) and traj.t_end == pytest.approx(0.5)
    r = cablequad("simulate", path, "--out", tmp_path / "out")
    assert r.returncode == 1 and "RuntimeError: boom at t = 0.5 s" in r.stderr
    assert (tmp_path / "out" / "trajectory.npz").is_file()


BAD = {
    "missing file": (PD, "nope.py:PD", "file not found"),
    "missing name": (PD, "ctrl.py:PDX", "has no name 'PDX'"),
    "not callable": ("PD = 3\n", "ctrl.py:PD", "is not callable"),
    "instance not callable": ("class PD:\n    def __init__(self, params, **options):\n        pass\n", "ctrl.py:PD",
                              r"which is not callable as \(t, state\)"),
    # the scenario's option k_x is an unexpected keyword
    "constructor raises": (PD.replace("k_x=4.0, ", ""), "ctrl.py:PD", "raised TypeError: .*'k_x'"),
    "wrong return shape": (PD.replace("-self.k_W * state.Omega", "(1.0, 2.0)"), "ctrl.py:PD",
                           r"must return \(f, M\)"),
    "not a pair": (PD.replace("return self.m * (", "return (").replace(", -self.k_W * state.Omega", ""),
                   "ctrl.py:PD", r"must return \(f, M\)"),
    "NaN output": (PD.replace("-self.k_W * state.Omega", "np.full(3, np.nan)"), "ctrl.py:PD",
                   "returned a non-finite input"),
    "call raises": (PD.replace("        return self.m", "        raise KeyError('x')\n        return self.m"),
                    "ctrl.py:PD", "at t = 0 on the initial state raised KeyError"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_a_bad_object_is_one_line_naming_controller_object_and_exit_2(tmp_path, case):
    code, obj, reason = BAD[case]
    path = _write(tmp_path, code, obj)
    with pytest.raises(ScenarioError, match=r"scenario\.controller\.object: .*" + reason):
        simulate(load_scenario(path))
    r = cablequad("simulate", path, "--out", tmp_path / "out")
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("cablequad: ") and "scenario.controller.object: " in lines[0]
    assert not (tmp_path / "out").exists()


def test_rate_is_required_and_a_whole_number_of_steps(tmp_path):
    path = _write(tmp_path)
    for rate, reason in (("", "required"), ("rate = 300", "integer multiple")):
        path.write_text(path.read_text().replace("rate = 100", rate).replace("rate = 300", rate))
        r = cablequad("simulate", path, "--out", tmp_path / "out")
        assert r.returncode == 2 and "scenario.controller.rate" in r.stderr and reason in r.stderr, r.stderr
        path = _write(tmp_path)


def test_the_python_kind_refuses_a_compiled_use_and_another_integrator():
    """(A reference it takes: tests/test_python_tracking.py.)"""
    config = PythonController(object="x.py:C", rate=100.0)
    with pytest.raises(ScenarioError, match="^controller.kind: 'python' runs in the Python loop"):
        from cablequad.control import compile_controller
        compile_controller(config, paper_params())
    with pytest.raises(ScenarioError, match="^simulation.integrator: .*kind .python. runs on .rkmk4. .*dop853"):
        run(paper_params(), random_state(5, np.random.default_rng(0)), config, duration=0.01, integrator="dop853")


def test_the_readme_example_flies_back_to_its_set_point(tmp_path):
    example = ROOT / "scenarios" / "examples" / "python_controller.toml"
    r = cablequad("simulate", example, "--out", tmp_path / "out")
    assert r.returncode == 0, r.stderr
    traj = simulate(load_scenario(example))
    # From 0.5 m off, the PD loop (about 2 rad/s) brings the vehicle within 5 cm of its set point in 10 s.
    assert np.linalg.norm(traj.x[-1]) < 0.05 and np.linalg.norm(traj.x[0]) == pytest.approx(0.5)


def test_the_readme_shows_the_example_controller_file_as_it_is():
    readme = (ROOT / "README.md").read_text()
    code = (ROOT / "scenarios" / "examples" / "my_controller.py").read_text()
    assert f"```python\n{code}```" in readme
    assert len(code.splitlines()) <= 30  # short enough to read at a glance
