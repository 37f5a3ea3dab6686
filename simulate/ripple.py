"""A shaft whose speed ripples within a recording, and the angle-domain model of its vibration.

The speed is ``omega (1 + eps cos(k_r omega t + psi))``: relative amplitude ``eps``, order
``k_r`` (ripple cycles per revolution; 1 for a misaligned coupling, any positive number),
phase ``psi``. The shaft angle of piston 1 is its integral,

    theta(t) = theta_0 + omega t + (eps / k_r) (sin(k_r omega t + psi) - sin(psi)),

so ``theta(0) = theta_0``.

**Angle-domain model** (the one that computed order tracking assumes): the vibration is
the periodic steady state of the constant-speed pump, as a function of the shaft angle,
read at ``theta(t)``:

    a(t) = sum_k Re(A_k exp(i k theta(t))),

``A_k`` the one-sided amplitudes at the mean speed ``omega`` (``simulate.steady_state``).
What it neglects. The load is exactly a function of the angle: its harmonic ``m`` is
``Q_m exp(i m theta(t))``, which by the Jacobi-Anger expansion (``beta = eps / k_r``) is
``sum_j J_j(m beta) exp(i j psi) Q_m exp(i (m + j k_r) omega t)`` up to a constant phase:
sidebands at ``(m + j k_r) omega``. The linear system answers each with its own frequency
response ``H((m + j k_r) omega)``; the model uses ``H(m omega)`` for all of them. The error
of a sideband is ``J_j(m beta) |Q_m| |H((m + j k_r) omega) - H(m omega)|``; to first order in
``eps`` (``J_1(x) = x / 2``) it is, relative to the order's carrier,

    (eps / 2) |d ln H / d ln omega|   at m omega,

i.e. ``eps`` times the relative change of the response across the sideband's relative
frequency shift ``k_r / m``, divided by that shift; relative to the ripple's own effect
(sidebands of relative size ``m eps / (2 k_r)``) it is ``(k_r / m) |d ln H / d ln omega|``.
Away from resonance (log-slopes of order 1) the error is of order ``eps``; this pump's
bolt modes are almost undamped, and a sideband ``m +- k_r`` of a piston order can sit
closer to one than the piston orders may (the sideband 43 of order 42 is 3.7 % below the
1115 Hz mode at 157 rad/s and carries most of the error): at 157 rad/s, ``eps = 0.003``,
``k_r = 1``, the angle model misses 21-28 % of the ripple's effect at P1_x, P4_y, P7_z
(measured; 11-13 % at 150 rad/s, 47-85 % at 160; ``docs/dataset.md``, "Worlds").
``sideband_response`` is exact instead (the matrices, ``G`` included, at the mean speed;
the modulation of the gyroscopic terms with the speed, a further first-order effect on
their share of the response, is left out); ``tests/test_worlds.py`` checks it against
``simulate.time_domain`` with ``shaft_angle`` and the angle model against it.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.special import jv

from .matrices import SystemMatrices, assemble
from .parameters import PumpParameters
from .pressure import load_sum_harmonics
from .solve import solve_harmonics


def shaft_angle(
    t: np.ndarray,
    omega: float,
    amplitude: float,
    order: float,
    phase: float,
    start_angle: float = 0.0,
) -> np.ndarray:
    """Shaft angle [rad] of piston 1 under a speed ripple, ``theta(0) = start_angle``.

    Parameters
    ----------
    t : array_like
        Time [s].
    omega : float
        Mean shaft speed [rad/s].
    amplitude : float
        Relative ripple amplitude ``eps`` [1] (``0`` gives ``start_angle + omega t``).
    order : float
        Ripple cycles per revolution ``k_r`` [1], ``> 0``.
    phase : float
        Ripple phase ``psi`` [rad].
    start_angle : float
        ``theta_0`` [rad].
    """
    if not (math.isfinite(order) and order > 0):
        raise ValueError(f"ripple order must be finite and > 0, got {order!r}")
    t = np.asarray(t, dtype=float)
    theta = start_angle + omega * t
    if amplitude:
        beta = amplitude / order
        theta = theta + beta * (np.sin(order * omega * t + phase) - math.sin(phase))
    return theta


def shaft_speed(
    t: np.ndarray, omega: float, amplitude: float, order: float, phase: float
) -> np.ndarray:
    """Instantaneous shaft speed ``omega (1 + eps cos(k_r omega t + psi))`` [rad/s]."""
    t = np.asarray(t, dtype=float)
    return omega * (1.0 + amplitude * np.cos(order * omega * t + phase))


def sideband_count(x_max: float, tol: float) -> int:
    """The Bessel orders ``|j| <= J`` that leave out only ``|J_j(x)| < tol`` for ``|x| <= x_max``.

    From ``|J_j(x)| <= (|x| / 2)^j / j!``; at least 1.
    """
    J, term = 1, abs(x_max) / 2
    while True:
        term *= abs(x_max) / 2 / (J + 1)  # (x/2)^(J+1) / (J+1)!
        if term < tol:
            return J
        J += 1


def sideband_response(
    params: PumpParameters,
    orders: np.ndarray,
    amplitude: float,
    order: float,
    phase: float,
    *,
    start_angle: float = 0.0,
    course: str = "real",
    system: SystemMatrices | None = None,
    tol: float = 1e-10,
) -> tuple[np.ndarray, np.ndarray]:
    """Steady state under the shaft angle ``shaft_angle(t, ...)``, every sideband solved.

    The load's harmonic ``m`` (``orders``, those of ``simulate.harmonic_amplitudes``) is
    ``Q_m exp(i m theta(t))`` = ``exp(i m (theta_0 - beta sin psi)) sum_j J_j(m beta)
    exp(i j psi) Q_m exp(i (m + j k_r) omega t)`` (Jacobi-Anger, ``beta = eps / k_r``), and
    each term is answered by ``Z((m + j k_r) omega)^{-1}``: exact for the linear model with
    its matrices (``G`` included) at the mean speed ``params.omega``. Terms with
    ``|J_j(m beta)| < tol`` are left out.

    Parameters
    ----------
    params : PumpParameters
        The pump at its mean speed ``omega`` [rad/s].
    orders : array_like of int
        Shaft orders of the load kept (``0, n, 2 n, ...``).
    amplitude, order, phase, start_angle
        ``eps`` [1], ``k_r`` [1], ``psi`` [rad], ``theta_0`` [rad] of ``shaft_angle``.
    course : str
    system : SystemMatrices, optional
        The matrices of ``params`` (a ``simulate.assemble`` variant); default assembled.
    tol : float
        Smallest Bessel factor kept [1].

    Returns
    -------
    frequency_orders : ndarray (F,)
        Distinct frequencies as multiples of ``omega`` (``m + j k_r`` folded to ``>= 0``),
        ascending.
    amplitudes : ndarray (F, 13)
        One-sided complex amplitudes: ``q(t) = sum_f Re(amplitudes[f] exp(i
        frequency_orders[f] omega t))`` [m, rad], ``t = 0`` at ``theta = theta_0``.
    """
    S = system if system is not None else assemble(params)
    k = np.asarray(orders, dtype=int)
    Q = load_sum_harmonics(params, k, course) @ S.B.T  # (H, 13) one-sided
    beta = amplitude / order
    J = sideband_count(float(np.max(np.abs(k))) * beta, tol)
    j = np.arange(-J, J + 1)
    m = k.astype(float)
    c = jv(j[None, :], m[:, None] * beta) * np.exp(
        1j * m[:, None] * (start_angle - beta * math.sin(phase)) + 1j * j[None, :] * phase
    )
    c *= np.where(k == 0, 1.0, 2.0)[:, None]  # one-sided: the static term once
    keep = np.abs(c) >= tol  # J_j(0) = 0 for j != 0: no ripple leaves the carriers alone
    mi, ji = np.nonzero(keep)
    freq = m[mi] + j[ji] * order  # multiples of omega, any sign
    rhs = c[mi, ji][:, None] * Q[mi]
    X = solve_harmonics(S.M, S.C + S.G, S.K, rhs, freq * params.omega)
    neg = freq < 0  # Re(X exp(-i w t)) = Re(conj(X) exp(i w t))
    X[neg] = np.conj(X[neg])
    freq = np.abs(freq)
    uniq, inverse = np.unique(freq, return_inverse=True)
    out = np.zeros((uniq.size, X.shape[1]), dtype=complex)
    np.add.at(out, inverse, X)
    return uniq, out
