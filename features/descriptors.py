"""Descriptors of a phase-trajectory loop: its area in SI units and its shape.

The input is one period of a loop ``(p, q)`` (displacement and velocity, or velocity
and acceleration), sampled uniformly in time. Integrals are evaluated exactly for
the loop's trigonometric interpolant (its Fourier series), so a loop sampled ``S``
times is exact for harmonics below ``S / 4`` and does not suffer the ``(k / S)^2``
under-estimate of the polygon formulas.

Area and the ``T v_rms^2`` identity
-----------------------------------
``area = |1/2 oint (p dq - q dp)|`` (the Green's-theorem area, each part of the plane
counted with its winding number; ``simulate.loops.sampled_loop_area``, the one definition
that the limit rule and the dataset's labels use too). With ``p = sum Re(P_k e^{ik theta})``
and ``q = sum Re(Q_k e^{ik theta})`` it is ``|pi sum_k k Im(P_k conj(Q_k))|``. For
``q = dp/dt`` over a period ``T`` this is ``T q_rms^2`` exactly: the area carries no
more information than the RMS velocity, and the same loop area belongs to
infinitely many shapes. The shape descriptors below carry the rest.

Shape descriptors
-----------------
All are computed on the mean-removed loop in normalised coordinates ``u = p /
sigma_p``, ``w = q / sigma_q`` (in SI units ``v / x`` is about 1e3 and every loop
would look like a vertical line). The loop of an ``n``-piston pump is traced
``cycles = n`` times per revolution; areas and lengths are reported per cycle.

- ``area_norm``: the loop's area in normalised coordinates per cycle. For
  ``q = dp/dt`` it is ``2 pi / cycles`` times the mean order ``q_rms / (Omega p_rms)``.
- ``perimeter``: arc length per cycle (spectral derivative, rectangle rule).
- ``compactness``: ``4 pi area_norm / perimeter^2`` (1 for a circle).
- ``major_axis``, ``minor_axis``, ``eccentricity``, ``orientation``: the ellipse with
  the second moments of the *enclosed region* (Green's theorem, each part of the
  region weighted by its winding number): full axis lengths ``4 sqrt(lambda)``,
  ``sqrt(1 - lambda_2 / lambda_1)``, and the major axis' angle in (-pi/2, pi/2]
  [rad] from the ``u`` axis. The moments of the *contour points* cannot serve: in
  normalised coordinates they are the identity for every loop with ``q = dp/dt``
  (``p`` and ``dp/dt`` are uncorrelated over a period).
- ``hull_area``, ``solidity``: area of the convex hull of the samples, and
  ``area_norm / hull_area`` (1 for a convex loop traced once per cycle; above 1
  when a cycle winds more than once, e.g. where the second piston harmonic
  dominates).
- ``fourier_<j>`` and ``fourier_r<j>``: ``|Z_m| / ||z||`` of the complex contour
  ``z = u + i w``, for the ``j``-th harmonic of the cycle (revolution order ``m = j
  cycles``) turning with the loop (``fourier_j``) or against it (``fourier_rj``).
  Magnitudes do not depend on where the recording started. All lie in [0, 1].

Comparing descriptor values
---------------------------
:func:`descriptor_change` measures a change so that "below 1 %" means the same for
every descriptor: relative change for positive scale-like descriptors (kind
``"ratio"``), absolute change for bounded ones in [0, 1] (``"difference"``: the
eccentricity and the Fourier descriptors, which may pass near zero), and for angles
(``"angle"``) the wrapped difference as a fraction of the period (``pi`` for the
orientation).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial import ConvexHull, QhullError

from simulate.loops import sampled_loop_area

__all__ = [
    "DESCRIPTOR_KINDS",
    "descriptor_change",
    "descriptor_kind",
    "descriptor_names",
    "loop_descriptors",
    "trajectory_descriptors",
]

_SHAPE = (
    "area_norm",
    "perimeter",
    "compactness",
    "major_axis",
    "minor_axis",
    "eccentricity",
    "orientation",
    "hull_area",
    "solidity",
)

#: How each descriptor is compared: ``(kind, period)``; see :func:`descriptor_change`.
DESCRIPTOR_KINDS: dict[str, tuple[str, float | None]] = {
    "area": ("ratio", None),
    "area_norm": ("ratio", None),
    "perimeter": ("ratio", None),
    "compactness": ("ratio", None),
    "major_axis": ("ratio", None),
    "minor_axis": ("ratio", None),
    "eccentricity": ("difference", None),
    "orientation": ("angle", math.pi),
    "hull_area": ("ratio", None),
    "solidity": ("ratio", None),
}


def descriptor_names(*, n_fourier: int = 3, labels: tuple[str, str] = ("x", "v")) -> list[str]:
    """Keys of :func:`trajectory_descriptors`, in order."""
    names = ["area", f"{labels[0]}_pp", f"{labels[1]}_pp", *_SHAPE]
    for j in range(1, n_fourier + 1):
        names += [f"fourier_{j}", f"fourier_r{j}"]
    return names


def descriptor_kind(name: str) -> tuple[str, float | None]:
    """``(kind, period)`` of a descriptor name: ``"ratio"``, ``"difference"`` or ``"angle"``."""
    if name in DESCRIPTOR_KINDS:
        return DESCRIPTOR_KINDS[name]
    if name.endswith("_pp"):
        return ("ratio", None)
    if name.startswith("fourier_"):
        return ("difference", None)
    raise ValueError(f"unknown descriptor {name!r}")


def descriptor_change(
    before: np.ndarray | float, after: np.ndarray | float, kind: str, period: float | None = None
) -> np.ndarray:
    """Size of the change from ``before`` to ``after`` on a common scale (1 = 100 %).

    Parameters
    ----------
    before, after : array_like
        Descriptor values [the descriptor's unit].
    kind : {"ratio", "difference", "angle"}
        ``"ratio"``: ``|after - before| / |before|``; ``"difference"``: ``|after -
        before|`` (for bounded descriptors in [0, 1]); ``"angle"``: the difference
        wrapped to ``(-period/2, period/2]``, divided by ``period``.
    period : float, optional
        Period of an angle [rad].
    """
    b = np.asarray(before, dtype=float)
    a = np.asarray(after, dtype=float)
    if kind == "ratio":
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.abs(a - b) / np.abs(b)
    if kind == "difference":
        return np.abs(a - b)
    if kind == "angle":
        if not period:
            raise ValueError("an angle needs its period [rad]")
        d = np.mod(a - b + period / 2, period) - period / 2
        return np.abs(d) / period
    raise ValueError(f"kind must be 'ratio', 'difference' or 'angle', got {kind!r}")


def _hull_area(u: np.ndarray, w: np.ndarray) -> float:
    try:
        return float(ConvexHull(np.column_stack([u, w])).volume)
    except (QhullError, ValueError):
        return 0.0


def _check_loops(
    p: np.ndarray, q: np.ndarray, cycles: int, n_fourier: int
) -> tuple[np.ndarray, np.ndarray, int]:
    """The loops' coordinates (C, S) as float64 and the cycles, or ``ValueError``."""
    p = np.atleast_2d(np.asarray(p, dtype=float))
    q = np.atleast_2d(np.asarray(q, dtype=float))
    if p.shape != q.shape or p.ndim != 2:
        raise ValueError(f"the two coordinates must have the same shape, got {p.shape}, {q.shape}")
    S = p.shape[1]
    if S < 4:
        raise ValueError(f"a loop needs at least 4 samples, got {S}")
    if isinstance(cycles, bool) or int(cycles) != cycles or cycles < 1:
        raise ValueError(f"cycles must be a positive integer, got {cycles!r}")
    if isinstance(n_fourier, bool) or int(n_fourier) != n_fourier or n_fourier < 0:
        raise ValueError(f"n_fourier must be a non-negative integer, got {n_fourier!r}")
    if not (np.all(np.isfinite(p)) and np.all(np.isfinite(q))):
        raise ValueError("loop coordinates hold NaN or infinite values")
    return p, q, int(cycles)


def _region_moments(
    u: np.ndarray, w: np.ndarray, du: np.ndarray, dw: np.ndarray, h: float, sgn: np.ndarray
) -> dict[str, np.ndarray]:
    """Axes [1], eccentricity [1] and orientation [rad] of the region each normalised loop
    ``(u, w)`` (C, S) encloses: its second moments by Green's theorem, oriented positively
    (``sgn``: the sign of its area; ``du``, ``dw``: the derivatives in the angle, step ``h``)."""
    out: dict[str, np.ndarray] = {}
    u2, w2 = u * u, w * w
    A = sgn * h * np.sum(u * dw, axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        m10 = sgn * h * np.sum(u2 * dw, axis=1) / (2 * A)
        m01 = -sgn * h * np.sum(w2 * du, axis=1) / (2 * A)
        m20 = sgn * h * np.sum(u2 * u * dw, axis=1) / (3 * A) - m10 * m10
        m02 = -sgn * h * np.sum(w2 * w * du, axis=1) / (3 * A) - m01 * m01
        m11 = sgn * h * np.sum(u2 * w * dw, axis=1) / (2 * A) - m10 * m01
    half = 0.5 * (m20 + m02)
    disc = np.hypot(0.5 * (m20 - m02), m11)
    l1, l2 = half + disc, half - disc
    out["major_axis"] = 4 * np.sqrt(np.maximum(l1, 0))
    out["minor_axis"] = 4 * np.sqrt(np.maximum(l2, 0))
    with np.errstate(divide="ignore", invalid="ignore"):
        out["eccentricity"] = np.sqrt(np.clip(1 - l2 / l1, 0, 1))
    ori = 0.5 * np.arctan2(2 * m11, m20 - m02)
    out["orientation"] = np.where(ori <= -np.pi / 2, ori + np.pi, ori)
    return out


def loop_descriptors(
    p: np.ndarray,
    q: np.ndarray,
    *,
    cycles: int = 1,
    n_fourier: int = 3,
    labels: tuple[str, str] = ("x", "v"),
) -> dict[str, np.ndarray]:
    """:func:`trajectory_descriptors` of several loops at once: rows of (C, S) arrays.

    Returns a dict of arrays of shape (C,), keys as :func:`descriptor_names`.
    """
    p, q, c = _check_loops(p, q, cycles, n_fourier)
    C, S = p.shape
    out: dict[str, np.ndarray] = {}
    p = p - p.mean(axis=1, keepdims=True)
    q = q - q.mean(axis=1, keepdims=True)
    P = np.fft.rfft(p, axis=1) / S
    Q = np.fft.rfft(q, axis=1) / S
    signed = sampled_loop_area(P, Q, S)
    out["area"] = np.abs(signed)
    out[f"{labels[0]}_pp"] = np.ptp(p, axis=1)
    out[f"{labels[1]}_pp"] = np.ptp(q, axis=1)

    sp, sq = p.std(axis=1), q.std(axis=1)
    if np.any(sp <= 0) or np.any(sq <= 0):
        raise ValueError("degenerate loop: one coordinate does not vary")
    u, w = p / sp[:, None], q / sq[:, None]
    U, W = P / sp[:, None], Q / sq[:, None]
    an = signed / (sp * sq)  # signed normalised area per revolution
    k = np.arange(U.shape[1])
    du = np.fft.irfft(1j * k * U * S, n=S, axis=1)  # d u / d theta
    dw = np.fft.irfft(1j * k * W * S, n=S, axis=1)
    h = 2 * np.pi / S
    perim = h * np.sqrt(du * du + dw * dw).sum(axis=1)
    area1 = np.abs(an) / c
    perim1 = perim / c
    out["area_norm"] = area1
    out["perimeter"] = perim1
    out["compactness"] = 4 * np.pi * area1 / perim1**2

    sgn = np.where(an < 0, -1.0, 1.0)
    out |= _region_moments(u, w, du, dw, h, sgn)

    hull = np.array([_hull_area(u[i], w[i]) for i in range(C)])
    out["hull_area"] = hull
    with np.errstate(divide="ignore", invalid="ignore"):
        out["solidity"] = area1 / hull
    # A loop enclosing no area (to rounding, relative to its size) has no region moments.
    flat = np.abs(an) <= 1e-12 * perim**2
    for key in ("major_axis", "minor_axis", "eccentricity", "orientation", "solidity"):
        out[key] = np.where(flat, np.nan, out[key])

    Z = np.fft.fft(u + 1j * w, axis=1) / S
    norm = np.sqrt(np.sum(np.abs(Z) ** 2, axis=1))
    rows = np.arange(C)
    for j in range(1, int(n_fourier) + 1):
        m = j * c
        co = np.where(sgn > 0, m, -m) % S
        out[f"fourier_{j}"] = np.abs(Z[rows, co]) / norm
        out[f"fourier_r{j}"] = np.abs(Z[rows, (-co) % S]) / norm
    return out


def trajectory_descriptors(
    displacement: np.ndarray,
    velocity: np.ndarray,
    *,
    cycles: int = 1,
    n_fourier: int = 3,
    labels: tuple[str, str] = ("x", "v"),
) -> dict[str, float]:
    """Area and shape descriptors of a phase-trajectory loop over one period.

    Parameters
    ----------
    displacement : array_like, shape (S,)
        First coordinate [m] over exactly one period, uniformly sampled in time
        (the loop is closed from the last sample to the first).
    velocity : array_like, shape (S,)
        Second coordinate [m/s], same samples. Any plane works: pass velocity
        [m/s] and acceleration [m/s^2] with ``labels=("v", "a")`` for the
        velocity-acceleration plane.
    cycles : int
        Times the loop is traced per period (``n_pistons`` for one revolution of a
        pump); per-cycle quantities divide by it.
    n_fourier : int
        Number of cycle harmonics in the Fourier shape descriptors.
    labels : (str, str)
        Names of the coordinates in the peak-to-peak keys (``x_pp``, ``v_pp``).

    Returns
    -------
    dict[str, float]
        ``area`` [m^2/s] (absolute signed area over the period, ``T v_rms^2`` when
        ``v = dx/dt``), ``x_pp`` [m], ``v_pp`` [m/s], and the dimensionless
        ``area_norm``, ``perimeter``, ``compactness``, ``major_axis``,
        ``minor_axis``, ``eccentricity``, ``orientation`` [rad], ``hull_area``,
        ``solidity``, ``fourier_1``, ``fourier_r1``, ... (see the module docstring).
        For a loop that encloses no area (``q`` proportional to ``p``) the region
        moments and the solidity are undefined and NaN.

    Raises
    ------
    ValueError
        For arrays of different shapes, fewer than 4 samples, non-finite values
        or a coordinate that does not vary.
    """
    p = np.asarray(displacement, dtype=float)
    q = np.asarray(velocity, dtype=float)
    if p.ndim != 1 or q.shape != p.shape:
        raise ValueError(
            f"displacement and velocity must be 1-D of equal length, got {p.shape} and {q.shape}"
        )
    d = loop_descriptors(p[None], q[None], cycles=cycles, n_fourier=n_fourier, labels=labels)
    return {key: float(val[0]) for key, val in d.items()}
