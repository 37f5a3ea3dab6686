"""The limit trajectory as a number: phase-loop areas along a wear sweep and the stopping rule.

Sec. 5 of [1]: beyond limit values of ``C_Sw`` and ``K_Sw`` the phase trajectories
stop changing (the *limit trajectory*), and the paper asks for a quantitative
measure. Here the measure is the area of the displacement-velocity loop over
one revolution, and the limit is the smallest wear factor of a doubling sweep
past which the measure changes by less than ``tol`` per doubling, and stays so.

``find_limit`` (and ``sweep_limit``, the physics swept) and the dataset generator both use
``converged_index``, so the two can never disagree.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .matrices import assemble
from .parameters import WEAR_ELEMENTS, PumpParameters, element_wear, swash_plate_wear
from .points import MeasurementPoint, axis_index, resolve_point
from .pressure import piston_orders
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


@dataclass(frozen=True)
class LimitResult:
    """The limit of a wear sweep (``find_limit``, ``limit_factor``, ``simulate.limit.sweep_limit``).

    Attributes
    ----------
    factor : float or None
        The limit wear factor [1] (None: the measure still changes at the end of the sweep).
    index : int or None
        Its index in ``factors``.
    bracket : tuple of (float or None, float or None)
        The sweep's factors just before and just after ``factor``: the limit lies
        in ``(bracket[0], factor]`` at the sweep's resolution. ``(last factor,
        None)`` when there is no limit.
    tol : float
        The threshold of relative change per step [1].
    factors : ndarray (F,)
        The sweep [1].
    measure : ndarray (F, m)
        The measure, one column per quantity (loop areas [m^2/s] at the points).
    changes : ndarray (F-1, m)
        ``r_j`` per column (``relative_change``).
    columns : tuple of str
        Column names (the points; ``"0"``, ``"1"``, ... if none were given).
    column_factors : dict of str to (float or None)
        The limit of each column alone; ``factor`` is their maximum (None if any is None).
    column_index : dict of str to (int or None)
    element : str
        The worn element (``simulate.element_wear``).
    nominal_values : dict of str to float
        Its fields at factor 1 (``C_Sw`` [N s/m] and ``K_Sw`` [N/m] for the swash plate).
    course : str
        The pressure course of the physics sweep (``""`` for a measure given as data).
    """

    factor: float | None
    index: int | None
    bracket: tuple[float | None, float | None]
    tol: float
    factors: np.ndarray
    measure: np.ndarray
    changes: np.ndarray
    columns: tuple[str, ...]
    column_factors: dict[str, float | None]
    column_index: dict[str, int | None]
    element: str = "swash_plate"
    nominal_values: dict[str, float] = field(default_factory=dict)
    course: str = ""

    @property
    def found(self) -> bool:
        """True when the measure settles within the sweep."""
        return self.factor is not None

    @property
    def values(self) -> dict[str, float] | None:
        """The worn element's fields at the limit: ``nominal_values`` times ``factor``."""
        if self.factor is None:
            return None
        return {k: v * self.factor for k, v in self.nominal_values.items()}

    @property
    def C_Sw(self) -> float | None:
        """Shoe/swash-plate damping at the limit [N s/m] (swash-plate sweeps; else None)."""
        return None if self.values is None else self.values.get("C_Sw")

    @property
    def K_Sw(self) -> float | None:
        """Shoe/swash-plate stiffness at the limit [N/m] (swash-plate sweeps; else None)."""
        return None if self.values is None else self.values.get("K_Sw")

    @property
    def nominal(self) -> tuple[float, ...]:
        """The element's fields at factor 1, ``(C_Sw, K_Sw)`` for the swash plate."""
        return tuple(self.nominal_values.values())

    def column(self, name: str | int) -> LimitResult:
        """The ``LimitResult`` of one column alone (by name or position)."""
        j = self.columns.index(name) if isinstance(name, str) else int(name)
        if not 0 <= j < len(self.columns):
            raise ValueError(f"column {name!r} is not one of {', '.join(self.columns)}")
        return _result(
            self.factors,
            self.measure[:, j : j + 1],
            self.tol,
            (self.columns[j],),
            self.element,
            self.nominal_values,
            self.course,
        )

    def summary(self) -> dict:
        """Plain-data summary: factor, C_Sw, K_Sw, bracket, tol and the per-column limits."""
        return {
            "limit_factor": self.factor,
            "C_Sw": self.C_Sw,
            "K_Sw": self.K_Sw,
            "bracket": list(self.bracket),
            "tol": self.tol,
            "per_column": dict(self.column_factors),
            "factors": self.factors.tolist(),
        }

    def to_dict(self) -> dict:
        """Plain data for JSON, the keys of the dataset manifest's ``limit``.

        ``limit_factor``, ``per_point`` (column -> factor), ``factors``, ``areas`` (the
        measure), ``tol``, ``course``, ``element``.
        """
        return {
            "limit_factor": self.factor,
            "per_point": dict(self.column_factors),
            "factors": self.factors.tolist(),
            "areas": self.measure.tolist(),
            "tol": self.tol,
            "course": self.course,
            "element": self.element,
        }


def check_sweep(factors: Sequence[float] | np.ndarray) -> np.ndarray:
    """``factors`` [1] as an array; ``ValueError`` unless 1-D, >= 2, finite, positive, rising."""
    f = np.asarray(factors, dtype=float)
    if f.ndim != 1 or f.size < 2:
        raise ValueError(
            f"factors must be a 1-D sweep of at least 2 wear factors, got shape {f.shape}"
        )
    if not np.all(np.isfinite(f)) or np.any(f <= 0):
        raise ValueError("factors must be finite and positive [1]")
    if np.any(np.diff(f) <= 0):
        raise ValueError("factors must increase strictly (a doubling sweep 1, 2, 4, ...)")
    return f


def _result(f, m, tol, names, element, nominal_values, course) -> LimitResult:
    idx = converged_index(m, tol)
    col_idx = {n: converged_index(m[:, j], tol) for j, n in enumerate(names)}
    col_fac = {n: (None if i is None else float(f[i])) for n, i in col_idx.items()}
    if idx is None:
        factor = None
        bracket: tuple[float | None, float | None] = (float(f[-1]), None)
    else:
        factor = float(f[idx])
        bracket = (
            float(f[idx - 1]) if idx > 0 else None,
            float(f[idx + 1]) if idx + 1 < f.size else None,
        )
    return LimitResult(
        factor=factor,
        index=idx,
        bracket=bracket,
        tol=float(tol),
        factors=f,
        measure=m,
        changes=relative_change(m),
        columns=tuple(names),
        column_factors=col_fac,
        column_index=col_idx,
        element=element,
        nominal_values=dict(nominal_values),
        course=course,
    )


def find_limit(
    factors: Sequence[float] | np.ndarray,
    measure: Sequence | np.ndarray,
    *,
    tol: float = 0.01,
    params: PumpParameters | None = None,
    columns: Sequence[str] | None = None,
    element: str = "swash_plate",
    course: str = "",
) -> LimitResult:
    """The smallest factor of a sweep past which ``measure`` changes by less than ``tol``.

    Parameters
    ----------
    factors : array_like (F,)
        Wear factors [1], strictly increasing and positive; the rule compares
        consecutive entries, so ``tol`` is "per doubling" for the doubling sweep
        ``1, 2, 4, ...`` that the generator uses (``DEFAULT_FACTORS``).
    measure : array_like (F,) or (F, m)
        A measure of the trajectories at each factor (e.g. loop areas [m^2/s] at m
        points); finite. With m columns, every column must have settled.
    tol : float
        Relative change per step below which the measure counts as settled [1], > 0.
    params : PumpParameters, optional
        The pump whose ``element`` fields the factor multiplies (default: Table 1;
        ``C_Sw`` 1.86e6 N s/m and ``K_Sw`` 4.3e7 N/m for the swash plate).
    columns : sequence of str, optional
        Names of the measure's columns (e.g. the points ``("P1", "P4", "P7")``).
    element : str
        The worn element (``simulate.element_wear``).
    course : str
        The pressure course the measure was computed with (recorded only).

    Returns
    -------
    LimitResult

    Raises
    ------
    ValueError
        If the sweep is not strictly increasing and positive, the shapes disagree,
        the measure is not finite, or ``tol`` is not positive.
    """
    f = check_sweep(factors)
    m = np.asarray(measure, dtype=float)
    if m.ndim == 1:
        m = m[:, None]
    if m.ndim != 2 or m.shape[0] != f.size or m.shape[1] < 1:
        raise ValueError(
            f"measure must have shape ({f.size},) or ({f.size}, m) to match "
            f"{f.size} factors, got {np.shape(measure)}"
        )
    if not np.all(np.isfinite(m)):
        raise ValueError("measure must be finite")
    if (
        isinstance(tol, bool)
        or not isinstance(tol, int | float)
        or not (math.isfinite(tol) and tol > 0)
    ):
        raise ValueError(f"tol must be a positive number [1], got {tol!r}")
    names = (
        tuple(str(c) for c in columns)
        if columns is not None
        else tuple(str(j) for j in range(m.shape[1]))
    )
    if len(names) != m.shape[1]:
        raise ValueError(f"columns has {len(names)} names for {m.shape[1]} measure columns")
    if element not in WEAR_ELEMENTS:
        raise ValueError(f"element must be one of {sorted(WEAR_ELEMENTS)}, got {element!r}")
    params = params if params is not None else PumpParameters()
    nominal = {k: float(getattr(params, k)) for k in WEAR_ELEMENTS[element]}
    return _result(f, m, tol, names, element, nominal, course)


def loop_areas(
    params: PumpParameters,
    factors: Sequence[float] = DEFAULT_FACTORS,
    points: Sequence[str | MeasurementPoint] = LIMIT_POINTS,
    *,
    course: str = "real",
    harmonics: int = 200,
    element: str = "swash_plate",
    structure: Mapping[str, Any] | None = None,
) -> np.ndarray:
    """Phase-loop areas [m^2/s] over one revolution at each point, for each wear factor.

    The exact area (``signed_loop_area``, absolute) of the displacement-velocity loop of
    the steady state (``simulate.harmonic_amplitudes``) along each point's own axis;
    ``element`` is worn by each factor (``simulate.element_wear``). Returns an array
    (len(factors), len(points)). ``structure``: keywords of
    ``simulate.assemble`` (``gyroscopic_sign``, ``equations``: a model-structure variant).
    """
    pts = [resolve_point(p) for p in points]
    orders = piston_orders(params.n, harmonics, mean=True)
    omega_k = orders * params.omega
    out = np.empty((len(factors), len(pts)))
    for i, f in enumerate(factors):
        worn = element_wear(params, element, f)
        S = assemble(worn, **(structure or {}))
        X = harmonic_amplitudes(worn, orders, course=course, system=S)
        for j, pt in enumerate(pts):
            T = pt.kinematics(worn)[axis_index(pt.axis)]
            a = X @ T
            out[i, j] = abs(float(signed_loop_area(a, 1j * omega_k * a, orders)))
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
    structure: Mapping[str, Any] | None = None,
) -> LimitResult:
    """The wear factor of the limit trajectory on ``params`` (default: the nominal pump).

    For each point, the limit is the smallest factor ``f`` of the doubling sweep
    with ``|A(2f) - A(f)| / A(f) < tol`` for every later factor; the pump's
    ``limit_factor`` is the largest over the points (``structure``: as in ``loop_areas``).
    Returns a ``LimitResult`` (``to_dict()`` gives the manifest's ``limit``).
    """
    params = params if params is not None else PumpParameters()
    pts = [resolve_point(p) for p in points]
    areas = loop_areas(params, factors, pts, course=course, element=element, structure=structure)
    names = [pt if isinstance(pt, str) else pt.name for pt in points]
    return find_limit(
        factors, areas, tol=tol, params=params, columns=names, element=element, course=course
    )


def sweep_limit(
    params: PumpParameters | None = None,
    factors: Sequence[float] = DEFAULT_FACTORS,
    points: Sequence[str | MeasurementPoint] = LIMIT_POINTS,
    *,
    tol: float = 0.01,
    course: str = "real",
) -> LimitResult:
    """Sweep the physics model and find its limit: ``simulate.limit.loop_areas`` -> ``find_limit``.

    The measure is the phase-loop area [m^2/s] over one revolution at each point,
    along the point's own axis, of ``params`` (default Table 1) with ``C_Sw`` and
    ``K_Sw`` multiplied by each factor. For the defaults this is exactly
    ``simulate.limit.limit_factor`` (8.0 for the nominal pump).
    """
    pts = [resolve_point(p) for p in points]
    if not pts:
        raise ValueError("points must name at least one measurement point")
    return limit_factor(params, check_sweep(factors).tolist(), pts, tol=tol, course=course)


def phase_loops(
    params: PumpParameters | None,
    factors: Sequence[float],
    points: Sequence[str | MeasurementPoint] = LIMIT_POINTS,
    *,
    course: str = "real",
    samples_per_rev: int = 1024,
    harmonics: int = 200,
) -> dict[str, np.ndarray]:
    """Displacement and velocity over one revolution at each point, for each wear factor.

    Uses ``simulate.steady_state`` sampled ``samples_per_rev`` times over one
    revolution (along each point's own axis).

    Returns
    -------
    dict
        ``{point: array (len(factors), 2, samples_per_rev)}`` with ``[:, 0]``
        displacement [m] and ``[:, 1]`` velocity [m/s].
    """
    params = params if params is not None else PumpParameters()
    names = [resolve_point(p).name for p in points]
    out = {name: np.empty((len(factors), 2, samples_per_rev)) for name in names}
    for i, fac in enumerate(factors):
        loops = one_revolution(
            swash_plate_wear(params, float(fac)),
            points,
            course=course,
            harmonics=harmonics,
            samples_per_rev=samples_per_rev,
        )
        for name in names:
            out[name][i, 0], out[name][i, 1] = loops[name]
    return out
