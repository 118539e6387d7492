"""The compiled control law dispatcher: one entry point the integrator calls at every stage or sample.

Each controller kind compiles its configuration into a flat float array ``cp`` (see the kind's module) and is
evaluated by :func:`control_law`. Controllers may carry internal states ``z`` (integral terms), integrated with
the plant (``dz/dt`` written into ``zdot``) when the controller runs at every integrator stage, or updated by a
forward-Euler step at each sample when it runs at a fixed rate with zero-order hold.

Outputs: ``Fth`` (the control force on the quadrotor, N, inertial frame: ``-f R e3`` for the full model, the
fictitious input ``u`` for the simplified model), the body moment ``M`` (N m), the thrust magnitude ``f`` (N)
and a status code (``STATUS_OK`` or a kind-specific code >= 10 naming why the law left its domain). ``ws`` is
the law's scratch space (``CompiledController.workspace`` floats, allocated once per run).

Dispatch happens at compile time in compiled code: there ``kind`` must be a constant (each loop of
:func:`cablequad.simulation.loop.steps_for` holds its kind as one) and the kind's law is inlined at the call, so each
kind's loop is compiled, and cached, with only its own law in it: a run under the geometric controller never
compiles the others. From Python, :func:`control_law` calls the same law through its dispatcher.
"""

from __future__ import annotations

from numba import njit, types
from numba.core.errors import TypingError
from numba.extending import overload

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


# The call of each kind's law, in the argument order (kind, cp, t, y, z, P, n, zdot, Fth, M, diag, ws).
_CALLS = {
    OPEN_LOOP: lambda kind, cp, t, y, z, P, n, zdot, Fth, M, diag, ws: open_loop_law(cp, y, Fth, M),
    GEOMETRIC: lambda kind, cp, t, y, z, P, n, zdot, Fth, M, diag, ws: geometric_law(cp, t, y, z, n, zdot, Fth, M,
                                                                                     False, diag, ws),
    LINEAR_SIMPLIFIED: lambda kind, cp, t, y, z, P, n, zdot, Fth, M, diag, ws: geometric_law(cp, t, y, z, n, zdot,
                                                                                             Fth, M, True, diag, ws),
    GEOMETRIC_PID: lambda kind, cp, t, y, z, P, n, zdot, Fth, M, diag, ws: geometric_pid_law(cp, t, y, z, n, zdot,
                                                                                             Fth, M, diag),
    ROTOR_INPUT: lambda kind, cp, t, y, z, P, n, zdot, Fth, M, diag, ws: rotor_input_law(cp, t, y, Fth, M),
}


def control_law(kind, cp, t, y, z, P, n, zdot, Fth, M, diag, ws):
    """Evaluate controller ``kind`` at time ``t`` (s), plant state ``y`` and controller state ``z``.

    Writes ``Fth``, ``M``, ``zdot`` and the diagnostics ``diag`` (layout :data:`kinds.DIAG_LAYOUT`, NaN where a
    law has no such quantity) in place, using the scratch array ``ws``; returns ``(status, f)``. Callable from
    Python and, with a constant ``kind``, from compiled code.
    """
    try:
        call = _CALLS[int(kind)]
    except KeyError:
        raise ValueError(f"unknown controller kind code {kind}") from None
    return call(kind, cp, t, y, z, P, n, zdot, Fth, M, diag, ws)


# In compiled code the call is inlined: no extra compiled function (and no extra level of machine code to
# optimise) between the loop and the law.
@overload(control_law, inline="always")
def _control_law_compiled(kind, cp, t, y, z, P, n, zdot, Fth, M, diag, ws):
    if not isinstance(kind, types.IntegerLiteral):
        raise TypingError("control_law needs a constant kind in compiled code (see simulation.steps_for)")
    try:
        return _CALLS[kind.literal_value]
    except KeyError:
        raise TypingError(f"unknown controller kind code {kind.literal_value}") from None
