"""The limit trajectory as a number: phase-loop areas along a wear sweep and the stopping rule.

Sec. 5 of [1]: beyond limit values of ``C_Sw`` and ``K_Sw`` the phase trajectories
stop changing (the *limit trajectory*), and the paper asks for a quantitative
measure. Here the measure is the area of the displacement-velocity loop over
one revolution, and the limit is the smallest wear factor of a doubling sweep
past which the measure changes by less than ``tol`` per doubling, and stays so.

``models.find_limit`` and the dataset generator both use ``converged_index``, so
the two can never disagree.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from .matrices import assemble
from .parameters import PumpParameters, element_wear
from .points import MeasurementPoint, axis_index, resolve_point
from .solve import harmonic_amplitudes, steady_state

#: The doubling sweep of the wear factor used for ``limit_factor``: 1, 2, 4, ..., 8192.
DEFAULT_FACTORS: tuple[float, ...] = tuple(float(2**j) for j in range(14))

#: The points (and their axes) at which the limit is measured: P1 (X), P4 (Y), P7 (Z).
LIMIT_POINTS: tuple[str, ...] = ("P1", "P4", "P7")


def signed_loop_area(a: np.ndarray, b: np.ndarray, orders: np.ndarray) -> np.ndarray:
    """Signed area ``1/2 oint (x dy - y dx)`` of a closed curve from its harmonics (Green).

    ``x(theta) = sum_k Re(a_k exp(i k theta))`` and ``y`` likewise with ``b_k``, over one
    period ``theta in [0, 2 pi)``: the area is ``pi sum_k k Im(a_k conj(b_k))`` exactly
    (different orders enclose no area together), positive when the curve turns
    counter-clockwise. This is the one definition of a phase-loop area in pumpwear: the
    limit rule and the dataset labels (``loop_areas``) and the features
    (``features.descriptors``) use it.

    Parameters
    ----------
    a, b : ndarray (..., H)
        One-sided complex amplitudes of the two coordinates, orders along the last axis.
    orders : ndarray (H,)
        The order ``k`` of each amplitude (cycles per period).

    Returns
    -------
    numpy.ndarray
        Shape ``a.shape[:-1]``, in the product of the coordinates' units (``[m^2/s]``
        for displacement and velocity).
    """
    k = np.asarray(orders)
    return np.pi * np.sum(k * np.imag(np.asarray(a) * np.conj(np.asarray(b))), axis=-1)


def sampled_loop_area(P: np.ndarray, Q: np.ndarray, n_samples: int) -> np.ndarray:
    """``signed_loop_area`` of sampled periodic coordinates from ``P = rfft(p) / S`` (..., M).

    ``S = n_samples`` samples cover exactly one period. The one-sided amplitudes are
    ``2 P_k``; the Nyquist bin of an even ``S`` has no direction of travel and adds no
    area. Exact for a band-limited curve (orders below ``S / 2``), where the polygon
    through the samples is only an approximation (it falls short by O((k / S)^2)).
    """
    k = np.arange(np.shape(P)[-1])
    if n_samples % 2 == 0:
        k[-1] = 0
    return signed_loop_area(2 * np.asarray(P), 2 * np.asarray(Q), k)


def loop_area(x: np.ndarray, v: np.ndarray) -> float:
    """Absolute area [m^2/s] of the closed loop ``(x, v)`` sampled over exactly one period.

    ``|sampled_loop_area|`` of the samples (the Green's-theorem area of the band-limited
    curve through them). When ``v = dx/dt`` over the period ``T`` it equals
    ``T v_rms^2`` (mean removed) up to the orders at or above ``S / 2``, which it leaves out.
    """
    x = np.asarray(x, dtype=float)
    v = np.asarray(v, dtype=float)
    S = x.size
    return float(abs(sampled_loop_area(np.fft.rfft(x) / S, np.fft.rfft(v) / S, S)))


def relative_change(measure: np.ndarray) -> np.ndarray:
    """``r_j = |m_{j+1} - m_j| / |m_j|`` along the first axis (shape (F-1,) or (F-1, m))."""
    m = np.asarray(measure, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.abs(m[1:] - m[:-1]) / np.abs(m[:-1])
    return np.where(np.isfinite(r), r, np.inf)


def converged_index(measure: np.ndarray, tol: float = 0.01) -> int | None:
    """Index ``j`` of the first sweep entry from which every later change is below ``tol``.

    ``measure`` has shape (F,) or (F, m), one row per factor of a doubling sweep.
    Entry ``j`` qualifies when ``r_{j'} < tol`` for every ``j' >= j`` and every
    column, with ``r_j = |m_{j+1} - m_j| / |m_j|``. Returns ``None`` if even the
    last change is not below ``tol`` (no limit within the sweep).
    """
    if not (math.isfinite(tol) and tol > 0):
        raise ValueError(f"tol must be > 0, got {tol!r}")
    m = np.asarray(measure, dtype=float)
    if m.ndim == 1:
        m = m[:, None]
    if m.ndim != 2 or m.shape[0] < 2:
        raise ValueError("measure must have shape (F,) or (F, m) with F >= 2")
    r = relative_change(m).max(axis=1)  # (F-1,)
    ok = r < tol
    if not ok[-1]:
        return None
    j = len(ok)
    while j > 0 and ok[j - 1]:
        j -= 1
    return j


def loop_areas(
    params: PumpParameters,
    factors: Sequence[float] = DEFAULT_FACTORS,
    points: Sequence[str | MeasurementPoint] = LIMIT_POINTS,
    *,
    course: str = "real",
    harmonics: int = 200,
    samples_per_rev: int = 4096,
    element: str = "swash_plate",
) -> np.ndarray:
    """Phase-loop areas [m^2/s] over one revolution at each point, for each wear factor.

    The exact area (``signed_loop_area``, absolute) of the displacement-velocity loop of
    the steady state (``simulate.harmonic_amplitudes``) along each point's own axis;
    ``element`` is worn by each factor (``simulate.element_wear``). Returns an array
    (len(factors), len(points)). ``samples_per_rev`` is not used any more (the area was
    the polygon through that many samples, short of the exact one by O((k / S)^2)); it
    is kept so that calls naming it still work.
    """
    pts = [resolve_point(p) for p in points]
    orders = np.arange(0, harmonics + 1, params.n)
    Om = orders * params.omega
    out = np.empty((len(factors), len(pts)))
    for i, f in enumerate(factors):
        worn = element_wear(params, element, f)
        X = harmonic_amplitudes(worn, orders, course=course, system=assemble(worn))
        for j, pt in enumerate(pts):
            T = pt.kinematics(worn)[axis_index(pt.axis)]
            a = X @ T
            out[i, j] = abs(float(signed_loop_area(a, 1j * Om * a, orders)))
    return out


def one_revolution(
    params: PumpParameters,
    points: Sequence[str | MeasurementPoint] = LIMIT_POINTS,
    *,
    course: str = "real",
    harmonics: int = 200,
    samples_per_rev: int = 1024,
) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Displacement [m] and velocity [m/s] along each point's own axis over one revolution.

    ``simulate.steady_state`` sampled ``samples_per_rev`` times over exactly one shaft
    period ``2 pi / omega`` (the phase trajectory of Figs. 8-12). Returns
    ``{point name: (x, v)}``.
    """
    pts = [resolve_point(p) for p in points]
    period = 2 * math.pi / params.omega
    r = steady_state(params, samples_per_rev / period, period, course=course, harmonics=harmonics)
    return {
        p.name: (
            r.point(p, "displacement")[:, axis_index(p.axis)],
            r.point(p, "velocity")[:, axis_index(p.axis)],
        )
        for p in pts
    }


def limit_factor(
    params: PumpParameters | None = None,
    factors: Sequence[float] = DEFAULT_FACTORS,
    points: Sequence[str | MeasurementPoint] = LIMIT_POINTS,
    *,
    tol: float = 0.01,
    course: str = "real",
    element: str = "swash_plate",
) -> dict:
    """The wear factor of the limit trajectory on ``params`` (default: the nominal pump).

    For each point, the limit is the smallest factor ``f`` of the doubling sweep
    with ``|A(2f) - A(f)| / A(f) < tol`` for every later factor; the pump's
    ``limit_factor`` is the largest over the points. Returns a dict with
    ``limit_factor``, ``per_point`` (point -> factor), ``factors`` and ``areas``.
    """
    params = params if params is not None else PumpParameters()
    areas = loop_areas(params, factors, points, course=course, element=element)
    per_point = {}
    for j, pt in enumerate(points):
        name = pt if isinstance(pt, str) else pt.name
        idx = converged_index(areas[:, j], tol)
        per_point[name] = None if idx is None else float(factors[idx])
    known = [v for v in per_point.values() if v is not None]
    lim = None if len(known) < len(per_point) else max(known)
    return {
        "limit_factor": lim,
        "per_point": per_point,
        "factors": [float(f) for f in factors],
        "areas": areas.tolist(),
        "tol": tol,
        "course": course,
        "element": element,
    }
