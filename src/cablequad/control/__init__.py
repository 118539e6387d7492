"""Controllers: each kind turns its configuration into a :class:`CompiledController` for the simulator."""

from .base import CompiledController, ControllerConfig, compile_controller
from .geometric import Geometric, LinearSimplified
from .geometric_pid import GeometricPID
from .open_loop import OpenLoop

#: The configuration of each controller kind: together, the scenario's ``[controller]`` table.
CONTROLLER_CONFIGS = (OpenLoop, Geometric, LinearSimplified, GeometricPID)

__all__ = ["CONTROLLER_CONFIGS", "CompiledController", "ControllerConfig", "Geometric", "GeometricPID",
           "LinearSimplified", "OpenLoop", "compile_controller"]
