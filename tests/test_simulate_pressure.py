"""Pressure courses of Fig. 4 and their exact Fourier series."""

import math

import numpy as np
import pytest

from simulate import COURSES, PumpParameters, pressure_course, pressure_fourier
from simulate.pressure import ALL_COURSES, load_sum_harmonics, load_sums

P = PumpParameters()
DEG = math.pi / 180


@pytest.mark.parametrize("course", ALL_COURSES)
def test_course_is_continuous_and_periodic(course):
    a = np.linspace(-3 * math.pi, 3 * math.pi, 400001)
    p = pressure_course(a, P, course)
    # Largest slope is a ramp: (p1 + dp - p0)/ramp_width (pi/2 times that at the middle of a
    # raised-cosine ramp, "ported", still below 2x); one step of the grid moves by at most
    # slope * step (plus ringing), so a jump larger than 2x that would be a discontinuity.
    step = a[1] - a[0]
    slope = (P.p1 + P.dp) / P.ramp_width
    assert np.abs(np.diff(p)).max() < 2 * slope * step
    np.testing.assert_allclose(pressure_course(a + 2 * math.pi, P, course), p, atol=1e-6)


def test_theoretical_course_levels_and_ramps_of_fig_4a():
    pc = lambda deg: float(pressure_course(np.array([deg * DEG]), P, "theoretical")[0])  # noqa: E731
    assert pc(0.0) == pytest.approx(P.p1)  # delivery while |alpha| < 90 deg
    assert pc(180.0) == pytest.approx(P.p0)  # suction
    assert pc(-90.0) == pytest.approx((P.p0 + P.p1) / 2)  # ramps centred on the dead centres
    assert pc(90.0) == pytest.approx((P.p0 + P.p1) / 2)
    assert pc(-95.0) == pytest.approx(P.p0) and pc(-85.0) == pytest.approx(P.p1)


def test_ported_course_has_smooth_ramps_and_the_port_ripple_on_delivery():
    pc = lambda deg: float(pressure_course(np.array([deg * DEG]), P, "ported")[0])  # noqa: E731
    assert pc(-95.0) == pytest.approx(P.p0)  # suction flat
    assert pc(-90.0) == pytest.approx((P.p0 + P.p1 + P.dp) / 2)  # raised cosine: half way
    assert pc(-85.0) == pytest.approx(P.p1 + P.dp)  # the ramp ends on the ripple's crest
    for x in (3.0, 17.0, 40.0, 120.0):  # delivery: p1 + dp cos(n x), x since the ramp ended
        assert pc(-85.0 + x) == pytest.approx(P.p1 + P.dp * math.cos(P.n * x * DEG))
    # Raised-cosine ramps have zero slope where they start (a finite difference of 1e-4 deg
    # sees a slope of (p1 + dp) pi^2 / (2 w^2) * 1e-4 deg, far below a linear ramp's).
    h = 1e-4 * DEG
    linear_slope = (P.p1 + P.dp - P.p0) / P.ramp_width
    assert abs(pc(-95.0 + 1e-4) - pc(-95.0)) / h < 1e-2 * linear_slope


def test_the_twin_known_courses_stay_those_of_fig_4():
    assert COURSES == ("theoretical", "real") and ALL_COURSES == (*COURSES, "ported")
    with pytest.raises(ValueError, match="course must be one of"):
        pressure_course(np.zeros(1), P, "ideal")


def test_real_course_overshoot_and_ringing_of_fig_4b():
    pc = lambda deg: float(pressure_course(np.array([deg * DEG]), P, "real")[0])  # noqa: E731
    assert pc(-85.0) == pytest.approx(P.p1 + P.dp)  # rising ramp ends on p1 + dp
    # one ringing period (20 deg) later: p1 + dp exp(-20/15)
    assert pc(-65.0) == pytest.approx(P.p1 + P.dp * math.exp(-20 / 15))
    # the falling ramp ends on p0 - a
    assert pc(95.0) == pytest.approx(P.p0 - min(P.dp, P.p0), abs=1e-6)
    a = np.linspace(-math.pi, math.pi, 100001)
    assert pressure_course(a, P, "real").min() >= -1e-9  # never a negative absolute pressure


@pytest.mark.parametrize("course", ALL_COURSES)
def test_exact_fourier_coefficients_match_a_dense_fft(course):
    # Independent check: the rectangle rule on 2^18 samples of a continuous, piecewise smooth
    # periodic function has aliasing error ~ c_{m+N}, below 1e-6 of p1 for m <= 400.
    N = 2**18
    a = 2 * math.pi * np.arange(N) / N
    c_fft = np.fft.fft(pressure_course(a, P, course)) / N
    m = np.arange(0, 401)
    np.testing.assert_allclose(pressure_fourier(P, m, course), c_fft[m], atol=1e-6 * P.p1)
    # Negative orders are the conjugates.
    np.testing.assert_allclose(pressure_fourier(P, -m, course), np.conj(c_fft[m]), atol=1e-6 * P.p1)


@pytest.mark.parametrize("course", ALL_COURSES)
def test_series_reconstructs_the_course(course):
    a = np.linspace(0, 2 * math.pi, 5001)
    exact = pressure_course(a, P, course)
    errors = []
    for M in (250, 1000, 4000):
        m = np.arange(1, M + 1)
        c = pressure_fourier(P, m, course)
        series = pressure_fourier(P, [0], course).real + 2 * (np.exp(1j * np.outer(a, m)) @ c).real
        errors.append(np.abs(series - exact).max())
    # Kinks (no jumps) give coefficients ~ 1/m^2 and a uniform error ~ 1/M: it must fall ~4x per
    # 4x harmonics, and reach below 0.1 % of p1 at M = 4000.
    assert errors[0] > errors[1] > errors[2]
    assert errors[2] < 1e-3 * P.p1


@pytest.mark.parametrize("course", ["theoretical", "real"])
def test_identical_pistons_excite_only_multiples_of_n(course):
    T = 2 * math.pi / P.omega
    N = P.n * 2**11  # a multiple of n: every piston's samples fall on the same angle grid
    t = T * np.arange(N) / N
    S = load_sums(t, P, course)  # direct sum over the 7 pistons
    spec = np.abs(np.fft.rfft(S, axis=0)) / N
    k = np.arange(spec.shape[0])
    on = spec[k % P.n == 0][:30].max(axis=0)
    off = spec[k % P.n != 0][:200].max(axis=0)
    assert np.all(off < 1e-12 * on)  # round-off only
    # The closed form agrees with the direct sums at the piston orders (same aliasing bound).
    kk = np.arange(0, 141, P.n)
    H = load_sum_harmonics(P, kk, course)
    fft = np.fft.fft(S, axis=0)[kk] / N
    np.testing.assert_allclose(H, fft, atol=1e-6 * P.p1 * P.A * P.n)
    assert np.all(load_sum_harmonics(P, [1, 3, 8, 13], course) == 0)


def test_mean_axial_force_is_the_mean_pressure_times_piston_area():
    S0 = load_sum_harmonics(P, [0], "theoretical")[0, 0].real
    # Theoretical course: half a revolution at p1, half at p0 (the linear ramps are symmetric).
    assert S0 == pytest.approx(P.n * P.A * (P.p0 + P.p1) / 2, rel=1e-12)


def test_unknown_course():
    with pytest.raises(ValueError, match="course"):
        pressure_course(np.zeros(3), P, "measured")
