"""cablequad: a quadrotor UAV with a payload on a flexible cable (Goodarzi, Lee & Lee).

The public API is the names in ``__all__`` here and in the ``__all__`` of each public subpackage; this module
only re-exports them::

    import cablequad
    scenario = cablequad.load_scenario("scenarios/paper_5link_open_loop.toml")
    traj = cablequad.simulate(scenario)
    traj = cablequad.run(scenario.params, scenario.initial, cablequad.Geometric(), duration=10.0)

Names of the analysis and the studies (:func:`linearize`, :func:`paper_gains`, :func:`lqr_gains`,
:func:`analyze`, :func:`reproduce`, :func:`load_experiment`, :func:`run_experiment`, :func:`run_cases`,
:func:`run_campaign`) are imported on first use, so ``import cablequad`` stays cheap.

Layers. Subpackages are layers; a module imports only from its own layer and the layers before it::

    errors, schema, userobjects -> model (flatness) -> simulation -> control -> analysis -> referees -> vehicle
    -> scenario -> viz -> studies -> envs -> cli

(viz draws any trajectory; the studies compose whole studies, their figures included; envs, the Gymnasium
environments of the optional ``gym`` extra, are imported only by ``import cablequad.envs``.)

Internal modules. A module is internal when its name starts with an underscore (``cablequad._numba_cache``) or
the first line of its docstring starts with ``Internal:`` (``cablequad.model.arrays``). Internal modules serve
the package itself and may change without notice; no public ``__all__`` exports a name defined in one. Every
other module is public and documents its public names in numpydoc form (``tests/test_public_api.py`` checks
these rules and the layers).
"""

from importlib import import_module
from importlib.metadata import PackageNotFoundError
from importlib.metadata import version as _version
from typing import Any

from . import _numba_cache  # noqa: F401, I001  (first: keys the compiled-code cache before anything compiles)
from .control import FlatFeedforward, Geometric, GeometricPID, LinearSimplified, OpenLoop
from .errors import CablequadInputError, ScenarioError
from .model.dynamics import accelerations, accelerations_dense, energies
from .model.flatness import Reference, flat_state
from .model.params import Params
from .model.paths import Circle, Lissajous, PythonPath, Waypoints
from .model.state import State
from .scenario import Scenario, load_scenario, scenario_from_dict, scenario_from_toml_text
from .simulation.batch import BatchSimulator, run_batch
from .simulation.loop import run, simulate, simulate_open_loop
from .simulation.stepper import Simulator
from .simulation.trajectory import TerminationReason, Trajectory

try:
    __version__ = _version("cablequad")
except PackageNotFoundError:  # running from a source tree without installation
    __version__ = "0.0.0+local"

#: Public names imported on first access (their modules pull in SciPy's solvers or the studies' machinery).
_LAZY = {
    "linearize": "cablequad.model.linearization",
    "lqr_gains": "cablequad.control.design",
    "paper_gains": "cablequad.control.design",
    "analyze": "cablequad.analysis.stability",
    "reproduce": "cablequad.studies.paper",
    "load_experiment": "cablequad.studies.experiment",
    "run_cases": "cablequad.studies.experiment",
    "run_experiment": "cablequad.studies.experiment",
    "run_campaign": "cablequad.studies.campaigns",
}


def __getattr__(name: str) -> Any:
    """Import a lazily exported public name on first access (PEP 562).

    Parameters
    ----------
    name : str
        The attribute looked up on the package.

    Returns
    -------
    object
        The public object ``name``, cached in the package namespace afterwards.

    Raises
    ------
    AttributeError
        If ``name`` is not a public name of cablequad.
    """
    if name not in _LAZY:
        raise AttributeError(f"module 'cablequad' has no attribute {name!r}")
    value = getattr(import_module(_LAZY[name]), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    """The module's names, the lazily exported ones included.

    Returns
    -------
    list of str
        Sorted attribute names.
    """
    return sorted(set(globals()) | set(_LAZY))


__all__ = [
    "BatchSimulator", "CablequadInputError", "Circle", "FlatFeedforward", "Geometric", "GeometricPID",
    "LinearSimplified", "Lissajous", "OpenLoop", "Params", "PythonPath", "Reference", "Scenario", "ScenarioError",
    "Simulator", "State", "TerminationReason", "Trajectory", "Waypoints", "__version__", "accelerations",
    "accelerations_dense", "analyze", "energies", "flat_state", "linearize", "load_experiment", "load_scenario",
    "lqr_gains", "paper_gains", "reproduce", "run", "run_batch", "run_campaign", "run_cases", "run_experiment",
    "scenario_from_dict", "scenario_from_toml_text", "simulate", "simulate_open_loop",
]
