"""The geometric set-point law across lanes (cablequad.control._soa_geometric): every lane is the scalar law.

The reference is :func:`cablequad.control.geometric.geometric_law` (not simplified, no reference) on each lane's
own ``cp``, state and integral states, with the same prior contents of its output buffers (the law leaves some of
them untouched when it returns a status). The block law performs the same IEEE operations in the same order, so
the bound on the difference is zero: equality bit for bit (``assert_array_equal``; NaN equals NaN).
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import numpy as np
import pytest

from cablequad.control import _soa_geometric as sg
from cablequad.control.attitude import STATUS_PSI_BOUND
from cablequad.control.geometric import (
    H_ANTIWINDUP,
    H_COS_LINK,
    H_PSI_MAX,
    H_USE_EI,
    H_USE_EX,
    STATUS_LINK_UP,
    _offsets,
    geometric_law,
    workspace_size,
)
from cablequad.model.geometry import so3_exp
from cablequad.model.state import State
from cablequad.simulation.kinds import DIAG_SIZE
from cablequad.simulation.soa import BLOCK
from conftest import random_state

SCENARIO = Path(__file__).resolve().parents[1] / "scenarios" / "montecarlo_swing.toml"


@lru_cache(maxsize=1)
def campaign_cps(count: int = 24) -> tuple:
    """The compiled ``cp`` of the first ``count`` draws of the campaign scenario whose controller exists."""
    from cablequad.errors import ScenarioError
    from cablequad.scenario import load_scenario
    from cablequad.simulation import compile_controller
    from cablequad.simulation.kinds import Horizon
    from cablequad.studies.campaigns import draw_samples, parse_montecarlo

    sc = load_scenario(SCENARIO)
    out = []
    for ov in draw_samples(parse_montecarlo(sc), sc, count, 3).overrides:
        s = sc.with_overrides(**ov)
        try:
            cc = compile_controller(s.controller, s.params, Horizon(duration=2.0, step=1e-3))
        except ScenarioError:
            continue
        out.append(cc.cp)
    return tuple(out)


def lane_state(n, rng) -> State:
    """A random state: near hover most of the time, sometimes far from it (tilted, fast, links anywhere)."""
    s = random_state(n, rng, spin=rng.choice([0.3, 1.0, 3.0]))
    if rng.random() < 0.7:
        q = np.array([0.0, 0.0, 1.0]) + 0.5 * rng.normal(size=(n, 3))
        q /= np.linalg.norm(q, axis=1)[:, None]
        w = s.omega - np.sum(s.omega * q, axis=1)[:, None] * q
        s = State(x=s.x, v=s.v, R=so3_exp(0.3 * rng.normal(size=3)), Omega=s.Omega, q=q, omega=w)
    return s


def lanes(B, rng, own_gains=False):
    """``B`` lanes: campaign cps (with per-lane flags and bounds varied; ``own_gains``: each lane's ``K_x, K_xd``
    scaled by its own random factors, else every lane has the paper's), states and integral states beyond and
    within ``sigma``, and random prior output buffers."""
    cps = campaign_cps()
    n = 5
    rows = sg.cp_rows(n)
    _, o_kx, _, o_pb, _ = _offsets(n)
    CP = np.empty((rows, B))
    Y = np.empty((18 + 6 * n, B))
    for b in range(B):
        cp = cps[rng.integers(len(cps))][:rows].copy()
        u = rng.random()
        if u < 0.1:
            cp[H_USE_EX] = 0.0
        elif u < 0.2:
            cp[H_USE_EI] = 0.0
        elif u < 0.3:
            cp[H_ANTIWINDUP] = 0.0
        elif u < 0.4:
            cp[H_PSI_MAX] = 0.05  # a tight domain D1: some lanes stop at the Psi bound
        elif u < 0.5:
            cp[H_COS_LINK] = np.cos(np.radians(60.0))  # some lanes have a link "up" beyond 60 degrees
        if own_gains:
            cp[o_kx:o_pb] *= 1.0 + 0.05 * rng.normal(size=o_pb - o_kx)
        CP[:, b] = cp
        Y[:, b] = lane_state(n, rng).pack()
    Zs = rng.normal(scale=0.3, size=(6, B))  # e_x, e_I: some beyond sigma = 0.3 and integral_R_max = 0.1
    prior = dict(ZDOT=rng.normal(size=(6, B)), FTH=rng.normal(size=(3, B)), MOM=rng.normal(size=(3, B)),
                 DIAG=rng.normal(size=(DIAG_SIZE, B)))
    return n, CP, Y, Zs, prior


def scalar(cp, y, z, n, prior_b):
    zdot, Fth, M, diag = (prior_b[k].copy() for k in ("ZDOT", "FTH", "MOM", "DIAG"))
    status, f = geometric_law(cp, 0.0, y, z, n, zdot, Fth, M, False, diag, np.empty(workspace_size(n)))
    return status, f, zdot, Fth, M, diag


@pytest.mark.parametrize("own_gains", [False, True])
@pytest.mark.parametrize("B", [1, 7, 2 * BLOCK + 45])
def test_every_lane_of_the_block_law_is_the_scalar_geometric_law_bit_for_bit(B, own_gains):
    """Random states, integral states and campaign cps (flags varied per lane), several blocks incl. a partial
    one: outputs, statuses and the buffers the law leaves untouched all equal the scalar law's, whether the
    lanes share their gains (read as scalars) or not."""
    rng = np.random.default_rng(B)
    n, CP, Y, Zs, prior = lanes(B, rng, own_gains)
    _, o_kx, _, o_pb, _ = _offsets(n)
    assert (B > 1 and own_gains) == (not (CP[o_kx:o_pb] == CP[o_kx:o_pb, :1]).all())  # the premise
    out = {k: v.copy() for k, v in prior.items()}
    F = np.full(B, np.nan)
    STATUS = np.full(B, -1, dtype=np.int64)
    sg.geometric_law_soa(CP, Y, Zs, n, out["ZDOT"], out["FTH"], out["MOM"], F, out["DIAG"], STATUS)
    seen = set()
    for b in range(B):
        status, f, zdot, Fth, M, diag = scalar(CP[:, b].copy(), Y[:, b].copy(), Zs[:, b].copy(), n,
                                               {k: v[:, b] for k, v in prior.items()})
        seen.add(int(status))
        assert STATUS[b] == status, b
        assert F[b] == f or (np.isnan(F[b]) and np.isnan(f)), b
        np.testing.assert_array_equal(out["ZDOT"][:, b], zdot, err_msg=f"zdot, lane {b}")
        np.testing.assert_array_equal(out["FTH"][:, b], Fth, err_msg=f"Fth, lane {b}")
        np.testing.assert_array_equal(out["MOM"][:, b], M, err_msg=f"M, lane {b}")
        np.testing.assert_array_equal(out["DIAG"][:, b], diag, err_msg=f"diag, lane {b}")
    if B > BLOCK:  # the draw reaches the law's statuses, so their branches are compared too
        assert {0, STATUS_LINK_UP, STATUS_PSI_BOUND} <= seen, seen


def test_the_block_law_leaves_the_plants_accelerations_and_tensions_under_its_thrust_bit_for_bit():
    """The closed-loop block reuses the law's rows ``L_ACC`` and ``L_T`` as the plant's accelerations and
    tensions when the law's model is the plant (``_closed_step``'s ``same``): they are what the plant's
    ``_accelerations_rows`` gives on that model under the law's ``Fth`` and zero moment, every lane, exactly."""
    from cablequad.simulation.soa import _accelerations_rows

    rng = np.random.default_rng(4)
    B = 64
    n, CP, Y, Zs, _ = lanes(B, rng)
    ny, ncp = Y.shape[0], CP.shape[0]
    zr, cpb = ny, ny + 6
    L = cpb + ncp
    lay = sg.law_layout(n, L)
    o_p = _offsets(n)[4]
    mo, ox, oO, ow, ap, ee, rr, tt, ep = np.cumsum([lay[sg.L_END], 3, 3, 3, 3 * n, 3, n, n, n])
    Z = np.zeros((ep + 1, B))
    Z[:ny], Z[zr:zr + 6], Z[cpb:cpb + ncp] = Y, Zs, CP
    Z[lay[sg.L_FTH]:lay[sg.L_FTH] + 3] = rng.normal(size=(3, B))  # kept by the lanes with a link up
    sg.law_block(Z, B, n, 0, zr, cpb, L, True)
    _accelerations_rows(Z, B, n, 0, cpb + o_p, lay[sg.L_FTH], mo, ox, oO, ow, ap, ee, rr, tt, ep)
    acc, T = lay[sg.L_ACC], lay[sg.L_T]
    np.testing.assert_array_equal(Z[acc:acc + 6], Z[ox:ox + 6])  # ddx, dOmega at M = 0
    np.testing.assert_array_equal(Z[acc + 6:acc + 6 + 3 * n], Z[ow:ow + 3 * n])
    np.testing.assert_array_equal(Z[T:T + n], Z[tt:tt + n])
    assert np.isfinite(Z[tt:tt + n]).all()


_VECTOR_PROBE = """
import json, re
import numpy as np
from numba import njit
from cablequad.control import _soa_geometric as sg
from cablequad.simulation.soa import BLOCK

n = 5
lay = sg.law_layout(n, 200)
Z = np.zeros((lay[sg.L_END], BLOCK))
out = {}
for name, args in (("_attitude_rows", (Z, 10, 0, 100, 150, lay)),
                   ("_tangent_rows", (Z, 10, n, 0, 100, 150, 160, 170, 190, lay))):
    f = njit(error_model="numpy")(getattr(sg, name).py_func)  # compiled afresh: cached code cannot be inspected
    f(*args)
    ir = "".join(f.inspect_llvm().values())
    out[name] = len(re.findall(r"^vector\\.body\\d*:", ir, re.M))
print(json.dumps(out))
"""


def _vector_loops(**env) -> dict:
    import json
    import os
    import subprocess
    import sys

    run = subprocess.run([sys.executable, "-c", _VECTOR_PROBE], capture_output=True, text=True, check=True,
                         env={**os.environ, **env})
    return json.loads(run.stdout.strip().splitlines()[-1])


def test_the_vectoriser_options_let_llvm_vectorise_the_attitude_and_tangent_lane_loops(tmp_path):
    """Their lane loops read and write more workspace rows than LLVM's default 8 run-time alias checks allow:
    with cablequad's thresholds (set at import) each of the attitude half's four loops is vectorised, and more of
    the tangent's; with CABLEQUAD_LLVM_DEFAULTS=1 (LLVM's defaults) they are not."""
    ours = _vector_loops(CABLEQUAD_CACHE_DIR=str(tmp_path / "a"))
    plain = _vector_loops(CABLEQUAD_CACHE_DIR=str(tmp_path / "b"), CABLEQUAD_LLVM_DEFAULTS="1")
    assert ours["_attitude_rows"] >= 4 and plain["_attitude_rows"] == 0, (ours, plain)
    assert ours["_tangent_rows"] > plain["_tangent_rows"], (ours, plain)


def test_llvm_defaults_are_kept_on_request_and_the_options_key_the_cache():
    from cablequad import _numba_cache

    assert _numba_cache.vectoriser_options({"CABLEQUAD_LLVM_DEFAULTS": "1"}) == ()
    assert _numba_cache.vectoriser_options({}) == _numba_cache.VECTORISER_OPTIONS
    assert _numba_cache.LLVM_OPTIONS == _numba_cache.vectoriser_options()  # this process: what it set
