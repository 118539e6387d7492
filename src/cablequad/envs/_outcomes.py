"""Internal: the arithmetic of an environment step, compiled, over a leading lane axis.

:class:`cablequad.envs.cable.CableEnv` calls it with one lane, :class:`cablequad.envs.vector.CableVectorEnv` with
all of its lanes: the same compiled code per lane (scalar loops in a fixed order, no reassociation), so a lane of
the vector environment gives the single environment's observation, reward and ends bit for bit, whatever the
number of lanes. Frames and units: :mod:`cablequad.envs.cable` (inertial frame with e3 down, SI units).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..model.state import LINKS_START, R_AT

# The entries of ``rules``: the action period (s), cos of the largest tilt, the box's half side (m), the crash
# penalty, the steps of an episode, and the reward weights of the payload error, its rate, the link rates and the
# action's change from hover.
DT, COS_TILT, BOX, CRASH, MAX_STEPS, W_ERROR, W_RATE, W_LINK_RATE, W_ACTION = range(9)


@njit(cache=True)
def payload_into(y, n, lengths, out):
    """The payload's position ``x + sum_i l_i q_i`` (m) into ``out[0:3]`` and velocity
    ``v + sum_i l_i omega_i x q_i`` (m/s, ``eqn:qidot``) into ``out[3:6]`` of the flat state ``y``
    (:mod:`cablequad.model.state`) with link lengths ``lengths`` (m)."""
    for j in range(3):
        out[j] = y[j]
        out[3 + j] = y[3 + j]
    for i in range(n):
        q, w, li = LINKS_START + 3 * i, LINKS_START + 3 * n + 3 * i, lengths[i]
        for j in range(3):
            out[j] += li * y[q + j]
        out[3] += li * (y[w + 1] * y[q + 2] - y[w + 2] * y[q + 1])
        out[4] += li * (y[w + 2] * y[q] - y[w] * y[q + 2])
        out[5] += li * (y[w] * y[q + 1] - y[w + 1] * y[q])


@njit(cache=True)
def _clipped(value, high):
    """``value`` in float32, clipped to ``[-high, high]`` (NaN stays NaN, as ``np.clip``)."""
    c = np.float32(value)
    if c < -high:
        return -high
    if c > high:
        return high
    return c


@njit(cache=True)
def assess(Y, n, lengths, goals, k, a, a_hover, finite, rules, high, extra, obs, reward, terminated, truncated,
           error):
    """The outcome of a step for every lane ``b`` (the reward, termination and observation of
    :class:`cablequad.envs.cable.CableEnv`), into the output arrays.

    ``Y[b]`` the flat state after the step, ``lengths[b]`` the link lengths (m), ``goals[b, min(k[b], T - 1)]``
    the rows ``x_d, y_d, y_d'`` of the lane's goals at its action count ``k[b]``, ``a[b]`` the clipped action,
    ``a_hover[b]`` the hover action, ``finite[b]`` whether the step stayed finite; ``rules`` the constants above,
    ``high`` the observation bound (float32), ``extra`` whether the observation ends with ``e, y_d'``. Writes
    ``obs[b]`` (float32), ``reward[b]``, ``terminated[b]``, ``truncated[b]`` and ``error[b] = |e|`` (m).
    """
    ny, T = Y.shape[1], goals.shape[1]
    p = np.empty(6)
    for b in range(Y.shape[0]):
        y = Y[b]
        g = goals[b, min(k[b], T - 1)]
        payload_into(y, n, lengths[b], p)
        ee, ede, ww, aa = 0.0, 0.0, 0.0, 0.0
        ok = finite[b] and y[R_AT + 8] > rules[COS_TILT]  # R_33 = e3 . R e3: the thrust axis's tilt
        for j in range(3):
            e, e_dot = p[j] - g[1, j], p[3 + j] - g[2, j]
            ee += e * e
            ede += e_dot * e_dot
            dx = y[j] - g[0, j]
            ok = ok and abs(dx) <= rules[BOX]
            obs[b, j] = _clipped(dx, high[j])
            if extra:
                obs[b, ny + j] = _clipped(e, high[ny + j])
                obs[b, ny + 3 + j] = _clipped(g[2, j], high[ny + 3 + j])
        for m in range(3, ny):
            obs[b, m] = _clipped(y[m], high[m])
        for i in range(n):
            ok = ok and y[LINKS_START + 3 * i + 2] > 0.0  # q_i . e3 > 0: the link below the quadrotor
        for m in range(LINKS_START + 3 * n, ny):
            ww += y[m] * y[m]
        for j in range(4):
            d = a[b, j] - a_hover[b, j]
            aa += d * d
        cost = rules[W_ERROR] * ee + rules[W_RATE] * ede + rules[W_LINK_RATE] * ww + rules[W_ACTION] * aa
        terminated[b] = not ok
        reward[b] = -rules[DT] * cost - (rules[CRASH] if not ok else 0.0)
        truncated[b] = ok and k[b] >= rules[MAX_STEPS]
        error[b] = np.sqrt(ee)
