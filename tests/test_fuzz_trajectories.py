"""Fuzzing trajectory files given to ``plot`` and ``view``: whatever the file holds, cablequad answers by the
contract.

Files are mutations of a trajectory.npz as simulate writes it: bytes truncated, flipped or overwritten; arrays
dropped, added, of other shapes, sizes and dtypes (strings, integers, booleans), values NaN, infinite or huge. The
contract: the reader returns a trajectory or raises one ``ValueError``/``OSError`` line; ``plot`` and ``view`` exit
0 or 2, never with a traceback, on 2 print one ``cablequad: trajectory: ...`` line and write nothing.

Budget as in ``test_fuzz_scenarios`` (``CABLEQUAD_FUZZ=long`` for 20 times more, ``CABLEQUAD_FUZZ_REPORT`` for the
counts).
"""

from __future__ import annotations

import io
import zipfile
from collections import Counter

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cablequad.model.params import Params
from cablequad.model.state import State
from cablequad.simulation.loop import run
from cablequad.simulation.trajectory import Trajectory
from helpers import FUZZ_LONG, cablequad, report_fuzz_counts

LONG = FUZZ_LONG
READER_EXAMPLES = 4000 if LONG else 1000
CLI_EXAMPLES = 60 if LONG else 6
COUNTS: Counter = Counter()

_PARAMS = Params(mass=0.791, inertia=[0.56e-2, 0.56e-2, 1.05e-2], link_masses=[0.036, 0.02],
                 link_lengths=[0.7, 0.3])
_START = State(x=np.zeros(3), v=np.zeros(3), R=np.eye(3), Omega=np.zeros(3), q=[[0.6, 0.0, 0.8], [0.0, 0.0, 1.0]],
               omega=np.zeros((2, 3)))


def _good() -> bytes:
    buffer = io.BytesIO()
    traj = run(_PARAMS, _START, duration=0.05, step=1e-3, output_interval=1e-2)
    from cablequad.simulation.io import trajectory_arrays

    np.savez_compressed(buffer, **trajectory_arrays(traj), termination=np.array(["completed", ""]),
                        t_end=np.array(0.05))
    return buffer.getvalue()


GOOD = _good()
ARRAYS = dict(np.load(io.BytesIO(GOOD)))
NAMES = sorted(ARRAYS)

ODD_VALUES = st.sampled_from([np.nan, np.inf, -np.inf, 1e300, -1e300, 0.0, 5e-324])
ODD_ARRAYS = st.one_of(
    st.builds(lambda s: np.full(s, "a"), st.lists(st.integers(0, 4), max_size=3).map(tuple)),
    st.builds(lambda s: np.ones(s, dtype=np.int64), st.lists(st.integers(0, 13), max_size=4).map(tuple)),
    st.builds(lambda s: np.zeros(s, dtype=bool), st.lists(st.integers(0, 13), max_size=4).map(tuple)),
    st.builds(lambda s: np.random.default_rng(0).normal(size=s), st.lists(st.integers(0, 13), max_size=4).map(tuple)),
)


@st.composite
def files(draw) -> bytes:
    """The bytes of a damaged (or, with no change, an intact) trajectory file."""
    kind = draw(st.sampled_from(["none", "bytes", "bytes", "arrays", "arrays", "arrays", "values"]))
    if kind == "none":
        return GOOD
    if kind == "bytes":
        data = bytearray(GOOD)
        for _ in range(draw(st.integers(1, 4))):
            op = draw(st.sampled_from(["truncate", "flip", "overwrite"]))
            at = draw(st.integers(0, max(len(data) - 1, 0)))
            if op == "truncate":
                del data[at:]
            elif op == "flip" and data:
                data[at] ^= draw(st.integers(1, 255))
            elif data:
                data[at:at + 8] = draw(st.binary(min_size=1, max_size=8))
        return bytes(data)
    arrays = dict(ARRAYS)
    for _ in range(draw(st.integers(1, 3))):
        name = draw(st.sampled_from(NAMES))
        if kind == "values":
            if ARRAYS[name].dtype.kind != "f":
                continue
            a = np.array(arrays[name], dtype=float)
            if a.size:
                a.flat[draw(st.integers(0, a.size - 1))] = draw(ODD_VALUES)
            arrays[name] = a
        else:
            op = draw(st.sampled_from(["drop", "replace", "cut", "add"]))
            if op == "drop":
                arrays.pop(name, None)
            elif op == "replace":
                arrays[name] = draw(ODD_ARRAYS)
            elif op == "cut" and np.ndim(ARRAYS[name]):
                arrays[name] = ARRAYS[name][: draw(st.integers(0, len(ARRAYS[name])))]
            else:
                arrays[draw(st.text("abcdefgh_", min_size=1, max_size=8))] = draw(ODD_ARRAYS)
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as z:  # as np.savez writes it
        for name, a in arrays.items():
            with z.open(name + ".npy", "w") as fh:
                np.lib.format.write_array(fh, np.asarray(a), allow_pickle=False)
    return buffer.getvalue()


@pytest.fixture(scope="module", autouse=True)
def report():
    yield
    report_fuzz_counts(__name__, COUNTS)


@settings(max_examples=READER_EXAMPLES, deadline=None, suppress_health_check=list(HealthCheck))
@given(data=files())
def test_the_reader_returns_a_trajectory_or_one_value_error_line(data, tmp_path_factory):
    path = tmp_path_factory.mktemp("traj") / "trajectory.npz"
    path.write_bytes(data)
    COUNTS["reader_tried"] += 1
    try:
        traj = Trajectory.load_npz(path)
        assert len(traj.t) == len(traj.x) == len(traj.q)
        COUNTS["reader_accepted"] += 1
    except (ValueError, OSError) as exc:
        assert "\n" not in str(exc) and str(exc), repr(exc)
        COUNTS["reader_refused"] += 1
    COUNTS["reader_held"] += 1


@settings(max_examples=CLI_EXAMPLES, deadline=None, suppress_health_check=list(HealthCheck))
@given(data=files(), command=st.sampled_from(["plot", "view"]))
def test_plot_and_view_exit_0_or_2_without_a_traceback_and_write_nothing_on_refusal(data, command,
                                                                                     tmp_path_factory):
    folder = tmp_path_factory.mktemp("traj")
    (folder / "trajectory.npz").write_bytes(data)
    COUNTS["cli_tried"] += 1
    out = cablequad(command, folder / "trajectory.npz", timeout=300)
    assert out.returncode in (0, 2), out.stderr
    assert "Traceback" not in out.stderr, out.stderr
    if out.returncode == 2:
        assert len(out.stderr.splitlines()) == 1 and out.stderr.startswith("cablequad: trajectory: "), out.stderr
        assert [p.name for p in folder.iterdir()] == ["trajectory.npz"]
    COUNTS[f"cli_exit_{out.returncode}"] += 1
    COUNTS["cli_held"] += 1
