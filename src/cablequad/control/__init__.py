"""Controllers: each kind turns its configuration into a :class:`CompiledController` for the simulator."""

from .base import CompiledController, ControllerConfig, compile_controller
from .open_loop import OpenLoop

__all__ = ["CompiledController", "ControllerConfig", "compile_controller", "OpenLoop"]
