"""Simulation results: the :class:`Trajectory` and why a run ended (:class:`TerminationReason`).

Its files are read and written by :mod:`cablequad.simulation.io` (which knows nothing of this class).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..model.dynamics.energy import mass_positions
from ..model.dynamics.fast import pack_params, tensions_into, winds
from ..model.params import Params
from ..model.state import State
from ..schema import quote
from .io import read_npz, write_trajectory
from .kinds import DIAG_LAYOUT


class TerminationReason(str, enum.Enum):
    """Why a run stopped. Everything computed before the stop is kept in the trajectory.

    Attributes
    ----------
    COMPLETED : str
        The run reached its duration.
    NONFINITE_STATE : str
        NaN or inf appeared in the state.
    CONTROLLER_DOMAIN : str
        The control law left its domain (singular thrust, link pointing up, ...).
    INTERRUPTED : str
        Stopped by the user (Ctrl-C).
    CONTROLLER_ERROR : str
        A controller written in Python raised (or returned a bad input); the message has its exception.
    CABLE_SLACK : str
        A rod's tension fell below zero (beyond round-off) under ``simulation.on_slack = "stop"``: the rigid rods
        would push, which a cable cannot; the message names the link and the time.
    """

    COMPLETED = "completed"
    NONFINITE_STATE = "nonfinite_state"  # NaN or inf appeared in the state
    CONTROLLER_DOMAIN = "controller_domain"  # the control law left its domain (singular thrust, link up, ...)
    INTERRUPTED = "interrupted"  # stopped by the user (Ctrl-C)
    CONTROLLER_ERROR = "controller_error"  # a controller written in Python raised
    CABLE_SLACK = "cable_slack"  # a rod went into compression (on_slack = "stop")


@dataclass(frozen=True)
class Trajectory:
    """Samples at ``t = 0, output_interval, ...``; SI units, paper frames (e3 down), N samples of n links.

    Inputs are as applied at ``t``.

    Parameters
    ----------
    t : ndarray, shape (N,)
        Sample times (s).
    x, v : ndarray, shape (N, 3)
        Quadrotor position (m) and velocity (m/s), inertial frame.
    R : ndarray, shape (N, 3, 3)
        Attitude, body to inertial.
    Omega : ndarray, shape (N, 3)
        Angular velocity (rad/s, body frame).
    q, omega : ndarray, shape (N, n, 3)
        Link directions and link angular velocities (rad/s), inertial frame.
    f : ndarray, shape (N,)
        Thrust magnitude (N).
    M : ndarray, shape (N, 3)
        Body moment (N m).
    u : ndarray, shape (N, 3)
        Control force on the quadrotor (N, inertial): ``-f R e3``, or the fictitious input of the simplified model.
    z : ndarray, shape (N, nz)
        The controller's internal states (integral terms).
    work : ndarray, shape (N,)
        Work done by inputs and disturbances since t = 0 (J, integrated with the state).
    diag : ndarray, shape (N, DIAG_SIZE)
        Controller diagnostics, see :attr:`diagnostics`.
    termination : TerminationReason, optional
        Why the run stopped.
    message : str, optional
        When and why it stopped early (empty when completed).
    t_end : float, optional
        Time reached by the integrator (s; the time of the failure if it stopped early).
    wall_time : float, optional
        Computing time (s).
    params : Params or None, optional
        The model that was simulated (saved with the arrays).
    extra : dict, optional
        Further fields saved with the run: ``x_desired`` (m, inertial; shape (3,) or (N, 3)), for a run that
        follows a payload reference ``payload_desired`` (N, 3) (m, inertial) and ``settle_time`` (s), for a run in
        wind (``params.wind`` not calm) ``wind`` (N, 3), the wind at the vehicle (m/s, inertial; the field is
        uniform, so the same at every body), and for a run
        under ``on_slack = "continue"`` ``slack_intervals`` (K, 3): ``(t_start, t_end, link)`` (s, s, 1-based) of
        each time a rod was in compression (``docs/tension-and-slack.md``).
    tension : ndarray, shape (N, n), optional
        Rod tensions at each sample (N), positive when the rod pulls (taut), link 1 at the quadrotor, as the run
        recorded them (the dynamics' own solve, at the sample's state under its inputs). Not given (None):
        computed from the state, ``u`` and ``params`` (:func:`~cablequad.model.dynamics.fast.tensions_into`,
        the same solve), or NaN without ``params``.

    Raises
    ------
    ValueError
        If ``tension`` is given with a shape other than (N, n).
    """

    t: np.ndarray
    x: np.ndarray
    v: np.ndarray
    R: np.ndarray
    Omega: np.ndarray
    q: np.ndarray
    omega: np.ndarray
    f: np.ndarray
    M: np.ndarray
    u: np.ndarray
    z: np.ndarray
    work: np.ndarray  # (N,) J, work done by inputs and disturbances since t = 0 (integrated with the state)
    diag: np.ndarray  # (N, DIAG_SIZE) controller diagnostics, see ``diagnostics``
    termination: TerminationReason = TerminationReason.COMPLETED
    message: str = ""
    t_end: float = 0.0  # s, time reached by the integrator (the time of the failure if it stopped early)
    wall_time: float = 0.0  # s
    params: Params | None = None  # the model that was simulated (saved with the arrays)
    extra: dict = field(default_factory=dict)
    tension: np.ndarray | None = None  # (N, n) N; always an array once constructed (see __post_init__)

    def __post_init__(self):
        N, n = len(self), self.n
        if self.tension is None:
            tension = np.full((N, n), np.nan)
            if self.params is not None:
                Y = np.concatenate([self.x, self.v, self.R.reshape(N, 9), self.Omega, self.q.reshape(N, -1),
                                    self.omega.reshape(N, -1)], axis=1)  # the flat layout of cablequad.model.state
                W = self.extra.get("wind") if isinstance(self.extra, dict) else None
                args = () if W is None or not self.params.has_drag else (
                    np.ascontiguousarray(np.broadcast_to(W, (N, 3)), dtype=float),)
                tensions_into(np.ascontiguousarray(Y, dtype=float), np.ascontiguousarray(self.u, dtype=float),
                              pack_params(self.params), n, tension, *args)
            object.__setattr__(self, "tension", tension)
        elif np.shape(self.tension) != (N, n):
            raise ValueError(f"tension has shape {np.shape(self.tension)}, the trajectory ({N}, {n})")

    @property
    def n(self) -> int:
        """Number of links.

        Returns
        -------
        int
            The second dimension of ``q``.
        """
        return int(self.q.shape[1])

    def __len__(self) -> int:
        return int(self.t.shape[0])

    @property
    def diagnostics(self) -> dict:
        """The controller's quantities by name: ``Psi``, ``e_R``, ``e_Omega``, ``Omega_c``, ``dOmega_c``, ``A``.

        Returns
        -------
        dict of ndarray
            One array per quantity, shape (N,) or (N, 3); NaN where the controller has none (open loop).
        """
        out, k = {}, 0
        for name, width in DIAG_LAYOUT:
            block = self.diag[:, k:k + width]
            out[name] = block[:, 0] if width == 1 else block
            k += width
        return out

    def _model(self, what: str) -> Params:
        if self.params is None:
            raise ValueError(f"the trajectory carries no model parameters: its {what} cannot be computed")
        return self.params

    @property
    def payload(self) -> np.ndarray:
        """Payload position ``x_n = x + sum_i l_i q_i`` at each sample (m, inertial frame, e3 down).

        Returns
        -------
        ndarray, shape (N, 3)
            The last mass of :func:`~cablequad.model.dynamics.energy.mass_positions` (``posvec33``).

        Raises
        ------
        ValueError
            If the trajectory carries no model parameters (the link lengths).
        """
        return mass_positions(self, self._model("payload"))[:, -1, :]

    def state(self, i: int) -> State:
        """The state at one sample.

        Parameters
        ----------
        i : int
            Sample index.

        Returns
        -------
        State
            ``x, v, R, Omega, q, omega`` at ``t[i]``.
        """
        return State(x=self.x[i], v=self.v[i], R=self.R[i], Omega=self.Omega[i], q=self.q[i], omega=self.omega[i])

    def save_npz(self, path) -> None:
        """Write the simulate file format (see :func:`cablequad.simulation.io.write_trajectory`).

        Parameters
        ----------
        path : str or Path
            Destination ``.npz`` file (written atomically).
        """
        write_trajectory(self, Path(path), "npz")

    @classmethod
    def load_npz(cls, path) -> "Trajectory":
        """Read a file written by :meth:`save_npz` (see :func:`cablequad.simulation.io.read_npz`).

        Parameters
        ----------
        path : str or Path
            The ``.npz`` file.

        Returns
        -------
        Trajectory
            The run stored in it.

        Raises
        ------
        OSError
            When the file cannot be opened.
        ValueError
            When it is not a trajectory file of this format, or is damaged (one line saying what is wrong).
        """
        fields = read_npz(Path(path))
        try:
            fields["termination"] = TerminationReason(fields["termination"])
        except ValueError:
            raise ValueError(f"unknown termination {quote(fields['termination'])}") from None
        return cls(**fields)


def wind_record(params: Params, P: np.ndarray, t) -> dict:
    """What a trajectory records of the wind: ``{"wind": (N, 3)}``, the wind at the vehicle (m/s, inertial) at the
    sample times ``t`` from the run's packed model ``P``, when ``params`` has wind; else nothing.

    Parameters
    ----------
    params : Params
        The run's model.
    P : ndarray
        Its packed model with the run's wind table (:func:`~cablequad.model.dynamics.fast.pack_for_run`).
    t : array_like, shape (N,)
        The sample times, s.

    Returns
    -------
    dict
        The ``extra`` entry of the :class:`Trajectory`.
    """
    return {"wind": winds(P.copy(), params.n, t)} if params.wind.active else {}
