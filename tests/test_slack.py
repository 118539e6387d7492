"""A rod in compression: the run stops (``cable_slack``) or, under ``on_slack = "continue"``, logs the intervals.

The closed-form case is the single pendulum under a free quadrotor at hover thrust with ``R = I``: the relative
coordinate ``l q`` is then a pendulum of the reduced mass ``mu = m m_1 / (m + m_1)`` in the uniform field
``g' = g (m + m_1) / m`` (``mu d2r/dt2 = mu g' e3 - T q``), so released from the bottom with ``l w0^2 = k g'`` its
tension ``T = mu (g' cos(theta) + l thetadot^2) = mu g' (3 cos(theta) - 2 + k)`` crosses zero at
``cos(theta*) = (2 - k) / 3``, at the time ``t* = int_0^theta* dtheta / thetadot`` (energy:
``thetadot^2 = w0^2 - 2 (g' / l) (1 - cos(theta))``).
"""

import json
import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import quad

from cablequad.control import OpenLoop, PythonController
from cablequad.model.dynamics.fast import pack_params, slack_tolerance
from cablequad.model.params import Params
from cablequad.model.state import State
from cablequad.simulation.loop import run
from cablequad.simulation.stepper import CableSlackError, Simulator
from cablequad.simulation.trajectory import TerminationReason, Trajectory
from conftest import random_params
from helpers import cablequad, read_json

H = 1e-3
K = 3.5  # l w0^2 / g': the swing passes 90 deg (k > 2) but not over the top (k < 5)
# The stages of a step are spaced h / 2 apart, so the stage that finds the compression is at most h / 2 after the
# crossing; the stage points carry the tableau's O(h^2) local error, a few microseconds of crossing time.
STAGE_SLOP = 1e-5


def _swing(k=K, quad_mass=0.5, m1=0.1, length=0.4):
    p = Params(mass=quad_mass, inertia=[0.01, 0.01, 0.02], link_masses=[m1], link_lengths=[length], gravity=9.81)
    g_rel = p.gravity * p.M00 / p.mass
    w0 = np.sqrt(k * g_rel / length)
    s0 = State(x=np.zeros(3), v=np.zeros(3), R=np.eye(3), Omega=np.zeros(3), q=[[0.0, 0.0, 1.0]],
               omega=[[0.0, w0, 0.0]])

    def rate(th):
        return np.sqrt(w0 ** 2 - 2.0 * g_rel / length * (1.0 - np.cos(th)))

    theta_star = np.arccos((2.0 - k) / 3.0)
    theta_max = np.arccos(1.0 - k / 2.0)
    t_star = quad(lambda th: 1.0 / rate(th), 0.0, theta_star, epsabs=1e-13, epsrel=1e-13)[0]
    # back through theta* after the turning point theta_max; theta = theta_max - s^2 removes the 1/sqrt there
    c = 2.0 * g_rel / length

    def dt_ds(s):  # its limit at s = 0 is 2 / sqrt(c sin(theta_max))
        return 2.0 * s / np.sqrt(c * (np.cos(theta_max - s * s) - np.cos(theta_max))) if s > 0 else 2.0 / np.sqrt(
            c * np.sin(theta_max))

    t_back = t_star + 2.0 * quad(dt_ds, 0.0, np.sqrt(theta_max - theta_star), epsabs=1e-13, epsrel=1e-13)[0]
    return p, s0, t_star, t_back


def test_the_swing_stops_when_the_closed_form_tension_crosses_zero_with_the_exact_message():
    p, s0, t_star, _ = _swing()
    traj = run(p, s0, OpenLoop(), duration=2.0, step=H, output_interval=1e-2)
    assert traj.termination is TerminationReason.CABLE_SLACK
    assert t_star - STAGE_SLOP <= traj.t_end <= t_star + H / 2 + STAGE_SLOP
    assert traj.message == f"cable went slack: link 1 at t = {traj.t_end:.6g} s"
    assert re.fullmatch(r"cable went slack: link 1 at t = \d\.\d+ s", traj.message)
    # everything before is kept: the samples up to the start of the step that found it, all taut
    assert traj.t[-1] <= traj.t_end < traj.t[-1] + 1e-2 + H
    assert np.all(traj.tension > 0.0) and np.all(np.isfinite(traj.x))


def test_the_swing_logs_its_slack_intervals_under_continue():
    p, s0, t_star, t_back = _swing()
    traj = run(p, s0, OpenLoop(), duration=1.5, step=H, output_interval=H, on_slack="continue")
    assert traj.termination is TerminationReason.COMPLETED and traj.t_end == 1.5
    iv = traj.extra["slack_intervals"]
    assert iv.shape[1] == 3 and np.all(iv[:, 2] == 1.0)
    # the start is the first compressed stage, the end the start of the first step with none
    assert t_star - STAGE_SLOP <= iv[0, 0] <= t_star + H / 2 + STAGE_SLOP
    assert t_back - STAGE_SLOP <= iv[0, 1] <= t_back + H + STAGE_SLOP
    assert np.all(iv[1:, 0] > iv[:-1, 1]) and np.all(iv[:, 1] > iv[:, 0])  # disjoint, in order
    # every sample the rigid rod pushes at lies in an interval (the rod model goes on: it is not a cable there)
    pushed = traj.t[traj.tension[:, 0] < -1e-9]  # 1e-9 N: far above round-off, far below a step's change
    assert pushed.size > 0
    assert all(np.any((iv[:, 0] <= t + 1e-12) & (t <= iv[:, 1] + 1e-12)) for t in pushed)


def test_dop853_checks_at_the_samples():
    p, s0, t_star, _ = _swing()
    traj = run(p, s0, OpenLoop(), duration=1.0, step=H, output_interval=H, integrator="dop853")
    assert traj.termination is TerminationReason.CABLE_SLACK
    assert t_star <= traj.t_end <= t_star + H  # the first sample past the crossing
    assert traj.t[-1] == pytest.approx(traj.t_end) and traj.tension[-1, 0] < 0.0 <= traj.tension[:-1].min()


def test_a_flipped_quadrotor_thrusting_down_compresses_the_hanging_chain_at_once():
    # R = rotation by pi about e1: the thrust -f R e3 = +f e3 pushes the quadrotor down into the chain. The chain
    # at rest moves as one body, so (as for an upward thrust) each rod carries -f / M00 times the mass below it.
    p = Params(mass=0.6, inertia=[0.01, 0.01, 0.02], link_masses=[0.05, 0.2, 0.1], link_lengths=[0.2, 0.1, 0.3])
    flipped = State(x=np.zeros(3), v=np.zeros(3), R=np.diag([1.0, -1.0, -1.0]), Omega=np.zeros(3),
                    q=[[0.0, 0.0, 1.0]] * 3, omega=np.zeros((3, 3)))
    f = 0.5 * p.hover_thrust
    traj = run(p, flipped, OpenLoop(thrust=f), duration=1.0, step=H)
    assert traj.termination is TerminationReason.CABLE_SLACK
    assert traj.message == "cable went slack: link 1 at t = 0 s" and traj.t_end == 0.0  # the most compressed
    assert len(traj) == 1
    np.testing.assert_allclose(traj.tension[0], -f / p.M00 * p.tail_masses, rtol=1e-12)


def test_the_message_names_the_compressed_link():
    # Hover, at rest, the last link inverted above its mass: rods 1 and 2 pull, rod 3 pushes.
    p = Params(mass=0.6, inertia=[0.01, 0.01, 0.02], link_masses=[0.05, 0.05, 0.1], link_lengths=[0.2, 0.2, 0.3])
    s0 = State(x=np.zeros(3), v=np.zeros(3), R=np.eye(3), Omega=np.zeros(3),
               q=[[0.0, 0.0, 1.0], [0.0, 0.0, 1.0], [0.0, 0.0, -1.0]], omega=np.zeros((3, 3)))
    traj = run(p, s0, OpenLoop(), duration=0.1, step=H)
    assert traj.tension[0, 0] > 0 and traj.tension[0, 1] > 0 and traj.tension[0, 2] < 0
    assert traj.message == "cable went slack: link 3 at t = 0 s"


@settings(max_examples=25)
@given(n=st.integers(1, 6), seed=st.integers(0, 2 ** 32 - 1))
def test_a_free_falling_chain_does_not_trip_the_check(n, seed):
    # f = 0, no disturbance, no link rotation: every body falls at g, the exact tensions are 0 in any shape, and
    # the computed ones are round-off (g q1.e3 - q1.F0 / m does not cancel exactly) which must not stop the run.
    rng = np.random.default_rng(seed)
    p = random_params(n, rng, disturbances=False)
    q = rng.normal(size=(n, 3))
    q /= np.linalg.norm(q, axis=1)[:, None]
    s0 = State(x=rng.normal(size=3), v=rng.normal(size=3), R=np.eye(3), Omega=rng.normal(size=3), q=q,
               omega=np.zeros((n, 3)))
    traj = run(p, s0, OpenLoop(thrust=0.0), duration=0.3, step=H, output_interval=1e-2)
    assert traj.termination is TerminationReason.COMPLETED, traj.message
    tol = slack_tolerance(np.ascontiguousarray(s0.pack()), np.zeros(3), pack_params(p), n)
    assert np.max(np.abs(traj.tension)) <= tol


def _hover_controller(tmp_path):
    (tmp_path / "hover.py").write_text("class Hover:\n    def __init__(self, params):\n"
                                       "        self.f = params.hover_thrust\n"
                                       "    def __call__(self, t, state):\n        return self.f, (0.0, 0.0, 0.0)\n")
    return PythonController(object="hover.py:Hover", rate=100.0)


def test_the_python_loop_stops_and_logs_as_the_compiled_loop(tmp_path):
    p, s0, _, _ = _swing()
    compiled = run(p, s0, OpenLoop(), duration=1.0, step=H, output_interval=1e-2)
    python = run(p, s0, _hover_controller(tmp_path), duration=1.0, step=H, output_interval=1e-2, base_dir=tmp_path)
    assert python.termination is TerminationReason.CABLE_SLACK
    assert python.message == compiled.message and python.t_end == compiled.t_end
    np.testing.assert_allclose(python.tension, compiled.tension[:len(python)], rtol=1e-12)
    kw = dict(duration=0.5, step=H, output_interval=1e-2, on_slack="continue")
    a = run(p, s0, OpenLoop(), **kw).extra["slack_intervals"]
    b = run(p, s0, _hover_controller(tmp_path), base_dir=tmp_path, **kw).extra["slack_intervals"]
    np.testing.assert_allclose(b, a, rtol=0, atol=1e-12)


def test_the_simulator_raises_a_floating_point_error_subclass_and_records_the_stop():
    p, s0, t_star, _ = _swing()
    sim = Simulator.of(p, s0, H)
    with pytest.raises(CableSlackError, match=r"cable went slack: link 1 at t = ") as info:
        for _ in range(200):
            sim.step(p.hover_thrust, np.zeros(3), 0.01)
    assert isinstance(info.value, FloatingPointError)  # what the environments catch to end an episode
    assert sim.t <= t_star + STAGE_SLOP
    with pytest.raises(FloatingPointError, match="reset"):
        sim.step(p.hover_thrust, np.zeros(3), 0.01)
    traj = sim.trajectory()
    assert traj.termination is TerminationReason.CABLE_SLACK and traj.message == str(info.value)
    cont = Simulator.of(p, s0, H, on_slack="continue")
    for _ in range(50):
        cont.step(p.hover_thrust, np.zeros(3), 0.01)
    iv = cont.trajectory().extra["slack_intervals"]
    assert t_star - STAGE_SLOP <= iv[0, 0] <= t_star + H / 2 + STAGE_SLOP


SWING_TOML = """
[vehicle]
mass = 0.5
inertia = [0.01, 0.01, 0.02]
[cable]
link_masses = [0.1]
link_lengths = [0.4]
[initial]
link_angular_velocities = [[0.0, {w0!r}, 0.0]]
[simulation]
duration = 1.0
on_slack = "{on_slack}"
"""


@pytest.mark.parametrize("on_slack", ["stop", "continue"])
def test_cli_exit_status_message_and_files(tmp_path, on_slack):
    p, s0, t_star, _ = _swing()
    path = tmp_path / "swing.toml"
    path.write_text(SWING_TOML.format(w0=float(s0.omega[0, 1]), on_slack=on_slack))
    r = cablequad("simulate", path, "--out", tmp_path / "out")
    summary = read_json(tmp_path / "out" / "summary.json")
    saved = Trajectory.load_npz(tmp_path / "out" / "trajectory.npz")
    if on_slack == "stop":
        assert r.returncode == 1, r.stderr
        assert re.search(r"cable went slack: link 1 at t = 0\.\d+ s", r.stderr)
        assert summary["termination"] == "cable_slack" and summary["message"] in r.stderr
        assert saved.termination is TerminationReason.CABLE_SLACK
        assert summary["tension_min"]["value"] > 0.0 and "slack_intervals" not in summary
    else:
        assert r.returncode == 0, r.stderr
        first = summary["slack_intervals"][0]
        assert first["link"] == 1 and t_star - STAGE_SLOP <= first["t_start"] <= t_star + H / 2 + STAGE_SLOP
        assert summary["tension_min"]["value"] < 0.0 and summary["tension_min"]["link"] == 1
        np.testing.assert_array_equal(saved.extra["slack_intervals"][0], [first["t_start"], first["t_end"], 1.0])
    k = int(np.argmin(saved.tension[:, 0]))
    assert summary["tension_min"]["t"] == pytest.approx(saved.t[k])
    assert json.dumps(summary)  # strict JSON (read_json refused NaN)


def test_a_campaign_counts_slack_as_its_own_outcome():
    from cablequad.scenario import scenario_from_dict
    from cablequad.studies.campaigns import run_campaign

    # Open loop from rest, hanging: the hover thrust holds it (taut), a downward push of the quadrotor (f < 0 along
    # -R e3) compresses the rod at once.
    sc = scenario_from_dict({
        "vehicle": {"mass": 0.5, "inertia": [0.01, 0.01, 0.02]},
        "cable": {"link_masses": [0.1], "link_lengths": [0.4]},
        "controller": {"kind": "open_loop"},
        "simulation": {"duration": 0.1},
        "montecarlo": {"parameters": {"controller.thrust": {"dist": "choice", "values": [0.6 * 9.81, -1.0]}},
                       "convergence": {"position_tolerance": 10.0, "deflection_tolerance_deg": 90.0}}})
    r = run_campaign(sc, 8, seed=4, workers=1)
    slack = [row for row in r.rows if row["controller.thrust"] < 0]
    assert slack and len(slack) < 8
    assert all(row["termination"] == "cable_slack" and not row["converged"] for row in slack)
    assert all(row["message"] == "cable went slack: link 1 at t = 0 s" for row in slack)
    assert all(row["min_tension_N"] < 0 for row in slack)
    taut = [row for row in r.rows if row["controller.thrust"] > 0]
    assert all(row["termination"] == "completed" and row["min_tension_N"] > 0 for row in taut)
    assert r.summary["terminations"] == {"completed": len(taut), "cable_slack": len(slack)}
    assert r.summary["cable_slack"] == len(slack)
