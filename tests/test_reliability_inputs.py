"""Inputs a new user would give, and how the commands take them: issue #18, items 1-2, 7-12.

Each test failed before its fix; the comment in it says what happened then. Recordings
are short (0.2-1 s) and datasets tiny, so that the module runs in seconds.
"""

from __future__ import annotations

import gzip
import math
import tracemalloc
from pathlib import Path

import numpy as np
import pytest
from helpers import tiny_config

import simulate
from features import estimate_shaft_hz, synchronous_fit


# --------------------------------------------- 7. memory bounded whatever the length --
def _long(n: int, fs: float) -> np.ndarray:
    """``n`` samples of the model's P1_x at ``fs`` [Hz] (one second tiled) with noise."""
    r = simulate.steady_state(simulate.PumpParameters(), fs, 1.0, harmonics=98)
    one = r.channel("P1", "x")
    x = np.tile(one, n // one.size + 1)[:n]
    return x + 0.01 * np.std(one) * np.random.default_rng(0).standard_normal(n)


def _peak(fn) -> float:
    """Peak of the memory NumPy and Python allocate while ``fn()`` runs [B]."""
    tracemalloc.start()
    try:
        fn()
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def test_speed_estimate_and_synchronous_fit_need_no_more_memory_for_a_longer_recording(
    monkeypatch,
):
    # A ten-minute recording took 7.4 GB in calibrate and score --twin (the comb's grid
    # and spectra, and the chirp-z plan, grew with the length: 182 times the recording
    # for the estimate, 12 times for the fit). The limits are lowered here so that a
    # "long" recording is 0.5 M samples; raising=False: they did not exist before.
    import features._orderfit as orderfit
    import features.speed_estimate as speed_estimate

    monkeypatch.setattr(orderfit, "BLOCK", 1 << 14, raising=False)
    monkeypatch.setattr(speed_estimate, "COMB_MAX_SAMPLES", 1 << 14, raising=False)
    fs = 5000.0
    x_short, x_long = _long(1 << 17, fs), _long(1 << 19, fs)
    estimate_shaft_hz(x_short[:10000], fs)  # imports and caches outside the measurement
    synchronous_fit(x_short[:10000], fs, 25.0, 98)
    peaks = {}
    for name, x in (("short", x_short), ("long", x_long)):
        peaks[name, "estimate"] = _peak(lambda x=x: estimate_shaft_hz(x, fs))
        peaks[name, "fit"] = _peak(lambda x=x: synchronous_fit(x, fs, 25.0, 98))
    for what in ("estimate", "fit"):
        # four times the samples: the work arrays stay those of a block and an excerpt
        # (the samples' own finiteness mask, 1 byte each, is the only part that grows)
        grown = peaks["long", what] - peaks["short", what]
        assert grown < 0.25 * x_long.nbytes, (what, peaks)


def test_a_blocked_synchronous_fit_recovers_the_orders_as_one_plan_does(monkeypatch):
    import features._orderfit as orderfit

    fs, f, n = 20000.0, 24.98, 200_000
    t = np.arange(n) / fs
    x = (
        np.cos(2 * np.pi * 7 * f * t + 0.3)
        + 0.5 * np.sin(2 * np.pi * 14 * f * t)
        + 2 * np.cos(2 * np.pi * 150 * f * t - 1)
        + 3.0
    )
    one = synchronous_fit(np.stack([x, -x, 2 * x]), fs, f, 196)
    monkeypatch.setattr(orderfit, "BLOCK", 1 << 15)  # 7 blocks, the last one partial
    blocked = synchronous_fit(np.stack([x, -x, 2 * x]), fs, f, 196)
    c = blocked.coefficients
    # noiseless orders are recovered to round-off: 1e-10 of the largest amplitude (the
    # one plan of 2e5 samples reaches 1e-10, blocks of 3e4 do better, 4e-12)
    np.testing.assert_allclose(c, one.coefficients, atol=2e-10 * 6)
    assert abs(c[0, 7] - np.exp(0.3j)) < 1e-10 and abs(c[2, 150] - 4 * np.exp(-1j)) < 1e-10
    assert abs(c[1, 0] + 3.0) < 1e-12
    noisy = x + 0.1 * np.random.default_rng(1).standard_normal(n)
    rms = synchronous_fit(noisy, fs, f, 196).noise_rms
    monkeypatch.setattr(orderfit, "BLOCK", 1 << 20)  # back to one plan
    # the residual energy (2e3) is a difference of two sums of ~5e5, and the one plan's
    # sums are good to ~1e-10 (above): its RMS agrees to ~1e-8, 1e-7 is the bound
    np.testing.assert_allclose(rms, synchronous_fit(noisy, fs, f, 196).noise_rms, rtol=1e-7)


def test_a_gzip_bomb_is_refused_while_its_head_is_read(tmp_path, monkeypatch):
    # A 1 MB text bomb (1 GB of "0.0,0.0") was refused only after 53 s and 1.5 GB: the
    # ratio was checked against the whole file past 64 MiB, the text parsed up to there.
    # This one: 100 MB of text in 0.1 MB of gzip, whose trailer declares the 100 MB.
    import features.readers.source as source
    from features.readers import RecordingError, read_recording

    bomb = tmp_path / "bomb.csv.gz"
    with gzip.open(bomb, "wb", compresslevel=6) as fh:
        fh.write(b"time,P1_x\n")
        block = b"0.0,0.0\n" * (1 << 17)
        for _ in range(100):
            fh.write(block)
    inflated = []
    readinto = source._Capped.readinto

    def counted(self, buffer):
        n = readinto(self, buffer)
        inflated.append(n)
        return n

    monkeypatch.setattr(source._Capped, "readinto", counted)
    with pytest.raises(RecordingError, match="expands more than 200 times"):
        read_recording(bomb)
    assert sum(inflated) <= 1 << 20  # no more than the head (1 MiB) was ever inflated


# ------------------------------------------------------- 9. inputs that should work --
def _table_text(header: str, rows: np.ndarray, extra: str = "") -> str:
    return header + "\n" + extra + "\n".join(",".join(f"{v:.9g}" for v in r) for r in rows) + "\n"


def test_a_csv_with_a_units_row_and_channel_names_in_any_case_with_units_reads_right(tmp_path):
    # A units row under the header was read as the header (columns "s", "m/s^2", ...);
    # columns p1_X, P1_X or "P1_x [m/s^2]" were not the channel P1_x (a model said the
    # recording lacks it), and "[g]" in a name was not applied.
    from features.readers import read_recording

    fs, n = 10000.0, 2000
    t = np.arange(n) / fs
    a = np.sin(2 * np.pi * 175 * t)
    rows = np.column_stack([t * 1e3, a, a / 9.80665, a])
    (tmp_path / "units.csv").write_text(
        _table_text("time,P1_x,P4_y,P7_z", rows, "ms,m/s^2,g,m/s^2\n")
    )
    (tmp_path / "names.csv").write_text(_table_text("time [ms],p1_X,P4_Y [g],P7_z(m/s^2)", rows))
    for name in ("units.csv", "names.csv"):
        rec = read_recording(tmp_path / name)
        assert rec.names == ("P1_x", "P4_y", "P7_z") and rec.fs == fs, (name, rec.names)
        for c in rec.names:  # 9 significant digits printed: 1e-8 relative
            np.testing.assert_allclose(rec.channels[c], a, atol=1e-8, err_msg=name)
        assert rec.units == "g,m/s2" and rec.warnings == ()
    # --channel may still name the column as the file does
    rec = read_recording(tmp_path / "names.csv", channel_map={"P2_x": "P4_Y [g]"})
    assert rec.names == ("P1_x", "P2_x", "P7_z")


def test_an_empty_cell_is_reported_as_a_gap_not_as_a_short_line(tmp_path):
    # A NaN written as empty cells ("0.1,,") read "line 1501 has 1 fields, expected 3".
    from features.readers import RecordingError, read_recording

    t = np.arange(2000) / 10000.0
    rows = np.column_stack([t, np.sin(t), np.cos(t)])
    lines = _table_text("time,P1_x,P4_y", rows).splitlines()
    for trailing in ("", ","):  # also in exports that end every line with a delimiter
        bad = [ln + trailing for ln in lines]
        bad[1500] = f"{t[1499]:.9g},,{trailing}"
        (tmp_path / "gap.csv").write_text("\n".join(bad) + "\n")
        with pytest.raises(
            RecordingError,
            match=r"line 1501 has no value in column\(s\) "
            r"'P1_x', 'P4_y': a gap in the recording",
        ):
            read_recording(tmp_path / "gap.csv")


@pytest.mark.parametrize("shadow", ["features.py", "models.py", "features/__init__.py"])
def test_a_module_named_like_a_package_in_the_working_directory_is_not_imported(tmp_path, shadow):
    # python -m puts the working directory first on sys.path: a features.py there broke
    # every command, or ran (here it would exit with code 3).
    import subprocess
    import sys

    (tmp_path / shadow).parent.mkdir(exist_ok=True)
    (tmp_path / shadow).write_text("raise SystemExit(3)\n")
    commands = [[sys.executable, "-m", "pipelines.score"]]
    if shadow == "features.py":  # the console script ([project.scripts]), once
        commands.append([str(Path(sys.executable).parent / "pumpwear-score")])
    for command in commands:
        proc = subprocess.run(
            [*command, "--model", "m.zip", "r.csv"], cwd=tmp_path, capture_output=True, text=True
        )
        assert proc.returncode == 2, (command, proc.stderr)
        assert proc.stderr == "pipelines.score: error: m.zip: no such model file\n"


# ------------------------------------- 12. the tachometer, the same in every command --
def _pulses(n: int, fs: float, hz: float, *, jitter: float = 0.0, split_every: int = 0):
    """A once-per-revolution pulse train (5-sample pulses of 5 V) at ``hz`` [Hz]."""
    rng = np.random.default_rng(3)
    times = np.arange(0.0, n / fs, 1.0 / hz)
    times = times + jitter / hz * rng.standard_normal(times.size)
    if split_every:  # a pulse seen twice, 30 % of a period later
        times = np.sort(np.concatenate([times, times[::split_every] + 0.3 / hz]))
    x = np.zeros(n)
    for i in (times * fs).astype(int):
        if 0 <= i < n - 5:
            x[i : i + 5] = 5.0
    return x


@pytest.fixture(scope="module")
def pump(tmp_path_factory) -> dict:
    """A commissioning recording of one unit (3 channels, CSV) and its twin."""
    from helpers import CH3, OP_A, recording, unit_params

    from features.readers import write_recording
    from pipelines import calibrate
    from pipelines.cli import run

    root = tmp_path_factory.mktemp("tacho")
    rec = recording(unit_params(11), OP_A, 1.0, 0.4, 40.0, channels=CH3, seed=1)
    csv = write_recording(root / "healthy.csv", rec["channels"], fs=rec["fs"])
    twin = root / "twin.zip"
    assert run(calibrate.main, ["--baseline", str(csv), "--out", str(twin)]) == 0
    return {"root": root, "rec": rec, "csv": csv, "twin": twin, "hz": OP_A[0] / (2 * math.pi)}


def test_a_glitching_or_disagreeing_tachometer_is_not_used_and_says_so(pump, capsys):
    # A tachometer with 0.5 % jitter and split pulses read 2006.8 rpm for 1506.4, with no
    # warning.
    import json

    from features.readers import shaft_hz_from_tachometer, write_recording
    from pipelines import score
    from pipelines.cli import run

    rec, fs, hz, root = pump["rec"], pump["rec"]["fs"], pump["hz"], pump["root"]
    n = next(iter(rec["channels"].values())).size
    glitchy = _pulses(n, fs, hz, jitter=0.005, split_every=3)
    with pytest.raises(ValueError, match="irregular tachometer pulses"):
        shaft_hz_from_tachometer(glitchy, fs)
    cases = {
        "good": (_pulses(n, fs, hz, jitter=0.005), "tachometer", None),
        "glitchy": (glitchy, "estimated", "irregular tachometer pulses"),
        "fast": (_pulses(n, fs, hz * 4 / 3), "estimated", "but the piston-order comb"),
        "flat": (np.zeros(n), "estimated", "tachometer signal is constant"),
    }
    paths = [
        write_recording(root / f"{name}.csv", rec["channels"] | {"tacho": tacho}, fs)
        for name, (tacho, _, _) in cases.items()
    ]
    assert run(score.main, ["--twin", str(pump["twin"]), "--json", *map(str, paths)]) == 0
    results = json.loads(capsys.readouterr().out)
    for res, (name, (_, source, warning)) in zip(results, cases.items(), strict=True):
        assert res["shaft_source"] == source, (name, res["warnings"])
        # the tachometer (0.3 % pulse quantisation at 10 kHz) or the comb: within 0.5 %
        assert abs(res["shaft_hz"] / hz - 1) < 5e-3, (name, res["shaft_hz"])
        found = [w for w in res["warnings"] if "tachometer" in w]
        assert (warning is None and not found) or (found and warning in found[0]), found


def test_calibrate_reports_what_score_would_naming_the_file(pump, monkeypatch, capsys):
    # calibrate printed none of the readers' warnings (a skipped column, --units g on
    # data labelled m/s^2: not a word), called a flat tachometer an error without naming
    # the file (score: a warning and an estimate), and said nothing of an uncertain speed
    # estimate. The comb score is lowered here (the estimate itself kept).
    import dataclasses

    import features.speed as speed
    from pipelines import calibrate
    from pipelines.cli import run

    real = speed.estimate_shaft_hz
    monkeypatch.setattr(
        speed,
        "estimate_shaft_hz",
        lambda *a, **k: dataclasses.replace(real(*a, **k), score=0.3),
    )
    rec, root = pump["rec"], pump["root"]
    chans = rec["channels"]
    n = next(iter(chans.values())).size
    t = np.arange(n) / rec["fs"]
    rows = np.column_stack([t, *chans.values(), np.full(n, 6.2), np.zeros(n)])
    flat = root / "flat_tacho.csv"  # a pressure column in bar and a flat tachometer
    flat.write_text(_table_text(f"time,{','.join(chans)},pressure,tacho", rows, "s,,,,bar,V\n"))
    out = root / "again.zip"
    assert run(calibrate.main, ["--baseline", str(flat), "--out", str(out)]) == 0
    assert out.is_file()
    captured = capsys.readouterr()
    said = f"pipelines.calibrate: warning: {flat}: "
    assert f"{said}column 'pressure' in 'bar' is not an acceleration: skipped" in captured.err
    assert f"{said}tachometer channel unusable (tachometer signal is constant" in captured.err
    assert f"warning: {flat}: shaft speed estimate 24.19 Hz is uncertain" in captured.out


# ------------------------------------------------------- 2, 11. the baseline itself --
@pytest.fixture(scope="module")
def tiny_models(tmp_path_factory) -> dict:
    """Grade models (forest, 20 trees) of the tiny table, by baseline_match, and files."""
    from helpers import CHANNELS, tiny_table

    from features.readers import write_recording
    from models import train_model

    root = tmp_path_factory.mktemp("baseline")
    table = tiny_table(units=3, omegas=(150.0, 157.0), baseline=True)
    out = {"root": root, "table": table}
    for match in ("same_op", "other_op"):
        trained = train_model(
            table,
            "grade",
            "forest",
            feature_params={"max_order": 98},
            baseline_match=match,
            n_estimators=20,
        )
        out[match] = trained.save(root / f"grade_{match}.zip", {})

    def write(rid: str) -> Path:
        row = table[table["recording_id"] == rid].iloc[0]
        return write_recording(root / f"{rid}.csv", {c: row[c] for c in CHANNELS}, row["fs"])

    # unit 0, a training unit: the OOD detectors of 2 training units flag the held-out one
    out["base"] = write("u0-op0-base")  # as commissioned
    out["worn"] = write("u0-op0-g3-sinf")  # factor 64: the "beyond" grade
    out["mild"] = write("u0-op1-g1-sinf")
    return out


def test_a_model_of_baseline_match_other_op_scores_with_a_baseline(tiny_models):
    # Every recording came out out of distribution: "no baseline recording at an
    # operating point other than 0" (both windows were labelled operating point 0).
    from features.readers import read_recording
    from models import load_bundle, score_recording

    bundle = load_bundle(tiny_models["other_op"])
    rec, base = read_recording(tiny_models["mild"]), read_recording(tiny_models["base"])
    res = score_recording(
        bundle, rec.channels, rec.fs, baseline=base.channels, shaft_hz=157.0 / (2 * math.pi)
    )
    assert res.feature_variant == "baseline" and res.grade is not None, res.warnings


def test_score_says_when_the_baseline_is_worn_or_is_one_of_the_scored_files(tiny_models, capsys):
    # A worn baseline (which was also the scored file) read a limit pump as healthy,
    # with no word about the baseline.
    import json

    from pipelines import score
    from pipelines.cli import run

    model, worn, mild, base = (tiny_models[k] for k in ("same_op", "worn", "mild", "base"))
    args = ["--model", str(model), "--json", "--baseline"]
    assert run(score.main, [*args, str(worn), str(mild), str(worn)]) == 0
    results = json.loads(capsys.readouterr().out)
    for res in results:
        assert any(
            f"the baseline {worn} reads as beyond" in w and "is it the pump as commissioned" in w
            for w in res["warnings"]
        ), res["warnings"]
    itself = [any("is also the --baseline" in w for w in r["warnings"]) for r in results]
    assert itself == [False, True]
    assert run(score.main, [*args, str(base), str(mild)]) == 0  # a healthy one: no word
    (res,) = json.loads(capsys.readouterr().out)
    assert not any("the baseline" in w or "--baseline" in w for w in res["warnings"]), res


# -------------------------------------------- 8. datasets with contradictory labels --


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> Path:
    from pipelines import generate
    from pipelines.cli import run

    root = tmp_path_factory.mktemp("labels")
    tiny_config(root / "tiny.toml", baseline_recordings=1, channels=["P1_x", "P7_z"])
    args = ["--config", str(root / "tiny.toml"), "--out", str(root / "data"), "--quiet"]
    assert run(generate.main, [*args, "--workers", "1"]) == 0
    return root / "data"


def _edit(data: Path, out: Path, change) -> Path:
    """A copy of the dataset with ``change(table)`` applied to its first part file."""
    import shutil

    import pyarrow as pa
    import pyarrow.parquet as pq

    shutil.copytree(data, out)
    part = sorted(out.glob("part-*.parquet"))[0]
    table = pq.read_table(part)
    new = change(table.to_pandas())
    if isinstance(new, pa.Table):
        pq.write_table(new, part)
    else:
        pq.write_table(pa.Table.from_pandas(new, schema=table.schema, preserve_index=False), part)
    return out


def _limit_row(t):
    return int(np.flatnonzero(t["grade"].to_numpy() == "limit")[0])


LABEL_TAMPERS = {
    "unknown grade": (
        lambda t: t.assign(grade=t["grade"].replace({"mild": "catastrophic"})),
        "grade 'catastrophic' is none of the manifest's grades (healthy, mild, moderate, limit)",
    ),
    "grade against wear_factor": (
        lambda t: t.assign(
            grade=np.where(np.arange(len(t)) == _limit_row(t), "healthy", t["grade"]),
            grade_index=np.where(np.arange(len(t)) == _limit_row(t), 0, t["grade_index"]),
        ),
        "with grade 'healthy', but its grade 'healthy' holds [1, ",
    ),
    "beyond_limit against limit_factor": (
        lambda t: t.assign(beyond_limit=~t["beyond_limit"]),
        "beyond_limit ",
    ),
    "duplicated recording_id": (
        lambda t: t.assign(recording_id=t["recording_id"].iloc[0]),
        "occurs more than once",
    ),
    "another schema": (
        lambda t: __import__("pyarrow").Table.from_pandas(t.drop(columns=["snr_db"])),
        "its columns differ from those of part-u000-op00-c000.parquet",
    ),
}


@pytest.mark.parametrize("tamper", list(LABEL_TAMPERS))
def test_a_dataset_whose_labels_contradict_its_manifest_is_refused(
    dataset, tmp_path, capsys, tamper
):
    # An unknown grade name became a 5th ordinal class; a grade contradicting its
    # wear_factor, beyond_limit contradicting limit_factor, a duplicated recording_id:
    # all trained silently (exit 0). A part file of another schema: a 194-line message.
    from pipelines import features, train
    from pipelines.cli import run

    change, message = LABEL_TAMPERS[tamper]
    if tamper == "another schema":  # the second part file is the odd one
        import shutil

        import pyarrow.parquet as pq

        bad = tmp_path / "data"
        shutil.copytree(dataset, bad)
        part = sorted(bad.glob("part-*.parquet"))[1]
        pq.write_table(change(pq.read_table(part).to_pandas()), part)
    else:
        bad = _edit(dataset, tmp_path / "data", change)
    for module, out in ((train, tmp_path / "m.zip"), (features, tmp_path / "f.parquet")):
        assert run(module.main, ["--data", str(bad), "--out", str(out), "--quiet"]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and message in err, err
        assert not out.exists()


# ----------------------------- 10. the default design plans every seed, off resonance --
@pytest.mark.parametrize("seed", [2, 5])
def test_the_default_design_draws_operating_points_around_the_resonance_bands(seed):
    # pipelines.generate --seed 5 (31 of seeds 1-60) failed: "operating_points.omega =
    # [150.0, 160.0] rad/s crosses the lightly damped mode at 1090.9 Hz of unit 10".
    from simulate.dataset import load_config
    from simulate.dataset.plan import make_plan, resonance_free_speeds
    from simulate.pressure import piston_orders

    cfg = load_config().with_overrides(seed=seed)
    plan = make_plan(cfg)
    margin = cfg.operating_points.resonance_margin
    crossed = [u for u in plan.units if resonance_free_speeds(cfg, u) != [(150.0, 160.0)]]
    assert crossed, "this seed's units cross no mode: pick another seed"
    for o in plan.operating_points:
        unit = plan.units[o.unit_id]
        assert any(a <= o.omega <= b for a, b in resonance_free_speeds(cfg, unit))
        for k in piston_orders(unit.params.n, cfg.harmonics):  # the rule itself
            for fm in unit.light_modes_hz:
                assert abs(k * o.omega / (2 * math.pi) - fm) / fm >= margin * (1 - 1e-12)


def test_an_explicit_speed_range_with_no_room_off_resonance_is_refused_in_one_line(
    tmp_path, capsys
):
    from pipelines import generate
    from pipelines.cli import run
    from simulate.dataset import load_config
    from simulate.dataset.plan import draw_unit, light_modes
    from simulate.pressure import piston_orders
    from simulate.sweep import resonant_omega

    cfg = load_config().with_overrides(seed=5)
    params = draw_unit(cfg, 10)  # its mode at 1090.9 Hz: piston order 42 near 160 rad/s
    modes = light_modes(params.replace(omega=155.0), 0.01)
    bands = [resonant_omega(fm, int(k), 0.02) for k in piston_orders(params.n, 200) for fm in modes]
    a, b = next((a, b) for a, b in bands if a < 161.0 and b > 159.0)
    (tmp_path / "c.toml").write_text(
        f"seed = 5\n[operating_points]\nomega = [{a + 0.01}, {b - 0.01}]\n"
    )
    out = tmp_path / "data"
    assert run(generate.main, ["--config", str(tmp_path / "c.toml"), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "leaves unit 10 no speed at which every piston" in err, err
    assert not out.exists()
