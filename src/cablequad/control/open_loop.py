"""Open loop: constant thrust magnitude f (N) along -R e3 and constant body moment M (N m).

It is also the simulator's default (:func:`cablequad.simulation.loop.run` with no controller): the record below is
registered whenever :mod:`cablequad` is imported, since the package imports :mod:`cablequad.control` first.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from numba import njit

from ..model.state import thrust_axis
from ..schema import Number, Vec3, setting
from ..simulation.kinds import STATUS_OK, CompiledController, KindRecord, register_kind
from .base import ControllerConfig


class OpenLoop(ControllerConfig):
    """``[controller]`` with ``kind = "open_loop"``: constant inputs f (N) and M (N m, body frame)."""

    kind: Literal["open_loop"] = setting("open_loop", doc="the controller", title="controller kind")
    thrust: Number | None = setting(None, unit="N", doc="constant thrust f along -R e3; none: the hover thrust "
                                    "M00 g of the model (eqn:Mij)")
    moment: Vec3 = setting((0.0, 0.0, 0.0), unit="N m", doc="constant moment M, body frame (eqn:Wdot)")

    def resolve(self, params) -> OpenLoop:
        """Fill in the hover thrust when ``thrust`` is none.

        Parameters
        ----------
        params : cablequad.model.params.Params
            The model; its hover thrust is ``f = M00 g`` (N), the total mass times gravity (eqn:Mij).

        Returns
        -------
        OpenLoop
            ``self`` when ``thrust`` is given, else a copy with ``thrust = M00 g``.
        """
        return self if self.thrust is not None else self.with_(thrust=params.hover_thrust)


@njit(cache=True)
def open_loop_law(cp, t, y, z, P, n, zdot, Fth, M, diag, ws):
    """Constant thrust ``f = cp[0]`` along ``-R e3`` (``eqn:xddot``) and constant body moment ``M = cp[1:4]``."""
    f = cp[0]
    b3 = thrust_axis(y)
    for k in range(3):
        Fth[k] = -f * b3[k]
    M[0], M[1], M[2] = cp[1], cp[2], cp[3]
    return STATUS_OK, f


def compile_open_loop(config, params, horizon=None) -> CompiledController:
    config = config.resolve(params)
    cp = np.concatenate([[config.thrust], np.asarray(config.moment, float)])
    return CompiledController(kind=OPEN_LOOP.code, cp=cp)


OPEN_LOOP = register_kind(KindRecord(name="open_loop", code=0, law=open_loop_law, config=OpenLoop,
                                     compile=compile_open_loop))
