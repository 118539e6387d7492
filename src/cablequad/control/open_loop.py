"""Open loop: constant thrust magnitude f (N) along -R e3 and constant body moment M (N m).

It is also the simulator's default (:func:`cablequad.simulation.loop.run` with no controller): the record below is
registered whenever :mod:`cablequad` is imported, since the package imports :mod:`cablequad.control` first.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np
from numba import njit

from ..model.state import thrust_axis
from ..simulation.kinds import STATUS_OK, CompiledController, KindRecord, register_kind
from .base import ControllerConfig


@dataclass(frozen=True)
class OpenLoop(ControllerConfig):
    """Constant inputs; ``thrust=None`` means the hover thrust ``M00 g`` of the model it is compiled for."""

    kind: ClassVar[str] = "open_loop"
    thrust: float | None = None  # N
    moment: np.ndarray = field(default_factory=lambda: np.zeros(3))  # N m, body frame


@njit(cache=True)
def open_loop_law(cp, t, y, z, P, n, zdot, Fth, M, diag, ws):
    """Constant thrust ``f = cp[0]`` along ``-R e3`` (``eqn:xddot``) and constant body moment ``M = cp[1:4]``."""
    f = cp[0]
    b3 = thrust_axis(y)
    for k in range(3):
        Fth[k] = -f * b3[k]
    M[0], M[1], M[2] = cp[1], cp[2], cp[3]
    return STATUS_OK, f


def compile_open_loop(config, params) -> CompiledController:
    f = params.hover_thrust if config.thrust is None else float(config.thrust)
    return CompiledController(kind=OPEN_LOOP.code, cp=np.concatenate([[f], np.asarray(config.moment, float)]))


OPEN_LOOP = register_kind(KindRecord(name="open_loop", code=0, law=open_loop_law, config=OpenLoop,
                                     compile=compile_open_loop))
