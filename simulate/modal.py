"""Natural frequencies, eigenvalues and damping of the 13-DOF model."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from .matrices import SystemMatrices, assemble
from .parameters import PumpParameters


@dataclass(frozen=True)
class Modes:
    """Modal properties of ``M q'' + (C + G) q' + K q = 0``.

    Attributes
    ----------
    frequency_hz : ndarray (13,)
        Undamped natural frequencies ``sqrt(eig(K, M)) / 2 pi`` [Hz], ascending.
    shapes : ndarray (13, 13)
        Undamped mode shapes (columns, mass-normalised), same order.
    eigenvalues : ndarray (26,)
        State-space eigenvalues [rad/s] of the damped gyroscopic system, sorted by
        ``|Im|`` then by ``Im`` (conjugate pairs adjacent).
    damping_ratio : ndarray (26,)
        ``-Re(lambda) / |lambda|`` for each eigenvalue [1].
    is_stable : bool
        All eigenvalues have negative real parts.
    """

    frequency_hz: np.ndarray
    shapes: np.ndarray
    eigenvalues: np.ndarray
    damping_ratio: np.ndarray
    is_stable: bool

    @property
    def damped_frequency_hz(self) -> np.ndarray:
        """``|Im(lambda)| / 2 pi`` [Hz] for each eigenvalue."""
        return np.abs(self.eigenvalues.imag) / (2 * math.pi)

    @property
    def decay_time_s(self) -> np.ndarray:
        """Time constant ``-1 / Re(lambda)`` [s] of each eigenvalue."""
        return -1.0 / self.eigenvalues.real

    def lightly_damped(self, threshold: float = 0.01) -> np.ndarray:
        """Frequencies [Hz] of the oscillatory modes with damping ratio below ``threshold``.

        One entry per conjugate pair (the eigenvalue with positive imaginary part).
        """
        return lightly_damped_hz(self.eigenvalues, threshold)


def state_eigenvalues(system: SystemMatrices) -> np.ndarray:
    """Eigenvalues [rad/s] of ``M q'' + (C + G) q' + K q = 0`` in state space, sorted.

    Sorted by ``|Im|`` then by ``Im`` (conjugate pairs adjacent), as ``Modes.eigenvalues``.
    """
    S = system
    n = S.M.shape[0]
    A = np.zeros((2 * n, 2 * n))
    A[:n, n:] = np.eye(n)
    A[n:, :n] = -np.linalg.solve(S.M, S.K)
    A[n:, n:] = -np.linalg.solve(S.M, S.C + S.G)
    lam = np.linalg.eigvals(A)
    return lam[np.lexsort((lam.imag, np.abs(lam.imag)))]


def lightly_damped_hz(eigenvalues: np.ndarray, threshold: float = 0.01) -> np.ndarray:
    """Frequencies ``|lambda| / 2 pi`` [Hz] of the oscillatory eigenvalues with damping ratio
    ``-Re(lambda) / |lambda|`` below ``threshold`` [1], ascending, one per conjugate pair."""
    lam = np.asarray(eigenvalues)
    sel = (lam.imag > 0) & (-lam.real / np.abs(lam) < threshold)
    return np.sort(np.abs(lam[sel]) / (2 * math.pi))


def modes(params: PumpParameters) -> Modes:
    """Undamped natural frequencies and the damped, gyroscopic eigenvalues of the model."""
    S = assemble(params)
    w2, V = scipy.linalg.eigh(S.K, S.M)
    if np.any(w2 <= 0):
        raise ValueError("K is not positive definite: the structure has a free mode")
    lam = state_eigenvalues(S)
    zeta = -lam.real / np.abs(lam)
    return Modes(
        frequency_hz=np.sqrt(w2) / (2 * math.pi),
        shapes=V,
        eigenvalues=lam,
        damping_ratio=zeta,
        is_stable=bool(np.all(lam.real < 0)),
    )
