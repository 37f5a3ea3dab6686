"""Steady-state and time-domain solutions of ``M q'' + (C + G) q' + K q = Q(t)``.

``steady_state`` is the paper's method (Sec. 3 of [1]): the periodic load is a
Fourier series, each harmonic is one complex linear solve, and the responses
are superposed. ``time_domain`` (in ``simulate.timedomain``) integrates the
same ODE with ``scipy.integrate.solve_ivp`` and evaluates the pressure directly
from the course, as an independent reference.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .harmonic import synthesize_uniform
from .matrices import SystemMatrices, assemble
from .parameters import PumpParameters
from .points import MeasurementPoint, axis_index, resolve_point
from .pressure import load_sum_harmonics, piston_orders
from .schema import DOFS

QUANTITIES = ("displacement", "velocity", "acceleration")
LOADS = {"axial": 0, "tilt_x": 1, "tilt_y": 2}


def dynamic_stiffness(
    M: np.ndarray, C: np.ndarray, K: np.ndarray, omega: float | np.ndarray
) -> np.ndarray:
    """``Z(omega) = K - omega^2 M + i omega C``, one (m, m) matrix per angular frequency.

    Parameters
    ----------
    M, C, K : ndarray, shape (m, m)
        Mass [kg], damping including any gyroscopic part (``C + G``) [N s/m] and
        stiffness [N/m] matrices.
    omega : float or ndarray, shape (H,)
        Angular frequency [rad/s] of each harmonic.

    Returns
    -------
    numpy.ndarray
        Complex, shape (m, m) for a scalar ``omega``, else (H, m, m) [N/m].
    """
    w = np.asarray(omega, dtype=float)
    w3 = w[..., None, None]
    if np.any(np.signbit(w)) or not np.all(np.isfinite(w)):
        return K - (w**2)[..., None, None] * M + 1j * w3 * C
    # filled part by part, no complex temporaries (5x faster); ``+ 0 C`` and ``+ 0`` give
    # the signed zeros of the complex arithmetic above, so the same bits
    Z = np.empty(np.broadcast_shapes(w3.shape, np.shape(M), np.shape(C), np.shape(K)), complex)
    np.subtract(K, (w**2)[..., None, None] * M, out=Z.real)
    Z.real += 0.0 * C
    np.multiply(w3, C, out=Z.imag)
    Z.imag += 0.0
    return Z


def solve_harmonics(
    M: np.ndarray, C: np.ndarray, K: np.ndarray, Q: np.ndarray, omega: float | np.ndarray
) -> np.ndarray:
    """``X = Z(omega)^{-1} Q``, one linear solve (LU, no inverse) per harmonic.

    ``omega`` [rad/s] is a scalar (``Q`` (m,) or (m, r)) or an array (H,) (``Q`` (H, m)),
    ``C`` includes the gyroscopic part. Raises ``ValueError`` naming the frequency when
    ``Z`` is singular or the result is not finite (a harmonic on an undamped mode).
    """
    w = np.asarray(omega, dtype=float)
    Z = dynamic_stiffness(M, C, K, w)
    Qc = np.asarray(Q, dtype=complex)
    at = f"omega = {float(w)!r} rad/s" if w.ndim == 0 else f"one of omega = {w.tolist()} rad/s"
    try:
        X = np.linalg.solve(Z, Qc) if w.ndim == 0 else np.linalg.solve(Z, Qc[..., None])[..., 0]
    except np.linalg.LinAlgError:
        raise ValueError(f"dynamic stiffness is singular at {at}") from None
    if not np.all(np.isfinite(X)):
        raise ValueError(f"non-finite harmonic response at {at}; check the parameters")
    return X


def harmonic_response(
    M: np.ndarray,
    C: np.ndarray,
    K: np.ndarray,
    Q: np.ndarray,
    omega: float,
) -> np.ndarray:
    """Complex amplitude ``X`` of ``M q'' + C q' + K q = Re(Q exp(i omega t))``.

    Solves ``(K - omega^2 M + i omega C) X = Q`` by one LU solve (no inverse).

    Parameters
    ----------
    M, C, K : array_like, shape (m, m)
        Mass [kg], damping (include any gyroscopic part) [N s/m] and stiffness
        [N/m] matrices of any linear system.
    Q : array_like, shape (m,) or (m, r)
        Complex force amplitude(s) [N].
    omega : float
        Angular frequency [rad/s].

    Returns
    -------
    numpy.ndarray
        Complex displacement amplitude(s) [m], shape of ``Q``.

    Raises
    ------
    ValueError
        If the dynamic stiffness is singular or the result is not finite.
    """
    M, C, K = (np.asarray(a, dtype=float) for a in (M, C, K))
    return solve_harmonics(M, C, K, Q, float(omega))


@dataclass(frozen=True)
class Response:
    """Motion of the 13 coordinates sampled at ``t``.

    Attributes
    ----------
    t : ndarray (N,)
        Time [s], ``t0 + arange(N) / fs``.
    q, qd, qdd : ndarray (N, 13)
        Coordinates [m or rad] and their first and second derivatives, columns in
        the order of ``simulate.DOFS``.
    params : PumpParameters
    fs : float
        Sampling rate [Hz].
    course : str
    orders : ndarray or None
        Shaft orders kept (``steady_state`` only).
    amplitudes : ndarray or None
        One-sided complex amplitudes (len(orders), 13) such that ``q(t) = sum_k
        Re(amplitudes[k] exp(i orders[k] omega t))`` (``steady_state`` only).
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    params: PumpParameters
    fs: float
    course: str
    orders: np.ndarray | None = None
    amplitudes: np.ndarray | None = None
    info: dict = field(default_factory=dict)

    def point(self, name: str | MeasurementPoint, quantity: str = "acceleration") -> np.ndarray:
        """X, Y, Z components (N, 3) at a measurement point.

        ``quantity`` is ``"displacement"`` [m], ``"velocity"`` [m/s] or
        ``"acceleration"`` [m/s^2]; ``name`` is ``"P1"`` ... ``"P7"`` or a
        ``MeasurementPoint``.
        """
        data = {"displacement": self.q, "velocity": self.qd, "acceleration": self.qdd}
        if quantity not in data:
            raise ValueError(f"quantity must be one of {QUANTITIES}, got {quantity!r}")
        T = resolve_point(name).kinematics(self.params)
        return data[quantity] @ T.T

    def channel(
        self, name: str | MeasurementPoint, axis: str, quantity: str = "acceleration"
    ) -> np.ndarray:
        """One component (N,) at a point, e.g. ``channel("P1", "x")``."""
        return self.point(name, quantity)[:, axis_index(axis)]

    def coordinate(self, dof: str) -> np.ndarray:
        """One generalised coordinate (N,), e.g. ``coordinate("Z_P")``."""
        if dof not in DOFS:
            raise ValueError(f"unknown coordinate {dof!r}; known: {', '.join(DOFS)}")
        return self.q[:, DOFS.index(dof)]


def _sample_times(fs: float, duration: float, t0: float) -> np.ndarray:
    if not (math.isfinite(fs) and fs > 0):
        raise ValueError(f"fs must be a positive sampling rate [Hz], got {fs!r}")
    if not (math.isfinite(duration) and duration > 0):
        raise ValueError(f"duration must be > 0 [s], got {duration!r}")
    if not math.isfinite(t0):
        raise ValueError(f"t0 must be finite [s], got {t0!r}")
    N = int(round(fs * duration))
    if N < 1:
        raise ValueError(f"fs * duration = {fs * duration!r} gives no samples")
    return t0 + np.arange(N) / fs


def harmonic_amplitudes(
    params: PumpParameters,
    orders: np.ndarray,
    *,
    course: str = "real",
    system: SystemMatrices | None = None,
) -> np.ndarray:
    """One-sided complex amplitudes (len(orders), 13) of the steady state at shaft orders.

    ``q(t) = sum_k Re(X_k exp(i k omega t))``: ``X_0`` is the static solution
    ``K X_0 = Q_0`` and ``X_k = 2 Z(k omega)^{-1} Q_k`` for ``k > 0`` (computed by a
    linear solve per harmonic), where ``Q_k`` are the exact Fourier coefficients of
    the load.
    """
    S = system if system is not None else assemble(params)
    k = np.asarray(orders, dtype=int)
    Qk = load_sum_harmonics(params, k, course) @ S.B.T  # (H, 13) one-sided coefficients
    X = solve_harmonics(S.M, S.C + S.G, S.K, Qk, k * params.omega)
    weight = np.where(k == 0, 1.0, 2.0)
    return X * weight[:, None]


def harmonic_rms(amplitudes: np.ndarray, orders: np.ndarray, *, axis: int = 0) -> np.ndarray:
    """Exact RMS of a periodic series from its one-sided amplitudes (Parseval).

    ``RMS^2 = sum_{k > 0} |A_k|^2 / 2`` for ``q(t) = sum_k Re(A_k exp(i k omega t))``; the
    mean (order 0) is left out. The orders run along ``axis`` of ``amplitudes``: (H, m)
    with ``axis=0`` (``simulate``'s layout), (C, K + 1) with ``axis=1`` (``features``'
    order amplitudes); ``orders`` (H,). Returns the RMS of each series, shape (m,) or (C,),
    in the unit of the amplitudes.
    """
    A = np.asarray(amplitudes)
    nonzero = np.compress(np.asarray(orders) > 0, A, axis=axis)
    return np.sqrt(0.5 * np.sum(np.abs(nonzero) ** 2, axis=axis))


def harmonic_basis(t: np.ndarray, orders: np.ndarray, omega: float) -> np.ndarray:
    """``exp(i k omega t)`` (len(t), len(orders)) for shaft orders ``k`` at times ``t`` [s].

    Orders ``0, d, 2d, ...`` (the piston orders) are computed as successive
    powers of ``exp(i d omega t)``, a cumulative product whose round-off grows like
    ``H eps`` (~1e-13 here) at a fraction of the cost of one exponential per entry; any
    other order set uses the direct exponential.
    """
    t = np.asarray(t, dtype=float)
    k = np.asarray(orders)
    if k.size > 1 and k[0] == 0 and np.array_equal(k, k[1] * np.arange(k.size)):
        z = np.exp(1j * k[1] * omega * t)
        E = np.empty((t.size, k.size), dtype=complex)
        E[:, 0] = 1.0
        E[:, 1:] = np.cumprod(np.broadcast_to(z[:, None], (t.size, k.size - 1)), axis=1)
        return E
    return np.exp(1j * np.outer(t, k.astype(float) * omega))


def steady_state(
    params: PumpParameters,
    fs: float,
    duration: float,
    *,
    course: str = "real",
    harmonics: int = 200,
    t0: float = 0.0,
) -> Response:
    """Periodic steady state by Fourier series and superposition (Sec. 3 of [1]).

    Parameters
    ----------
    params : PumpParameters
    fs : float
        Sampling rate [Hz].
    duration : float
        Length [s]; ``N = round(fs * duration)`` samples.
    course : {"real", "theoretical", "ported"}
        Pressure course (Fig. 4b, 4a, or the ``"ported"`` world of ``simulate.pressure``).
    harmonics : int
        Highest shaft order ``k`` kept (frequency ``k omega / 2 pi``). With
        identical pistons only multiples of ``n`` are non-zero, so 200 keeps
        0, 7, ..., 196.
    t0 : float
        Time of the first sample [s]; piston 1 is at angle ``omega t``.

    Returns
    -------
    Response

    Raises
    ------
    ValueError
        If ``harmonics * omega / (2 pi) >= fs / 2`` (aliasing), or on invalid input.
    """
    if isinstance(harmonics, bool) or int(harmonics) != harmonics or harmonics < 0:
        raise ValueError(f"harmonics must be a non-negative integer, got {harmonics!r}")
    harmonics = int(harmonics)
    t = _sample_times(fs, duration, t0)
    f_top = harmonics * params.omega / (2 * math.pi)
    if f_top >= fs / 2:
        raise ValueError(
            f"harmonics = {harmonics} reaches {f_top:.1f} Hz, not below the Nyquist "
            f"frequency fs/2 = {fs / 2:.1f} Hz; raise fs or lower harmonics"
        )
    orders = piston_orders(params.n, harmonics, mean=True)
    X = harmonic_amplitudes(params, orders, course=course)
    q, qd, qdd = synthesize_uniform(X, orders, params.omega, t0, fs, t.size)
    return Response(
        t=t,
        q=q,
        qd=qd,
        qdd=qdd,
        params=params,
        fs=float(fs),
        course=course,
        orders=orders,
        amplitudes=X,
        info={"method": "fourier", "harmonics": harmonics},
    )


def frf(
    params: PumpParameters,
    frequencies: np.ndarray,
    *,
    point: str | MeasurementPoint,
    axis: str,
    load: str = "axial",
    quantity: str = "acceleration",
) -> np.ndarray:
    """Frequency response at a point to a unit harmonic of the piston forces.

    Parameters
    ----------
    params : PumpParameters
    frequencies : array_like
        Frequencies [Hz].
    point, axis
        Where and in which direction the response is read.
    load : {"axial", "tilt_x", "tilt_y"}
        Which load pattern has unit amplitude: ``"axial"`` the total piston force
        ``sum F_i`` = 1 N (rotor pushed, separator pulled), ``"tilt_x"`` ``sum F_i cos
        alpha_i`` = 1 N, ``"tilt_y"`` ``sum F_i sin alpha_i`` = 1 N (the moments
        of eqs. (9), (10), (12), (13) per unit force arm).
    quantity : {"displacement", "velocity", "acceleration"}
        Receptance [m/N], mobility [m/(s N)] or accelerance [m/(s^2 N)].

    Returns
    -------
    numpy.ndarray
        Complex response, one per frequency.
    """
    if load not in LOADS:
        raise ValueError(f"load must be one of {tuple(LOADS)}, got {load!r}")
    if quantity not in QUANTITIES:
        raise ValueError(f"quantity must be one of {QUANTITIES}, got {quantity!r}")
    S = assemble(params)
    T = resolve_point(point).kinematics(params)[axis_index(axis)]
    f = np.atleast_1d(np.asarray(frequencies, dtype=float))
    omega_k = 2 * math.pi * f
    rhs = np.broadcast_to(S.B[:, LOADS[load]].astype(complex), (f.size, S.B.shape[0]))
    X = solve_harmonics(S.M, S.C + S.G, S.K, rhs, omega_k)
    H = X @ T * (1j * omega_k) ** QUANTITIES.index(quantity)
    if not np.all(np.isfinite(H)):
        raise ValueError("non-finite frequency response (a frequency hits an undamped mode?)")
    return H
