"""What the simulator needs from a controller, and the registry from configuration to compiled law."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from ..schema import Config


class ControllerConfig(Config):
    """Base of the controller configurations: each kind is one validated, frozen table whose ``kind`` field
    names the controller (the scenario's ``[controller]`` table is the union of the kinds). Errors from Python
    construction read ``controller.<key>: <what is wrong>``."""

    error_root: ClassVar[str] = "controller"

    def resolve(self, params) -> "ControllerConfig":
        """This configuration with every default that depends on the model ``params`` filled in; the one place
        such defaults are decided, used by the scenario and by every compile. Raises
        :class:`~cablequad.errors.ScenarioError` naming ``controller.<key>`` when no default fits the model."""
        return self


@dataclass(frozen=True)
class CompiledController:
    """A control law ready for :func:`cablequad.control.compiled.control_law`.

    Attributes:
        kind: integer kind code understood by ``control_law``.
        cp: flat float64 parameters of the law.
        z0: initial controller state (integral terms), shape (nz,).
        rate_hz: sample rate for zero-order hold, or None to evaluate at every integrator stage.
        simplified: True when the law drives the simplified model (the force ``u`` acts directly, ``eqn:xddot_sim``).
        status_messages: text for each non-zero status code the law can return.
        workspace: floats of scratch space the law needs (allocated once per run, see :meth:`scratch`).
    """

    kind: int
    cp: np.ndarray
    z0: np.ndarray = field(default_factory=lambda: np.zeros(0))
    rate_hz: float | None = None
    simplified: bool = False
    status_messages: dict = field(default_factory=dict)
    workspace: int = 0

    @property
    def nz(self) -> int:
        return int(self.z0.size)

    def scratch(self) -> np.ndarray:
        """A fresh scratch array for the law (at least one float, so that compiled code always gets an array)."""
        return np.empty(max(self.workspace, 1))


_COMPILERS = {}


def register(kind: str):
    """Register ``fn(config, params) -> CompiledController`` for configurations whose ``kind`` is ``kind``."""
    def deco(fn):
        _COMPILERS[kind] = fn
        return fn
    return deco


def compile_controller(config, params) -> CompiledController:
    """Compile a controller configuration (anything with a ``kind`` attribute) for ``params``."""
    try:
        fn = _COMPILERS[config.kind]
    except KeyError:
        raise ValueError(f"unknown controller kind {config.kind!r}; known: {sorted(_COMPILERS)}") from None
    return fn(config, params)
