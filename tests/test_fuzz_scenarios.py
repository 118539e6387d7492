"""Fuzzing scenario documents: whatever the file says, cablequad answers by the contract.

Documents are generated from the schema (the keys of every table and of every controller and reference kind, with
values of their own type and of every other type, at and past their bounds, missing and unknown keys, nesting,
sizes) as mutations of the shipped scenarios. The contract: the loader returns a scenario or raises one
``CablequadInputError`` line naming a field (``[<file>: ]scenario...``), never anything else; through the real
command line, ``simulate`` exits 0, 1 or 2, never with a traceback, and on 2 prints that one line and writes
nothing.

Budget: the ``ci`` profile (default) keeps both tests under ~60 s on 2 cores (with the trajectory fuzz, under
the 90 s the suite allows); ``CABLEQUAD_FUZZ=long`` runs 20 times
more examples. With ``CABLEQUAD_FUZZ_REPORT=<file>`` the counts (cases tried, contract held, accepted, refused) are
appended to that file as JSON lines.
"""

from __future__ import annotations

import copy
import datetime
import json
import math
import re
import tomllib
from collections import Counter
from typing import Any, Literal, get_args, get_origin

import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from cablequad.control import CONTROLLER_CONFIGS
from cablequad.errors import CablequadInputError
from cablequad.model.paths import PATH_CONFIGS
from cablequad.scenario import scenario_from_dict, scenario_from_toml_text
from cablequad.scenario.model import ScenarioModel
from cablequad.schema import _unwrap
from helpers import FUZZ_LONG, ROOT, cablequad, report_fuzz_counts

LONG = FUZZ_LONG
LOADER_EXAMPLES = 6000 if LONG else 1000
CLI_EXAMPLES = 120 if LONG else 12
COUNTS: Counter = Counter()

# The shipped single-run scenarios, shortened to 0.05 s (the CLI sample then runs in a few seconds).
BASES = []
for name in ("single_pendulum", "paper_5link", "paper_5link_open_loop", "track_figure8", "deliver_waypoints",
             "montecarlo_swing"):
    doc = tomllib.loads((ROOT / "scenarios" / f"{name}.toml").read_text())
    doc["simulation"].update(duration=0.05, output_interval=1e-2)
    BASES.append(doc)


def _table_keys() -> dict[str, dict[str, Any]]:
    """Every table of a scenario file and its keys with their annotations, from the models (each controller and
    reference kind's keys under its table)."""
    tables: dict[str, dict[str, Any]] = {}
    for name, info in ScenarioModel.model_fields.items():
        tp = _unwrap(info.annotation)
        if name == "controller":
            members = CONTROLLER_CONFIGS
        elif name == "reference":
            members = PATH_CONFIGS
        else:
            members = (tp,) if hasattr(tp, "model_fields") else ()
        tables[name] = {k: f.annotation for m in members for k, f in m.model_fields.items()}
    return tables


TABLES = _table_keys()

EDGE_NUMBERS = [0.0, -0.0, -1.0, 1.0, 1e-300, 1e300, -1e300, 5e-324, 1e-9, 1e9, math.nan, math.inf, -math.inf]
TEXT = st.text(st.characters(codec="utf-8", exclude_categories=("Cs",)), max_size=12) | st.sampled_from(
    ["", "x\nTraceback (most recent call last):", "<!--", "k" * 5000, "rkmk4", "dop853", "lqr", "paper"])
SCALARS = (st.floats(allow_nan=True, allow_infinity=True) | st.sampled_from(EDGE_NUMBERS)
           | st.integers(-10**30, 10**30) | st.booleans() | TEXT
           | st.just(datetime.datetime(2026, 1, 1, 12, 0)) | st.just(datetime.date(2026, 1, 1)))
NUMBERS = st.floats(-1e3, 1e3, allow_nan=False) | st.sampled_from(EDGE_NUMBERS)
ANY = st.recursive(SCALARS, lambda inner: st.lists(inner, max_size=5)
                   | st.dictionaries(TEXT, inner, max_size=3), max_leaves=12)


def values_for(annotation: Any) -> st.SearchStrategy:
    """Values of a key's own kind (its literals, numbers, arrays of 3 or per link, 3x3) or of any other."""
    tp = _unwrap(annotation)
    own: list[st.SearchStrategy] = [NUMBERS, st.lists(NUMBERS, min_size=0, max_size=7),
                                    st.lists(st.lists(NUMBERS, min_size=3, max_size=3), min_size=1, max_size=6)]
    if get_origin(tp) is Literal:
        own.insert(0, st.sampled_from(get_args(tp)))
    if tp is bool:
        own.insert(0, st.booleans() | st.sampled_from(["yes", "off", 1, 0, 1.0]))
    return st.one_of(*own, ANY)


@st.composite
def mutation(draw, doc: dict) -> tuple[str, dict]:
    """One change of ``doc`` in place, and what it was."""
    table = draw(st.sampled_from(sorted(TABLES)))
    keys = sorted(TABLES[table])
    kind = draw(st.sampled_from(["set", "set", "set", "delete", "unknown key", "nest", "resize", "table type",
                                 "delete table", "unknown table"]))
    node = doc.get(table)
    if kind == "delete table":
        doc.pop(table, None)
    elif kind == "unknown table":
        doc[draw(TEXT)] = draw(ANY)
    elif kind == "table type":
        doc[table] = draw(SCALARS)
    elif not isinstance(node, dict):
        doc[table] = {draw(st.sampled_from(keys)): draw(ANY)} if keys else {}
    elif kind == "set" and keys:
        key = draw(st.sampled_from(keys))
        node[key] = draw(values_for(TABLES[table][key]))
    elif kind == "delete" and node:
        node.pop(draw(st.sampled_from(sorted(node))))
    elif kind == "unknown key":
        node[draw(TEXT)] = draw(ANY)
    elif kind == "nest" and node:
        key = draw(st.sampled_from(sorted(node)))
        for _ in range(draw(st.integers(1, 40))):
            node[key] = [node[key]]
    elif kind == "resize" and node:
        key = draw(st.sampled_from(sorted(node)))
        if isinstance(node[key], list):
            size = draw(st.integers(0, 12))
            node[key] = (node[key] * (size // max(len(node[key]), 1) + 1))[:size]
    return kind, doc


@st.composite
def documents(draw) -> dict:
    """A shipped scenario with 0 to 4 mutations (0: the contract on valid documents too)."""
    doc = copy.deepcopy(draw(st.sampled_from(BASES)))
    for _ in range(draw(st.integers(0, 4))):
        draw(mutation(doc))
    return doc


def toml_text(doc: dict) -> str:
    """``doc`` as TOML (tables as headers, nested tables inline; NaN and inf as TOML writes them)."""
    def key(k: str) -> str:
        return k if re.fullmatch(r"[A-Za-z0-9_-]+", k) else json.dumps(k)

    def value(v: Any) -> str:
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, float):
            return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
        if isinstance(v, (int, datetime.date)):
            return v.isoformat() if isinstance(v, datetime.date) else str(v)
        if isinstance(v, str):
            return json.dumps(v)
        if isinstance(v, list):
            return "[" + ", ".join(map(value, v)) + "]"
        return "{" + ", ".join(f"{key(str(k))} = {value(x)}" for k, x in v.items()) + "}"

    lines = [f"{key(k)} = {value(v)}" for k, v in doc.items() if not isinstance(v, dict)]
    for k, v in doc.items():
        if isinstance(v, dict):
            lines += [f"[{key(k)}]"] + [f"{key(str(a))} = {value(b)}" for a, b in v.items()]
    return "\n".join(lines) + "\n"


def held(message: str, source: str | None = None) -> bool:
    """Whether a refusal keeps the contract: one line naming a field below ``scenario``."""
    prefix = "" if source is None else re.escape(source) + ": "
    return "\n" not in message and re.match(rf"^{prefix}scenario(\.|\[|: )", message) is not None


def loader_verdict(doc: dict) -> str:
    """``accepted`` or ``refused``, the contract asserted (also through the document's TOML text)."""
    verdicts = []
    for load in (lambda: scenario_from_dict(doc), lambda: scenario_from_toml_text(toml_text(doc), "f.toml")):
        try:
            load()
            verdicts.append("accepted")
        except CablequadInputError as exc:
            assert held(str(exc), None if len(verdicts) == 0 else "f.toml"), str(exc)
            verdicts.append("refused")
    return verdicts[0] if verdicts[0] == verdicts[1] else "accepted"  # TOML may hold less (no datetimes in arrays)


@pytest.fixture(scope="module", autouse=True)
def report():
    yield
    report_fuzz_counts(__name__, COUNTS)


@settings(max_examples=LOADER_EXAMPLES, deadline=None, suppress_health_check=list(HealthCheck))
@given(documents())
def test_the_loader_accepts_a_document_or_refuses_it_in_one_line_naming_a_field(doc):
    COUNTS["loader_tried"] += 1
    COUNTS[f"loader_{loader_verdict(doc)}"] += 1
    COUNTS["loader_held"] += 1


def _quick(doc: dict) -> bool:
    """Whether an accepted document runs in seconds (the CLI sample leaves long runs to the loader test)."""
    try:
        sc = scenario_from_dict(doc)
    except CablequadInputError:
        return True
    sim = sc.simulation
    return sim.n_steps * sc.params.n <= 2e4 and (sim.integrator == "rkmk4" or sim.duration <= 0.1)


@settings(max_examples=CLI_EXAMPLES, deadline=None, suppress_health_check=list(HealthCheck))
@given(doc=documents())
def test_simulate_exits_0_1_or_2_without_a_traceback_and_writes_nothing_on_refusal(doc, tmp_path_factory):
    assume(_quick(doc))
    folder = tmp_path_factory.mktemp("fuzz")
    (folder / "f.toml").write_text(toml_text(doc))
    COUNTS["cli_tried"] += 1
    out = cablequad("simulate", "f.toml", "--out", "run", "--no-progress", cwd=folder, timeout=300)
    assert out.returncode in (0, 1, 2), out.stderr
    # a traceback starts a line; the same words inside a quoted key of a one-line refusal are the user's text
    assert not any(line.startswith("Traceback (most recent call last)") for line in out.stderr.splitlines()), \
        out.stderr
    if out.returncode == 2:
        lines = out.stderr.splitlines()
        assert len(lines) == 1 and held(lines[0].removeprefix("cablequad: "), "f.toml"), out.stderr
        assert not (folder / "run").exists()
    else:
        assert (folder / "run" / "summary.json").is_file()
    COUNTS[f"cli_exit_{out.returncode}"] += 1
    COUNTS["cli_held"] += 1
