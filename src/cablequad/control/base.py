"""The base of the controller configurations; the simulator's side of a controller is in
:mod:`cablequad.simulation.kinds` (each controller module registers its kind there)."""

from __future__ import annotations

from typing import ClassVar

from ..schema import Config
from ..simulation.kinds import CompiledController, compile_controller


class ControllerConfig(Config):
    """Base of the controller configurations: each kind is one validated, frozen table whose ``kind`` field
    names the controller (the scenario's ``[controller]`` table is the union of the kinds). Errors from Python
    construction read ``controller.<key>: <what is wrong>``."""

    error_root: ClassVar[str] = "controller"

    def resolve(self, params) -> "ControllerConfig":
        """This configuration with every default that depends on the model ``params`` filled in; the one place
        such defaults are decided, used by the scenario and by every compile. Raises
        :class:`~cablequad.errors.ScenarioError` naming ``controller.<key>`` when no default fits the model."""
        return self


__all__ = ["CompiledController", "ControllerConfig", "compile_controller"]
