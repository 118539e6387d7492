"""The public API and the architecture, checked (rules: the docstring of ``cablequad/__init__.py``).

- every name in ``__all__`` of cablequad and of each public subpackage exists and has a numpydoc docstring
  (a one-line summary; ``Parameters`` naming every parameter; ``Returns`` when it returns something; ``Raises``
  naming each exception it raises itself; classes: ``Parameters`` or ``Attributes``; public methods likewise),
  validated by numpydoc's own validator, as python-control does;
- internal modules are marked (leading underscore or ``Internal:``) and export nothing public;
- no module imports a module of a later layer.
"""

from __future__ import annotations

import ast
import builtins
import enum
import importlib
import inspect
import os
import pkgutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

import cablequad

numpydoc_validate = pytest.importorskip("numpydoc.validate")  # the `test` extra installs it

SRC = Path(cablequad.__file__).parent

# numpydoc error codes that make a docstring incomplete: no docstring (GL08), no summary (SS01), a summary that
# does not fit on one line (SS06), a parameter not documented (PR01) or documented but absent (PR02), no Returns
# section for a function that returns something (RT01). Style codes (punctuation, capitals, See Also) are not checked.
REQUIRED = ("GL08", "SS01", "SS06", "PR01", "PR02", "RT01")

# The layers, first to last (a module may import its own layer and earlier ones); the root package (the facade
# that re-exports the API) and ``__version__`` are outside the order.
LAYERS = ("errors", "schema", "userobjects", "_numba_cache", "model", "flatness", "simulation", "control", "analysis",
          "referees", "vehicle", "scenario", "viz", "studies", "envs", "cli")


# ------------------------------------------------------------------------------------------------------------
# Modules, packages and public names
# ------------------------------------------------------------------------------------------------------------
def _module_files() -> dict[str, Path]:
    """Every module of the package by dotted name (packages by their ``__init__``)."""
    out = {}
    for path in sorted(SRC.rglob("*.py")):
        parts = list(path.relative_to(SRC.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


MODULES = _module_files()


def _docstring(name: str) -> str:
    return ast.get_docstring(ast.parse(MODULES[name].read_text())) or ""


def is_internal(name: str) -> bool:
    """The rule of ``cablequad/__init__.py``: a leading underscore in the dotted name, or ``Internal:`` first."""
    return any(part.startswith("_") for part in name.split(".")) or _docstring(name).startswith("Internal:")


PUBLIC_PACKAGES = sorted(m for m, p in MODULES.items() if p.name == "__init__.py" and not is_internal(m))


def _public_names() -> list[str]:
    names = []
    for pkg in PUBLIC_PACKAGES:
        module = importlib.import_module(pkg)
        names += [f"{pkg}.{n}" for n in getattr(module, "__all__", ())]
    return names


PUBLIC_NAMES = _public_names()


def _resolve(qualname: str):
    """The object at a dotted path (modules, then attributes: ``pkg.Class.method``)."""
    return numpydoc_validate.Validator._load_obj(qualname)


def canonical(obj) -> str:
    """``module.qualname`` where ``obj`` is defined: one name per object, whichever package re-exports it."""
    func = getattr(obj, "py_func", obj)  # a Numba dispatcher keeps the Python function
    func = func.fget if isinstance(func, property) else func
    return f"{func.__module__}.{func.__qualname__}"


def _defining_module(obj) -> str | None:
    obj = getattr(obj, "py_func", obj)  # a Numba dispatcher keeps the Python function
    return getattr(obj, "__module__", None) if inspect.isclass(obj) or inspect.isfunction(obj) else None


def _documented(obj) -> bool:
    """Functions, classes and Numba dispatchers carry docstrings; constants (tuples, floats) cannot."""
    return inspect.isclass(obj) or inspect.isfunction(obj) or hasattr(obj, "py_func")


def _methods(cls) -> list[str]:
    """Public methods and properties defined in ``cls`` itself (not inherited, e.g. from pydantic)."""
    out = []
    for name, member in vars(cls).items():
        if name.startswith("_"):
            continue
        func = member.fget if isinstance(member, property) else getattr(member, "__func__", member)
        if inspect.isfunction(func) and func.__qualname__.startswith(cls.__qualname__ + "."):
            out.append(name)
    return sorted(out)


def _raised(func) -> set[str]:
    """Exception classes ``func`` raises itself (``raise Name(...)``), by name; re-raises are not counted."""
    func = getattr(func, "py_func", func)
    try:
        tree = ast.parse(textwrap.dedent(inspect.getsource(func)))
    except (OSError, TypeError):
        return set()
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Raise) and node.exc is not None:
            exc = node.exc.func if isinstance(node.exc, ast.Call) else node.exc
            if isinstance(exc, ast.Name):
                value = getattr(func, "__globals__", {}).get(exc.id, getattr(builtins, exc.id, None))
                if inspect.isclass(value) and issubclass(value, BaseException):
                    out.add(exc.id)
    return out


def docstring_problems(qualname: str) -> list[str]:
    """What is missing from the numpydoc docstring of the public object ``qualname`` (empty when complete)."""
    obj = _resolve(qualname)
    result = numpydoc_validate.validate(qualname)
    # an Enum's signature is Enum's functional API (value, names, module, ...): its members are documented instead
    skip = ("PR01", "PR02") if inspect.isclass(obj) and issubclass(obj, enum.Enum) else ()
    problems = [f"{code} {msg}" for code, msg in result["errors"] if code in REQUIRED and code not in skip]
    doc = numpydoc_validate.Validator(numpydoc_validate.get_doc_object(obj))
    if inspect.isclass(obj):
        if not (doc.doc["Parameters"] or doc.doc["Attributes"]):
            problems.append("class docstring has neither a Parameters nor an Attributes section")
        raisers = [getattr(obj, m) for m in ("__init__", "__post_init__") if m in vars(obj)]
    elif isinstance(obj, property):
        raisers = [obj.fget]
    else:
        raisers = [obj]
    documented = {name.strip() for name, _, _ in doc.doc["Raises"]} | {
        part.strip() for _, typ, _ in doc.doc["Raises"] for part in typ.split(",")}
    for func in raisers:
        for exc in sorted(_raised(func) - documented):
            problems.append(f"raises {exc} but the Raises section does not name it")
    return problems


def _all_checked_names() -> list[str]:
    """Canonical names of the public callables and classes, and of the public methods of those classes."""
    out = set()
    for qualname in PUBLIC_NAMES:
        obj = _resolve(qualname)
        if not _documented(obj):
            continue
        out.add(canonical(obj))
        if inspect.isclass(obj):
            out |= {f"{canonical(obj)}.{m}" for m in _methods(obj)}
    return sorted(out)


CHECKED = _all_checked_names()


# ------------------------------------------------------------------------------------------------------------
# Tests
# ------------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("pkg", PUBLIC_PACKAGES)
def test_public_package_declares_all_and_its_names_exist(pkg):
    module = importlib.import_module(pkg)
    assert hasattr(module, "__all__"), f"public package {pkg} has no __all__"
    assert len(set(module.__all__)) == len(module.__all__), f"{pkg}.__all__ lists a name twice"
    for name in module.__all__:
        assert hasattr(module, name), f"{pkg}.__all__ lists {name!r}, which {pkg} does not define"


@pytest.mark.parametrize("qualname", CHECKED)
def test_public_name_has_numpydoc_docstring(qualname):
    problems = docstring_problems(qualname)
    assert not problems, f"{qualname}: " + "; ".join(problems)


def test_the_checker_catches_an_incomplete_docstring(monkeypatch):
    """The validator is wired so that it can fail: a function without Parameters/Returns/Raises is rejected."""
    def sample(a, b=1):
        """Sum of two numbers."""
        if a < 0:
            raise ValueError("a: must be >= 0")
        return a + b

    monkeypatch.setattr(cablequad, "_sample_for_test", sample, raising=False)
    problems = " ".join(docstring_problems("cablequad._sample_for_test"))
    assert "PR01" in problems and "RT01" in problems and "raises ValueError" in problems


def test_top_level_api():
    """The controller configurations and the entry points of the analysis and the studies are exported."""
    for name in ("Geometric", "LinearSimplified", "GeometricPID", "OpenLoop", "scenario_from_toml_text", "linearize",
                 "lqr_gains", "paper_gains", "analyze", "reproduce", "load_experiment", "run_experiment", "run_cases",
                 "run_campaign"):
        assert name in cablequad.__all__ and name in dir(cablequad)
        assert getattr(cablequad, name) is not None
    with pytest.raises(AttributeError, match="no attribute 'not_a_name'"):
        cablequad.not_a_name  # noqa: B018


def test_import_stays_cheap():
    """``import cablequad`` does not load the analysis, the studies, the viewer or the MuJoCo referee."""
    code = "import sys, cablequad; print(' '.join(m for m in sys.modules if m.startswith('cablequad.')))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         env=os.environ.copy()).stdout.split()
    heavy = [m for m in out if m.split(".")[1] in ("analysis", "studies", "viz", "referees", "cli")]
    assert not heavy, f"import cablequad loads {heavy}"


def test_internal_modules_export_nothing_public():
    internal = {m for m in MODULES if is_internal(m)}
    assert {"cablequad._numba_cache", "cablequad.model.arrays"} <= internal
    for qualname in PUBLIC_NAMES:
        home = _defining_module(_resolve(qualname))
        assert home not in internal, f"{qualname} is public but defined in the internal module {home}"


@pytest.mark.parametrize("name", sorted(m for m in MODULES if not is_internal(m)))
def test_public_module_has_a_summary_line(name):
    lines = _docstring(name).splitlines()
    assert lines and lines[0].strip(), f"public module {name} has no docstring summary"


# ------------------------------------------------------------------------------------------------------------
# Layers
# ------------------------------------------------------------------------------------------------------------
def _resolve_module(target: str) -> str:
    """The cablequad module an import names (``from .x import y`` may name a module ``y`` or a name in ``x``)."""
    while target not in MODULES:
        target = target.rpartition(".")[0]
    return target


def imports_of(name: str) -> set[str]:
    """Every cablequad module that module ``name`` imports, at module level or inside functions."""
    path = MODULES[name]
    package = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join(package[:len(package) - node.level + 1] + ([base] if base else []))
            targets = [f"{base}.{a.name}" for a in node.names]
        else:
            continue
        out |= {_resolve_module(t) for t in targets if t.split(".")[0] == "cablequad"}
    return out


def layer_of(name: str) -> int | None:
    parts = name.split(".")
    return LAYERS.index(parts[1]) if len(parts) > 1 else None


def test_every_module_has_a_layer():
    assert all(layer_of(m) is not None for m in MODULES if m != "cablequad"), \
        [m for m in MODULES if m != "cablequad" and m.split(".")[1] not in LAYERS]


def layer_violations() -> set[tuple[str, str]]:
    out = set()
    for name in MODULES:
        here = layer_of(name)
        if here is None:
            continue
        for target in imports_of(name):
            there = layer_of(target)
            if there is not None and there > here:
                out.add((name, target))
    return out


def test_imports_point_only_to_earlier_layers():
    bad = sorted(layer_violations())
    assert not bad, "imports against the layer order " + " < ".join(LAYERS) + ": " + ", ".join(
        f"{a} -> {b}" for a, b in bad)


def test_layer_check_sees_a_late_import(tmp_path, monkeypatch):
    """The import parser finds relative, absolute and function-level imports (so the layer test can fail)."""
    fake = tmp_path / "cablequad" / "model" / "fake.py"
    fake.parent.mkdir(parents=True)
    fake.write_text("from ..studies import paper\nimport cablequad.viz\ndef f():\n    from ..cli import main\n")
    monkeypatch.setitem(MODULES, "cablequad.model.fake", fake)
    assert imports_of("cablequad.model.fake") == {"cablequad.studies.paper", "cablequad.viz", "cablequad.cli"}
    assert {("cablequad.model.fake", "cablequad.cli")} <= layer_violations()


def test_walk_packages_agrees_with_the_file_list():
    """The file-based module list is the package's real module set (nothing generated or missed)."""
    found = {"cablequad"} | {m.name for m in pkgutil.walk_packages(cablequad.__path__, "cablequad.")}
    assert found == set(MODULES)
