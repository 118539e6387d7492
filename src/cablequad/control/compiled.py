"""The compiled control law dispatcher: one entry point the integrator calls at every stage or sample.

Each controller kind compiles its configuration into a flat float array ``cp`` (see the kind's module) and is
evaluated by :func:`control_law`. Controllers may carry internal states ``z`` (integral terms), integrated with
the plant (``dz/dt`` written into ``zdot``) when the controller runs at every integrator stage, or updated by a
forward-Euler step at each sample when it runs at a fixed rate with zero-order hold.

Outputs: ``Fth`` (the control force on the quadrotor, N, inertial frame: ``-f R e3`` for the full model, the
fictitious input ``u`` for the simplified model), the body moment ``M`` (N m), the thrust magnitude ``f`` (N)
and a status code (``STATUS_OK`` or a kind-specific code >= 10 naming why the law left its domain).
"""

from __future__ import annotations

from numba import njit

from ..vehicle.rotors import rotor_input_law
from .geometric import geometric_law
from .geometric_pid import geometric_pid_law
from .kinds import GEOMETRIC, GEOMETRIC_PID, LINEAR_SIMPLIFIED, OPEN_LOOP, ROTOR_INPUT, STATUS_OK


@njit(cache=True)
def open_loop_law(cp, y, Fth, M):
    """Constant thrust ``f = cp[0]`` along ``-R e3`` and constant body moment ``M = cp[1:4]``."""
    f = cp[0]
    # R is row-major in y[6:15]; R e3 is its third column.
    Fth[0] = -f * y[8]
    Fth[1] = -f * y[11]
    Fth[2] = -f * y[14]
    M[0], M[1], M[2] = cp[1], cp[2], cp[3]
    return STATUS_OK, f


@njit(cache=True)
def control_law(kind, cp, t, y, z, P, n, zdot, Fth, M, diag):
    """Evaluate controller ``kind`` at time ``t`` (s), plant state ``y`` and controller state ``z``.

    Writes ``Fth``, ``M``, ``zdot`` and the diagnostics ``diag`` (layout :data:`kinds.DIAG_LAYOUT`, NaN where a
    law has no such quantity) in place; returns ``(status, f)``.
    """
    if kind == OPEN_LOOP:
        return open_loop_law(cp, y, Fth, M)
    if kind == GEOMETRIC:
        return geometric_law(cp, t, y, z, n, zdot, Fth, M, False, diag)
    if kind == LINEAR_SIMPLIFIED:
        return geometric_law(cp, t, y, z, n, zdot, Fth, M, True, diag)
    if kind == GEOMETRIC_PID:
        return geometric_pid_law(cp, t, y, z, n, zdot, Fth, M, diag)
    if kind == ROTOR_INPUT:
        return rotor_input_law(cp, t, y, Fth, M)
    return -1, 0.0
