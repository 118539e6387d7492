"""The ``[montecarlo]`` table: which scenario keys to sample from which distributions, and the convergence
criterion.
"""

from __future__ import annotations

import difflib
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ...errors import CablequadInputError

SWING_KEY = "initial.swing_angle_deg"
DISTRIBUTIONS = {"uniform": ("low", "high"), "normal": ("mean", "std"), "choice": ("values",)}
OPTIONAL = {"normal": ("clip",)}
CONVERGENCE_DEFAULTS = {"position_tolerance": 0.01, "deflection_tolerance_deg": 2.0}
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
    "t_end_s": "float64",
    "termination": "string",
    "message": "string",
    "wall_time_s": "float64",
}


class CampaignError(CablequadInputError):
    """A ``[montecarlo]`` table that cannot be used; ``str()`` is one line naming the field."""


# ---- the [montecarlo] table --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ParameterSpec:
    """One sampled key: ``size`` is None for a scalar key, else the number of entries (one column each)."""

    key: str
    dist: str
    args: dict
    size: int | None
    kind: str  # column type: "float64", "bool" or "string"
    whole: bool = False  # choice among whole lists for a list-valued key

    @property
    def columns(self) -> list[str]:
        return [self.key] if self.size is None else [f"{self.key}[{i}]" for i in range(self.size)]


@dataclass(frozen=True)
class MonteCarloSpec:
    parameters: tuple[ParameterSpec, ...]
    position_tolerance: float
    deflection_tolerance_deg: float

    @property
    def columns(self) -> list[str]:
        return [c for p in self.parameters for c in p.columns]


def _where(key: str, arg: str | None = None) -> str:
    return f'scenario.montecarlo.parameters["{key}"]' + (f".{arg}" if arg else "")


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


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
            close = difflib.get_close_matches(key, keys, n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise CampaignError(f"{_where(key)}: unknown scenario key{hint}")
        node = node[part]
    return node


def _numbers(key, arg, value, size) -> np.ndarray:
    """A number, or (for a list-valued key) one number per entry, as an array broadcastable to ``(size,)``."""
    if _is_number(value):
        return np.array(float(value))
    if size is not None and isinstance(value, list):
        if len(value) != size:
            raise CampaignError(f"{_where(key, arg)}: must have one entry per entry of the key ({size}), "
                                f"got {len(value)}")
        for i, v in enumerate(value):
            if not _is_number(v):
                raise CampaignError(f"{_where(key, arg)}[{i}]: expected a finite number, got {v!r}")
        return np.array(value, dtype=float)
    what = "a finite number" if size is None else f"a finite number or {size} of them"
    raise CampaignError(f"{_where(key, arg)}: expected {what}, got {value!r}")


def _parameter(key: str, table: Any, data: dict) -> ParameterSpec:
    if not isinstance(table, dict):
        raise CampaignError(f"{_where(key)}: expected a table such as {{ dist = \"uniform\", low = 0, high = 1 }}, "
                            f"got {table!r}")
    dist = table.get("dist")
    if dist is None:
        raise CampaignError(f"{_where(key, 'dist')}: missing required key; known: {', '.join(DISTRIBUTIONS)}")
    if dist not in DISTRIBUTIONS:
        close = difflib.get_close_matches(str(dist), list(DISTRIBUTIONS), n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        raise CampaignError(f"{_where(key, 'dist')}: unknown distribution {dist!r}; known: "
                            f"{', '.join(DISTRIBUTIONS)}{hint}")
    allowed = ("dist", *DISTRIBUTIONS[dist], *OPTIONAL.get(dist, ()))
    for arg in table:
        if arg not in allowed:
            raise CampaignError(f"{_where(key, arg)}: unknown key for dist = {dist!r}; expected one of "
                                f"{', '.join(allowed)}")
    for arg in DISTRIBUTIONS[dist]:
        if arg not in table:
            raise CampaignError(f"{_where(key, arg)}: missing required key for dist = {dist!r}")
    if key == SWING_KEY:
        size, current = None, 0.0
    else:
        current = _lookup(data, key)
        if isinstance(current, dict):
            raise CampaignError(f"{_where(key)}: is a table; name one of its keys, e.g. "
                                f"{key}.{next(iter(current), 'key')}")
        if isinstance(current, list) and any(isinstance(c, list) for c in current):
            raise CampaignError(f"{_where(key)}: nested arrays are not sampled (sample a derived quantity such as "
                                f"{SWING_KEY!r} instead)")
        size = len(current) if isinstance(current, list) else None
    if dist == "choice":
        values = table["values"]
        if not isinstance(values, list) or not values:
            raise CampaignError(f"{_where(key, 'values')}: expected a non-empty array, got {values!r}")
        whole = size is not None and all(isinstance(v, list) for v in values)
        flat = [x for v in values for x in v] if whole else values
        if whole and any(len(v) != size for v in values):
            raise CampaignError(f"{_where(key, 'values')}: each array must have {size} entries")
        if all(isinstance(v, bool) for v in flat):
            kind = "bool"
        elif all(_is_number(v) for v in flat):
            kind = "float64"
        elif all(isinstance(v, str) for v in flat):
            kind = "string"
        else:
            raise CampaignError(f"{_where(key, 'values')}: expected finite numbers, booleans or strings of one "
                                f"type, got {values!r}")
        return ParameterSpec(key, dist, {"values": values}, size, kind, whole)
    if isinstance(current, (bool, str)):
        raise CampaignError(f"{_where(key, 'dist')}: {key} is not a number; only dist = 'choice' applies")
    if dist == "uniform":
        low, high = (_numbers(key, a, table[a], size) for a in ("low", "high"))
        if np.any(low > high):
            raise CampaignError(f"{_where(key, 'high')}: must be >= low, got low = {table['low']!r}, "
                                f"high = {table['high']!r}")
        return ParameterSpec(key, dist, {"low": low, "high": high}, size, "float64")
    mean, std = (_numbers(key, a, table[a], size) for a in ("mean", "std"))
    if np.any(std < 0):
        raise CampaignError(f"{_where(key, 'std')}: must be >= 0, got {table['std']!r}")
    args = {"mean": mean, "std": std}
    if "clip" in table:
        clip = table["clip"]
        if not (isinstance(clip, list) and len(clip) == 2 and all(_is_number(c) for c in clip)
                and clip[0] <= clip[1]):
            raise CampaignError(f"{_where(key, 'clip')}: expected [low, high] with low <= high, got {clip!r}")
        args["clip"] = (float(clip[0]), float(clip[1]))
    return ParameterSpec(key, dist, args, size, "float64")


def parse_montecarlo(scenario) -> MonteCarloSpec:
    """The scenario's ``[montecarlo]`` table, checked (raises :class:`CampaignError` naming the field)."""
    table = scenario.raw.get("montecarlo") or {}
    params = table.get("parameters") or {}
    if not params:
        raise CampaignError("scenario.montecarlo.parameters: missing; name at least one key to sample, e.g. "
                            f'"{SWING_KEY}" = {{ dist = "uniform", low = 0.0, high = 60.0 }}')
    if SWING_KEY in params:
        for other in ("initial.link_directions", "initial.link_angular_velocities"):
            if other in params:
                raise CampaignError(f"{_where(other)}: cannot be sampled together with {SWING_KEY!r}, which sets it")
    specs = tuple(_parameter(k, v, scenario.data) for k, v in params.items())
    conv = dict(CONVERGENCE_DEFAULTS)
    for k, v in (table.get("convergence") or {}).items():
        if k not in conv:
            raise CampaignError(f"scenario.montecarlo.convergence.{k}: unknown key; expected one of "
                                f"{', '.join(CONVERGENCE_DEFAULTS)}")
        if not _is_number(v) or v <= 0:
            raise CampaignError(f"scenario.montecarlo.convergence.{k}: must be a number > 0, got {v!r}")
        conv[k] = float(v)
    return MonteCarloSpec(specs, conv["position_tolerance"], conv["deflection_tolerance_deg"])


def column_types(spec: MonteCarloSpec) -> dict:
    types = {"sample": "int64"}
    for p in spec.parameters:
        types.update({c: p.kind for c in p.columns})
    types.update(OUTCOME_COLUMNS)
    return types
