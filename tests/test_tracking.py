"""Following a payload reference (control.tracking, the tracking geometric law, flat_feedforward): exactness on the
reference, the feed-forward's gain over the baseline under the paper's disturbances, the feasibility check."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from cablequad.control import FlatFeedforward, Geometric, GeometricPID, LinearSimplified, OpenLoop
from cablequad.control.tracking import feedforward_table, nominal
from cablequad.errors import ScenarioError
from cablequad.model import Params
from cablequad.model.flatness import Reference, Taylor, flat_series, flat_state
from cablequad.simulation.loop import run

PAPER = Params(mass=0.5, inertia=np.array([0.557e-2, 0.557e-2, 1.05e-2]), link_masses=np.full(5, 0.1),
               link_lengths=np.full(5, 0.1), force_disturbance=np.array([-0.0125, 0.0125, 0.01]),
               moment_disturbance=np.array([0.03, -0.02, 0.01]))


class Lissajous:
    """Test curve: ``offset + amplitude sin(w t + phase)`` per axis, exact derivatives of any order."""

    max_order = None

    def __init__(self, amplitude, w, phase=(0.0, 0.0, 0.0), offset=(0.0, 0.0, 0.0)):
        self.amplitude, self.w = np.asarray(amplitude, float), np.asarray(w, float)
        self.phase, self.offset = np.asarray(phase, float), np.asarray(offset, float)

    def __call__(self, t, order):
        k = np.arange(order + 1).reshape(-1, 1, 1)
        out = self.amplitude * self.w ** k * np.sin(self.w * np.asarray(t)[None, :, None] + self.phase + k * np.pi / 2)
        out[0] += self.offset
        return out


@dataclass(frozen=True)
class Path:
    """The two keys a path configuration has besides its curve."""

    c: Lissajous
    heading: tuple = (1.0, 0.0, 0.0)
    settle_time: float = 3.0

    def curve(self, n, base_dir=None):
        return self.c


def figure8(scale=1.0, w=0.8, **kw) -> Reference:
    return Reference.bind(Path(Lissajous([scale, scale / 2, 0.0], [w, 2 * w, 0.0]), **kw), 5)


def start(params, reference):
    return flat_state(params, reference.curve(np.zeros(1), 2 * params.n + 4)[:, 0], b1d=reference.heading).state


def payload_error(traj, t_from=0.0):
    err = np.linalg.norm(traj.x + np.einsum("i,nij->nj", traj.params.link_lengths, traj.q)
                         - traj.extra["payload_desired"], axis=1)
    return err[traj.t >= t_from]


def track(params, controller, reference, duration=6.0, **kw):
    traj = run(params, start(params, reference), controller, duration=duration, step=1e-3, output_interval=0.01,
               reference=reference, **kw)
    assert traj.termination.value == "completed", traj.message
    return traj


# RK4 at 1 ms on the exact flat inputs: the measured error is ~1e-13 m; 1e-9 m leaves room for round-off over
# 6000 steps and is 1e6 times below the tracking errors the feedback tests below measure.
EXACT = 1e-9


def test_flat_feedforward_alone_flies_the_reference_open_loop():
    ref = figure8()
    traj = track(nominal(PAPER), FlatFeedforward(), ref)
    assert payload_error(traj).max() <= EXACT


def test_geometric_with_feedforward_stays_exactly_on_the_reference():
    # Zero errors make A the flat -f b3, R_c the flat R and M the flat moment: the reference is a trajectory of
    # the closed loop, with the paper's gains and with LQR gains.
    ref = figure8()
    for gains in ("paper", "lqr"):
        traj = track(nominal(PAPER), Geometric(gains=gains), ref)
        assert payload_error(traj).max() <= EXACT
        np.testing.assert_allclose(traj.x, traj.extra["x_desired"], atol=EXACT)


def test_linear_simplified_law_follows_the_reference_with_the_flat_force():
    # Sec. 3's model takes the force u = A directly: on the reference A is the flat -f R e3, so the payload follows.
    ref = figure8()
    traj = track(nominal(PAPER), LinearSimplified(), ref, duration=3.0)
    assert payload_error(traj).max() <= EXACT


def test_feedforward_is_exact_through_dop853_between_nodes():
    # DOP853 evaluates the law between the table's nodes: the stored extra orders keep it on the path.
    ref = figure8()
    traj = track(nominal(PAPER), Geometric(), ref, duration=2.0, integrator="dop853", rtol=1e-10, atol=1e-10)
    assert payload_error(traj).max() <= 1e-7  # dop853 at rtol = atol = 1e-10 over 2 s of 10 m/s^2 motion


def test_feedforward_beats_the_baseline_under_the_papers_disturbances():
    ref = figure8(scale=1.0, w=1.2)
    with_ff = payload_error(track(PAPER, Geometric(), ref, duration=8.0), t_from=3.0)
    without = payload_error(track(PAPER, Geometric(feedforward=False), ref, duration=8.0), t_from=3.0)
    rms_ff, rms_base = np.sqrt(np.mean(with_ff ** 2)), np.sqrt(np.mean(without ** 2))
    print(f"RMS after 3 s: with feed-forward {rms_ff:.3e} m, without {rms_base:.3e} m")
    assert rms_ff <= 0.01  # the target: 1 cm
    assert rms_base >= 5.0 * rms_ff  # and five times better than the baseline


def test_converges_onto_the_reference_from_rest_elsewhere():
    ref = figure8()
    params = PAPER
    hanging = start(params, Reference.bind(Path(Lissajous([0.0, 0.0, 0.0], [0.0, 0.0, 0.0],
                                                           offset=[0.3, -0.4, 0.2])), 5))
    traj = run(params, hanging, Geometric(), duration=12.0, step=1e-3, output_interval=0.01, reference=ref)
    assert traj.termination.value == "completed", traj.message
    err = payload_error(traj)
    assert err[0] >= 0.5  # it starts half a metre off
    # The paper's gains damp the chain's swing in a few periods (measured: 9 cm at 3 s, 2 cm at 7 s, 4 mm at 9 s).
    assert err[traj.t >= 9.0].max() <= 0.01


def test_zero_order_hold_tracks_with_the_table_at_the_sample_times():
    ref = figure8()
    traj = track(nominal(PAPER), Geometric(rate=250.0), ref, duration=4.0)
    # A 4 ms hold delays the inputs by 2 ms on a path at up to 1.8 m/s: a few mm (measured 5 mm over 4 s); a table
    # read at the wrong nodes (the stage grid instead of the samples) would put the payload metres off.
    assert payload_error(traj).max() <= 1e-2


def test_a_kind_that_does_not_track_refuses_a_reference():
    for kind in (OpenLoop(), GeometricPID()):
        with pytest.raises(ScenarioError, match="does not follow a reference"):
            run(PAPER, start(PAPER, figure8()), kind, duration=0.1, reference=figure8())
    with pytest.raises(ScenarioError, match="required by controller kind 'flat_feedforward'"):
        run(PAPER, start(PAPER, figure8()), FlatFeedforward(), duration=0.1)


def test_a_path_that_slackens_the_cable_is_refused_at_the_time_it_does():
    # Vertical z = a sin(w t) (e3 down): every mass has z'' = -a w^2 sin(w t), each tension is proportional to
    # g - z'' and reaches 0 when sin(w t) = -g / (a w^2), first at t* = (pi + arcsin(g / (a w^2))) / w.
    a, w = 0.5, 6.0
    ref = Reference.bind(Path(Lissajous([0.0, 0.0, a], [0.0, 0.0, w])), 5)
    t_star = (np.pi + np.arcsin(PAPER.gravity / (a * w ** 2))) / w
    with pytest.raises(ScenarioError) as info:
        feedforward_table(nominal(PAPER), ref, 2.0, 5e-4)
    assert info.value.field == "reference"
    message = info.value.reason
    assert message.startswith("link 5 tension reaches 0 at t = ") and "(cable would go slack)" in message
    reported = float(message.split("t = ")[1].split(" s")[0])
    assert abs(reported - t_star) <= 2e-3  # printed to 4 digits; the node spacing is 0.5 ms


def test_a_zero_between_nodes_is_seen():
    # The same path sampled coarsely: the bound from the nearer node's Taylor terms catches the zero the nodes
    # alone could step over.
    a, w = 0.5, 6.0
    ref = Reference.bind(Path(Lissajous([0.0, 0.0, a], [0.0, 0.0, w])), 5)
    with pytest.raises(ScenarioError, match="tension reaches 0"):
        feedforward_table(nominal(PAPER), ref, 2.0, 0.05)


def test_links_beyond_the_controllers_domain_are_refused():
    ref = figure8(scale=1.0, w=1.6)
    with pytest.raises(ScenarioError, match=r"link \d reaches [\d.]+ deg from e3 at t = .*max_link_angle = 10 deg"):
        run(PAPER, start(PAPER, ref), Geometric(max_link_angle=10.0), duration=2.0, reference=ref)


def test_heading_along_the_thrust_axis_is_refused():
    ref = figure8(heading=(0.0, 0.0, 1.0))
    with pytest.raises(ScenarioError, match="parallel to reference.heading"):
        feedforward_table(nominal(PAPER), ref, 1.0, 5e-4)


def test_batched_flat_map_equals_the_flat_map_at_each_instant():
    params = PAPER
    curve = Lissajous([0.7, 0.4, 0.2], [1.1, 1.7, 0.6], phase=[0.3, -0.2, 0.5])
    t = np.linspace(0.0, 3.0, 7)
    batch = flat_series(params, Taylor.from_derivatives(curve(t, 2 * params.n + 4)))
    for j, tj in enumerate(t):
        one = flat_state(params, curve(np.array([tj]), 2 * params.n + 4)[:, 0])
        np.testing.assert_allclose(batch.thrust.c[0, j, 0], one.thrust, rtol=1e-13)  # round-off
        np.testing.assert_allclose(batch.moment.c[0, j], one.moment, atol=1e-12)
        np.testing.assert_allclose(batch.x.c[0, j], one.state.x, atol=1e-14)
