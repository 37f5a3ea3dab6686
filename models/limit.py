"""The limit trajectory as a number: the wear factor past which a measure stops changing.

Sec. 5 of [1] finds that beyond limit values of ``C_Sw`` and ``K_Sw`` the phase
trajectories no longer change (the *limit trajectory*, where dry abrasion sets
in). ``find_limit`` turns a sweep of wear factors and a measure of the
trajectories (e.g. the loop areas of ``simulate.limit.loop_areas``) into that
limit, with ``simulate.limit.converged_index``: the rule the dataset generator
uses for ``limit_factor`` and the ``beyond_limit`` label, so the two always agree.

The rule: with ``r_j = |m_{j+1} - m_j| / |m_j|`` the relative change from sweep
entry ``j`` to ``j + 1`` (per doubling for a doubling sweep), the limit is the
smallest factor ``f_j`` with ``r_{j'} < tol`` for every ``j' >= j`` and every column
of the measure.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from simulate.limit import (
    DEFAULT_FACTORS,
    LIMIT_POINTS,
    converged_index,
    loop_areas,
    one_revolution,
    relative_change,
)
from simulate.parameters import PumpParameters, swash_plate_wear
from simulate.points import MeasurementPoint, resolve_point


@dataclass(frozen=True)
class LimitResult:
    """The limit of a wear sweep (see ``find_limit``).

    Attributes
    ----------
    factor : float or None
        The limit wear factor [1] (None: the measure still changes at the end of the sweep).
    index : int or None
        Its index in ``factors``.
    C_Sw, K_Sw : float or None
        Shoe/swash-plate damping [N s/m] and stiffness [N/m] at ``factor``: the
        nominal values of ``params`` times the factor.
    bracket : tuple of (float or None, float or None)
        The sweep's factors just before and just after ``factor``: the limit lies
        in ``(bracket[0], factor]`` at the sweep's resolution. ``(last factor,
        None)`` when there is no limit.
    tol : float
        The threshold of relative change per step [1].
    factors : ndarray (F,)
        The sweep [1].
    measure : ndarray (F, m)
        The measure, one column per quantity.
    changes : ndarray (F-1, m)
        ``r_j`` per column.
    columns : tuple of str
        Column names (``"0"``, ``"1"``, ... if none were given).
    column_factors : dict of str to (float or None)
        The limit of each column alone; ``factor`` is their maximum (None if any is None).
    column_index : dict of str to (int or None)
    nominal : tuple of float
        ``(C_Sw, K_Sw)`` at factor 1 [N s/m, N/m].
    """

    factor: float | None
    index: int | None
    C_Sw: float | None
    K_Sw: float | None
    bracket: tuple[float | None, float | None]
    tol: float
    factors: np.ndarray
    measure: np.ndarray
    changes: np.ndarray
    columns: tuple[str, ...]
    column_factors: dict[str, float | None]
    column_index: dict[str, int | None]
    nominal: tuple[float, float]

    @property
    def found(self) -> bool:
        """True when the measure settles within the sweep."""
        return self.factor is not None

    def column(self, name: str | int) -> LimitResult:
        """The ``LimitResult`` of one column alone (by name or position)."""
        j = self.columns.index(name) if isinstance(name, str) else int(name)
        if not 0 <= j < len(self.columns):
            raise ValueError(f"column {name!r} is not one of {', '.join(self.columns)}")
        params = PumpParameters().replace(C_Sw=self.nominal[0], K_Sw=self.nominal[1])
        return find_limit(
            self.factors,
            self.measure[:, j],
            tol=self.tol,
            params=params,
            columns=(self.columns[j],),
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


def _check_sweep(factors: Sequence[float] | np.ndarray) -> np.ndarray:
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


def find_limit(
    factors: Sequence[float] | np.ndarray,
    measure: Sequence | np.ndarray,
    *,
    tol: float = 0.01,
    params: PumpParameters | None = None,
    columns: Sequence[str] | None = None,
) -> LimitResult:
    """The smallest factor of a sweep past which ``measure`` changes by less than ``tol``.

    Parameters
    ----------
    factors : array_like (F,)
        Wear factors [1], strictly increasing and positive; the rule compares
        consecutive entries, so ``tol`` is "per doubling" for the doubling sweep
        ``1, 2, 4, ...`` that the generator uses (``simulate.limit.DEFAULT_FACTORS``).
    measure : array_like (F,) or (F, m)
        A measure of the trajectories at each factor (e.g. loop areas [m^2/s] at m
        points); finite. With m columns, every column must have settled.
    tol : float
        Relative change per step below which the measure counts as settled [1], > 0.
    params : PumpParameters, optional
        The pump whose ``C_Sw`` and ``K_Sw`` the factor multiplies (default: Table 1,
        1.86e6 N s/m and 4.3e7 N/m).
    columns : sequence of str, optional
        Names of the measure's columns (e.g. the points ``("P1", "P4", "P7")``).

    Returns
    -------
    LimitResult

    Raises
    ------
    ValueError
        If the sweep is not strictly increasing and positive, the shapes disagree,
        the measure is not finite, or ``tol`` is not positive.
    """
    f = _check_sweep(factors)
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
    params = params if params is not None else PumpParameters()
    idx = converged_index(m, tol)
    col_idx = {n: converged_index(m[:, j], tol) for j, n in enumerate(names)}
    col_fac = {n: (None if i is None else float(f[i])) for n, i in col_idx.items()}
    if idx is None:
        factor = C = K = None
        bracket: tuple[float | None, float | None] = (float(f[-1]), None)
    else:
        factor = float(f[idx])
        C, K = params.C_Sw * factor, params.K_Sw * factor
        bracket = (
            float(f[idx - 1]) if idx > 0 else None,
            float(f[idx + 1]) if idx + 1 < f.size else None,
        )
    return LimitResult(
        factor=factor,
        index=idx,
        C_Sw=C,
        K_Sw=K,
        bracket=bracket,
        tol=float(tol),
        factors=f,
        measure=m,
        changes=relative_change(m),
        columns=names,
        column_factors=col_fac,
        column_index=col_idx,
        nominal=(float(params.C_Sw), float(params.K_Sw)),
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
    params = params if params is not None else PumpParameters()
    pts = [resolve_point(p) for p in points]
    if not pts:
        raise ValueError("points must name at least one measurement point")
    f = _check_sweep(factors)
    areas = loop_areas(params, f.tolist(), pts, course=course)
    return find_limit(f, areas, tol=tol, params=params, columns=[p.name for p in pts])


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
