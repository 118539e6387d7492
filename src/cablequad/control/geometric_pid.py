"""The quadrotor-only geometric PID controller (Goodarzi, Lee & Lee, ECC 2013), the baseline of Sec. 6, Case I.

It controls the quadrotor as if no cable were attached: the payload's pull is a disturbance for its integral
terms. With ``e_x = x - x_d``, ``e_v = v`` (``x_d`` fixed) and the position integral

    e_i = int (e_v + c_1 e_x) dt,

the ideal thrust is (``e3`` points down, so the hover term enters with a minus sign)

    A = -k_x e_x - k_v e_v - k_i sat_sigma(e_i) - m_c g e3,

``f = -A . R e3``, ``b3c = -A/|A|``, ``R_c`` from ``b1_desired`` and the moment of ``eqn:Mi`` with
``e_I = int (e_Omega + c_2 e_R) dt`` (both from :mod:`.attitude`). ``m_c`` is the controller's mass: the vehicle
mass ``m`` unless set.

``Omega_c`` and ``dOmega_c/dt`` are computed in closed form (no finite differences) along the controller's own
quadrotor-only model, in which the integral term stands for a constant force disturbance:

    m_c xdd  = m_c g e3 - f R e3 + k_i sat_sigma(e_i),
    m_c xddd = -(fd R e3 + f R hat(Omega) e3) + k_i d/dt sat_sigma(e_i),   fd = -Ad . R e3 - A . R hat(Omega) e3,
    Ad  = -k_x e_v - k_v xdd - k_i d/dt sat_sigma(e_i),
    Add = -k_x xdd - k_v xddd - k_i d2/dt2 sat_sigma(e_i),

with ``d/dt sat(e_i) = e_v + c_1 e_x`` and ``d2/dt2 sat(e_i) = xdd + c_1 e_v`` component-wise inside the
saturation, zero where it is active. ``disturbance_estimate = False`` drops the ``k_i sat(e_i)`` terms (the bare
model ``m_c xdd = m_c g e3 - f R e3``). Either model is exact for the plant only in special cases (the bare one:
negligible cable and no ``Delta_x``; the default one: ``k_i sat(e_i) = Delta_x``, which is true at the
equilibrium). The default is needed for the integral action to work: under a horizontal ``Delta_x`` the bare
model believes ``xdd = -Delta_x / m_c`` at the goal, so ``Omega_c`` keeps a constant bias there, and the
attitude integral of ``e_Omega`` settles at ``e_R != 0``. That leaves a steady position and attitude error
(``docs/paper-notes.md``). Whichever model is used, the controller is wrong about its acceleration by the
cable tension over ``m_c``.

Anti-windup (default on): ``e_i`` stops integrating outward once ``|e_i,k| >= sigma`` (beyond it ``sat`` has no
effect), and ``e_I`` stops integrating outward beyond ``integral_R_max``, as in :mod:`.geometric`.

Gain defaults (SI): ``k_x = 12.8 N/m``, ``k_v = 4.22 N s/m``, ``k_R = 0.65 N m/rad``, ``k_Omega = 0.11 N m s/rad``,
``k_I = 1.5 N m/(rad s)``, ``c_1 = c_2 = 0.7 1/s`` are the paper's Sec. 5 values (which list ``c_1`` although the
cable controller has no use for it; presumably inherited from the ECC design). ``k_i = 4 N/m`` and
``sigma = 0.25 m`` are cablequad's (the IJCAS paper gives none): per axis the closed loop
``m s^3 + k_v s^2 + (k_x + k_i) s + k_i c_1`` then keeps the PD pair close to where the PD gains alone put it and
adds one slow real pole for the integral, and ``k_i sigma`` bounds the compensable ``|Delta_x|_inf`` (it exceeds
the weight of the Sec. 6 payload). The poles and damping ratios on the Sec. 6 vehicle: ``docs/measurements.md``.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from numba import njit

from ..model.geometry import dot3
from ..model.state import V_AT, X_AT, thrust_axis, thrust_axis_rate, vec3
from ..schema import Flag, Heading, NonNegative, Number, Positive, Vec3, setting
from ..simulation.kinds import DIAG_A, CompiledController, KindRecord, register_kind
from . import design
from .attitude import STATUS_MESSAGES, attitude_loop, stop_outward
from .base import ControllerConfig

GEOMETRIC_PID_STATUS = STATUS_MESSAGES

# Layout of the parameter array cp.
(H_KX, H_KV, H_KI, H_C1, H_SIGMA, H_KR, H_KW, H_KIR, H_C2, H_USE_I, H_ANTIWINDUP, H_EI_MAX, H_PSI_MAX, H_MASS,
 H_G, H_ESTIMATE) = range(16)
H_XD, H_B1D, H_J = 16, 19, 22
SIZE = 31


@njit(cache=True)
def geometric_pid_law(cp, t, y, z, n, zdot, Fth, M, diag):
    """Evaluate the controller (layout of ``cp`` above); ``z = [e_i (3), e_I (3)]``.

    Writes ``Fth = -f R e3``, ``M``, ``zdot`` and ``diag``; returns ``(status, f)``. The cable (``n`` links)
    is ignored.
    """
    kx, kv, ki, c1, sigma = cp[H_KX], cp[H_KV], cp[H_KI], cp[H_C1], cp[H_SIGMA]
    mc, g = cp[H_MASS], cp[H_G]
    use_i = cp[H_USE_I] > 0.5
    antiwindup = cp[H_ANTIWINDUP] > 0.5
    # Scalar arithmetic on 3-vectors (tuples): nothing is allocated.
    x = vec3(y, X_AT)
    ex = (x[0] - cp[H_XD], x[1] - cp[H_XD + 1], x[2] - cp[H_XD + 2])
    ev = vec3(y, V_AT)

    # Position integral e_i, its saturated value and which components are inside the saturation.
    if use_i:
        s = (min(sigma, max(-sigma, z[0])), min(sigma, max(-sigma, z[1])), min(sigma, max(-sigma, z[2])))
        inside = (1.0 if -sigma < z[0] < sigma else 0.0, 1.0 if -sigma < z[1] < sigma else 0.0,
                  1.0 if -sigma < z[2] < sigma else 0.0)
    else:
        s = (0.0, 0.0, 0.0)
        inside = (0.0, 0.0, 0.0)
    for k in range(3):
        rate = ev[k] + c1 * ex[k]
        if use_i:
            zdot[k] = stop_outward(z[k], rate, sigma) if antiwindup else rate
        else:
            zdot[k] = 0.0

    mg = mc * g
    A = (-kx * ex[0] - kv * ev[0] - ki * s[0], -kx * ex[1] - kv * ev[1] - ki * s[1],
         -kx * ex[2] - kv * ev[2] - ki * s[2] - mg)
    for k in range(3):
        diag[DIAG_A + k] = A[k]

    b3 = thrust_axis(y)
    f = -dot3(A, b3)
    for k in range(3):
        Fth[k] = -f * b3[k]

    # dA/dt and d2A/dt2 along the controller's quadrotor-only model, with (est = 1) or without (est = 0) the
    # integral's estimate k_i sat(e_i) of a constant force disturbance.
    est = ki / mc if cp[H_ESTIMATE] > 0.5 else 0.0
    fm = f / mc
    xdd = (-fm * b3[0] + est * s[0], -fm * b3[1] + est * s[1], g - fm * b3[2] + est * s[2])
    sd = (inside[0] * (ev[0] + c1 * ex[0]), inside[1] * (ev[1] + c1 * ex[1]), inside[2] * (ev[2] + c1 * ex[2]))
    Ad = (-kx * ev[0] - kv * xdd[0] - ki * sd[0], -kx * ev[1] - kv * xdd[1] - ki * sd[1],
          -kx * ev[2] - kv * xdd[2] - ki * sd[2])
    b3d = thrust_axis_rate(y)
    fd = -dot3(Ad, b3) - dot3(A, b3d)
    xddd = (-(fd * b3[0] + f * b3d[0]) / mc + est * sd[0], -(fd * b3[1] + f * b3d[1]) / mc + est * sd[1],
            -(fd * b3[2] + f * b3d[2]) / mc + est * sd[2])
    sdd = (inside[0] * (xdd[0] + c1 * ev[0]), inside[1] * (xdd[1] + c1 * ev[1]), inside[2] * (xdd[2] + c1 * ev[2]))
    Add = (-kx * xdd[0] - kv * xddd[0] - ki * sdd[0], -kx * xdd[1] - kv * xddd[1] - ki * sdd[1],
           -kx * xdd[2] - kv * xddd[2] - ki * sdd[2])

    J = (cp[H_J], cp[H_J + 1], cp[H_J + 2], cp[H_J + 3], cp[H_J + 4], cp[H_J + 5], cp[H_J + 6], cp[H_J + 7],
         cp[H_J + 8])
    b1d = (cp[H_B1D], cp[H_B1D + 1], cp[H_B1D + 2])
    status = attitude_loop(A, Ad, Add, b1d, mg, y, J, cp[H_KR], cp[H_KW], cp[H_KIR], cp[H_C2], z, zdot, 3, use_i,
                           antiwindup, cp[H_EI_MAX], cp[H_PSI_MAX], diag, M)
    return status, f


# ------------------------------------------------------------------------------------------------------------
# Configuration
# ------------------------------------------------------------------------------------------------------------
class GeometricPID(ControllerConfig):
    """``[controller]`` with ``kind = "geometric_pid"``: the quadrotor-only geometric PID controller (Case I).

    From ECC 2013, used in the paper's Sec. 6, Case I. SI units, inertial frame with e3 down. The module docstring
    gives the law and why each default was chosen. ``mass`` is the mass the controller believes it carries (none:
    the vehicle mass alone, so the cable and payload are a disturbance for ``e_i``). ``disturbance_estimate``: the
    model behind ``Omega_c`` and ``dOmega_c/dt`` includes the integral's force ``k_i sat(e_i)`` (false: the bare
    quadrotor model).
    """

    kind: Literal["geometric_pid"] = setting("geometric_pid", doc="the controller", title="controller kind")
    position_desired: Vec3 = setting((0.0, 0.0, 0.0), unit="m", doc="set point x_d, inertial frame")
    b1_desired: Heading = setting((1.0, 0.0, 0.0), doc="desired direction b1d of the first body axis")
    k_x: Positive = setting(design.PAPER_KX, unit="N/m", doc="position gain")
    k_v: Positive = setting(design.PAPER_KV, unit="N s/m", doc="velocity gain")
    k_i: NonNegative = setting(4.0, unit="N/m", doc="gain of the position integral sat_sigma(e_i)")
    c_1: Positive = setting(design.PAPER_C1, unit="1/s", doc="e_i = int (e_v + c_1 e_x) dt")
    sigma: Positive = setting(0.25, unit="m", doc="saturation of e_i; k_i sigma bounds the compensable "
                              "|Delta_x|_inf")
    k_R: Positive = setting(design.PAPER_KR, unit="N m/rad", doc="attitude gain")
    k_Omega: Positive = setting(design.PAPER_KOMEGA_R, unit="N m s/rad", doc="angular velocity gain")
    k_I: NonNegative = setting(design.PAPER_KI, unit="N m/(rad s)", doc="gain of the attitude integral e_I")
    c_2: Positive = setting(design.PAPER_C2, unit="1/s", doc="e_I = int (e_Omega + c_2 e_R) dt")
    mass: Positive | None = setting(None, unit="kg", doc="the mass m_c the controller believes it carries; none: "
                                    "the vehicle mass m")
    integral: Flag = setting(True, doc="both integral terms (e_i and e_I)")
    anti_windup: Flag = setting(True, doc="stop integrating e_i outward beyond sigma, and e_I beyond "
                                "integral_R_max")
    integral_R_max: Positive = setting(0.1, unit="rad s", doc="bound on the |e_I| components with anti-windup")
    psi_max: Number | None = setting(None, gt=0, lt=2, doc="stop the run when Psi reaches it; none: no bound")
    rate: Positive | None = setting(None, unit="Hz", doc="zero-order-hold rate; none: evaluated at every "
                                    "integrator stage")
    disturbance_estimate: Flag = setting(True, doc="the model behind Omega_c includes the integral's force "
                                         "k_i sat(e_i)")


def _pack(config: GeometricPID, params, horizon=None) -> CompiledController:
    mc = params.mass if config.mass is None else float(config.mass)
    b1d = np.asarray(config.b1_desired, float)
    cp = np.zeros(SIZE)
    cp[H_KX], cp[H_KV], cp[H_KI], cp[H_C1], cp[H_SIGMA] = config.k_x, config.k_v, config.k_i, config.c_1, config.sigma
    cp[H_KR], cp[H_KW], cp[H_KIR], cp[H_C2] = config.k_R, config.k_Omega, config.k_I, config.c_2
    cp[H_USE_I] = 1.0 if config.integral else 0.0
    cp[H_ANTIWINDUP] = 1.0 if config.anti_windup else 0.0
    cp[H_EI_MAX] = config.integral_R_max
    cp[H_PSI_MAX] = config.psi_max if config.psi_max is not None else -1.0
    cp[H_MASS], cp[H_G] = mc, params.gravity
    cp[H_ESTIMATE] = 1.0 if config.disturbance_estimate else 0.0
    cp[H_XD:H_XD + 3] = config.position_desired
    cp[H_B1D:H_B1D + 3] = b1d / np.linalg.norm(b1d)
    cp[H_J:H_J + 9] = params.inertia.ravel()
    return CompiledController(kind=GEOMETRIC_PID.code, cp=cp, z0=np.zeros(6), rate_hz=config.rate)


@njit(cache=True, inline="always")
def _geometric_pid_call(cp, t, y, z, P, n, zdot, Fth, M, diag, ws):
    return geometric_pid_law(cp, t, y, z, n, zdot, Fth, M, diag)


GEOMETRIC_PID = register_kind(KindRecord(name="geometric_pid", code=3, law=_geometric_pid_call, config=GeometricPID,
                                         compile=_pack, status_messages=GEOMETRIC_PID_STATUS, setpoint=H_XD))
