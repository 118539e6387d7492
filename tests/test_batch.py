"""The batched engine (cablequad.simulation.batch): lane b of a batch is the run of its sample alone, bit for bit.

Every lane runs the single-trajectory loop's own compiled code on views of its stacked rows, so equality here is
exact (``np.array_equal``), not to a tolerance: any difference would mean that lanes share state or that the batch
computes something else.
"""

import gc
import mmap
import re
import weakref

import numpy as np
import pytest

from cablequad.control.geometric_pid import GeometricPID
from cablequad.model.state import State
from cablequad.scenario import load_scenario
from cablequad.simulation.batch import SOA_MIN_LANES, BatchSimulator, lane_nbytes, run_batch
from cablequad.simulation.loop import _Lane, run
from cablequad.simulation.samples import Samples
from cablequad.simulation.soa import BLOCK
from cablequad.simulation.stepper import Simulator
from cablequad.studies.campaigns.sampling import draw_samples
from cablequad.studies.campaigns.spec import parse_montecarlo
from helpers import ROOT

FIELDS = ("t", "x", "v", "R", "Omega", "q", "omega", "f", "u", "M", "z", "work", "diag", "tension")


def assert_same_run(a, b):
    """Two trajectories are the same run: every recorded array bit for bit, the same end and reason."""
    for name in FIELDS:
        assert np.array_equal(getattr(a, name), getattr(b, name), equal_nan=True), name
    assert (a.termination, a.message, a.t_end) == (b.termination, b.message, b.t_end)
    assert a.extra.keys() == b.extra.keys()
    for key in a.extra:
        assert np.array_equal(np.asarray(a.extra[key]), np.asarray(b.extra[key]), equal_nan=True), key


def drawn(path, count, seed=3, **changes):
    """``count`` samples of a campaign scenario's [montecarlo] table, as scenarios."""
    sc = load_scenario(ROOT / path)
    if changes:
        sc = sc.with_overrides(**changes)
    d = draw_samples(parse_montecarlo(sc), sc, count, seed)
    return [sc.with_overrides(**ov) for ov in d.overrides]


def lanes_of(scenarios):
    return ([s.params for s in scenarios], [s.initial for s in scenarios], [s.controller for s in scenarios])


def singles(scenarios, reference=None, **timing):
    return [run(s.params, s.initial, s.controller, reference=reference if reference is not None else s.reference,
                **timing) for s in scenarios]


def test_geometric_lanes_equal_their_single_runs_whatever_the_threads():
    # the paper's closed loop from random swings, masses and disturbances: some lanes complete, some stop slack
    scs = drawn("scenarios/montecarlo_swing.toml", 6)
    timing = dict(duration=1.5, step=1e-3, output_interval=1e-2)
    alone = singles(scs, **timing)
    for threads in (1, 2):
        for a, b in zip(alone, run_batch(*lanes_of(scs), threads=threads, **timing)):
            assert_same_run(a, b)
    assert len({a.termination for a in alone}) == 2  # both outcomes are exercised: a stopped lane is masked


def test_batch_results_do_not_depend_on_the_batch_size_or_the_lane_order():
    scs = drawn("scenarios/montecarlo_swing.toml", 5, seed=11)
    timing = dict(duration=0.8, step=1e-3, output_interval=2e-2)
    whole = run_batch(*lanes_of(scs), threads=1, **timing)
    reversed_halves = (run_batch(*lanes_of(scs[3:][::-1]), threads=1, **timing)[::-1]
                       + run_batch(*lanes_of(scs[:3][::-1]), threads=1, **timing)[::-1])
    for a, b in zip(whole, reversed_halves[2:] + reversed_halves[:2]):
        assert_same_run(a, b)
    for a, b in zip(whole, [run_batch(*lanes_of([s]), threads=1, **timing)[0] for s in scs]):
        assert_same_run(a, b)


def test_open_loop_lanes_with_their_own_models_and_wind_equal_their_single_runs():
    # per-lane masses, lengths and disturbances, and a turbulent wind whose gusts differ by lane (the seed)
    base = load_scenario(ROOT / "scenarios/wind_gusts.toml")
    scs = [base.with_overrides(**{"controller": {"kind": "open_loop"}, "environment.turbulence.seed": k,
                                  "cable.link_masses": [0.1 + 0.02 * k] * 5,
                                  "environment.force_disturbance": [0.01 * k, 0.0, 0.0]}) for k in range(4)]
    # a lane without wind: a shorter packed model
    scs.append(base.with_overrides(**{"controller": {"kind": "open_loop"}, "environment": {}}))
    timing = dict(duration=0.5, step=1e-3, output_interval=1e-2)
    for a, b in zip(singles(scs, **timing), run_batch(*lanes_of(scs), threads=1, **timing)):
        assert_same_run(a, b)


def test_geometric_pid_and_sampled_lanes_equal_their_single_runs():
    scs = drawn("scenarios/montecarlo_swing.toml", 3, seed=5)
    timing = dict(duration=1.0, step=1e-3, output_interval=1e-2)
    pid = [GeometricPID(position_desired=(0.1 * k, 0.0, 0.0), k_x=4.0 + k) for k in range(3)]
    params, initial, _ = lanes_of(scs)
    alone = [run(p, s, c, **timing) for p, s, c in zip(params, initial, pid)]
    for a, b in zip(alone, run_batch(params, initial, pid, threads=1, **timing)):
        assert_same_run(a, b)
    # the geometric law sampled at 200 Hz with zero-order hold (the held inputs are per lane)
    sampled = [s.controller.model_copy(update={"rate": 200.0}) for s in scs]
    alone = [run(p, s, c, **timing) for p, s, c in zip(params, initial, sampled)]
    for a, b in zip(alone, run_batch(params, initial, sampled, threads=1, **timing)):
        assert_same_run(a, b)


@pytest.mark.parametrize("kind", ["geometric", "flat_feedforward"])
def test_tracking_lanes_with_their_own_references_equal_their_single_runs(kind):
    base = load_scenario(ROOT / "scenarios/track_figure8.toml")
    if kind != "geometric":  # the flat inputs alone, open loop
        base = base.with_overrides(controller={"kind": kind})
    scs = [base.with_overrides(**{"reference.amplitude": [1.2 - 0.2 * k, 0.6, 0.1 * k],
                                  "vehicle.mass": 0.5 + 0.05 * k}) for k in range(3)]
    timing = dict(duration=1.0, step=1e-3, output_interval=1e-2)
    params, initial, controllers = lanes_of(scs)
    refs = [s.reference for s in scs]
    batch = run_batch(params, initial, controllers, reference=refs, threads=1, **timing)
    for a, b in zip(singles(scs, **timing), batch):
        assert_same_run(a, b)
    assert "payload_desired" in batch[0].extra and not np.array_equal(batch[0].extra["payload_desired"],
                                                                      batch[1].extra["payload_desired"])


def test_slack_intervals_of_lanes_that_go_on_equal_their_single_runs():
    # pushed down faster than the payload falls: the rods compress; under "continue" each lane logs its intervals
    base = load_scenario(ROOT / "scenarios/paper_5link_open_loop.toml")
    scs = [base.with_overrides(**{"controller.thrust": -1.0 - k}) for k in range(3)]
    timing = dict(duration=0.6, step=1e-3, output_interval=1e-2, on_slack="continue")
    batch = run_batch(*lanes_of(scs), threads=1, **timing)
    for a, b in zip(singles(scs, **timing), batch):
        assert_same_run(a, b)
    assert all(len(t.extra["slack_intervals"]) > 0 for t in batch)


def test_lanes_that_cannot_be_set_up_are_left_out_on_request_and_the_others_equal_their_single_runs():
    # sample 114 of the shipped campaign's seed 1 has no controller (a drawn mass leaves the paper's gains' closed
    # loop not Hurwitz: run() raises for it); another lane's initial state has the wrong number of links
    scs = drawn("scenarios/montecarlo_swing.toml", 120, seed=1)[110:120]
    one = load_scenario(ROOT / "scenarios/single_pendulum.toml")
    params, initial, controllers = lanes_of(scs)
    initial[7] = one.initial
    timing = dict(duration=0.1, step=1e-3, output_interval=1e-2)
    errors = {}
    for b in (4, 7):
        with pytest.raises(Exception) as alone:
            run(params[b], initial[b], controllers[b], **timing)
        errors[b] = alone.value
    with pytest.raises(type(errors[4]), match=re.escape(str(errors[4]))):  # by default the first bad lane raises
        run_batch(params, initial, controllers, threads=1, **timing)
    refused: dict = {}
    batch = run_batch(params, initial, controllers, threads=1, refused=refused, **timing)
    assert {b: (type(e), str(e)) for b, e in refused.items()} == {b: (type(e), str(e)) for b, e in errors.items()}
    assert batch[4] is None and batch[7] is None
    for b in sorted(set(range(10)) - {4, 7}):
        assert_same_run(run(params[b], initial[b], controllers[b], **timing), batch[b])


def test_batch_refuses_mixed_chain_sizes_kinds_and_lengths():
    five = load_scenario(ROOT / "scenarios/paper_5link.toml")
    one = load_scenario(ROOT / "scenarios/single_pendulum.toml")
    timing = dict(duration=0.1, step=1e-3)
    with pytest.raises(ValueError, match="links"):
        run_batch([five.params, one.params], [five.initial, one.initial], **timing)
    with pytest.raises(ValueError, match="kind"):
        run_batch(five.params, five.initial, [five.controller, GeometricPID()], **timing)
    with pytest.raises(ValueError, match="different lengths"):
        run_batch([five.params] * 2, [five.initial] * 3, **timing)
    with pytest.raises(ValueError, match="threads"):
        run_batch(five.params, five.initial, threads=0, **timing)


def test_lane_nbytes_counts_what_a_lane_holds():
    sc = load_scenario(ROOT / "scenarios/wind_gusts.toml")
    lane = _Lane.prepare(sc.params, sc.initial, sc.controller, duration=1.0, step=1e-3, output_interval=1e-2,
                         integrator="rkmk4", reference=None, base_dir=None, on_slack="stop")
    held = sum(a.nbytes for a in lane.outs) + sum(a.nbytes for a in lane.ws) + lane.y.nbytes + lane.z.nbytes
    held += lane.P.nbytes + np.asarray(lane.ctrl.cp).nbytes + 8 * (1 + 7 + 16)  # work, hold, held diagnostics
    counted = lane_nbytes(len(lane.outs.f), sc.params.n, lane.ctrl.nz, lane.P.size, np.asarray(lane.ctrl.cp).size,
                          lane.ctrl.workspace)
    assert counted == held


def test_a_batch_buffer_starts_as_a_lanes_own_in_memory_maps_freed_with_its_last_view():
    # the batch's samples buffer lives in anonymous memory maps (no huge pages advised: docs/batch.md), set as a
    # single run's buffer is (NaN until recorded, inputs zero); an empty field is an ordinary array
    one, many = Samples.empty(7, 3, 6), Samples.empty(7, 3, 6, lanes=(4,))
    for a, b in zip(one, many):
        assert b.shape == (4, *a.shape) and b.flags.writeable and b.flags.c_contiguous
        assert all(np.array_equal(a, lane, equal_nan=True) for lane in b)
        base = b
        while isinstance(base, np.ndarray):
            base = base.base
        assert isinstance(base, memoryview) and isinstance(base.obj, mmap.mmap)
    assert Samples.empty(7, 3, 0, lanes=(4,)).z.shape == (4, 7, 0)
    view = Samples.empty(7, 3, 6, lanes=(4,)).y[2, :3]  # a trajectory's view keeps its map alive
    base = view
    while isinstance(base, np.ndarray):
        base = base.base
    held = weakref.ref(base.obj)
    gc.collect()
    view[:] = 1.0
    assert view.sum() == 3 * view.shape[1] and held() is not None
    del view, base
    gc.collect()
    assert held() is None  # and is unmapped with it


@pytest.mark.parametrize("B, threads", [(5, 2), (SOA_MIN_LANES + 4, 1), (2 * BLOCK + 3, 2)])
def test_batch_simulator_lanes_step_as_their_simulators(B, threads):
    # below SOA_MIN_LANES the lanes' scalar advance; from it the structure-of-arrays kernel (serial, and parallel
    # over blocks of lanes, the last block partial): the same states bit for bit
    sc = load_scenario(ROOT / "scenarios/paper_5link.toml")
    rng = np.random.default_rng(0)
    params = [sc.params.with_(link_masses=np.full(5, 0.08 + 0.001 * b)) for b in range(B)]
    batch = BatchSimulator(params, sc.initial, 1e-3, threads=threads)
    sims = [Simulator.of(p, sc.initial, 1e-3) for p in params]
    for it in range(40):
        if it == 20:  # one lane starts a new episode from another state, with another model
            start = State.hanging(5, x=(0.3, 0.0, 0.0))
            batch.set_params(2, sc.params)
            batch.reset([2], [start])
            sims[2] = Simulator.of(sc.params, start, 1e-3)
        f = sc.params.hover_thrust * (1.0 + 0.2 * rng.standard_normal(B))
        M = 0.01 * rng.standard_normal((B, 3))
        T = rng.uniform(0.0, 4.0, (B, 4))
        status = batch.step_rotors(T, 0.01) if it % 3 == 2 else batch.step(f, M, 0.01)
        for b in range(B):
            if it % 3 == 2:
                sims[b].step_rotors(T[b], 0.01)
            else:
                sims[b].step(f[b], M[b], 0.01)
        assert not status.any()
    for b in range(B):
        assert np.array_equal(batch.y[b], sims[b].state.pack())
        assert batch.t[b] == pytest.approx(sims[b].t, abs=0.0)


@pytest.mark.parametrize("B", [3, SOA_MIN_LANES])
def test_a_stopped_batch_simulator_lane_keeps_its_state_while_the_others_go_on(B):
    sc = load_scenario(ROOT / "scenarios/paper_5link.toml")
    batch = BatchSimulator(sc.params, sc.initial, 1e-3, size=B, threads=1)
    sim = Simulator.of(sc.params, sc.initial, 1e-3)
    f = np.full(B, sc.params.hover_thrust)
    f[1] = -5.0  # lane 1 pushed down: the rods compress
    status = batch.step(f, np.zeros((B, 3)), 0.05)
    assert list(status) == [0, 2] + [0] * (B - 2) and batch.message(1).startswith("cable went slack: link")
    with pytest.raises(FloatingPointError) as err:
        sim.step(-5.0, np.zeros(3), 0.05)
    assert batch.message(1) == str(err.value)
    assert np.array_equal(batch.y[1], sim.state.pack()) and batch.t[1] == sim.t
    t_before, y_before = batch.t[1], batch.y[1].copy()
    batch.step(f * 0 + sc.params.hover_thrust, np.zeros((B, 3)), 0.05)
    assert batch.t[1] == t_before and np.array_equal(batch.y[1], y_before)  # masked out until reset
    assert batch.t[0] == pytest.approx(0.1)
    batch.reset(1)
    assert batch.status[1] == 0 and batch.t[1] == 0.0
