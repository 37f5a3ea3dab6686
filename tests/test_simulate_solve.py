"""Harmonic (Fourier series and superposition) solution against analytic and independent results."""

import math

import numpy as np
import pytest
import scipy.linalg

from simulate import (
    POINTS,
    PumpParameters,
    assemble,
    frf,
    harmonic_amplitudes,
    harmonic_response,
    modes,
    steady_state,
    swash_plate_wear,
    time_domain,
)
from simulate.matrices import swash_plate
from simulate.pressure import load_sum_harmonics, load_sums

P = PumpParameters()
PTS = list(POINTS)


def test_one_dof_oscillator_resonance_is_analytic():
    m, k, zeta = 2.0, 8.0e6, 0.02
    c = 2 * zeta * math.sqrt(k * m)
    wn = math.sqrt(k / m)
    Om = np.linspace(0.5 * wn, 1.5 * wn, 20001)
    X = np.array([harmonic_response([[m]], [[c]], [[k]], [1.0], w)[0] for w in Om])
    analytic = 1.0 / np.sqrt((k - m * Om**2) ** 2 + (c * Om) ** 2)
    np.testing.assert_allclose(np.abs(X), analytic, rtol=1e-12)
    # Displacement resonance at wn sqrt(1 - 2 zeta^2), peak 1 / (2 zeta k sqrt(1 - zeta^2));
    # the grid step (5e-5 wn) bounds the location error.
    i = np.argmax(np.abs(X))
    assert Om[i] == pytest.approx(wn * math.sqrt(1 - 2 * zeta**2), abs=Om[1] - Om[0])
    assert np.abs(X).max() == pytest.approx(1 / (2 * zeta * k * math.sqrt(1 - zeta**2)), rel=1e-6)
    # Phase: -90 deg at the undamped natural frequency.
    Xn = harmonic_response([[m]], [[c]], [[k]], [1.0], wn)[0]
    assert np.angle(Xn) == pytest.approx(-math.pi / 2, abs=1e-12)


def test_zero_frequency_limit_is_the_static_solution():
    S = assemble(P)
    Q0 = S.B @ load_sum_harmonics(P, [0], "real")[0].real
    static = np.linalg.solve(S.K, Q0)
    X0 = harmonic_response(S.M, S.C + S.G, S.K, Q0, 0.0)
    # The pressure forces are internal, so the shell's static deflection is zero: compare with an
    # absolute tolerance at round-off of the largest coordinate.
    tol = dict(rtol=1e-12, atol=1e-12 * np.abs(static).max())
    np.testing.assert_allclose(X0.real, static, **tol)
    assert np.abs(static[:5]).max() < 1e-12 * np.abs(static).max()
    r = steady_state(P, 20000, 0.2)
    # The mean over whole periods (T/n) of the periodic response is the k = 0 term only.
    Tn = 2 * math.pi / (P.n * P.omega)
    N = int(round(8 * Tn * r.fs))
    np.testing.assert_allclose(r.amplitudes[0].real, static, **tol)
    # Sampled mean over ~8 periods (N not an exact multiple: bound is period fraction).
    assert np.abs(r.q[:N].mean(0) - static).max() < 0.05 * np.abs(r.q - static).max()


@pytest.mark.parametrize("course", ["real", "theoretical"])
def test_harmonic_solution_satisfies_the_ode(course):
    S = assemble(P)
    r = steady_state(P, 20000, 0.05, course=course, harmonics=196)
    # Rebuild the (truncated) load from the same harmonics and form the residual.
    k = r.orders
    Qk = load_sum_harmonics(P, k, course) @ S.B.T * np.where(k == 0, 1, 2)[:, None]
    Q = (np.exp(1j * np.outer(r.t, k * P.omega)) @ Qk).real
    res = r.qdd @ S.M.T + r.qd @ (S.C + S.G).T + r.q @ S.K.T - Q
    scale = np.abs(r.q @ S.K.T).max()
    # Round-off of the complex solves and the synthesis only: ~1e-12 of the elastic forces.
    assert np.abs(res).max() < 1e-9 * scale


def test_only_piston_orders_appear_in_the_response():
    r = steady_state(P, 20000, 0.1, harmonics=400)
    assert set(r.orders % P.n) == {0}
    # Over exactly one revolution sampled on a grid that is a multiple of n, the DFT of the
    # motion of each coordinate has energy only at multiples of n.
    Trev = 2 * math.pi / P.omega
    N = P.n * 300
    rr = steady_state(P, N / Trev, Trev, harmonics=400)
    spec = np.abs(np.fft.rfft(rr.q - rr.q.mean(0), axis=0))
    k = np.arange(spec.shape[0])
    assert spec[k % P.n != 0].max() < 1e-10 * spec[k % P.n == 0].max()


@pytest.fixture(scope="module", params=["real", "theoretical"])
def integration(request):
    """0.1 s of time_domain started on the periodic orbit (Radau, rtol 1e-8)."""
    course = request.param
    fs, dur = 20000.0, 0.1
    orbit = steady_state(P, fs, dur, course=course, harmonics=400)
    td = time_domain(P, fs, dur, course=course, q0=orbit.q[0], qd0=orbit.qd[0])
    return course, fs, dur, td


def _rel_rms(a, b):
    a = a - a.mean(0)
    b = b - b.mean(0)
    return float(np.sqrt(((a - b) ** 2).sum() / (b**2).sum()))


def test_steady_state_agrees_with_independent_time_integration(integration):
    course, fs, dur, td = integration
    errors = {}
    for H in (100, 200, 400):
        ss = steady_state(P, fs, dur, course=course, harmonics=H)
        errors[H] = [
            _rel_rms(ss.point(p, "displacement"), td.point(p, "displacement")) for p in PTS
        ]
    # Truncating the series is the dominant error: it must fall as harmonics grow...
    for j in range(len(PTS)):
        assert errors[100][j] > errors[200][j] > errors[400][j]
    # ...and with 400 harmonics every point agrees to 1e-3 (measured: ~1e-4 at worst, P3/P6).
    assert max(errors[400]) < 1e-3


def test_time_domain_pressure_comes_from_the_course(integration):
    course, fs, dur, td = integration
    # The integrator's acceleration is consistent with the direct piston sums (not a series).
    S = assemble(P)
    Q = load_sums(td.t, P, course) @ S.B.T
    res = td.qdd @ S.M.T + td.qd @ (S.C + S.G).T + td.q @ S.K.T - Q
    assert np.abs(res).max() < 1e-9 * np.abs(Q).max()


def test_time_domain_from_rest_is_not_yet_periodic():
    """The bolt modes decay over ~10 s: from rest, 0.05 s is far from the steady state."""
    fs, dur = 20000.0, 0.05
    td = time_domain(P, fs, dur, rtol=1e-6)
    ss = steady_state(P, fs, dur, harmonics=400)
    assert _rel_rms(ss.point("P1", "displacement"), td.point("P1", "displacement")) > 1e-2


def _rigid_interface_amplitudes(params, orders):
    """Independent limit: project the equations on the null space of the shoe/plate constraints."""
    S = assemble(params)
    A = np.array([c.a for c in swash_plate(params)])  # the three Sw brackets of eqs. (1)-(13)
    T = scipy.linalg.null_space(A)  # 13 x 10
    Qk = load_sum_harmonics(params, orders, "real") @ S.B.T
    X = []
    for k, Q in zip(orders, Qk, strict=True):
        Om = k * params.omega
        Mr, Cr, Kr = (T.T @ B @ T for B in (S.M, S.C + S.G, S.K))  # Sw terms vanish here
        X.append(T @ np.linalg.solve(Kr - Om**2 * Mr + 1j * Om * Cr, T.T @ Q))
    return np.array(X)


def test_wear_limit_equals_the_rigid_shoe_plate_interface():
    orders = np.arange(0, 201, P.n)
    rigid = _rigid_interface_amplitudes(P, orders)
    errs = {}
    for factor in (1.0, 100.0, 1e4):
        X = (
            harmonic_amplitudes(swash_plate_wear(P, factor), orders)
            / np.where(orders == 0, 1, 2)[:, None]
        )
        e = []
        for name in ("P1", "P4", "P7"):
            pt = POINTS[name]
            T = pt.kinematics(P)["xyz".index(pt.axis)]
            acc = (X[1:] @ T) * (orders[1:] * P.omega) ** 2  # mean-removed acceleration
            ref = (rigid[1:] @ T) * (orders[1:] * P.omega) ** 2
            e.append(np.sqrt((np.abs(acc - ref) ** 2).sum() / (np.abs(ref) ** 2).sum()))
        errs[factor] = e
    # The response converges to the limit as 1/factor (measured ~1e-5 at 1e4)...
    assert max(errs[1e4]) < 1e-3
    # ...and wear really moves it: at no wear the motion differs from the limit by percents.
    assert min(errs[1.0]) > 1e-2
    assert all(a > b for a, b in zip(errs[100.0], errs[1e4], strict=True))


def test_response_shapes_and_time_base():
    r = steady_state(P, 10000, 0.0123, t0=0.5, harmonics=196)
    N = round(10000 * 0.0123)
    assert r.q.shape == r.qd.shape == r.qdd.shape == (N, 13)
    np.testing.assert_allclose(r.t, 0.5 + np.arange(N) / 10000)
    assert r.point("P7").shape == (N, 3)
    np.testing.assert_allclose(r.channel("P1", "x", "velocity"), r.point("P1", "velocity")[:, 0])
    with pytest.raises(ValueError, match="unknown measurement point"):
        r.point("P9")
    with pytest.raises(ValueError, match="quantity"):
        r.point("P1", "jerk")


def test_t0_shifts_the_periodic_solution():
    a = steady_state(P, 20000, 0.01, t0=0.0123)
    b = steady_state(P, 20000, 0.02)
    np.testing.assert_allclose(a.q[:10], steady_state(P, 20000, 0.01, t0=0.0123).q[:10])
    # Shifting t0 by one revolution leaves the samples unchanged (periodic steady state).
    c = steady_state(P, 20000, 0.01, t0=2 * math.pi / P.omega)
    d = steady_state(P, 20000, 0.01, t0=0.0)
    np.testing.assert_allclose(c.q, d.q, rtol=1e-9, atol=1e-9 * np.abs(d.q).max())
    assert b.q.shape[0] == 400


def test_harmonics_must_stay_below_nyquist():
    with pytest.raises(ValueError, match="Nyquist"):
        steady_state(P, 5000, 0.1, harmonics=200)  # 200 * 24.99 Hz = 4998 Hz >= 2500 Hz
    steady_state(P, 20000, 0.01, harmonics=400)  # 9995 Hz < 10 kHz is allowed
    with pytest.raises(ValueError, match="fs"):
        steady_state(P, -1.0, 0.1)
    with pytest.raises(ValueError, match="duration"):
        steady_state(P, 20000, 0.0)


def test_frf_peaks_at_a_lightly_damped_mode_and_matches_the_harmonic_solve():
    m = modes(P)
    f_mode = m.lightly_damped(0.01)[2]  # the ~790 Hz shell mode
    f = np.linspace(0.97 * f_mode, 1.03 * f_mode, 3001)
    H = frf(P, f, point="P7", axis="z", load="tilt_y", quantity="displacement")
    assert abs(f[np.argmax(np.abs(H))] - f_mode) < 0.002 * f_mode
    S = assemble(P)
    X = harmonic_response(S.M, S.C + S.G, S.K, S.B[:, 2], 2 * math.pi * 500.0)
    T = POINTS["P7"].kinematics(P)[2]
    h500 = frf(P, [500.0], point="P7", axis="z", load="tilt_y", quantity="acceleration")[0]
    assert h500 == pytest.approx(-((2 * math.pi * 500.0) ** 2) * (T @ X), rel=1e-12)


@pytest.mark.parametrize(
    "fs, duration, harmonics, t0",
    [(20000.0, 1.0, 400, 0.0), (20000.0, 1.0, 200, 0.0123), (5000.0, 0.37, 98, -0.5)],
)
def test_steady_state_agrees_with_the_basis_synthesis_to_1e_12(fs, duration, harmonics, t0):
    # The kept reference: the series evaluated directly on the (N, H) sample-time basis
    # (simulate.solve.harmonic_basis, what steady_state computed before its block
    # synthesis). Both round the phase k omega t (~1e-16 of t each, the reference more):
    # they agree to ~5e-13 of the RMS over the first seconds.
    from simulate.solve import harmonic_basis

    r = steady_state(P, fs, duration, harmonics=harmonics, t0=t0)
    E = harmonic_basis(r.t, r.orders, P.omega)
    omega_k = r.orders * P.omega
    for d, got in enumerate((r.q, r.qd, r.qdd)):
        ref = (E @ (r.amplitudes * ((1j * omega_k) ** d)[:, None])).real
        assert got.shape == ref.shape == (r.t.size, 13)
        rel = np.sqrt(np.mean((got - ref) ** 2, axis=0) / np.mean(ref**2, axis=0))
        assert rel.max() < 1e-12, (d, rel.max())
