"""The linear model of Prop. 2 and its closed loop as python-control ``StateSpace`` systems (optional extra).

- :func:`plant_statespace`: the open-loop plant ``eqn:Lin`` (``prop:FDMM``), ``z1' = A_ol z1 + B_ol du``.
- :func:`closed_loop_statespace`: the same plant under ``eqn:delu`` with given gains (the paper's, LQR's or your
  own), driven by a quadrotor position set point and a force disturbance.

With them python-control's tools apply directly: ``control.bode_plot``, ``control.margin``, ``control.lqr``,
``control.dcgain``, ``control.feedback``. python-control is imported when one of these functions is called, so
``cablequad`` does not depend on it: install it with ``pip install cablequad[control]``.

*Signals* (the conventions of :mod:`cablequad.model.linearization`; inertial frame, e3 down, SI units):

- states ``z1 = [x; xdot]`` of size ``4n + 6``: ``dx[0..2]`` the quadrotor's displacement from the hover point
  (m), ``eta<i>[0..1]`` the chart coordinates ``C^T xi_i`` of link i = 1..n (rad; link i deflects horizontally by
  ``S eta_i``, :data:`~cablequad.model.linearization.DEFLECTION`), then their rates ``v[0..2]`` (m/s) and
  ``eta<i>_dot[0..1]`` (rad/s);
- plant inputs ``du[0..2]``: the fictitious force ``du = u + M00 g e3`` of ``eqn:delxLin`` (N), i.e. the control
  force ``-f R e3`` minus its hover value (:func:`~cablequad.model.linearization.hover_input`);
- outputs, ``outputs="state"``: the states themselves (``C = I``, ``D = 0``); ``outputs="positions"``: ``dx[0..2]``
  and the payload's displacement ``payload[0..2] = dx + sum_i l_i S eta_i`` (m), the first order of
  ``x_n = x + sum_i l_i q_i`` (``posvec33``) at ``q_i = e3 + S eta_i`` (``eqn:delqLin``).
"""

from __future__ import annotations

import numpy as np

from ..control.design import closed_loop, lqr_gains
from ..model.linearization import DEFLECTION, linearize
from ..model.params import Params

#: The ``outputs`` choices of :func:`plant_statespace` and :func:`closed_loop_statespace`.
OUTPUTS = ("state", "positions")


def _control():
    """Import python-control, or say which extra installs it."""
    try:
        import control
    except ImportError as exc:
        raise ImportError("python-control is needed for cablequad.analysis.interop: "
                          "pip install cablequad[control]") from exc
    return control


def state_names(n: int) -> list[str]:
    """Names of the ``4n + 6`` states ``z1 = [x; xdot]`` of Prop. 2, in order.

    Parameters
    ----------
    n : int
        Number of links.

    Returns
    -------
    list of str
        ``dx[0..2]`` (m), ``eta<i>[0..1]`` (rad) for links i = 1..n, ``v[0..2]`` (m/s), ``eta<i>_dot[0..1]``
        (rad/s).
    """
    def links(suffix: str) -> list[str]:
        return [f"eta{i}{suffix}[{k}]" for i in range(1, n + 1) for k in range(2)]

    return [f"dx[{k}]" for k in range(3)] + links("") + [f"v[{k}]" for k in range(3)] + links("_dot")


def _outputs(params: Params, outputs: str):
    """``(C, names)``: the output matrix on ``z1`` and the output names of an ``outputs`` choice."""
    n = params.n
    dim = 4 * n + 6
    if outputs == "state":
        return np.eye(dim), state_names(n)
    if outputs == "positions":
        Cy = np.zeros((6, dim))
        Cy[:3, :3] = Cy[3:, :3] = np.eye(3)
        for i, length in enumerate(params.link_lengths):
            Cy[3:, 3 + 2 * i:5 + 2 * i] = length * DEFLECTION
        return Cy, [f"dx[{k}]" for k in range(3)] + [f"payload[{k}]" for k in range(3)]
    raise ValueError(f"outputs must be one of {', '.join(OUTPUTS)}, not {outputs!r}")


def plant_statespace(params: Params, outputs: str = "state"):
    """The open-loop linear plant of ``prop:FDMM`` (``eqn:Lin``) as a ``control.StateSpace``.

    ``d/dt z1 = A_ol z1 + B_ol du`` with ``A_ol``, ``B_ol`` of :func:`cablequad.model.linearization.linearize`;
    the signals are those of the module docstring. At hover the vertical channel is ``1 / (M00 s^2)`` for any n
    (the links do not enter it to first order); each horizontal channel ``du[k] -> dx[k]`` behaves as
    ``1 / (M00 s^2)`` well below the cable's modes and as ``1 / (m s^2)`` well above them.

    Parameters
    ----------
    params : Params
        The model (masses in kg, lengths in m, ``g`` in m/s^2); n links. The disturbances play no part.
    outputs : {"state", "positions"}, optional
        The full state (default), or the quadrotor's and the payload's displacements (m).

    Returns
    -------
    control.StateSpace
        Inputs ``du[0..2]`` (N), states ``z1`` (:func:`state_names`), the chosen outputs; ``D = 0``.

    Raises
    ------
    ValueError
        For another ``outputs``.
    ImportError
        Without python-control (``pip install cablequad[control]``).
    """
    control = _control()
    model = linearize(params)
    Cy, names = _outputs(params, outputs)
    return control.ss(model.A_ol, model.B_ol, Cy, np.zeros((Cy.shape[0], 3)), states=state_names(params.n),
                      inputs=[f"du[{k}]" for k in range(3)], outputs=names, name=f"cablequad plant n={params.n}")


def closed_loop_statespace(params: Params, Kx=None, Kxd=None, outputs: str = "state"):
    """The linear plant under ``eqn:delu`` as a ``control.StateSpace``, driven by a set point and a disturbance.

    The law is ``du = -Kx (x - [r; 0]) - Kxd xdot + w``: ``r`` displaces the quadrotor's position set point
    ``x_d`` (m) and ``w`` is a force added at the quadrotor (N, e.g. ``Delta_x``). So
    ``A = [[0, I], [-M^-1 (G + B Kx), -M^-1 B Kxd]]`` (:func:`cablequad.control.design.closed_loop`) and
    ``B = [B_ol Kx[:, :3], B_ol]``. At rest ``G eta = 0`` forces ``eta = 0``, so the DC gain from ``r`` to the
    quadrotor's and the payload's positions is the identity and from ``w`` it is ``Kx[:, :3]^-1``.

    Parameters
    ----------
    params : Params
        The model; n links.
    Kx, Kxd : array_like, shape (3, 2n+3), optional
        Gains on ``x`` and ``xdot`` (N per state unit), e.g. :func:`cablequad.control.design.paper_gains`; both
        default to :func:`cablequad.control.design.lqr_gains` with its Bryson weights.
    outputs : {"state", "positions"}, optional
        As in :func:`plant_statespace`.

    Returns
    -------
    control.StateSpace
        Inputs ``r[0..2]`` (m) then ``w[0..2]`` (N), states ``z1``, the chosen outputs; ``D = 0``.

    Raises
    ------
    ValueError
        If only one of ``Kx``, ``Kxd`` is given, for gains of the wrong shape, or for another ``outputs``.
    ImportError
        Without python-control (``pip install cablequad[control]``).
    """
    control = _control()
    if (Kx is None) != (Kxd is None):
        raise ValueError("give both Kx and Kxd, or neither (LQR gains)")
    if Kx is None:
        Kx, Kxd = lqr_gains(params)
    model = linearize(params)
    A = closed_loop(model, Kx, Kxd)
    B = np.hstack([model.B_ol @ np.asarray(Kx, dtype=float)[:, :3], model.B_ol])
    Cy, names = _outputs(params, outputs)
    return control.ss(A, B, Cy, np.zeros((Cy.shape[0], 6)), states=state_names(params.n),
                      inputs=[f"r[{k}]" for k in range(3)] + [f"w[{k}]" for k in range(3)], outputs=names,
                      name=f"cablequad closed loop n={params.n}")
