"""Inputs a new user would give, and how the commands take them: issue #18, items 1-2, 7-12.

Each test failed before its fix; the comment in it says what happened then. Recordings
are short (0.2-1 s) and datasets tiny, so that the module runs in seconds.
"""

from __future__ import annotations

import gzip
import tracemalloc

import numpy as np
import pytest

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
    import features.speed as speed

    monkeypatch.setattr(orderfit, "BLOCK", 1 << 14, raising=False)
    monkeypatch.setattr(speed, "COMB_MAX_SAMPLES", 1 << 14, raising=False)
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
