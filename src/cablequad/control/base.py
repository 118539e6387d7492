"""The base of the controller configurations; the simulator's side of a controller is in
:mod:`cablequad.simulation.kinds` (each controller module registers its kind there)."""

from __future__ import annotations

from typing import ClassVar

from ..schema import Config
from ..simulation.kinds import CompiledController, compile_controller


class ControllerConfig(Config):
    """Base of the controller configurations: one validated, frozen table per controller kind.

    Each kind's ``kind`` field names the controller; the scenario's ``[controller]`` table is the union of the kinds.
    Errors from Python construction read ``controller.<key>: <what is wrong>``. Each subclass's ``Parameters``
    section is generated from its fields (:class:`cablequad.schema.Table`).
    """

    error_root: ClassVar[str] = "controller"

    def resolve(self, params) -> "ControllerConfig":
        """Fill in every default that depends on the model: the one place such defaults are decided.

        Used by the scenario and by every compile; the base class has none and returns ``self``.

        Parameters
        ----------
        params : cablequad.model.params.Params
            The model the controller will fly (masses in kg, lengths in m, inertia in kg m^2).

        Returns
        -------
        ControllerConfig
            A configuration of the same kind with no model-dependent default left unset.

        Raises
        ------
        ScenarioError
            In subclasses, naming ``controller.<key>`` when no default fits the model.
        """
        return self


__all__ = ["CompiledController", "ControllerConfig", "compile_controller"]
