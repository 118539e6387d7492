"""The geometric closed loop across lanes (run_batch's structure-of-arrays path): lane b is ``run`` of its sample.

For a batch of the geometric set-point law evaluated at every stage, drag-free lanes and ``on_slack = "stop"``,
:func:`cablequad.run_batch` runs ``control._soa_geometric`` (the law and the RKMK4 step with the same IEEE
operations in the same order as the scalar code). The reference is :func:`cablequad.simulation.loop.run` of each
sample alone; every recorded array is compared with ``np.array_equal`` (no tolerance), and the end, reason and
message too.
"""

import numpy as np
import pytest

from cablequad.control._soa_geometric import RUN_BLOCK  # (importing it registers the geometric law's SoA run)
from cablequad.control.geometric import _offsets
from cablequad.model.dynamics.fast import pack_params
from cablequad.simulation import batch, compile_controller
from cablequad.simulation.batch import SOA_RUN_MIN_LANES, _soa_run, run_batch
from cablequad.simulation.kinds import Horizon
from cablequad.simulation.loop import _Lane
from cablequad.simulation.soa import _model_rows
from test_batch import assert_same_run, drawn, lanes_of, singles


def flyable(scenarios):
    """The samples whose controller exists (a drawn mass can leave the gains' closed loop not Hurwitz: no
    Lyapunov matrix for the integral term; the campaign records such a sample as an error row)."""
    from cablequad.errors import ScenarioError

    out = []
    for s in scenarios:
        try:
            compile_controller(s.controller, s.params, Horizon(duration=1.0, step=1e-3))
        except ScenarioError:
            continue
        out.append(s)
    return out


@pytest.mark.parametrize("threads", [1, 2])
def test_soa_closed_loop_lanes_equal_their_single_runs_slack_stops_included(threads):
    """Campaign draws (random swings, masses, disturbances) over 1.5 s: some lanes complete, some stop slack."""
    scs = drawn("scenarios/montecarlo_swing.toml", 24, seed=5)
    timing = dict(duration=1.5, step=1e-3, output_interval=1e-2)
    alone = singles(scs, **timing)
    for a, b in zip(alone, run_batch(*lanes_of(scs), threads=threads, **timing)):
        assert_same_run(a, b)
    assert {a.termination.name for a in alone} >= {"COMPLETED", "CABLE_SLACK"}


@pytest.mark.parametrize("threads", [1, 2])
def test_soa_closed_loop_over_several_blocks_equals_the_single_runs(threads):
    """More lanes than a block (a partial block last), a sample every 20 ms (the chunks end between samples).

    Many of these draws stop at t = 0 (a slack cable) and others later, so from the second chunk on the running
    lanes are regrouped into fewer blocks (one on one thread), each lane in another block and slot than before."""
    scs = flyable(drawn("scenarios/montecarlo_swing.toml", RUN_BLOCK + 20, seed=7))
    assert len(scs) > RUN_BLOCK
    timing = dict(duration=0.3, step=1e-3, output_interval=2e-2)
    alone = singles(scs, **timing)
    assert sum(a.t_end == 0.0 for a in alone) > len(scs) - RUN_BLOCK  # fewer blocks after the first chunk
    for a, b in zip(alone, run_batch(*lanes_of(scs), threads=threads, **timing)):
        assert_same_run(a, b)


def test_run_batch_takes_the_soa_path_only_for_the_batches_it_supports():
    scs = drawn("scenarios/montecarlo_swing.toml", SOA_RUN_MIN_LANES, seed=5)

    def lanes(scenarios, **changes):
        return [_Lane.prepare(s.params, s.initial, s.controller, duration=0.1, step=1e-3, output_interval=1e-2,
                              integrator="rkmk4", reference=None, base_dir=None, on_slack="stop", **changes)
                for s in scenarios]

    assert _soa_run(lanes(scs), "stop") is not None
    assert _soa_run(lanes(scs), "continue") is None
    assert _soa_run(lanes(scs[1:]), "stop") is None  # too few lanes
    sampled = [s.with_overrides(**{"controller.rate": 200.0}) for s in scs]
    assert _soa_run(lanes(sampled), "stop") is None  # zero-order hold: the scalar loop
    dragged = [s.with_overrides(**{"vehicle.drag": [0.1, 0.1, 0.0]}) for s in scs]
    assert _soa_run(lanes(dragged), "stop") is None
    assert batch.CLOSED_LOOPS  # the geometric law registered its run


def test_a_lane_whose_state_turns_non_finite_stops_there_as_its_single_run_while_the_others_go_on():
    """Lane 3 starts spinning at 1e200 rad/s: the step's products overflow, the lane stops with the non-finite
    reason at the state before (as ``run`` does), and the block's other lanes are unaffected."""
    scs = flyable(drawn("scenarios/montecarlo_swing.toml", SOA_RUN_MIN_LANES + 4, seed=11))[:SOA_RUN_MIN_LANES]
    assert len(scs) == SOA_RUN_MIN_LANES  # the SoA path takes the batch
    scs[3] = scs[3].with_overrides(**{"initial.angular_velocity": [1e200, 0.0, 0.0]})
    timing = dict(duration=0.2, step=1e-3, output_interval=1e-2)
    alone = singles(scs, **timing)
    assert alone[3].termination.name == "NONFINITE_STATE" and any(a.termination.name == "COMPLETED" for a in alone)
    for a, b in zip(alone, run_batch(*lanes_of(scs), threads=1, **timing)):
        assert_same_run(a, b)


@pytest.mark.parametrize("changes", [{"controller.gains": "lqr"}, {"controller.derivative_model": "nominal"},
                                     "mixed"])
def test_lanes_with_their_own_gains_or_a_law_model_not_their_plant_equal_their_single_runs(changes):
    """The block run reads shared gains as scalars and copies the law's accelerations into the plant's when every
    lane's law model is its plant; here LQR gains designed on each drawn model (gains differ lane to lane), the
    disturbance-free ``nominal`` model behind dA/dt (the law's model is not the plant), and a block mixing those
    lanes with the paper's: the general paths, bit for bit too."""
    if changes == "mixed":
        base = flyable(drawn("scenarios/montecarlo_swing.toml", 24, seed=5))
        scs = [s.with_overrides(**[{}, {"controller.gains": "lqr"}, {"controller.derivative_model": "nominal"}][i % 3])
               for i, s in enumerate(base)]
    else:
        scs = flyable(drawn("scenarios/montecarlo_swing.toml", 24, seed=5, **changes))
    assert len(scs) >= SOA_RUN_MIN_LANES
    n = 5
    N, o_kx, _, o_pb, o_p = _offsets(n)
    cps = [compile_controller(s.controller, s.params, Horizon(duration=1.0, step=1e-3)).cp for s in scs]
    gains = {cp[o_kx:o_pb].tobytes() for cp in cps}
    law_is_plant = [np.array_equal(cp[o_p:o_p + _model_rows(n)], pack_params(s.params)[:_model_rows(n)])
                    for cp, s in zip(cps, scs)]
    assert (len(gains) > 1) == (changes != {"controller.derivative_model": "nominal"})  # the premise
    assert all(law_is_plant) == (changes == {"controller.gains": "lqr"})
    timing = dict(duration=0.6, step=1e-3, output_interval=1e-2)
    alone = singles(scs, **timing)
    assert any(a.termination.name == "COMPLETED" for a in alone)
    for a, b in zip(alone, run_batch(*lanes_of(scs), threads=1, **timing)):
        assert_same_run(a, b)
