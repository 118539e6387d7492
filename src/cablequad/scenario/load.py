"""Reading scenarios: from a file, from TOML text, from a mapping (the parsed TOML).

Every problem is reported as one :class:`~cablequad.errors.ScenarioError` through :func:`cablequad.schema.validate`,
``<file>: scenario.<path>: <what is wrong>`` (``<file>: `` when the scenario came from one), e.g.
``run.toml: scenario.cable.link_masses[2]: must be > 0, got -0.1``; the first problem in file order is reported.
``docs/scenario-keys.md`` lists every table and key.
"""

from __future__ import annotations

import copy
import errno
import os
import stat
import sys
import tomllib
from pathlib import Path

from ..errors import ScenarioError
from ..schema import input_error, validate
from .model import Scenario, ScenarioModel, build

# The largest scenario file read, bytes: the shipped ones are a few KB; a path of many waypoints stays far below.
MAX_FILE_BYTES = 4 * 2**20
# The deepest nesting of arrays and tables accepted: a scenario needs 5 (scenario.montecarlo.parameters."key"
# .values[i][j]); the TOML parser and deepcopy recurse once per level and fail near 1000.
MAX_DEPTH = 32


def _bracket_depth(text: str) -> int:
    """The deepest nesting of ``[`` and ``{`` in TOML text, outside strings and comments (a bound on the depth
    of the parsed values, found without recursing)."""
    depth = deepest = 0
    i, size = 0, len(text)
    while i < size:
        c = text[i]
        if c in "\"'":
            quote = c * 3 if text.startswith(c * 3, i) else c
            i += len(quote)
            while i < size and not text.startswith(quote, i):
                i += 2 if c == '"' and text[i] == "\\" else 1
            i += len(quote)
            continue
        if c == "#":
            end = text.find("\n", i)
            i = size if end < 0 else end
            continue
        if c in "[{":
            depth += 1
            deepest = max(deepest, depth)
        elif c in "]}":
            depth -= 1
        i += 1
    return deepest


def _depth(value) -> int:
    """How deeply tables and arrays nest in ``value`` (a scalar: 0), found without recursing."""
    deepest, stack = 0, [(value, 0)]
    while stack:
        node, level = stack.pop()
        deepest = max(deepest, level)
        if level <= MAX_DEPTH:
            children = node.values() if isinstance(node, dict) else node if isinstance(node, list) else ()
            stack.extend((child, level + 1) for child in children)
    return deepest


def _too_deep() -> str:
    return f"arrays and tables nested more than {MAX_DEPTH} levels deep, the limit"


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
    return _scenario_from_raw(d, source, copy.deepcopy)


def _scenario_from_raw(raw: dict, source, own=lambda d: d, depth: int | None = None) -> Scenario:
    """:func:`scenario_from_dict` of ``own(raw)``, the mapping the scenario keeps: a copy of the caller's, or
    ``raw`` itself when it is the caller's to give (``Scenario.with_overrides``' fresh copy). ``depth``: how deeply
    ``raw`` nests when the caller knows it (``with_overrides``: its base was checked, only the new values count)."""
    if (_depth(raw) if depth is None else depth) > MAX_DEPTH:
        raise input_error("scenario", _too_deep(), source)
    raw = own(raw)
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
        ``scenario: invalid TOML: ...`` (with line and column) when the text is not TOML, or nests arrays and
        tables more than MAX_DEPTH deep, or a problem of a key.
    """
    if _bracket_depth(text) > MAX_DEPTH:
        raise input_error("scenario", f"invalid TOML: {_too_deep()}", source)
    try:
        d = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:  # its message ends with "(at line L, column C)"
        raise input_error("scenario", f"invalid TOML: {exc}", source) from None
    except ValueError:  # an integer of more than sys.get_int_max_str_digits() digits
        raise input_error("scenario", f"invalid TOML: an integer of more than {sys.get_int_max_str_digits()} "
                          "digits", source) from None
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
        When the file cannot be read, is not a regular file (a FIFO, a device), is larger than MAX_FILE_BYTES, is
        not UTF-8 or not TOML, or a key is wrong (a ``CablequadInputError``,
        ``<file>: scenario.<path>: <what is wrong>``).
    """
    try:
        # Opened without blocking (a FIFO with no writer would wait forever) and checked before it is read.
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
        try:
            info = os.fstat(fd)
            if stat.S_ISDIR(info.st_mode):
                raise ScenarioError("scenario", f"cannot read '{path}': {os.strerror(errno.EISDIR)}")
            if not stat.S_ISREG(info.st_mode):
                raise ScenarioError("scenario", f"'{path}' is not a regular file")
            if info.st_size > MAX_FILE_BYTES:
                raise ScenarioError("scenario", f"'{path}' has {info.st_size} bytes; the limit is {MAX_FILE_BYTES}")
            with os.fdopen(fd, "rb", closefd=False) as fh:
                raw = fh.read(MAX_FILE_BYTES + 1)
        finally:
            os.close(fd)
    except OSError as exc:
        raise ScenarioError("scenario", f"cannot read '{path}': {exc.strerror or exc}") from None
    if len(raw) > MAX_FILE_BYTES:  # it grew while being read
        raise ScenarioError("scenario", f"'{path}' has more than {MAX_FILE_BYTES} bytes, the limit")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise input_error("scenario", f"not UTF-8 text (byte {exc.start})", path) from None
    return scenario_from_toml_text(text, path)
