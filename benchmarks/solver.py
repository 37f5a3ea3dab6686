"""``python -m benchmarks.solver``: Fourier steady state against time integration.

Times ``simulate.steady_state`` (one complex solve per harmonic, then synthesis)
against ``simulate.time_domain`` with its defaults unchanged (``solve_ivp``
Radau, ``rtol = 1e-8``, its default absolute tolerances, the Jacobian passed)
for the same record: all 13 coordinates, ``duration`` seconds at ``fs``. The
integration starts on the periodic orbit (``q0``, ``qd0`` = the steady state at
``t0``), so both solve the same periodic motion; the agreement is the relative
RMS difference of the mean-removed displacement and of the acceleration at each
of P1 .. P7 along the point's own axis. The steady-state time is the best of
``repeats`` runs (it is short and noisy); the integration runs once.

Three more peers, timed in the same run (best of ``repeats``): numpy's inverse FFT of
the steady state's own output (the 39 signals q, qd, qdd as contiguous rows, ``irfft`` of
their ``rfft``, the FFT's best case; target: ``steady_state`` within 2x of it, the ratio
printed; also along axis 0 of the arrays as returned), the synthesis ``steady_state``
used before its block evaluation (the (N, H) sample-time basis of
``simulate.solve.harmonic_basis`` times the amplitudes), and the block synthesis it used
before its half-block one (``block_synthesis``: one real product ``(39 nb, 2H) @ (2H, L)``
over whole blocks), each with its largest relative RMS difference per signal from
``steady_state`` (target <= 1e-12). The harmonics do not fall on the FFT's bins (the
shaft frequency is not a multiple of ``1 / duration``), so the FFT is a yardstick of the
cost of 39 signals of N samples, not a way to compute them.

The acceleration of this model has a slowly decaying spectrum (the pressure
course has kinks, and the stiff, heavily damped interfaces pass force through
their dampers, so the acceleration harmonics fall only like 1/k above the last
mode). ``time_domain`` samples the whole spectrum, a truncated series does not, so
the acceleration is also compared with a steady state carrying ``OVERSAMPLE``
times more harmonics, computed at ``OVERSAMPLE * fs`` and decimated to the same
instants: that column separates truncation from solver error.
"""

from __future__ import annotations

import argparse
import math
import time
from collections.abc import Sequence

import numpy as np

import simulate
from pipelines.cli import run
from simulate.pressure import piston_orders
from simulate.solve import harmonic_amplitudes, harmonic_basis

PROG = "python -m benchmarks.solver"
#: Oversampling factor of the high-harmonic reference (harmonics and fs both multiplied).
OVERSAMPLE = 5


def _relative_rms(ref: np.ndarray, other: np.ndarray) -> float:
    """``rms(ref - other) / rms(ref)`` of the mean-removed signals [1]."""
    a = ref - ref.mean()
    b = other - other.mean()
    return float(np.sqrt(np.mean((a - b) ** 2) / np.mean(a**2)))


def _best_of(repeats: int, fn) -> tuple[float, object]:
    """The best wall time [s] of ``repeats`` calls of ``fn`` and its last result."""
    times, out = [], None
    for _ in range(repeats):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return min(times), out


def basis_synthesis(
    params: simulate.PumpParameters, fs: float, duration: float, harmonics: int, course: str
) -> np.ndarray:
    """q, qd, qdd (N, 39) as ``steady_state`` synthesised them before (the peer).

    The amplitudes, then ``Re(E A)`` on the (N, H) basis ``E = harmonic_basis(t)``
    (successive powers), 16384 samples at a time, all three derivatives in one product.
    """
    t = np.arange(int(round(fs * duration))) / fs
    orders = piston_orders(params.n, harmonics, mean=True)
    X = harmonic_amplitudes(params, orders, course=course)
    omega_k = orders * params.omega
    A = np.concatenate([X * ((1j * omega_k) ** d)[:, None] for d in (0, 1, 2)], axis=1)
    out = np.empty((t.size, A.shape[1]))
    for s in range(0, t.size, 16384):
        out[s : s + 16384] = (harmonic_basis(t[s : s + 16384], orders, params.omega) @ A).real
    return out


def block_synthesis(
    params: simulate.PumpParameters, fs: float, duration: float, harmonics: int, course: str
) -> np.ndarray:
    """q, qd, qdd (N, 39) by the block synthesis ``steady_state`` used before (the peer).

    Sample ``j = b L + l`` (``L = isqrt(N)``) factors as ``exp(i k omega b L / fs) exp(i k
    omega l / fs)``: one real product ``(39 nb, 2H) @ (2H, L)`` of the blocks' amplitudes
    (Re, Im interleaved) and the offsets' cosines and sines, twice the arithmetic of the
    half-block synthesis that replaced it.
    """
    n = int(round(fs * duration))
    k = piston_orders(params.n, harmonics, mean=True)
    X = harmonic_amplitudes(params, k, course=course)
    omega_k = k * params.omega
    B = np.concatenate([X * ((1j * omega_k) ** d)[:, None] for d in (0, 1, 2)], axis=1)
    M, H = B.shape[1], k.size
    L = max(1, math.isqrt(n))
    nb = -(-n // L)
    wide = np.longdouble
    two_pi = 2 * np.arccos(wide(-1))

    def cis(tau: np.ndarray) -> np.ndarray:  # exp(i k omega tau), the phase reduced in long double
        phase = np.outer(tau, k.astype(wide) * wide(params.omega))
        return np.exp(1j * np.fmod(phase, two_pi).astype(float))

    P = cis(np.arange(nb, dtype=wide) * wide(L) / wide(fs))  # (nb, H)
    W = cis(np.arange(L, dtype=wide) / wide(fs))  # (L, H)
    PB = np.empty((M, nb, H), dtype=complex)
    np.multiply(B.T[:, None, :], P[None, :, :], out=PB)
    WT = np.empty((2 * H, L))
    WT[0::2], WT[1::2] = W.real.T, -W.imag.T
    out = (PB.view(float).reshape(M * nb, 2 * H) @ WT).reshape(M, nb * L)[:, :n]
    return out.T


def _largest_difference(rows: np.ndarray, other: np.ndarray) -> float:
    """The largest relative RMS difference [1] over the columns of two (N, 39) arrays."""
    diff = rows - other
    return float(np.sqrt(np.mean(diff**2, axis=0) / np.mean(rows**2, axis=0)).max())


def _synthesis_peers(ss: simulate.Response, repeats: int, harmonics: int, course: str) -> dict:
    """The inverse-FFT and the old-synthesis peers of one steady state (see the module)."""
    rows = np.ascontiguousarray(np.concatenate([ss.q, ss.qd, ss.qdd], axis=1).T)  # (39, N)
    spectrum = np.fft.rfft(rows, axis=1)
    n = rows.shape[1]
    t_fft, _ = _best_of(repeats, lambda: np.fft.irfft(spectrum, n=n, axis=1))
    # the same on the three (N, 13) arrays as steady_state returns them (along axis 0)
    spectra = [np.fft.rfft(a, axis=0) for a in (ss.q, ss.qd, ss.qdd)]
    t_cols, _ = _best_of(repeats, lambda: [np.fft.irfft(z, n=n, axis=0) for z in spectra])
    t_old, old = _best_of(
        repeats, lambda: basis_synthesis(ss.params, ss.fs, n / ss.fs, harmonics, course)
    )
    t_block, block = _best_of(
        repeats, lambda: block_synthesis(ss.params, ss.fs, n / ss.fs, harmonics, course)
    )
    return {
        "irfft_s": t_fft,
        "irfft_columns_s": t_cols,
        "basis_synthesis_s": t_old,
        "basis_agreement": _largest_difference(old, rows.T),
        "block_synthesis_s": t_block,
        "block_agreement": _largest_difference(block, rows.T),
    }


def run_benchmark(
    params: simulate.PumpParameters | None = None,
    *,
    duration: float = 1.0,
    fs: float = 20000.0,
    harmonics: int = 400,
    course: str = "real",
    repeats: int = 5,
) -> dict:
    """Time both solvers on the same record and measure their agreement.

    Parameters
    ----------
    params : PumpParameters, optional
        The pump (default: Table 1).
    duration : float
        Record length [s].
    fs : float
        Sampling rate [Hz].
    harmonics : int
        Highest shaft order of the steady state [1].
    course : {"real", "theoretical"}
        Pressure course.
    repeats : int
        Runs of ``steady_state``; its best time is reported.

    Returns
    -------
    dict
        ``steady_state_s`` (best of ``repeats``) and ``time_domain_s`` [s],
        ``ratio`` [1], ``displacement_error`` and ``acceleration_error``
        (point -> relative RMS difference from ``time_domain`` [1]),
        ``acceleration_error_reference`` (the same for the steady state with
        ``OVERSAMPLE * harmonics``), ``samples``, ``repeats``, the integrator's
        statistics ``nfev``, ``njev``, ``nlu``, and the synthesis peers: ``irfft_s``
        (numpy's inverse FFT of the output as 39 contiguous rows, best of ``repeats``),
        ``irfft_columns_s`` (the same along axis 0 of q, qd, qdd as returned), ``basis_synthesis_s``
        (the former synthesis, best of ``repeats``) and ``basis_agreement`` (its largest
        relative RMS difference from ``steady_state`` over the 39 signals) [1], the same
        for the block synthesis used before the half-block one: ``block_synthesis_s``,
        ``block_agreement``.
    """
    params = params if params is not None else simulate.PumpParameters()
    if repeats < 1:
        raise ValueError(f"repeats must be >= 1, got {repeats!r}")
    best, ss = _best_of(
        repeats,
        lambda: simulate.steady_state(params, fs, duration, course=course, harmonics=harmonics),
    )
    peers = _synthesis_peers(ss, repeats, harmonics, course)
    t = time.perf_counter()
    td = simulate.time_domain(
        params, fs, duration, course=course, t0=float(ss.t[0]), q0=ss.q[0], qd0=ss.qd[0]
    )
    t_td = time.perf_counter() - t
    hi = simulate.steady_state(
        params,
        OVERSAMPLE * fs,
        duration,
        course=course,
        harmonics=OVERSAMPLE * harmonics,
        t0=float(ss.t[0]),
    )
    disp, acc, acc_hi = {}, {}, {}
    for name, point in simulate.POINTS.items():
        disp[name] = _relative_rms(
            ss.channel(name, point.axis, "displacement"),
            td.channel(name, point.axis, "displacement"),
        )
        a_td = td.channel(name, point.axis, "acceleration")
        acc[name] = _relative_rms(ss.channel(name, point.axis, "acceleration"), a_td)
        a_hi = hi.channel(name, point.axis, "acceleration")[::OVERSAMPLE][: len(a_td)]
        acc_hi[name] = _relative_rms(a_hi, a_td)
    return {
        "steady_state_s": best,
        **peers,
        "time_domain_s": t_td,
        "ratio": t_td / best,
        "displacement_error": disp,
        "acceleration_error": acc,
        "acceleration_error_reference": acc_hi,
        "samples": len(ss.t),
        "repeats": repeats,
        "harmonics": harmonics,
        "duration": duration,
        "fs": fs,
        **{k: td.info[k] for k in ("nfev", "njev", "nlu")},
    }


def report(result: dict) -> str:
    """The benchmark's printed summary."""
    r = result
    fft_ratio = r["steady_state_s"] / r["irfft_s"]
    fft_cols = r["steady_state_s"] / r["irfft_columns_s"]
    lines = [
        f"record: {r['duration']:g} s at {r['fs']:g} Hz ({r['samples']} samples), 13 DOF; "
        f"steady_state with shaft orders <= {r['harmonics']}",
        f"steady_state (Fourier series):  {r['steady_state_s'] * 1e3:10.2f} ms  "
        f"(best of {r['repeats']})",
        f"time_domain (Radau, rtol 1e-8): {r['time_domain_s'] * 1e3:10.2f} ms  "
        f"(one run; {r['nfev']} rhs evaluations, {r['nlu']} LU decompositions)",
        f"speed-up: {r['ratio']:.0f}x  (target >= 1000x: "
        f"{'met' if r['ratio'] >= 1000 else 'NOT met'})",
        f"numpy irfft of its output (39 x {r['samples']}): {r['irfft_s'] * 1e3:8.2f} ms  "
        f"(best of {r['repeats']}); steady_state / irfft = {fft_ratio:.2f}  (target <= 2: "
        f"{'met' if fft_ratio <= 2 else 'NOT met'}); along axis 0 of q, qd, qdd as returned: "
        f"{r['irfft_columns_s'] * 1e3:.2f} ms, ratio {fft_cols:.2f}",
        f"former basis synthesis (N x H basis): {r['basis_synthesis_s'] * 1e3:8.2f} ms  "
        f"(best of {r['repeats']}; {r['basis_synthesis_s'] / r['steady_state_s']:.2f}x "
        f"steady_state); relative RMS difference {r['basis_agreement']:.1e}  (target <= "
        f"1e-12: {'met' if r['basis_agreement'] <= 1e-12 else 'NOT met'})",
        f"former block synthesis (39 nb x 2H @ 2H x L): {r['block_synthesis_s'] * 1e3:8.2f} ms  "
        f"(best of {r['repeats']}; {r['block_synthesis_s'] / r['steady_state_s']:.2f}x "
        f"steady_state, {r['block_synthesis_s'] / r['irfft_s']:.2f}x irfft); relative RMS "
        f"difference {r['block_agreement']:.1e}  (target <= 1e-12: "
        f"{'met' if r['block_agreement'] <= 1e-12 else 'NOT met'})",
        "agreement with time_domain (relative RMS difference of the mean-removed signals "
        "along each point's axis):",
        f"  point   displacement   acceleration   acceleration, {OVERSAMPLE * r['harmonics']} "
        "harmonics",
    ]
    keys = ("displacement_error", "acceleration_error", "acceleration_error_reference")
    for name in r["displacement_error"]:
        channel = simulate.channel_name(name, simulate.POINTS[name].axis)
        lines.append(f"  {channel:>5}" + "".join(f"   {r[k][name]:12.3e}" for k in keys))
    lines.append("  worst" + "".join(f"   {max(r[k].values()):12.3e}" for k in keys))
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; see ``--help``."""
    ap = argparse.ArgumentParser(
        prog=PROG,
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument("--duration", type=float, default=1.0, help="record length [s] (default 1.0)")
    ap.add_argument("--fs", type=float, default=20000.0, help="sampling rate [Hz] (default 20000)")
    ap.add_argument(
        "--harmonics",
        type=int,
        default=400,
        help="highest shaft order of the steady state (default 400)",
    )
    ap.add_argument(
        "--course", choices=simulate.COURSES, default="real", help="pressure course (default real)"
    )
    ap.add_argument(
        "--repeats", type=int, default=5, help="steady_state runs, best time reported (default 5)"
    )
    args = ap.parse_args(argv)
    print(
        report(
            run_benchmark(
                duration=args.duration,
                fs=args.fs,
                harmonics=args.harmonics,
                course=args.course,
                repeats=args.repeats,
            )
        )
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(run(main, prog=PROG))
