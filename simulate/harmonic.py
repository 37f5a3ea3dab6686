"""Batched harmonic solves, and a harmonic series synthesised at uniform samples.

``solve_dynamic``: ``X = Z(Om)^-1 F`` for many frequencies and settings at once.

``simulate.solve.solve_harmonics`` assembles ``Z = K - Om^2 M + i Om (C + G)``
(``dynamic_stiffness``) for one system and solves one right-hand side per harmonic. A
model that varies the system (a wear factor, another element's change) or reads the
response at channels by the adjoint wants the same solve on a stack of dynamic
stiffnesses and with several right-hand sides: ``solve_dynamic`` is that solve, with
``solve_harmonics``' checks (a singular ``Z``, a non-finite response), and
``adjoint_rows`` the rows ``T Z^-1`` of a channel reading. ``synthesize_uniform``: a
series ``sum_k Re(A_k exp(i k omega t))`` and its two derivatives at ``t0 + j / fs``
(``simulate.steady_state``'s synthesis), in half-blocks of two real matrix products.
"""

from __future__ import annotations

import math

import numpy as np


def _at(omega: np.ndarray | None) -> str:
    if omega is None:
        return "one of the harmonics"
    w = np.asarray(omega, dtype=float)
    return f"omega = {float(w)!r} rad/s" if w.ndim == 0 else f"one of omega = {w.tolist()} rad/s"


def solve_dynamic(Z: np.ndarray, F: np.ndarray, omega: np.ndarray | None = None) -> np.ndarray:
    """``X = Z^-1 F``, one LU solve (no inverse) per dynamic stiffness of a stack.

    Parameters
    ----------
    Z : ndarray, shape (..., m, m)
        Complex dynamic stiffnesses [N/m] (``simulate.solve.dynamic_stiffness``), any
        leading axes (harmonics, settings).
    F : ndarray, shape (..., m, r)
        Right-hand sides [N], ``r`` columns per matrix; leading axes broadcast with ``Z``'s.
    omega : ndarray, optional
        The angular frequencies [rad/s], only to name them in an error.

    Returns
    -------
    numpy.ndarray
        Complex, shape (..., m, r) [m].

    Raises
    ------
    ValueError
        If a ``Z`` is singular or the result is not finite (a harmonic on an undamped
        mode), as ``simulate.solve.solve_harmonics``.
    """
    try:
        X = np.linalg.solve(Z, F)
    except np.linalg.LinAlgError:
        raise ValueError(f"dynamic stiffness is singular at {_at(omega)}") from None
    if not np.all(np.isfinite(X)):
        raise ValueError(f"non-finite harmonic response at {_at(omega)}; check the parameters")
    return X


def adjoint_rows(Z: np.ndarray, T: np.ndarray, omega: np.ndarray | None = None) -> np.ndarray:
    """``W = T Z^-1`` (..., C, m): the channels' reading of a unit force at each coordinate.

    ``T`` (C, m) are the channels' rows (``simulate.points.channel_rows``); one transposed
    solve ``Z^T W^T = T^T`` per matrix of the stack ``Z`` (..., m, m), with
    ``solve_dynamic``'s checks. ``W F`` is ``T Z^-1 F`` for any right-hand side ``F``.
    """
    Zt = np.swapaxes(Z, -1, -2)
    rhs = np.broadcast_to(T.T, Z.shape[:-2] + T.T.shape)
    return np.swapaxes(solve_dynamic(Zt, rhs, omega), -1, -2)


#: 2 pi in extended precision (``numpy.longdouble``; plain float64 where the platform has
#: no wider type): the phases of ``_cis`` are reduced with it.
_TWO_PI = 2 * np.arccos(np.longdouble(-1))


def _cis(orders: np.ndarray, omega: float, tau: np.ndarray) -> np.ndarray:
    """``exp(i k omega tau)`` (len(tau), len(orders)), the phase reduced mod 2 pi in long double.

    ``k omega tau`` reaches ~1e5 rad in a long record: in float64 its rounding alone is a
    phase error of ~1e-11 rad; reduced in long double first it is ~1e-16.
    """
    wide = np.longdouble
    phase = np.outer(np.asarray(tau, dtype=wide), np.asarray(orders, dtype=wide) * wide(omega))
    return np.exp(1j * np.fmod(phase, _TWO_PI).astype(float))


def _cis_grid(
    orders: np.ndarray, omega: float, start: np.floating, step: np.floating, count: int
) -> np.ndarray:
    """``exp(i k omega (start + j step))`` (count, len(orders)), ``j = 0 .. count - 1``.

    ``start``, ``step`` [s] in long double.

    ``j = a s + r`` (``s = isqrt(count)``): the product of ``_cis`` at the coarse times
    ``start + a s step`` and at the offsets ``r step``, ``(count / s + s) H`` exponentials
    instead of ``count H``; each factor is correctly rounded to ~1e-16, their product to
    ~3e-16.
    """
    wide = np.longdouble
    s = max(1, math.isqrt(count))
    coarse = _cis(
        orders, omega, wide(start) + np.arange(-(-count // s), dtype=wide) * (s * wide(step))
    )
    fine = _cis(orders, omega, np.arange(s, dtype=wide) * wide(step))
    return (coarse[:, None, :] * fine[None, :, :]).reshape(-1, fine.shape[1])[:count]


#: ``nb = sqrt(N) / 8`` blocks (~18 for 1 s at 20 kHz): 2-8 measured alike, 1 twice as slow.
_BLOCKS_PER_SQRT_N = 8.0


def synthesize_uniform(
    amplitudes: np.ndarray, orders: np.ndarray, omega: float, t0: float, fs: float, n_samples: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``q = sum_k Re(A_k exp(i k omega t))`` and its two derivatives at ``t = t0 + j / fs``.

    The samples fall in ``nb ~ sqrt(N) / 8`` blocks of ``L = 2 h + 1`` around centres ``c_b
    = b L + h`` (long blocks: few rows for the element-wise steps), and sample ``c_b +- l``
    (``0 <= l <= h``) factors as ``exp(i k omega (t0 + c_b / fs)) exp(+-i k omega l / fs)``.
    With ``z_bk = P_bk A_kc (i k omega)^d`` (``P`` (nb, H) the centres' exponentials,
    ``A_kc`` the amplitudes of coordinate ``c``, ``d`` the derivative), ``U = sum_k Re(z_bk)
    cos(k omega l / fs)`` and ``V = sum_k Im(z_bk) sin(k omega l / fs)``, the series is
    ``U - V`` at ``c_b + l`` and ``U + V`` at ``c_b - l``. So two real matrix products,
    ``Re z (3 m nb, H) @ (H, h + 1)`` and ``Im z`` with the sines, written where the samples
    go, give both halves of every block of all ``3 m`` signals: half the arithmetic of one
    product over whole blocks, no temporary the size of the output, and ``(2 sqrt(nb) + 2
    sqrt(h)) H`` exponentials (``_cis_grid``) instead of an (N, H) basis. The same numbers
    as the basis ``harmonic_basis(t) @ A`` to < 1e-12 of their RMS (its own round-off);
    ~8e-16 from the block synthesis used before (``benchmarks.solver.block_synthesis``).

    Parameters
    ----------
    amplitudes : ndarray, shape (H, m)
        One-sided complex amplitudes ``A_k`` of ``m`` signals at the ``H`` orders.
    orders : ndarray, shape (H,)
        Shaft orders ``k`` [1].
    omega : float
        Shaft angular speed [rad/s].
    t0 : float
        Time of the first sample [s].
    fs : float
        Sampling rate [Hz].
    n_samples : int
        ``N`` >= 1.

    Returns
    -------
    q, qd, qdd : ndarray, shape (N, m)
        Views (rows of one (3 m, >= N) array), in the unit of ``A`` per ``s^d``.
    """
    k = np.asarray(orders)
    w = k.astype(float) * omega
    H, m = amplitudes.shape
    nb = max(1, round(math.sqrt(n_samples) / _BLOCKS_PER_SQRT_N))
    h = (-(-n_samples // nb)) // 2  # L = 2 h + 1 >= N / nb
    L = 2 * h + 1
    nb = -(-n_samples // L)
    wide = np.longdouble
    P = _cis_grid(k, omega, wide(t0) + wide(h) / wide(fs), wide(L) / wide(fs), nb)  # (nb, H)
    W = _cis_grid(k, omega, wide(0), 1 / wide(fs), h + 1).T  # (H, h + 1), l = 0 .. h
    z = np.empty((m, nb, H), dtype=complex)
    np.multiply(amplitudes.T[:, None, :], P, out=z)
    zr, zi = np.empty((3, m * nb, H)), np.empty((3, m * nb, H))  # z (i k omega)^d, d = 0, 1, 2
    zr[0], zi[0] = z.real.reshape(m * nb, H), z.imag.reshape(m * nb, H)
    np.multiply(zi[0], -w, out=zr[1])
    np.multiply(zr[0], w, out=zi[1])
    np.multiply(zr[0], -(w**2), out=zr[2])
    np.multiply(zi[0], -(w**2), out=zi[2])
    out = np.empty((3 * m * nb, L))
    before, after = out[:, :h], out[:, h:]  # c_b - l for l = h .. 1, c_b + l for l = 0 .. h
    np.matmul(zr.reshape(-1, H), np.ascontiguousarray(W.real), out=after)  # U
    np.matmul(zi.reshape(-1, H), np.ascontiguousarray(W.imag[:, :0:-1]), out=before)  # V
    after[:, 1:] -= before[:, ::-1]  # U - V (sin 0 = 0: V = 0 at l = 0)
    before *= 2.0
    before += after[:, :0:-1]  # 2 V + (U - V) = U + V
    series = out.reshape(3, m, nb * L)[:, :, :n_samples]
    return series[0].T, series[1].T, series[2].T
