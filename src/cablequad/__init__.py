"""cablequad: a quadrotor UAV with a payload on a flexible cable (Goodarzi, Lee & Lee).

The public API is re-exported here; everything else lives in its own module::

    import cablequad
    scenario = cablequad.load_scenario("scenarios/paper_5link_open_loop.toml")
    traj = cablequad.simulate(scenario)
"""

from importlib.metadata import PackageNotFoundError
from importlib.metadata import version as _version

from . import _numba_cache  # noqa: F401, I001  (first: keys the compiled-code cache before anything compiles)
from .control import OpenLoop
from .errors import CablequadInputError, ScenarioError
from .model.dynamics import accelerations, accelerations_dense, energies
from .model.params import Params
from .model.state import State
from .scenario.schema import Scenario, load_scenario, scenario_from_dict
from .simulation.loop import run, simulate, simulate_open_loop
from .simulation.trajectory import TerminationReason, Trajectory

try:
    __version__ = _version("cablequad")
except PackageNotFoundError:  # running from a source tree without installation
    __version__ = "0.0.0+local"

__all__ = [
    "CablequadInputError", "OpenLoop", "Params", "Scenario", "ScenarioError", "State", "TerminationReason",
    "Trajectory", "__version__", "accelerations", "accelerations_dense", "energies", "load_scenario", "run",
    "scenario_from_dict", "simulate", "simulate_open_loop",
]
