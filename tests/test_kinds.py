"""The kind registry: a new kind is one module with one record, and the layers import only upward."""

import ast
import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from cablequad.simulation import kinds

SRC = Path(__file__).resolve().parents[1] / "src" / "cablequad"


def _imports(path: Path) -> set[str]:
    """The cablequad layers a module imports (relative imports resolved against its package)."""
    package = path.relative_to(SRC.parent).parent.parts
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.level:
            base = package[:len(package) - node.level + 1]
            out.add(".".join((*base, *(node.module.split(".") if node.module else ())))[len("cablequad."):])
        elif isinstance(node, ast.ImportFrom) and (node.module or "").startswith("cablequad."):
            out.add(node.module[len("cablequad."):])
    return {name.split(".")[0] for name in out if name}


@pytest.mark.parametrize("layer, forbidden", [("simulation", {"control", "vehicle"}), ("control", {"vehicle"}),
                                              ("model", {"simulation", "control", "vehicle"})])
def test_layers_import_only_upward(layer, forbidden):
    for path in sorted((SRC / layer).rglob("*.py")):
        assert not _imports(path) & forbidden, f"{path.relative_to(SRC)} imports {_imports(path) & forbidden}"


def test_every_builtin_kind_has_one_record_with_a_fixed_code():
    import cablequad.vehicle.rotors  # noqa: F401  (registers the actuator kind)

    codes = {r.name: r.code for r in kinds.kinds()}
    # Fixed codes: the compiled loops are cached on disk by code, so a code must name the same law everywhere.
    assert codes == {"open_loop": 0, "geometric": 1, "linear_simplified": 2, "geometric_pid": 3, "rotor_input": 4,
                     "flat_feedforward": 5, "geometric (tracking)": 6, "linear_simplified (tracking)": 7,
                     "python": 8}
    assert set(kinds.config_classes()) == {"open_loop", "geometric", "linear_simplified", "geometric_pid",
                                           "flat_feedforward", "python"}
    assert {r.name for r in kinds.kinds() if r.tracks} == {"geometric", "linear_simplified", "flat_feedforward"}
    assert kinds.kind_by_name("geometric_pid").setpoint is not None and kinds.kind_by_name("open_loop").setpoint is None


def test_a_record_cannot_take_a_used_name_or_code():
    law = kinds.kind_by_name("open_loop").law
    with pytest.raises(ValueError, match="code 0 is already registered"):
        kinds.register_kind(kinds.KindRecord(name="another", code=0, law=law))
    with pytest.raises(ValueError, match="name 'open_loop' is already registered"):
        kinds.register_kind(kinds.KindRecord(name="open_loop", code=999, law=law))
    with pytest.raises(ValueError, match="below FIRST_LAW_STATUS"):
        kinds.KindRecord(name="x", code=998, law=law, status_messages={1: "clashes with the loop's NONFINITE"})


# A kind written the way a new one will be: one module with its configuration, law, compile function and record;
# nothing else in cablequad changes. Run in a fresh process with its own cache folder (its loop is compiled there).
NEW_KIND = textwrap.dedent("""
    import json
    from dataclasses import dataclass, field
    from typing import ClassVar
    import numpy as np
    from numba import njit
    from cablequad.model.params import Params
    from cablequad.model.state import State
    from cablequad.simulation.kinds import CompiledController, KindRecord, register_kind
    from cablequad.simulation.loop import run

    @dataclass(frozen=True)
    class Climb:
        kind: ClassVar[str] = "test_climb"
        position_desired: np.ndarray = field(default_factory=lambda: np.zeros(3))
        stop_after: float = 0.0302  # s

    @njit  # (code given to python -c has no file for Numba's cache)
    def climb_law(cp, t, y, z, P, n, zdot, Fth, M, diag, ws):
        if t > cp[1]:
            return 20, 0.0
        f = cp[0]
        for k in range(3):
            Fth[k] = -f * y[8 + 3 * k]
            M[k] = 0.0
        diag[0] = 7.0
        return 0, f

    def compile_climb(config, params, horizon):
        return CompiledController(kind=CLIMB.code, cp=np.array([1.5 * params.hover_thrust, config.stop_after]))

    CLIMB = register_kind(KindRecord(name="test_climb", code=900, law=climb_law, config=Climb, compile=compile_climb,
                                     status_messages={20: "the climb is over"}))
    p = Params(mass=0.5, inertia=[0.006, 0.006, 0.01], link_masses=[0.1], link_lengths=[0.2])
    tr = run(p, State.hanging(1), Climb(position_desired=np.array([0.0, 0.0, -1.0])), duration=0.1, step=1e-3,
             output_interval=1e-2)
    print(json.dumps({"message": tr.message, "termination": tr.termination.value, "z_up": float(tr.x[-1, 2]),
                      "psi": tr.diagnostics["Psi"].tolist(), "x_desired": tr.extra["x_desired"].tolist()}))
""")


def test_a_new_kind_is_one_module_with_one_record(tmp_path):
    env = {**os.environ, "CABLEQUAD_CACHE_DIR": str(tmp_path)}
    out = subprocess.run([sys.executable, "-c", NEW_KIND], env=env, capture_output=True, text=True, check=True)
    got = json.loads(out.stdout.strip().splitlines()[-1])
    # The law stops at the second stage (t = 0.0305 s) of the step from t = 0.03 s; the loop reports the step's start.
    assert got["termination"] == "controller_domain" and got["message"] == "the climb is over at t = 0.03 s"
    assert got["z_up"] < 0.0  # 1.5 times the hover thrust lifts the vehicle (e3 points down)
    assert got["psi"] == [7.0] * 3  # the law's diagnostics, recorded at t = 0, 0.01, 0.02 s
    assert got["x_desired"] == [0.0, 0.0, -1.0]  # the run records the configuration's set point
