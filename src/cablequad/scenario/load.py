"""Reading scenarios: from a file, from TOML text, from a mapping (the parsed TOML).

Every problem is reported as one :class:`~cablequad.errors.ScenarioError` through :func:`cablequad.schema.validate`,
``<file>: scenario.<path>: <what is wrong>`` (``<file>: `` when the scenario came from one), e.g.
``run.toml: scenario.cable.link_masses[2]: must be > 0, got -0.1``; the first problem in file order is reported.
``docs/scenario-keys.md`` lists every table and key.
"""

from __future__ import annotations

import copy
import os
import tomllib
from pathlib import Path

from ..errors import ScenarioError
from ..schema import input_error, validate
from .model import Scenario, ScenarioModel, build


def scenario_from_dict(d: dict, source: str | os.PathLike | None = None) -> Scenario:
    """Validate a scenario given as a mapping (the parsed TOML) and build it; raises :class:`ScenarioError`
    (prefixed by ``source`` when given)."""
    raw = copy.deepcopy(d)
    path = None if source is None else Path(source)
    return build(validate(ScenarioModel, raw, root="scenario", source=source), raw, path)


def scenario_from_toml_text(text: str, source: str | os.PathLike | None = None) -> Scenario:
    """Parse TOML text and validate it (``source`` names the file in messages and in the result)."""
    try:
        d = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:  # its message ends with "(at line L, column C)"
        raise input_error("scenario", f"invalid TOML: {exc}", source) from None
    return scenario_from_dict(d, source)


def load_scenario(path: str | os.PathLike) -> Scenario:
    """Read and validate a scenario file; raises :class:`ScenarioError` (a ``CablequadInputError``)."""
    try:
        raw = Path(path).read_bytes()
    except OSError as exc:
        raise ScenarioError("scenario", f"cannot read '{path}': {exc.strerror or exc}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise input_error("scenario", f"not UTF-8 text (byte {exc.start})", path) from None
    return scenario_from_toml_text(text, path)
