"""The model-free change detector (models.change) and its signal helpers (features.bands,
features.locate_shaft_hz), on synthetic machines whose truth is known."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import features
import simulate
from models import ChangeDetector, ChangeResult

FS, F_SHAFT = 1000.0, 20.0  # [Hz]


def machine(
    rng: np.random.Generator,
    *,
    duration: float = 2.0,
    speed: float = 1.0,
    noise: float = 0.3,
    order_gain: float = 1.0,
    band_gain: float = 1.0,
    level: float = 1.0,
) -> dict:
    """Two channels of a rotating machine: orders 1, 2, 5 with a slow 5 % amplitude wander,
    coloured broadband noise; levels grow as speed^2 (the allowance's law). ``band_gain``
    multiplies the noise of channel c1 above 200 Hz, ``order_gain`` its order 2."""
    n = int(FS * duration)
    t = np.arange(n) / FS
    f = F_SHAFT * speed
    out = {}
    for c in range(2):
        x = np.zeros(n)
        for k, a in ((1, 1.0), (2, 0.5), (5, 0.3)):
            wander = 1 + 0.05 * np.convolve(
                rng.standard_normal(n), np.ones(50) / math.sqrt(50), "same"
            )
            gain = order_gain if (c == 1 and k == 2) else 1.0
            x += gain * a * wander * np.cos(2 * np.pi * k * f * t + rng.uniform(0, 2 * np.pi))
        w = np.convolve(rng.standard_normal(n), [1.0, 0.6, 0.3], "same")
        if c == 1 and band_gain != 1.0:
            spec = np.fft.rfft(w)
            spec[np.fft.rfftfreq(n, 1 / FS) > 200] *= band_gain
            w = np.fft.irfft(spec, n)
        out[f"c{c}"] = level * speed**2 * (x + noise * w)
    return {"channels": out, "fs": FS}


# ------------------------------------------------------------------ features --
def test_band_levels_of_white_noise_read_two_sigma_squared_over_fs():
    rng = np.random.default_rng(0)
    sigma, fs = 0.7, 2000.0
    x = sigma * rng.standard_normal((3, 20000))
    lev = features.bands.band_levels(x, fs, [(50.0, 150.0), (300.0, 900.0)])
    # 1000 (band 1) and 6000 (band 2) periodogram bins per channel, each an exponential
    # variable; Hann-correlated neighbours leave ~1/2 as many independent: the mean's
    # relative SD is ~4.5 % (band 1), so 15 % is over 3 SD.
    assert np.allclose(lev, 2 * sigma**2 / fs, rtol=0.15)


def test_band_levels_integrate_to_the_mean_square():
    rng = np.random.default_rng(1)
    x = rng.standard_normal(4096)
    fs = 1000.0
    lev = features.bands.band_levels(x, fs, [(0.0, fs / 2)])
    # mean PSD x bandwidth = mean square (Parseval with the Hann window's power); the
    # window weights the samples unevenly, which leaves ~2 % of sampling error.
    assert lev[0] * fs / 2 == pytest.approx(np.mean((x - x.mean()) ** 2), rel=0.05)


def test_frequency_bands_follow_the_iec_third_octave_edges():
    bands = features.bands.frequency_bands(100.0, 2000.0)
    lows = [lo for lo, _ in bands]
    # IEC 61260-1 base-10 edges of the 1 kHz band: 1000 * 10^(+-1/20) Hz.
    assert any(abs(lo - 1000 * 10 ** (-1 / 20)) < 1e-9 for lo in lows)
    assert bands[0][0] == 100.0 and bands[-1][1] == 2000.0
    assert all(a[1] == b[0] for a, b in zip(bands, bands[1:], strict=False))
    wide = features.bands.frequency_bands(10.0, 2000.0, min_width=40.0)
    assert all(hi - lo >= 40.0 for lo, hi in wide)
    with pytest.raises(ValueError, match="0 < low < high"):
        features.bands.frequency_bands(100.0, 50.0)


def test_band_levels_refuse_a_band_without_bins():
    with pytest.raises(ValueError, match="holds no periodogram bin"):
        features.bands.band_levels(np.ones(100) + np.arange(100), 1000.0, [(105.0, 108.0)])


def test_locate_shaft_hz_takes_the_once_per_revolution_line_not_the_supply_family():
    """An induction motor: the shaft 1.2 % above its set point (16.87 Hz for 1000 rpm), the
    supply family (lines at 2, 6, 12 times 17.24 Hz, stronger) 3.4 % above: the shaft wins."""
    rng = np.random.default_rng(2)
    fs, n = 6400.0, 32810
    t = np.arange(n) / fs
    x = 0.05 * rng.standard_normal(n)
    for k, a in ((1, 0.3), (2, 0.1), (3, 0.05), (6, 0.2)):
        x += a * np.cos(2 * np.pi * k * 16.87 * t + k)
    for k, a in ((2, 1.0), (6, 2.0), (12, 1.0)):
        x += a * np.cos(2 * np.pi * k * 17.24 * t)
    f = features.speed_estimate.locate_shaft_hz(x, fs, 1000 / 60)
    # 3.4 % would be the supply family. The supply's lines, ten times the shaft's, leak
    # into the shaft orders' coefficients of each half and bias the phase slope by ~2e-4.
    assert f == pytest.approx(16.87, rel=5e-4)


def test_locate_shaft_hz_finds_a_piston_comb_without_a_first_order():
    p = simulate.PumpParameters()
    r = simulate.steady_state(p, fs=20000, duration=1.0)
    x = np.stack([r.channel("P1", "x"), r.channel("P7", "z")])
    x = x + 0.1 * x.std() * np.random.default_rng(3).standard_normal(x.shape)
    truth = p.omega / (2 * math.pi)
    for start in (0.97, 1.03):  # within the 5 % window either side
        # The comb of piston orders and the phase slope: ~1e-7 relative at 20 dB on 1 s.
        assert features.speed_estimate.locate_shaft_hz(x, 20000.0, truth * start) == pytest.approx(
            truth, rel=1e-6
        )


# ------------------------------------------------------------------ detector --
def test_an_unchanged_machine_raises_false_alarms_at_most_at_the_stated_rate():
    """60 pairs of independent recordings of the same machine: the Bonferroni family-wise
    rate is at most ``false_alarm`` (0.2 here, so that 60 pairs can tell)."""
    rng = np.random.default_rng(4)
    alarms = 0
    for _ in range(60):
        det = ChangeDetector(false_alarm=0.2).fit(machine(rng), shaft_hz=F_SHAFT)
        alarms += det.score(machine(rng), shaft_hz=F_SHAFT).changed
    # Binomial(60, 0.2): mean 12, SD 3.1; 20 or more has probability 0.01. A null half
    # as wide as it should be gives ~35 % alarms (21 on average).
    assert alarms < 20


def test_a_broadband_rise_of_3_db_is_detected_and_located():
    rng = np.random.default_rng(5)
    det = ChangeDetector().fit(machine(rng, duration=4.0), shaft_hz=F_SHAFT)
    res = det.score(machine(rng, duration=4.0, band_gain=10 ** (3 / 20)), shaft_hz=F_SHAFT)
    assert isinstance(res, ChangeResult)
    # 19 segments of 0.2 s: a band's mean difference has a standard error of ~0.6 dB, so 3 dB
    # stands ~5 out in each of the four bands above 200 Hz.
    assert res.changed and res.change_p_value < 1e-4
    top = res.changed_most[0]
    assert top.channel == "c1" and top.kind == "band"
    lo = float(top.label.split("-")[0])
    assert lo >= 150.0  # a band above 200 Hz (or the one holding 200 Hz)
    # The unchanged channel's bands scatter by ~0.6 dB (one standard error of a band's
    # mean difference here), and the band reported first is the one furthest out: 3 dB
    # within 2 SE.
    assert 1.8 < top.change_db < 4.2


def test_an_order_that_grows_by_half_is_detected_as_that_order():
    rng = np.random.default_rng(6)
    det = ChangeDetector().fit(machine(rng), shaft_hz=F_SHAFT)
    res = det.score(machine(rng, order_gain=1.5), shaft_hz=F_SHAFT)
    assert res.changed
    top = res.changed_most[0]
    assert (top.channel, top.label) == ("c1", "order 2")
    # 20 log10(1.5) = 3.5 dB, within the 5 % amplitude wander of the segments.
    assert top.change_db == pytest.approx(20 * math.log10(1.5), abs=0.5)


def test_the_speed_allowance_covers_a_speed_change_and_only_that():
    rng = np.random.default_rng(7)
    base = machine(rng, duration=4.0)
    faster = machine(rng, duration=4.0, speed=1.04)  # every level +0.7 dB (speed^2)
    det = ChangeDetector().fit(base, shaft_hz=F_SHAFT)
    res = det.score(faster, shaft_hz=F_SHAFT)
    assert not res.changed
    assert res.shaft_hz == pytest.approx(1.04 * F_SHAFT, rel=1e-3)
    assert res.allowance_db == pytest.approx(20 * math.log10(1.04**2), rel=1e-2)
    strict = ChangeDetector(speed_exponent=0.0).fit(base, shaft_hz=F_SHAFT)
    assert strict.score(faster, shaft_hz=F_SHAFT).changed


def test_several_commissioning_recordings_measure_the_spread_between_recordings():
    """Recordings of one healthy machine whose level differs by up to +-2 dB from one
    recording to the next (a remounted sensor): one commissioning recording cannot know
    that, several can."""
    rng = np.random.default_rng(8)

    def session(**kw):
        return machine(rng, level=10 ** (rng.uniform(-2, 2) / 20), **kw)

    later = [session() for _ in range(10)]
    one = ChangeDetector().fit(session(), shaft_hz=F_SHAFT)
    many = ChangeDetector().fit([session() for _ in range(8)], shaft_hz=F_SHAFT)
    assert many.between_var_.max() > 0
    alarms_one = sum(one.score(r, shaft_hz=F_SHAFT).changed for r in later)
    alarms_many = sum(many.score(r, shaft_hz=F_SHAFT).changed for r in later)
    # One recording: a step of a dB or more is far outside the scatter of its segments'
    # mean (~0.2 dB at order 1); eight measure the spread (1.2 dB SD) and allow it.
    assert alarms_one >= 5
    assert alarms_many <= 1
    # ~10 of those SDs: still a change.
    assert many.score(session(band_gain=10 ** (12 / 20)), shaft_hz=F_SHAFT).changed


def test_the_result_is_plain_json_and_names_what_it_compared():
    rng = np.random.default_rng(9)
    det = ChangeDetector().fit(machine(rng), shaft_hz=F_SHAFT)
    out = det.score(machine(rng)).to_dict()  # the commissioning speed as starting value
    text = json.dumps(out, allow_nan=False)
    assert {"changed", "change_score", "change_p_value", "changed_most"} <= set(json.loads(text))
    assert out["n_features"] == len(det.keys_)
    assert all(k[0] in ("c0", "c1") for k in det.keys_)
    assert {k[1] for k in det.keys_} == {"order", "band"}


def test_bad_input_gets_a_clear_error():
    rng = np.random.default_rng(10)
    with pytest.raises(ValueError, match="call fit"):
        ChangeDetector().score(machine(rng))
    short = {"channels": {"c0": rng.standard_normal(300)}, "fs": FS}
    with pytest.raises(ValueError, match="at least 3 are needed"):
        ChangeDetector().fit(short, shaft_hz=F_SHAFT)
    det = ChangeDetector().fit(machine(rng), shaft_hz=F_SHAFT)
    other = {"channels": {"x": rng.standard_normal(2000)}, "fs": FS}
    with pytest.raises(ValueError, match="none of the commissioning channels"):
        det.score(other)
    with pytest.raises(ValueError, match="false_alarm"):
        ChangeDetector(false_alarm=1.5).fit(machine(rng))
    with pytest.raises(ValueError, match="'channels' and 'fs'"):
        ChangeDetector().fit({"fs": FS})


def test_a_missing_channel_is_a_warning_and_the_rest_is_compared():
    rng = np.random.default_rng(11)
    det = ChangeDetector().fit(machine(rng), shaft_hz=F_SHAFT)
    rec = machine(rng)
    del rec["channels"]["c1"]
    res = det.score(rec, shaft_hz=F_SHAFT)
    assert any("c1" in w for w in res.warnings)
    assert res.n_features == sum(k[0] == "c0" for k in det.keys_)


def test_a_recordings_own_shaft_speed_is_used_as_a_mappings_is():
    # One speed rule: the speed a features.Recording carries (shaft_hz, as a table row's
    # omega or a mapping's shaft_hz) is the starting value, the same reading either way.
    rng = np.random.default_rng(7)
    base, later = machine(rng), machine(rng, speed=1.3)
    det = ChangeDetector().fit(dict(base, shaft_hz=F_SHAFT))
    as_rec = features.Recording(later["channels"], FS, "later.csv", shaft_hz=1.3 * F_SHAFT)
    a, b = det.score(as_rec), det.score(dict(later, shaft_hz=1.3 * F_SHAFT))
    assert abs(a.shaft_hz / (1.3 * F_SHAFT) - 1) < 1e-3  # not the commissioning speed
    assert a.shaft_hz == b.shaft_hz and a.change_p_value == b.change_p_value
    assert a.change_score == b.change_score and a.changed_most == b.changed_most
    fit_rec = ChangeDetector().fit(features.Recording(base["channels"], FS, shaft_hz=F_SHAFT))
    assert fit_rec.shaft_hz_ == det.shaft_hz_
