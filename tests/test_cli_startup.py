"""A fast start: the models package and the command lines' --help do not import torch.

Torch takes seconds to import; it is loaded only when a CNN is built, trained, loaded
or run. Every command parses its arguments before it imports the library's heavy parts
(scikit-learn, SciPy, pandas, pyarrow, matplotlib, the dataset engine): numpy is all
``--help`` and a usage error may load. Checked in a fresh interpreter (``sys.modules``
after the import), never by timing (``python -m benchmarks.startup`` times it).
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from benchmarks import startup

ROOT = Path(__file__).resolve().parents[1]
#: Every command line (one list, the benchmark's; checked against the console scripts).
COMMANDS = startup.COMMANDS


def test_the_command_list_is_every_console_script():
    import tomllib

    scripts = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]
    assert sorted(COMMANDS) == sorted(
        v.split(":")[0].removeprefix("pipelines.") for v in scripts.values()
    )
    assert all(scripts[f"pumpwear-{c}"] == f"pipelines.{c}:console" for c in COMMANDS)


#: What ``--help`` and a usage error may not import (numpy may be).
HEAVY = (
    "torch",
    "sklearn",
    "matplotlib",
    "scipy",
    "pandas",
    "pyarrow",
    "simulate.dataset",
    "features.readers",
    "models.twin",
)


def _loaded_after(code: str) -> dict:
    """``{name: bool}`` for the heavy modules after running ``code`` in a fresh interpreter."""
    probe = (
        "import sys, json, contextlib, io\n"
        f"{code}\n"
        f"print(json.dumps({{m: m in sys.modules for m in {HEAVY!r}}}))"
    )
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.run(
        [sys.executable, "-c", probe], cwd=ROOT, env=env, capture_output=True, text=True
    )
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_importing_models_loads_neither_torch_nor_scikit_learn():
    loaded = _loaded_after("import models")
    assert not loaded["torch"] and not loaded["sklearn"], loaded


def test_a_model_name_is_imported_from_its_module_on_first_use():
    loaded = _loaded_after("import models\nmodels.make_classifier")
    assert loaded["sklearn"] and not loaded["torch"], loaded


def test_building_a_cnn_imports_torch():  # the probe can see torch when it is there
    loaded = _loaded_after("from models.cnn import CNNClassifier\nCNNClassifier(max_epochs=1).fit")
    assert not loaded["torch"], loaded  # constructing it is not enough ...
    code = (
        "import numpy as np\nfrom models.cnn import CNNClassifier\n"
        "x = np.random.default_rng(0).normal(size=(8, 1, 16))\n"
        "CNNClassifier(max_epochs=1, filters=(2,)).fit(x, [0, 1] * 4)"
    )
    assert _loaded_after(code)["torch"]  # ... fitting it is


@pytest.mark.parametrize("command", COMMANDS)
def test_help_of_each_command_imports_nothing_heavy(command):
    code = (
        f"from pipelines import {command} as m\n"
        "with contextlib.suppress(SystemExit), contextlib.redirect_stdout(io.StringIO()):\n"
        "    m.main(['--help'])"
    )
    loaded = _loaded_after(code)
    assert not any(loaded.values()), {m for m, v in loaded.items() if v}


@pytest.mark.parametrize("command", [c for c in COMMANDS if c not in ("simulate", "limit")])
def test_help_of_a_command_without_physics_options_imports_not_even_numpy(command):
    # simulate and limit check their points and courses against the model's (numpy).
    code = (
        "import contextlib, io, sys\n"
        f"from pipelines import {command} as m\n"
        "with contextlib.suppress(SystemExit), contextlib.redirect_stdout(io.StringIO()):\n"
        "    m.main(['--help'])\n"
        "assert 'numpy' not in sys.modules, 'numpy'"
    )
    _loaded_after(code)


@pytest.mark.parametrize("command", COMMANDS)
def test_a_usage_error_of_each_command_imports_nothing_heavy(command):
    code = (
        "from pipelines.cli import run\n"
        f"from pipelines import {command} as m\n"
        "with contextlib.suppress(SystemExit), contextlib.redirect_stderr(io.StringIO()):\n"
        "    assert run(m.main, ['--no-such-option']) == 2\n"
    )
    loaded = _loaded_after(code)
    assert not any(loaded.values()), {m for m, v in loaded.items() if v}


#: The library values the command lines read from source (pipelines._library), by module.
QUOTED = (
    ("features.readers.base", "MAX_SAMPLES", "features.readers", "MAX_SAMPLES"),
    ("features.readers.base", "MAX_BYTES", "features.readers", "MAX_BYTES"),
    ("features.readers.dispatch", "FORMATS", "features.readers", "FORMATS"),
    ("simulate.sweep", "LIGHT_DAMPING", "simulate.sweep", "LIGHT_DAMPING"),
    ("simulate.sweep", "RESONANCE_BAND", "simulate.sweep", "RESONANCE_BAND"),
    ("simulate.limit", "LIMIT_POINTS", "simulate.limit", "LIMIT_POINTS"),
    ("models.twin.calibration", "DEFAULT_MAX_ORDER", "models.twin.calibration", None),
    ("models.twin.calibration", "DEFAULT_MODEL_ERROR", "models.twin.calibration", None),
    ("models.twin.calibration", "DEFAULT_SHAPE_TOLERANCE", "models.twin.calibration", None),
)


@pytest.mark.parametrize(("module", "name", "home", "attr"), QUOTED)
def test_a_library_value_read_from_source_is_the_imported_one(module, name, home, attr):
    import importlib

    from pipelines._library import library_value

    assert library_value(module, name) == getattr(importlib.import_module(home), attr or name)


def test_the_units_the_commands_offer_are_the_readers_units():
    from features.readers import ACCELERATION_UNITS
    from pipelines._reading import UNITS

    assert UNITS == tuple(ACCELERATION_UNITS)


def test_the_calibrate_defaults_of_the_command_are_the_librarys():
    import inspect

    from models.twin import calibrate
    from pipelines import calibrate as cli

    args = cli.build_parser().parse_args(["--baseline", "a.csv", "--out", "t.zip"])
    params = inspect.signature(calibrate).parameters
    for name in ("tolerance", "shape_tolerance", "model_error", "max_order"):
        assert getattr(args, name) == params[name].default, name


def test_loading_a_model_in_a_fresh_interpreter_knows_our_classes():
    # models imports lazily; the safe loader must still see the classes a payload names
    # (and only through modules it imports itself, by fixed names).
    code = (
        "from models._allowlist import _check_types\n"
        "_check_types(['models.physics_projection.PhysicsProjection',"
        " 'models.linear.GroupedLogisticCV', 'models.ood.OODDetector',"
        " 'features.extractor.FeatureExtractor'], 'payload')"
    )
    assert not _loaded_after(code)["torch"]


def test_loading_and_using_a_forest_model_imports_no_torch(tmp_path):
    # skops lists scikit-learn's estimators when imported, and walking scikit-learn's
    # packages used to import torch (sklearn.externals.array_api_compat.torch): ~2 s of
    # every forest scoring. The loader keeps torch out, and torch still imports after.
    import numpy as np
    from sklearn.ensemble import RandomForestClassifier

    from models import save

    X = np.random.default_rng(0).standard_normal((20, 3))
    y = [0, 1] * 10
    path = save(
        {"plain": RandomForestClassifier(n_estimators=3, random_state=0).fit(X, y)},
        tmp_path / "m.zip",
        {"target": "beyond_limit"},
    )
    code = (
        "import numpy as np\nfrom models import load_bundle\n"
        f"b = load_bundle({str(path)!r})\n"
        "model, _, _ = b.get('plain')\n"
        "assert list(model.predict(np.zeros((2, 3)))) in ([0, 0], [0, 1], [1, 0], [1, 1])\n"
        "no_torch = 'torch' not in sys.modules\n"
        "import torch  # the loader's guard is gone: torch imports normally\n"
        "assert no_torch, 'loading the forest imported torch'"
    )
    loaded = _loaded_after(code)
    assert loaded["torch"] and loaded["sklearn"], loaded
