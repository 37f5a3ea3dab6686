"""Drift-free integration by synchronous averaging (features.integrate)."""

import math

import numpy as np
import pytest

from features.integrate import (
    complete_revolutions,
    integrate_orders,
    synchronous_average,
    synchronous_fit,
    synchronous_orders,
    synthesize_revolution,
)

FS = 20000.0
F0 = 157.0 / (2 * math.pi)  # the pump's shaft frequency [Hz], not a divisor of fs


def multi_harmonic(orders, amps, phases, n=20000, offset=0.0):
    """x = offset + sum A_k cos(k Omega t + phi_k) [m/s^2] and its exact order amplitudes."""
    t = np.arange(n) / FS
    x = offset + sum(
        a * np.cos(k * 2 * math.pi * F0 * t + p)
        for k, a, p in zip(orders, amps, phases, strict=True)
    )
    return x, np.asarray(amps) * np.exp(1j * np.asarray(phases))


def test_recovers_displacement_and_velocity_amplitudes():
    # A known acceleration with lines at piston orders spanning 7 ... 196 and a strong
    # high order next to a weak low one (the case where leakage, amplified by 1/k^2,
    # would hurt), plus a gravity-sized offset that must not cause any drift.
    rng = np.random.default_rng(3)
    orders = np.array([7, 14, 21, 42, 98, 196])
    amps = np.array([0.002, 0.01, 0.004, 0.02, 0.006, 0.05])
    phases = rng.uniform(-math.pi, math.pi, orders.size)
    acc, exact = multi_harmonic(orders, amps, phases, offset=9.81)
    c, R = synchronous_orders(acc, FS, F0, 200)
    assert R == complete_revolutions(acc.size, FS, F0) == 24
    Om = 2 * math.pi * F0 * orders
    v = integrate_orders(c, F0, 1)[orders]
    x = integrate_orders(c, F0, 2)[orders]
    # The least-squares fit is exact up to the round-off of a 20000-point chirp-z transform
    # (~1e-12 of the largest line, 0.05 here, i.e. ~1e-10 of the weakest): 1e-9 relative.
    np.testing.assert_allclose(np.abs(v), amps / Om, rtol=1e-9)
    np.testing.assert_allclose(np.abs(x), amps / Om**2, rtol=1e-9)
    # Phases: v = a / (i k Omega) lags by 90 degrees, x = -a / (k Omega)^2.
    np.testing.assert_allclose(v, exact / (1j * Om), rtol=1e-9)
    np.testing.assert_allclose(x, -exact / Om**2, rtol=1e-9)
    assert integrate_orders(c, F0, 2)[0] == 0  # order 0 dropped: the documented high-pass
    assert abs(c[0].real - 9.81) < 1e-9  # c_0 is the mean


def test_time_domain_loop_matches_analytic_displacement():
    orders, amps, phases = [7, 14], [0.01, 0.004], [0.3, -1.2]
    acc, _ = multi_harmonic(orders, amps, phases)
    c, _ = synchronous_orders(acc, FS, F0, 50)
    S = 512
    x = synthesize_revolution(integrate_orders(c, F0, 2), S)
    theta = 2 * math.pi * np.arange(S) / S
    exact = sum(
        -a / (k * 2 * math.pi * F0) ** 2 * np.cos(k * theta + p)
        for k, a, p in zip(orders, amps, phases, strict=True)
    )
    # Relative to the peak displacement; same 1e-6 margin as above.
    assert np.max(np.abs(x - exact)) < 1e-6 * np.max(np.abs(exact))


def test_rejects_leakage_between_orders():
    # A single strong order must not appear at order 7 (amplified 784x by the double
    # integration), neither one inside the returned band (196) nor one above it (300,
    # below Nyquist, still in the least-squares model): below 1e-10 of its amplitude
    # (round-off of the transform is ~1e-12).
    for k in (196, 300):
        acc, _ = multi_harmonic([k], [1.0], [0.0])
        c, _ = synchronous_orders(acc, FS, F0, 200)
        assert abs(c[7]) < 1e-10
        if k <= 200:
            assert abs(abs(c[196]) - 1.0) < 1e-10


def test_exact_synchronous_average_recovers_known_orders_to_1e_9():
    """The least-squares fit of every order: a signal of shaft orders is recovered exactly."""
    rng = np.random.default_rng(11)
    f0 = 25.137  # a speed whose revolutions do not hold a whole number of samples
    n = 20000
    t = np.arange(n) / FS
    orders = np.array([0, 1, 2, 3, 7, 13, 14, 21, 50, 98, 196, 199])
    coef = rng.normal(size=orders.size) + 1j * rng.normal(size=orders.size)
    coef[0] = coef[0].real + 3.0
    x = sum(
        (a * np.exp(1j * k * 2 * math.pi * f0 * t)).real for k, a in zip(orders, coef, strict=True)
    )
    fit = synchronous_fit(np.vstack([x, 2 * x]), FS, f0, 200)
    want = np.zeros(201, dtype=complex)
    want[orders] = coef
    # Round-off of the transform (~1e-12 of the signal): 1e-9 absolute on unit amplitudes.
    np.testing.assert_allclose(fit.coefficients[0], want, rtol=0, atol=1e-9)
    np.testing.assert_allclose(fit.coefficients[1], 2 * want, rtol=0, atol=2e-9)
    assert fit.revolutions == 25 and fit.samples == math.ceil(25 * FS / f0)
    # Every order below Nyquist minus two bins is in the model.
    assert fit.fitted_orders == math.floor((FS / 2 - 2 / (fit.samples / FS)) / f0)
    # Nothing but orders: the residual is a numerical floor (<1e-5 of the signal's RMS).
    assert np.all(fit.noise_rms < 1e-5 * np.std(x))


def test_white_noise_keeps_2L_plus_1_over_n_of_its_power():
    """A projection of rank 2L + 1 on n samples keeps (2L + 1) / n of white noise's power."""
    rng = np.random.default_rng(5)
    sigma, n_rec = 0.3, 40
    e = sigma * rng.standard_normal((n_rec, 20000))
    fit = synchronous_fit(e, FS, F0, 200)
    n, L = fit.samples, fit.fitted_orders
    # Power of the fitted part of each row from the residual: ||fit||^2 = ||e||^2 - resid.
    seg = e[:, :n]
    resid = fit.noise_rms**2 * (n - 2 * L - 1)
    ratio = (np.sum(seg**2, axis=1) - resid) / np.sum(seg**2, axis=1)
    # Each row's fitted power is sigma^2 chi^2 with 2L + 1 = ~770 degrees of freedom: the
    # mean of 40 ratios has relative SD sqrt(2 / 770 / 40) = 0.8 %; allow 4 sigma.
    assert np.mean(ratio) == pytest.approx((2 * L + 1) / n, rel=0.032)
    # The residual is the noise level (dof-corrected): the 40 estimates average to sigma
    # within 4 x their SD (sqrt(1 / (2 (n - 2L - 1)) / 40) = 0.08 %).
    assert np.mean(fit.noise_rms) == pytest.approx(sigma, rel=0.0035)
    # Each one-sided coefficient carries noise of variance 4 sigma^2 / n (coefficient_sd):
    # 40 x 200 coefficients estimate its RMS to 0.4 % (SD); allow 4 sigma.
    c = fit.coefficients[:, 1:]
    assert np.sqrt(np.mean(np.abs(c) ** 2)) == pytest.approx(2 * sigma / math.sqrt(n), rel=0.016)
    assert np.mean(fit.coefficient_sd) == pytest.approx(2 * sigma / math.sqrt(n), rel=0.0035)


def test_channels_are_independent():
    a, _ = multi_harmonic([7, 21], [1.0, 0.3], [0.0, 1.0])
    b, _ = multi_harmonic([14], [2e-3], [0.5])  # a much weaker channel beside a strong one
    c2, _ = synchronous_orders(np.vstack([a, b, a]), FS, F0, 40)
    ca, _ = synchronous_orders(a, FS, F0, 40)
    cb, _ = synchronous_orders(b, FS, F0, 40)
    # Pairs of channels share a complex transform; the cross-talk is the rounding of a
    # 20000-point FFT, about 1e-12 of the stronger channel (amplitude 1 here): 1e-11.
    np.testing.assert_allclose(c2[0], ca, rtol=0, atol=1e-11)
    np.testing.assert_allclose(c2[1], cb, rtol=0, atol=1e-11)
    np.testing.assert_allclose(c2[2], ca, rtol=0, atol=1e-11)


def test_synchronous_average_is_the_averaged_revolution():
    acc, _ = multi_harmonic([3, 5], [1.0, 0.5], [0.0, 0.7])
    avg, R = synchronous_average(acc, FS, F0, samples_per_rev=64, max_order=10)
    theta = 2 * math.pi * np.arange(64) / 64
    np.testing.assert_allclose(avg, np.cos(3 * theta) + 0.5 * np.cos(5 * theta + 0.7), atol=1e-10)
    assert R == 24


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"fs": FS, "shaft_hz": F0, "max_order": 500}, "too low for shaft order 500"),
        ({"fs": FS, "shaft_hz": 0.5, "max_order": 10}, "complete revolutions"),
        ({"fs": -1.0, "shaft_hz": F0, "max_order": 10}, "fs must be"),
        ({"fs": FS, "shaft_hz": float("nan"), "max_order": 10}, "shaft_hz must be"),
        ({"fs": FS, "shaft_hz": F0, "max_order": 0}, "max_order"),
    ],
)
def test_bad_arguments(kwargs, match):
    acc, _ = multi_harmonic([7], [1.0], [0.0])
    with pytest.raises(ValueError, match=match):
        synchronous_orders(acc, kwargs["fs"], kwargs["shaft_hz"], kwargs["max_order"])


def test_non_finite_samples():
    acc, _ = multi_harmonic([7], [1.0], [0.0])
    acc[100] = np.inf
    with pytest.raises(ValueError, match="NaN or infinite"):
        synchronous_orders(acc, FS, F0, 20)


def test_synthesize_needs_enough_samples():
    with pytest.raises(ValueError, match="exceed"):
        synthesize_revolution(np.ones(11, dtype=complex), 20)
