"""Analysis: controllability, the checkable conditions of Prop. 3, metrics of a run, python-control interop.

The formulas of the proof of Prop. 3 (``c2_bounds``, ``W_matrix``, ...) are in :mod:`cablequad.analysis.stability`.
"""

from .controllability import controllable_dimension, is_controllable, kalman_rank, pbh_margin
from .interop import closed_loop_statespace, plant_statespace, state_names
from .metrics import (
    deflection_deg,
    final_errors,
    link_direction_error,
    link_rate_error,
    min_tension,
    payload_tracking,
    payload_tracking_error,
    position_error,
    settling_time,
    slack_intervals,
)
from .stability import ANALYZABLE_KINDS, analyze, format_report

__all__ = ["ANALYZABLE_KINDS", "analyze", "closed_loop_statespace", "controllable_dimension", "deflection_deg",
           "final_errors", "format_report", "is_controllable", "kalman_rank", "link_direction_error",
           "link_rate_error", "min_tension", "payload_tracking", "payload_tracking_error", "pbh_margin",
           "plant_statespace", "position_error", "settling_time", "slack_intervals", "state_names"]
