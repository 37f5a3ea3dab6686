"""``python -m pipelines.simulate``: the paper's figures, a signal CSV and the modal/RMS tables.

It parses the options (``pipelines._sim_options``), builds the pump's ``PumpParameters``
(Table 1, --config, --set), runs the studies (``pipelines._sim_studies``: the library's
solutions to ``pipelines._sim_plots``) and prints the tables (``pipelines._report``).
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Sequence
from pathlib import Path

import simulate
from pipelines import _sim_options as options
from pipelines._library import library_value
from pipelines.cli import UserError, check_output, parser, run

#: ``simulate.sweep``'s damping ratio of a lightly damped mode [1] and resonance band
#: [1], quoted in --help, read without importing the solver (--help stays fast).
LIGHT_DAMPING: float = library_value("simulate.sweep", "LIGHT_DAMPING")
RESONANCE_BAND: float = library_value("simulate.sweep", "RESONANCE_BAND")

#: Most samples per signal (``--fs`` x ``--duration``): 100 s at 20 kHz; signals.csv then
#: holds about 1 GB of text and the solution a few GB of arrays.
MAX_SAMPLES = 2_000_000
#: Highest shaft order ``--harmonics`` may ask for.
MAX_HARMONICS = 100_000
PROG = "python -m pipelines.simulate"
DEFAULT_OUT = Path("out/simulate")
DEFAULT_POINTS = ("P1", "P4", "P7")
DEFAULT_WEAR = (1.0, 2.0, 5.0, 10.0, 100.0)
#: Revolutions shown in the acceleration figure (Fig. 7).
FIG7_REVOLUTIONS = 3

DESCRIPTION = f"""\
Simulate the Latas & Stojek 13-DOF axial piston pump (steady state by Fourier
series and superposition) and write figures like the paper's, a CSV of the
signals and printed tables.

Outputs in --out:
  pressure_courses.png   Fig. 4a/4b: cylinder pressure [MPa] over one revolution [deg]
  acceleration.png       Fig. 7: acceleration [m/s^2] along each point's axis, first
                         {FIG7_REVOLUTIONS} revolutions, base case, --course
  phase_courses.png      Figs. 8/9: displacement [nm] - velocity [um/s] over one
                         revolution at each point, both courses, base case
  phase_wear_<P>.png     Figs. 10-12: the same at point <P> for every --wear factor
                         (C_Sw and K_Sw multiplied by the factor), --course
  signals.csv            t_s, and per point <P>_<axis>_displacement_m, _velocity_m_s,
                         _acceleration_m_s2 along the point's axis (base case, --fs,
                         --duration, --course)
  campbell.png, speed_sweep.csv   with --speed-sweep (see below)
Printed: the 13 undamped natural frequencies [Hz]; the damped (state-space)
eigenvalues with their damping ratios and decay times; the RMS acceleration
[m/s^2] in X, Y, Z at each point for each wear factor (exact steady-state RMS
from the harmonic amplitudes, independent of --duration).

The "base case" is the pump of --config and --set (wear factor 1 on top of it).
"""

EPILOG = f"""\
parameters: --config and --set use the field names of simulate.PumpParameters
  (Table 1 symbols: K_Sw, C_Sw, omega, p1, dp, delta_0, ramp_width, delivery_start,
  ...; a file written by PumpParameters.to_toml is a complete example), in SI
  units: lengths [m], masses [kg], stiffness [N/m], damping [N s/m], pressures
  [Pa], angles [rad], omega [rad/s] (157 rad/s = 1499 rpm). --set is applied after
  --config. --fs [Hz], --duration [s]; --speed-sweep in rpm.

speed sweep: --speed-sweep LO:HI:STEP runs the shaft at LO, LO+STEP, ..., HI rpm
  (1 rpm = pi/30 rad/s) and writes campbell.png: the Campbell diagram (piston
  orders k n f_shaft, k = 1 .. harmonics // n, against the natural frequencies;
  the modes with damping ratio < {LIGHT_DAMPING} highlighted) above the RMS acceleration at
  each point along its axis (log scale), computed exactly from the harmonic
  amplitudes. Speeds where an order f_k lies near a lightly damped mode f_m,
  |f_k - f_m| < {100 * RESONANCE_BAND:g} % of f_m, are shaded, and the speed ranges clear of all
  of them are printed. Bands are 4 % of the speed wide, so keep STEP below about
  1 % of LO to resolve them. speed_sweep.csv holds the numbers.

examples:
  python -m pipelines.simulate
  python -m pipelines.simulate --course theoretical --points P1,P4,P7 --wear 1,2,5,10,100
  python -m pipelines.simulate --set K_Sw=8.6e7 --set C_Sw=3.72e6 --out out/worn
  python -m pipelines.simulate --config pump.toml --speed-sweep 500:3000:5 --quiet
"""


def build_parser() -> argparse.ArgumentParser:
    """The parser of ``python -m pipelines.simulate``; a bad option is a one-line error."""
    ap = parser(PROG, DESCRIPTION, EPILOG, one_line=True)
    ap.add_argument(
        "--config",
        type=Path,
        metavar="TOML",
        help="pump parameters file (simulate.PumpParameters.from_toml); "
        "absent keys take the Table 1 defaults",
    )
    ap.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        dest="sets",
        help="override one PumpParameters field, SI units (repeatable), "
        "e.g. --set K_Sw=8.6e7 --set omega=200",
    )
    ap.add_argument(
        "--course",
        choices=simulate.COURSES,
        default="real",
        help="cylinder pressure course: real (Fig. 4b) or theoretical (Fig. 4a) (default: real)",
    )
    axes = ", ".join(f"{k} {v.axis.upper()}" for k, v in simulate.POINTS.items())
    ap.add_argument(
        "--points",
        type=options.points,
        default=list(DEFAULT_POINTS),
        metavar="P1,P4,...",
        help=f"measurement points, each read along its own axis ({axes}) "
        f"(default: {','.join(DEFAULT_POINTS)})",
    )
    ap.add_argument(
        "--wear",
        type=options.wear_factors,
        default=list(DEFAULT_WEAR),
        metavar="F1,F2,...",
        help="swash-plate wear factors >= 1 [1] multiplying C_Sw and K_Sw (default: 1,2,5,10,100)",
    )
    ap.add_argument(
        "--out",
        type=Path,
        default=DEFAULT_OUT,
        metavar="DIR",
        help=f"output directory, created if needed (default: {DEFAULT_OUT})",
    )
    options.add_signal_options(ap)
    ap.add_argument(
        "--speed-sweep",
        type=options.sweep_speeds,
        default=None,
        metavar="LO:HI:STEP",
        help="also sweep the shaft speed from LO to HI in steps of STEP [rpm]; "
        "writes campbell.png and speed_sweep.csv",
    )
    ap.add_argument(
        "--quiet", action="store_true", help="print nothing but errors (files are still written)"
    )
    return ap


# ------------------------------------------------------------------ main ----
def check_signal_size(params: simulate.PumpParameters, args: argparse.Namespace) -> None:
    """``UserError`` for a ``--fs``/``--duration``/``--harmonics`` that cannot be simulated.

    Checked before anything is written or allocated: a positive finite rate and length,
    at least 2 and at most ``MAX_SAMPLES`` samples, a highest order below Nyquist and at
    most ``MAX_HARMONICS``.
    """
    fs, duration, harmonics = args.fs, args.duration, args.harmonics
    if not (math.isfinite(fs) and fs > 0):
        raise UserError(f"--fs must be a positive sampling rate [Hz], got {fs}")
    if not (math.isfinite(duration) and duration > 0):
        raise UserError(f"--duration must be > 0 [s], got {duration}")
    n = round(fs * duration)
    if n < 2:
        raise UserError(
            f"--fs {fs:g} Hz x --duration {duration:g} s gives {n} sample(s); at least 2 are needed"
        )
    if n > MAX_SAMPLES:
        raise UserError(
            f"--fs {fs:g} Hz x --duration {duration:g} s gives {n:.3g} samples per "
            f"signal, more than the limit {MAX_SAMPLES:,} "
            "(pipelines.simulate.MAX_SAMPLES); ask for less"
        )
    if not 0 <= harmonics <= MAX_HARMONICS:
        raise UserError(f"--harmonics must lie in [0, {MAX_HARMONICS:,}], got {harmonics}")
    f_top = harmonics * params.omega / (2 * math.pi)
    if f_top >= fs / 2:
        raise UserError(
            f"--harmonics {harmonics} reaches {f_top:.1f} Hz, not below the "
            f"Nyquist frequency --fs / 2 = {fs / 2:.1f} Hz; raise --fs or lower "
            "--harmonics"
        )


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; see ``--help``. Returns the exit code."""
    args = build_parser().parse_args(argv)
    say = (lambda *a, **k: None) if args.quiet else print
    params = options.load_parameters(args.config, args.sets)
    check_signal_size(params, args)  # before --out is created: a bad value writes nothing
    check_output(args.out, [p for p in (args.config,) if p is not None], folder=True)
    from pipelines import _sim_studies as studies  # after the checks: --help stays fast
    from pipelines._report import format_modes, format_rms

    out: Path = args.out
    created = not out.exists()
    out.mkdir(parents=True, exist_ok=True)
    try:
        written = studies.figures_and_csv(params, args, out, FIG7_REVOLUTIONS)
    except BaseException:
        if created and not any(out.iterdir()):
            out.rmdir()  # ours and empty: leave no folder behind
        raise
    table, more = studies.wear_study(params, args, out)
    written += more
    say(
        f"pump: {args.config or 'Table 1 defaults'}"
        + (f" with {', '.join(args.sets)}" if args.sets else "")
        + f"; omega = {params.omega:g} rad/s ({params.omega * 30 / math.pi:.1f} rpm)"
    )
    say(format_modes(simulate.modes(params), LIGHT_DAMPING))
    say(format_rms(table, args.course, args.harmonics))
    if args.speed_sweep is not None:
        written += studies.sweep_study(params, args, out, say)
    for path in written:
        say(f"wrote {path}")
    return 0


def console() -> int:
    """The console script ``pumpwear-simulate`` ([project.scripts]): main through run."""
    return run(main, prog=PROG)


if __name__ == "__main__":
    raise SystemExit(console())
