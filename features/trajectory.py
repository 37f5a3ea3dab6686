"""Phase trajectories from acceleration, and the shaft speed when it is not given.

:func:`phase_trajectory` turns one accelerometer channel into one synchronously
averaged revolution of displacement, velocity and acceleration (see
:mod:`features.integrate` for the drift-free integration).

The shaft speed, when it is not given, is resolved by :mod:`features.speed` (estimated by
:mod:`features.speed_estimate`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ._comb import check_n_pistons as _check_n_pistons
from .descriptors import trajectory_descriptors
from .integrate import (
    complete_revolutions,
    highest_order,
    integrate_orders,
    synchronous_orders,
    synthesize_revolution,
)
from .signals import check_fs, check_signal
from .speed import resolve_shaft_hz
from .speed_estimate import DEFAULT_SHAFT_HZ_RANGE

__all__ = [
    "Trajectory",
    "phase_trajectory",
    "trajectories",
]


@dataclass(frozen=True)
class Trajectory:
    """One synchronously averaged revolution of a channel.

    Attributes
    ----------
    displacement : ndarray (S,)
        Displacement [m] over one revolution, ``S`` samples uniform in shaft angle
        starting at the angle of the recording's first sample; mean removed.
    velocity : ndarray (S,)
        Velocity [m/s], same samples; mean removed.
    acceleration : ndarray (S,)
        The synchronous average of the acceleration [m/s^2]; mean removed.
    shaft_hz : float
        Shaft frequency used [Hz], given or estimated.
    revolutions : int
        Number of complete revolutions averaged.
    coefficients : ndarray (max_order + 1,) complex
        Order amplitudes of the averaged acceleration [m/s^2], orders ``0 ... max_order``
        (``a(theta) = sum_k Re(c_k exp(i k theta))``); ``c_0`` is the recording's mean.
    n_pistons : int
        Number of pistons (times the loop is traced per revolution).
    shaft_hz_estimated : bool
        True when ``shaft_hz`` was estimated from the signal.
    speed_score : float
        The estimate's comb score (see :class:`SpeedEstimate`); NaN when given.
    """

    displacement: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    shaft_hz: float
    revolutions: int
    coefficients: np.ndarray
    n_pistons: int = 7
    shaft_hz_estimated: bool = False
    speed_score: float = float("nan")

    @property
    def samples_per_rev(self) -> int:
        """Number of samples ``S`` of the revolution."""
        return int(self.displacement.size)

    @property
    def max_order(self) -> int:
        """Highest shaft order kept (``max_order``)."""
        return int(self.coefficients.shape[-1] - 1)

    def descriptors(self, plane: str = "xv", *, n_fourier: int = 3) -> dict[str, float]:
        """:func:`features.trajectory_descriptors` of the ``"xv"`` or ``"va"`` plane."""
        if plane == "xv":
            return trajectory_descriptors(
                self.displacement, self.velocity, cycles=self.n_pistons, n_fourier=n_fourier
            )
        if plane == "va":
            return trajectory_descriptors(
                self.velocity,
                self.acceleration,
                cycles=self.n_pistons,
                n_fourier=n_fourier,
                labels=("v", "a"),
            )
        raise ValueError(f"plane must be 'xv' or 'va', got {plane!r}")


def _resolve_orders(fs: float, shaft_hz: float, n: int, max_order: int | None) -> int:
    if n * shaft_hz >= fs / 2:
        raise ValueError(
            f"fs = {fs:g} Hz is too low for the first piston order {n} at shaft speed "
            f"{shaft_hz:.4g} Hz ({n * shaft_hz:.1f} Hz is not below fs/2 = {fs / 2:g} Hz)"
        )
    if max_order is None:
        return highest_order(fs, shaft_hz)
    if isinstance(max_order, bool) or int(max_order) != max_order or max_order < n:
        raise ValueError(f"max_order must be an integer >= n_pistons = {n}, got {max_order!r}")
    return int(max_order)


def default_samples_per_rev(max_order: int) -> int:
    """The smallest power of two above ``4 * max_order``.

    With ``S > 4 max_order`` samples the second moments of the loop (products of up to four
    band-limited factors) are integrated exactly.
    """
    return 1 << int(4 * max_order).bit_length()


def trajectories(
    acceleration: np.ndarray,
    fs: float,
    shaft_hz: float,
    *,
    max_order: int,
    samples_per_rev: int,
    min_revolutions: int = 2,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]:
    """Displacement, velocity, acceleration revolutions (C, S) and order amplitudes (C, L + 1).

    ``L`` is ``max_order``.

    The vectorised core of :func:`phase_trajectory` for channels recorded together
    at a known shaft frequency ``shaft_hz`` [Hz]; ``acceleration`` (C, N) in
    [m/s^2] at ``fs`` [Hz]. Returns ``(x, v, a, coefficients, revolutions)``.
    """
    c, R = synchronous_orders(
        acceleration, fs, shaft_hz, max_order, min_revolutions=min_revolutions
    )
    a = synthesize_revolution(integrate_orders(c, shaft_hz, 0), samples_per_rev)
    v = synthesize_revolution(integrate_orders(c, shaft_hz, 1), samples_per_rev)
    x = synthesize_revolution(integrate_orders(c, shaft_hz, 2), samples_per_rev)
    return x, v, a, c, R


def phase_trajectory(
    acceleration: np.ndarray,
    fs: float,
    shaft_hz: float | None = None,
    *,
    n_pistons: int = 7,
    max_order: int | None = None,
    samples_per_rev: int | None = None,
    shaft_hz_range: tuple[float, float] = DEFAULT_SHAFT_HZ_RANGE,
    min_revolutions: int = 2,
) -> Trajectory:
    """One synchronously averaged revolution of displacement, velocity and acceleration.

    Parameters
    ----------
    acceleration : array_like, shape (N,)
        Acceleration [m/s^2] sampled at ``fs``.
    fs : float
        Sampling rate [Hz].
    shaft_hz : float, optional
        Shaft frequency [Hz]; estimated when None (:func:`features.speed.resolve_shaft_hz`).
    n_pistons : int
        Number of pistons ``n`` (the loop is traced ``n`` times per revolution).
    max_order : int, optional
        Highest shaft order kept; default: every order below ``fs / 2``.
    samples_per_rev : int, optional
        Samples of the revolution; default the smallest power of two above
        ``4 * max_order``.
    shaft_hz_range : (float, float)
        Range searched when estimating the speed [Hz].
    min_revolutions : int
        Fewest complete revolutions accepted.

    Returns
    -------
    Trajectory

    Raises
    ------
    ValueError
        For NaN or infinite samples, a constant signal, a recording shorter than
        ``min_revolutions`` revolutions, or ``fs`` too low for the first piston order
        ``n`` (or for ``max_order``).
    """
    n = _check_n_pistons(n_pistons)
    x = np.asarray(acceleration, dtype=float)
    if x.ndim != 1:
        raise ValueError(f"acceleration must be one channel of shape (N,), got {x.shape}")
    check_fs(fs)
    check_signal(x, what="acceleration")
    speed = resolve_shaft_hz(x, fs, shaft_hz=shaft_hz, n_pistons=n, shaft_hz_range=shaft_hz_range)
    shaft_hz, estimated = speed.shaft_hz, speed.source == "estimated"
    score = math.nan if speed.score is None else speed.score
    R = complete_revolutions(x.size, fs, shaft_hz)
    if R < min_revolutions:
        raise ValueError(
            f"recording of {x.size / fs:.4g} s holds {x.size * shaft_hz / fs:.3g} revolutions "
            f"at {shaft_hz:.4g} Hz; at least {min_revolutions} complete revolutions are needed"
        )
    max_order = _resolve_orders(fs, shaft_hz, n, max_order)
    S = default_samples_per_rev(max_order) if samples_per_rev is None else int(samples_per_rev)
    d, v, a, c, R = trajectories(
        x, fs, shaft_hz, max_order=max_order, samples_per_rev=S, min_revolutions=min_revolutions
    )
    return Trajectory(
        displacement=d,
        velocity=v,
        acceleration=a,
        shaft_hz=shaft_hz,
        revolutions=R,
        shaft_hz_estimated=estimated,
        speed_score=score,
        n_pistons=n,
        coefficients=c,
    )
