"""The ``[montecarlo]`` table: which scenario keys to sample from which distributions, and the convergence
criterion.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Annotated, Any, Literal, Union, cast

import numpy as np
from pydantic import AfterValidator, Field, PrivateAttr, ValidationInfo, model_validator

from ...errors import ScenarioError
from ...schema import Note, Number, Positive, Table, did_you_mean, exactly, fail, setting, validate

SWING_KEY = "initial.swing_angle_deg"
SETTLING_QUANTILES = (0.05, 0.25, 0.5, 0.75, 0.95)

#: The outcome columns of the samples table, after ``sample`` and the sampled columns, with their types.
OUTCOME_COLUMNS = {
    "converged": "bool",
    "settling_time_s": "float64",            # first time after which |x - x_d| <= position_tolerance for good
    "peak_link_deflection_deg": "float64",   # max over time and links of the angle between q_i and e3
    "peak_tilt_deg": "float64",              # max over time of the angle between R e3 and e3
    "final_position_error_m": "float64",
    "final_e_q": "float64",
    "final_e_omega_rad_s": "float64",
    "final_Psi": "float64",
    "final_link_deflection_deg": "float64",  # largest link deflection at the last sample
    "min_tension_N": "float64",              # smallest recorded rod tension (N, < 0 only where a rod pushed)
    "t_end_s": "float64",
    "termination": "string",                 # completed, cable_slack, nonfinite_state, controller_domain, ...
    "message": "string",
    "wall_time_s": "float64",
}


class CampaignError(ScenarioError):
    """A ``[montecarlo]`` table that cannot be used; ``str()`` is one line naming the field.

    Parameters
    ----------
    field : str
        Where the problem is, below ``scenario.montecarlo``, e.g. ``scenario.montecarlo.parameters["vehicle.mass"]``.
    reason : str
        What is wrong; line breaks are joined into one line.
    """


# ---- the [montecarlo] table --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ParameterSpec:
    """One sampled scenario key, checked against the scenario.

    Parameters
    ----------
    key : str
        The dotted scenario key (``initial.swing_angle_deg`` for the straight-cable swing), values in its unit.
    dist : str
        The distribution: ``"uniform"``, ``"normal"`` or ``"choice"``.
    args : dict
        The distribution's arguments: ``low``, ``high``; ``mean``, ``std`` (and ``clip``); or ``values``.
    size : int or None
        None for a scalar key, else the number of entries of the list-valued key (one column each).
    kind : str
        The column type: ``"float64"``, ``"int64"`` (a choice among integers), ``"bool"`` or ``"string"``.
    whole : bool, default False
        Whether a choice is among whole lists for a list-valued key.
    """

    key: str
    dist: str
    args: dict
    size: int | None
    kind: str  # column type: "float64", "int64", "bool" or "string"
    whole: bool = False  # choice among whole lists for a list-valued key

    @property
    def columns(self) -> list[str]:
        """The columns of this key in the samples table.

        Returns
        -------
        list of str
            ``[key]`` for a scalar key, else ``key[0] ... key[size - 1]``.
        """
        return [self.key] if self.size is None else [f"{self.key}[{i}]" for i in range(self.size)]


@dataclass(frozen=True)
class MonteCarloSpec:
    """A campaign's checked ``[montecarlo]`` table: the sampled keys and the convergence criterion.

    Parameters
    ----------
    parameters : tuple of ParameterSpec
        The sampled keys, in table order (the order in which each sample draws them).
    position_tolerance : float
        Largest ``|x - x_d|`` (m) at the end of a converged run, and the band of the settling time.
    deflection_tolerance_deg : float
        Largest link deflection from e3 (deg) at the end of a converged run.
    """
    parameters: tuple[ParameterSpec, ...]
    position_tolerance: float
    deflection_tolerance_deg: float

    @property
    def columns(self) -> list[str]:
        """The sampled columns of the samples table, key by key.

        Returns
        -------
        list of str
            Each parameter's :attr:`ParameterSpec.columns`, in table order.
        """
        return [c for p in self.parameters for c in p.columns]


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _number_or_numbers(value: Any) -> Any:
    """A finite number, or an array of them (one per entry of a list-valued key; the count is checked with the
    key)."""
    if _is_number(value):
        return value
    if isinstance(value, (list, tuple)):
        for i, v in enumerate(value):
            if not _is_number(v):
                raise fail(f"expected a finite number, got {v!r}", at=(i,))
        return list(value)
    raise fail(f"expected a finite number or an array of them, got {value!r}")


def _low_high(clip: tuple) -> tuple:
    if not clip[0] <= clip[1]:
        raise fail(f"expected [low, high] with low <= high, got {list(clip)!r}")
    return clip


def _not_empty(values: tuple) -> tuple:
    if not values:
        raise fail("expected a non-empty array, got []")
    return values


Numbers = Annotated[Any, AfterValidator(_number_or_numbers), Note("a number, or one per entry of the key")]


class Uniform(Table):
    """``{ dist = "uniform", low, high }``: uniform on [low, high]."""

    dist: Literal["uniform"] = setting("uniform", doc="the distribution", title="distribution")
    low: Numbers = setting(doc="lower bound (same unit as the key)")
    high: Numbers = setting(doc="upper bound, >= low")


class Normal(Table):
    """``{ dist = "normal", mean, std, clip }``: Gaussian, optionally clipped to [lo, hi]."""

    dist: Literal["normal"] = setting("normal", doc="the distribution", title="distribution")
    mean: Numbers = setting(doc="mean (same unit as the key)")
    std: Numbers = setting(doc="standard deviation, >= 0")
    clip: Annotated[tuple[Number, ...], exactly(2), AfterValidator(_low_high)] | None = setting(
        None, doc="[low, high] every draw is clipped to; none: not clipped")


class Choice(Table):
    """``{ dist = "choice", values }``: one of the values, equally likely."""

    dist: Literal["choice"] = setting("choice", doc="the distribution", title="distribution")
    values: Annotated[tuple[Any, ...], AfterValidator(_not_empty)] = setting(
        doc="numbers, booleans or strings of one type; for a list-valued key also whole lists")


Distribution = Annotated[Union[Uniform, Normal, Choice], Field(discriminator="dist")]


class Convergence(Table):
    """``[montecarlo.convergence]``: when a run counts as converged."""

    position_tolerance: Positive = setting(0.01, unit="m", doc="|x - x_d| at the end (and the band of the "
                                           "settling time)")
    deflection_tolerance_deg: Positive = setting(2.0, unit="deg", doc="largest link deflection from e3 at the end")


class MonteCarloTable(Table):
    """``[montecarlo]``: which scenario keys to sample from which distributions (dotted keys, as in
    ``Scenario.with_overrides``), and the convergence criterion; read by ``cablequad montecarlo``."""

    parameters: dict[str, Distribution] = setting({}, doc="dotted scenario key -> distribution")
    convergence: Convergence = setting(Convergence(), doc="the convergence criterion")
    _specs: tuple = PrivateAttr(())

    @model_validator(mode="after")
    def _fit_the_scenario(self, info: ValidationInfo) -> MonteCarloTable:
        if not self.parameters:
            raise fail("missing; name at least one key to sample, e.g. "
                       f'"{SWING_KEY}" = {{ dist = "uniform", low = 0.0, high = 60.0 }}', at=("parameters",))
        if SWING_KEY in self.parameters:
            for other in ("initial.link_directions", "initial.link_angular_velocities"):
                if other in self.parameters:
                    raise fail(f"cannot be sampled together with {SWING_KEY!r}, which sets it",
                               at=("parameters", other))
        data = cast(dict, info.context)  # the scenario's validated values: parse_montecarlo passes them
        self._specs = tuple(_parameter(key, p, data) for key, p in self.parameters.items())
        return self


def _leaf_keys(d: dict, prefix: str = "") -> list[str]:
    out = []
    for k, v in d.items():
        out += _leaf_keys(v, f"{prefix}{k}.") if isinstance(v, dict) else [f"{prefix}{k}"]
    return out


def _lookup(data: dict, key: str):
    node = data
    for part in key.split("."):
        if not isinstance(node, dict) or part not in node:
            keys = _leaf_keys(data) + [SWING_KEY]
            raise fail(f"unknown scenario key{did_you_mean(key, keys)}", at=("parameters", key))
        node = node[part]
    return node


def _numbers(key: str, arg: str, value: Any, size: int | None) -> np.ndarray:
    """A number, or (for a list-valued key) one number per entry, as an array broadcastable to ``(size,)``."""
    if not isinstance(value, list):
        return np.array(float(value))
    if size is None:
        raise fail(f"expected a finite number, got {value!r}", at=("parameters", key, arg))
    if len(value) != size:
        raise fail(f"must have one entry per entry of the key ({size}), got {len(value)}",
                   at=("parameters", key, arg))
    return np.array(value, dtype=float)


def _parameter(key: str, p: Uniform | Normal | Choice, data: dict) -> ParameterSpec:
    """The sampled key ``key`` checked against the scenario ``data`` (its validated values)."""
    at = ("parameters", key)
    if key == SWING_KEY:
        size, current = None, 0.0
    else:
        current = _lookup(data, key)
        if isinstance(current, dict):
            raise fail(f"is a table; name one of its keys, e.g. {key}.{next(iter(current), 'key')}", at=at)
        if isinstance(current, list) and any(isinstance(c, list) for c in current):
            raise fail(f"nested arrays are not sampled (sample a derived quantity such as {SWING_KEY!r} instead)",
                       at=at)
        size = len(current) if isinstance(current, list) else None
    if isinstance(p, Choice):
        values = list(p.values)
        whole = size is not None and all(isinstance(v, list) for v in values)
        flat = [x for v in values for x in v] if whole else values
        if whole and any(len(v) != size for v in values):
            raise fail(f"each array must have {size} entries", at=(*at, "values"))
        if all(isinstance(v, bool) for v in flat):
            kind = "bool"
        elif all(isinstance(v, int) and not isinstance(v, bool) for v in flat):
            kind = "int64"  # integers stay integers (a seed such as environment.turbulence.seed)
        elif all(_is_number(v) for v in flat):
            kind = "float64"
        elif all(isinstance(v, str) for v in flat):
            kind = "string"
        else:
            raise fail(f"expected finite numbers, booleans or strings of one type, got {values!r}",
                       at=(*at, "values"))
        return ParameterSpec(key, p.dist, {"values": values}, size, kind, whole)
    if isinstance(current, (bool, str)):
        raise fail(f"{key} is not a number; only dist = 'choice' applies", at=(*at, "dist"))
    if isinstance(p, Uniform):
        low, high = (_numbers(key, a, getattr(p, a), size) for a in ("low", "high"))
        if np.any(low > high):
            raise fail(f"must be >= low, got low = {p.low!r}, high = {p.high!r}", at=(*at, "high"))
        return ParameterSpec(key, p.dist, {"low": low, "high": high}, size, "float64")
    mean, std = (_numbers(key, a, getattr(p, a), size) for a in ("mean", "std"))
    if np.any(std < 0):
        raise fail(f"must be >= 0, got {p.std!r}", at=(*at, "std"))
    args: dict[str, Any] = {"mean": mean, "std": std}
    if p.clip is not None:
        args["clip"] = (float(p.clip[0]), float(p.clip[1]))
    return ParameterSpec(key, p.dist, args, size, "float64")


def parse_montecarlo(scenario) -> MonteCarloSpec:
    """Read the scenario's ``[montecarlo]`` table, checked against the scenario.

    Validation goes through :func:`cablequad.schema.validate`: each key must exist in the scenario and each
    distribution must fit the key's value (a number per entry of a list-valued key, one type for a choice).

    Parameters
    ----------
    scenario : cablequad.scenario.Scenario
        The base scenario; its ``raw["montecarlo"]`` is read and its ``data`` gives the keys' current values.

    Returns
    -------
    MonteCarloSpec
        The sampled keys and the convergence criterion.

    Raises
    ------
    CampaignError
        Naming ``scenario.montecarlo.<field>`` (prefixed by the scenario's file) for the first problem.
    """
    table = validate(MonteCarloTable, scenario.raw.get("montecarlo") or {}, root="scenario.montecarlo",
                     source=scenario.source, context=scenario.data, error=CampaignError)
    conv = table.convergence
    return MonteCarloSpec(table._specs, conv.position_tolerance, conv.deflection_tolerance_deg)


def column_types(spec: MonteCarloSpec) -> dict:
    types = {"sample": "int64"}
    for p in spec.parameters:
        types.update({c: p.kind for c in p.columns})
    types.update(OUTCOME_COLUMNS)
    return types
