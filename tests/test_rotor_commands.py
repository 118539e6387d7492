"""Rotor thrusts as commands: ``Simulator.step_rotors`` and a Python controller with ``output = "rotors"``, through
the rotor model of cablequad.simulation.rotors (allocation, per-rotor saturation, first-order motor lag)."""

import textwrap

import numpy as np
import pytest

import cablequad
from cablequad import ScenarioError, Simulator, run
from cablequad.control import PythonController
from cablequad.model.dynamics.fast import pack_params
from cablequad.model.state import State
from cablequad.simulation.integrators import make_workspace
from cablequad.simulation.kinds import DIAG_SIZE
from cablequad.simulation.loop import HOLD_SIZE, steps_for
from cablequad.simulation.rotors import ROTOR_INPUT, Rotors, allocation_inverse, set_command
from cablequad.simulation.samples import Samples
from conftest import paper_params, random_state
from helpers import cablequad as cli

IDEAL = Rotors(tau=0.0, thrust_min=0.0, thrust_max=100.0)  # no lag, limits far from the commands below


def _wrenches(params, count, seed=0):
    """Thrusts near hover and small moments: every rotor thrust between about 1 and 3 N (inside the limits)."""
    rng = np.random.default_rng(seed)
    f = params.hover_thrust * (1.0 + 0.1 * rng.uniform(-1, 1, count))
    M = 0.02 * rng.uniform(-1, 1, (count, 3))
    return f, M


def test_ideal_rotors_give_the_wrench_of_their_allocation():
    """With no lag and no saturation, commanding ``B^-1 [f; M]`` is holding ``(f, M)``: the same RKMK4 on the
    wrench ``B B^-1 [f; M]``, equal to it to round-off (1e-15 relative), so the states agree to 1e-12 after 0.5 s
    of 50 different commands on a swinging 5-link chain."""
    params = paper_params()
    initial = random_state(5, np.random.default_rng(1), spin=0.5)
    # the random swing may push a rod: the rigid-rod model goes on (both runs alike)
    wrench = Simulator.of(params, initial, on_slack="continue")
    rotors = Simulator.of(params, initial, on_slack="continue", rotors=IDEAL)
    for f, M in zip(*_wrenches(params, 50)):
        wrench.step(f, M, 0.01)
        rotors.step_rotors(IDEAL.allocate(f, M), 0.01)
    a, b = wrench.trajectory(), rotors.trajectory()
    np.testing.assert_allclose(b.x, a.x, rtol=0, atol=1e-12)
    np.testing.assert_allclose(b.q, a.q, rtol=0, atol=1e-12)
    np.testing.assert_allclose(b.f[:-1], a.f[:-1], rtol=1e-13)  # the recorded produced wrench is the held one
    np.testing.assert_allclose(b.M[:-1], a.M[:-1], rtol=0, atol=1e-15)


def _schedule(rotors, commands, tick, h):
    """The compiled batch loop of the ``rotor_input`` kind over the same schedule (law at every stage): final
    state."""
    params = paper_params()
    state = State.hanging(5)
    cp = rotors.make_cp(commands[0])
    y = state.pack()
    every = int(round(tick / h))
    P, ws = pack_params(params), make_workspace(5, 0, 0)
    outs = Samples.empty(2, 5, 0)
    K = every * len(commands)
    for j, T in enumerate(commands):
        if j:
            set_command(cp, rotors.saturate(T), j * tick)
        k = j * every
        status, _ = steps_for(ROTOR_INPUT.code)(k, k + every, K, h, y, np.zeros(0), np.zeros(1), P, 5, cp, 0,
                                                10 ** 9, np.zeros(HOLD_SIZE), np.full(DIAG_SIZE, np.nan), ws, outs)
        assert status == 0
    return y


def test_the_motor_lag_is_its_closed_form_at_every_stage():
    """A lagged rotor set (tau = 50 ms) under changing commands: the recorded produced thrust at each sample is
    the closed form ``T_cmd + (T_0 - T_cmd) exp(-s / tau)`` from the last change (1e-12 N, round-off of exp), and
    the states are the compiled batch loop's of the same kind (the law at every RKMK4 stage): identical code on
    identical inputs, equal to 1e-13 after 0.6 s."""
    rotors = Rotors(tau=0.05)
    params = paper_params()
    hover = params.hover_thrust / 4
    commands = [np.full(4, hover), np.full(4, 1.3 * hover), np.array([1.1, 0.9, 1.0, 1.0]) * hover]
    sim = Simulator.of(params, State.hanging(5), rotors=rotors)
    for T in commands:
        for _ in range(20):  # each command held 0.2 s over twenty 10 ms calls: the lag continues across calls
            sim.step_rotors(T, 0.01)
    traj = sim.trajectory()
    t = traj.t[:-1]
    T_now = np.tile(commands[0], (t.size, 1))
    for j in (1, 2):
        s = t - 0.2 * j
        on = s >= -1e-12
        start = commands[j - 1] + (commands[j - 2] - commands[j - 1]) * np.exp(-0.2 / rotors.tau) if j == 2 \
            else commands[0]
        T_now[on] = commands[j] + (start - commands[j]) * np.exp(-s[on, None] / rotors.tau)
    np.testing.assert_allclose(traj.f[:-1], T_now.sum(axis=1), rtol=0, atol=1e-12)
    np.testing.assert_allclose(traj.M[:-1], (rotors.B @ T_now.T).T[:, 1:], rtol=0, atol=1e-12)
    y = _schedule(rotors, commands, 0.2, 1e-3)
    np.testing.assert_allclose(sim.state.pack(), y, rtol=0, atol=1e-13)


def test_each_rotor_saturates_on_its_own():
    """Commands beyond the limits are clipped per rotor: 8 N on a 6 N rotor gives 6 N, -1 N gives 0 (no lag)."""
    rotors = Rotors(tau=0.0)
    sim = Simulator.of(paper_params(), State.hanging(5), rotors=rotors)
    sim.step_rotors([8.0, -1.0, 2.0, 2.0], 0.01)
    traj = sim.trajectory()
    assert traj.f[0] == pytest.approx(6.0 + 0.0 + 2.0 + 2.0, abs=1e-15)
    np.testing.assert_allclose(traj.M[0], rotors.B[1:] @ [6.0, 0.0, 2.0, 2.0], rtol=0, atol=1e-15)


PD = '''
import numpy as np
from cablequad.simulation.rotors import allocation_inverse

class PD:
    def __init__(self, params, k_x=4.0, k_v=3.0, k_W=0.02):
        self.m = params.mass + float(np.sum(params.link_masses))
        self.g, self.k_x, self.k_v, self.k_W = params.gravity, k_x, k_v, k_W

    def __call__(self, t, state):
        return self.m * (self.g + self.k_x * state.x[2] + self.k_v * state.v[2]), -self.k_W * state.Omega

class PDRotors(PD):
    def __call__(self, t, state):
        f, M = super().__call__(t, state)
        return allocation_inverse() @ np.concatenate([[f], M])

class Bad(PD):
    def __call__(self, t, state):
        return [1.0, 2.0, 3.0] if t > 0.05 else np.ones(4)
'''


def _python(tmp_path, name, **config):
    (tmp_path / "pd.py").write_text(textwrap.dedent(PD))
    return PythonController(object=f"pd.py:{name}", rate=100.0, **config)


def test_a_rotor_controller_flies_as_its_wrench_form_with_ideal_rotors(tmp_path):
    """The python kind with ``output = "rotors"`` and ideal rotors (tau = 0, limits far off) flies the wrench
    controller it allocates: 1e-12 m, round-off of ``B B^-1`` (as above) over 1 s."""
    params = paper_params()
    initial = random_state(5, np.random.default_rng(4), spin=0.5)
    # on_slack: the random swing may push a rod; the rigid-rod model goes on (both runs alike)
    kw = dict(duration=1.0, step=1e-3, output_interval=0.01, base_dir=tmp_path, on_slack="continue")
    a = run(params, initial, _python(tmp_path, "PD"), **kw)
    b = run(params, initial, _python(tmp_path, "PDRotors", output="rotors",
                                     rotors={"tau": 0.0, "thrust_max": 100.0}), **kw)
    assert a.termination.value == b.termination.value == "completed"
    np.testing.assert_allclose(b.x, a.x, rtol=0, atol=1e-12)
    np.testing.assert_allclose(b.f, a.f, rtol=1e-12)


def test_a_lagged_rotor_controller_lags_behind_the_wrench_form(tmp_path):
    """With the paper's rotors (20 ms lag) the same controller flies differently (more than 1 mm off over 1 s):
    the lag is in the loop."""
    params = paper_params()
    initial = random_state(5, np.random.default_rng(4), spin=0.5)
    # on_slack: the random swing may push a rod; the rigid-rod model goes on (both runs alike)
    kw = dict(duration=1.0, step=1e-3, output_interval=0.01, base_dir=tmp_path, on_slack="continue")
    a = run(params, initial, _python(tmp_path, "PD"), **kw)
    b = run(params, initial, _python(tmp_path, "PDRotors", output="rotors"), **kw)
    assert np.max(np.abs(b.x - a.x)) > 1e-3


def test_a_bad_rotor_return_stops_the_run_or_is_refused(tmp_path):
    """Three numbers at t > 0.05 s stop the run (controller_error, samples kept); at t = 0 the check is the
    one-line ``controller.object`` refusal, exit 2 from the command line."""
    params = paper_params()
    traj = run(params, State.hanging(5), _python(tmp_path, "Bad", output="rotors"), duration=0.2,
               output_interval=0.01, base_dir=tmp_path)
    assert traj.termination.value == "controller_error" and "four rotor thrusts" in traj.message
    assert len(traj) == 6 and traj.t[-1] == pytest.approx(0.05)
    with pytest.raises(ScenarioError, match=r"^controller.object: .*must return the four rotor thrusts"):
        run(params, State.hanging(5), _python(tmp_path, "PD", output="rotors"), duration=0.2, base_dir=tmp_path)
    scenario = tmp_path / "s.toml"
    scenario.write_text('vehicle = {mass = 0.5, inertia = [0.557e-2, 0.557e-2, 1.05e-2]}\n'
                        'cable = {link_masses = [0.1, 0.1], link_lengths = [0.2, 0.2]}\n'
                        'controller = {kind = "python", object = "pd.py:PD", rate = 100, output = "rotors"}\n'
                        'simulation = {duration = 0.1}\n')
    r = cli("simulate", scenario, "--out", tmp_path / "out")
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1 and "scenario.controller.object: " in lines[0], r.stderr
    assert "four rotor thrusts" in lines[0]


def test_a_rotor_table_needs_the_rotor_output():
    with pytest.raises(cablequad.CablequadInputError, match=r"controller.rotors: .*output = 'rotors'"):
        cablequad.scenario_from_dict({
            "vehicle": {"mass": 0.5, "inertia": [0.557e-2, 0.557e-2, 1.05e-2]},
            "cable": {"link_masses": [0.1], "link_lengths": [0.2]},
            "controller": {"kind": "python", "object": "x.py:C", "rate": 100, "rotors": {"tau": 0.0}},
            "simulation": {"duration": 0.1}})
    assert np.allclose(allocation_inverse() @ Rotors().B, np.eye(4))
