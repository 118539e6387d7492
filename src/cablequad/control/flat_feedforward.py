"""The flat inputs alone, open loop: ``kind = "flat_feedforward"`` flies a ``[reference]`` by its feed-forward.

The thrust ``f(t)`` and moment ``M(t)`` of the flat map (:func:`cablequad.model.flatness.flat_series`,
``docs/flatness.md``) of the payload reference, tabulated before the run (:mod:`cablequad.control.tracking`) and
applied with no feedback: ``-f R e3`` along the actual thrust axis (eqn:xddot) and ``M`` in the body frame
(eqn:Wdot). Started on the reference (``[initial] from_reference = true``) and with the model the plant has, the
payload follows the path up to the integrator's error; any other start, or a disturbance the feed-forward does not
know, is never corrected (open-loop drift), which is what this kind is for: a check of the flat map through the
plant, and the feed-forward's share in a tracking controller.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from numba import njit

from ..model.state import thrust_axis
from ..schema import Flag, Positive, setting
from ..simulation.kinds import STATUS_OK, CompiledController, KindRecord, register_kind
from .base import ControllerConfig
from .tracking import (
    EXTRA_ORDERS,
    desired_outputs,
    feedforward_table,
    nominal,
    ref_node,
    ref_offsets,
    ref_value,
    ref_vec3,
)


class FlatFeedforward(ControllerConfig):
    """``[controller]`` with ``kind = "flat_feedforward"``: the reference's flat ``f`` and ``M``, open loop.

    Needs a ``[reference]``. SI units, inertial frame with e3 down.
    """

    kind: Literal["flat_feedforward"] = setting("flat_feedforward", doc="the controller", title="controller kind")
    known_disturbances: Flag = setting(False, doc="compute the flat inputs with the plant's Delta_x, Delta_R (as "
                                       "if known); false: on the disturbance-free model, as a blind controller")
    rate: Positive | None = setting(None, unit="Hz", doc="zero-order-hold rate; none: evaluated at every "
                                    "integrator stage")


@njit(cache=True)
def flat_feedforward_law(cp, t, y, z, P, n, zdot, Fth, M, diag, ws):
    """``f(t)`` along ``-R e3`` and ``M(t)`` from the table at ``cp[0:]`` (layout of :mod:`..tracking`)."""
    at, dt = ref_node(cp, 0, t)
    orders, _, _, at_f, at_M, _, _ = ref_offsets(cp, 0)
    f = ref_value(cp, at + at_f, orders - 3, 1, 0, 0, dt)
    Mt = ref_vec3(cp, at + at_M, orders - 3, 3, 0, 0, dt)
    b3 = thrust_axis(y)
    for k in range(3):
        Fth[k] = -f * b3[k]
        M[k] = Mt[k]
    return STATUS_OK, f


def _pack(config: FlatFeedforward, params, horizon) -> CompiledController:
    reference = horizon.reference  # compile_controller refuses this kind without one (needs_reference)
    spacing, on_nodes = horizon.spacing(config.rate)
    design_model = params if config.known_disturbances else nominal(params)
    cp = feedforward_table(design_model, reference, horizon.duration, spacing, feedforward=True, links=False,
                           extra=0 if on_nodes else EXTRA_ORDERS)
    return CompiledController(kind=FLAT_FEEDFORWARD.code, cp=np.array(cp), rate_hz=config.rate,
                              outputs=lambda t: desired_outputs(design_model, reference, t, True))


FLAT_FEEDFORWARD = register_kind(KindRecord(
    name="flat_feedforward", code=5, law=flat_feedforward_law, config=FlatFeedforward, compile=_pack, tracks=True,
    needs_reference=True))
