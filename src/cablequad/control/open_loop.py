"""Open loop: constant thrust magnitude f (N) along -R e3 and constant body moment M (N m)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from .base import CompiledController, ControllerConfig, register
from .kinds import OPEN_LOOP


@dataclass(frozen=True)
class OpenLoop(ControllerConfig):
    """Constant inputs; ``thrust=None`` means the hover thrust ``M00 g`` of the model it is compiled for."""

    kind: ClassVar[str] = "open_loop"
    thrust: float | None = None  # N
    moment: np.ndarray = field(default_factory=lambda: np.zeros(3))  # N m, body frame


@register("open_loop")
def compile_open_loop(config, params) -> CompiledController:
    f = params.hover_thrust if config.thrust is None else float(config.thrust)
    return CompiledController(kind=OPEN_LOOP, cp=np.concatenate([[f], np.asarray(config.moment, float)]))
