"""Controllers: each kind turns its configuration into a :class:`CompiledController` for the simulator."""

from ..simulation.kinds import config_classes
from . import _soa_geometric  # noqa: F401  (registers the geometric law's SoA run for run_batch)
from .base import CompiledController, ControllerConfig, compile_controller
from .flat_feedforward import FlatFeedforward
from .geometric import Geometric, LinearSimplified
from .geometric_pid import GeometricPID
from .objects import CompiledPolicy
from .open_loop import OpenLoop
from .python import PythonController

#: The configuration of each registered controller kind, in code order (derived from the kind records of
#: :mod:`cablequad.simulation.kinds`): together, the scenario's ``[controller]`` table.
CONTROLLER_CONFIGS = tuple(config_classes().values())

__all__ = ["CONTROLLER_CONFIGS", "CompiledController", "CompiledPolicy", "ControllerConfig", "FlatFeedforward",
           "Geometric", "GeometricPID", "LinearSimplified", "OpenLoop", "PythonController", "compile_controller"]
