"""The allow-list of a model file's skops payloads: which type names may be instantiated.

A name is accepted only when it is a dotted identifier with no dunder part and names a
class (or a NumPy ufunc) defined in one of ``ALLOWED_PACKAGES``, found among the modules
already imported: a name in a file never makes a module run. Our own modules are
imported first, by fixed names (``_FIRST_PARTY``), so that their classes are known.
"""

from __future__ import annotations

import importlib
import re
import sys
import types
from typing import Any

import numpy as np

#: Packages whose classes a skops payload may instantiate.
ALLOWED_PACKAGES: tuple[str, ...] = ("sklearn", "numpy", "scipy", "features", "models")
#: Classes of allowed packages that a model file is refused for, wherever they appear in
#: it (skops trusts them, so they are judged by name): each calls a function the file
#: names (``FunctionTransformer(func=numpy.memmap)`` maps the file its input names), and
#: no pumpwear model holds one.
REFUSED_TYPES: tuple[str, ...] = (
    "sklearn.preprocessing._function_transformer.FunctionTransformer",
    "sklearn.compose._target.TransformedTargetRegressor",
)
#: Built-in types a payload may hold as values (skops stores the key types of a dict so).
_VALUE_TYPES = ("str", "int", "float", "bool", "complex", "bytes", "list", "tuple", "dict")


def _resolve(name: str) -> Any:
    """The object a dotted name refers to (importing only allowed packages), or None."""
    parts = name.split(".")
    for i in range(len(parts) - 1, 0, -1):
        try:
            obj: Any = importlib.import_module(".".join(parts[:i]))
        except ImportError:
            continue
        for attr in parts[i:]:
            obj = getattr(obj, attr, None)
            if obj is None:
                return None
        return obj
    return None


#: A dotted type name as skops writes it: identifiers joined by dots.
_TYPE_NAME_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(?:\.[A-Za-z_][A-Za-z0-9_]*)+$")
#: Our own modules, imported (fixed names, never a name from a file) before the check so
#: that their classes are loaded; every other module must be loaded already. ``models``,
#: ``features`` and ``simulate`` import their names on first use, so their modules are
#: named one by one: those that ``import models`` loaded when it imported everything.
_FIRST_PARTY = (
    "features.descriptors",
    "features.extractor",
    "features.integrate",
    "features.naming",
    "features.reference",
    "features.spectral",
    "features.speed",
    "features.tables",
    "features.trajectory",
    "features.transform",
    "models.cnn",
    "models.estimators",
    "models.evaluation",
    "models.linear",
    "models.physics_projection",
    "models.ood",
    "models.scoring",
    "models.splits",
    "models.training",
    "simulate.matrices",
    "simulate.modal",
    "simulate.parameters",
    "simulate.points",
    "simulate.pressure",
    "simulate.schema",
    "simulate.solve",
)


def _allowed_type_name(name: Any) -> bool:
    """Whether ``name`` may name an allowed class, judged from the string alone.

    A dotted identifier with no dunder part (so never a ``__main__``, ``__init__`` or
    ``__builtins__``); whether it lies in an allowed package is ``_resolve_loaded``'s.
    """
    if not isinstance(name, str) or not _TYPE_NAME_RE.match(name):
        return False
    return not any(p.startswith("__") for p in name.split("."))


def _resolve_loaded(name: str) -> Any:
    """The class or ufunc ``name`` refers to, from modules already imported; else None.

    Nothing is imported and no module ``__getattr__`` hook runs: the longest prefix of
    ``name`` must be a module in ``sys.modules``, and the rest is looked up in the
    ``__dict__`` of that module and of the classes below it (never through another
    module). A class counts only under its own name (``__module__.__qualname__``), so a
    name cannot reach a class of another package through an allowed module's imports.
    """
    parts = name.split(".")
    if parts[0] not in ALLOWED_PACKAGES:
        return _resolve_extension_class(name)
    for i in range(len(parts) - 1, 0, -1):
        module = sys.modules.get(".".join(parts[:i]))
        if not isinstance(module, types.ModuleType):
            continue
        obj: Any = module
        for attr in parts[i:]:
            obj = vars(obj).get(attr) if hasattr(obj, "__dict__") else None
            if obj is None or isinstance(obj, types.ModuleType):
                return None
        if isinstance(obj, type):
            own = f"{obj.__module__}.{obj.__qualname__}"
            return obj if own == name and own.split(".")[0] in ALLOWED_PACKAGES else None
        if isinstance(obj, np.ufunc) and parts[0] == "numpy":
            return obj
        return None
    return None


def _resolve_extension_class(name: str) -> Any:
    """A class of a compiled module of an allowed package that names itself by its bare name.

    Cython classes of some scikit-learn builds say ``__module__ = "_loss"`` (skops then
    writes ``_loss.CyHalfMultinomialLoss``) although they live in ``sklearn._loss._loss``.
    Such a name is accepted only when a module already loaded under an allowed package
    ends with that module name and holds a class whose own ``__module__`` and
    ``__qualname__`` are exactly the name; nothing is imported.
    """
    module_name, _, cls_name = name.rpartition(".")
    for loaded, module in list(sys.modules.items()):
        if loaded.split(".")[0] not in ALLOWED_PACKAGES or not loaded.endswith(f".{module_name}"):
            continue
        obj = vars(module).get(cls_name) if isinstance(module, types.ModuleType) else None
        if isinstance(obj, type) and f"{obj.__module__}.{obj.__qualname__}" == name:
            return obj
    return None


def _check_types(types_: list[str], where: str) -> list[str]:
    """``types_`` if every name is an allowed, already loaded class; else ``ValueError``.

    The names are checked as strings first (``_allowed_type_name``); only then are they
    looked up, and only among modules already imported (``_resolve_loaded``): a name in
    a file never makes a module run.
    """
    for pkg in _FIRST_PARTY:
        importlib.import_module(pkg)
    bad = [name for name in types_ if not _allowed_type_name(name) or _resolve_loaded(name) is None]
    if bad:
        shown = ", ".join(repr(b) if not isinstance(b, str) else b for b in bad)
        raise ValueError(
            f"{where} contains types outside the allow-list "
            f"({', '.join(ALLOWED_PACKAGES)}; classes of modules already "
            f"loaded): {shown}; refusing to load"
        )
    return types_


def _numpy_data_type(obj: Any) -> bool:
    """Whether ``obj`` is a NumPy class of data (arrays, scalars, dtypes, random generators).

    ``ndarray`` itself, never a subclass of it (``numpy.memmap`` maps a file).
    """
    if not isinstance(obj, type):
        return isinstance(obj, np.ufunc)
    if obj is np.ndarray or issubclass(obj, np.generic | np.dtype):
        return True
    return obj.__module__.startswith("numpy.random")


def schema_types(schema: Any) -> list[tuple[str, str]]:
    """Every ``(dotted name, loader)`` a skops ``schema.json`` names, in document order."""
    out: list[tuple[str, str]] = []
    todo = [schema]
    while todo:  # iterative: the depth of the document is bounded when it is parsed
        node = todo.pop()
        if isinstance(node, dict):
            mod, cls = node.get("__module__"), node.get("__class__")
            if isinstance(mod, str) and isinstance(cls, str):
                out.append((f"{mod}.{cls}", str(node.get("__loader__"))))
            todo.extend(reversed(list(node.values())))
        elif isinstance(node, list):
            todo.extend(reversed(node))
    return out


def check_schema_types(schema: Any, where: str) -> None:
    """``ValueError`` when a skops payload names a class a model file never holds.

    Judged over every object of the payload, the ones skops trusts included (the
    allow-list of ``_check_types`` sees only those it does not): a class of
    ``REFUSED_TYPES``; a class used as a value (a function to call, skops'
    ``TypeNode``) other than a built-in or NumPy data type; and a NumPy class that is
    not one of data (``_numpy_data_type``), such as ``numpy.memmap``.
    """
    for name, loader in schema_types(schema):
        module, _, cls = name.rpartition(".")
        bad = name in REFUSED_TYPES
        if not bad and loader == "TypeNode":
            bad = not (module == "builtins" and cls in _VALUE_TYPES) and not (
                module.split(".")[0] == "numpy"
                and _allowed_type_name(name)
                and _numpy_data_type(_resolve_loaded(name))
            )
        elif not bad and module.split(".")[0] == "numpy" and loader != "NdArrayNode":
            obj = _resolve_loaded(name) if _allowed_type_name(name) else None
            bad = obj is not None and not _numpy_data_type(obj)
        if bad:
            raise ValueError(
                f"{where} holds a {name} ({loader}), which no pumpwear model holds and which "
                "would run what the file names; refusing to load"
            )
