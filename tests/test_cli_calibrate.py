"""pipelines.calibrate, pipelines.score --twin and pipelines.generate --twin, as a user runs them.

Recordings are written as files (CSV, WAV) of one pump unit drawn at the population
tolerance, 10 kHz for 0.5 s, shaft orders up to 196 (see tests/helpers.py).
"""

import csv
import io
import json
import math

import numpy as np
import pytest
from helpers import CH3, OP_A, OP_B, cli, recording, tiny_config, unit_params

import simulate
from features.readers import write_recording
from pipelines import calibrate, generate, score
from simulate.dataset import read_dataset
from simulate.parameters import toleranced_fields

STANDARD_GRAVITY = 9.80665


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    root = tmp_path_factory.mktemp("twin_cli")
    truth = unit_params(11)
    out = {"root": root}
    base = recording(truth, OP_A, 1.0, 0.4, 40.0, seed=1)
    out["base"] = write_recording(root / "healthy.csv", base["channels"], fs=base["fs"])
    worn = recording(truth, OP_B, 2.5, 2.2, 30.0, seed=2)
    out["mild"] = write_recording(root / "mild.csv", worn["channels"], fs=worn["fs"])
    dead = recording(truth, OP_B, 1000.0, 1.0, 30.0, seed=3)
    out["dead"] = write_recording(root / "dead.wav", dead["channels"], fs=dead["fs"])
    three = recording(truth, OP_B, 1.0, 1.0, 30.0, channels=CH3, seed=4)
    out["three"] = write_recording(root / "three.csv", three["channels"], fs=three["fs"])
    rng = np.random.default_rng(0)
    other = simulate.PumpParameters().to_dict()  # another pump: Table 1 changed by 10 %
    for name in toleranced_fields(simulate.PumpParameters()):
        other[name] *= 1 + 0.10 * rng.uniform(-1, 1)
    pump = simulate.consistent_geometry(simulate.PumpParameters.from_dict(other))
    rec = recording(pump, OP_B, 1.0, 1.0, 30.0, seed=5)
    out["other"] = write_recording(root / "other_pump.csv", rec["channels"], fs=rec["fs"])
    noise = {c: rng.standard_normal(5000) for c in base["channels"]}
    out["noise"] = write_recording(root / "noise.csv", noise, fs=10000.0)
    out["twin"] = root / "twin.zip"
    assert cli(calibrate, ["--baseline", out["base"], "--out", out["twin"]]) == 0
    return out


def test_calibrate_prints_what_it_fitted(files, capsys):
    twin = files["root"] / "again.zip"
    assert (
        cli(
            calibrate, ["--baseline", files["base"], "--out", twin, "--rpm", OP_A[0] * 30 / math.pi]
        )
        == 0
    )
    text = capsys.readouterr().out
    assert "chi2/dof per channel: P1_x" in text
    assert "identifiable directions:" in text and "determined by the data" in text
    assert "healthy.csv: 1451.5 rpm (given)" in text
    assert "p1 6." in text and "grades: healthy [1, 2)" in text
    # the model's pump: R^2 near 1 and no discrepancy to carry (the twin reads the change)
    assert "(R^2): P1_x 0.99" in text or "(R^2): P1_x 1.0000" in text
    assert "discrepancy: the calibrated model leaves 0.0% of" in text
    assert twin.is_file()
    assert (
        cli(calibrate, ["--baseline", files["base"], "--out", files["root"] / "j.zip", "--json"])
        == 0
    )
    summary = json.loads(capsys.readouterr().out)
    assert set(summary["chi2"]) == {"P1_x", "P2_x", "P3_x", "P4_y", "P5_y", "P6_y", "P7_z"}
    assert summary["operating_points"][0]["shaft_source"] == "estimated"


def test_score_with_the_twin_alone(files, capsys):
    capsys.readouterr()
    code = cli(score, ["--twin", files["twin"], "--json", files["mild"], files["dead"]])
    assert code == 0
    mild, dead = json.loads(capsys.readouterr().out)
    assert mild["twin_consistent"] is True and mild["feature_variant"] == "twin"
    lo, hi = mild["wear_factor_interval"]
    assert lo <= 2.5 <= hi and abs(math.log(mild["wear_factor"] / 2.5)) < 0.1
    assert mild["grade"] == mild["twin_grade"] == "mild"
    assert mild["severity"] == mild["wear_factor"] and mild["beyond_limit"] is False
    assert dead["wear_factor_interval"][1] == pytest.approx(1e4)
    assert dead["beyond_limit"] is True and dead["twin_beyond_limit_probability"] > 0.99
    for key in ("twin_chi2", "twin_grade_probability", "shaft_hz"):
        assert isinstance(mild[key], float)
    # the table and the CSV carry the twin's columns too
    assert cli(score, ["--twin", files["twin"], files["mild"]]) == 0
    text = capsys.readouterr().out
    assert "twin (pipelines.calibrate):" in text and "wear factor [90% interval]" in text
    assert cli(score, ["--twin", files["twin"], "--csv", files["mild"]]) == 0
    rows = list(csv.DictReader(io.StringIO(capsys.readouterr().out)))
    assert rows[0]["twin_grade"] == "mild" and rows[0]["twin_consistent"] == "True"


def test_a_recording_the_twin_cannot_explain_gets_no_verdict(files, capsys):
    capsys.readouterr()
    assert cli(score, ["--twin", files["twin"], "--json", files["other"]]) == 0
    (res,) = json.loads(capsys.readouterr().out)
    assert res["twin_consistent"] is False and res["twin_chi2"] > 3
    assert res["ood"] is True
    for key in (
        "wear_factor",
        "wear_factor_interval",
        "twin_grade",
        "grade",
        "severity",
        "beyond_limit",
        "twin_beyond_limit_probability",
    ):
        assert res[key] is None, key
    assert any("no wear verdict" in w for w in res["warnings"])


def test_score_with_the_twin_reports_bad_files_and_keeps_going(files, capsys):
    capsys.readouterr()
    code = cli(
        score, ["--twin", files["twin"], "--json", files["three"], files["noise"], files["mild"]]
    )
    assert code == 2  # two of three failed, each named
    three, noise, mild = json.loads(capsys.readouterr().out)
    assert "fewer channels than the twin: missing P2_x" in three["error"]
    assert "no shaft-synchronous content" in noise["error"]
    assert mild["error"] is None and mild["twin_consistent"] is True
    err = capsys.readouterr().err
    assert "Traceback" not in err
    # a file that is not a twin, and no model at all, are one-line errors
    assert cli(score, ["--twin", files["mild"], files["mild"]]) == 2
    assert "not a pumpwear twin file" in capsys.readouterr().err
    assert cli(score, [files["mild"]]) == 2
    assert "give at least one --model or a --twin" in capsys.readouterr().err


def test_calibrate_user_errors_write_nothing(files, capsys):
    root = files["root"]
    for args, msg in [
        (["--baseline", root / "absent.csv"], "absent.csv"),
        (["--baseline", files["noise"]], "no shaft-synchronous content"),
        (["--baseline", files["base"], "--tolerance", "0.9"], "--tolerance"),
        (["--baseline", files["base"], "--channel", "P1_x"], "expected POINT_AXIS=COLUMN"),
        (["--baseline", files["base"], "--pump", root / "nopump.toml"], "nopump.toml"),
    ]:
        out = root / "never.zip"
        assert cli(calibrate, [*args, "--out", out]) == 2, msg
        err = capsys.readouterr().err
        assert msg in err and "Traceback" not in err
        assert not out.exists()


def test_calibrate_maps_columns_and_units(files, capsys):
    """A 3-channel file in g with other column names, as an accelerometer export gives it."""
    truth = unit_params(11)
    rec = recording(truth, OP_A, 1.0, 0.9, 30.0, channels=CH3, seed=6)
    cols = {f"ch{i}": rec["channels"][c] / STANDARD_GRAVITY for i, c in enumerate(CH3)}
    base = write_recording(files["root"] / "export.csv", cols, fs=rec["fs"])
    later = recording(truth, OP_B, 3.0, 0.1, 30.0, channels=CH3, seed=7)
    cols = {f"ch{i}": later["channels"][c] / STANDARD_GRAVITY for i, c in enumerate(CH3)}
    later_file = write_recording(files["root"] / "later.csv", cols, fs=later["fs"])
    mapping = [
        "--channel",
        "P1_x=ch0",
        "--channel",
        "P4_y=ch1",
        "--channel",
        "P7_z=ch2",
        "--units",
        "g",
    ]
    twin = files["root"] / "three.zip"
    assert cli(calibrate, ["--baseline", base, *mapping, "--out", twin]) == 0
    capsys.readouterr()
    assert cli(score, ["--twin", twin, "--json", *mapping, later_file]) == 0
    (res,) = json.loads(capsys.readouterr().out)
    assert (
        res["twin_consistent"]
        and res["wear_factor_interval"][0] <= 3.0 <= res["wear_factor_interval"][1]
    )


def test_generate_around_the_twin(files, capsys, tmp_path):
    cfg = tmp_path / "tiny.toml"
    tiny_config(cfg, duration=0.25)
    out = tmp_path / "data"
    assert (
        cli(
            generate,
            ["--config", cfg, "--twin", files["twin"], "--out", out, "--quiet", "--workers", "1"],
        )
        == 0
    )
    table, manifest = read_dataset(out)
    from models.twin import load_twin

    twin = load_twin(files["twin"])
    assert manifest["channels"] == list(twin.channels)
    assert [g["name"] for g in manifest["grades"]] == [g.name for g in twin.grades]
    post = manifest["config"]["units"]["posterior"]
    assert post["names"] == list(twin.free)
    for u in manifest["units"]:
        logs = np.log(np.abs([u["params"][n] for n in twin.free]))
        # every unit is a draw of this pump: within 6 posterior SDs of the twin, while a
        # draw from the 2 % tolerance would be up to 1.7 prior SDs off in every field
        sd = np.sqrt(np.diag(twin.covariance)[: len(twin.free)])
        assert np.all(np.abs(logs - twin.mean) < 6 * sd + 1e-12)
    assert len(table) == 2 * (1 + 4)
    assert cli(generate, ["--twin", files["mild"], "--out", tmp_path / "x", "--quiet"]) == 2
    assert "not a pumpwear twin file" in capsys.readouterr().err


@pytest.mark.realdata
def test_calibrating_on_a_real_recording_of_another_machine_is_refused_in_one_line(
    tmp_path, capsys
):
    """A centrifugal pump (healthy run, 1000 rpm set point) and the CWRU bearing rig's normal
    recording (1797 rpm given) are not axial piston pumps: nothing at seven times the shaft
    speed explains them, so no twin is written (exit 2, one line naming the file)."""
    from conftest import REALDATA

    pump = REALDATA / "centrifugal_pump_cavitation" / "06_1_s1000_healthy.dat.gz"
    rig = REALDATA / "cwru_bearing_npz" / "1797_Normal.npz.gz"
    cases = [
        [pump, "--channel", "P1_x=ch0", "--channel", "P4_y=ch1", "--channel", "P7_z=ch2"],
        [rig, "--channel", "P1_x=DE", "--channel", "P4_y=FE", "--units", "g", "--fs", 48000,
         "--rpm", 1797],
    ]  # fmt: skip
    for i, (path, *options) in enumerate(cases):
        out = tmp_path / f"twin{i}.zip"
        assert cli(calibrate, ["--baseline", path, *options, "--out", out]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and path.name in err[0] and "no shaft-synchronous content" in err[0]
        assert not out.exists()
