"""python -m pipelines.features and features.extract_dataset on a tiny dataset written here."""

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from helpers import cli

import simulate as s
from features import DatasetFeatures, FeatureExtractor, extract_dataset
from pipelines import features as features_cli
from pipelines.features import main

ROOT = Path(__file__).resolve().parents[1]
FS = 4000.0  # 0.25 s at 4 kHz: 6 revolutions, orders up to 70 below Nyquist
CHANNELS = ("P1_x", "P7_z")


def write_dataset(root, *, nan_in=None):
    """Two part files of three recordings (one row group each, the second split in two)."""
    rows = []
    for op, omega in enumerate((150.0, 158.0)):
        for grade, factor in enumerate((1.0, 4.0, 64.0)):
            p = s.swash_plate_wear(s.PumpParameters().replace(omega=omega), factor)
            rec = s.steady_state(p, FS, 0.25, harmonics=70, t0=0.01 * grade)
            row = {
                "recording_id": f"u0-op{op}-g{grade}",
                "unit_id": 0,
                "operating_point": op,
                "grade": f"G{grade}",
                "grade_index": grade,
                "beyond_limit": factor >= 8,
                "wear_factor": factor,
                "omega": omega,
                "fs": FS,
                "snr_db": math.inf,
            }
            for ch in CHANNELS:
                row[ch] = rec.channel(*ch.split("_")).astype(np.float32)
            rows.append(row)
    if nan_in is not None:
        rows[nan_in]["P7_z"] = rows[nan_in]["P7_z"].copy()
        rows[nan_in]["P7_z"][17] = np.nan
    root.mkdir(parents=True, exist_ok=True)
    schema = pa.schema(
        [
            ("recording_id", pa.string()),
            ("unit_id", pa.int64()),
            ("operating_point", pa.int64()),
            ("grade", pa.string()),
            ("grade_index", pa.int64()),
            ("beyond_limit", pa.bool_()),
            ("wear_factor", pa.float64()),
            ("omega", pa.float64()),
            ("fs", pa.float64()),
            ("snr_db", pa.float64()),
            *[(c, pa.list_(pa.float32())) for c in CHANNELS],
        ]
    )
    for part, chunk in enumerate((rows[:3], rows[3:])):
        table = pa.Table.from_pylist(
            [
                {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in r.items()}
                for r in chunk
            ],
            schema=schema,
        )
        pq.write_table(table, root / f"part-{part:05d}.parquet", row_group_size=2 if part else 3)
    write_manifest(root)
    return root


def write_manifest(root: Path, planned: int | None = None) -> None:
    """A complete manifest naming every part file in ``root`` (the generator's rule)."""
    import hashlib
    import json

    from simulate.dataset import dataset_identity

    parts = sorted(root.glob("part-*.parquet"))
    files = [
        {
            "name": p.name,
            "rows": pq.read_metadata(p).num_rows,
            "sha256": hashlib.sha256(p.read_bytes()).hexdigest(),
        }
        for p in parts
    ]
    manifest = {
        "format": "pumpwear-dataset",
        "schema_version": 1,
        "status": "complete",
        "files": files,
        "planned_files": [f["name"] for f in files],
        "rows": sum(f["rows"] for f in files),
    }
    manifest["identity"] = dataset_identity(manifest)
    (root / "_manifest.json").write_text(json.dumps(manifest))


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    return write_dataset(tmp_path_factory.mktemp("data") / "tiny")


def test_the_table_keeps_the_dataset_columns_in_order_and_equals_the_extractor(dataset, tmp_path):
    out = tmp_path / "f.parquet"
    assert main(["--data", str(dataset), "--out", str(out), "--max-order", "70", "--quiet"]) == 0
    got = pd.read_parquet(out)
    src = pd.concat(
        [pd.read_parquet(p) for p in sorted(dataset.glob("part-*.parquet"))], ignore_index=True
    )
    assert list(got["recording_id"]) == list(src["recording_id"])  # input order kept
    for col in ("unit_id", "grade", "beyond_limit", "wear_factor", "omega"):
        assert list(got[col]) == list(src[col])
    assert not got["shaft_hz_estimated"].any()
    np.testing.assert_allclose(got["shaft_hz"], src["omega"] / (2 * math.pi), rtol=1e-15)
    direct = FeatureExtractor(max_order=70).fit_transform(src)
    np.testing.assert_array_equal(got[direct.columns].to_numpy(), direct.to_numpy())
    meta = pq.read_schema(out).metadata
    assert b"pumpwear.features" in meta


def test_workers_give_identical_output(dataset, tmp_path):
    one, two = tmp_path / "one.parquet", tmp_path / "two.parquet"
    args = ["--data", str(dataset), "--max-order", "70", "--quiet", "--scale-free"]
    assert main([*args, "--out", str(one)]) == 0
    assert main([*args, "--out", str(two), "--workers", "2"]) == 0
    pd.testing.assert_frame_equal(pd.read_parquet(one), pd.read_parquet(two), check_exact=True)


def test_baseline_puts_healthy_loop_areas_at_one_and_worn_ones_above(dataset, tmp_path):
    out = tmp_path / "b.parquet"
    assert (
        main(
            [
                "--data",
                str(dataset),
                "--out",
                str(out),
                "--max-order",
                "70",
                "--quiet",
                "--baseline",
            ]
        )
        == 0
    )
    got = pd.read_parquet(out)
    healthy = got["grade_index"] == 0
    assert np.allclose(got.loc[healthy, "P7_z__trajectory__area"], 1.0, rtol=1e-12)
    assert (got.loc[~healthy, "P7_z__trajectory__area"] > 1.01).all()  # wear grows the loop


def run_cli(argv, capsys):
    code = cli(features_cli, argv)
    return code, capsys.readouterr().err


def test_user_errors_exit_2(dataset, tmp_path, capsys):
    out = tmp_path / "x.parquet"
    code, err = run_cli(["--data", str(tmp_path / "missing"), "--out", str(out)], capsys)
    assert code == 2 and "no such dataset directory" in err and err.count("\n") == 1
    empty = tmp_path / "empty"
    empty.mkdir()
    code, err = run_cli(["--data", str(empty), "--out", str(out)], capsys)
    assert code == 2 and "not a pumpwear dataset (no _manifest.json)" in err
    code, err = run_cli(["--data", str(dataset), "--out", str(out), "--channels", "P9_x"], capsys)
    assert code == 2 and "P9_x" in err
    nofs = tmp_path / "nofs"
    nofs.mkdir()
    pq.write_table(
        pq.read_table(dataset / "part-00000.parquet").drop_columns(["fs"]),
        nofs / "part-00000.parquet",
    )
    write_manifest(nofs)
    code, err = run_cli(["--data", str(nofs), "--out", str(out)], capsys)
    assert code == 2 and "'fs'" in err
    code, err = run_cli(["--data", str(dataset), "--out", str(out), "--max-order", "3"], capsys)
    assert code == 2 and "max_order" in err
    assert not out.exists()


def test_bad_recording_leaves_no_output(tmp_path, capsys):
    data = write_dataset(tmp_path / "bad", nan_in=4)
    out = tmp_path / "f.parquet"
    code, err = run_cli(["--data", str(data), "--out", str(out), "--max-order", "70"], capsys)
    assert code == 2 and "'u0-op1-g1', channel P7_z: 1 NaN" in err
    assert not out.exists() and not list(tmp_path.glob(".f.parquet*"))


def test_module_entry_point(tmp_path):
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "pipelines.features",
            "--data",
            str(tmp_path / "none"),
            "--out",
            str(tmp_path / "o.parquet"),
        ],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=ROOT,
    )
    assert proc.returncode == 2
    assert proc.stderr.startswith("pipelines.features: error:") and "Traceback" not in proc.stderr


def test_an_incomplete_dataset_is_refused_as_train_refuses_it(dataset, tmp_path, capsys):
    # pipelines.features used to read whatever *.parquet it found ("wrote 12 of 12" with a
    # part file missing); it now applies simulate.dataset.check_dataset like every command.
    import json
    import shutil

    out = tmp_path / "x.parquet"
    lost = tmp_path / "lost"
    shutil.copytree(dataset, lost)
    (lost / "part-00001.parquet").unlink()
    code, err = run_cli(["--data", str(lost), "--out", str(out)], capsys)
    assert code == 2 and "part file(s) missing: part-00001.parquet" in err
    killed = tmp_path / "killed"
    shutil.copytree(dataset, killed)
    manifest = json.loads((killed / "_manifest.json").read_text())
    manifest |= {
        "status": "incomplete",
        "planned_files": [*manifest["planned_files"], "part-00002.parquet"],
    }
    (killed / "_manifest.json").write_text(json.dumps(manifest))
    code, err = run_cli(["--data", str(killed), "--out", str(out)], capsys)
    assert code == 2 and "incomplete (2 of 3 part files written)" in err
    pq.write_table(pq.read_table(dataset / "part-00000.parquet"), killed / "extra.parquet")
    (killed / "_manifest.json").write_text((dataset / "_manifest.json").read_text())
    assert main(["--data", str(killed), "--out", str(out), "--max-order", "70", "--quiet"]) == 0
    assert len(pd.read_parquet(out)) == 6  # the manifest's part files only, not extra.parquet


def test_the_library_writes_the_cli_file_byte_for_byte(dataset, tmp_path):
    lib, cli = tmp_path / "lib.parquet", tmp_path / "cli.parquet"
    got = extract_dataset(dataset, lib, max_order=70, scale_free=True, workers=2)
    assert (
        main(
            [
                "--data",
                str(dataset),
                "--out",
                str(cli),
                "--max-order",
                "70",
                "--quiet",
                "--scale-free",
            ]
        )
        == 0
    )
    assert lib.read_bytes() == cli.read_bytes()
    assert isinstance(got, DatasetFeatures) and (got.rows, got.recordings) == (6, 6)
    assert got.channels == CHANNELS and got.n_features == pd.read_parquet(lib).shape[1] - 14
    assert got.to_dict()["out"] == str(lib) and got.to_dict()["channels"] == list(CHANNELS)


def test_library_errors_name_arguments_and_the_cli_names_flags(tmp_path, capsys):
    data = write_dataset(tmp_path / "nounit")
    for part in sorted(data.glob("part-*.parquet")):
        pq.write_table(pq.read_table(part).drop_columns(["unit_id"]), part)
    write_manifest(data)
    with pytest.raises(ValueError, match=r"baseline=True needs column\(s\) unit_id"):
        extract_dataset(data, tmp_path / "x.parquet", max_order=70, baseline=True)
    with pytest.raises(ValueError, match="workers must be >= 1, got 0"):
        extract_dataset(data, tmp_path / "x.parquet", workers=0)
    argv = ["--data", str(data), "--out", str(tmp_path / "x.parquet"), "--max-order", "70"]
    code, err = run_cli([*argv, "--baseline"], capsys)
    assert code == 2 and "--baseline needs column(s) unit_id" in err
    code, err = run_cli([*argv, "--workers", "0"], capsys)
    assert code == 2 and "--workers must be >= 1, got 0" in err
    assert not (tmp_path / "x.parquet").exists()


def _worker_threads(_):
    import os

    from threadpoolctl import threadpool_info

    return os.environ.get("OMP_NUM_THREADS"), {i["num_threads"] for i in threadpool_info()}


def test_the_pool_helper_caps_each_worker_at_its_threads():
    # simulate.support.process_pool, the one way workers start (here by fork): every
    # worker holds `threads` BLAS/OpenMP threads, or the libraries' own with threads=None
    from threadpoolctl import threadpool_info

    from simulate.support import process_pool

    with process_pool(2, threads=1) as ex:
        assert list(ex.map(_worker_threads, range(2))) == [("1", {1})] * 2
    own = {i["num_threads"] for i in threadpool_info()}
    with process_pool(1, threads=None) as ex:
        assert ex.submit(_worker_threads, 0).result()[1] == own


def test_library_errors_carry_their_argument_and_the_commands_name_its_flag(tmp_path):
    # The reader's error names the argument as data (exc.argument); pipelines.cli.spell
    # shows the same sentence with the flag, and rewrites no text that merely looks alike.
    from features.readers import RecordingError, read_recording
    from pipelines.cli import spell

    path = tmp_path / "x.csv"
    path.write_text("a,b\n1,2\n3,4\n")
    with pytest.raises(RecordingError) as err:
        read_recording(path)
    assert err.value.argument == "fs"
    assert str(err.value) == f"{path}: no time base in the file and no fs= given"
    assert spell(err.value) == f"{path}: no time base in the file and no --fs given"
    with pytest.raises(RecordingError) as err:
        read_recording(path, fs=100.0, max_samples=3)
    assert err.value.argument == "max_samples"
    assert "more than the limit 3 (--max-samples): refusing" in spell(err.value)
    assert spell(ValueError("a column named fs= (max_samples=)")) == (
        "a column named fs= (max_samples=)"
    )
