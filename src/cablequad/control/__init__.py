"""Controllers: each kind turns its configuration into a :class:`CompiledController` for the simulator."""

from .base import CompiledController, compile_controller
from .open_loop import OpenLoop

__all__ = ["CompiledController", "compile_controller", "OpenLoop"]
