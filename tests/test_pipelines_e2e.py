"""End to end on small data: generate -> train (every kind) -> evaluate -> score every format.

The dataset is tiny (4 units x 1 operating point x 4 grades x 2 recordings, 0.5 s at 5 kHz,
shaft orders up to 98) so that the whole chain runs in CI; the numbers it produces say
nothing about accuracy (see the benchmarks and the demo for that), only that the
commands work together, agree across file formats and fail cleanly on bad input.
"""

import gzip
import io
import json
import math
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from helpers import cli, tiny_config

from features.readers import FORMATS, write_recording
from pipelines import evaluate, generate, score, train

REALDATA = Path(__file__).resolve().parents[2] / "shared" / "realdata"
CHANNELS = ["P1_x", "P2_x", "P3_x", "P4_y", "P5_y", "P6_y", "P7_z"]

#: The tiny design (tests/helpers.py) with 4 units, 2 recordings per grade of 0.5 s, and
#: a noisy copy of each recording at 30 dB.
TINY = {
    "recordings_per_grade": 2,
    "duration": 0.5,
    "units": {"count": 4},
    "noise": {"snr_db": [math.inf, 30.0]},
}


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    root = tmp_path_factory.mktemp("e2e")
    cfg = root / "tiny.toml"
    tiny_config(cfg, **TINY)
    gen = ["--config", cfg, "--out", root / "data", "--quiet", "--workers", "1"]
    assert cli(generate, gen) == 0
    models = {}
    for name, kind, target, extra in [
        ("grade", "forest", "grade", []),
        ("limit", "forest", "beyond_limit", []),
        ("severity", "forest", "severity", []),
        ("gbm", "gbm", "grade", ["--variants", "plain"]),
        ("logistic", "logistic", "grade", ["--variants", "plain"]),
        ("cnn", "cnn", "grade", ["--variants", "plain", "--max-epochs", "2"]),
    ]:
        out = root / f"{name}.zip"
        assert (
            cli(
                train,
                [
                    "--data",
                    root / "data",
                    "--model",
                    kind,
                    "--target",
                    target,
                    "--out",
                    out,
                    "--quiet",
                    *extra,
                ],
            )
            == 0
        )
        models[name] = out
    return root, models


def test_every_kind_trains_evaluates_and_writes_its_report(work):
    root, models = work
    for name, path in models.items():
        rep = root / f"report_{name}"
        assert (
            cli(evaluate, ["--model", path, "--data", root / "data", "--out", rep, "--quiet"]) == 0
        )
        metrics = json.loads((rep / "metrics.json").read_text())
        assert "held-out part of the training split" in metrics["which"]
        # the split holds out whole units: 1 of 4 units x 4 grades x 2 recordings
        assert metrics["evaluated_rows"] == 8
        text = (rep / "report.md").read_text()
        assert metrics["dataset"]["identity"] in text
        for fig in metrics["figures"]:
            assert (rep / fig).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        expected = {
            "severity": {"detectability.png", "severity.png"},
            "limit": {"confusion.png", "detectability.png", "reliability.png", "roc.png"},
        }.get(name, {"confusion.png", "detectability.png", "reliability.png"})
        assert set(metrics["figures"]) == expected


def _held_out_rows(root, model):
    meta = json.loads(zipfile.ZipFile(model).read("metadata.json"))
    held = meta["split"]["held_out"]["unit_id"]
    df = pd.read_parquet(root / "data")
    return df[df.unit_id.isin(held)].sort_values("recording_id")


def _write_all_formats(rec: pd.Series, folder: Path) -> list[Path]:
    channels = {c: np.asarray(rec[c], dtype=np.float32).astype(float) for c in CHANNELS}
    paths = []
    for fmt in FORMATS:
        suffix = {
            "csv": "csv",
            "parquet": "parquet",
            "wav": "wav",
            "mat": "mat",
            "npz": "npz",
            "tdms": "tdms",
            "uff": "uff",
        }[fmt]
        paths.append(write_recording(folder / f"rec.{suffix}", channels, fs=float(rec.fs)))
    paths.append(write_recording(folder / "rec.csv.gz", channels, fs=float(rec.fs)))
    paths.append(write_recording(folder / "rec.npz.gz", channels, fs=float(rec.fs)))
    return [Path(p) for p in paths]


def test_the_same_recording_scores_the_same_in_every_format(work, tmp_path, capsys):
    root, models = work
    rows = _held_out_rows(root, models["grade"])
    worn = rows[rows.grade_index == 3].iloc[0]
    paths = _write_all_formats(worn, tmp_path)
    args = [
        "--model",
        models["grade"],
        "--model",
        models["limit"],
        "--model",
        models["severity"],
        "--json",
        *paths,
    ]
    capsys.readouterr()
    assert cli(score, args) == 0
    results = json.loads(capsys.readouterr().out)
    assert [r["file"] for r in results] == [str(p) for p in paths]
    ref = results[0]
    for key in (
        "file",
        "grade",
        "grade_probability",
        "severity",
        "beyond_limit",
        "beyond_limit_probability",
        "ood_score",
        "ood",
        "shaft_hz",
        "feature_variant",
        "warnings",
        "error",
    ):
        assert key in ref
    assert ref["error"] is None and ref["feature_variant"] == "scale_free"
    assert any("scale-free" in w for w in ref["warnings"])
    for r in results[1:]:
        assert r["error"] is None, r
        assert (r["grade"], r["beyond_limit"], r["ood"]) == (
            ref["grade"],
            ref["beyond_limit"],
            ref["ood"],
        )
        # Every format stores the float32 samples exactly except UFF (12 significant digits),
        # so probabilities and the speed estimate agree to far better than 1e-6.
        for key in ("grade_probability", "beyond_limit_probability", "severity", "shaft_hz"):
            if ref[key] is not None:
                assert r[key] == pytest.approx(ref[key], rel=1e-6, abs=1e-9), (r["file"], key)


def test_baseline_recording_selects_the_baseline_features(work, tmp_path, capsys):
    root, models = work
    rows = _held_out_rows(root, models["grade"])
    healthy, worn = rows[rows.grade_index == 0].iloc[0], rows[rows.grade_index == 2].iloc[0]
    (tmp_path / "h").mkdir()
    (tmp_path / "w").mkdir()
    p_h = _write_all_formats(healthy, tmp_path / "h")[0]  # CSV
    p_w = _write_all_formats(worn, tmp_path / "w")[2]  # WAV
    capsys.readouterr()
    assert cli(score, ["--model", models["grade"], "--baseline", p_h, "--csv", p_w]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].split(",")[:3] == ["file", "grade", "grade_probability"]
    row = dict(zip(out[0].split(","), out[1].split(","), strict=False))
    assert row["feature_variant"] == "baseline"


def test_table_output_is_one_line_per_recording(work, tmp_path, capsys):
    root, models = work
    rows = _held_out_rows(root, models["grade"])
    paths = _write_all_formats(rows.iloc[0], tmp_path)[:2]
    capsys.readouterr()
    assert (
        cli(score, ["--model", models["grade"], "--rpm", rows.iloc[0].omega * 30 / np.pi, *paths])
        == 0
    )
    lines = [ln for ln in capsys.readouterr().out.splitlines() if not ln.startswith("    ")]
    assert len(lines) == 1 + len(paths)
    assert "(given)" in lines[1]


# ------------------------------------------------------------- bad input --
def _bad_files(folder: Path, good: Path) -> dict[str, Path]:
    files = {}
    files["missing"] = folder / "absent.csv"
    files["empty"] = folder / "empty.csv"
    files["empty"].write_bytes(b"")
    data = gzip.compress(good.read_bytes())
    files["truncated"] = folder / "cut.csv.gz"
    files["truncated"].write_bytes(data[: len(data) // 2])
    files["garbage"] = folder / "noise.wav"
    files["garbage"].write_bytes(np.random.default_rng(0).bytes(4096))
    files["unknown"] = folder / "rec.xyz"
    files["unknown"].write_bytes(b"\x00\x01\x02 not a recording")
    text = good.read_text().splitlines()
    text[40] = ",".join(["nan"] * len(text[40].split(",")))
    files["nan"] = folder / "nan.csv"
    files["nan"].write_text("\n".join(text) + "\n")
    files["short"] = folder / "short.csv"
    files["short"].write_text("\n".join(text[:200]) + "\n")  # ~0.04 s: under two revolutions
    return files


def test_bad_recordings_fail_one_line_each_and_the_good_ones_are_scored(work, tmp_path, capsys):
    root, models = work
    rows = _held_out_rows(root, models["grade"])
    good = _write_all_formats(rows.iloc[0], tmp_path)[0]
    bad = _bad_files(tmp_path, good)
    capsys.readouterr()
    code = cli(score, ["--model", models["grade"], "--json", good, *bad.values()])
    captured = capsys.readouterr()
    assert code == 2
    results = json.loads(captured.out)
    assert results[0]["error"] is None and results[0]["grade"] is not None
    errors = captured.err.strip().splitlines()
    assert len(errors) == len(bad)
    for (what, path), res, line in zip(bad.items(), results[1:], errors, strict=True):
        assert res["error"], what
        assert str(path) in line and "Traceback" not in line, (what, line)


def test_a_column_that_is_not_in_the_file(work, tmp_path, capsys):
    root, models = work
    good = _write_all_formats(_held_out_rows(root, models["grade"]).iloc[0], tmp_path)[0]
    assert cli(score, ["--model", models["grade"], "--channel", "P1_x=ch9", good]) == 2
    assert "ch9" in capsys.readouterr().err


def test_sampling_rate_that_cannot_resolve_the_model_orders(work, tmp_path, capsys):
    root, models = work
    rec = _held_out_rows(root, models["grade"]).iloc[0]
    slow = {c: np.asarray(rec[c], dtype=float)[::4] for c in CHANNELS}  # 1250 Hz (aliased)
    path = write_recording(tmp_path / "slow.csv", slow, fs=1250.0)
    rpm = rec.omega * 30 / np.pi
    assert cli(score, ["--model", models["grade"], "--rpm", rpm, path]) == 2
    err = capsys.readouterr().err
    assert "slow.csv" in err and err.count("\n") == 1


@pytest.mark.parametrize("damage", ["missing", "tampered", "truncated", "schema"])
def test_bad_model_file_exits_2_with_one_line(work, tmp_path, capsys, damage):
    root, models = work
    good = _write_all_formats(_held_out_rows(root, models["grade"]).iloc[0], tmp_path)[0]
    src = models["grade"].read_bytes()
    model = tmp_path / "model.zip"
    if damage == "tampered":
        with zipfile.ZipFile(models["grade"]) as zin, zipfile.ZipFile(model, "w") as zout:
            for item in zin.infolist():
                data = zin.read(item)
                if item.filename.endswith(".skops"):
                    data = data[:-10] + bytes(b ^ 0xFF for b in data[-10:])
                zout.writestr(item, data)
    elif damage == "truncated":
        model.write_bytes(src[: len(src) // 3])
    elif damage == "schema":
        with zipfile.ZipFile(models["grade"]) as zin, zipfile.ZipFile(model, "w") as zout:
            for item in zin.infolist():
                data = zin.read(item)
                if item.filename == "metadata.json":
                    meta = json.loads(data)
                    meta["schema_version"] = 99
                    data = json.dumps(meta).encode()
                zout.writestr(item, data)
    assert cli(score, ["--model", model, good]) == 2
    err = capsys.readouterr().err
    assert str(model) in err and err.count("\n") == 1


def test_user_errors_from_a_subprocess_have_no_traceback(work, tmp_path):
    root, models = work
    for args in (
        ["pipelines.score", "--model", str(tmp_path / "none.zip"), "x.csv"],
        ["pipelines.train", "--data", str(tmp_path / "nodata"), "--out", "m.zip"],
        [
            "pipelines.evaluate",
            "--model",
            str(models["grade"]),
            "--data",
            str(tmp_path / "nodata"),
            "--out",
            str(tmp_path / "r"),
        ],
    ):
        proc = subprocess.run([sys.executable, "-m", *args], capture_output=True, text=True)
        assert proc.returncode == 2, args
        assert "Traceback" not in proc.stderr and proc.stderr.count("\n") == 1, proc.stderr


# ---------------------------------------------------- real data, other machines --
@pytest.fixture(scope="module")
def three_channel_model(tmp_path_factory):
    root = tmp_path_factory.mktemp("e2e3")
    cfg = root / "tiny3.toml"
    tiny_config(cfg, **TINY, channels=["P1_x", "P4_y", "P7_z"])
    gen = ["--config", cfg, "--out", root / "data", "--quiet", "--workers", "1"]
    assert cli(generate, gen) == 0
    model = root / "grade3.zip"
    assert (
        cli(
            train,
            [
                "--data",
                root / "data",
                "--model",
                "forest",
                "--target",
                "grade",
                "--out",
                model,
                "--quiet",
            ],
        )
        == 0
    )
    return model


@pytest.mark.realdata
@pytest.mark.parametrize(
    "folder, extra",
    [
        (
            "centrifugal_pump_cavitation",
            ["--channel", "P1_x=ch0", "--channel", "P4_y=ch1", "--channel", "P7_z=ch2"],
        ),
        (
            "cwru_bearing_npz",
            [
                "--fs",
                "12000",
                "--units",
                "g",
                "--channel",
                "P1_x=DE",
                "--channel",
                "P4_y=FE",
                "--channel",
                "P7_z=DE_copy",
            ],
        ),
    ],
)
def test_real_recordings_of_other_machines_get_no_confident_grade(
    three_channel_model, tmp_path, capsys, folder, extra
):
    files = sorted((REALDATA / folder).glob("*.gz"))
    if folder == "cwru_bearing_npz":
        # CWRU files have DE and FE (and sometimes BA): give the third channel a column of its
        # own (a copy of DE) so that all three model channels are present; keep the 12 kHz ones.
        prepared = []
        for f in files:
            if "DE12" not in f.name:
                continue
            z = np.load(io.BytesIO(gzip.decompress(f.read_bytes())))
            arrays = {"DE": z["DE"], "FE": z["FE"], "DE_copy": z["DE"]}
            out = tmp_path / f.name.replace(".gz", "")
            np.savez(out, **arrays)
            prepared.append(out)
        files = prepared
    capsys.readouterr()
    code = cli(score, ["--model", three_channel_model, "--json", *extra, *files])
    results = json.loads(capsys.readouterr().out)
    assert code == 0, [r["error"] for r in results]
    assert len(results) == len(files)
    for r in results:
        assert r["grade"] is None and r["ood"] is True, r


# ------------------------------------------------- issue #11: what scoring refuses --
def test_a_dataset_shard_is_scored_row_by_row(work, tmp_path, capsys):
    # A shard used to crash the command ('dict' object has no attribute 'strip', from the
    # schema's units mapping) and lose the results of the files before it.
    root, models = work
    good = _write_all_formats(_held_out_rows(root, models["grade"]).iloc[0], tmp_path)[0]
    shard = sorted((root / "data").glob("part-*.parquet"))[0]
    ids = pd.read_parquet(shard)["recording_id"].tolist()
    capsys.readouterr()
    assert cli(score, ["--model", models["grade"], "--json", good, shard]) == 0
    results = json.loads(capsys.readouterr().out)
    assert [r["file"] for r in results] == [str(good)] + [str(shard)] * len(ids)
    assert [r["recording_id"] for r in results] == [None, *ids]
    assert all(r["error"] is None and r["windows"] == 1 for r in results)


def test_a_recording_without_the_model_channels_fails_the_command(work, tmp_path, capsys):
    root, models = work
    rec = _held_out_rows(root, models["grade"]).iloc[0]
    good = _write_all_formats(rec, tmp_path)[0]
    one = write_recording(
        tmp_path / "one.wav", {"P1_x": np.asarray(rec["P1_x"], float)}, fs=float(rec.fs)
    )
    capsys.readouterr()
    assert cli(score, ["--model", models["grade"], "--json", good, one]) == 2
    out = capsys.readouterr()
    results = json.loads(out.out)
    assert results[0]["error"] is None and results[0]["grade"] is not None
    assert "needs channel(s) P2_x, P3_x, P4_y, P5_y, P6_y, P7_z" in results[1]["error"]
    assert str(one) in out.err and out.err.count("\n") == 1
    # the library names its argument (channel_map=), the command its flag
    assert results[1]["error"].endswith("named like P1_x (--channel POINT_AXIS=COLUMN)")


def test_two_models_for_one_target_are_refused_before_scoring(work, tmp_path, capsys):
    root, models = work
    good = _write_all_formats(_held_out_rows(root, models["grade"]).iloc[0], tmp_path)[0]
    capsys.readouterr()
    assert cli(score, ["--model", models["grade"], "--model", models["gbm"], good]) == 2
    out = capsys.readouterr()
    assert out.out == "" and "are both grade models" in out.err and out.err.count("\n") == 1


def test_score_out_must_not_be_an_input_nor_in_a_missing_folder(work, tmp_path, capsys):
    root, models = work
    good = _write_all_formats(_held_out_rows(root, models["grade"]).iloc[0], tmp_path)[0]
    model = tmp_path / "m.zip"
    model.write_bytes(models["grade"].read_bytes())
    before = {p: p.read_bytes() for p in (good, model)}
    for out in (good, model, tmp_path / "." / good.name):
        capsys.readouterr()
        assert cli(score, ["--model", model, "--out", out, good]) == 2
        err = capsys.readouterr()
        assert err.out == "" and "is one of the inputs" in err.err, out
    assert {p: p.read_bytes() for p in before} == before
    missing = tmp_path / "missing_dir" / "s.txt"
    assert cli(score, ["--model", model, "--out", missing, good]) == 2
    err = capsys.readouterr()
    assert err.out == "" and str(missing) in err.err and "does not exist" in err.err
    assert ".tmp" not in err.err


def test_a_memory_error_or_a_cap_fails_that_file_and_the_others_are_scored(
    work, tmp_path, capsys, monkeypatch
):
    # A MemoryError used to end the command with a traceback and no result at all.
    root, models = work
    good = _write_all_formats(_held_out_rows(root, models["grade"]).iloc[0], tmp_path)[0]
    boom = tmp_path / "boom.csv"
    boom.write_bytes(good.read_bytes())
    import features.readers as readers  # what pipelines.score reads with

    real = readers.read_recordings

    def read(path, **kw):
        if Path(path).name == "boom.csv":
            raise MemoryError
        return real(path, **kw)

    monkeypatch.setattr(readers, "read_recordings", read)
    capsys.readouterr()
    assert cli(score, ["--model", models["grade"], "--json", boom, good]) == 2
    out = capsys.readouterr()
    results = json.loads(out.out)
    assert "not enough memory" in results[0]["error"] and results[1]["error"] is None
    assert out.err.count("\n") == 1 and str(boom) in out.err and "Traceback" not in out.err
    assert cli(score, ["--model", models["grade"], "--json", "--max-samples", "1000", good]) == 2
    res = json.loads(capsys.readouterr().out)[0]
    assert "more than the limit 1,000 (--max-samples)" in res["error"]


@pytest.mark.realdata
def test_on_another_machine_score_reports_the_change_since_commissioning(
    three_channel_model, capsys
):
    # The models are out of distribution on a centrifugal pump; with its healthy run as
    # --baseline the model-free change detector gives the verdict there is.
    pump = REALDATA / "centrifugal_pump_cavitation"
    chans = ["--channel", "P1_x=ch0", "--channel", "P4_y=ch1", "--channel", "P7_z=ch2"]
    files = [pump / "06_2_s1000_healthy.dat.gz", pump / "07_1_s1000_cavitation25.dat.gz"]
    base = ["--baseline", pump / "06_1_s1000_healthy.dat.gz", "--rpm", "1000"]
    capsys.readouterr()
    assert cli(score, ["--model", three_channel_model, *base, *chans, "--json", *files]) == 0
    healthy, cavitating = json.loads(capsys.readouterr().out)
    assert healthy["ood"] and cavitating["ood"] and cavitating["grade"] is None
    assert healthy["changed"] is False and cavitating["changed"] is True
    assert cavitating["change_p_value"] < 1e-10
    assert any("since commissioning (model-free): changed" in w for w in cavitating["warnings"])
