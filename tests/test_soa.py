"""The structure-of-arrays RKMK4 (cablequad.simulation.soa): every lane is the scalar step of its own plant.

The reference is the scalar path the stepping simulator runs (:func:`cablequad.simulation.stepper.advance_for`:
``rkmk4_step`` with the open-loop kind, the held ``cp = [f, M]``, and its non-finite check), lane by lane on each
lane's own packed model. The SoA kernel performs the same IEEE operations in the same order (no fast-math, so no
fused multiply-adds or reassociation; vector division and square root are correctly rounded; the closed-form
coefficients call the same scalar ``sin``/``cos``), so the bound on the difference is zero: equality bit for bit,
which is also what keeps a batched campaign's results identical to the per-trajectory ones.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numba import njit

from cablequad.model.dynamics.fast import pack_params
from cablequad.model.geometry import _SERIES_ANGLE_SQ, so3_exp
from cablequad.model.params import Params
from cablequad.model.state import OMEGA_AT, State
from cablequad.simulation import soa
from cablequad.simulation.integrators import CABLE_SLACK, make_workspace, slack_stop
from cablequad.simulation.soa import BLOCK, advance_held, stack_params
from cablequad.simulation.stepper import NONFINITE, advance_for
from conftest import paper_params, random_params, random_state

H = 1e-3  # s, the scenarios' step


def swinging(n, rng, spin=0.5) -> State:
    """A random state near hover: tilted by up to ~0.3 rad, the links within ~30 degrees of hanging, moderate
    rates (most such lanes keep their rods taut for 0.5 s under thrusts near hover)."""
    s = random_state(n, rng, spin=spin)
    q = np.array([0.0, 0.0, 1.0]) + 0.3 * rng.normal(size=(n, 3))
    q /= np.linalg.norm(q, axis=1)[:, None]
    w = s.omega - np.sum(s.omega * q, axis=1)[:, None] * q
    return State(x=s.x, v=s.v, R=so3_exp(0.2 * rng.normal(size=3)), Omega=s.Omega, q=q, omega=w)


def batch(lanes, F, M):
    """The SoA arrays of ``lanes`` (a list of (Params, State)), ready for :func:`advance_held`."""
    n = lanes[0][0].n
    B = len(lanes)
    Ps = [pack_params(p) for p, _ in lanes]
    return dict(t0=np.zeros(B), Y=np.ascontiguousarray(np.stack([s.pack() for _, s in lanes], axis=1)),
                W=np.zeros(B), F=np.asarray(F, dtype=float), M=np.ascontiguousarray(M, dtype=float),
                PL=stack_params(Ps, n), n=n, active=np.ones(B, dtype=bool), status=np.zeros(B, dtype=np.int64),
                done=np.zeros(B, dtype=np.int64), slack_t=np.full(B, np.nan), slack_link=np.full(B, -1)), Ps


def advance(k, a):
    advance_held(k, H, a["t0"], a["Y"], a["W"], a["F"], a["M"], a["PL"], a["n"], a["active"], a["status"],
                 a["done"], a["slack_t"], a["slack_link"])


def scalar(k, P, s: State, f, M):
    """The stepping simulator's path: ``(status, steps done, y, work, slack record)``."""
    y, work, n = s.pack(), np.zeros(1), s.n
    ws = make_workspace(n, 0, 0, "stop")
    status, done = advance_for()(k, 0.0, H, y, work, P, n, np.r_[f, M], np.zeros(0), np.empty(y.size + 1), ws)
    return status, done, y, work[0], ws


def assert_lanes_equal(k, lanes, Ps, a, F, M, active0):
    """Every lane of ``a`` after :func:`advance` equals its scalar run (state, work, status, steps, slack record);
    a lane inactive at the start is untouched. Returns the scalar statuses."""
    statuses = []
    for b, (_, s) in enumerate(lanes):
        if not active0[b]:
            assert a["done"][b] == 0 and np.array_equal(a["Y"][:, b], s.pack()) and a["W"][b] == 0.0
            statuses.append(None)
            continue
        status, done, y, work, ws = scalar(k, Ps[b], s, F[b], M[:, b])
        statuses.append(status)
        assert a["done"][b] == done, b
        assert a["active"][b] == (status == 0), b
        assert status == 0 or a["status"][b] == status, b
        np.testing.assert_array_equal(a["Y"][:, b], y, err_msg=f"lane {b}")
        assert a["W"][b] == work, b
        if status == CABLE_SLACK:
            message, t = slack_stop(ws)
            assert (a["slack_t"][b], a["slack_link"][b] + 1) == (t, int(message.split()[4])), b
    return statuses


@pytest.mark.parametrize("n", [1, 2, 5, 12])
def test_every_lane_equals_the_scalar_step_bit_for_bit(n, rng):
    B = BLOCK + 6  # a full block and a partial one
    lanes = [(random_params(n, rng), swinging(n, rng)) for _ in range(B)]
    for b in range(4):  # spins past the series' range (|Omega| h, |omega| h > 0.1 rad): the closed-form fix-ups
        p, s = lanes[b]
        fast = 2.0 * np.sqrt(_SERIES_ANGLE_SQ) / H
        lanes[b] = (p, State(x=s.x, v=s.v, R=s.R, Omega=s.Omega * fast / np.linalg.norm(s.Omega), q=s.q,
                             omega=s.omega * (fast / np.linalg.norm(s.omega, axis=1))[:, None]))
    F = np.array([p.hover_thrust for p, _ in lanes]) * rng.uniform(0.8, 1.2, B)
    M = rng.normal(size=(3, B)) * 0.01
    a, Ps = batch(lanes, F, M)
    a["active"][[5, BLOCK + 2]] = False
    active0 = a["active"].copy()
    advance(500, a)
    statuses = assert_lanes_equal(500, lanes, Ps, a, F, M, active0)
    assert statuses.count(0) >= B // 2  # most lanes go the whole way, so the comparison covers 500 steps


@settings(max_examples=25)
@given(n=st.integers(1, 4), B=st.integers(1, 9), seed=st.integers(0, 2 ** 32 - 1))
def test_any_batch_equals_its_lanes_run_alone(n, B, seed):
    rng = np.random.default_rng(seed)
    lanes = [(random_params(n, rng), random_state(n, rng, spin=rng.uniform(0.0, 3.0))) for _ in range(B)]
    F = np.array([p.hover_thrust for p, _ in lanes]) * rng.uniform(0.0, 2.0, B)
    M = rng.normal(size=(3, B)) * 0.05
    a, Ps = batch(lanes, F, M)
    advance(40, a)
    assert_lanes_equal(40, lanes, Ps, a, F, M, np.ones(B, bool))


def test_a_compressed_rod_stops_its_lane_at_the_scalar_step_and_the_others_go_on():
    p = paper_params(link_masses=[0.1, 0.1], link_lengths=[0.3, 0.3])
    still = State.hanging(2)
    # a fast roll tips the thrust toward the payload: the scalar run finds rod 1 compressed at t = 0.0915 s
    spun = State(x=np.zeros(3), v=np.zeros(3), R=np.eye(3), Omega=[20.0, 0.0, 0.0], q=still.q, omega=still.omega)
    lanes = [(p, still), (p, spun), (p, still)]
    F, M = np.full(3, p.hover_thrust), np.zeros((3, 3))
    a, Ps = batch(lanes, F, M)
    advance(200, a)
    assert assert_lanes_equal(200, lanes, Ps, a, F, M, np.ones(3, bool)) == [0, CABLE_SLACK, 0]
    assert list(a["done"]) == [200, 91, 200] and a["status"][1] == CABLE_SLACK
    assert (a["slack_link"][1], a["slack_t"][1]) == (0, 0.0915)  # stage 3 of step 91: 0.091 + h / 2


def test_a_lane_that_overflows_keeps_its_last_finite_state():
    p = paper_params()
    lanes = [(p, State.hanging(5)), (p, State.hanging(5))]
    F, M = np.array([p.hover_thrust, p.hover_thrust]), np.zeros((3, 2))
    a, Ps = batch(lanes, F, M)
    advance(7, a)
    Y7, W7 = a["Y"].copy(), a["W"].copy()
    a["F"][0] = 1e300  # the thrust's acceleration overflows in the next step
    advance(5, a)
    assert list(a["done"]) == [0, 5] and a["status"][0] == NONFINITE and not a["active"][0]
    assert np.array_equal(a["Y"][:, 0], Y7[:, 0]) and a["W"][0] == W7[0]
    status, done, y, _, _ = scalar(1, Ps[0], State.unpack(Y7[:, 0], 5), 1e300, np.zeros(3))
    assert (status, done) == (NONFINITE, 0) and np.array_equal(y, Y7[:, 0])
    assert np.isfinite(a["Y"][:, 1]).all()


def test_models_with_drag_or_the_wrong_shapes_are_refused():
    p = paper_params()
    windy = p.with_(vehicle_drag=[0.1, 0.1, 0.2])
    with pytest.raises(ValueError, match="model 1 has drag"):
        stack_params([pack_params(p), pack_params(windy)], 5)
    with pytest.raises(ValueError, match="not a packed model of 6 links"):
        stack_params([pack_params(p)], 6)
    a, _ = batch([(p, State.hanging(5))], [p.hover_thrust], np.zeros((3, 1)))
    a["PL"][-1, 0] = 1.0  # the drag flag, set behind stack_params' back
    with pytest.raises(ValueError, match="has drag"):
        advance(1, a)
    a["PL"][-1, 0] = 0.0
    a["Y"] = a["Y"][:-1]
    with pytest.raises(ValueError, match="18 \\+ 6 n"):
        advance(1, a)


def test_the_kernels_are_vectorised_across_lanes():
    # compiled afresh (cached code cannot be inspected): a scalar-only kernel would have no <N x double> values
    sig = "void(float64[:, ::1], int64, int64)"
    for kernel in (soa._accelerations, soa._finish):
        args = sig if kernel is soa._accelerations else "void(float64[:, ::1], int64, int64, float64)"
        ir = njit(args, error_model="numpy")(kernel.py_func).inspect_llvm()
        ir = next(iter(ir.values())) if isinstance(ir, dict) else ir
        assert "vector.body" in ir and " x double>" in ir, kernel


def test_the_inputs_enter_as_the_open_loop_law_does():
    """A lane's thrust turns with its body (``-f R e3`` at every stage): a tilted, spinning lane matches the
    scalar run, and the hovering lane stays at rest to round-off (it is the hover equilibrium, eqn:Mij)."""
    n = 3
    p = Params(mass=0.6, inertia=[0.01, 0.01, 0.02], link_masses=[0.1] * n, link_lengths=[0.2] * n)
    hang = State.hanging(n)
    y = hang.pack()
    y[OMEGA_AT:OMEGA_AT + 3] = (0.0, 2.0, 1.0)
    lanes = [(p, hang), (p, State.unpack(y, n))]
    F, M = np.full(2, p.hover_thrust), np.array([[0.0, 0.01], [0.0, 0.0], [0.0, -0.02]])
    a, Ps = batch(lanes, F, M)
    advance(300, a)
    assert_lanes_equal(300, lanes, Ps, a, F, M, np.ones(2, bool))
    assert np.max(np.abs(a["Y"][:, 0] - hang.pack())) < 1e-12  # hover: the forces cancel to round-off of g


@given(st.integers(1, 1100), st.integers(1, 40))
@settings(max_examples=60, deadline=None)
def test_a_block_workspaces_rows_are_an_odd_number_of_cache_lines_apart(lanes, rows):
    # a row stride of a power of two bytes puts the rows a lane loop touches in the same L1 sets (docs/batch.md):
    # the padded width holds the lanes, is under 16 lanes more, and its stride is an odd number of 64-byte lines
    Z = njit(lambda r, b: soa.block_workspace(r, b))(rows, lanes)
    assert Z.shape[0] == rows and lanes <= Z.shape[1] < lanes + 16
    assert Z.dtype == np.float64 and Z.flags.c_contiguous and not Z.any()
    assert Z.strides[0] % 64 == 0 and (Z.strides[0] // 64) % 2 == 1


_ROWS_SHARED = njit(lambda Z, nb, r0, r1: soa.rows_shared(Z, nb, r0, r1))


@given(st.integers(1, 40), st.integers(0, 6), st.integers(0, 6), st.data())
@settings(max_examples=80, deadline=None)
def test_rows_are_shared_exactly_when_every_lane_holds_lane_0s_values_nans_of_two_lanes_never(nb, r0, span, data):
    # the block kernels read a shared row from lane 0 as a scalar: one differing bit in one lane must say no,
    # NaNs in two lanes must say no (they cannot be compared), lanes past nb and rows outside r0 .. r1 - 1
    # must not count
    rows = r0 + span + 2
    Z = np.tile(np.random.default_rng(nb).normal(size=(rows, 1)), (1, nb + 3))
    Z[:, nb:] = 7.0  # lanes past nb
    r1 = r0 + span
    assert _ROWS_SHARED(Z, nb, r0, r1)
    Z[r1] = np.arange(nb + 3)  # a row outside the range
    assert _ROWS_SHARED(Z, nb, r0, r1)
    if span and nb > 1:
        r, b = data.draw(st.integers(r0, r1 - 1)), data.draw(st.integers(1, nb - 1))
        W = Z.copy()
        W[r, b] = np.nextafter(W[r, b], np.inf)
        assert not _ROWS_SHARED(W, nb, r0, r1)
    if span:  # NaN in every lane: two lanes' NaN cannot be told equal; one lane reading its own value is exact
        W = Z.copy()
        W[data.draw(st.integers(r0, r1 - 1)), :nb] = np.nan
        assert _ROWS_SHARED(W, nb, r0, r1) is (nb == 1)
