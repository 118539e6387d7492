"""The model of Prop. 1: parameters, state on SE(3) x (S^2)^n, geometry, equations of motion, linearization.

The equations of motion and energies are in :mod:`cablequad.model.dynamics`, the geometry of SO(3) and S^2 in
:mod:`cablequad.model.geometry`.
"""

from .flatness import FlatState, flat_state
from .linearization import LinearModel, hover_input, linear_matrices, linearize
from .params import Params
from .paths import PATH_CONFIGS, Circle, Curve, Lissajous, PathConfig, PythonPath, Waypoints, WaypointSpline
from .state import State

__all__ = ["FlatState", "LinearModel", "Params", "State", "flat_state", "hover_input", "linear_matrices", "linearize",
           "PATH_CONFIGS", "Circle", "Curve", "Lissajous", "PathConfig", "PythonPath", "Waypoints", "WaypointSpline"]
