"""The limit trajectory of the pump: phase-loop areas along a wear sweep, and their limit.

Sec. 5 of [1]: beyond limit values of ``C_Sw`` and ``K_Sw`` the phase trajectories
stop changing (the *limit trajectory*), and the paper asks for a quantitative
measure. Here the measure is the area of the displacement-velocity loop over
one revolution (``loop_areas``; the area is ``simulate.loops``'), and the limit is the
smallest wear factor of a doubling sweep past which the measure changes by less than
``tol`` per doubling, and stays so (``limit_factor``: the rule of
``simulate.limit_rule.find_limit`` on the physics). ``one_revolution`` and ``phase_loops``
sample the trajectories themselves (the figures).

The dataset generator and the twin take their limit from ``limit_factor``, so the two can
never disagree.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from .limit_rule import LimitResult, check_sweep, find_limit
from .loops import signed_loop_area
from .matrices import assemble
from .parameters import PumpParameters, element_wear, swash_plate_wear
from .points import MeasurementPoint, axis_index, resolve_point
from .pressure import piston_orders
from .solve import harmonic_amplitudes, steady_state

#: The doubling sweep of the wear factor used for ``limit_factor``: 1, 2, 4, ..., 8192.
DEFAULT_FACTORS: tuple[float, ...] = tuple(float(2**j) for j in range(14))

#: The points (and their axes) at which the limit is measured: P1 (X), P4 (Y), P7 (Z).
LIMIT_POINTS: tuple[str, ...] = ("P1", "P4", "P7")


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
    """The wear factor of the limit trajectory on ``params``: ``loop_areas`` -> ``find_limit``.

    The measure is the phase-loop area [m^2/s] over one revolution at each point, along
    the point's own axis, of ``params`` (default: Table 1) with ``element``'s fields
    multiplied by each factor (``C_Sw`` and ``K_Sw`` for the swash plate; ``structure``: as
    in ``loop_areas``). For each point, the limit is the smallest factor ``f`` of the
    sweep with ``|A(2f) - A(f)| / A(f) < tol`` for every later factor; the pump's limit is
    the largest over the points (8.0 for the nominal pump). The one way to the limit of
    the physics: the dataset generator, the twin and ``python -m pipelines.limit`` use it.

    Parameters
    ----------
    params : PumpParameters, optional
        The pump (default: Table 1).
    factors : sequence of float
        The sweep of wear factors [1], strictly increasing and positive
        (``DEFAULT_FACTORS``: 1, 2, 4, ..., 8192).
    points : sequence of str or MeasurementPoint
        At least one measurement point (``LIMIT_POINTS``: P1, P4, P7).
    tol : float
        Relative change per step below which the measure counts as settled [1], > 0.
    course : str
        The cylinder pressure course (``simulate.COURSES``).
    element : str
        The worn element (``simulate.element_wear``).
    structure : mapping, optional
        Keywords of ``simulate.assemble`` (a model-structure variant).

    Returns
    -------
    LimitResult
        ``to_dict()`` gives the manifest's ``limit``.

    Raises
    ------
    ValueError
        If a point is unknown or none is given, or the sweep or ``tol`` is invalid
        (``find_limit``).
    """
    params = params if params is not None else PumpParameters()
    pts = [resolve_point(p) for p in points]
    if not pts:
        raise ValueError("points must name at least one measurement point")
    sweep = check_sweep(factors).tolist()
    areas = loop_areas(params, sweep, pts, course=course, element=element, structure=structure)
    names = [pt if isinstance(pt, str) else pt.name for pt in points]
    return find_limit(
        sweep, areas, tol=tol, params=params, columns=names, element=element, course=course
    )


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
