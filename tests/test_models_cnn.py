"""models.cnn: scikit-learn conformance, resampling to the angle grid, determinism, windows."""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest
import torch
from helpers import CHANNELS, tiny_table
from sklearn.utils.estimator_checks import parametrize_with_checks

from models import OODDetector
from models.cnn import CNNClassifier, CNNRegressor, resample_revolutions

# Small networks and few epochs: the checks test the API, not the fit quality. The CNN's
# tags set poor_score: it is invariant to circular shifts of its input (the start angle
# of a recording), so it cannot reach the checks' accuracy on generic column features.
# No check is expected to fail. One torch thread: these networks are far too small to
# gain from more, and on a busy CI machine extra threads only spin.
CHECKED = [
    CNNClassifier(max_epochs=5, filters=(8, 8), validation_fraction=0.0, num_threads=1),
    CNNRegressor(max_epochs=5, filters=(8, 8), validation_fraction=0.0, num_threads=1),
    OODDetector(),
]


@parametrize_with_checks(CHECKED)
def test_sklearn_compatible(estimator, check):
    check(estimator)


@pytest.mark.parametrize("fs", [5000.0, 7919.0, 20000.0])
def test_resampling_puts_samples_on_the_angle_grid(fs):
    f, spr = 24.99, 64
    t = np.arange(int(fs * 0.4)) / fs
    x = np.cos(2 * np.pi * 7 * f * t) + 0.5 * np.sin(2 * np.pi * 14 * f * t + 0.3)
    y, per_rev = resample_revolutions(x[None], fs, f, spr)
    ratio = Fraction(spr * f / fs).limit_denominator(10000)
    # The rate is the rational approximation of spr per revolution: within 5e-5.
    assert per_rev == pytest.approx(fs * ratio.numerator / ratio.denominator / f, rel=1e-12)
    assert per_rev == pytest.approx(spr, rel=5e-5)
    # The transient trimmed at the start is ceil(10 max(up, down) / down) + 1 samples.
    edge = math.ceil(10 * max(ratio.numerator, ratio.denominator) / ratio.denominator) + 1
    ti = (np.arange(y.shape[1]) + edge) / (per_rev * f)
    ref = np.cos(2 * np.pi * 7 * f * ti) + 0.5 * np.sin(2 * np.pi * 14 * f * ti + 0.3)
    # resample_poly's Kaiser filter (beta 5) passes orders 7 and 14 (far below the cut-off at
    # order 32) with a ripple of about 5e-4 of the amplitude; 2e-3 of 1.5 leaves margin.
    np.testing.assert_allclose(y[0], ref, atol=2e-3)


@pytest.fixture(scope="module")
def table():
    return tiny_table(units=2, omegas=(150.0, 157.0))


def test_fit_is_deterministic_and_leaves_torch_global_state_alone(table):
    state = torch.get_rng_state()
    det = torch.are_deterministic_algorithms_enabled()
    kw = dict(max_epochs=8, samples_per_rev=64, filters=(8, 16), num_threads=1)
    p1 = CNNClassifier(random_state=3, **kw).fit(table, table["grade"]).predict_proba(table)
    p2 = CNNClassifier(random_state=3, **kw).fit(table, table["grade"]).predict_proba(table)
    p3 = CNNClassifier(random_state=4, **kw).fit(table, table["grade"]).predict_proba(table)
    np.testing.assert_array_equal(p1, p2)  # bit-identical on the CPU
    assert not np.array_equal(p1, p3)
    assert torch.equal(torch.get_rng_state(), state)
    assert torch.are_deterministic_algorithms_enabled() == det
    np.testing.assert_allclose(p1.sum(axis=1), 1.0, rtol=1e-12)


def test_learns_the_training_grades_from_the_table(table):
    # One mini-batch per epoch here (32 windows): 150 epochs are 150 Adam steps.
    m = CNNClassifier(
        max_epochs=150, samples_per_rev=64, validation_fraction=0.0, num_threads=1
    ).fit(table, table["grade"])
    assert m.channels_ == CHANNELS and list(m.classes_) == sorted(set(table["grade"]))
    # 16 noiseless recordings of 4 grades: a network that works fits them (chance: 0.25).
    assert m.score(table, table["grade"]) >= 0.9
    assert m.n_epochs_ == 150 and m.best_epoch_ == 150  # no validation: every epoch runs


def test_predictions_do_not_depend_on_the_sampling_rate(table):
    # 128 samples per revolution keep the orders <= 56 of the tiny data (it holds up to 98),
    # which lie in the pass band of the anti-alias filter at both rates.
    m = CNNRegressor(
        max_epochs=10, samples_per_rev=128, validation_fraction=0.0, num_threads=1
    ).fit(table, np.log(table["wear_factor"]))
    other = tiny_table(units=2, omegas=(150.0, 157.0), fs=6000.0)
    # The same recordings sampled at 5 and 6 kHz give the same angle-grid windows, up to
    # the resampling filter's ripple (measured 2e-4 of the peak; 2e-3 leaves margin) ...
    wa, wb = m._windows(table, fit=False)[0], m._windows(other, fit=False)[0]
    assert wa.shape == wb.shape
    np.testing.assert_allclose(wa, wb, atol=2e-3 * np.abs(wa).max())
    # ... so the predictions differ between recordings far more than between rates
    # (measured: 0.02 % of the spread; 2 % leaves margin).
    a, b = m.predict(table), m.predict(other)
    assert np.abs(a - b).max() <= 0.02 * np.ptp(a)


def test_average_windows_are_the_exact_synchronous_averages(table):
    """input="average": each window is the synchronous average of a part of the recording."""
    from features import synchronous_fit
    from features.integrate import synthesize_revolution

    m = CNNClassifier(max_epochs=1, samples_per_rev=64, averages=2, num_threads=1).fit(
        table, table["grade"]
    )
    assert set(m.n_windows(table)) == {2}
    W, rows, _ = m._windows(table, fit=False)
    row = table.iloc[3]
    x = np.stack([row[c].astype(float) for c in CHANNELS])
    f = row["omega"] / (2 * math.pi)
    want = synthesize_revolution(
        synchronous_fit(x[:, 500:], 5000.0, f, 31, min_revolutions=1).coefficients, 64
    )
    # float32 windows: 1e-6 of the window's peak.
    np.testing.assert_allclose(W[rows == 3][1], want, atol=1e-6 * np.abs(want).max())
    short = table.iloc[:1].copy()
    for c in CHANNELS:
        short[c] = [short[c].iloc[0][:20]]
    with pytest.raises(ValueError, match="u0-op0-g0.*revolutions"):
        m.predict(short)


def test_windows_are_whole_revolutions(table):
    m = CNNClassifier(
        max_epochs=1, revolutions=1, samples_per_rev=64, num_threads=1, input="resampled"
    ).fit(table, table["grade"])
    # 0.2 s at 150 or 157 rad/s is 4.8 or 5.0 revolutions; the resampling trims about
    # 12 samples (0.2 revolution) at each end: 4 whole revolutions remain.
    assert set(m.n_windows(table)) == {4}
    short = table.iloc[:1].copy()
    short["P1_x"] = [short["P1_x"].iloc[0][:100]]
    for c in CHANNELS[1:]:
        short[c] = [short[c].iloc[0][:100]]
    with pytest.raises(ValueError, match="u0-op0-g0.*revolutions"):
        m.predict(short)


def test_bad_tables_raise_value_errors_naming_the_problem(table):
    m = CNNClassifier(max_epochs=1, samples_per_rev=64, num_threads=1).fit(table, table["grade"])
    with pytest.raises(ValueError, match="P7_z"):
        m.predict(table.drop(columns="P7_z"))
    bad = table.copy()
    bad.loc[0, "omega"] = -1.0
    with pytest.raises(ValueError, match="omega"):
        m.predict(bad)
    nan = table.iloc[:1].copy()
    nan["P1_x"] = [np.full(1000, np.nan, dtype=np.float32)]
    with pytest.raises(ValueError, match="P1_x: 1000 NaN or infinite"):
        m.predict(nan)
    with pytest.raises(ValueError, match="2 labels for 16"):
        CNNClassifier().fit(table, ["a", "b"])
    with pytest.raises(ValueError, match="normalization"):
        CNNClassifier(normalization="median").fit(table, table["grade"])


def test_validation_split_holds_out_whole_units():
    t = tiny_table(units=3, omegas=(157.0,))
    m = CNNClassifier(validation_fraction=0.34)
    mask = m._validation_mask(t, t["grade_index"].to_numpy(), len(t), np.random.default_rng(0))
    held = set(t["unit_id"][mask])
    assert len(held) == 1 and not held & set(t["unit_id"][~mask])
    fitted = CNNClassifier(
        max_epochs=3, samples_per_rev=64, validation_fraction=0.34, num_threads=1
    ).fit(t, t["grade"])
    assert all("val_loss" in h for h in fitted.history_)


def test_window_normalisation_is_scale_free(table):
    m = CNNClassifier(max_epochs=5, samples_per_rev=64, normalization="window", num_threads=1).fit(
        table, table["grade"]
    )
    louder = table.copy()
    for c in CHANNELS:  # a casing that transmits 30 times more on every channel
        louder[c] = [v * np.float32(30.0) for v in table[c]]
    # Each window is divided by its own RMS, so only float rounding differs.
    np.testing.assert_allclose(m.predict_proba(louder), m.predict_proba(table), atol=1e-5)
