"""Objects a user names in a scenario: ``"file.py:name"`` (a Python file) or ``"package.module:name"``.

A scenario may point at code of its own, e.g. ``[reference] function = "my_path.py:figure8"`` (a payload path) or
``[controller] object = "my_controller.py:MyController"``. :func:`load_object` finds that object; every problem
(no such file, a syntax or import error in it, no such name) is one :class:`~cablequad.errors.ScenarioError`
naming the scenario key, ``<field>: <what is wrong>``.

A file is loaded as a fresh module each time (``importlib.util.spec_from_file_location``), so two scenarios naming
files of the same name never share one, and an edited file is read again; a module path is imported with
``importlib.import_module`` (Python's module cache applies).
"""

from __future__ import annotations

import importlib
import importlib.util
import itertools
import sys
from pathlib import Path

from .errors import ScenarioError
from .schema import did_you_mean

#: Numbers the fresh modules made from files, so that each gets a name of its own in ``sys.modules``.
_FRESH = itertools.count()


def split_spec(spec: str) -> tuple[str, str]:
    """The two halves of ``"where:name"``: the file or module, and the (dotted) name in it.

    Parameters
    ----------
    spec : str
        ``"file.py:name"`` or ``"package.module:name"``.

    Returns
    -------
    tuple of str
        ``(where, name)``.

    Raises
    ------
    ValueError
        With the reason (one line) when ``spec`` is not of that form.
    """
    where, colon, name = str(spec).rpartition(":")
    if not colon or not where.strip() or not all(part.isidentifier() for part in name.split(".")):
        raise ValueError(f"expected 'file.py:name' or 'package.module:name', got {spec!r}")
    return where.strip(), name


def _file_module(path: Path, field: str):
    if not path.is_file():
        raise ScenarioError(field, f"file not found: {path}")
    module_name = f"cablequad_user_{next(_FRESH)}_{path.stem}"
    module_spec = importlib.util.spec_from_file_location(module_name, path)
    if module_spec is None or module_spec.loader is None:
        raise ScenarioError(field, f"cannot load {path} as Python (expected a .py file)")
    module = importlib.util.module_from_spec(module_spec)
    sys.modules[module_name] = module  # dataclasses and pickling look a class's module up there
    try:
        module_spec.loader.exec_module(module)
    except SyntaxError as exc:
        del sys.modules[module_name]
        raise ScenarioError(field, f"syntax error in {path}, line {exc.lineno}: {exc.msg}") from None
    except Exception as exc:  # noqa: BLE001  (the user's code may raise anything; we report it in one line)
        del sys.modules[module_name]
        raise ScenarioError(field, f"importing {path} failed: {type(exc).__name__}: {exc}") from None
    return module


def _named_module(where: str, field: str):
    try:
        return importlib.import_module(where)
    except SyntaxError as exc:
        raise ScenarioError(field, f"syntax error in module {where!r} ({exc.filename}, line {exc.lineno}): "
                                   f"{exc.msg}") from None
    except Exception as exc:  # noqa: BLE001  (ModuleNotFoundError or whatever the module raises on import)
        raise ScenarioError(field, f"cannot import module {where!r}: {type(exc).__name__}: {exc}") from None


def load_object(spec: str, base_dir: Path | None, field: str) -> object:
    """The object a scenario names as ``"file.py:name"`` or ``"package.module:name"``.

    Parameters
    ----------
    spec : str
        ``"file.py:name"``: a Python file (a relative path is relative to ``base_dir``), loaded as a fresh module;
        or ``"package.module:name"``, imported. ``name`` may be dotted (``"file.py:Class.method"``).
    base_dir : pathlib.Path or None
        The folder of the scenario file, against which a relative file is found; None: the working directory.
    field : str
        The scenario key that holds ``spec``, e.g. ``reference.function``: the field of the error.

    Returns
    -------
    object
        The object (not called, not checked further: the caller checks what it needs).

    Raises
    ------
    ScenarioError
        ``<field>: <reason>`` when ``spec`` is malformed, the file is missing, the file or module fails to import
        (a syntax error with its line, or the exception it raised), or the name is not in it.
    """
    try:
        where, name = split_spec(spec)
    except ValueError as exc:
        raise ScenarioError(field, str(exc)) from None
    if where.endswith(".py"):
        path = Path(where).expanduser()
        if not path.is_absolute():
            path = (base_dir if base_dir is not None else Path.cwd()) / path
        obj, what = _file_module(path, field), str(path)
    else:
        obj, what = _named_module(where, field), f"module {where!r}"
    for part in name.split("."):
        if not hasattr(obj, part):
            known = [k for k in dir(obj) if not k.startswith("_")]
            raise ScenarioError(field, f"{what} has no name {part!r}{did_you_mean(part, known)}")
        obj = getattr(obj, part)
    return obj
