"""The base of the controller configurations; the simulator's side of a controller is in
:mod:`cablequad.simulation.kinds` (each controller module registers its kind there)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from ..simulation.kinds import CompiledController, compile_controller


@dataclass(frozen=True)
class ControllerConfig:
    """Base of the controller configurations; ``kind`` names the controller (the scenario's ``kind``)."""

    kind: ClassVar[str]


__all__ = ["CompiledController", "ControllerConfig", "compile_controller"]
