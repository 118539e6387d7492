"""Physical parameters of the quadrotor and the cable, and the inertia coefficients of ``eqn:Mij``.

Frames and units (paper, Sec. 2): inertial frame with e3 pointing down (along gravity); SI units throughout.
The cable is n serial massless rigid links; the mass of link i is concentrated at its outboard end, so
``link_masses[-1]`` is the payload.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .arrays import readonly
from .wind import Wind


@dataclass(frozen=True)
class Params:
    """Parameters of the model of Prop. 1 (``eqn:ELwm``), frozen; every array is a read-only float64 copy.

    Parameters
    ----------
    mass : float
        Quadrotor mass ``m``, kg.
    inertia : array_like, shape (3, 3) or (3,)
        Quadrotor inertia ``J`` about its mass centre, body frame, kg m^2 (symmetric positive definite); a
        3-vector is the diagonal.
    link_masses : array_like, shape (n,)
        Point masses ``m_i`` at the outboard end of each link, kg; the last one is the payload.
    link_lengths : array_like, shape (n,)
        Link lengths ``l_i``, m.
    gravity : float, optional
        ``g``, m/s^2, acting along +e3 (e3 points down). Default 9.81.
    force_disturbance : array_like, shape (3,), optional
        ``Delta_x``, N, inertial frame, acting on the quadrotor (``eqn:xddot``). Default zero.
    moment_disturbance : array_like, shape (3,), optional
        ``Delta_R``, N m, body frame (``eqn:Wdot``). Default zero.
    vehicle_drag : array_like, shape (3,), optional
        ``D``, N s/m, the quadrotor's linear drag coefficients along the body axes:
        ``F_0 = -R diag(D) R^T (v - w)`` (``docs/wind-and-drag.md``). Default zero.
    cable_drag : array_like, shape (n,), optional
        ``c_i``, kg/m, the quadratic drag of each point mass: ``F_i = -c_i |v_i - w| (v_i - w)``. Default (or
        empty): zero.
    wind : Wind, optional
        The wind ``w(t)``, uniform in space (:class:`cablequad.model.wind.Wind`). Default calm.

    Raises
    ------
    ValueError
        If ``link_masses`` and ``link_lengths`` are empty or of different lengths, ``cable_drag`` has another
        length, or a drag coefficient is negative.
    """

    mass: float
    inertia: np.ndarray
    link_masses: np.ndarray
    link_lengths: np.ndarray
    gravity: float = 9.81
    force_disturbance: np.ndarray = field(default_factory=lambda: np.zeros(3))
    moment_disturbance: np.ndarray = field(default_factory=lambda: np.zeros(3))
    vehicle_drag: np.ndarray = field(default_factory=lambda: np.zeros(3))
    cable_drag: np.ndarray = field(default_factory=lambda: np.zeros(0))
    wind: Wind = field(default_factory=Wind)

    def __post_init__(self):
        J = np.asarray(self.inertia, dtype=float)
        if J.shape == (3,):
            J = np.diag(J)
        object.__setattr__(self, "mass", float(self.mass))
        object.__setattr__(self, "gravity", float(self.gravity))
        object.__setattr__(self, "inertia", readonly(J, (3, 3)))
        object.__setattr__(self, "link_masses", readonly(self.link_masses).ravel())
        object.__setattr__(self, "link_lengths", readonly(self.link_lengths).ravel())
        object.__setattr__(self, "force_disturbance", readonly(self.force_disturbance, (3,)))
        object.__setattr__(self, "moment_disturbance", readonly(self.moment_disturbance, (3,)))
        if self.link_masses.shape != self.link_lengths.shape or self.link_masses.size < 1:
            raise ValueError("link_masses and link_lengths must be non-empty and of equal length")
        object.__setattr__(self, "vehicle_drag", readonly(self.vehicle_drag, (3,)))
        c = readonly(self.cable_drag).ravel()
        object.__setattr__(self, "cable_drag", readonly(np.zeros(self.n)) if c.size == 0 else c)
        if self.cable_drag.shape != self.link_masses.shape:
            raise ValueError("cable_drag must have one entry per link")
        if np.any(self.vehicle_drag < 0) or np.any(self.cable_drag < 0):
            raise ValueError("drag coefficients must be >= 0")

    # ---- derived quantities (eqn:Mij) -------------------------------------------------------------
    @property
    def n(self) -> int:
        """Number of links."""
        return int(self.link_masses.size)

    @property
    def tail_masses(self) -> np.ndarray:
        """``sum_{a=i}^n m_a`` for each i (kg): the mass hanging from link i."""
        return np.cumsum(self.link_masses[::-1])[::-1]

    @property
    def M00(self) -> float:
        """Total mass ``m + sum m_i`` (kg), ``eqn:Mij``."""
        return float(self.mass + self.link_masses.sum())

    @property
    def M0(self) -> np.ndarray:
        """``M_0i = sum_{a=i}^n m_a l_i`` (kg m), ``eqn:Mij``."""
        return self.tail_masses * self.link_lengths

    @property
    def Mlinks(self) -> np.ndarray:
        """``M_ij = (sum_{a=max(i,j)}^n m_a) l_i l_j`` (kg m^2), ``eqn:Mij``, shape (n, n)."""
        tail = self.tail_masses
        idx = np.arange(self.n)
        big = tail[np.maximum.outer(idx, idx)]
        return big * np.outer(self.link_lengths, self.link_lengths)

    @property
    def has_drag(self) -> bool:
        """Whether any drag coefficient is non-zero (the wind then acts on the chain).

        Returns
        -------
        bool
            ``any(vehicle_drag) or any(cable_drag)``.
        """
        return bool(np.any(self.vehicle_drag)) or bool(np.any(self.cable_drag))

    def without_drag(self) -> "Params":
        """The same model in still air with no drag: the model of a controller blind to the wind.

        Returns
        -------
        Params
            Zero ``vehicle_drag`` and ``cable_drag``, calm ``wind``.
        """
        return self.with_(vehicle_drag=np.zeros(3), cable_drag=np.zeros(self.n), wind=Wind())

    @property
    def hover_thrust(self) -> float:
        """Thrust ``M00 g`` (N) that holds the hanging equilibrium at rest."""
        return self.M00 * self.gravity

    def with_(self, **changes) -> "Params":
        """A copy with some fields replaced.

        Parameters
        ----------
        **changes
            New values of fields, by name (units as in :class:`Params`). A copy with another number of links
            and no ``cable_drag`` given has zero cable drag, if the original had no drag.

        Returns
        -------
        Params
            The copy, validated like a new instance.
        """
        d = {k: getattr(self, k) for k in self.__dataclass_fields__}
        d.update(changes)
        if "cable_drag" not in changes and not self.has_drag and np.size(d["link_masses"]) != self.n:
            d["cable_drag"] = np.zeros(0)  # another number of links, still no drag
        return Params(**d)
