"""Settings: the field types, the table base classes, and the one path by which any input is validated.

Every setting cablequad reads (a scenario key, an experiment key, a Monte Carlo distribution, a controller
gain given from Python) is a field of a pydantic model built from the pieces here, declared once with
:func:`setting` (default, unit, one line of documentation, bounds). The same class is the schema of its TOML
table and the configuration the rest of cablequad consumes.

:func:`validate` is the only entry point: it turns pydantic's errors into one
:class:`~cablequad.errors.ScenarioError` (or a subclass), ``<field>: <what is wrong>``, where ``<field>`` is the
dotted path from a root such as ``scenario`` or ``experiment`` with list indices in brackets, e.g.
``scenario.cable.link_masses[2]: must be > 0, got -0.1``; when the input came from a file the message starts with
it, ``<file>: <field>: <what is wrong>``. When the input has several problems the first in input (file) order is
reported. Python construction (``Geometric(k_x=-1)``) goes through the same translation.

:func:`keys` lists a table's keys (name, type, default, unit, bounds, doc) from the models, and :func:`reference`
writes them as the Markdown of ``docs/scenario-keys.md``.
"""

from __future__ import annotations

import datetime
import difflib
import inspect
import json
import math
import textwrap
import types
from dataclasses import dataclass
from typing import Annotated, Any, ClassVar, Literal, Union, get_args, get_origin

import annotated_types
import numpy as np
from pydantic import AfterValidator, BaseModel, ConfigDict, Discriminator, Field, Tag, ValidationError
from pydantic.fields import FieldInfo
from pydantic_core import ErrorDetails, PydanticCustomError, PydanticUndefined

from .errors import ScenarioError

# ---- tolerances -------------------------------------------------------------------------------------------------
# ||q_i| - 1| allowed for a link direction: 12-digit decimals of a unit vector are unit to ~1e-12, so this accepts
# any honestly normalised vector and still refuses a real mistake.
UNIT_TOL = 1e-9
# max|J - J^T| allowed, relative to max|J|: forgives only the last bits of a computed symmetric matrix.
SYMMETRY_TOL = 1e-12
# Relative misfit allowed in "a is an integer multiple of b": decimal times such as 1e-3 are inexact in binary,
# so their ratios miss an integer by ~1e-16 relative.
MULTIPLE_TOL = 1e-9
# The most integrator steps one run may take: k h stays exact in float64 far below 2^53, and 1e12 steps are
# already about a week of compute at the ~0.5 us a step of the smallest model.
MAX_STEPS = 10**12
# The most memory one run may set aside up front (its output buffer, a controller's design), bytes: about a
# tenth of a workstation's memory, as the writer of the trajectory needs a few times the buffer again.
MEMORY_BUDGET = 2 * 2**30
# The longest an input value is quoted in an error message, characters: a 100 KB key must not give a 100 KB line.
QUOTE_LIMIT = 80


# ---- our own failures inside validation ----------------------------------------------------------------------------
def fail(reason: str, at: tuple = ()) -> PydanticCustomError:
    """A validation failure with our reason; ``at`` extends the location pydantic reports (for checks a table
    makes across its keys). Raise it inside a validator."""
    return PydanticCustomError("cablequad", "{reason}", {"reason": reason, "at": at})


def tol(x: float) -> str:
    """A tolerance as written in the docs, ``1e-9`` rather than Python's ``1e-09``."""
    mantissa, exponent = f"{x:.0e}".split("e")
    return f"{mantissa}e{int(exponent)}"


def multiple(a: float, b: float) -> bool:
    """Whether ``a > 0`` is an integer multiple of ``b > 0`` to MULTIPLE_TOL, relative (the integer is then >= 1)."""
    return count(a, b) is not None


def count(a: float, b: float) -> int | None:
    """The integer ``a / b`` when ``a > 0`` is an integer multiple of ``b > 0`` to MULTIPLE_TOL, relative (it is
    then >= 1), else None; ``a`` is then snapped to ``count * b``."""
    r = a / b
    if not math.isfinite(r):
        return None
    k = round(r)
    return k if abs(r - k) <= MULTIPLE_TOL * r else None


def whole_steps(duration: float, step: float, output_interval: float) -> tuple[int, int]:
    """``(n_steps, steps_per_output)`` of a run: ``output_interval`` snapped to whole steps and ``duration`` to
    whole output intervals (each a multiple to MULTIPLE_TOL, relative); ``n_steps`` is then a multiple of
    ``steps_per_output``, and the run takes ``n_steps * step`` s.

    Raises
    ------
    ValueError
        When ``output_interval`` is not a multiple of ``step`` or ``duration`` of ``output_interval``.
    """
    spo, intervals = count(output_interval, step), count(duration, output_interval)
    if spo is None or intervals is None:
        raise ValueError("duration must be a multiple of output_interval, itself a multiple of step")
    return intervals * spo, spo


def quote(value: Any, limit: int = QUOTE_LIMIT) -> str:
    """``repr(value)``, cut to ``limit`` characters (ending ``...``): how an error message shows an input value,
    escaped (a newline in it cannot start a line of its own) and short."""
    text = " ".join(line.strip() for line in repr(value).splitlines())  # an array's repr spans lines
    return text if len(text) <= limit else text[:limit - 3] + "..."


def size_text(nbytes: float) -> str:
    """A memory size in words, ``36 GiB``, ``512 MiB`` (three significant digits)."""
    for unit, scale in (("GiB", 2**30), ("MiB", 2**20), ("KiB", 2**10)):
        if nbytes >= scale:
            return f"{nbytes / scale:.3g} {unit}"
    return f"{nbytes:.0f} B"


@dataclass(frozen=True)
class Note:
    """What a field type means, for :func:`keys` (pydantic ignores it)."""

    text: str


# ---- field types ---------------------------------------------------------------------------------------------------
def exactly(k: int) -> AfterValidator:
    """An array of exactly ``k`` entries."""
    def check(values: tuple) -> tuple:
        if len(values) != k:
            raise fail(f"must have exactly {k} entries, got {len(values)}")
        return values

    return AfterValidator(check)


def _not_empty(values: tuple) -> tuple:
    if not values:
        raise fail("must have at least one entry (one per link), got none")
    return values


def _unit(q: tuple) -> tuple:
    norm = math.sqrt(sum(c * c for c in q))
    if abs(norm - 1.0) > UNIT_TOL:
        raise fail(f"must be a unit vector (|q| = 1 to {tol(UNIT_TOL)}), got |q| = {norm!r}")
    return q


def _spd(J: tuple) -> tuple:
    A = np.array(J)
    asym = np.abs(A - A.T)
    if asym.max() > SYMMETRY_TOL * np.abs(A).max():
        i, j = sorted(np.unravel_index(np.argmax(asym), asym.shape))
        raise fail(f"must be symmetric, got [{i}][{j}] = {float(A[i, j])!r} but [{j}][{i}] = {float(A[j, i])!r}")
    smallest = np.linalg.eigvalsh(A).min()
    if not smallest > 0.0:
        raise fail(f"must be positive-definite, got smallest eigenvalue {smallest:.6g}")
    return J


def _heading(b: tuple) -> tuple:
    norm = math.sqrt(sum(c * c for c in b))
    if norm < 1e-9:
        raise fail("must be a nonzero vector (the desired direction of the first body axis)")
    # b1d parallel to e3 leaves the heading undefined at hover, where b3c = e3 (Sec. 4.1).
    if math.hypot(b[0], b[1]) < 1e-6 * norm:
        raise fail(f"must not be parallel to e3 (the thrust axis at hover), got {list(b)!r}")
    return b


def _inertia_form(value: Any) -> str:
    """``matrix`` when any entry is itself an array (a 3x3 J), else ``diagonal`` (3 values)."""
    rows = value if isinstance(value, (list, tuple, np.ndarray)) else ()
    return "matrix" if any(isinstance(r, (list, tuple, np.ndarray)) for r in rows) else "diagonal"


# Numbers are strict: a TOML integer becomes a float, but a boolean or a string is refused; so are nan and inf.
Number = Annotated[float, Field(strict=True, allow_inf_nan=False), Note("number")]
Positive = Annotated[Number, Field(gt=0)]
NonNegative = Annotated[Number, Field(ge=0)]
Fraction = Annotated[Number, Field(ge=0, lt=1)]
Integer = Annotated[int, Field(strict=True), Note("integer")]
Flag = Annotated[bool, Field(strict=True), Note("boolean")]  # TOML booleans only
Vec3 = Annotated[tuple[Number, ...], exactly(3), Note("3 numbers")]
Mat3 = Annotated[tuple[Vec3, ...], exactly(3), Note("3x3 numbers (rows)")]
UnitVec3 = Annotated[Vec3, AfterValidator(_unit), Note(f"unit vector (to {tol(UNIT_TOL)})")]
Heading = Annotated[Vec3, AfterValidator(_heading), Note("3 numbers, not parallel to e3")]
Inertia = Annotated[
    Union[
        Annotated[Annotated[tuple[Positive, ...], exactly(3)], Tag("diagonal")],
        Annotated[Mat3, AfterValidator(_spd), Tag("matrix")],
    ],
    Discriminator(_inertia_form),
    Note("3 numbers > 0 (the diagonal) or a 3x3 symmetric positive-definite matrix"),
]
LinkValues = Annotated[tuple[Positive, ...], AfterValidator(_not_empty), Note("one number > 0 per link")]
Gains = Annotated[tuple[NonNegative, ...], AfterValidator(_not_empty), Note("one number >= 0 per link")]


def setting(default: Any = PydanticUndefined, *, doc: str, unit: str | None = None, **constraints) -> Any:
    """Declare a setting once: its default (omit for a required key), one line of documentation, its unit and
    any bounds (``gt``, ``ge``, ``lt``, ``le``), as a pydantic ``Field``."""
    return Field(default, description=doc, json_schema_extra=None if unit is None else {"unit": unit},
                 **constraints)


class Table(BaseModel):
    """A TOML table: unknown keys are refused.

    Each subclass's docstring (written by hand: a summary and prose) gets a numpydoc ``Parameters`` section
    appended, built from its fields by :func:`parameters_section`, so a key's documentation has one definition.
    """

    model_config = ConfigDict(extra="forbid")

    @classmethod
    def __pydantic_init_subclass__(cls, **kwargs: Any) -> None:
        super().__pydantic_init_subclass__(**kwargs)
        own = cls.__dict__.get("__doc__")
        if own and cls.model_fields:
            cls.__doc__ = inspect.cleandoc(own) + "\n\n" + parameters_section(cls)


class Config(Table):
    """A table that is also a runtime configuration: frozen, and a construction from Python reports a problem
    as :func:`validate` does (so ``Geometric(k_x=-1)`` raises ``controller.k_x: must be > 0, got -1``)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    #: The root of error paths when the configuration is built from Python, e.g. ``controller``.
    error_root: ClassVar[str] = ""

    def __init__(self, **data: Any):
        try:
            super().__init__(**data)
        except ValidationError as exc:
            root = type(self).error_root or type(self).__name__
            raise _first_error(exc, type(self), data, root, None, ScenarioError) from None

    # Validation only translates the error, as pydantic's own __init__ would raise it: tell pydantic so, so that
    # it keeps validating nested tables without calling this (a nested error must stay a ValidationError).
    __init__.__pydantic_base_init__ = True  # type: ignore[attr-defined]  # pydantic's marker on a function object

    def with_(self, **changes: Any):
        """A validated copy with some settings replaced."""
        return type(self)(**{**{k: getattr(self, k) for k in type(self).model_fields}, **changes})


# ---- the validation entry point -------------------------------------------------------------------------------------
def validate(model: type[BaseModel], data: Any, *, root: str, source: Any = None, context: Any = None,
             error: type[ScenarioError] = ScenarioError):
    """Validate ``data`` (plain Python, as parsed from TOML) as ``model``; on failure raise ``error`` naming the
    first problem in input order as ``<root>.<path>: <reason>``, prefixed by ``<source>: `` when given.
    ``context`` reaches the validators (pydantic's validation context)."""
    try:
        return model.model_validate(data, context=context)
    except ValidationError as exc:
        raise _first_error(exc, model, data, root, source, error) from None


def input_error(field: str, reason: str, source: Any = None, error: type[ScenarioError] = ScenarioError):
    """``error(field, reason)``, its message prefixed by ``<source>: `` when the input came from a file."""
    err = error(field, reason)
    err.source = source
    if source is not None:
        err.args = (f"{source}: {err}",)
    return err


def _unwrap(tp: Any) -> Any:
    """``tp`` without Annotated wrappers and without ``| None``."""
    while True:
        if get_origin(tp) is Annotated:
            tp = get_args(tp)[0]
        elif _is_union(tp) and type(None) in get_args(tp):
            rest = [a for a in get_args(tp) if a is not type(None)]
            tp = rest[0] if len(rest) == 1 else Union[tuple(rest)]
        else:
            return tp


def _is_union(tp: Any) -> bool:
    return get_origin(tp) in (Union, types.UnionType)


def _is_model(tp: Any) -> bool:
    return isinstance(tp, type) and issubclass(tp, BaseModel)


def _tag_of(member: Any) -> Any:
    """The tag naming a member of a tagged union: its ``Tag`` or the default of its discriminator field."""
    if get_origin(member) is Annotated:
        tags = [m.tag for m in get_args(member)[1:] if isinstance(m, Tag)]
        if tags:
            return tags[0]
    member = _unwrap(member)
    if _is_model(member):
        for f in member.model_fields.values():
            if get_origin(f.annotation) is Literal and f.default is not PydanticUndefined:
                return f.default
    return None


def _step(tp: Any, part: Any) -> tuple[Any, bool]:
    """The type reached from ``tp`` through location ``part``, and whether ``part`` was a union tag."""
    tp = _unwrap(tp)
    if _is_model(tp):
        f = tp.model_fields.get(part) if isinstance(part, str) else None
        return (f.annotation if f is not None else None), False
    if _is_union(tp):
        for member in get_args(tp):
            if _tag_of(member) == part:
                return member, True
        return None, False
    origin = get_origin(tp)
    if origin is dict:
        return get_args(tp)[1], False
    if origin in (list, tuple) and get_args(tp):
        return get_args(tp)[0], False
    return None, False


def _child(node: Any, part: Any) -> Any:
    if isinstance(node, dict):
        return node.get(part)
    if isinstance(node, (list, tuple)) and isinstance(part, int) and part < len(node):
        return node[part]
    return None


def _where(err: ErrorDetails, model: type) -> tuple[tuple, Any, Any]:
    """The error's location in the input (pydantic's, less union tags, plus what our checks add), the type at
    pydantic's location and the type holding its last part (for an unknown key: its table)."""
    loc, tp, parent = [], model, model
    for part in err["loc"]:
        parent = tp
        tp, is_tag = _step(tp, part)
        if not is_tag:
            loc.append(part)
    ctx = err.get("ctx", {})
    if err["type"] == "cablequad":
        loc.extend(ctx["at"])
    elif err["type"] in ("union_tag_invalid", "union_tag_not_found"):
        loc.append(ctx["discriminator"].strip("'"))
    return tuple(loc), tp, parent


def _file_position(loc: tuple, data: Any) -> list[int]:
    """Sort key placing an error where its location appears in the input (tomllib keeps file order);
    a missing key sorts after the keys present in its table."""
    key, node = [], data
    for part in loc:
        if isinstance(node, dict):
            key.append(list(node).index(part) if part in node else len(node))
        else:
            key.append(part if isinstance(part, int) else 0)
        node = _child(node, part)
    return key


def path(root: str, loc: tuple) -> str:
    """``root.a.b[1]``; a key that is not a plain name is quoted, ``root.parameters["vehicle.mass"]``."""
    parts = (f"[{p}]" if isinstance(p, int) else f".{p}" if str(p).isidentifier() and len(str(p)) <= QUOTE_LIMIT
             else f"[{_key_text(str(p))}]" for p in loc)
    return root + "".join(parts)


def _key_text(key: str) -> str:
    """A key that is not a plain name as a path shows it: in double quotes, escaped as JSON, cut to QUOTE_LIMIT."""
    text = json.dumps(key)
    return text if len(text) <= QUOTE_LIMIT else json.dumps(key[:QUOTE_LIMIT - 5]) + "..."


def _toml_type(value: Any) -> str:
    kinds = ((bool, "boolean"), (int, "integer"), (float, "float"), (str, "string"), ((list, tuple), "array"),
             (dict, "table"), (datetime.datetime, "datetime"), (datetime.date, "date"), (datetime.time, "time"))
    return next((name for t, name in kinds if isinstance(value, t)), type(value).__name__)


def describe(value: Any) -> str:
    """A value as an error message shows it: its TOML type and (up to 60 characters of) its repr."""
    return f"{_toml_type(value)} {quote(value, 60)}"


def one_of(choices) -> str:
    return ", ".join(map(repr, choices))


def did_you_mean(word: Any, choices) -> str:
    """``; did you mean 'x'?`` for the closest choice (difflib), or nothing when none is close."""
    close = difflib.get_close_matches(str(word), list(choices), n=1)
    return f"; did you mean {close[0]!r}?" if close else ""


def _union_choices(union: Any, discriminator: str) -> tuple[str, list]:
    """What the tags of a tagged union name (the discriminator field's title) and the tags."""
    members = get_args(_unwrap(union))
    tags = [_tag_of(m) for m in members]
    title = _unwrap(members[0]).model_fields[discriminator].title or discriminator
    return title, tags


def _reason(err: ErrorDetails, loc: tuple, tp: Any, parent: Any) -> str:
    kind, ctx, value = err["type"], err.get("ctx", {}), err.get("input")
    if kind == "cablequad":
        return ctx["reason"]
    if kind == "missing":
        return "missing required " + ("table" if _is_model(_unwrap(tp)) or _is_union(_unwrap(tp)) else "key")
    if kind == "extra_forbidden":
        return unknown_key(loc[-1], list(_unwrap(parent).model_fields))
    if kind == "float_type":
        return f"expected a number, got {describe(value)}"
    if kind == "int_type":
        return f"expected an integer, got {describe(value)}"
    if kind == "bool_type":
        return f"expected a boolean (true or false), got {describe(value)}"
    if kind in ("list_type", "tuple_type"):
        return f"expected an array, got {describe(value)}"
    if kind in ("model_type", "model_attributes_type", "dict_type"):
        return f"expected a table, got {describe(value)}"
    if kind == "finite_number":
        return f"must be finite, got {value!r}"
    bounds = {"greater_than": ("gt", ">"), "greater_than_equal": ("ge", ">="), "less_than": ("lt", "<"),
              "less_than_equal": ("le", "<=")}
    if kind in bounds:
        name, sign = bounds[kind]
        return f"must be {sign} {ctx[name]:g}, got {value!r}"
    if kind == "literal_error":
        return f"must be {ctx['expected']}, got {describe(value)}"
    if kind in ("union_tag_invalid", "union_tag_not_found"):
        title, tags = _union_choices(tp, ctx["discriminator"].strip("'"))
        known = f"known {title.split()[-1]}s: {one_of(tags)}"  # "controller kind" -> "known kinds: ..."
        if kind == "union_tag_not_found":
            return f"missing required key; {known}"
        return f"unknown {title} {quote(ctx['tag'])}; {known}{did_you_mean(ctx['tag'], tags)}"
    return f"invalid value ({err['msg']})"


def unknown_key(key: Any, known: list) -> str:
    """The reason for an unknown key: the closest known key, else the list of them."""
    return "unknown key" + (did_you_mean(key, known) or "; expected one of " + one_of(known))


def _first_error(exc: ValidationError, model: type, data: Any, root: str, source: Any, error: type):
    located = [(_where(err, model), err) for err in exc.errors()]
    (loc, tp, parent), err = min(located, key=lambda item: _file_position(item[0][0], data))  # first of equals
    return input_error(path(root, loc), _reason(err, loc, tp, parent), source, error)


# ---- the reference of the keys ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Key:
    """One key of a table, as :func:`keys` lists it."""

    name: str
    type: str
    default: str
    unit: str
    bounds: str
    doc: str


def _note(metadata) -> str | None:
    """The most specific :class:`Note` (nested Annotated types list the outer one last)."""
    notes = [m.text for m in metadata if isinstance(m, Note)]
    return notes[-1] if notes else None


def _bounds(info: FieldInfo) -> str:
    """The numeric bounds in a field's metadata and its (nested, possibly ``| None``) Annotated type."""
    metadata, stack = list(info.metadata), [info.annotation]
    while stack:
        tp = stack.pop()
        if get_origin(tp) is Annotated:
            args = get_args(tp)
            metadata += [m for a in args[1:] for m in (a.metadata if isinstance(a, FieldInfo) else [a])]
            stack.append(args[0])
        elif _is_union(tp):
            stack.extend(a for a in get_args(tp) if a is not type(None))
    signs = {annotated_types.Gt: ("gt", ">"), annotated_types.Ge: ("ge", ">="), annotated_types.Lt: ("lt", "<"),
             annotated_types.Le: ("le", "<=")}
    return ", ".join(f"{signs[type(m)][1]} {getattr(m, signs[type(m)][0]):g}" for m in metadata
                     if type(m) in signs)


def type_name(tp: Any, metadata=()) -> str:
    """A field type in words, e.g. ``number``, ``3 numbers``, ``'rkmk4' or 'dop853'``, ``table``."""
    if get_origin(tp) is Annotated:
        return type_name(get_args(tp)[0], [*get_args(tp)[1:], *metadata])
    note = _note(metadata)
    if note:
        return note
    if _is_union(tp) and type(None) in get_args(tp):
        return type_name(next(a for a in get_args(tp) if a is not type(None))) + " or none"
    if get_origin(tp) is Literal:
        return " or ".join(map(_toml, get_args(tp)))
    if _is_model(tp) or _is_union(tp) or get_origin(tp) is dict:
        return "table"
    if get_origin(tp) in (list, tuple):
        return "array of " + type_name(get_args(tp)[0])
    if hasattr(tp, "_fields"):  # a named tuple, written as an inline table
        return "{ " + ", ".join(tp._fields) + " } table"
    return {float: "number", int: "integer", bool: "boolean", str: "string"}.get(tp, str(tp))


def _toml(value: Any) -> str:
    """A value as written in TOML: tuples as arrays, named tuples as inline tables."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return f'"{value}"'
    if hasattr(value, "_asdict"):
        return "{ " + ", ".join(f"{k} = {_toml(v)}" for k, v in value._asdict().items()) + " }"
    if isinstance(value, (tuple, list)):
        return "[" + ", ".join(map(_toml, value)) + "]"
    return repr(value)


def _default(info: FieldInfo) -> str:
    if info.default is PydanticUndefined and info.default_factory is None:
        return "required"
    value = info.get_default(call_default_factory=True)
    if value is None:
        return "none"
    if isinstance(value, BaseModel) or (isinstance(value, dict) and not value):
        return "(defaults)"
    return _toml(value)


def keys(model: type[BaseModel]) -> list[Key]:
    """The keys of ``model``'s table with their type, default, unit, bounds and one-line documentation."""
    out = []
    for name, info in model.model_fields.items():
        extra = info.json_schema_extra if isinstance(info.json_schema_extra, dict) else {}
        out.append(Key(name=name, type=type_name(info.annotation, info.metadata), default=_default(info),
                       unit=str(extra.get("unit", "")), bounds=_bounds(info), doc=info.description or ""))
    return out


def parameters_section(model: type[BaseModel]) -> str:
    """The numpydoc ``Parameters`` section of ``model``: each key with its type, bounds, default, unit and doc
    (from :func:`keys`), as :class:`Table` appends it to a table's docstring."""
    lines = ["Parameters", "----------"]
    for k in keys(model):
        kind = ", ".join(part for part in (k.type, k.bounds) if part)
        lines.append(f"{k.name} : {kind}" + ("" if k.default == "required" else f", default {k.default}"))
        first = k.doc.split(" ")[0].rstrip(",;:")  # a word is capitalised, a symbol (e_I, k_z sigma) is not
        text = (k.doc[:1].upper() + k.doc[1:] if first.isalpha() else k.doc).rstrip(".") + "." if k.doc else ""
        desc = " ".join(part for part in (text, f"Unit: {k.unit}." if k.unit else "") if part)
        lines.append(textwrap.fill(desc, 116, initial_indent="    ", subsequent_indent="    "))
    return "\n".join(lines) + "\n"


def _subtables(model: type[BaseModel]) -> list[tuple[str, str, str, type[BaseModel]]]:
    """(key, which member, the key's doc, model) of each key of ``model`` whose value is a table; a tagged union
    gives one per member, named by its tag."""
    out = []
    for name, info in model.model_fields.items():
        tp, doc = _unwrap(info.annotation), info.description or ""
        if get_origin(tp) is dict:
            name, tp = f'{name}."<key>"', _unwrap(get_args(tp)[1])
        if _is_model(tp):
            out.append((name, "", doc, tp))
        elif _is_union(tp) and all(_is_model(_unwrap(m)) for m in get_args(tp)):
            fields = _unwrap(get_args(tp)[0]).model_fields
            disc = next(k for k, f in fields.items() if get_origin(f.annotation) is Literal)
            out.extend((name, f"{disc} = {_toml(_tag_of(m))}", doc, _unwrap(m)) for m in get_args(tp))
    return out


def reference(sections: list[tuple[str, str, type[BaseModel]]]) -> str:
    """Markdown tables of every key. ``sections`` are (title, table path, model): the model's own keys go under
    the title, each key whose value is a table (or a tagged union of tables) gets its own part after them,
    named by its path below the table path."""
    lines: list[str] = []

    def table(heading: str, model: type[BaseModel], name: str, key_doc: str = "") -> None:
        doc = " ".join((model.__doc__ or "").strip().split("\n\n")[0].split())
        lines.extend([heading, ""] + ([key_doc[0].upper() + key_doc[1:] + ".", ""] if key_doc else []) + [doc, ""])
        subtables = _subtables(model)
        tables = {key.split(".")[0] for key, _, _, _ in subtables}
        plain = [k for k in keys(model) if k.name not in tables and k.default != "(defaults)"]
        if plain:
            lines.extend(["| key | type | default | unit | bounds | meaning |", "|---|---|---|---|---|---|"])
            lines.extend("| " + " | ".join(c.replace("|", "\\|") for c in (f"`{k.name}`", k.type, k.default, k.unit,
                                                                              k.bounds, k.doc)) + " |"
                         for k in plain)
            lines.append("")
        for key, member, key_doc, sub in subtables:
            child = f"{name}.{key}" if name else key
            table(f"### `[{child}]`" + (f" with `{member}`" if member else ""), sub, child, key_doc)

    for title, name, model in sections:
        table(f"## {title}", model, name)
    return "\n".join(lines).rstrip() + "\n"
