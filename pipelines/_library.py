"""Library values that a command line quotes before it imports the library.

``library_value`` reads a constant or a function's default from a library module's
source without running it, so that ``--help`` quotes the library's own numbers and
stays instant (the library imports scikit-learn, SciPy, pandas where it computes).
"""

from __future__ import annotations

import ast
import importlib.util
import operator
from collections.abc import Callable
from pathlib import Path
from typing import Any

#: The operators a library constant may be written with (``4 << 30``, ``100 * 1000``).
_OPERATORS: dict[type, Callable[..., Any]] = {
    ast.Add: operator.add,
    ast.Sub: operator.sub,
    ast.Mult: operator.mul,
    ast.Pow: operator.pow,
    ast.LShift: operator.lshift,
    ast.USub: operator.neg,
}


def _source_of(module: str) -> ast.Module:
    """The parsed source of ``module`` (``"models.twin.calibration"``), not executed.

    Only the top-level package is looked up (``importlib.util.find_spec`` of it runs its
    ``__init__``; this project's top-level packages import lazily); the sub-packages'
    ``__init__`` files, which may import heavy modules, are not run.
    """
    top, *rest = module.split(".")
    spec = importlib.util.find_spec(top)
    if spec is None or not spec.submodule_search_locations:
        raise ImportError(f"no package {top}")
    path = Path(next(iter(spec.submodule_search_locations))).joinpath(*rest)
    file = path / "__init__.py" if path.is_dir() else path.with_suffix(".py")
    return ast.parse(file.read_text(encoding="utf-8"), filename=str(file))


def _literal(node: ast.expr) -> Any:
    """The value of a constant expression: literals, tuples and integer arithmetic."""
    if isinstance(node, ast.BinOp) and type(node.op) in _OPERATORS:
        return _OPERATORS[type(node.op)](_literal(node.left), _literal(node.right))
    if isinstance(node, ast.UnaryOp) and type(node.op) in _OPERATORS:
        return _OPERATORS[type(node.op)](_literal(node.operand))
    return ast.literal_eval(node)


def library_value(module: str, name: str) -> Any:
    """A library constant (``name``) or a function's default (``"function.parameter"``).

    Read from the module's source instead of importing it, so that a command line can
    quote the library's defaults in ``--help`` and as its own defaults without
    importing the library before it has parsed its arguments (``--help`` stays instant).
    The value has one home, the library: ``tests/test_cli_startup.py`` checks each value
    a command reads this way against the imported module.

    Parameters
    ----------
    module : str
        Dotted module name, e.g. ``"features.readers.base"``.
    name : str
        ``"MAX_SAMPLES"`` (a module-level ``NAME = <constant>`` or ``NAME: type =
        <constant>``) or ``"calibrate.tolerance"`` (a keyword default of a function).

    Returns
    -------
    int, float, str, tuple or None
    """
    tree = _source_of(module)
    function, _, parameter = name.partition(".")
    if not parameter:
        return _literal(_assigned(tree, module, name))
    for node in tree.body:
        if isinstance(node, ast.FunctionDef) and node.name == function:
            args = node.args
            pairs = [
                *zip(args.args[::-1], args.defaults[::-1], strict=False),
                *zip(args.kwonlyargs, args.kw_defaults, strict=True),
            ]
            for arg, default in pairs:
                if arg.arg == parameter and default is not None:
                    if isinstance(default, ast.Name):  # a default that is a module constant
                        return library_value(module, default.id)
                    return _literal(default)
    raise LookupError(f"{module} defines no constant {name}")


def _assigned(tree: ast.Module, module: str, name: str) -> ast.expr:
    """The expression of the module-level ``NAME = ...`` (or ``NAME: type = ...``)."""
    for node in tree.body:
        if isinstance(node, ast.Assign | ast.AnnAssign) and node.value is not None:
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            if any(isinstance(t, ast.Name) and t.id == name for t in targets):
                return node.value
    raise LookupError(f"{module} defines no constant {name}")


def library_keys(module: str, name: str) -> tuple[Any, ...]:
    """The keys of a library dict constant (``ACCELERATION_UNITS``), read from source.

    Only the keys must be constants: the values may be any expression (a constant
    imported from elsewhere), which is not evaluated.
    """
    value = _assigned(_source_of(module), module, name)
    if not isinstance(value, ast.Dict):
        raise LookupError(f"{module}.{name} is not a dict literal")
    return tuple(_literal(k) for k in value.keys if k is not None)
