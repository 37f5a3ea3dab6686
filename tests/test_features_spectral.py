"""Order spectra and time-domain statistics (features.spectral)."""

import math

import numpy as np
import pytest
import scipy.stats

import simulate as s
from features import order_features
from features.integrate import synchronous_orders
from features.spectral import band_edges, band_features, order_set, time_statistics

FS = 20000.0


def test_order_set_and_bands():
    assert order_set(7, 200, shaft_orders=2, piston_orders=2, sidebands=1) == [
        1,
        2,
        6,
        7,
        8,
        13,
        14,
        15,
    ]
    # Overlapping sidebands (n = 3) are listed once.
    assert order_set(3, 50, shaft_orders=0, piston_orders=2, sidebands=2) == [
        1,
        2,
        3,
        4,
        5,
        6,
        7,
        8,
    ]
    bands = band_edges(7, 200)
    assert bands == [(1, 6), (7, 13), (14, 27), (28, 55), (56, 111), (112, 200)]


def test_amplitudes_ratios_centroid_and_bands():
    f0 = 25.3
    t = np.arange(20000) / FS
    om = 2 * math.pi * f0
    x = 0.3 * np.cos(7 * om * t) + 0.4 * np.cos(14 * om * t + 1) + 0.05 * np.cos(om * t)
    c, _ = synchronous_orders(x[None], FS, f0, 60)
    f = order_features(c, n_pistons=7, shaft_orders=2, piston_orders=3, sidebands=1)
    # The synchronous average is exact to ~1e-8 for lines on shaft orders (see
    # test_features_integrate); 1e-6 is the margin used throughout.
    assert f["amp_7"][0] == pytest.approx(0.3, rel=1e-6)
    assert f["amp_14"][0] == pytest.approx(0.4, rel=1e-6)
    assert f["amp_1"][0] == pytest.approx(0.05, rel=1e-6)
    assert f["amp_8"][0] < 1e-8  # an empty sideband
    rms = math.sqrt((0.3**2 + 0.4**2 + 0.05**2) / 2)
    assert f["rel_14"][0] == pytest.approx(0.4 / rms, rel=1e-6)
    e = np.array([0.05, 0.3, 0.4]) ** 2
    assert f["centroid"][0] == pytest.approx((1 * e[0] + 7 * e[1] + 14 * e[2]) / e.sum(), rel=1e-6)
    b = band_features(c, band_edges(7, 60))
    assert sum(b[f"frac_{lo}_{hi}"][0] for lo, hi in band_edges(7, 60)) == pytest.approx(1.0)
    assert b["rms_14_27"][0] == pytest.approx(0.4 / math.sqrt(2), rel=1e-6)
    assert b["frac_1_6"][0] == pytest.approx(e[0] / e.sum(), rel=1e-6)


def test_phases_do_not_depend_on_the_start_of_the_recording():
    # Two recordings of the same pump that start at different shaft angles.
    p = s.PumpParameters()
    f0 = p.omega / (2 * math.pi)
    feats, coefs = [], []
    t0 = 0.0123
    for start in (0.0, t0):
        rec = s.steady_state(p, FS, 1.0, t0=start)
        acc = np.stack([rec.channel("P1", "x"), rec.channel("P7", "z")])
        c, _ = synchronous_orders(acc, FS, f0, 60)
        coefs.append(c)
        feats.append(order_features(c, n_pistons=7, reference=0, piston_orders=4))
    a, b = feats
    # The absolute phase of order 7 moves with the start, by 7 Omega t0 (0.95 rad wrapped) ...
    moved = np.angle(coefs[1][0, 7] / coefs[0][0, 7])
    assert moved == pytest.approx(np.angle(np.exp(7j * p.omega * t0)), abs=1e-6)
    assert abs(moved) > 0.5
    # ... but the relative phases do not (to rounding: lines are exact to ~1e-8).
    for k in (7, 14, 21, 28):
        d = np.angle(np.exp(1j * (a[f"phase_{k}"] - b[f"phase_{k}"])))
        assert np.max(np.abs(d)) < 1e-6, k
    assert np.all(np.abs(a["phase_7"][0]) < 1e-12)  # the reference's own first piston order


def test_time_statistics_match_scipy():
    rng = np.random.default_rng(5)
    x = np.vstack([rng.gamma(2.0, size=5000), rng.normal(size=5000) + 3.0])
    st = time_statistics(x, synchronous_rms=np.array([0.5, 0.1]))
    xc = x - x.mean(axis=1, keepdims=True)
    np.testing.assert_allclose(st["rms"], np.sqrt(np.mean(xc**2, axis=1)), rtol=1e-12)
    np.testing.assert_allclose(st["peak"], np.max(np.abs(xc), axis=1), rtol=1e-12)
    np.testing.assert_allclose(st["crest"], st["peak"] / st["rms"], rtol=1e-12)
    np.testing.assert_allclose(
        st["kurtosis"], scipy.stats.kurtosis(x, axis=1, fisher=False), rtol=1e-10
    )
    np.testing.assert_allclose(st["skewness"], scipy.stats.skew(x, axis=1), rtol=1e-10)
    np.testing.assert_allclose(st["sync"], np.array([0.25, 0.01]) / st["rms"] ** 2, rtol=1e-12)
