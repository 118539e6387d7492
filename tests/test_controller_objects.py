"""The built-in compiled controllers as Python objects (cablequad.control.objects.CompiledPolicy)."""

import numpy as np
import pytest

import cablequad
from cablequad import GeometricPID, LinearSimplified, Simulator, run
from cablequad.control import PythonController
from cablequad.control.objects import CompiledPolicy

RATE = 100.0  # Hz: the environments' action rate


def _paper(rate=RATE):
    scenario = cablequad.load_scenario("scenarios/paper_5link.toml")
    return scenario, scenario.controller.model_copy(update={"rate": rate})


def _compare_on_the_batch_samples(scenario, config, duration=3.0):
    batch = run(scenario.params, scenario.initial, config, duration=duration, step=1e-3, output_interval=1 / RATE)
    assert batch.termination.value == "completed"
    policy = CompiledPolicy(scenario.params, config)
    policy.reset(scenario.initial)
    for i in range(len(batch)):
        f, M = policy(batch.t[i], batch.state(i))
        # 1e-9: the law is the same compiled code on the same state; only z's Euler sums may round differently
        assert f == pytest.approx(batch.f[i], rel=1e-9, abs=1e-9), i
        np.testing.assert_allclose(M, batch.M[i], rtol=1e-9, atol=1e-9, err_msg=str(i))
    return policy


def test_policy_on_the_compiled_runs_states_gives_its_held_inputs():
    """Fed the states of the compiled kind's run with ``rate`` at its samples, the object returns the inputs that
    run held (the paper's gains without the integral terms): the same compiled law, to round-off."""
    scenario, paper = _paper()
    _compare_on_the_batch_samples(scenario, paper.model_copy(update={"integral": False}))


def test_policy_integrates_the_integral_states_as_the_zero_order_hold():
    """With both integral terms on, the object's forward-Euler z gives the compiled run's inputs at the second
    sample, after one Euler step of z (a 0.01 s run: one chunk of the compiled loop; whole runs in the next test)."""
    scenario, paper = _paper()
    policy = _compare_on_the_batch_samples(scenario, paper, duration=0.01)
    assert np.any(policy.z != 0.0)


@pytest.mark.parametrize("config", ["geometric", "geometric_pid"])
def test_policy_gives_the_held_inputs_of_a_run_with_integral_states(config):
    """Over a whole run with integral states (several chunks) the object and the compiled kind agree."""
    scenario, paper = _paper()
    _compare_on_the_batch_samples(scenario, paper if config == "geometric" else GeometricPID(rate=RATE))


def _gap_to_the_compiled_kind(rate, duration=3.0):
    scenario, paper = _paper(rate)
    paper = paper.model_copy(update={"integral": False})
    batch = run(scenario.params, scenario.initial, paper, duration=duration, step=1e-3, output_interval=1 / rate)
    policy = CompiledPolicy(scenario.params, paper)
    sim = Simulator(scenario)
    state = sim.reset()
    policy.reset(state)
    for _ in range(int(round(duration * rate))):
        state = sim.step(*policy(sim.t, state), 1 / rate)
    traj = sim.trajectory()
    assert len(traj) == len(batch)
    return np.max(np.abs(traj.x - batch.x))


def test_flown_by_the_simulator_it_converges_to_the_compiled_kind_as_the_rate_grows():
    """Through the Simulator the object flies the paper's example as the compiled kind with the same ``rate``, up to
    the one difference between them: the Simulator holds f along the turning -R e3, the compiled loop the
    inertial vector -f R e3 (compared without the integral terms, to see that difference alone). That difference
    is first order in the sample period: 1.5 cm at 100 Hz on this swinging start (bound 3 cm), and at 500 Hz at
    least 3 times smaller (5 expected)."""
    gap100 = _gap_to_the_compiled_kind(100.0)
    gap500 = _gap_to_the_compiled_kind(500.0)
    assert 0 < gap100 < 3e-2
    assert gap500 < gap100 / 3, (gap100, gap500)


def test_a_controller_table_builds_the_same_policy_as_its_configuration():
    """``CompiledPolicy(params, **table)`` (the python kind's options) is the configuration's policy."""
    scenario, paper = _paper()
    table = paper.model_dump()
    a = CompiledPolicy(scenario.params, **table)
    b = CompiledPolicy(scenario.params, paper)
    fa, Ma = a(0.0, scenario.initial)
    fb, Mb = b(0.0, scenario.initial)
    assert fa == fb and np.array_equal(Ma, Mb)


def test_reset_forgets_the_integral_states():
    scenario, paper = _paper()
    policy = CompiledPolicy(scenario.params, paper)
    first = policy(0.0, scenario.initial)
    policy(0.5, scenario.initial)
    policy(1.0, scenario.initial)
    policy.reset(scenario.initial)
    again = policy(0.0, scenario.initial)
    assert first[0] == again[0] and np.array_equal(first[1], again[1])


def test_refusals():
    scenario, paper = _paper()
    with pytest.raises(ValueError, match="simplified"):
        CompiledPolicy(scenario.params, LinearSimplified())
    with pytest.raises(ValueError, match="not both"):
        CompiledPolicy(scenario.params, paper, kind="geometric")
    policy = CompiledPolicy(scenario.params, paper)
    policy(1.0, scenario.initial)
    with pytest.raises(ValueError, match="before the last call"):
        policy(0.5, scenario.initial)


def test_the_python_kind_flies_it_by_name_as_the_simulator_loop_does():
    """``object = "cablequad.control.objects:CompiledPolicy"`` with the controller's keys as options is the same
    Python loop as stepping the Simulator by hand with the object: identical states."""
    scenario, paper = _paper()
    options = {"kind": "geometric", "gains": "paper", "integral": False}
    traj = run(scenario.params, scenario.initial, PythonController(
        object="cablequad.control.objects:CompiledPolicy", rate=RATE, options=options),
        duration=1.0, step=1e-3, output_interval=1 / RATE)
    policy = CompiledPolicy(scenario.params, **options)
    sim = Simulator(scenario)
    state = sim.reset()
    policy.reset(state)
    for _ in range(100):
        state = sim.step(*policy(sim.t, state), 1 / RATE)
    np.testing.assert_array_equal(sim.trajectory().x, traj.x)
