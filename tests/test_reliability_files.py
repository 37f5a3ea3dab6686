"""Files that lie and data that would be lost: issue #18, items 4 (outputs), 5 (file
content validated) and 6 (archives that lie).

Each test failed before its fix; the comment in it says what happened then.
"""

from __future__ import annotations

import errno
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import pytest
from helpers import OP_A, recording, unit_params

from features.readers import write_recording
from pipelines import (
    calibrate,
    demo,
    evaluate,
    features,
    generate,
    limit,
    score,
    train,
)
from pipelines import simulate as simulate_cli
from pipelines.cli import run


def cli(module, args) -> int:
    return run(module.main, [str(a) for a in args], prog=module.__name__)


def one_line(err: str) -> str:
    assert err.count("\n") == 1 and "Traceback" not in err, err
    return err


@pytest.fixture(scope="module")
def healthy(tmp_path_factory) -> dict:
    """A commissioning recording (CSV) of one unit and the twin calibrated on it."""
    root = tmp_path_factory.mktemp("files")
    rec = recording(unit_params(11), OP_A, 1.0, 0.4, 40.0, seed=1)
    csv = write_recording(root / "healthy.csv", rec["channels"], fs=rec["fs"])
    twin = root / "twin.zip"
    assert cli(calibrate, ["--baseline", csv, "--out", twin]) == 0
    return {"root": root, "csv": csv, "twin": twin}


# ------------------------------------------------ 4. outputs checked before the work --
def test_an_out_naming_an_input_or_a_folder_is_refused_before_the_work(healthy, capsys):
    # calibrate --out X with X one of its --baseline files replaced the recording by the
    # twin (exit 0); train/calibrate --out DIR failed only after the work, naming a
    # temporary file (".twin.zip.x1y2.tmp -> DIR").
    csv, root = healthy["csv"], healthy["root"]
    before = csv.read_bytes()
    assert cli(calibrate, ["--baseline", csv, "--out", csv]) == 2
    assert "is one of the inputs" in one_line(capsys.readouterr().err)
    assert csv.read_bytes() == before
    for module, args in (
        (calibrate, ["--baseline", csv, "--out", root]),
        (train, ["--data", root / "no_dataset", "--out", root]),
    ):
        assert cli(module, args) == 2
        err = one_line(capsys.readouterr().err)
        assert f"--out {root}: is a directory; give a file name" in err and ".tmp" not in err
    data = root / "ds"
    data.mkdir()
    (data / "part-u000-op00-c000.parquet").write_bytes(b"a part file")
    out = data / "part-u000-op00-c000.parquet"
    assert cli(features, ["--data", data, "--out", out]) == 2
    assert "is one of the inputs" in one_line(capsys.readouterr().err)
    assert out.read_bytes() == b"a part file"


def _read_only(monkeypatch, folder: Path) -> None:
    """Every file created in ``folder`` fails as on a read-only file system (EROFS)."""
    import tempfile

    real = tempfile.mkstemp

    def mkstemp(*args, dir=None, **kw):  # noqa: A002 - tempfile's own argument name
        if dir is not None and Path(dir).resolve().is_relative_to(folder.resolve()):
            raise OSError(errno.EROFS, "Read-only file system", str(dir))
        return real(*args, dir=dir, **kw)

    monkeypatch.setattr(tempfile, "mkstemp", mkstemp)


def test_a_read_only_output_folder_is_refused_before_the_work_in_every_command(
    tmp_path, monkeypatch, capsys
):
    # A read-only output (EROFS) gave a traceback in every command, after the work.
    ro = tmp_path / "ro"
    ro.mkdir()
    _read_only(monkeypatch, ro)
    data, model, rec = tmp_path / "data", tmp_path / "m.zip", tmp_path / "r.csv"
    commands = [
        (simulate_cli, ["--out", ro / "sim", "--quiet"]),
        (limit, ["--out", ro / "limit"]),
        (generate, ["--out", ro / "data", "--quiet"]),
        (features, ["--data", data, "--out", ro / "f.parquet"]),
        (train, ["--data", data, "--out", ro / "m.zip"]),
        (evaluate, ["--model", model, "--data", data, "--out", ro / "report"]),
        (score, ["--model", model, rec, "--out", ro / "s.txt"]),
        (calibrate, ["--baseline", rec, "--out", ro / "twin.zip"]),
        (demo, ["--out", ro / "demo"]),
    ]
    for module, args in commands:
        assert cli(module, args) == 2, module.__name__
        err = one_line(capsys.readouterr().err)
        assert f"cannot write in the folder {ro} (Read-only file system)" in err, err
    assert list(ro.iterdir()) == []


def test_a_full_disk_gives_one_line_and_exit_2_and_no_temporary_file(healthy, monkeypatch, capsys):
    # A full disk (ENOSPC) gave a traceback; score printed its results, then the traceback.
    root = healthy["root"] / "full"
    root.mkdir()

    def full(*args, **kw):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(zipfile.ZipFile, "writestr", full)
    assert cli(calibrate, ["--baseline", healthy["csv"], "--out", root / "twin.zip"]) == 2
    err = one_line(capsys.readouterr().err)
    assert f"error: {root / 'twin.zip'}: No space left on device" in err
    monkeypatch.undo()
    monkeypatch.setattr(Path, "write_text", full)
    args = ["--twin", healthy["twin"], healthy["csv"], "--out", root / "s.txt"]
    assert cli(score, args) == 2
    captured = capsys.readouterr()
    assert "healthy.csv" in captured.out  # the results, then one line about the file
    assert f"error: {root / 's.txt'}: No space left on device" in one_line(captured.err)
    assert list(root.iterdir()) == []  # no twin, no output, no temporary file


def test_sigterm_removes_the_temporary_file_of_an_unfinished_write(tmp_path):
    # SIGTERM during train or calibrate left ".NAME.XXXX.tmp" behind (the default action
    # ends the process without Python's cleanup).
    script = textwrap.dedent(
        """
        import os, signal, sys, time
        from pathlib import Path
        from pipelines.cli import run
        from simulate.support import atomic_path

        def main(argv):
            with atomic_path(Path("model.zip")) as tmp:
                tmp.write_bytes(b"half a model")
                os.kill(os.getpid(), signal.SIGTERM)
                time.sleep(30)
            return 0

        sys.exit(run(main, prog="pipelines.train"))
        """
    )
    proc = subprocess.run(
        [sys.executable, "-c", script], cwd=tmp_path, capture_output=True, text=True, timeout=60
    )
    assert proc.returncode == 143, proc.stderr
    assert proc.stderr == "pipelines.train: terminated\n"
    assert list(tmp_path.iterdir()) == []


def test_os_errors_of_any_command_are_one_line_naming_the_file(capsys):
    def main(argv):
        raise OSError(errno.EIO, "Input/output error", "/mnt/disk/grade.zip")

    assert run(main, [], prog="pipelines.evaluate") == 2
    err = one_line(capsys.readouterr().err)
    assert err == "pipelines.evaluate: error: /mnt/disk/grade.zip: Input/output error\n"
