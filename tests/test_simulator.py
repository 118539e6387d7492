"""The stepping simulator (cablequad.Simulator): the batch loop's plant, one call at a time."""

import numpy as np
import pytest

import cablequad
from cablequad import OpenLoop, Simulator, run
from cablequad.model.state import State
from conftest import paper_params, random_state

ROOT_SCENARIO = "scenarios/paper_5link_open_loop.toml"


def _sim(params=None, initial=None, step=1e-3, on_slack="stop"):
    params = paper_params() if params is None else params
    return Simulator.of(params, State.hanging(params.n) if initial is None else initial, step, on_slack)


def test_constant_inputs_are_the_batch_open_loop_run_bit_for_bit():
    """Held (f, M) over 5-step calls is the batch run of OpenLoop(f, M) sampled every 5 steps: same compiled
    RKMK4 on the same inputs, so the states agree to round-off (they are in fact identical)."""
    params = paper_params()
    initial = random_state(5, np.random.default_rng(3), spin=0.5)
    f, M = 1.1 * params.hover_thrust, np.array([1e-3, -2e-3, 5e-4])
    # the random start has rods that push: both paths integrate the rigid-rod model on
    batch = run(params, initial, OpenLoop(thrust=f, moment=M), duration=0.5, step=1e-3, output_interval=5e-3,
                on_slack="continue")
    sim = _sim(params, initial, on_slack="continue")
    sim.reset()
    for _ in range(100):
        sim.step(f, M, 5e-3)
    traj = sim.trajectory()
    assert len(traj) == len(batch) and traj.t == pytest.approx(batch.t, abs=1e-12)
    for name in ("x", "v", "R", "Omega", "q", "omega", "work"):
        np.testing.assert_allclose(getattr(traj, name), getattr(batch, name), rtol=0, atol=1e-12, err_msg=name)
    # inputs as applied from each sample on (the last sample's are not applied yet)
    np.testing.assert_allclose(traj.u[:-1], batch.u[:-1], rtol=0, atol=1e-12)
    np.testing.assert_allclose(traj.M[:-1], batch.M[:-1], rtol=0, atol=0)
    np.testing.assert_allclose(traj.tension[:-1], batch.tension[:-1], rtol=1e-12)  # the same solve on them
    np.testing.assert_allclose(traj.extra["slack_intervals"], batch.extra["slack_intervals"], rtol=0, atol=1e-12)
    assert np.isnan(traj.f[-1])
    assert sim.t == pytest.approx(0.5, abs=1e-12)
    np.testing.assert_array_equal(sim.state.x, traj.x[-1])


def test_the_scenario_constructor_takes_its_model_initial_state_and_step():
    scenario = cablequad.load_scenario(ROOT_SCENARIO)
    sim = Simulator(scenario)
    assert sim.h == scenario.simulation.step and sim.params is scenario.params
    np.testing.assert_array_equal(sim.reset().q, scenario.initial.q)


def test_inputs_changing_between_calls_match_runs_chained_by_hand():
    """Two calls with different inputs are two batch runs, the second from the first's final state."""
    params = paper_params()
    initial = random_state(5, np.random.default_rng(4), spin=0.3)
    f1, M1, f2, M2 = 9.0, np.array([0.0, 1e-3, 0.0]), 10.5, np.array([-1e-3, 0.0, 2e-3])
    kw = dict(step=1e-3, on_slack="continue")  # the random start has rods that push
    first = run(params, initial, OpenLoop(thrust=f1, moment=M1), duration=0.02, **kw)
    second = run(params, first.state(-1), OpenLoop(thrust=f2, moment=M2), duration=0.03, **kw)
    sim = _sim(params, initial, on_slack="continue")
    sim.step(f1, M1, 0.02)
    end = sim.step(f2, M2, 0.03)
    for name in ("x", "v", "R", "Omega", "q", "omega"):
        np.testing.assert_allclose(getattr(end, name), getattr(second, name)[-1], rtol=0, atol=1e-12)
    assert sim.trajectory().t == pytest.approx([0.0, 0.02, 0.05], abs=1e-12)


def test_dt_must_be_a_whole_number_of_steps():
    sim = _sim()
    for bad in (1.5e-3, 0.0, -1e-3, 4e-4):
        with pytest.raises(ValueError, match="not a positive whole number of steps"):
            sim.step(9.81, (0, 0, 0), bad)
    sim.step(9.81, (0, 0, 0), 0.003)  # 3 steps: decimal round-off is forgiven
    assert sim.t == pytest.approx(0.003, abs=1e-15)


def test_reset_starts_again_and_clears_the_record():
    params = paper_params()
    sim = _sim(params)
    sim.step(12.0, (0, 0, 0), 0.01)
    other = random_state(5, np.random.default_rng(5))
    back = sim.reset(other)
    assert sim.t == 0.0 and len(sim.trajectory()) == 1
    np.testing.assert_array_equal(back.omega, other.omega)
    with pytest.raises(ValueError, match="links"):
        sim.reset(State.hanging(2))


def test_returned_states_are_read_only_snapshots():
    sim = _sim()
    s0 = sim.reset()
    s1 = sim.step(15.0, (0, 0, 0), 0.01)
    assert not s1.x.flags.writeable and not s1.q.flags.writeable
    assert s0.x[2] == 0.0 and s1.x[2] < 0.0  # thrust above hover lifts (e3 down); s0 is not overwritten


def test_a_nonfinite_state_raises_with_the_time_and_keeps_the_last_finite_one():
    sim = _sim()
    sim.step(9.81, (0, 0, 0), 0.004)
    with pytest.raises(FloatingPointError, match=r"non-finite state at t = 0\.005 s"):
        sim.step(np.nan, (0, 0, 0), 0.003)
    assert sim.t == pytest.approx(0.004) and np.all(np.isfinite(sim.state.x))
    with pytest.raises(FloatingPointError, match="reset"):
        sim.step(9.81, (0, 0, 0), 0.001)
    traj = sim.trajectory()
    assert traj.termination.value == "nonfinite_state" and len(traj) == 2
    sim.reset()
    sim.step(9.81, (0, 0, 0), 0.001)
