"""Loop area and shape descriptors (features.descriptors) against analytic results."""

import math

import numpy as np
import pytest

from features import loop_descriptors, trajectory_descriptors
from features.descriptors import descriptor_change, descriptor_kind, descriptor_names
from simulate.loops import loop_area


def test_circle_area_is_pi_x2_w():
    # x = X sin(w t), v = X w cos(w t) at 4000 points per cycle: area pi X^2 w to 1e-6.
    X, w = 3e-6, 2 * math.pi * 25.0
    t = np.arange(4000) / 4000 / 25.0
    x, v = X * np.sin(w * t), X * w * np.cos(w * t)
    d = trajectory_descriptors(x, v)
    assert d["area"] == pytest.approx(math.pi * X**2 * w, rel=1e-6)
    # simulate.loops.loop_area is the same (spectral) definition: the one harmonic is
    # resolved exactly, so only rounding remains (1e-12 relative; the polygon through the
    # samples would fall short by (2 pi / 4000)^2 / 6 = 4e-7 and fail this).
    assert loop_area(x, v) == pytest.approx(math.pi * X**2 * w, rel=1e-12)
    assert loop_area(x, v) == d["area"]
    assert d["x_pp"] == pytest.approx(2 * X, rel=1e-6)
    assert d["v_pp"] == pytest.approx(2 * X * w, rel=1e-6)
    # A circle in normalised coordinates: compactness 1, hull = area, axes equal.
    assert d["compactness"] == pytest.approx(1.0, abs=1e-9)
    assert d["area_norm"] == pytest.approx(2 * math.pi, rel=1e-9)
    assert d["perimeter"] == pytest.approx(2 * math.pi * math.sqrt(2), rel=1e-9)
    # The hull of 4000 points on a circle is a 4000-gon: short by (2 pi / 4000)^2 / 6.
    assert d["solidity"] == pytest.approx(1.0, abs=1e-6)
    assert d["eccentricity"] < 1e-6
    assert d["fourier_1"] == pytest.approx(1.0, abs=1e-12)  # all energy in the fundamental
    assert d["fourier_r1"] < 1e-12


def random_periodic(rng, S, K, n_pistons=1):
    """A random band-limited periodic x(theta) and v = dx/dt over one period T = 1 s."""
    k = np.arange(1, K + 1) * n_pistons
    A = rng.normal(size=K) + 1j * rng.normal(size=K)
    theta = 2 * math.pi * np.arange(S) / S
    E = np.exp(1j * np.outer(theta, k))
    Omega = 2 * math.pi  # T = 1 s
    return (E @ A).real, (E @ (1j * k * Omega * A)).real


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_area_equals_T_v_rms_squared(seed):
    # The identity area = T v_rms^2 holds for any periodic signal with v = dx/dt. Both
    # sides are evaluated exactly for the band-limited loop, so only rounding remains.
    rng = np.random.default_rng(seed)
    x, v = random_periodic(rng, S=256, K=20)
    d = trajectory_descriptors(x, v)
    assert d["area"] == pytest.approx(1.0 * np.mean(v**2), rel=1e-10)


def test_equal_area_different_shape():
    # Two loops with the same area (same v_rms, T = 1 s) but different harmonic content:
    # the area cannot tell them apart, the shape descriptors must.
    S = 1024
    theta = 2 * math.pi * np.arange(S) / S
    Om = 2 * math.pi
    x1 = np.cos(theta)  # a pure tone: an ellipse, a circle once normalised
    x2 = np.cos(theta) + 0.4 * np.cos(3 * theta + 0.5)  # with a third harmonic
    v1 = -Om * np.sin(theta)
    v2 = -Om * (np.sin(theta) + 1.2 * np.sin(3 * theta + 0.5))
    scale = math.sqrt(np.mean(v1**2) / np.mean(v2**2))  # equalise v_rms -> equal area
    d1 = trajectory_descriptors(x1, v1)
    d2 = trajectory_descriptors(x2 * scale, v2 * scale)
    assert d1["area"] == pytest.approx(d2["area"], rel=1e-10)
    shape = ["compactness", "solidity", "fourier_1", "fourier_3", "perimeter"]
    changes = {k: float(descriptor_change(d1[k], d2[k], *descriptor_kind(k))) for k in shape}
    # Each differs by far more than the 1 % the wear tests resolve.
    assert all(c > 0.05 for c in changes.values()), changes


def test_rotated_ellipse_second_moments():
    # x = cos(theta), y = cos(theta - phi): normalised, the loop is an ellipse along
    # 45 degrees with correlation rho = cos(phi). The enclosed region's second moments
    # are half the contour's, so lambda = (1 +- rho) / 2.
    S, phi = 2048, 1.0
    theta = 2 * math.pi * np.arange(S) / S
    d = trajectory_descriptors(np.cos(theta), np.cos(theta - phi))
    rho = math.cos(phi)
    assert d["major_axis"] == pytest.approx(4 * math.sqrt((1 + rho) / 2), rel=1e-9)
    assert d["minor_axis"] == pytest.approx(4 * math.sqrt((1 - rho) / 2), rel=1e-9)
    assert d["eccentricity"] == pytest.approx(math.sqrt(2 * rho / (1 + rho)), rel=1e-9)
    assert d["orientation"] == pytest.approx(math.pi / 4, abs=1e-9)
    assert d["compactness"] < 1


def test_shape_descriptors_ignore_start_point_sensor_sign_and_units():
    # Start point (a shift of the samples), sign of the sensor and units do not change
    # the shape descriptors; the area scales with the product of the units.
    rng = np.random.default_rng(7)
    x, v = random_periodic(rng, S=512, K=6, n_pistons=7)
    d = trajectory_descriptors(x, v, cycles=7)
    shifted = trajectory_descriptors(np.roll(x, 37), np.roll(v, 37), cycles=7)
    flipped = trajectory_descriptors(-x, -v, cycles=7)
    scaled = trajectory_descriptors(1e3 * x, 1e3 * v, cycles=7)
    for other in (shifted, flipped, scaled):
        for k in descriptor_names():
            if k in ("area", "x_pp", "v_pp"):
                continue
            assert float(descriptor_change(d[k], other[k], *descriptor_kind(k))) < 1e-9, k
    assert scaled["area"] == pytest.approx(1e6 * d["area"], rel=1e-12)


def test_cycles_normalises_per_cycle():
    # The same closed curve traced 7 times per period: per-cycle quantities unchanged.
    S = 7 * 256
    theta = 2 * math.pi * np.arange(S) / S
    x = np.cos(7 * theta) + 0.3 * np.cos(14 * theta)
    v = -np.sin(7 * theta) - 0.6 * np.sin(14 * theta)
    d7 = trajectory_descriptors(x, v, cycles=7)
    d1 = trajectory_descriptors(x[:256], v[:256], cycles=1)
    for k in ("area_norm", "perimeter", "compactness", "solidity", "fourier_1", "fourier_2"):
        assert d7[k] == pytest.approx(d1[k], rel=1e-9), k
    assert d7["area"] == pytest.approx(7 * d1["area"], rel=1e-9)


def test_batch_matches_single():
    rng = np.random.default_rng(11)
    loops = [random_periodic(rng, 256, 8) for _ in range(3)]
    batch = loop_descriptors(np.array([p for p, _ in loops]), np.array([q for _, q in loops]))
    for i, (p, q) in enumerate(loops):
        single = trajectory_descriptors(p, q)
        for k, val in single.items():
            assert batch[k][i] == pytest.approx(val, rel=1e-12, abs=1e-15)


def test_descriptor_change_kinds():
    assert descriptor_change(2.0, 2.02, "ratio") == pytest.approx(0.01)
    assert descriptor_change(0.001, 0.006, "difference") == pytest.approx(0.005)
    # An orientation near the wrap point: -pi/2 + 0.01 and pi/2 - 0.01 differ by 0.02 rad.
    d = descriptor_change(-math.pi / 2 + 0.01, math.pi / 2 - 0.01, "angle", math.pi)
    assert d == pytest.approx(0.02 / math.pi)
    with pytest.raises(ValueError):
        descriptor_change(1.0, 2.0, "angle")


def test_loop_without_area():
    # v proportional to x: a line traced back and forth. No region, no region moments.
    theta = 2 * math.pi * np.arange(64) / 64
    d = trajectory_descriptors(np.cos(theta), 2 * np.cos(theta))
    assert d["area"] < 1e-30 and d["compactness"] < 1e-30
    for k in ("major_axis", "minor_axis", "eccentricity", "orientation", "solidity"):
        assert math.isnan(d[k]), k


@pytest.mark.parametrize(
    ("p", "q", "match"),
    [
        (np.ones(10), np.arange(10.0), "does not vary"),
        (np.arange(10.0), np.arange(9.0), "equal length"),
        (np.array([0.0, 1, np.nan, 3]), np.arange(4.0), "NaN"),
        (np.arange(3.0), np.arange(3.0), "at least 4"),
    ],
)
def test_constant_unequal_nonfinite_or_short_loops_raise_value_error(p, q, match):
    with pytest.raises(ValueError, match=match):
        trajectory_descriptors(p, q)
