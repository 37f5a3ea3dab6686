"""Batched harmonic solves: ``X = Z(Om)^-1 F`` for many frequencies and settings at once.

``simulate.solve.solve_harmonics`` assembles ``Z = K - Om^2 M + i Om (C + G)``
(``dynamic_stiffness``) for one system and solves one right-hand side per harmonic. A
model that varies the system (a wear factor, another element's change) or reads the
response at channels by the adjoint wants the same solve on a stack of dynamic
stiffnesses and with several right-hand sides: ``solve_dynamic`` is that solve, with
``solve_harmonics``' checks (a singular ``Z``, a non-finite response), and
``adjoint_rows`` the rows ``T Z^-1`` of a channel reading.
"""

from __future__ import annotations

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
