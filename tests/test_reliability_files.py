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

import numpy as np
import pytest
from helpers import CH3, OP_A, cli, recording, unit_params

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


def one_line(err: str) -> str:
    assert err.count("\n") == 1 and "Traceback" not in err, err
    return err


@pytest.fixture(scope="module")
def healthy(tmp_path_factory) -> dict:
    """A commissioning recording (CSV) of one unit and the twin calibrated on it."""
    root = tmp_path_factory.mktemp("files")
    rec = recording(unit_params(11), OP_A, 1.0, 0.4, 40.0, channels=CH3, seed=1)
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
    # A full disk (ENOSPC) gave a traceback in every command, naming a temporary file;
    # score printed its results, then the traceback.
    from simulate.support import atomic_path

    root = healthy["root"] / "full"
    root.mkdir()

    def full(*args, **kw):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(zipfile.ZipFile, "writestr", full)
    with pytest.raises(OSError) as err, atomic_path(root / "twin.zip") as tmp:  # as save does
        with zipfile.ZipFile(tmp, "w") as zf:
            zf.writestr("twin.json", b"{}")
    assert err.value.filename == str(root / "twin.zip") and err.value.errno == errno.ENOSPC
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


# ----------------------------------- 5. content validated after the sha256 table --
def _rewrite(path: Path, out: Path, change) -> Path:
    """A copy of an archive with ``change(files)`` applied and its sha256 table recomputed."""
    import hashlib
    import json

    with zipfile.ZipFile(path) as zf:
        files = {n: zf.read(n) for n in zf.namelist()}
    change(files)
    meta = json.loads(files.pop("metadata.json"))
    meta["sha256"] = {n: hashlib.sha256(d).hexdigest() for n, d in files.items()}
    with zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as zf:
        for n, d in files.items():
            zf.writestr(n, d)
        zf.writestr("metadata.json", json.dumps(meta))
    return out


def _twin_arrays(files: dict, **changes) -> None:
    import io

    with np.load(io.BytesIO(files["arrays.npz"])) as npz:
        arrays = {k: np.array(npz[k]) for k in npz.files}
    for name, fn in changes.items():
        arrays[name] = fn(arrays[name])
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    files["arrays.npz"] = buf.getvalue()


def _twin_json(files: dict, fn) -> None:
    import json

    body = json.loads(files["twin.json"])
    fn(body)
    files["twin.json"] = json.dumps(body).encode()


def _not_psd(c: np.ndarray) -> np.ndarray:
    w, v = np.linalg.eigh(c)
    w[-1] = -w[-1]  # the widest direction turned negative: intervals 9x narrower
    return (v * w) @ v.T


TWIN_TAMPERS = {
    "covariance x1e12": (lambda f: _twin_arrays(f, covariance=lambda c: c * 1e12), "covariance"),
    "covariance not PSD": (lambda f: _twin_arrays(f, covariance=_not_psd), "covariance"),
    "covariance NaN": (
        lambda f: _twin_arrays(f, covariance=lambda c: np.where(c == c.max(), np.nan, c)),
        "covariance",
    ),
    "grades overlap": (
        lambda f: _twin_json(f, lambda b: b["grades"][1].update(low=1.5)),
        "grades",
    ),
    "grades empty": (lambda f: _twin_json(f, lambda b: b.update(grades=[])), "grades"),
    "limit_factor NaN": (
        lambda f: _twin_json(f, lambda b: b.update(limit_factor="nan")),
        "limit_factor",
    ),
    "limit_factor negative": (
        lambda f: _twin_json(f, lambda b: b.update(limit_factor=-3.0)),
        "limit_factor",
    ),
    "model_error 1e6": (
        lambda f: _twin_json(f, lambda b: b.update(model_error=1e6)),
        "model_error",
    ),
    "model_error -1": (lambda f: _twin_json(f, lambda b: b.update(model_error=-1)), "model_error"),
    "a parameter not its mean": (
        lambda f: _twin_json(f, lambda b: b["params"].update({b["free"][0]: 1e9})),
        "params",
    ),
}


@pytest.mark.parametrize("tamper", list(TWIN_TAMPERS))
def test_a_twin_file_with_a_recomputed_sha256_table_is_validated_field_by_field(
    healthy, tmp_path, capsys, tamper
):
    # With the sha256 table recomputed, each was accepted: covariance x1e12 turned a
    # moderate recording into "limit p = 1.00", a NaN in it gave "unexpected IndexError
    # (please report this)", limit_factor NaN gave "beyond_limit p = inf", ...
    from models.twin import load_twin

    change, field = TWIN_TAMPERS[tamper]
    bad = _rewrite(healthy["twin"], tmp_path / "bad.zip", change)
    with pytest.raises(ValueError, match=rf"bad\.zip: {field} "):
        load_twin(bad)
    assert cli(score, ["--twin", bad, healthy["csv"]]) == 2
    assert f"{bad}: {field} " in one_line(capsys.readouterr().err)


def test_a_model_file_holds_what_its_metadata_says_and_nothing_that_runs(tmp_path):
    # An estimator replaced by FunctionTransformer(func=numpy.memmap) was accepted and
    # called on the recording; "components: {}" and an architecture.json of [1, 2, 3]
    # were tracebacks; num_threads 100000 aborted the process in libgomp.
    import json

    import skops.io as sio
    from sklearn.linear_model import LogisticRegression
    from sklearn.pipeline import Pipeline
    from sklearn.preprocessing import FunctionTransformer

    from models import load_bundle, save
    from models.cnn import CNNClassifier

    X, y = np.random.default_rng(0).normal(size=(20, 3)), np.arange(20) % 2
    good = save(LogisticRegression().fit(X, y), tmp_path / "good.zip")
    memmap = FunctionTransformer(func=np.memmap).fit(X)
    piped = Pipeline([("m", memmap), ("lr", LogisticRegression().fit(X, y))])
    cases = [
        (lambda f: f.update({"model.skops": sio.dumps(memmap)}), "holds a sklearn.preprocessing"),
        (lambda f: f.update({"model.skops": sio.dumps(piped)}), "FunctionTransformer"),
    ]
    for i, (change, match) in enumerate(cases):
        with pytest.raises(ValueError, match=match):
            load_bundle(_rewrite(good, tmp_path / f"bad{i}.zip", change))

    def no_components(files):
        meta = json.loads(files["metadata.json"])
        files["metadata.json"] = json.dumps(meta | {"components": {}}).encode()

    with pytest.raises(ValueError, match="names no components"):
        load_bundle(_rewrite(good, tmp_path / "empty.zip", no_components))

    w = np.random.default_rng(0).normal(size=(8, 1, 16))
    cnn = save(CNNClassifier(max_epochs=1, filters=(2,)).fit(w, [0, 1] * 4), tmp_path / "c.zip")

    def state(fn):
        def change(files):
            state = fn(json.loads(files["architecture.json"]))
            files["architecture.json"] = json.dumps(state).encode()

        return change

    for change, match in (
        (state(lambda s: [1, 2, 3]), "not a JSON object"),
        (state(lambda s: s | {"params": s["params"] | {"num_threads": 100000}}), "num_threads"),
        (state(lambda s: s | {"attributes": s["attributes"] | {"predict": 1}}), "attribute"),
    ):
        with pytest.raises(ValueError, match=rf"c2\.zip: architecture\.json.*{match}"):
            load_bundle(_rewrite(cnn, tmp_path / "c2.zip", change))


# ------------------------------------------------------------ 6. archives that lie --
def _patch_central(path: Path, name: str, **fields) -> None:
    """Overwrite fields of ``name``'s central-directory entry: flags, method, size."""
    import struct

    data = bytearray(path.read_bytes())
    offsets = {"flags": (8, "<H"), "method": (10, "<H"), "size": (24, "<I")}
    at = data.find(b"PK\x01\x02" + b"")  # the first central entry, then search by name
    while at >= 0:
        n = struct.unpack_from("<H", data, at + 28)[0]
        if data[at + 46 : at + 46 + n].decode() == name:
            for key, value in fields.items():
                off, fmt = offsets[key]
                struct.pack_into(fmt, data, at + off, value)
            path.write_bytes(bytes(data))
            return
        at = data.find(b"PK\x01\x02", at + 4)
    raise AssertionError(f"{name} not in {path}")


@pytest.mark.parametrize(
    ("fields", "match"),
    [
        ({"size": 3 << 30}, r"arrays\.npz declares 3,221,225,472 bytes, more than the limit"),
        ({"flags": 1}, r"arrays\.npz is encrypted"),
        ({"method": 99}, r"arrays\.npz is compressed by method 99"),
    ],
)
def test_a_twin_archive_that_lies_about_a_member_is_refused_before_it_is_read(
    healthy, tmp_path, capsys, fields, match
):
    # A member inflating to 3 GiB was read whole (6.5 GB); an encrypted member or one of
    # an unsupported method gave a RuntimeError / NotImplementedError traceback.
    from models.twin import load_twin

    bad = tmp_path / "lies.zip"
    bad.write_bytes(healthy["twin"].read_bytes())
    _patch_central(bad, "arrays.npz", **fields)
    with pytest.raises(ValueError, match=match):
        load_twin(bad)
    assert cli(score, ["--twin", bad, healthy["csv"]]) == 2
    assert "lies.zip: arrays.npz" in one_line(capsys.readouterr().err)


def test_json_nested_too_deep_or_too_big_is_refused_in_one_line(healthy, tmp_path, capsys):
    # metadata.json nested 100,000 deep was a RecursionError traceback.
    from models import load_bundle
    from models.twin import load_twin
    from simulate.support import load_json

    deep = tmp_path / "deep.zip"
    with zipfile.ZipFile(deep, "w") as zf:
        zf.writestr("metadata.json", "[" * 100_000 + "]" * 100_000)
    for load in (load_twin, load_bundle):
        with pytest.raises(ValueError, match="JSON nested 100000 levels deep, more than"):
            load(deep)
    assert cli(score, ["--twin", deep, healthy["csv"]]) == 2
    assert "deep.zip: metadata.json: JSON nested" in one_line(capsys.readouterr().err)
    with pytest.raises(ValueError, match=r"f\.json: 12 bytes of JSON, more than the limit 10"):
        load_json(b'{"a": "bcd"}', "f.json", max_bytes=10)
    # the manifest of a dataset is parsed within the same limits
    (tmp_path / "ds").mkdir()
    (tmp_path / "ds" / "_manifest.json").write_text("[" * 1000 + "]" * 1000)
    assert cli(train, ["--data", tmp_path / "ds", "--out", tmp_path / "m.zip"]) == 2
    assert "_manifest.json: JSON nested 1000 levels deep" in one_line(capsys.readouterr().err)
