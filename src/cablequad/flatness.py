"""Differential flatness of the quadrotor with an n-link cable, as ``cablequad.flatness``.

The flat map from the payload position and its derivatives (orders ``0 .. 2 n + 4``) to the whole state, the inputs
``(f, M)``, every link tension and the quadrotor's position derivatives; defined in
:mod:`cablequad.model.flatness` (derivation: ``docs/flatness.md``) and re-exported here::

    from cablequad.flatness import flat_state
    fs = flat_state(params, y_derivs)          # y_derivs: (2 n + 5, 3), m, m/s, ... (inertial, e3 down)
    fs.state, fs.thrust, fs.moment, fs.tensions
"""

from .model.flatness import FlatSeries, FlatState, Reference, Taylor, as_reference, flat_series, flat_state

__all__ = ["FlatSeries", "FlatState", "Reference", "Taylor", "as_reference", "flat_series", "flat_state"]
