"""Phase trajectories from acceleration on the model's own output, and the speed estimate."""

import gzip
import io
import math
from pathlib import Path

import numpy as np
import pytest

import simulate as s
from features import estimate_shaft_hz, phase_trajectory, trajectory_descriptors
from features.descriptors import descriptor_change, descriptor_kind
from features.speed_estimate import refine_shaft_hz

FS = 20000.0
POINTS = (("P1", "x"), ("P4", "y"), ("P7", "z"))
REALDATA = Path(__file__).resolve().parents[2] / "shared" / "realdata"


def worst_change(a: dict, b: dict) -> tuple[str, float]:
    """The descriptor with the largest change (relative, absolute or angular, by kind)."""
    ch = {k: float(descriptor_change(a[k], b[k], *descriptor_kind(k))) for k in a}
    k = max(ch, key=ch.get)
    return k, ch[k]


@pytest.fixture(scope="module")
def nominal():
    p = s.PumpParameters()
    return p, s.steady_state(p, FS, 1.0, t0=0.123)  # noiseless, 1 s at 20 kHz


def test_features_from_acceleration_match_exact_motion(nominal):
    # The simulator's exact displacement, velocity and acceleration over one revolution,
    # sampled at 1024 points, against the loops integrated from 1 s of acceleration.
    p, rec = nominal
    f0 = p.omega / (2 * math.pi)
    exact = s.steady_state(p, 1024 * f0, 1 / f0)
    for point, axis in POINTS:
        tr = phase_trajectory(rec.channel(point, axis), FS, f0, max_order=200)
        assert tr.revolutions == 24 and tr.samples_per_rev == 1024
        ex = {
            q: exact.channel(point, axis, q) for q in ("displacement", "velocity", "acceleration")
        }
        ref_xv = trajectory_descriptors(ex["displacement"], ex["velocity"], cycles=7)
        ref_va = trajectory_descriptors(
            ex["velocity"], ex["acceleration"], cycles=7, labels=("v", "a")
        )
        # Required: 1 %. The measured worst is ~2e-4 (a peak-to-peak value read on a
        # different sample grid), so this also guards against silent degradation.
        for ref, got in ((ref_xv, tr.descriptors("xv")), (ref_va, tr.descriptors("va"))):
            name, change = worst_change(ref, got)
            assert change < 0.01, (point, name, change)


def test_white_noise_20db_keeps_area_within_5_percent(nominal):
    p, rec = nominal
    f0 = p.omega / (2 * math.pi)
    rng = np.random.default_rng(2024)
    for point, axis in POINTS:
        clean = rec.channel(point, axis)
        noisy = clean + rng.normal(size=clean.size) * clean.std() / 10  # 20 dB SNR
        a0 = phase_trajectory(clean, FS, f0).descriptors()["area"]
        a1 = phase_trajectory(noisy, FS, f0).descriptors()["area"]
        # Required: 5 %. Over 5 seeds the error was at most 1.6 % at these points.
        assert abs(a1 / a0 - 1) < 0.05, point


def test_wear_sweep_converges_by_factor_64():
    # Swash-plate wear factors 1, 2, ..., 128 at P1, P4, P7, noiseless, from acceleration.
    p0 = s.PumpParameters()
    f0 = p0.omega / (2 * math.pi)
    factors = [2.0**j for j in range(8)]
    values: dict[tuple, list[float]] = {}
    for f in factors:
        rec = s.steady_state(s.swash_plate_wear(p0, f), FS, 1.0)
        for point, axis in POINTS:
            tr = phase_trajectory(rec.channel(point, axis), FS, f0, max_order=200)
            for plane in ("xv", "va"):
                for k, v in tr.descriptors(plane).items():
                    values.setdefault((point, plane, k), []).append(v)
    i64 = factors.index(64.0)
    for (point, plane, k), vals in values.items():
        kind = descriptor_kind(k)
        late = [
            float(descriptor_change(vals[j], vals[j + 1], *kind)) for j in range(i64, len(vals) - 1)
        ]
        assert max(late) < 0.01, (point, plane, k, late)
    area = values[("P7", "xv", "area")]
    assert area[i64] / area[0] - 1 > 0.02  # wear is visible: +10 % from 1 to 64


@pytest.mark.parametrize("omega", [150.0, 157.0, 160.0, 300.0])
def test_shaft_speed_estimate(omega):
    p = s.PumpParameters().replace(omega=omega)
    rec = s.steady_state(p, FS, 1.0, t0=0.37)
    f0 = omega / (2 * math.pi)
    rng = np.random.default_rng(int(omega))
    acc = np.stack([rec.channel(pt, ax) for pt, ax in POINTS])
    noisy = acc + rng.normal(size=acc.shape) * acc.std(axis=1, keepdims=True) / 10
    for signal in (acc, noisy, acc[2], noisy[2]):
        est = estimate_shaft_hz(signal, FS)
        # 1e-4 relative as the issue asks; measured ~3e-6 without the phase-slope stage
        # (bias of the interpolated peaks), < 1e-6 with it at 20 dB.
        assert abs(est.shaft_hz / f0 - 1) < 1e-4
        assert est.score > 0.5  # a clear comb
        coarse = estimate_shaft_hz(signal, FS, refine=False)
        assert abs(est.shaft_hz / f0 - 1) <= abs(coarse.shaft_hz / f0 - 1) + 1e-7


@pytest.mark.parametrize("omega", [150.0, 157.0, 160.0])
def test_phase_slope_refines_the_speed_to_1e_9_on_noiseless_signals(omega):
    """Stage 3: the phase turn of every order between the two halves gives the speed error."""
    p = s.PumpParameters().replace(omega=omega)
    rec = s.steady_state(p, FS, 1.0, t0=0.11)
    f0 = omega / (2 * math.pi)
    acc = np.stack([rec.channel(pt, ax) for pt, ax in POINTS])
    coarse = estimate_shaft_hz(acc, FS, refine=False)
    assert abs(coarse.shaft_hz / f0 - 1) > 1e-7  # what the interpolated peaks leave
    # Round-off of the synchronous fits (~1e-12 of the lines) bounds the phase slope;
    # measured ~1e-13, required 1e-9 (the leakage it leaves is then below 1e-6).
    assert abs(estimate_shaft_hz(acc, FS).shaft_hz / f0 - 1) < 1e-9
    assert abs(refine_shaft_hz(acc, FS, f0 * (1 + 2e-5)) / f0 - 1) < 1e-9


def test_estimated_speed_gives_the_same_trajectory(nominal):
    p, rec = nominal
    f0 = p.omega / (2 * math.pi)
    acc = rec.channel("P7", "z")
    given = phase_trajectory(acc, FS, f0, max_order=200)
    est = phase_trajectory(acc, FS, None, max_order=200)
    assert est.shaft_hz_estimated and not given.shaft_hz_estimated
    assert math.isnan(given.speed_score) and est.speed_score > 0.9
    name, change = worst_change(given.descriptors("va"), est.descriptors("va"))
    assert change < 1e-3, (name, change)  # a 3e-6 speed error changes nothing that matters


def test_default_orders_follow_fs(nominal):
    p, rec = nominal
    f0 = p.omega / (2 * math.pi)
    tr = phase_trajectory(rec.channel("P1", "x"), FS, f0)
    assert tr.max_order == math.floor(FS / 2 / f0)  # every order below Nyquist
    assert tr.samples_per_rev == 2048 and tr.samples_per_rev > 4 * tr.max_order


@pytest.mark.parametrize(
    ("mutate", "fs", "match"),
    [
        (lambda a: np.where(np.arange(a.size) == 5, np.nan, a), FS, "NaN"),
        (lambda a: np.where(np.arange(a.size) == 5, np.inf, a), FS, "NaN or infinite"),
        (lambda a: np.full_like(a, 0.3), FS, "constant"),
        (lambda a: a[:1200], FS, "complete revolutions"),  # 1.5 revolutions
        (lambda a: a[::60], FS / 60, "too low for the first piston order"),  # fs = 333 Hz
    ],
)
def test_bad_input(nominal, mutate, fs, match):
    p, rec = nominal
    acc = mutate(rec.channel("P1", "x"))
    with pytest.raises(ValueError, match=match):
        phase_trajectory(acc, fs, p.omega / (2 * math.pi))


def test_estimate_on_noise_does_not_crash():
    # White noise has no comb: an estimate is still returned, with a low score.
    rng = np.random.default_rng(0)
    est = estimate_shaft_hz(rng.normal(size=20000), FS)
    assert 5.0 <= est.shaft_hz <= 100.0 * 1.01 and est.score < 0.3


def _real_recordings():
    pump = sorted((REALDATA / "centrifugal_pump_cavitation").glob("*healthy.dat.gz"))[:1]
    cwru = sorted((REALDATA / "cwru_bearing_npz").glob("*Normal*.npz.gz"))[:1]
    for path in pump:
        d = np.loadtxt(path, skiprows=8)
        yield path.name, d[:, 1:5].T, 1 / np.median(np.diff(d[:, 0]))
    for path in cwru:
        z = np.load(io.BytesIO(gzip.decompress(path.read_bytes())))
        yield path.name, np.stack([z[k].ravel() for k in z.files]), 48000.0


@pytest.mark.realdata
def test_real_recordings_of_other_machines():
    # A centrifugal pump (6400 Hz) and a CWRU motor bearing (48 kHz): no 7-piston comb.
    # The estimate must come back (never raise) with a score well below a pump's.
    seen = 0
    for name, X, fs in _real_recordings():
        est = estimate_shaft_hz(X, fs)
        assert math.isfinite(est.shaft_hz) and 5.0 * 0.99 <= est.shaft_hz <= 100.0 * 1.01, name
        assert est.score < 0.5, (name, est)  # the simulated pump at 20 dB scores > 0.8
        seen += 1
    assert seen == 2


def test_the_speed_estimate_counts_its_harmonics_as_n_harmonics():
    # ``harmonics`` names a highest order elsewhere; the count is ``n_harmonics`` (the
    # piston lines found: 98 // 7 = 14 and 21 // 7 = 3 in noise-free recordings)
    fs = 20000.0
    for highest, lines in ((98, 14), (21, 3)):
        rec = s.steady_state(s.PumpParameters(), fs, 0.5, harmonics=highest)
        est = estimate_shaft_hz(rec.channel("P1", "x"), fs)
        assert est.n_harmonics == lines
