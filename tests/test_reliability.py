"""Bad input a new user (or an attacker) would try: issue #11, one test per failure class.

Each test here failed before its fix: it names the repro it stands for. Datasets are
tiny (a few recordings of 0.2 s at 5 kHz) so that the whole module runs in seconds.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from helpers import cli, tiny_config, tiny_table

from models import train_model
from models.splits import Split
from pipelines import generate, train
from pipelines import simulate as simulate_cli

#: One wear grade only (tests/helpers.py's tiny design otherwise).
ONE_GRADE = {
    "recordings_per_grade": 2,
    "channels": ["P1_x", "P7_z"],
    "units": {"count": 4},
    "wear": {"grades": [{"name": "healthy", "low": 1.0, "high": 2.0}]},
}


# ------------------------------------------------- 1. one class trains a model that lies --
@pytest.fixture(scope="module")
def one_grade(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("one")
    tiny_config(root / "one.toml", **ONE_GRADE)
    assert (
        cli(
            generate,
            ["--config", root / "one.toml", "--out", root / "data", "--quiet", "--workers", "1"],
        )
        == 0
    )
    return root


@pytest.mark.parametrize("target", ["grade", "beyond_limit", "severity"])
def test_training_on_one_class_fails_in_one_line(one_grade, capsys, target):
    out = one_grade / f"{target}.zip"
    assert (
        cli(train, ["--data", one_grade / "data", "--target", target, "--out", out, "--quiet"]) == 2
    )
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"cannot train a {target} model: the training rows" in err
    assert not out.exists()


def test_a_held_out_part_of_one_class_is_refused_too():
    t = tiny_table(units=3, omegas=(157.0,), factors=(1.0, 64.0))
    held = np.flatnonzero(t["unit_id"].to_numpy() == 2)
    healthy_held = held[t["grade_index"].to_numpy()[held] == 0]
    train_rows = np.flatnonzero(t["unit_id"].to_numpy() != 2)
    split = Split(train_rows, healthy_held, "group", {"unit_id": [2]}, "unit 2 held out")
    for target in ("grade", "beyond_limit", "severity"):
        with pytest.raises(
            ValueError,
            match=f"cannot train a {target} model: the held-out rows "
            r"\(1 recordings\) hold only the",
        ):
            train_model(
                t, target, "forest", split=split, feature_params={"max_order": 98}, n_estimators=5
            )


# ------------------------------------------------ 5. the user's files are never deleted --
def _write_foreign(path: Path) -> bytes:
    import pyarrow as pa
    import pyarrow.parquet as pq

    pq.write_table(pa.table({"x": [1.0, 2.0]}), path)
    return path.read_bytes()


def test_generate_never_removes_files_its_manifest_does_not_name(one_grade, tmp_path, capsys):
    out = tmp_path / "ds"
    args = ["--config", one_grade / "one.toml", "--out", out, "--quiet", "--workers", "1"]
    assert cli(generate, args) == 0
    mine = {n: _write_foreign(out / n) for n in ("my_results.parquet", "features.parquet")}
    assert cli(generate, args) == 0  # the same config: resumes, used to delete both files
    assert cli(generate, [*args, "--seed", "3"]) == 2  # a different dataset: refused ...
    assert "different dataset" in capsys.readouterr().err
    assert cli(generate, [*args, "--seed", "3", "--overwrite"]) == 0  # ... or replaced
    for name, data in mine.items():
        assert (out / name).read_bytes() == data, name
    from simulate.dataset import read_dataset

    table, manifest = read_dataset(out)
    assert (table["seed"] == 3).all() and len(table) == manifest["rows"] == 12


def test_generate_refuses_a_foreign_file_with_a_part_file_name(one_grade, tmp_path, capsys):
    out = tmp_path / "ds"
    out.mkdir()
    data = _write_foreign(out / "part-u000-op00-c000.parquet")
    for extra in ([], ["--overwrite"]):
        assert (
            cli(
                generate,
                [
                    "--config",
                    one_grade / "one.toml",
                    "--out",
                    out,
                    "--quiet",
                    "--workers",
                    "1",
                    *extra,
                ],
            )
            == 2
        )
        err = capsys.readouterr().err
        assert "part-u000-op00-c000.parquet" in err and "no manifest" in err
        assert (out / "part-u000-op00-c000.parquet").read_bytes() == data
        assert sorted(p.name for p in out.iterdir()) == ["part-u000-op00-c000.parquet"]


# ---------------------------------------------- 4. huge values are refused before planning --
@pytest.mark.parametrize(
    ("toml", "what"),
    [
        ("recordings_per_grade = 1000000000000\n", "the dataset's recordings"),
        ("[units]\ncount = 1000000000000\n", "'units.count'"),
        ("harmonics = 1000000000\nfs = 1e12\n", "'harmonics'"),
        ("duration = 1e9\n", "the samples per recording"),
        ("fs = 1e12\n", "the samples per recording"),
        ("duration = 400.0\nshard_size = 64\n", "the memory of one worker"),
        ("recordings_per_grade = 1000\nduration = 20.0\n", "the dataset's size in bytes"),
    ],
)
def test_huge_config_values_are_refused_and_nothing_is_written(tmp_path, capsys, toml, what):
    # Each used to plan for minutes, die in a MemoryError traceback, or leave an
    # "incomplete" manifest behind after failing to allocate terabytes.
    import time

    (tmp_path / "huge.toml").write_text(toml)
    out = tmp_path / "out"
    t0 = time.perf_counter()
    assert cli(generate, ["--config", tmp_path / "huge.toml", "--out", out, "--quiet"]) == 2
    assert time.perf_counter() - t0 < 5.0  # refused from the counts, not after planning
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and what in err and "exceeds the limit" in err, err
    assert not out.exists()


def test_a_huge_recordings_per_grade_option_is_refused(tmp_path, capsys):
    out = tmp_path / "out"
    assert cli(generate, ["--recordings-per-grade", 10**12, "--out", out]) == 2
    assert "exceeds the limit" in capsys.readouterr().err and not out.exists()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--duration", "1e7"], "more than the limit"),
        (["--duration", "0"], "--duration must be > 0"),
        (["--fs", "nan"], "--fs must be a positive"),
        (["--fs", "1000"], "not below the Nyquist frequency"),
    ],
)
def test_simulate_refuses_bad_signal_sizes_and_leaves_no_folder(tmp_path, capsys, args, message):
    out = tmp_path / "sim"
    assert cli(simulate_cli, ["--out", out, "--quiet", *args]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err and "Traceback" not in err
    assert not out.exists()


# ------------------------------------------- 11. a limit that never converges is printed --
def test_a_limit_that_never_converges_is_reported_not_a_traceback(tmp_path, capsys):
    # With explicit grades the plan allows limit_factor = None; pipelines.generate (and
    # pipelines.demo) then crashed formatting None with ':g'.
    from pipelines._report import format_limit

    wear = ONE_GRADE["wear"] | {"limit_tol": 1e-12}
    tiny_config(tmp_path / "c.toml", **(ONE_GRADE | {"units": {"count": 1}, "wear": wear}))
    assert (
        cli(generate, ["--config", tmp_path / "c.toml", "--out", tmp_path / "d", "--workers", "1"])
        == 0
    )
    out = capsys.readouterr().out
    assert "limit_factor = none (the loop areas do not converge" in out
    from simulate.dataset import read_dataset

    table, manifest = read_dataset(tmp_path / "d")
    assert manifest["limit_factor"] is None and not table["beyond_limit"].any()
    assert format_limit(8.0) == "8"


# ------------------------------------------------ 10. workers end when their parent dies --
def _children(pid: int) -> list[int]:
    """Processes whose parent is ``pid`` (from /proc)."""
    out = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                out.append(int(entry.name))
    return out


def _running(pid: int) -> bool:
    """Whether ``pid`` exists and is not a zombie (dead, not yet reaped)."""
    try:
        return (Path("/proc") / str(pid) / "stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs Linux /proc")
def test_generate_workers_exit_when_the_parent_is_killed(tmp_path):
    # After `kill -9` of pipelines.generate its pool workers used to run on (parent PID 1)
    # for minutes and then wait for work forever.
    import os
    import signal
    import time

    (tmp_path / "c.toml").write_text(
        "recordings_per_grade = 8\nfs = 5000.0\nduration = 1.0\nharmonics = 98\n"
        "shard_size = 4\n[units]\ncount = 4\n[operating_points]\ncount = 2\n"
    )
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "pipelines.generate",
            "--config",
            "c.toml",
            "--out",
            "d",
            "--workers",
            "2",
            "--quiet",
        ],
        cwd=tmp_path,
    )
    workers: list[int] = []
    try:
        deadline = time.monotonic() + 60
        while len(workers) < 2 and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.05)
            workers = _children(proc.pid)
        assert len(workers) == 2, "the pool did not start"
        time.sleep(0.3)  # the workers are computing their first shards
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        # SIGKILL from the kernel is immediate; the watchdog polls every 0.5 s: 5 s is ample
        deadline = time.monotonic() + 5
        while any(map(_running, workers)) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not any(map(_running, workers)), "orphaned workers still running"
    finally:
        if proc.poll() is None:
            proc.kill()
        for pid in workers:  # only the workers this test started
            if _running(pid):
                os.kill(pid, signal.SIGKILL)


# ------------------------- 6. the commands work from any folder, whatever folders it holds --
def test_commands_run_from_a_folder_holding_package_named_folders(tmp_path):
    # With the old `pip install -e .` (an import hook after the path search) a `models/`
    # folder in the working directory, as the demo writes (out/demo/models/), was imported
    # as a namespace package: "cannot import name 'load_bundle' from 'models'".
    for name in ("models", "features", "simulate", "pipelines", "benchmarks"):
        (tmp_path / name).mkdir()
        (tmp_path / name / "grade.zip").write_bytes(b"not a model")
    # pipelines.score imports from all four packages (models, features, simulate, pipelines)
    proc = subprocess.run(
        [sys.executable, "-m", "pipelines.score", "--model", "models/grade.zip", "r.csv"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.startswith("pipelines.score: error: models/grade.zip: not a pumpwear")


# --------------------------- the real-recording tests run in CI: absent data is a failure --
def test_real_recording_tests_fail_under_ci_when_the_data_are_absent(tmp_path):
    import os

    root = Path(__file__).resolve().parents[1]
    test = "tests/test_readers.py::test_cwru_recordings_need_fs_and_match_the_table"
    env = {k: v for k, v in os.environ.items() if k != "CI" and not k.startswith("PYTEST_")}
    env["PUMPWEAR_REALDATA"] = str(tmp_path / "absent")
    args = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-p", "no:xdist", test]
    local = subprocess.run(args, cwd=root, env=env, capture_output=True, text=True)
    assert local.returncode == 0 and "1 skipped" in local.stdout, local.stdout
    ci = subprocess.run(args, cwd=root, env=env | {"CI": "true"}, capture_output=True, text=True)
    assert ci.returncode == 1 and "1 error" in ci.stdout, ci.stdout
    assert "under CI=true the real-recording tests must run" in ci.stdout


# ------------------------ 13. the declared dependencies are what the code needs ---------
#: Import name -> distribution name, where they differ.
_DISTRIBUTION = {
    "sklearn": "scikit-learn",
    "nptdms": "npTDMS",
    "tomli_w": "tomli-w",
    "distributed": "dask",
}
#: Lowest versions that the APIs the code uses exist in: (distribution, version, evidence).
_FLOORS = [
    ("scikit-learn", (1, 6), r"\bvalidate_data\b|__sklearn_tags__|ensure_all_finite="),
    ("numpy", (1, 23), r"quotechar="),
]


def test_declared_dependencies_cover_the_imports_and_api_floors():
    # scikit-learn>=1.4 was declared although validate_data and __sklearn_tags__ need
    # 1.6, and threadpoolctl was imported without being declared. The lowest declared
    # versions themselves are checked by .ci/min-versions (a venv at those versions).
    import ast
    import re
    import tomllib

    root = Path(__file__).resolve().parents[1]
    project = tomllib.loads((root / "pyproject.toml").read_text())["project"]
    declared = {}
    for dep in project["dependencies"] + project["optional-dependencies"]["dask"]:
        m = re.match(r"^([A-Za-z0-9_.\-]+)(?:\[[^\]]*\])?\s*>=\s*([0-9.]+)", dep)
        declared[m.group(1).lower()] = tuple(int(v) for v in m.group(2).split(".") if v)
    ours = {"simulate", "features", "models", "pipelines"}
    imported, sources = set(), []
    for package in sorted(ours):
        for path in (root / package).rglob("*.py"):
            text = path.read_text(encoding="utf-8")
            sources.append(text)
            for node in ast.walk(ast.parse(text)):
                if isinstance(node, ast.Import):
                    imported |= {a.name.split(".")[0] for a in node.names}
                elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                    imported.add(node.module.split(".")[0])
    third = {m for m in imported - ours if m not in sys.stdlib_module_names}
    missing = sorted(m for m in third if _DISTRIBUTION.get(m, m).lower() not in declared)
    assert not missing, f"imported but not declared in pyproject.toml: {missing}"
    code = "\n".join(sources)
    for dist, floor, evidence in _FLOORS:
        if re.search(evidence, code):
            assert declared[dist.lower()] >= floor, (dist, declared[dist.lower()], floor)
