"""The calibration's global steps: the course shape's basin, the rotation's handedness, the
model-error floor, and the commissioning recording's own wear.

**Course shape.** The timing of the pressure course (``ramp_width``, ``delivery_start``) turns
the high piston orders' phases by many radians over its prior: a local fit started at the
design can settle in a wrong basin (measured: ramp width and delivery start both 0.6 x the
design, started at the design, end at 14.8 deg and -79 deg instead of 6.1 and -54, chi^2 1.6e4).
``shape_starts`` evaluates the cost (data and prior, every recording's start angle, load and
course fitted by projection) on a grid of ``SHAPE_GRID x SHAPE_GRID`` points over ``SHAPE_SPAN``
times the design value of each, the other parameters at the prior's centre, and returns the
best; the local fit starts there as well as at the design, and the lower cost wins.

**Handedness.** The paper's gyroscopic terms imply a spin about ``+z`` while its right-hand
sides suggest ``-z`` (``docs/model.md``): which one a pump has is not in Table 1. The
calibration fits both (``simulate.assemble(gyroscopic_sign=)``) and keeps the other only when
it lowers the cost by more than ``SIGN_MARGIN`` (a likelihood ratio of e^-5).

**Model-error floor.** Where a channel's ``chi^2 / dof`` stays above ``FLOOR_CHI2`` at the
optimum, the model does not reproduce it within its noise (a structural difference, another
course family); the unit parameters would then be pulled to absorb it. Its relative floor
is raised to what makes its ``chi^2 / dof`` about 1 (empirical Bayes, ``FLOOR_PASSES``
passes) and the fit repeated from where it was: the calibrated parameters then follow what the
model can explain, and the posterior widens honestly. The twin reads later recordings
against the commissioning reference (``models.twin.reference``), which carries the rest.

**Own wear.** A commissioning recording of a worn pump is calibrated all the same, the unit
parameters moved to absorb what the wear did (measured: f = 3 at commissioning moves three
parameter groups by ~3.8 prior SDs each). ``commissioning_wear`` repeats the calibration
from its solution with the recordings' swash plate at factors above the healthy grade: a
recording that fits better worn, by more than ``WORN_LR`` (``-2 log`` likelihood ratio, data
and prior; p ~ 1e-3), was not made on a new pump.
"""

from __future__ import annotations

import math

import numpy as np

from .problem import Problem, Solution, solve

#: Grid points per shape field of ``shape_starts``.
SHAPE_GRID = 7
#: Range of the shape grid, times the design value [1].
SHAPE_SPAN = (0.4, 2.0)
#: Cost margin for the other handedness [1] (whitened chi^2 units).
SIGN_MARGIN = 10.0
#: ``chi^2 / dof`` of a channel above which its floor is raised [1].
FLOOR_CHI2 = 2.0
#: Passes of the floor's estimate.
FLOOR_PASSES = 2
#: ``-2 log`` likelihood ratio of the best factor against 1 for a worn commissioning recording
#: (the 0.999 quantile of chi^2 with one degree of freedom).
WORN_LR = 10.83
#: Passes of the course's load correction alternated with the unit's fit.
LOAD_PASSES = 2
#: Factors tried for the commissioning recordings, times the healthy grade's top [1].
WORN_FACTORS = (1.5, 3.0)
#: The fields ``calibrate``'s ``shape_tolerance`` applies to (and ``shape_starts`` grids):
#: the timing of the pressure course, which both courses share. The ringing
#: (``ring_decay``, ``ring_period``) enters the real course only, so a calibration on
#: theoretical-course recordings cannot determine it; it keeps the build tolerance, within
#: which the identification's first-order propagation of the twin's uncertainty holds (a
#: 25 % prior on the ringing period turns the high orders' phases by radians: measured,
#: every real-course recording of a twin calibrated on a theoretical-course one then came
#: out inconsistent).
COURSE_TIMING = ("ramp_width", "delivery_start")


def shape_starts(problem: Problem) -> tuple[np.ndarray, list] | None:
    """The best grid start of the course shape (module docstring); None when the shape is not
    calibrated or the design itself is best."""
    names = problem.unit.names
    idx = [names.index(n) for n in COURSE_TIMING if n in names]
    if not idx:
        return None
    n_unit = problem.n_unit
    vals = np.log(np.linspace(SHAPE_SPAN[0], SHAPE_SPAN[1], SHAPE_GRID))
    best, best_cost = None, math.inf
    grids = np.meshgrid(*([vals] * len(idx)), indexing="ij")
    for point in zip(*(g.ravel() for g in grids), strict=True):
        x = np.zeros(n_unit)
        for i, v in zip(idx, point, strict=True):
            x[i] = v / problem.prior_sd[i]
        try:
            problem.init_states(x)
            r = problem.residual(problem.pack(x[: problem.J], x[problem.J :]))
        except (ValueError, np.linalg.LinAlgError):
            continue
        cost = float(r @ r)
        if cost < best_cost:
            best, best_cost = (x.copy(), list(problem.states)), cost
    if best is None or not np.any(best[0]):
        return None
    return best


def solve_global(problem: Problem) -> Solution:
    """``solve`` from the design and from the best shape start; the lower cost."""
    sol = solve(problem)
    start = shape_starts(problem)
    if start is not None:
        try:
            other = solve(problem, start=start)
        except (ValueError, np.linalg.LinAlgError):
            return sol
        if other.cost < sol.cost:
            return other
    return sol


def choose_handedness(unit, data, sd, gains, model_error, courses, both: bool):
    """The calibration with the design's handedness (``solve_global``) and, with ``both``, the
    other one started from that optimum; the other is kept when it lowers the cost by more
    than ``SIGN_MARGIN``. Returns the problem, its solution, the sign and the problem maker."""

    def maker(sign):
        def make(eps, wear=1.0, load_correction=None):
            return Problem(
                unit,
                data,
                sd,
                gains,
                eps,
                courses,
                gyroscopic_sign=sign,
                wear=wear,
                load_correction=load_correction,
            )

        return make

    make = maker(1)
    problem = make(model_error)
    sol = solve_global(problem)
    if both:
        make_m = maker(-1)
        other = make_m(model_error)
        try:
            sol_m = solve(other, start=(sol.x_unit, sol.states))
        except (ValueError, np.linalg.LinAlgError):
            sol_m = None
        if sol_m is not None and sol_m.cost < sol.cost - SIGN_MARGIN:
            return other, sol_m, -1, make_m
    return problem, sol, 1, make


def raise_floor(problem: Problem, sol: Solution, make) -> tuple[Problem, Solution, np.ndarray]:
    """The model-error floor of the channels the model does not reproduce (module docstring).

    ``make(model_error)`` builds the problem with a floor per channel. Returns the problem, its
    solution and the floors (C,).
    """
    C = len(problem.channels)
    eps = np.broadcast_to(np.asarray(problem.model_error, dtype=float), (C,)).copy()
    for _ in range(FLOOR_PASSES):
        ratio = sol.chi2 / sol.dof
        if not np.any(ratio > FLOOR_CHI2):
            break
        scale2 = np.array([np.mean(np.abs(d.y) ** 2, axis=1) for d in problem.data]).mean(axis=0)
        sd2 = np.array([np.mean(d.sd**2, axis=1) for d in problem.data]).mean(axis=0)
        total = sd2 + (eps**2) * scale2  # the whitening variance now
        want = np.where(ratio > FLOOR_CHI2, total * ratio, total)
        eps = np.sqrt(np.maximum(want - sd2, 0.0) / np.maximum(scale2, 1e-300))
        new = make(eps)
        x_unit = sol.x_unit
        sol = solve(new, start=(x_unit, sol.states))
        problem = new
    return problem, sol, eps


def bounded_states(problem: Problem, sol: Solution) -> list:
    """Each recording's start angle and load refitted at the solution by projection, within
    the bounds (``p1 >= 0``, ``dp >= p0``) that the Levenberg-Marquardt steps do not keep and
    that the identification keeps (the real course is affine in ``dp`` only above ``p0``)."""
    from .problem import RecordingState

    fwd = problem.forward(problem.u(sol.x))
    log_g = problem.log_gains(sol.x)
    out = []
    for r, s in enumerate(sol.states):
        if s.beta[1] >= 0 and (s.course != "real" or s.beta[2] >= problem.p0):
            out.append(s)
            continue
        pl = problem.phase_load(fwd, r, s.course, log_g)
        out.append(RecordingState(s.course, pl.phi, pl.beta))
    return out


def course_corrections(problem: Problem, sol: Solution) -> dict[str, np.ndarray]:
    """Per course of the recordings, the load correction per unit ``p1`` at the solution
    (``models.twin.reference.load_correction``, all recordings of the course together)."""
    from .reference import Reference, load_correction

    fwd = problem.forward(problem.u(sol.x))
    log_g = problem.log_gains(sol.x)
    out = {}
    for course in dict.fromkeys(s.course for s in sol.states):
        refs = [
            Reference.of(d, s)
            for d, s in zip(problem.data, sol.states, strict=True)
            if s.course == course
        ]
        if len({r.orders.size for r in refs}) != 1:
            continue  # recordings of different bands: no common correction
        p1_ref = float(np.mean([r.p1 for r in refs]))
        if p1_ref <= 0:
            continue
        dQ = load_correction(
            fwd, refs, log_g, p1_ref, wear=problem.wear, model_error=problem.model_error
        )
        if np.any(dQ):
            out[course] = dQ / p1_ref
    return out


def with_course_corrections(problem: Problem, sol: Solution, make, eps) -> tuple:
    """The calibration with the course's load correction fitted alternately with the unit
    (``LOAD_PASSES`` passes): a course of another family is then carried by the load, not by
    the unit's parameters (which would be pulled to mimic it at the commissioning operating
    point only). Returns the problem and its solution."""
    corr: dict[str, np.ndarray] = {}
    for _ in range(LOAD_PASSES):
        new = course_corrections(problem, sol)
        if not new:
            break
        corr = {c: corr.get(c, 0.0) + v for c, v in new.items()}
        other = make(eps, load_correction=corr)
        try:
            sol = solve(other, start=(sol.x_unit, sol.states))
        except (ValueError, np.linalg.LinAlgError):
            break
        problem = other
    return problem, sol


def commissioning_wear(
    problem: Problem, sol: Solution, make, healthy_top: float
) -> tuple[float, float]:
    """The commissioning recordings' own swash-plate factor (module docstring).

    The calibration is repeated from its solution with the recordings worn by each of
    ``WORN_FACTORS`` above the healthy grade (``make(model_error, wear)`` builds the problem):
    the unit parameters follow, so a wear that the calibration at ``f = 1`` absorbed into
    them shows as a lower cost (data and prior) at the worn factor. Returns the best factor
    and the ``-2 log`` likelihood ratio of it against 1 (0 when 1 is best).
    """
    best_f, best_cost = 1.0, sol.cost
    x_unit = sol.x_unit
    for f in (healthy_top * w for w in WORN_FACTORS):
        try:
            worn = make(problem.model_error, f, problem.load_correction)
            other = solve(worn, start=(x_unit, sol.states), max_iter=20)
        except (ValueError, np.linalg.LinAlgError):
            continue
        if other.cost < best_cost:
            best_f, best_cost = f, other.cost
    return best_f, float(sol.cost - best_cost)
