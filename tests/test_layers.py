"""The street plan: simulate < features < models < pipelines, and private names stay home.

Every import of the library's modules is read from source (also the ones inside
functions, which a lazy import hides from an import-time check): a layer imports only
its own or lower layers, and a private name (``_name``, a module or an attribute) is
imported only from within the package that holds it (its subpackages included).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
RANK = {"simulate": 0, "features": 1, "models": 2, "pipelines": 3}


def _imports(path: Path) -> tuple[str, list[str]]:
    """The module's package and the absolute names of everything it imports."""
    parts = path.relative_to(ROOT).with_suffix("").parts
    package = ".".join(parts if path.name == "__init__.py" else parts[:-1]).removesuffix(
        ".__init__"
    )
    names = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            names += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                base = ".".join(up + ([node.module] if node.module else []))
            names += [base] + [f"{base}.{a.name}" for a in node.names]
    return package, names


def _private_home(name: str) -> str | None:
    """The package that holds the first private part of ``name`` (None: nothing private).

    ``models._payload`` (a module) is ``models``'s; ``features.readers.base._Failed`` (a
    name in a module) is ``features.readers``'s.
    """
    parts = name.split(".")
    for i, part in enumerate(parts[1:], start=1):
        if part.startswith("_") and not part.startswith("__"):
            is_package = (ROOT.joinpath(*parts[:i])).is_dir()
            return ".".join(parts[:i] if is_package else parts[: i - 1])
    return None


def _modules() -> list[Path]:
    return sorted(p for top in RANK for p in (ROOT / top).rglob("*.py"))


def test_the_walk_sees_every_package_and_relative_imports():
    # guards the two tests below against passing vacuously
    files = _modules()
    assert {p.relative_to(ROOT).parts[0] for p in files} == set(RANK) and len(files) > 100
    package, names = _imports(ROOT / "features" / "readers" / "dispatch.py")
    assert package == "features.readers" and "features.readers.base._Failed" in names


@pytest.mark.parametrize("top", list(RANK))
def test_a_layer_imports_only_its_own_or_lower_layers(top):
    upward = [
        (str(p.relative_to(ROOT)), name)
        for p in (ROOT / top).rglob("*.py")
        for name in _imports(p)[1]
        if RANK.get(name.split(".")[0], -1) > RANK[top]
    ]
    assert upward == []


def test_a_private_name_belongs_to_the_package_that_defines_it():
    assert _private_home("models._payload") == "models"
    assert _private_home("features.readers.base._Failed") == "features.readers"
    assert _private_home("models.twin._x") == "models.twin"
    assert _private_home("features.readers.read_recording") is None


def test_no_module_imports_another_packages_private_names():
    leaks = []
    for path in _modules():
        package, names = _imports(path)
        for name in names:
            home = _private_home(name) if name.split(".")[0] in RANK else None
            if home is not None and not (package == home or package.startswith(home + ".")):
                leaks.append((str(path.relative_to(ROOT)), name))
    assert leaks == []
