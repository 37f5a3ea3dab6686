"""``calibrate``: the 13-DOF model fitted to one pump from its as-commissioned recordings.

The estimation problem (unknowns, priors, solver, Laplace posterior, identifiability) is in
``models.twin.problem``; the result is a ``models.twin.twin.Twin``. See ``docs/twin.md``.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Sequence
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

from simulate.parameters import PumpParameters

from ..recording import SPEED_SCORE_WARNING
from .data import as_signal_list, measurement_channels, order_data
from .forward import UnitMap, toleranced_fields
from .problem import GAIN_SD, Problem, sensitivity, solve
from .twin import COURSES, Twin, resolve_twin_grades

#: Highest shaft order the twin uses by default: the generator's default band (``harmonics``).
DEFAULT_MAX_ORDER = 196
#: Default relative model-error floor of the whitening (``models.twin.data``) [1].
DEFAULT_MODEL_ERROR = 1e-3
#: Default prior tolerance of the pressure-course timing (``calibrate``) [1].
DEFAULT_SHAPE_TOLERANCE = 0.25
#: A parameter is calibrated by default when one prior SD of it moves the whitened data by
#: at least this many noise SDs (to first order, start angles and loads refitted) [1].
MIN_SENSITIVITY = 0.05
#: ``chi^2 / dof`` of a channel at the calibration above which a warning is given [1]: the
#: generator's recordings give 0.6-1.5 on a converged fit.
CALIBRATION_CHI2_WARNING = 2.0


def _check_tolerance(value: float, what: str) -> float:
    if (
        isinstance(value, bool)
        or not isinstance(value, int | float)
        or not (math.isfinite(value) and 0 < value < 0.5)
    ):
        raise ValueError(f"{what} must be a relative tolerance in (0, 0.5), got {value!r}")
    return float(value)


def calibrate(
    recordings: Any,
    params: PumpParameters | None = None,
    *,
    tolerance: float = 0.02,
    free: Sequence[str] | None = None,
    channels: Sequence[str] | None = None,
    grades: Any = None,
    gains: bool = True,
    model_error: float = DEFAULT_MODEL_ERROR,
    max_order: int = DEFAULT_MAX_ORDER,
    courses: Sequence[str] = COURSES,
    shape_tolerance: float | None = DEFAULT_SHAPE_TOLERANCE,
) -> Twin:
    """Calibrate the 13-DOF model to one pump from its as-commissioned recordings.

    Parameters
    ----------
    recordings : recording, sequence of recordings, or table
        One or more recordings of ONE pump in its as-commissioned state (wear factor 1), at
        one or more operating points: ``features.Recording``, mappings ``{"channels": {name:
        samples [m/s^2]}, "fs": Hz, "shaft_hz": Hz (optional)}``, or the generator's rows
        (a ``DataFrame``: only rows with ``role == "baseline"`` are used when it has a
        ``role`` column; their ``omega`` gives the speed).
    params : PumpParameters, optional
        The prior's centre: the pump as designed (default Table 1).
    tolerance : float
        Build tolerance of the unit parameters, relative [1]: prior SD ``tolerance / sqrt(3)``
        of each ``log|x|`` (the SD of ``x (1 + tolerance U(-1, 1))``).
    free : sequence of str, optional
        The fields to calibrate; default those of ``toleranced_fields`` that the data respond
        to under some allowed course (``sensitivity >= MIN_SENSITIVITY``, the recordings'
        start angles and loads refitted); the others keep ``params``' values.
    channels : sequence of str, optional
        Channels to use (``P<k>_<axis>``); default every measurement channel of the first
        recording. Every recording must have them.
    grades : optional
        Grade names and ranges (``resolve_twin_grades``): default the generator's default.
    gains : bool
        Fit a gain per channel (sensor sensitivity, prior SD ``GAIN_SD``).
    model_error : float
        Relative floor of the whitening [1] (``models.twin.data``).
    max_order : int
        Highest shaft order used (the model's band; the generator simulates up to 196).
    courses : sequence of str
        Pressure courses a recording may follow (``"real"``, ``"theoretical"``).
    shape_tolerance : float or None
        Prior tolerance of the pressure course's timing (``ramp_width``, ``delivery_start``)
        [1]; None: ``tolerance``. The default is wide (``DEFAULT_SHAPE_TOLERANCE``): the
        paper does not print the course (Fig. 4), so its shape is a documented choice, not a
        build tolerance; the data determine both far better than either prior (posterior
        SD 0.3-1 % of a 2 % prior's). The ringing keeps ``tolerance`` (see ``_SHAPE``).

    Returns
    -------
    Twin

    Raises
    ------
    ValueError
        For no usable recordings, missing channels, no synchronous content, bad options.
    """
    t0 = time.perf_counter()
    tolerance = _check_tolerance(tolerance, "tolerance")
    shape_tol = (
        tolerance
        if shape_tolerance is None
        else _check_tolerance(shape_tolerance, "shape_tolerance")
    )
    if not (isinstance(model_error, int | float) and 0 <= model_error < 1):
        raise ValueError(f"model_error must be in [0, 1), got {model_error!r}")
    courses = tuple(courses)
    bad = [c for c in courses if c not in COURSES] or ([] if courses else ["(none)"])
    if bad:
        raise ValueError(f"courses must be some of {COURSES}, got {bad}")
    nominal = params if params is not None else PumpParameters()
    table = _baseline_rows(recordings)
    sigs = as_signal_list(table)
    if not sigs:
        raise ValueError("calibrate: no recordings given")
    if channels is None:
        channels = measurement_channels(list(sigs[0].channels))
        if not channels:
            raise ValueError(
                f"{sigs[0].name}: no measurement channels named like P1_x (it has "
                f"{', '.join(sigs[0].channels)}); map the columns to channels"
            )
    channels = tuple(channels)
    bad_ch = [c for c in channels if c not in measurement_channels([c])]
    if bad_ch:
        raise ValueError(f"channels: {', '.join(bad_ch)} are not measurement channels like P1_x")
    grades_t = resolve_twin_grades(grades)
    with threadpool_limits(1):
        data = [order_data(s, channels, nominal.n, max_order) for s in sigs]
        candidates = toleranced_fields(nominal) if free is None else tuple(free)
        unit = UnitMap(nominal, candidates)
        sd = np.array(
            [(shape_tol if n in _SHAPE else tolerance) / math.sqrt(3) for n in candidates]
        )
        problem = Problem(unit, data, sd, gains, float(model_error), courses)
        # The sensitivity under every course the twin allows: a later recording may follow
        # another course than the commissioning ones (the ringing enters the real one only).
        sens = np.zeros(len(candidates))
        for c in courses:
            problem.init_states(np.zeros(len(candidates) + problem.Cg), (c,) * len(data))
            x0 = problem.pack(np.zeros(len(candidates)), np.zeros(problem.Cg))
            sens = np.maximum(sens, sensitivity(problem, x0))
        if free is None:
            keep = [i for i, s in enumerate(sens) if s >= MIN_SENSITIVITY]
            unit = UnitMap(nominal, tuple(candidates[i] for i in keep))
            sd = sd[keep]
            problem = Problem(unit, data, sd, gains, float(model_error), courses)
        sol = _solve_continued(
            problem, unit, data, sd, tolerance, gains, float(model_error), courses
        )
        J = len(unit.names)
        u = unit.u0 + sd * sol.x[:J]
        scale = np.concatenate([sd, np.full(problem.Cg, GAIN_SD)])
        cov = sol.covariance * np.outer(scale, scale)
        log_g = problem.log_gains(sol.x)
        calibrated = unit.params(u)
        first = sol.states[0]
        calibrated = calibrated.replace(
            omega=data[0].omega,
            p1=float(first.beta[1]),
            dp=float(first.beta[2]) if first.course == "real" else calibrated.dp,
        )
        from models.limit import sweep_limit

        limit = sweep_limit(calibrated.replace(omega=data[0].omega)).factor
    warnings = [
        f"channel {c}: chi2/dof {x / d:.3g} at the calibration; the model does not "
        "reproduce this channel within its noise and model-error floor"
        for c, x, d in zip(channels, sol.chi2, sol.dof, strict=True)
        if x / d > CALIBRATION_CHI2_WARNING
    ]
    warnings += [  # as models.scoring says it of a scored recording
        f"{d.name}: shaft speed estimate {d.shaft_hz:.4g} Hz is uncertain (comb score "
        f"{d.speed_score:.2f}: no clear comb of piston orders)"
        for d in data
        if d.shaft_source == "estimated" and (d.speed_score or 0.0) < SPEED_SCORE_WARNING
    ]
    ops = []
    for d, s, chi in zip(data, sol.states, sol.chi2_recording, strict=True):
        ops.append(
            {
                "name": d.name,
                "shaft_hz": d.shaft_hz,
                "shaft_source": d.shaft_source,
                "omega": d.omega,
                "p1": float(s.beta[1]),
                "dp": float(s.beta[2]) if s.course == "real" else None,
                "course": s.course,
                "start_angle": s.phi,
                "chi2": float(chi),
                "orders": int(d.orders[-1]),
            }
        )
    return Twin(
        params=calibrated,
        nominal=nominal,
        free=unit.names,
        mean=u,
        prior_sd=sd,
        log_gains=log_g,
        fit_gains=bool(gains),
        covariance=cov,
        channels=channels,
        max_order=int(max_order),
        courses=courses,
        model_error=float(model_error),
        tolerance=tolerance,
        grades=grades_t,
        limit_factor=limit,
        chi2={c: float(x / d) for c, x, d in zip(channels, sol.chi2, sol.dof, strict=True)},
        operating_points=tuple(ops),
        singular_values=sol.singular_values,
        directions=sol.directions,
        sensitivity={n: float(s) for n, s in zip(candidates, sens, strict=True)},
        info={
            "seconds": time.perf_counter() - t0,
            "iterations": sol.iterations,
            "cost": sol.cost,
            "recordings": len(data),
            "shape_tolerance": shape_tol,
            "warnings": warnings,
        },
    )


#: The fields ``shape_tolerance`` applies to: the timing of the pressure course, which both
#: courses share. The ringing (``ring_decay``, ``ring_period``) enters the real course only,
#: so a calibration on theoretical-course recordings cannot determine it; it keeps the
#: build tolerance, within which the identification's first-order propagation of the
#: twin's uncertainty holds (a 25 % prior on the ringing period turns the high orders'
#: phases by radians: measured, every real-course recording of a twin calibrated on a
#: theoretical-course one then came out inconsistent).
_SHAPE = ("ramp_width", "delivery_start")


def _solve_continued(
    problem: Problem,
    unit: UnitMap,
    data,
    sd: np.ndarray,
    tolerance: float,
    gains: bool,
    model_error: float,
    courses: tuple[str, ...],
):
    """``solve``, by continuation when some priors are wider than the build tolerance.

    The pressure-course shape moves the high piston orders' phases by many radians over a
    wide prior, so a fit started there can settle in a wrong basin; the shape is, on the
    other hand, the best determined part of the model (its posterior SD is 0.3-5 % of the
    tolerance's). So the fit is first made with every prior SD at most the tolerance's,
    which follows the shape out of the prior as far as the data pull it, and then with
    the given priors from that point.
    """
    tight = np.minimum(sd, tolerance / math.sqrt(3))
    if np.allclose(tight, sd):
        return solve(problem)
    first = Problem(unit, data, tight, gains, model_error, courses)
    sol0 = solve(first)
    x_unit = sol0.x[: first.J + first.Cg].copy()
    x_unit[: first.J] *= tight / sd
    sol = solve(problem, start=(x_unit, sol0.states))
    return dataclasses.replace(sol, iterations=sol0.iterations + sol.iterations)


def _baseline_rows(recordings: Any) -> Any:
    try:
        import pandas as pd
    except ImportError:  # pragma: no cover
        return recordings
    if isinstance(recordings, pd.DataFrame) and "role" in recordings.columns:
        base = recordings[recordings["role"].astype(str) == "baseline"]
        if base.empty:
            raise ValueError(
                "calibrate: the table has no rows with role == 'baseline' (the "
                "as-commissioned recordings; generate with baseline_recordings "
                ">= 1)"
            )
        return base
    return recordings
