"""models.score_recording: windows, averaged probabilities, variants, OOD and missing channels."""

from __future__ import annotations

import gzip
import io
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from helpers import CHANNELS, clean_signals, tiny_table

import simulate
from models import load_bundle, score_recording, train_model

FS = 5000.0
OMEGA = 157.0  # operating point 1 of the tiny table [rad/s]
HZ = OMEGA / (2 * math.pi)


@pytest.fixture(scope="module")
def table():
    return tiny_table(units=3, snrs=(np.inf, 30.0))


@pytest.fixture(scope="module")
def bundles(table, tmp_path_factory):
    d = tmp_path_factory.mktemp("models")
    grade = train_model(
        table,
        "grade",
        "forest",
        test_size=0.34,
        seed=0,
        feature_params={"max_order": 98},
        n_estimators=50,
    )
    sev = train_model(
        table,
        "severity",
        "forest",
        variants=("scale_free",),
        test_size=0.34,
        seed=0,
        feature_params={"max_order": 98},
        n_estimators=50,
    )
    lim = train_model(
        table,
        "beyond_limit",
        "cnn",
        variants=("plain",),
        test_size=0.34,
        seed=0,
        max_epochs=20,
        samples_per_rev=64,
        num_threads=1,
    )
    held = grade.metadata["split"]["held_out"]["unit_id"]
    return {
        k: load_bundle(m.save(d / f"{k}.zip"))
        for k, m in (("grade", grade), ("severity", sev), ("beyond_limit", lim))
    }, held[0]


def _recording(unit: int, factor: float, seconds: float) -> dict[str, np.ndarray]:
    """A continuous noiseless recording of a tiny-table unit at 157 rad/s."""
    x = clean_signals(unit, OMEGA, factor, FS, seconds, 0.0123)
    return {c: x[j] for j, c in enumerate(CHANNELS)}


def test_a_held_out_unit_is_graded_over_its_windows(bundles):
    b, unit = bundles
    for factor, grade in ((1.0, "healthy"), (64.0, "beyond")):
        r = score_recording(b["grade"], _recording(unit, factor, 0.6), FS, shaft_hz=HZ)
        assert r.windows == 3  # 0.6 s in windows of the training duration 0.2 s
        assert r.feature_variant == "scale_free" and not r.ood
        assert "no baseline recording: scale-free features only" in r.warnings
        assert r.grade == grade
        assert r.grade_probability == max(r.probabilities.values())
        assert sum(r.probabilities.values()) == pytest.approx(1.0, abs=1e-12)
        assert 0 < r.ood_score <= 1 and r.shaft_source == "given"


def test_probabilities_are_averaged_over_the_windows(bundles):
    b, unit = bundles
    healthy, worn = _recording(unit, 1.0, 0.2), _recording(unit, 64.0, 0.2)
    joined = {c: np.concatenate([healthy[c], worn[c]]) for c in CHANNELS}
    r = score_recording(b["grade"], joined, FS, shaft_hz=HZ)
    model, _, _ = b["grade"].get("scale_free")
    # The windows are float64 with their own mean removed, scaled by the recording's exact
    # power of two (scale-free features do not change under it).
    e = int(np.frexp(max(np.abs(joined[c]).max() for c in CHANNELS))[1])

    def win(x):
        x = np.ldexp(x, -e)
        return x - x.mean()

    rows = pd.DataFrame(
        {"fs": FS, "omega": OMEGA, **{c: [win(healthy[c]), win(worn[c])] for c in CHANNELS}}
    )
    expected = model.predict_proba(rows).mean(axis=0)
    got = [r.probabilities[str(c)] for c in model.classes_]
    np.testing.assert_allclose(got, expected, rtol=1e-12)


def test_a_baseline_recording_selects_the_baseline_variant(bundles):
    b, unit = bundles
    r = score_recording(
        b["grade"],
        _recording(unit, 64.0, 0.4),
        FS,
        shaft_hz=HZ,
        baseline=_recording(unit, 1.0, 0.4),
    )
    assert r.feature_variant == "baseline" and r.grade == "beyond" and not r.ood
    assert not any("scale-free" in w for w in r.warnings)


def test_several_models_fill_every_field(bundles):
    b, unit = bundles
    r = score_recording(list(b.values()), _recording(unit, 64.0, 0.6), FS, shaft_hz=HZ)
    assert r.grade == "beyond"
    # The detector is a CNN trained for 20 epochs on 32 recordings: only its form is tested.
    p = r.beyond_limit_probability
    assert 0 <= p <= 1 and r.beyond_limit is bool(p >= 0.5)
    # Severity is the wear factor (exp of the predicted log); truth 64, tiny-data model.
    assert 16 < r.severity < 256
    band = b["severity"].metadata["severity_interval_log"]["scale_free"]
    np.testing.assert_allclose(r.severity_interval, r.severity * np.exp(band))


def test_missing_channels_are_an_error_for_the_recording(bundles):
    # A model cannot use a recording that lacks one of its channels: that is a failure of
    # this recording (pipelines.score: exit 2), not "out of distribution".
    b, unit = bundles
    sig = _recording(unit, 1.0, 0.6)
    del sig["P7_z"]
    with pytest.raises(
        ValueError, match=r"pump\.csv: the grade model needs channel\(s\) P7_z"
    ) as e:
        score_recording(b["grade"], sig, FS, shaft_hz=HZ, name="pump.csv")
    assert str(e.value).endswith("named like P1_x (channel_map=)")


def test_a_baseline_without_a_channel_falls_back_to_scale_free(bundles):
    b, unit = bundles
    base = _recording(unit, 1.0, 0.4)
    del base["P7_z"]
    r = score_recording(b["grade"], _recording(unit, 64.0, 0.4), FS, shaft_hz=HZ, baseline=base)
    assert r.feature_variant == "scale_free" and r.grade is not None
    assert any("baseline recording lacks channel(s) P7_z" in w for w in r.warnings)


def test_a_recording_of_another_machine_is_flagged_not_graded(bundles):
    b, _ = bundles
    rng = np.random.default_rng(0)
    noise = {c: 0.5 * rng.standard_normal(3000) for c in CHANNELS}  # broadband, 30x louder
    r = score_recording(b["grade"], noise, FS, shaft_hz=HZ)
    assert r.ood is True and r.grade is None and r.ood_score > 1
    assert any("out of distribution" in w for w in r.warnings)
    kept = score_recording(b["grade"], noise, FS, shaft_hz=HZ, withhold_when_ood=False)
    assert kept.ood is True and kept.grade is not None


def test_an_estimated_shaft_speed_is_reported(bundles):
    b, unit = bundles
    r = score_recording(b["grade"], _recording(unit, 1.0, 0.6), FS)
    assert r.shaft_source == "estimated" and r.speed_score is not None
    # 0.6 s resolve the piston comb to well under 1 %.
    assert r.shaft_hz == pytest.approx(HZ, rel=1e-2)


def test_a_tachometer_channel_gives_the_speed_and_says_so(bundles):
    b, unit = bundles
    sig = _recording(unit, 1.0, 0.6)
    t = np.arange(next(iter(sig.values())).size) / FS
    pulses = (np.sin(2 * np.pi * HZ * t) > 0.99).astype(float)  # one pulse per revolution
    r = score_recording(b["grade"], sig, FS, tachometer=pulses)
    assert r.shaft_source == "tachometer" and r.speed_score is None
    # each pulse time is off by at most one sample (0.2 ms of a 40 ms period, 5e-3); the
    # slope over ~15 pulses divides that by more than 5
    assert r.shaft_hz == pytest.approx(HZ, rel=1e-3)
    flat = score_recording(b["grade"], sig, FS, tachometer=np.zeros_like(t))
    assert flat.shaft_source == "estimated"
    assert any(w.startswith("tachometer channel unusable") for w in flat.warnings)
    given = score_recording(b["grade"], sig, FS, shaft_hz=HZ, tachometer=np.zeros_like(t))
    assert given.shaft_source == "given" and not any("tachometer" in w for w in given.warnings)


def test_the_result_is_frozen_and_its_dict_has_the_documented_keys(bundles):
    import dataclasses

    from models.results import RESULT_KEYS

    b, unit = bundles
    r = score_recording(b["severity"], _recording(unit, 4.0, 0.6), FS, shaft_hz=HZ)
    d = r.to_dict()
    assert tuple(d) == RESULT_KEYS
    assert isinstance(d["warnings"], list) and isinstance(d["severity_interval"], list)
    with pytest.raises(dataclasses.FrozenInstanceError):
        r.grade = "healthy"


@pytest.mark.parametrize(
    ("change", "match"),
    [
        (lambda s: {c: v[:500] for c, v in s.items()}, "shorter than one window"),
        (
            lambda s: s | {"P1_x": np.full(3000, np.nan)},
            r"P1_x: 3000 NaN or infinite sample\(s\), the first at index 0",
        ),
        (lambda s: s | {"P1_x": s["P1_x"][:-1]}, "different lengths"),
        (lambda s: {}, "no channels"),
    ],
)
def test_bad_recordings_raise_value_errors(bundles, change, match):
    b, unit = bundles
    with pytest.raises(ValueError, match=match):
        score_recording(
            b["grade"], change(_recording(unit, 1.0, 0.6)), FS, shaft_hz=HZ, name="pump.csv"
        )
    with pytest.raises(ValueError, match="fs must be a positive"):
        score_recording(b["grade"], _recording(unit, 1.0, 0.6), -1.0)


REAL = Path(__file__).resolve().parents[2] / "shared" / "realdata" / "cwru_bearing_npz"


@pytest.mark.realdata
def test_a_real_bearing_rig_recording_is_flagged_not_graded(table, tmp_path):
    # CWRU drive-end accelerometer (in g) of a motor/bearing rig at 1797 rpm: real data of
    # another machine. A one-channel model of the simulated pump must not grade it.
    one = table.drop(columns=["P1_x", "P4_y"])
    tm = train_model(
        one,
        "grade",
        "forest",
        variants=("plain", "scale_free"),
        test_size=0.34,
        feature_params={"max_order": 98},
        n_estimators=30,
    )
    bundle = load_bundle(tm.save(tmp_path / "p7.zip"))
    with gzip.open(REAL / "1797_Normal.npz.gz") as fh:
        de = np.load(io.BytesIO(fh.read()))["DE"][:, 0] * 9.80665  # g -> m/s^2
    r = score_recording(bundle, {"P7_z": de[:24000]}, 12000.0, shaft_hz=1797 / 60)
    assert r.windows == 10 and r.feature_variant == "scale_free"
    assert r.ood is True and r.grade is None and r.ood_score > 1


def test_two_models_for_one_target_are_refused(bundles):
    b, unit = bundles
    with pytest.raises(ValueError, match="are both grade models; give one model per target"):
        score_recording(
            [b["grade"], b["severity"], b["grade"]], _recording(unit, 1.0, 0.6), FS, shaft_hz=HZ
        )


def test_a_one_class_limit_model_is_never_read_as_beyond_the_limit(tmp_path):
    # Such a model used to answer "beyond_limit true, p = 1.00" for every recording: the
    # last (only) class, False, was taken as the positive one.
    from sklearn.ensemble import RandomForestClassifier

    from models import save

    X = np.random.default_rng(0).standard_normal((20, 3))
    model = RandomForestClassifier(n_estimators=5, random_state=0).fit(X, [False] * 20)
    bundle = load_bundle(save(model, tmp_path / "one.zip", {"target": "beyond_limit"}))
    with pytest.raises(
        ValueError,
        match=r"one\.zip: the beyond_limit model \(model\) knows only "
        r"the class False",
    ):
        score_recording(bundle, {"P1_x": np.sin(np.arange(3000.0))}, FS, shaft_hz=HZ)


@pytest.mark.parametrize(
    "change", ["gravity offset", "offset 1e3", "times 2^140", "times 2^-140", "int16 WAV"]
)
def test_harmless_transformations_give_the_same_wear_result(bundles, tmp_path, change):
    # The windows used to be cast to float32 before their mean was removed: an offset
    # rounded a small signal away, and values beyond 3.4e38 became infinite.
    from features.readers import read_recording

    b, unit = bundles
    models = [b["grade"], b["severity"]]  # scale-free features: no baseline given
    sig = _recording(unit, 64.0, 0.6)
    if change == "int16 WAV":  # 16-bit counts, scaled by 2^-15 (exact): guards that path
        lsb = 2.0**-18  # [m/s^2]: the signal (~0.02 m/s^2) spans about +-5000 counts
        sig = {c: np.round(v / lsb) * lsb for c, v in sig.items()}
        counts = np.column_stack([np.round(sig[c] / lsb) for c in CHANNELS]).astype(np.int16)
        from scipy.io import wavfile

        wavfile.write(tmp_path / "r.wav", int(FS), counts)
        rec = read_recording(
            tmp_path / "r.wav", channel_map={c: f"ch{j}" for j, c in enumerate(CHANNELS)}
        )
        other = dict(rec.channels)
    else:
        other = {
            "gravity offset": lambda v: v + 9.80665,
            "offset 1e3": lambda v: v + 1e3,
            "times 2^140": lambda v: np.ldexp(v, 140),
            "times 2^-140": lambda v: np.ldexp(v, -140),
        }[change]
        other = {c: other(v) for c, v in sig.items()}
    ref = score_recording(models, sig, FS, shaft_hz=HZ)
    got = score_recording(models, other, FS, shaft_hz=HZ)
    assert not ref.ood and got.grade == ref.grade and got.ood == ref.ood
    if change.startswith(("times", "int16")):  # exact powers of two: bit for bit
        assert got.probabilities == ref.probabilities
        assert got.severity == ref.severity and got.ood_score == ref.ood_score
    else:
        # An offset stored in float64 rounds each sample to its ulp (1.1e-13 m/s^2 at 1e3,
        # 6e-12 of the 0.02 m/s^2 signal); the features amplify that at most ~1e5-fold
        # (an offset of 1e6 moved them by 2.5e-5 relative), so they move by < 1e-6: the
        # trees answer the same unless a feature lies that close to a split, and the OOD
        # distance and the severity move by less than 1e-6.
        for k, p in ref.probabilities.items():
            assert got.probabilities[k] == pytest.approx(p, abs=1e-9)
        assert got.severity == pytest.approx(ref.severity, rel=1e-6)
        assert got.ood_score == pytest.approx(ref.ood_score, rel=1e-6)


def test_a_speed_estimated_too_high_for_the_features_is_ood_and_names_the_speed_argument(
    bundles,
):
    # A pump at twice the speed: order 98 of its estimated 50 Hz lies above fs/2, so the
    # features cannot be computed. Out of distribution, with the advice to give the speed:
    # the library spells the argument shaft_hz=, the command line its flag --rpm.
    from pipelines.cli import spell

    b, _ = bundles
    r = simulate.steady_state(
        simulate.PumpParameters().replace(omega=2 * OMEGA), FS, 0.6, harmonics=49
    )
    sig = {c: r.channel(*c.split("_")) for c in CHANNELS}
    res = score_recording(b["grade"], sig, FS, name="fast.csv")
    assert res.ood and res.shaft_source == "estimated" and res.grade is None
    assert abs(res.shaft_hz - 2 * HZ) < 0.01 * HZ
    (warn,) = [w for w in res.warnings if "cannot be computed" in w]
    assert warn.endswith("(give shaft_hz= if the speed is known)")
    assert spell(warn).endswith("(give --rpm if the speed is known)")
