"""pipelines.generate / simulate.dataset: determinism, resume, readers, config, bad input."""

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.dataset as pads
import pyarrow.parquet as pq
import pytest
from helpers import cli as command

from pipelines import generate as cli
from simulate import PumpParameters, steady_state
from simulate.dataset import generate, load_config, make_plan, read_manifest
from simulate.limit import limit_factor
from simulate.parameters import geometry_residual
from simulate.sweep import resonance_margin

TINY = """
recordings_per_grade = 1
fs = 5000.0
duration = 0.2
harmonics = 98
shard_size = 2
[units]
count = 2
[operating_points]
count = 2
[noise]
snr_db = [inf, 20.0]
"""


@pytest.fixture
def tiny_config(tmp_path):
    path = tmp_path / "tiny.toml"
    path.write_text(TINY)
    return path


def _files(out: Path) -> dict[str, str]:
    m = read_manifest(out)
    return {f["name"]: f["sha256"] for f in m["files"]}


def test_serial_and_parallel_runs_are_bit_identical(tiny_config, tmp_path):
    cfg = load_config(tiny_config)
    a = generate(cfg, tmp_path / "serial", workers=1)
    b = generate(cfg, tmp_path / "parallel", workers=2)
    assert a["rows"] == 20 and len(a["files"]) == 12  # 4 x (1 baseline + 4 grades), 2 per shard
    assert _files(tmp_path / "serial") == _files(tmp_path / "parallel")
    assert a["identity"] == b["identity"]


def test_dask_local_cluster_gives_the_same_files(tiny_config, tmp_path):
    distributed = pytest.importorskip("distributed")
    cfg = load_config(tiny_config)
    ref = generate(cfg, tmp_path / "ref", workers=1)
    with distributed.LocalCluster(
        n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None
    ) as cluster:
        with distributed.Client(cluster) as client:
            out = generate(cfg, tmp_path / "dask", dask=client)
    assert out["identity"] == ref["identity"]


def test_interrupted_run_resumes_to_the_same_dataset(tiny_config, tmp_path):
    cfg = load_config(tiny_config)
    ref = generate(cfg, tmp_path / "ref", workers=1)
    calls = []

    def die(shard, rows):
        calls.append(shard.name)
        if len(calls) == 3:
            raise KeyboardInterrupt  # as if killed after three shards were written

    with pytest.raises(KeyboardInterrupt):
        generate(cfg, tmp_path / "run", workers=1, on_shard=die)
    assert read_manifest(tmp_path / "run")["status"] == "incomplete"
    assert len(list((tmp_path / "run").glob("part-*.parquet"))) == 3
    resumed = []
    out = generate(cfg, tmp_path / "run", workers=1, on_shard=lambda s, r: resumed.append(s.name))
    assert out["identity"] == ref["identity"]
    assert _files(tmp_path / "run") == _files(tmp_path / "ref")


def test_killed_process_resumes_to_the_same_dataset(tmp_path):
    """SIGKILL a real `python -m pipelines.generate` midway, rerun, compare with a clean run."""
    cfg_path = tmp_path / "slow.toml"
    cfg_path.write_text(
        TINY.replace("shard_size = 2", "shard_size = 1").replace("duration = 0.2", "duration = 2.0")
    )
    out = tmp_path / "killed"
    cmd = [
        sys.executable,
        "-m",
        "pipelines.generate",
        "--config",
        str(cfg_path),
        "--out",
        str(out),
        "--workers",
        "1",
        "--quiet",
    ]
    proc = subprocess.Popen(cmd)
    deadline = time.time() + 120
    while time.time() < deadline and len(list(out.glob("part-*.parquet"))) < 2:
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    n_done = len(list(out.glob("part-*.parquet")))
    assert 2 <= n_done < 20, "the run must be killed midway for this test to mean anything"
    assert subprocess.run(cmd).returncode == 0
    ref = tmp_path / "ref"
    assert subprocess.run(cmd[:6] + [str(ref), "--workers", "1", "--quiet"]).returncode == 0
    assert _files(out) == _files(ref)
    assert not list(out.glob(".*.tmp"))


def test_readers_need_no_custom_code_and_schema_carries_units(tiny_config, tmp_path):
    out = tmp_path / "ds"
    generate(load_config(tiny_config), out, workers=1)
    df = pd.read_parquet(out)
    assert len(df) == 20
    for col in (
        "recording_id",
        "unit_id",
        "operating_point",
        "role",
        "grade",
        "grade_index",
        "beyond_limit",
        "wear_factor",
        "C_Sw",
        "K_Sw",
        "omega",
        "p1",
        "dp",
        "course",
        "snr_db",
        "fs",
        "seed",
        "start_angle",
        "resonance_margin",
    ):
        assert col in df.columns, col
    for ch in ("P1_x", "P2_x", "P3_x", "P4_y", "P5_y", "P6_y", "P7_z"):
        assert df[ch].iloc[0].dtype == np.float32 and df[ch].iloc[0].size == 1000
    assert df.recording_id.is_unique
    dset = pads.dataset(out)
    assert dset.count_rows() == 20
    assert dset.schema.field("P7_z").metadata[b"unit"] == b"m/s^2"
    assert dset.schema.field("omega").metadata[b"unit"] == b"rad/s"
    meta = json.loads(dset.schema.metadata[b"pumpwear"])
    assert meta["schema_version"] == 2 and meta["units"]["K_Sw"] == "N/m"
    assert np.isinf(df.snr_db).any() and (df.snr_db == 20.0).any()


def test_each_row_is_reproducible_from_its_stored_parameters(tiny_config, tmp_path):
    """Every parameter that made a recording is in its row: steady_state rebuilds it."""
    out = tmp_path / "ds"
    generate(load_config(tiny_config), out, workers=1)
    df = pd.read_parquet(out)
    fields = PumpParameters().to_dict()
    for _, row in df.iterrows():
        params = PumpParameters.from_dict({k: row[k] for k in fields})
        r = steady_state(
            params,
            row.fs,
            row.duration,
            course=row.course,
            harmonics=98,
            t0=row.start_angle / row.omega,
        )
        for ch in ("P1_x", "P4_y", "P7_z"):
            clean = r.channel(ch[:2], ch[-1])
            rec = row[ch].astype(float)
            if np.isinf(row.snr_db):
                # float32 storage: relative round-off 6e-8 of the signal's peak.
                np.testing.assert_allclose(rec, clean, atol=1e-6 * np.abs(clean).max())
            else:
                noise = rec - clean
                # SNR definition: noise RMS = clean RMS 10^(-SNR/20). The RMS estimate of 1000
                # white samples has relative standard deviation 1/sqrt(2000) = 2.2 %: allow 4 sigma.
                assert row[f"{ch}_noise_rms"] == pytest.approx(
                    row[f"{ch}_clean_rms"] * 10 ** (-row.snr_db / 20), rel=1e-12
                )
                assert np.sqrt(np.mean(noise**2)) == pytest.approx(row[f"{ch}_noise_rms"], rel=0.09)
            # clean_rms is the exact RMS of the periodic signal (sampled RMS of 0.2 s: ~1 %).
            assert np.sqrt(np.mean(clean**2)) == pytest.approx(row[f"{ch}_clean_rms"], rel=0.03)


def test_labels_follow_the_measured_limit(tiny_config, tmp_path):
    out = tmp_path / "ds"
    m = generate(load_config(tiny_config), out, workers=1)
    lim = limit_factor(PumpParameters()).factor
    assert m["limit_factor"] == lim == 8.0
    edges = [g["low"] for g in m["grades"]] + [m["grades"][-1]["high"]]
    np.testing.assert_allclose(edges, [1, 2, 4, 8, 1e4])
    df = pd.read_parquet(out)
    for g, grade in enumerate(m["grades"]):
        sel = df[df.grade_index == g]
        assert (sel.grade == grade["name"]).all()
        assert sel.wear_factor.between(grade["low"], grade["high"]).all()
    np.testing.assert_array_equal(df.beyond_limit, df.wear_factor >= lim)
    np.testing.assert_allclose(
        df.C_Sw / df.wear_factor,
        df.groupby("unit_id").C_Sw.transform(
            lambda s: s.iloc[0] / df.loc[s.index[0], "wear_factor"]
        ),
    )


def test_default_config_units_are_consistent_and_away_from_resonance():
    cfg = load_config()
    plan = make_plan(cfg)
    # 24 units x 3 operating points x (1 baseline + 4 grades x 4 recordings)
    assert len(plan.units) == 24 and plan.n_recordings == 24 * 3 * 17
    for u in plan.units:
        assert geometry_residual(u.params) < 1e-15
        assert len(u.light_modes_hz) == 5
    for op in plan.operating_points:
        unit = plan.units[op.unit_id]
        margin = resonance_margin(op.omega, unit.params.n, cfg.harmonics, unit.light_modes_hz)
        assert margin >= 0.02
        assert 150.0 <= op.omega <= 160.0


def test_print_config_round_trip_reproduces_the_dataset(tiny_config, tmp_path, capsys):
    assert cli.main(["--config", str(tiny_config), "--print-config", "--seed", "99"]) == 0
    printed = tmp_path / "printed.toml"
    printed.write_text(capsys.readouterr().out)
    a = generate(load_config(tiny_config).with_overrides(seed=99), tmp_path / "a", workers=1)
    b = generate(load_config(printed), tmp_path / "b", workers=1)
    assert a["identity"] == b["identity"]


def test_existing_different_dataset_is_not_overwritten(tiny_config, tmp_path, capsys):
    out = tmp_path / "ds"
    assert (
        cli.main(["--config", str(tiny_config), "--out", str(out), "--quiet", "--workers", "1"])
        == 0
    )
    before = _files(out)
    args = [
        "--config",
        str(tiny_config),
        "--out",
        str(out),
        "--quiet",
        "--workers",
        "1",
        "--seed",
        "5",
    ]
    code = cli_run(args)
    assert code == 2
    assert "different dataset" in capsys.readouterr().err
    assert _files(out) == before
    assert cli_run(args + ["--overwrite"]) == 0
    assert _files(out) != before


def cli_run(args):
    return command(cli, args)


BAD = [
    ("color = 3\n", "unknown config key 'color'"),
    ("fs = -1.0\n", "'fs' must be > 0"),
    ("fs = 4000.0\n", "twice the highest harmonic"),
    ("[wear]\ngrades = []\n", "wear.grades"),
    (
        "[[wear.grades]]\nname='a'\nlow=1.0\nhigh=4.0\n[[wear.grades]]\nname='b'\nlow=3.0\nhigh=9.0\n",
        "overlaps",
    ),
    # one rule with the twin (simulate.dataset.grades): contiguous, no gap either
    (
        "[[wear.grades]]\nname='a'\nlow=1.0\nhigh=2.0\n[[wear.grades]]\nname='b'\nlow=3.0\nhigh=9.0\n",
        "leaves a gap",
    ),
    ("[[wear.grades]]\nname='a'\nlow=5.0\nhigh=2.0\n", "inverted"),
    ("[pump]\nK_V = -1.0\n", "K_V"),
    ("[pump]\nC_Hz_typo = 1.0\n", "C_Hz_typo"),
    # inside the band of the 790 Hz mode at piston order 28 (a range that merely crosses
    # a band is drawn around it, issue #18)
    ("[operating_points]\nomega = [176.5, 178.0]\n", "lightly damped mode"),
    ("[noise]\nsnr_db = ['loud']\n", "noise.snr_db"),
    ("channels = ['P9_x']\n", "unknown point"),
]


@pytest.mark.parametrize("text, message", BAD)
def test_bad_config_exits_2_naming_the_key_and_writes_nothing(tmp_path, capsys, text, message):
    cfg = tmp_path / "bad.toml"
    cfg.write_text(text)  # validation happens before any simulation, on top of the defaults
    out = tmp_path / "out"
    assert cli_run(["--config", str(cfg), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err and err.count("\n") == 1
    assert not out.exists()


def test_unwritable_output_exits_2(tiny_config, tmp_path, capsys):
    if os.geteuid() == 0:
        blocker = tmp_path / "file"
        blocker.write_text("not a directory")
        out = blocker / "sub"  # a path below a regular file cannot be created, even by root
    else:
        ro = tmp_path / "ro"
        ro.mkdir(mode=0o500)
        out = ro / "sub"
    assert cli_run(["--config", str(tiny_config), "--out", str(out), "--quiet"]) == 2
    assert "error" in capsys.readouterr().err


def test_bad_command_line_values_exit_2(capsys):
    assert cli_run(["--recordings-per-grade", "0"]) == 2
    assert cli_run(["--workers", "-3"]) == 2
    assert "must be" in capsys.readouterr().err


def test_subprocess_error_has_no_traceback(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "pipelines.generate", "--config", str(tmp_path / "missing.toml")],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 2
    assert "missing.toml" in proc.stderr and "Traceback" not in proc.stderr


def test_manifest_records_everything_needed(tiny_config, tmp_path):
    out = tmp_path / "ds"
    m = generate(load_config(tiny_config), out, workers=1)
    assert m["status"] == "complete" and m["rows"] == 20 and m["seed"] == 20261213
    assert m["schema_version"] == 2 and "package_version" in m
    assert math.isinf(load_config(tiny_config).noise.snr_db[0])
    assert m["config"]["noise"]["snr_db"][0] == "inf"  # strict JSON
    json.loads((out / "_manifest.json").read_text())  # strict JSON parses
    for f in m["files"]:
        assert pq.read_metadata(out / f["name"]).num_rows == f["rows"]


def test_baseline_rows_are_the_units_as_commissioned(tiny_config, tmp_path):
    """baseline_recordings per (unit, operating point): wear factor exactly 1, role column."""
    cfg = load_config(tiny_config).with_overrides(baseline_recordings=2)
    m = generate(cfg, tmp_path / "ds", workers=1)
    df = pd.read_parquet(tmp_path / "ds")
    assert m["roles"] == {"baseline": 8, "test": 16} and len(df) == 24
    base = df[df.role == "baseline"]
    test = df[df.role == "test"]
    assert set(df.role) == {"baseline", "test"}
    assert len(base) == 8 and base.groupby(["unit_id", "operating_point"]).size().eq(2).all()
    assert (base.wear_factor == 1.0).all() and not base.beyond_limit.any()
    assert (base.grade_index == 0).all() and base.recording_id.str.contains("-base-").all()
    # The unit as built: the swash-plate coefficients are the unit's own drawn values.
    units = {u["unit_id"]: u["params"] for u in m["units"]}
    for _, row in base.iterrows():
        assert row.C_Sw == units[row.unit_id]["C_Sw"] and row.K_Sw == units[row.unit_id]["K_Sw"]
    # Each baseline has its own seeds: the two of one operating point differ.
    for _, grp in base.groupby(["unit_id", "operating_point"]):
        assert grp.start_angle.nunique() == 2
    # The graded recordings do not depend on how many baselines there are (own streams).
    ref = generate(
        load_config(tiny_config).with_overrides(baseline_recordings=0), tmp_path / "none", workers=1
    )
    assert ref["roles"] == {"baseline": 0, "test": 16}
    none = pd.read_parquet(tmp_path / "none").set_index("recording_id").sort_index()
    test = test.set_index("recording_id").sort_index()
    assert (none.role == "test").all()
    np.testing.assert_array_equal(none.wear_factor, test.wear_factor)
    np.testing.assert_array_equal(np.stack(none.P7_z), np.stack(test.P7_z))


def test_baseline_rows_are_identical_serial_parallel_and_resumed(tiny_config, tmp_path):
    cfg = load_config(tiny_config).with_overrides(baseline_recordings=1)
    a = generate(cfg, tmp_path / "a", workers=1)
    b = generate(cfg, tmp_path / "b", workers=2)
    assert a["identity"] == b["identity"]
    (tmp_path / "b" / a["files"][0]["name"]).unlink()  # resume rebuilds it bit for bit
    c = generate(cfg, tmp_path / "b", workers=1)
    assert c["identity"] == a["identity"]


def test_read_dataset_is_the_one_rule_for_every_command(tiny_config, tmp_path):
    from simulate.dataset import read_dataset, split_roles

    out = tmp_path / "ds"
    generate(load_config(tiny_config), out, workers=1)
    table, manifest = read_dataset(out)
    assert list(table.recording_id) == sorted(table.recording_id)
    test, base = split_roles(table)
    assert len(test) == 16 and len(base) == 4
    (out / "my_results.parquet").write_bytes(b"not part of the dataset")
    assert len(read_dataset(out)[0]) == 20  # only the files the manifest names are read
    victim = out / manifest["files"][0]["name"]
    victim.unlink()
    with pytest.raises(ValueError, match="missing"):
        read_dataset(out)
    m = json.loads((out / "_manifest.json").read_text())
    m["status"] = "incomplete"
    (out / "_manifest.json").write_text(json.dumps(m))
    with pytest.raises(ValueError, match="incomplete"):
        read_dataset(out)


def test_the_generator_and_the_twin_judge_grades_by_one_rule():
    from models.twin.twin import resolve_twin_grades
    from simulate.dataset.grades import Grade, validate_grades

    good = [("a", 1.0, 2.0), ("b", 2.0, 8.0)]
    assert (
        validate_grades(good)
        == resolve_twin_grades(good)
        == (
            Grade("a", 1.0, 2.0),
            Grade("b", 2.0, 8.0),
        )
    )
    bad = {
        "leaves a gap": [("a", 1.0, 2.0), ("b", 3.0, 8.0)],
        "overlaps it": [("a", 1.0, 4.0), ("b", 3.0, 8.0)],
        "inverted": [("a", 5.0, 2.0)],
        "outside the wear factors": [("a", 0.5, 2.0)],
        "used twice": [("a", 1.0, 2.0), ("a", 2.0, 8.0)],
        "at least one": [],
    }
    for why, grades in bad.items():
        for check in (validate_grades, resolve_twin_grades):
            with pytest.raises(ValueError, match=why):
                check(grades)


def test_config_tables_are_typed_frozen_sections():
    import dataclasses

    cfg = load_config()
    assert cfg.noise.adc_bits == 0 and math.isinf(cfg.noise.snr_db[0])
    assert cfg.operating_points.omega == (150.0, 160.0) and cfg.units.count == 24
    assert cfg.wear.grades is None and cfg.wear.element == "swash_plate"  # "auto"
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.noise.adc_bits = 12


def test_noise_drawn_into_a_shared_buffer_gives_the_same_numbers(tmp_path):
    # A shard draws every recording's noise into one buffer and adds (and quantises) it in
    # the signals' channel-major layout: the numbers are those of the recorded formula, a
    # fresh (N, C) float32 draw added to x (N, C), then round(x / step) * step clipped.
    from simulate.dataset.synth import Draw, measure_into

    path = tmp_path / "adc.toml"
    path.write_text(TINY)
    cfg = load_config(path)
    C, R, N = 3, 2, 1001
    clean = np.random.default_rng(0).standard_normal((C, R, N)).astype(np.float32) * 0.3
    clean_rms = np.array([0.3, 0.2, 0.1])
    for snr in (math.inf, 20.0):
        draw = Draw(1.0, "real", 0.0, snr, ())
        for bits, fsc in ((0, 1.0), (8, 0.3)):
            noise_cfg = {**cfg.raw["noise"], "adc_bits": bits, "adc_full_scale": fsc}
            cfg_b = cfg.with_overrides(noise=noise_cfg)
            shared = clean.copy()
            buffer = np.empty((N, C), dtype=np.float32)
            for i in range(R):
                x = np.ascontiguousarray(clean[:, i, :].T)  # the formula, on its own (N, C)
                if math.isfinite(snr):
                    noise = np.random.default_rng(i).standard_normal((N, C), dtype=np.float32)
                    x += noise * (clean_rms * 10.0 ** (-snr / 20.0)).astype(np.float32)
                if bits:
                    step = 2.0 * fsc / 2.0**bits
                    x[...] = np.clip(np.round(x / step) * step, -fsc, fsc - step)
                rng = np.random.default_rng(i)
                measure_into(shared[:, i, :].T, clean_rms, draw, cfg_b, rng, buffer=buffer)
                assert np.array_equal(shared[:, i, :].T.view(np.uint32), x.view(np.uint32))
            assert bits == 0 or np.unique(shared).size <= 2**bits
    with pytest.raises(ValueError, match="buffer must be float32"):
        wrong = np.empty((N, C + 1), dtype=np.float32)
        draw = Draw(1.0, "real", 0.0, 20.0, ())
        measure_into(clean[:, 0, :].T, clean_rms, draw, cfg, np.random.default_rng(0), buffer=wrong)
