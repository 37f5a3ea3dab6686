"""The fit of ``calibrate``: the fields the data respond to, the search, the calibrated unit.

``_fit`` reads the order data of the commissioning recordings (``models.twin.data``), keeps
the toleranced fields whose prior SD moves the whitened data by at least ``MIN_SENSITIVITY``
noise SDs (``_sensitivities``, under every allowed course), runs the search of
``models.twin.search`` (handedness, model-error floor, course corrections) on the problem of
``models.twin.problem``, and returns a ``_Fit``: the solution, its covariance, the
calibrated unit at the first recording's operating point and its limit factor
(``simulate.limit.limit_factor``), the share of each channel explained. Used by
``models.twin.calibration`` (the options, checks, warnings and the ``Twin``).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from simulate.parameters import PumpParameters, toleranced_fields

from .checks import duplicate_pairs
from .data import order_data
from .forward import UnitMap
from .problem import GAIN_SD, Problem, sensitivity
from .search import (
    COURSE_TIMING,
    bounded_states,
    choose_handedness,
    raise_floor,
    with_course_corrections,
)

#: A parameter is calibrated by default when one prior SD of it moves the whitened data by
#: at least this many noise SDs (to first order, start angles and loads refitted) [1].
MIN_SENSITIVITY = 0.05


@dataclasses.dataclass(frozen=True)
class _Prior:
    """The prior's centre, tolerances and the requested free fields (``calibrate``)."""

    nominal: PumpParameters
    tolerance: float
    shape_tolerance: float
    free: Sequence[str] | None


@dataclasses.dataclass(frozen=True)
class _Fit:
    """What the fit of ``calibrate`` found: the data, the chosen fields and the solution."""

    data: list
    duplicates: list
    candidates: tuple[str, ...]
    sens: np.ndarray
    sd: np.ndarray
    problem: Problem
    sol: Any
    sign: int
    make: Any
    floors: np.ndarray
    u: np.ndarray
    covariance: np.ndarray
    log_g: np.ndarray
    calibrated: PumpParameters
    limit: float | None
    r2: np.ndarray


def _fit(sigs, channels, prior: _Prior, gains, model_error, max_order, courses, handedness):
    """The order data, the fields the data respond to, the search (``models.twin.search``)
    and the calibrated unit at its first recording's operating point."""
    nominal = prior.nominal
    data = [order_data(s, channels, nominal.n, max_order) for s in sigs]
    dups = duplicate_pairs([d.y for d in data])
    candidates = toleranced_fields(nominal) if prior.free is None else tuple(prior.free)
    unit = UnitMap(nominal, candidates)
    sd_all = np.array(
        [
            (prior.shape_tolerance if n in COURSE_TIMING else prior.tolerance) / math.sqrt(3)
            for n in candidates
        ]
    )
    sens = _sensitivities(unit, data, sd_all, gains, model_error, courses)
    keep = (
        range(len(candidates))
        if prior.free is not None
        else [i for i, s in enumerate(sens) if s >= MIN_SENSITIVITY]
    )
    unit = UnitMap(nominal, tuple(candidates[i] for i in keep))
    sd = sd_all[list(keep)]
    problem, sol, sign, make = choose_handedness(
        unit, data, sd, gains, model_error, courses, handedness
    )
    problem, sol, floors = raise_floor(problem, sol, make)
    problem, sol = with_course_corrections(problem, sol, make, floors)
    sol = dataclasses.replace(sol, states=bounded_states(problem, sol))
    u = unit.u0 + sd * sol.x[: problem.J]
    scale = np.concatenate([sd, np.full(problem.Cg, GAIN_SD)])
    first, base = sol.states[0], unit.params(u)
    # the LM moves p1 and dp freely; a negative one is refused by the checks
    calibrated = base.replace(
        omega=data[0].omega,
        p1=max(float(first.beta[1]), 0.0),
        dp=max(float(first.beta[2]), 0.0) if first.course == "real" else base.dp,
    )
    from simulate.limit import limit_factor

    limit = limit_factor(
        calibrated.replace(omega=data[0].omega),
        structure={"gyroscopic_sign": sign} if sign != 1 else None,
    ).factor
    return _Fit(
        data=data,
        duplicates=dups,
        candidates=candidates,
        sens=sens,
        sd=sd,
        problem=problem,
        sol=sol,
        sign=sign,
        make=make,
        floors=floors,
        u=u,
        covariance=sol.covariance * np.outer(scale, scale),
        log_g=problem.log_gains(sol.x),
        calibrated=calibrated,
        limit=limit,
        r2=_explained(problem, sol),
    )


def _sensitivities(unit, data, sd, gains, model_error, courses) -> np.ndarray:
    """Each candidate's ``sensitivity`` under every allowed course (a later recording may
    follow another course than the commissioning ones: the ringing enters the real one only)."""
    problem = Problem(unit, data, sd, gains, model_error, courses)
    sens = np.zeros(len(unit.names))
    for c in courses:
        problem.init_states(np.zeros(len(unit.names) + problem.Cg), (c,) * len(data))
        x0 = problem.pack(np.zeros(len(unit.names)), np.zeros(problem.Cg))
        sens = np.maximum(sens, sensitivity(problem, x0))
    return sens


def _explained(problem: Problem, sol) -> np.ndarray:
    """``R^2`` per channel of the whitened piston-order coefficients at the solution."""
    r = problem.residual(sol.x)
    rows = problem.data_rows()
    data2 = np.zeros(len(problem.channels))
    for Y in problem.Y:
        data2 += np.sum(np.abs(Y) ** 2, axis=1)
    return np.array(
        [
            1.0 - float(np.sum(r[i] ** 2)) / max(float(d2), 1e-300)
            for i, d2 in zip(rows, data2, strict=True)
        ]
    )
