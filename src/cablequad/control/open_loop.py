"""Open loop: constant thrust magnitude f (N) along -R e3 and constant body moment M (N m)."""

from __future__ import annotations

from typing import Literal

import numpy as np

from ..schema import Number, Vec3, setting
from .base import CompiledController, ControllerConfig, register
from .kinds import OPEN_LOOP


class OpenLoop(ControllerConfig):
    """``[controller]`` with ``kind = "open_loop"``: constant inputs f (N) and M (N m, body frame)."""

    kind: Literal["open_loop"] = setting("open_loop", doc="the controller", title="controller kind")
    thrust: Number | None = setting(None, unit="N", doc="constant thrust f along -R e3; none: the hover thrust "
                                    "M00 g of the model (eqn:Mij)")
    moment: Vec3 = setting((0.0, 0.0, 0.0), unit="N m", doc="constant moment M, body frame (eqn:Wdot)")

    def resolve(self, params) -> OpenLoop:
        """The thrust defaults to hover, ``f = M00 g``."""
        return self if self.thrust is not None else self.with_(thrust=params.hover_thrust)


@register("open_loop")
def compile_open_loop(config, params) -> CompiledController:
    config = config.resolve(params)
    return CompiledController(kind=OPEN_LOOP, cp=np.concatenate([[config.thrust], np.asarray(config.moment, float)]))
