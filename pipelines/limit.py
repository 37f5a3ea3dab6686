"""``python -m pipelines.limit``: the limit values of C_Sw and K_Sw, with figures.

Thin command line over ``simulate.limit``: it reads the pump (Table 1 or
``--config``), sweeps the swash-plate wear factor 1, 2, 4, ..., 8192 through the
physics model (``simulate.limit.limit_factor``, i.e. ``simulate.limit.loop_areas`` and the
generator's rule ``simulate.limit_rule.converged_index``), prints the limit per point
and overall, and hands the arrays to ``pipelines._limit_plots``.
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

import simulate
from pipelines._library import library_value
from pipelines.cli import UserError, check_output, parser, run

if TYPE_CHECKING:
    from simulate.limit_rule import LimitResult

#: ``simulate.limit.LIMIT_POINTS``, read without importing the solver (--help stays fast).
LIMIT_POINTS: tuple[str, ...] = library_value("simulate.limit", "LIMIT_POINTS")

PROG = "python -m pipelines.limit"
DEFAULT_OUT = Path("out/limit")

DESCRIPTION = """\
Find the limit trajectory of swash-plate wear: the smallest wear factor f of the
doubling sweep 1, 2, 4, ..., 8192 (C_Sw and K_Sw multiplied by f) past which the
phase-loop area over one revolution changes by less than --tol per doubling, and
stays so, at every point. This is the rule behind the dataset's limit_factor and
beyond_limit label.

Printed: per point (along its own axis) and overall, the limit factor, the limit
values of C_Sw [N s/m] and K_Sw [N/m], and the bracket (previous and next factors
of the sweep).

Outputs in --out:
  limit_measure.png       loop area A(f)/A(1) against f (log axis) and the change
                          per doubling against --tol, the limits marked
  limit_trajectories.png  displacement-velocity trajectories over one revolution at
                          each point for several factors, the limit trajectory in
                          red, arrows from no wear to the limit (Figs. 10-12 of the
                          paper)
  limit.json              the numbers (factors, areas, changes, limits)
"""

EPILOG = """\
examples:
  python -m pipelines.limit
  python -m pipelines.limit --points P1,P4,P7 --tol 0.005 --out out/limit
  python -m pipelines.limit --config pump.toml --course theoretical
"""


def _points(text: str) -> list[str]:
    names = [s.strip().upper() for s in text.split(",") if s.strip()]
    bad = [s for s in names if s not in simulate.POINTS]
    if not names or bad:
        raise UserError(
            f"--points: unknown point(s) {', '.join(bad) or repr(text)}; known: "
            f"{', '.join(simulate.POINTS)}"
        )
    return list(dict.fromkeys(names))


def _tol(text: str) -> float:
    try:
        tol = float(text)
    except ValueError:
        raise UserError(f"--tol must be a number, got {text!r}") from None
    if not (math.isfinite(tol) and 0 < tol < 1):
        raise UserError(f"--tol must lie in (0, 1) [relative change per doubling], got {text!r}")
    return tol


def _factors(text: str) -> list[float]:
    try:
        f = [float(s) for s in text.split(",") if s.strip()]
    except ValueError:
        raise UserError(
            f"--trajectory-factors must be numbers such as 1,4,64, got {text!r}"
        ) from None
    if not f or any(not (math.isfinite(v) and v >= 1) for v in f):
        raise UserError(f"--trajectory-factors must be finite and >= 1, got {text!r}")
    return sorted(set(f))


def build_parser() -> argparse.ArgumentParser:
    """The argument parser; every bad option becomes a one-line ``UserError`` (exit 2)."""
    ap = parser(PROG, DESCRIPTION, EPILOG, one_line=True)
    ap.add_argument(
        "--config",
        type=Path,
        metavar="TOML",
        help="pump parameters (simulate.PumpParameters.from_toml); default Table 1",
    )
    ap.add_argument(
        "--points",
        default=",".join(LIMIT_POINTS),
        metavar="P1,P4,...",
        help=f"measurement points, each along its own axis (default: {','.join(LIMIT_POINTS)})",
    )
    ap.add_argument(
        "--tol",
        default="0.01",
        metavar="TOL",
        help="relative change per doubling below which the area has settled [1] (default: 0.01)",
    )
    ap.add_argument(
        "--course",
        choices=simulate.COURSES,
        default="real",
        help="cylinder pressure course (default: real)",
    )
    ap.add_argument(
        "--trajectory-factors",
        default=None,
        metavar="F1,F2,...",
        help="wear factors of the phase trajectories (default: the sweep up to "
        "the limit, then 8 x limit and the last factor)",
    )
    ap.add_argument(
        "--out",
        type=Path,
        default=DEFAULT_OUT,
        metavar="DIR",
        help=f"output directory, created if needed (default: {DEFAULT_OUT})",
    )
    return ap


def _trajectory_factors(result: LimitResult) -> list[float]:
    f = result.factors
    if result.factor is None:
        return [float(v) for v in f[:: max(1, len(f) // 6)]]
    upto = [float(v) for v in f if v <= result.factor]
    after = [float(v) for v in (8 * result.factor, f[-1]) if v <= f[-1] and v > result.factor]
    return sorted(set(upto + after))


def _print_table(result: LimitResult, params: simulate.PumpParameters, course: str) -> None:
    print(
        f"limit trajectory: tol {result.tol:g} per doubling, {course} course, "
        f"factors {result.factors[0]:g} .. {result.factors[-1]:g}"
    )
    print(
        f"{'point':<8}{'axis':<6}{'factor':>8}{'C_Sw [N s/m]':>15}{'K_Sw [N/m]':>13}"
        f"  bracket (previous, next)"
    )

    def row(label: str, axis: str, r: LimitResult) -> None:
        if r.factor is None:
            print(
                f"{label:<8}{axis:<6}{'none':>8}{'-':>15}{'-':>13}  "
                f"still changing at {r.bracket[0]:g}"
            )
            return
        lo = "-" if r.bracket[0] is None else f"{r.bracket[0]:g}"
        hi = "-" if r.bracket[1] is None else f"{r.bracket[1]:g}"
        print(f"{label:<8}{axis:<6}{r.factor:>8g}{r.C_Sw:>15.4g}{r.K_Sw:>13.4g}  ({lo}, {hi})")

    for name in result.columns:
        row(name, simulate.POINTS[name].axis, result.column(name))
    row("overall", "", result)
    print(f"(no wear: C_Sw = {params.C_Sw:g} N s/m, K_Sw = {params.K_Sw:g} N/m)")


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code."""
    args = build_parser().parse_args(argv)
    points = _points(args.points)
    tol = _tol(args.tol)
    traj = None if args.trajectory_factors is None else _factors(args.trajectory_factors)
    params = (
        simulate.PumpParameters.from_toml(args.config)
        if args.config is not None
        else simulate.PumpParameters()
    )
    out: Path = args.out
    check_output(out, [p for p in (args.config,) if p is not None], folder=True)
    from pipelines import _limit_plots as plots
    from pipelines._figures import save
    from simulate.limit import (  # after the checks: --help is fast
        DEFAULT_FACTORS,
        limit_factor,
        phase_loops,
    )
    from simulate.support import atomic_write_text, jsonable

    result = limit_factor(params, DEFAULT_FACTORS, points, tol=tol, course=args.course)
    _print_table(result, params, args.course)
    out.mkdir(parents=True, exist_ok=True)
    save(
        plots.measure_figure(
            result.factors,
            result.measure,
            result.columns,
            result.changes,
            result.column_factors,
            result.factor,
            tol,
        ),
        out / "limit_measure.png",
    )
    factors = traj if traj is not None else _trajectory_factors(result)
    if result.factor is not None and result.factor not in factors:
        factors = sorted({*factors, result.factor})
    loops = phase_loops(params, factors, points, course=args.course)
    fig = plots.trajectory_figure(
        loops, factors, result.factor, {p: simulate.POINTS[p].axis for p in points}
    )
    save(fig, out / "limit_trajectories.png")
    summary = result.summary() | {
        "course": args.course,
        "points": points,
        "per_point": {
            p: {
                "factor": result.column(p).factor,
                "C_Sw": result.column(p).C_Sw,
                "K_Sw": result.column(p).K_Sw,
                "bracket": list(result.column(p).bracket),
            }
            for p in points
        },
        "areas": np.asarray(result.measure),
        "changes": np.asarray(result.changes),  # non-finite as "nan"/"inf" (jsonable)
    }
    text = json.dumps(jsonable(summary), indent=1, allow_nan=False)
    atomic_write_text(out / "limit.json", text + "\n")
    print(
        f"wrote {out / 'limit_measure.png'}, {out / 'limit_trajectories.png'}, {out / 'limit.json'}"
    )
    return 0


def console() -> int:
    """The console script ``pumpwear-limit`` ([project.scripts]): main through run."""
    return run(main, prog=PROG)


if __name__ == "__main__":
    raise SystemExit(console())
