"""The public API of each package: what ``__all__`` lists is what the ``TYPE_CHECKING``
block imports (the one list, ``simulate.support.lazy_package``), every listed name
resolves to the object of its home module, and importing a package costs no heavy
library (the command lines start fast)."""

import ast
import importlib
import json
import subprocess
import sys
from pathlib import Path

import pytest

from simulate.support import lazy_package

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("simulate", "features", "models")


def _block(package: str) -> dict[str, str]:
    """name -> module of the package's TYPE_CHECKING block, read independently of lazy_package."""
    tree = ast.parse((ROOT / package / "__init__.py").read_text(encoding="utf-8"))
    out = {}
    for node in tree.body:
        if isinstance(node, ast.If) and getattr(node.test, "id", None) == "TYPE_CHECKING":
            for imp in node.body:
                for alias in imp.names:
                    out[alias.asname or alias.name] = imp.module
    return out


@pytest.mark.parametrize("package", PACKAGES)
def test_every_public_name_resolves_to_its_home_module(package):
    pkg = importlib.import_module(package)
    block = _block(package)
    assert sorted(pkg.__all__) == sorted(block)
    for name, module in block.items():
        home = importlib.import_module(f"{package}.{module}")
        assert getattr(pkg, name) is getattr(home, name), name
        assert name in dir(pkg)


def test_the_models_api_is_curated():
    # issue 19: what a user learns, the rest importable from its module (aim ~15-25)
    import models

    assert 15 <= len(models.__all__) <= 25, models.__all__


def test_an_unknown_name_is_an_attribute_error_naming_it():
    import models

    with pytest.raises(AttributeError, match="no_such_name"):
        models.no_such_name  # noqa: B018


def test_a_block_with_anything_but_relative_imports_is_refused(tmp_path):
    init = tmp_path / "__init__.py"
    init.write_text("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    import numpy\n")
    with pytest.raises(ImportError, match="TYPE_CHECKING block"):
        lazy_package("nowhere", str(init))


def test_importing_the_packages_loads_no_heavy_library():
    # (features.readers needs pandas and pyarrow for its formats; the packages need nothing)
    code = (
        "import json, sys, simulate, features, models\n"
        "print(json.dumps({m: m in sys.modules for m in "
        "('torch', 'sklearn', 'scipy', 'pandas', 'pyarrow', 'matplotlib')}))"
    )
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert not any(json.loads(out.stdout).values()), out.stdout
