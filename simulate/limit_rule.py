"""The limit rule on any measure of a wear sweep: where it stops changing, and its result.

Sec. 5 of [1]: beyond limit values of ``C_Sw`` and ``K_Sw`` the phase trajectories stop
changing (the *limit trajectory*). Given a measure at each factor of a rising sweep, the
limit is the smallest factor past which the measure changes by less than ``tol`` per step,
and stays so (``converged_index``); ``find_limit`` applies it to a measure given as data and
returns a ``LimitResult``. The measure of the physics (phase-loop areas of the pump along a
doubling sweep) and ``limit_factor``, the rule applied to it, live in ``simulate.limit``; the
loop area itself in ``simulate.loops``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from .parameters import WEAR_ELEMENTS, PumpParameters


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
    """The limit of a wear sweep (``find_limit``; ``simulate.limit.limit_factor`` on the physics).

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
