"""The rotors of the Sec. 6 quadrotor: layout, allocation ``[f; M] = B T``, thrust limits, motor lag.

Layout ("+" configuration, body frame b1 forward, b2 right, b3 down, as the model's e3):

    rotor 1 at +d b1,  rotor 2 at +d b2,  rotor 3 at -d b1,  rotor 4 at -d b2.

Each rotor i produces a thrust ``T_i >= 0`` along ``-b3`` (up) at ``r_i``; its moment about the centre of mass
is ``r_i x (-T_i b3)``. With ``b1 x b3 = -b2`` and ``b2 x b3 = b1``:

    rotor 1: d b1 x (-T b3) = +d T b2       rotor 2: d b2 x (-T b3) = -d T b1
    rotor 3: -d b1 x (-T b3) = -d T b2      rotor 4: -d b2 x (-T b3) = +d T b1

so ``M_1 = d (T_4 - T_2)`` (a roll to the right, +b1, lifts the left rotor 4) and ``M_2 = d (T_1 - T_3)``
(pitch nose-up, +b2, lifts the front rotor 1). The rotors' reaction (drag) torques are ``c_tf T_i`` along
``b3``: rotors 1 and 3 spin one way (reaction ``-c_tf T_i b3``), rotors 2 and 4 the other (``+c_tf T_i b3``), so
``M_3 = c_tf (-T_1 + T_2 - T_3 + T_4)``. Altogether (Lee, Leok & McClamroch 2010, the same convention):

    [f  ]   [  1     1     1     1  ] [T_1]
    [M_1] = [  0    -d     0     d  ] [T_2]
    [M_2]   [  d     0    -d     0  ] [T_3]
    [M_3]   [-c_tf  c_tf -c_tf  c_tf] [T_4]

and ``B`` is invertible for ``d, c_tf > 0`` (:func:`allocation_inverse`, closed form).

Limits: each rotor is bounded to ``[T_min, T_max]`` (defaults ``0`` and ``6 N``). Hover of the 0.791 kg vehicle
with its 36 g payload needs ``0.827 x 9.81 / 4 = 2.03 N`` per rotor; a Roxxy 2827-35 on a 10" propeller at 11.1 V
gives about 6-7 N static thrust, so ``T_max = 6 N`` is a thrust-to-weight ratio of about 2.9, and the rotors do
not reverse (``T_min = 0``). Saturation is per rotor (the allocated vector is clipped component-wise; no
priority between thrust and moments).

Motor lag: a first-order lag ``tau dT/dt = T_cmd - T`` between the commanded and the produced thrust (default
``tau = 0.02 s``; ``0``: none). Under a command held since ``t_0`` it has the exact solution
``T(t) = T_cmd + (T_0 - T_cmd) exp(-(t - t_0)/tau)``; the compiled law :func:`rotor_input_law` (the actuator
kind ``rotor_input`` of :mod:`cablequad.simulation.kinds`, record :data:`ROTOR_INPUT`) evaluates it at every
integrator stage, so the plant is driven by the thrusts actually produced and the lag is integrated exactly
whatever ``tau`` (no stiffness for RKMK4).

``cp`` of ``rotor_input`` (length :data:`CP_SIZE`): ``[tau, t_0, T_cmd (4), T_0 (4), B (16, row-major)]``.

The settings of a rotor set are one table, :class:`RotorsTable`: the experiment's ``[rotors]`` and a Python
controller's ``[controller.rotors]`` (:mod:`cablequad.control.python`, ``output = "rotors"``). The model lives in the
simulation layer so that :class:`~cablequad.simulation.stepper.Simulator` (``step_rotors``) and the controllers
can use it; :mod:`cablequad.vehicle.rotors` re-exports it with the rest of the vehicle.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit
from pydantic import model_validator

from ..model.state import thrust_axis
from ..schema import Config, NonNegative, Positive, fail, setting
from .kinds import STATUS_OK, KindRecord, register_kind

PAPER_ARM = 0.169  # m, d
PAPER_C_TF = 0.1056  # m, thrust-to-torque coefficient c_tau_f

# Layout of cp for rotor_input.
C_TAU, C_T0TIME, C_TCMD, C_TSTART, C_B = 0, 1, 2, 6, 10
CP_SIZE = 26


def allocation_matrix(d: float = PAPER_ARM, c_tf: float = PAPER_C_TF) -> np.ndarray:
    """The allocation matrix ``B`` with ``[f; M] = B T`` (layout and signs in the module docstring).

    Parameters
    ----------
    d : float, optional
        Arm length, rotor axis to centre of mass (m).
    c_tf : float, optional
        Torque-to-thrust coefficient (m): rotor drag torque per unit thrust.

    Returns
    -------
    ndarray, shape (4, 4)
        Maps rotor thrusts (N) to thrust ``f`` (N) and body moment ``M`` (N m, body frame, e3 down).
    """
    return np.array([[1.0, 1.0, 1.0, 1.0],
                     [0.0, -d, 0.0, d],
                     [d, 0.0, -d, 0.0],
                     [-c_tf, c_tf, -c_tf, c_tf]])


def allocation_inverse(d: float = PAPER_ARM, c_tf: float = PAPER_C_TF) -> np.ndarray:
    """``B^-1`` in closed form: ``T_1 = f/4 + M_2/(2d) - M_3/(4c)``, ``T_2 = f/4 - M_1/(2d) + M_3/(4c)``, ...

    Parameters
    ----------
    d : float, optional
        Arm length (m), > 0.
    c_tf : float, optional
        Torque-to-thrust coefficient (m), > 0.

    Returns
    -------
    ndarray, shape (4, 4)
        Maps ``[f; M]`` (N, N m body frame) to rotor thrusts (N).
    """
    a, b, c = 0.25, 0.5 / d, 0.25 / c_tf
    return np.array([[a, 0.0, b, -c],
                     [a, -b, 0.0, c],
                     [a, 0.0, -b, -c],
                     [a, b, 0.0, c]])


@dataclass(frozen=True)
class Rotors:
    """The rotor set: geometry, per-rotor thrust limits and the first-order motor lag.

    Parameters
    ----------
    arm : float, optional
        Arm length ``d`` (m).
    c_tf : float, optional
        Torque-to-thrust coefficient (m).
    thrust_min, thrust_max : float, optional
        Limits of each rotor's thrust (N).
    tau : float, optional
        Motor time constant (s); 0 for no lag.

    Raises
    ------
    ValueError
        If ``arm`` or ``c_tf`` is not positive, ``thrust_max <= thrust_min``, or ``tau < 0``.
    """

    arm: float = PAPER_ARM
    c_tf: float = PAPER_C_TF
    thrust_min: float = 0.0
    thrust_max: float = 6.0
    tau: float = 0.02

    def __post_init__(self):
        if not self.arm > 0 or not self.c_tf > 0:
            raise ValueError("arm and c_tf must be > 0")
        if not self.thrust_max > self.thrust_min:
            raise ValueError("thrust_max must be > thrust_min")
        if not self.tau >= 0:
            raise ValueError("tau must be >= 0")

    @property
    def B(self) -> np.ndarray:
        """The allocation matrix of this rotor set (:func:`allocation_matrix`).

        Returns
        -------
        ndarray, shape (4, 4)
            ``B``.
        """
        return allocation_matrix(self.arm, self.c_tf)

    @property
    def B_inv(self) -> np.ndarray:
        """The inverse allocation of this rotor set (:func:`allocation_inverse`).

        Returns
        -------
        ndarray, shape (4, 4)
            ``B^-1``.
        """
        return allocation_inverse(self.arm, self.c_tf)

    def wrench(self, T) -> np.ndarray:
        """The wrench ``[f, M_1, M_2, M_3]`` produced by rotor thrusts.

        Parameters
        ----------
        T : array_like, shape (4,)
            Rotor thrusts (N).

        Returns
        -------
        ndarray, shape (4,)
            Thrust (N) and body moment (N m, body frame).
        """
        return self.B @ np.asarray(T, dtype=float)

    def allocate(self, f: float, M) -> np.ndarray:
        """Unsaturated rotor thrusts ``B^-1 [f; M]``.

        Parameters
        ----------
        f : float
            Commanded thrust magnitude (N, ``eqn:fi``).
        M : array_like, shape (3,)
            Commanded moment (N m, body frame, ``eqn:Mi``).

        Returns
        -------
        ndarray, shape (4,)
            Rotor thrusts (N), possibly outside the limits.
        """
        return self.B_inv @ np.concatenate([[f], np.asarray(M, dtype=float)])

    def saturate(self, T) -> np.ndarray:
        """Clip rotor thrusts to ``[thrust_min, thrust_max]``.

        Parameters
        ----------
        T : array_like, shape (4,)
            Rotor thrusts (N), e.g. from :meth:`allocate`.

        Returns
        -------
        ndarray, shape (4,)
            Each thrust clipped to the rotor limits (N).
        """
        return np.clip(np.asarray(T, dtype=float), self.thrust_min, self.thrust_max)

    def command(self, f: float, M) -> np.ndarray:
        """Saturated rotor commands for a wrench.

        Parameters
        ----------
        f : float
            Thrust magnitude (N).
        M : array_like, shape (3,)
            Body moment (N m).

        Returns
        -------
        ndarray, shape (4,)
            :meth:`allocate` followed by :meth:`saturate` (N).
        """
        return self.saturate(self.allocate(f, M))

    def make_cp(self, T_cmd=None, T_0=None, t_0: float = 0.0) -> np.ndarray:
        """The ``cp`` array of ``rotor_input`` (see the module docstring).

        Parameters
        ----------
        T_cmd : array_like, shape (4,), optional
            Held rotor command (N), saturated here; zeros by default.
        T_0 : array_like, shape (4,), optional
            Produced thrusts at ``t_0`` (N), the lag's initial value; the command by default.
        t_0 : float, optional
            Time the command starts (s).

        Returns
        -------
        ndarray
            Flat float64 parameters of the rotor law.
        """
        cp = np.zeros(CP_SIZE)
        cp[C_TAU] = self.tau
        cp[C_T0TIME] = t_0
        cp[C_TCMD:C_TCMD + 4] = 0.0 if T_cmd is None else self.saturate(T_cmd)
        cp[C_TSTART:C_TSTART + 4] = cp[C_TCMD:C_TCMD + 4] if T_0 is None else T_0
        cp[C_B:C_B + 16] = self.B.ravel()
        return cp


class RotorsTable(Config):
    """The settings of a "+" rotor set (:class:`~cablequad.simulation.rotors.Rotors`: 1 on +b1, 2 on +b2, ...)."""

    arm: Positive = setting(Rotors.arm, unit="m", doc="arm d")
    c_tf: Positive = setting(Rotors.c_tf, unit="m", doc="thrust-to-torque coefficient")
    thrust_min: NonNegative = setting(Rotors.thrust_min, unit="N", doc="per rotor (no reversing)")
    thrust_max: Positive = setting(Rotors.thrust_max, unit="N", doc="per rotor")
    tau: NonNegative = setting(Rotors.tau, unit="s", doc="first-order motor lag (0: none)")

    @model_validator(mode="after")
    def _range(self) -> RotorsTable:
        if not self.thrust_max > self.thrust_min:
            raise fail(f"must be > thrust_min = {self.thrust_min}", at=("thrust_max",))
        return self

    def build(self) -> Rotors:
        """The rotor model.

        Returns
        -------
        Rotors
            The rotor set of these settings.
        """
        return Rotors(**self.model_dump())


def set_command(cp, T_cmd_saturated, t_0: float) -> None:
    """Start a new held command at ``t_0``: the produced thrust at ``t_0`` becomes the lag's initial value."""
    cp[C_TSTART:C_TSTART + 4] = rotor_thrusts(cp, t_0)
    cp[C_TCMD:C_TCMD + 4] = T_cmd_saturated
    cp[C_T0TIME] = t_0


@njit(cache=True)
def _lag_factor(cp, t):
    """``exp(-(t - t_0)/tau)`` of the motor lag (0 for an instantaneous motor, tau = 0)."""
    tau = cp[C_TAU]
    return np.exp(-(t - cp[C_T0TIME]) / tau) if tau > 0.0 else 0.0


@njit(cache=True)
def _thrust(cp, e, i):
    """Thrust of rotor ``i`` (N) at lag factor ``e``: ``T_cmd + (T_0 - T_cmd) e``."""
    Tc = cp[C_TCMD + i]
    return Tc + (cp[C_TSTART + i] - Tc) * e


@njit(cache=True)
def rotor_thrusts(cp, t):
    """Thrusts produced at time ``t`` (N): ``T_cmd + (T_0 - T_cmd) exp(-(t - t_0)/tau)`` (``T_cmd`` if tau = 0)."""
    T = np.empty(4)
    e = _lag_factor(cp, t)
    for i in range(4):
        T[i] = _thrust(cp, e, i)
    return T


@njit(cache=True)
def command_into(cp, T, t, fresh, thrust_min, thrust_max, wrench):
    """Command rotor thrusts ``T`` (N, clipped to ``[thrust_min, thrust_max]``) from time ``t`` in ``cp``.

    ``fresh``: the rotors start at the command (``T_0 = T_cmd``, no lag transient); otherwise a changed command
    restarts the lag from the thrusts produced at ``t`` (as :func:`set_command`), and an equal one continues it
    (the exponential is memoryless: the same curve). Writes the wrench ``[f, M_1, M_2, M_3] = B T(t)`` produced
    at ``t`` into ``wrench`` (N, N m body frame). Scalar arithmetic, no allocation (one call per held command).
    """
    e = _lag_factor(cp, t)
    changed = fresh
    for i in range(4):
        if min(max(T[i], thrust_min), thrust_max) != cp[C_TCMD + i]:
            changed = True
    if changed:
        for i in range(4):
            Ti = min(max(T[i], thrust_min), thrust_max)
            cp[C_TSTART + i] = Ti if fresh else _thrust(cp, e, i)
            cp[C_TCMD + i] = Ti
        cp[C_T0TIME] = t
        e = _lag_factor(cp, t)
    for r in range(4):
        w = 0.0
        for b in range(4):
            w += cp[C_B + 4 * r + b] * _thrust(cp, e, b)
        wrench[r] = w


@njit(cache=True)
def rotor_input_law(cp, t, y, z, P, n, zdot, Fth, M, diag, ws):
    """The law of kind ``rotor_input``: ``[f; M] = B T(t)`` with the produced thrusts ``T(t)``; ``Fth = -f R e3``
    (``eqn:xddot``). The rotors have no internal state here (``z``, ``zdot`` unused) and no diagnostics.

    Scalar arithmetic: it runs at every integrator stage and allocates nothing.
    """
    e = _lag_factor(cp, t)
    f = M0 = M1 = M2 = 0.0
    for b in range(4):
        Tb = _thrust(cp, e, b)
        f += cp[C_B + b] * Tb
        M0 += cp[C_B + 4 + b] * Tb
        M1 += cp[C_B + 8 + b] * Tb
        M2 += cp[C_B + 12 + b] * Tb
    b3 = thrust_axis(y)
    for k in range(3):
        Fth[k] = -f * b3[k]
    M[0], M[1], M[2] = M0, M1, M2
    return STATUS_OK, f


# An actuator, not a controller: no configuration; the experiment packs its cp with Rotors.make_cp.
ROTOR_INPUT = register_kind(KindRecord(name="rotor_input", code=4, law=rotor_input_law))
