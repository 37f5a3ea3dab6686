"""The limit trajectory as a number: the wear factor past which a measure stops changing.

Sec. 5 of [1] finds that beyond limit values of ``C_Sw`` and ``K_Sw`` the phase
trajectories no longer change (the *limit trajectory*, where dry abrasion sets
in). ``find_limit`` turns a sweep of wear factors and a measure of the
trajectories (e.g. the loop areas of ``simulate.limit.loop_areas``) into that
limit, with ``simulate.limit.converged_index``: the rule the dataset generator
uses for ``limit_factor`` and the ``beyond_limit`` label, so the two always agree.

The result type, ``LimitResult``, and ``find_limit`` live in ``simulate.limit`` (one home
for the generator's ``limit_factor`` and this module); they are importable here as before.

The rule: with ``r_j = |m_{j+1} - m_j| / |m_j|`` the relative change from sweep
entry ``j`` to ``j + 1`` (per doubling for a doubling sweep), the limit is the
smallest factor ``f_j`` with ``r_{j'} < tol`` for every ``j' >= j`` and every column
of the measure.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from simulate.limit import (  # noqa: F401 - LimitResult, find_limit: importable here as before
    DEFAULT_FACTORS,
    LIMIT_POINTS,
    LimitResult,
    check_sweep,
    find_limit,
    limit_factor,
    one_revolution,
)
from simulate.parameters import PumpParameters, swash_plate_wear
from simulate.points import MeasurementPoint, resolve_point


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
