"""features.speed.resolve_shaft_hz: one speed per recording, whoever reads it."""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers import CH3, OP_A, recording, tiny_table, unit_params

from features.readers import as_recording, read_recording, write_recording
from features.speed import (
    SPEED_SCORE_WARNING,
    estimate_shaft_hz,
    resolve_shaft_hz,
    tachometer_shaft_hz,
)
from models.persist import load_bundle
from models.scoring import score_recording
from models.training import train_model
from models.twin.data import order_data


def _pulses(n: int, fs: float, shaft_hz: float) -> np.ndarray:
    t = np.arange(n) / fs
    return (np.sin(2 * math.pi * shaft_hz * t) > 0.95).astype(float)


@pytest.fixture(scope="module")
def file(tmp_path_factory):
    """A CSV of the model's pump (7 channels, 30 dB SNR) at 10 kHz."""
    rec = recording(unit_params(3), OP_A, 1.5, 0.3, 30.0, seed=1)
    path = tmp_path_factory.mktemp("speed") / "pump.csv"
    write_recording(path, rec["channels"], rec["fs"])
    return path


def test_the_classifier_and_the_twin_read_the_same_speed_from_one_file(file, tmp_path):
    # The classifier (score_recording, all channels) and the twin (order_data, its own
    # channels: three of the seven) used to estimate on different channels and excerpts.
    rec = read_recording(file)
    model = train_model(
        tiny_table(units=2, fs=rec.fs),
        "grade",
        "forest",
        variants=("plain",),
        test_size=0.5,
        seed=0,
        feature_params={"max_order": 98},
        n_estimators=5,
    )
    bundle = load_bundle(model.save(tmp_path / "grade.zip"))
    classifier = score_recording(bundle, rec.channels, rec.fs, name=str(file))
    twin = order_data(as_recording(rec), CH3, 7, 196)
    one = resolve_shaft_hz(rec, rec.fs)
    assert classifier.shaft_source == twin.shaft_source == one.source == "estimated"
    assert classifier.shaft_hz == twin.shaft_hz == one.shaft_hz  # bit for bit
    assert classifier.speed_score == twin.speed_score == one.score > SPEED_SCORE_WARNING
    assert one.shaft_hz == pytest.approx(OP_A[0] / (2 * math.pi), rel=1e-6)


def test_given_then_tachometer_then_estimate(file):
    rec = read_recording(file)
    f0 = OP_A[0] / (2 * math.pi)
    given = resolve_shaft_hz(rec, rec.fs, shaft_hz=25, tachometer=np.zeros(rec.n_samples))
    assert (given.shaft_hz, given.source, given.score, given.warnings) == (25.0, "given", None, ())
    pulses = _pulses(rec.n_samples, rec.fs, f0)
    tacho = resolve_shaft_hz(rec, rec.fs, tachometer=pulses)
    assert tacho.source == "tachometer" and tacho.score is None and tacho.warnings == ()
    assert tacho.shaft_hz == pytest.approx(f0, rel=1e-3)
    flat = resolve_shaft_hz(rec, rec.fs, tachometer=np.zeros(rec.n_samples))
    assert flat.source == "estimated" and flat.shaft_hz == resolve_shaft_hz(rec, rec.fs).shaft_hz
    assert flat.warnings[0].startswith("tachometer channel unusable")
    # two pulses per revolution read as one: a factor 2 off the clear comb, not used
    double = _pulses(rec.n_samples, rec.fs, 2 * f0)
    wrong = resolve_shaft_hz(rec, rec.fs, tachometer=double)
    assert wrong.source == "estimated" and "tachometer not used" in wrong.warnings[0]
    assert tachometer_shaft_hz(double, rec.fs, 2, signals=rec)[0] == pytest.approx(f0, rel=1e-3)
    with pytest.raises(ValueError, match=r"^r1: shaft speed must be positive \[Hz\], got -1"):
        resolve_shaft_hz(rec, rec.fs, shaft_hz=-1, what="r1")


def test_an_uncertain_estimate_warns_and_the_estimate_is_scale_free():
    x = np.random.default_rng(0).normal(size=(2, 20000))
    noise = resolve_shaft_hz({"a": x[0], "b": x[1]}, 20000.0)
    assert noise.score < SPEED_SCORE_WARNING and "is uncertain" in noise.warnings[-1]
    rec = recording(unit_params(3), OP_A, 1.0, 0.0, 30.0)
    X = np.stack(list(rec["channels"].values())).astype(float)
    ref = estimate_shaft_hz(X, rec["fs"])
    for scale in (2.0**-900, 2.0**-30, 2.0**900):  # any magnitude float64 holds
        assert estimate_shaft_hz(X * scale, rec["fs"]) == ref


def test_a_recording_that_knows_its_speed_gives_it():
    from features import Recording

    rec = recording(unit_params(3), OP_A, 1.0, 0.0, 30.0)
    known = Recording(rec["channels"], rec["fs"], shaft_hz=24.0)
    assert resolve_shaft_hz(known, known.fs) == resolve_shaft_hz(known, known.fs, shaft_hz=24.0)
    assert resolve_shaft_hz(known, known.fs).source == "given"
    assert resolve_shaft_hz(known, known.fs, shaft_hz=25.0).shaft_hz == 25.0


@pytest.mark.parametrize(
    "module", ["features.tables", "features.groups", "features.speed", "features.readers"]
)
def test_each_module_of_the_recording_and_its_speed_imports_first(module):
    # features.tables imported first once met the readers half-made (they import it back)
    import subprocess
    import sys

    done = subprocess.run([sys.executable, "-c", f"import {module}"], capture_output=True)
    assert done.returncode == 0, done.stderr.decode()[-500:]
