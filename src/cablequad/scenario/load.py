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
    """Validate a scenario given as a mapping (the parsed TOML) and build it.

    Parameters
    ----------
    d : dict
        The scenario tables as plain Python (``{"vehicle": {...}, "cable": {...}, ...}``); it is not modified.
    source : str or os.PathLike, optional
        The file it came from; it prefixes error messages and becomes :attr:`Scenario.source`.

    Returns
    -------
    Scenario
        The validated scenario, the controller's model-dependent defaults resolved.

    Raises
    ------
    cablequad.errors.ScenarioError
        ``<source>: scenario.<path>: <what is wrong>`` for the first problem in input order.
    """
    raw = copy.deepcopy(d)
    path = None if source is None else Path(source)
    return build(validate(ScenarioModel, raw, root="scenario", source=source), raw, path)


def scenario_from_toml_text(text: str, source: str | os.PathLike | None = None) -> Scenario:
    """Parse TOML text and validate it as a scenario.

    Parameters
    ----------
    text : str
        The scenario file's contents.
    source : str or os.PathLike, optional
        The file it was read from; names it in messages and in the result.

    Returns
    -------
    Scenario
        The validated scenario (see :func:`scenario_from_dict`).

    Raises
    ------
    cablequad.errors.ScenarioError
        ``scenario: invalid TOML: ...`` (with line and column) when the text is not TOML, or a problem of a key.
    """
    try:
        d = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:  # its message ends with "(at line L, column C)"
        raise input_error("scenario", f"invalid TOML: {exc}", source) from None
    return scenario_from_dict(d, source)


def load_scenario(path: str | os.PathLike) -> Scenario:
    """Read and validate a scenario file.

    Parameters
    ----------
    path : str or os.PathLike
        The TOML file (UTF-8).

    Returns
    -------
    Scenario
        The validated scenario, with ``source`` set to ``path``.

    Raises
    ------
    ScenarioError
        When the file cannot be read, is not UTF-8 or not TOML, or a key is wrong (a ``CablequadInputError``,
        ``<file>: scenario.<path>: <what is wrong>``).
    """
    try:
        raw = Path(path).read_bytes()
    except OSError as exc:
        raise ScenarioError("scenario", f"cannot read '{path}': {exc.strerror or exc}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise input_error("scenario", f"not UTF-8 text (byte {exc.start})", path) from None
    return scenario_from_toml_text(text, path)
