"""The time-domain reference: ``M q'' + (C + G) q' + K q = Q(t)`` integrated with ``solve_ivp``.

Independent of the Fourier series of ``simulate.solve``: the pressure of every piston is
evaluated directly from its course at each time.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import scipy.linalg
from scipy.integrate import solve_ivp

from .matrices import SystemMatrices, assemble
from .parameters import PumpParameters
from .pressure import load_sum_harmonics, load_sums
from .schema import DOFS
from .solve import Response, _sample_times


def _first_order_system(S: SystemMatrices) -> tuple[np.ndarray, np.ndarray]:
    """``A`` (26 x 26) and ``M^{-1} B`` for ``y' = A y + [0; M^{-1} B s(t)]`` (Cholesky solves)."""
    n = S.M.shape[0]
    cho = scipy.linalg.cho_factor(S.M)
    MiK = scipy.linalg.cho_solve(cho, S.K)
    MiC = scipy.linalg.cho_solve(cho, S.C + S.G)
    MiB = scipy.linalg.cho_solve(cho, S.B)
    A = np.zeros((2 * n, 2 * n))
    A[:n, n:] = np.eye(n)
    A[n:, :n] = -MiK
    A[n:, n:] = -MiC
    return A, MiB


def _initial_state(
    S: SystemMatrices,
    Q0: np.ndarray,
    q0: np.ndarray | None,
    qd0: np.ndarray | None,
) -> tuple[np.ndarray, np.ndarray]:
    """``q0`` (default the static equilibrium ``K q0 = Q0``) and ``qd0`` (default at rest)."""
    n = len(DOFS)
    q0 = np.linalg.solve(S.K, Q0) if q0 is None else q0
    qd0 = np.zeros(n) if qd0 is None else qd0
    return np.asarray(q0, dtype=float).reshape(n), np.asarray(qd0, dtype=float).reshape(n)


def _default_atol(
    S: SystemMatrices, params: PumpParameters, course: str, rtol: float
) -> np.ndarray:
    """``rtol`` times each coordinate's static mean displacement (floored at 1e-3 of the
    largest), the velocities' scaled by the first piston-order frequency ``n omega``."""
    q_static_mean = np.linalg.solve(
        S.K, S.B @ load_sum_harmonics(params, np.array([0]), course)[0].real
    )
    scale = np.abs(q_static_mean)
    scale = np.maximum(scale, 1e-3 * scale.max())
    return rtol * np.concatenate([scale, scale * params.n * params.omega])


def _integrate(
    A: np.ndarray,
    MiB: np.ndarray,
    load: Callable[[np.ndarray], np.ndarray],
    t: np.ndarray,
    y0: np.ndarray,
    method: str,
    rtol: float,
    atol: float | np.ndarray,
) -> tuple[np.ndarray, dict]:
    """``y' = A y + [0; M^{-1} B s(t)]`` from ``y0`` over ``t``: the states (N, 26), the info."""
    n = A.shape[0] // 2

    def rhs(tt: float, y: np.ndarray) -> np.ndarray:
        dy = A @ y
        dy[n:] += MiB @ load(np.array([tt]))[0]
        return dy

    sol = solve_ivp(rhs, (t[0], t[-1]), y0, method=method, t_eval=t, rtol=rtol, atol=atol, jac=A)
    if not sol.success:
        raise RuntimeError(f"time integration failed: {sol.message}")
    return sol.y.T, {"method": method, "nfev": sol.nfev, "njev": sol.njev, "nlu": sol.nlu}


def time_domain(
    params: PumpParameters,
    fs: float,
    duration: float,
    *,
    course: str = "real",
    t0: float = 0.0,
    q0: np.ndarray | None = None,
    qd0: np.ndarray | None = None,
    method: str = "Radau",
    rtol: float = 1e-8,
    atol: float | np.ndarray | None = None,
    shaft_angle: Callable[[np.ndarray], np.ndarray] | None = None,
    system: SystemMatrices | None = None,
) -> Response:
    """Integrate the ODE in time with ``scipy.integrate.solve_ivp`` (independent reference).

    The pressure of every piston is evaluated directly from its course at each
    time (not from the Fourier series). Defaults: Radau, ``rtol = 1e-8``, the
    constant Jacobian passed, and absolute tolerances ``rtol`` times the static
    displacement of each coordinate (floored at 1e-3 of the largest), velocities
    scaled by the first piston-order frequency ``n omega``.

    Parameters
    ----------
    params, fs, duration, course, t0
        As for ``steady_state``.
    q0, qd0 : array_like (13,), optional
        State at ``t0`` [m, rad; m/s, rad/s]. ``None``: the static equilibrium
        under the load at ``t0`` (``K q0 = Q(t0)``), at rest. Note that the
        bolt-mounted modes are almost undamped (decay times of seconds): start on
        the periodic orbit (``steady_state``'s state at ``t0``) to compare.
    method, rtol, atol
        Passed to ``solve_ivp``.
    shaft_angle : callable, optional
        ``theta(t)`` [rad] of piston 1 at times ``t`` [s] (array in, array out): a shaft
        whose speed varies (``simulate.ripple.shaft_angle``). The pistons are then at
        ``theta(t) + (i - 1) 2 pi / n``; the matrices (the gyroscopic ``G`` included) stay
        those of ``params.omega``. Default ``omega t``.
    system : SystemMatrices, optional
        The matrices to integrate (a variant of ``simulate.assemble``); default
        ``assemble(params)``.
    """
    t = _sample_times(fs, duration, t0)
    S = assemble(params) if system is None else system
    A, MiB = _first_order_system(S)
    n = len(DOFS)

    def load(tt: np.ndarray) -> np.ndarray:
        tt = np.atleast_1d(tt)
        if shaft_angle is not None:  # load_sums puts piston 1 at omega t
            tt = np.asarray(shaft_angle(tt), dtype=float) / params.omega
        return load_sums(tt, params, course)  # (N, 3)

    q0, qd0 = _initial_state(S, S.B @ load(np.array([t0]))[0], q0, qd0)
    if atol is None:
        atol = _default_atol(S, params, course, rtol)

    y, info = _integrate(A, MiB, load, t, np.concatenate([q0, qd0]), method, rtol, atol)
    q, qd = y[:, :n], y[:, n:]
    qdd = (A[n:] @ y.T).T + load(t) @ MiB.T
    if not np.all(np.isfinite(y)):
        raise ValueError("non-finite time-domain response")
    return Response(
        t=t,
        q=q,
        qd=qd,
        qdd=qdd,
        params=params,
        fs=float(fs),
        course=course,
        info=info,
    )
