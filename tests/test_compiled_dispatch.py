"""Each controller kind has its own compiled loop: only its law is compiled, and each is cached on its own."""

import json
import os
import subprocess
import sys
import textwrap

PROBE = textwrap.dedent("""
    import json
    import numpy as np
    from cablequad.control import GeometricPID, OpenLoop
    from cablequad.control.geometric import geometric_law
    from cablequad.model.params import Params
    from cablequad.simulation.loop import run, steps_for
    from cablequad.control.geometric_pid import GEOMETRIC_PID
    from cablequad.control.open_loop import OPEN_LOOP
    from cablequad.model.state import State

    p = Params(mass=0.5, inertia=[0.006, 0.006, 0.01], link_masses=[0.1, 0.1], link_lengths=[0.2, 0.2])
    q = np.array([[np.sin(0.3), 0.0, np.cos(0.3)], [np.sin(0.5), 0.0, np.cos(0.5)]])
    s0 = State(x=[0, 0, 0], v=[0, 0, 0], R=np.eye(3), Omega=[0, 0, 0], q=q, omega=np.zeros((2, 3)))
    a = run(p, s0, OpenLoop(thrust=p.hover_thrust), duration=0.05, step=1e-3, output_interval=1e-2)
    b = run(p, s0, GeometricPID(), duration=0.05, step=1e-3, output_interval=1e-2)
    print(json.dumps({
        "open_loop": a.x[-1].tolist() + a.q[-1].ravel().tolist(),
        "pid": b.x[-1].tolist() + b.q[-1].ravel().tolist(),
        "hits": [sum(steps_for(k.code).stats.cache_hits.values()) for k in (OPEN_LOOP, GEOMETRIC_PID)],
        "geometric_law_compiled": len(geometric_law.signatures),
    }))
""")


def test_each_kind_compiles_only_its_law_and_is_cached_apart(tmp_path):
    env = {**os.environ, "CABLEQUAD_CACHE_DIR": str(tmp_path)}

    def probe():
        out = subprocess.run([sys.executable, "-c", PROBE], env=env, capture_output=True, text=True, check=True)
        return json.loads(out.stdout.strip().splitlines()[-1])

    cold, warm = probe(), probe()
    assert cold["hits"] == [0, 0] and warm["hits"] == [1, 1]  # compiled once, then loaded from the cache
    # The two loops share a signature and differ only by the kind held in them: a cache that mixed them up
    # would hand the PID run the open-loop law (or the reverse), and these would differ.
    assert warm["open_loop"] == cold["open_loop"] and warm["pid"] == cold["pid"]
    assert cold["open_loop"] != cold["pid"]
    assert cold["geometric_law_compiled"] == 0  # neither run compiled the cable controller
