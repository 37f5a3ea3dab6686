"""Speed sweeps and the near-resonance rule: the numbers of a Campbell diagram.

One rule decides when a piston order is *near* a lightly damped mode, for the
dataset generator (``simulate.dataset.plan``: the speed range of the operating
points and the ``resonance_margin`` column) and for the speed sweep of
``python -m pipelines.simulate``:

* a mode is *lightly damped* when its damping ratio ``-Re(lambda) / |lambda|`` is
  below ``LIGHT_DAMPING`` (0.01), its frequency ``|lambda| / 2 pi`` [Hz];
* a piston order ``k`` (shaft orders ``n, 2 n, ...``) at ``f_k = k omega / 2 pi`` is
  *near* such a mode ``f_m`` when the detuning ``|f_k - f_m| / f_m`` is below
  ``RESONANCE_BAND`` (0.02).

The generator's config keys ``operating_points.resonance_damping`` and
``resonance_margin`` default to these two values.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .modal import modes
from .parameters import PumpParameters
from .points import axis_index, resolve_point
from .pressure import piston_orders
from .solve import harmonic_amplitudes, harmonic_rms
from .support import progress

#: Damping ratio below which a mode counts as lightly damped [1].
LIGHT_DAMPING = 0.01
#: Detuning ``|f_k - f_m| / f_m`` below which an order is near a mode [1].
RESONANCE_BAND = 0.02


def detuning(order_hz: np.ndarray, mode_hz: np.ndarray) -> np.ndarray:
    """``|f_k - f_m| / f_m`` [1], broadcast; a NaN mode (padding) is infinitely far."""
    with np.errstate(invalid="ignore"):
        d = np.abs(np.asarray(order_hz) - mode_hz) / mode_hz
    return np.nan_to_num(d, nan=np.inf)


def resonance_margin(omega: float, n: int, harmonics: int, modes_hz: Sequence[float]) -> float:
    """Smallest ``detuning`` over piston orders and modes at shaft speed ``omega`` [rad/s] [1].

    ``inf`` when there is no mode.
    """
    if not len(modes_hz):
        return math.inf
    f = piston_orders(n, harmonics) * omega / (2 * math.pi)
    fm = np.asarray(modes_hz)
    return float(np.min(detuning(f[:, None], fm[None, :])))


def resonant_omega(mode_hz: float, order: int, band: float = RESONANCE_BAND) -> tuple[float, float]:
    """The shaft speeds ``(lo, hi)`` [rad/s] at which order ``order`` is near ``mode_hz`` [Hz].

    The open interval where ``detuning(order omega / 2 pi, mode_hz) < band``.
    """
    lo = 2 * math.pi * mode_hz * (1 - band) / order
    hi = 2 * math.pi * mode_hz * (1 + band) / order
    return lo, hi


def true_runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Index ranges ``[i, j]`` (inclusive) of the consecutive ``True`` entries of ``mask``."""
    out, start = [], None
    for i, m in enumerate(mask):
        if m and start is None:
            start = i
        if not m and start is not None:
            out.append((start, i - 1))
            start = None
    if start is not None:
        out.append((start, len(mask) - 1))
    return out


def rms_acceleration(
    amplitudes: np.ndarray,
    orders: np.ndarray,
    omega: float,
    point: str,
    params: PumpParameters,
) -> np.ndarray:
    """Exact RMS acceleration of a periodic steady state at a point (Parseval).

    ``RMS^2 = sum_{k>0} |(k omega)^2 T X_k|^2 / 2`` with ``T`` the point's
    kinematics; the static term ``k = 0`` carries no acceleration.

    Parameters
    ----------
    amplitudes : ndarray (H, 13)
        One-sided complex amplitudes ``X_k`` [m, rad] from
        ``simulate.harmonic_amplitudes``.
    orders : ndarray (H,)
        Their shaft orders ``k`` [1].
    omega : float
        Shaft angular velocity [rad/s].
    point : str
        Measurement point name (``"P1"`` ... ``"P7"``).
    params : PumpParameters
        The pump (for the point's kinematics).

    Returns
    -------
    ndarray (3,)
        RMS acceleration [m/s^2] in X, Y, Z.
    """
    T = resolve_point(point).kinematics(params)
    omega_k = np.asarray(orders, dtype=float) * omega
    acc = (amplitudes @ T.T) * (omega_k**2)[:, None]  # (H, 3) one-sided acceleration amplitudes
    return harmonic_rms(acc, orders)


@dataclass(frozen=True)
class SpeedSweep:
    """RMS accelerations, lightly damped modes and order/mode coincidences against speed.

    Attributes
    ----------
    rpm : ndarray (S,)
        Shaft speeds [rpm].
    points : tuple of str
        Measurement points, each read along its own axis.
    rms : ndarray (S, len(points))
        Exact RMS acceleration [m/s^2].
    light_hz : ndarray (S, L)
        Lightly damped mode frequencies [Hz] at each speed (NaN-padded).
    order_hz : ndarray (K, S)
        Piston-order frequencies [Hz].
    k_orders : ndarray (K,)
        Their shaft orders [1].
    near : ndarray of bool (S,)
        Some order near a lightly damped mode (``detuning < band``).
    hits : tuple of (float, float)
        ``(rpm, Hz)`` of each order/mode crossing in the sweep.
    band, damping : float
        The rule's ``RESONANCE_BAND`` and ``LIGHT_DAMPING`` [1].
    """

    rpm: np.ndarray
    points: tuple[str, ...]
    rms: np.ndarray
    light_hz: np.ndarray
    order_hz: np.ndarray
    k_orders: np.ndarray
    near: np.ndarray
    hits: tuple[tuple[float, float], ...]
    band: float = RESONANCE_BAND
    damping: float = LIGHT_DAMPING

    def clear_ranges(self) -> list[tuple[float, float]]:
        """First and last speed [rpm] of each run of sweep points near no lightly damped mode."""
        return [(float(self.rpm[i]), float(self.rpm[j])) for i, j in true_runs(~self.near)]

    def to_dict(self) -> dict:
        """Plain data for JSON (arrays as lists, NaN padding as ``None``)."""
        light = [[None if math.isnan(v) else float(v) for v in row] for row in self.light_hz]
        return {
            "rpm": self.rpm.tolist(),
            "points": list(self.points),
            "rms": self.rms.tolist(),
            "light_hz": light,
            "order_hz": self.order_hz.tolist(),
            "k_orders": self.k_orders.tolist(),
            "near": self.near.tolist(),
            "hits": [list(h) for h in self.hits],
            "clear_ranges": [list(r) for r in self.clear_ranges()],
            "band": self.band,
            "damping": self.damping,
        }


def speed_sweep(
    params: PumpParameters,
    rpm: np.ndarray,
    points: Sequence[str],
    course: str = "real",
    harmonics: int = 200,
    quiet: bool = True,
) -> SpeedSweep:
    """Sweep the shaft speed: exact RMS at the points, lightly damped modes, near resonances.

    Parameters
    ----------
    params : PumpParameters
        The pump; ``omega`` is replaced by each speed.
    rpm : ndarray (S,)
        Shaft speeds [rpm].
    points : sequence of str
        Measurement points, each read along its own axis.
    course : {"real", "theoretical"}
    harmonics : int
        Highest shaft order [1]; the piston orders are ``k n``, ``k = 1 .. harmonics // n``.
    quiet : bool
        No progress bar.

    Raises
    ------
    ValueError
        If ``harmonics`` keeps no piston order.
    """
    k_orders = piston_orders(params.n, harmonics)
    if k_orders.size < 1:
        raise ValueError(
            f"harmonics = {harmonics} keeps no piston order (n = {params.n}); "
            f"use at least {params.n}"
        )
    rpm = np.asarray(rpm, dtype=float)
    orders = piston_orders(params.n, harmonics, mean=True)
    rms = np.empty((len(rpm), len(points)))
    light: list[np.ndarray] = []
    for s, speed in enumerate(progress(rpm, total=len(rpm), desc="speed sweep", quiet=quiet)):
        p = params.replace(omega=speed * math.pi / 30.0)
        X = harmonic_amplitudes(p, orders, course=course)
        for j, pt in enumerate(points):
            rms[s, j] = rms_acceleration(X, orders, p.omega, pt, p)[
                axis_index(resolve_point(pt).axis)
            ]
        light.append(modes(p).lightly_damped(LIGHT_DAMPING))
    width = max((len(f) for f in light), default=0)
    light_hz = np.full((len(rpm), max(width, 1)), np.nan)
    for s, f in enumerate(light):
        light_hz[s, : len(f)] = f
    order_hz = k_orders[:, None] * rpm[None, :] / 60.0  # (K, S)
    dist = detuning(order_hz[:, :, None], light_hz[None])  # (K, S, L)
    close = dist < RESONANCE_BAND
    hits = []
    for k, m in zip(*np.nonzero(close.any(axis=1)), strict=True):
        s = int(np.argmin(np.where(close[k, :, m], dist[k, :, m], np.inf)))
        f_m = light_hz[s, m]
        hits.append((float(60.0 * f_m / k_orders[k]), float(f_m)))
    return SpeedSweep(
        rpm=rpm,
        points=tuple(points),
        rms=rms,
        light_hz=light_hz,
        order_hz=order_hz,
        k_orders=k_orders,
        near=np.asarray(close.any(axis=(0, 2))),
        hits=tuple(hits),
    )
