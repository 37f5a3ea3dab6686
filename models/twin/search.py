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

**Own wear.** ``commissioning_wear`` profiles each commissioning recording's own swash-plate
factor at the calibrated unit (start angle and load refitted): a recording whose likelihood
prefers a factor above the healthy grade by more than ``WORN_LR`` (``-2 log`` likelihood
ratio, p ~ 1e-3) was not made on a new pump.
"""

from __future__ import annotations

import math

import numpy as np

from .fit import phase_and_load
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
#: ``-2 log`` likelihood ratio of the best factor against 1 for a worn commissioning recording.
WORN_LR = 10.83
_SHAPE = ("ramp_width", "delivery_start")


def shape_starts(problem: Problem) -> tuple[np.ndarray, list] | None:
    """The best grid start of the course shape (module docstring); None when the shape is not
    calibrated or the design itself is best."""
    names = problem.unit.names
    idx = [names.index(n) for n in _SHAPE if n in names]
    if not idx:
        return None
    n_unit = problem.J + problem.Cg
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
        def make(eps):
            return Problem(unit, data, sd, gains, eps, courses, gyroscopic_sign=sign)

        return make

    make = maker(1)
    problem = make(model_error)
    sol = solve_global(problem)
    if both:
        make_m = maker(-1)
        other = make_m(model_error)
        try:
            sol_m = solve(other, start=(sol.x[: problem.J + problem.Cg], sol.states))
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
        x_unit = sol.x[: problem.J + problem.Cg]
        sol = solve(new, start=(x_unit, sol.states))
        problem = new
    return problem, sol, eps


def commissioning_wear(problem: Problem, sol: Solution, top: float) -> list[tuple[float, float]]:
    """Per commissioning recording: its own best swash-plate factor and the ``-2 log``
    likelihood ratio of that factor against 1, at the calibrated unit (module docstring)."""
    fwd = problem.forward(problem.u(sol.x))
    log_g = problem.log_gains(sol.x)
    grid = np.linspace(0.0, top, int(math.ceil(top / 0.2)) + 1)
    out = []
    for r, (d, s) in enumerate(zip(problem.data, sol.states, strict=True)):
        W = (problem.w[r].T * np.exp(log_g)[None, :])[:, :, None]
        costs = []
        for x in grid:
            A, _, _ = fwd.basis(d.omega, math.exp(x), s.course, d.orders)
            pl = phase_and_load(
                A * W, problem.Y[r], d.orders, problem.n, np.array([0.0, 0.0, problem.p0])
            )
            costs.append(pl.cost)
        costs = np.array(costs)
        i = int(np.argmin(costs))
        out.append((float(math.exp(grid[i])), float(costs[0] - costs[i])))
    return out
