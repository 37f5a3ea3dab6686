"""``calibrate``: the 13-DOF model fitted to one pump from its as-commissioned recordings.

The estimation problem (unknowns, priors, solver, Laplace posterior, identifiability) is in
``models.twin.problem``, the fit that solves it (the fields the data respond to, the search,
the calibrated unit and its limit) in ``models.twin.calibration_fit``; here the options, the
checks and warnings of a calibration and the ``models.twin.twin.Twin`` it returns. See
``docs/twin.md``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

from features.speed import SPEED_SCORE_WARNING
from simulate.parameters import PumpParameters

from .calibration_fit import _Fit, _fit, _Prior
from .checks import CalibrationError, check_calibration
from .data import as_recording_list, measurement_channels
from .problem import GAIN_SD
from .reference import Reference
from .search import WORN_LR, commissioning_wear
from .twin import COURSES, Twin, resolve_twin_grades

#: Highest shaft order the twin uses by default: the generator's default band (``harmonics``).
DEFAULT_MAX_ORDER = 196
#: Default relative model-error floor of the whitening (``models.twin.data``) [1].
DEFAULT_MODEL_ERROR = 1e-3
#: Default prior tolerance of the pressure-course timing (``calibrate``) [1].
DEFAULT_SHAPE_TOLERANCE = 0.25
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
    handedness: bool = True,
    refuse: bool = True,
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
        The fields to calibrate; default those of ``simulate.parameters.toleranced_fields``
        that the data respond to under some allowed course (``sensitivity >=
        MIN_SENSITIVITY``, the recordings' start angles and loads refitted); the others keep
        ``params``' values.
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
        SD 0.3-1 % of a 2 % prior's). The ringing keeps ``tolerance``
        (``models.twin.search.COURSE_TIMING``).
    handedness : bool
        Fit both rotation handednesses (the sign of the gyroscopic terms, which the paper
        leaves open) and keep the better (``models.twin.search``).
    refuse : bool
        Raise ``CalibrationError`` when the checks of ``models.twin.checks`` refuse the
        calibration (default); False: keep their findings in ``info["checks"]``.

    Returns
    -------
    Twin

    Raises
    ------
    ValueError
        For no usable recordings, missing channels, no synchronous content, bad options.
    CalibrationError
        (a ``ValueError``) When the calibration is refused (``models.twin.checks``).
    """
    t0 = time.perf_counter()
    tolerance, shape_tol, courses = _options(tolerance, shape_tolerance, model_error, courses)
    nominal = params if params is not None else PumpParameters()
    sigs = as_recording_list(_baseline_rows(recordings))
    if not sigs:
        raise ValueError("calibrate: no recordings given")
    channels = _channels(sigs, channels)
    grades_t = resolve_twin_grades(grades)
    prior = _Prior(nominal, tolerance, shape_tol, free)
    with threadpool_limits(1):
        fit = _fit(sigs, channels, prior, gains, float(model_error), max_order, courses, handedness)
        own = commissioning_wear(fit.problem, fit.sol, fit.make, grades_t[0].high)
    checks = _checks(fit, prior, channels, gains)
    if refuse and checks.problems:
        raise CalibrationError(f"calibrate: {checks.problems[0]}")
    sol, data = fit.sol, fit.data
    return Twin(
        references=tuple(Reference.of(d, s) for d, s in zip(data, sol.states, strict=True)),
        gyroscopic_sign=int(fit.sign),
        params=fit.calibrated,
        nominal=nominal,
        free=fit.problem.unit.names,
        mean=fit.u,
        prior_sd=fit.sd,
        log_gains=fit.log_g,
        fit_gains=bool(gains),
        covariance=fit.covariance,
        channels=channels,
        max_order=int(max_order),
        courses=courses,
        model_error=float(model_error),
        tolerance=tolerance,
        grades=grades_t,
        limit_factor=fit.limit,
        chi2={c: float(x / d) for c, x, d in zip(channels, sol.chi2, sol.dof, strict=True)},
        operating_points=_operating_points(data, sol),
        singular_values=sol.singular_values,
        directions=sol.directions,
        sensitivity={n: float(s) for n, s in zip(fit.candidates, fit.sens, strict=True)},
        info={
            "seconds": time.perf_counter() - t0,
            "iterations": sol.iterations,
            "cost": sol.cost,
            "recordings": len(data),
            "shape_tolerance": shape_tol,
            "warnings": _warnings(fit, channels, checks, grades_t[0].high, own),
            "checks": checks.to_dict(),
            "model_error_channels": [float(e) for e in fit.floors],
            "commissioning_wear": {"factor": own[0], "likelihood_ratio": own[1]},
        },
    )


def _options(
    tolerance: float, shape_tolerance: float | None, model_error: float, courses: Sequence[str]
) -> tuple[float, float, tuple[str, ...]]:
    """``calibrate``'s options checked: the tolerances, the model error and the courses."""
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
    return tolerance, shape_tol, courses


def _channels(sigs: list, channels: Sequence[str] | None) -> tuple[str, ...]:
    """The channels to read: given, or every measurement channel of the first recording."""
    if channels is None:
        channels = measurement_channels(list(sigs[0].channels))
        if not channels:
            raise ValueError(
                f"{sigs[0].source}: no measurement channels named like P1_x (it has "
                f"{', '.join(sigs[0].channels)}); map the columns to channels"
            )
    channels = tuple(channels)
    bad_ch = [c for c in channels if c not in measurement_channels([c])]
    if bad_ch:
        raise ValueError(f"channels: {', '.join(bad_ch)} are not measurement channels like P1_x")
    return channels


def _checks(fit: _Fit, prior: _Prior, channels: tuple[str, ...], gains: bool):
    """``models.twin.checks.check_calibration`` of the fit."""
    sol = fit.sol
    return check_calibration(
        names=fit.problem.unit.names,
        xi=sol.x[: fit.problem.J],
        prior_sd=fit.sd,
        log_gains=fit.log_g if gains else np.zeros(0),
        gain_sd=GAIN_SD,
        channels=channels,
        p1=[float(s.beta[1]) for s in sol.states],
        p1_design=prior.nominal.p1,
        r2=fit.r2,
        identified=int(np.sum(sol.singular_values > 1.0)),
        recordings=[d.name for d in fit.data],
        duplicates=fit.duplicates,
        tolerance=prior.tolerance,
    )


def _warnings(fit: _Fit, channels, checks, healthy_top: float, own) -> list[str]:
    """The calibration's warnings: channels the model does not reproduce, the checks', a
    worn commissioning recording, the other handedness, an uncertain speed estimate."""
    sol, data = fit.sol, fit.data
    warnings = [
        f"channel {c}: chi2/dof {x / d:.3g} at the calibration; the model does not "
        "reproduce this channel within its noise (its model-error floor was raised to "
        f"{e:.3g}; later recordings are read against the commissioning recording)"
        for c, x, d, e in zip(channels, sol.chi2, sol.dof, fit.floors, strict=True)
        if x / d > CALIBRATION_CHI2_WARNING
    ]
    warnings += list(checks.warnings) + list(checks.problems)
    f_own, lr_own = own
    if f_own >= healthy_top and lr_own > WORN_LR:
        names = ", ".join(d.name for d in data)
        warnings.append(
            f"{names}: looks worn already (fits a swash-plate factor of {f_own:.3g}, above "
            f"the healthy grade's {healthy_top:g}, better by a likelihood ratio of "
            f"e^{lr_own / 2:.3g}): commission with a recording of the pump when new, or later "
            "readings are relative to a worn pump"
        )
    if fit.sign != 1:
        warnings.append(
            "the recordings fit the opposite rotation handedness (gyroscopic sign -1) "
            "better: the twin uses it"
        )
    warnings += [  # as models.scoring says it of a scored recording
        f"{d.name}: shaft speed estimate {d.shaft_hz:.4g} Hz is uncertain (comb score "
        f"{d.speed_score:.2f}: no clear comb of piston orders)"
        for d in data
        if d.shaft_source == "estimated" and (d.speed_score or 0.0) < SPEED_SCORE_WARNING
    ]
    return warnings


def _operating_points(data: list, sol) -> tuple[dict, ...]:
    """Per calibration recording: its speed, fitted load, course, start angle, chi^2."""
    return tuple(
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
        for d, s, chi in zip(data, sol.states, sol.chi2_recording, strict=True)
    )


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
