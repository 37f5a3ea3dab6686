"""``python -m pipelines.simulate``: the paper's figures, a signal CSV and the modal/RMS tables.

Thin command line over ``simulate``: it parses the options, builds the pump's
``PumpParameters`` (Table 1, a TOML file and ``--set`` overrides), calls the
library (``steady_state``, ``modes``, ``harmonic_amplitudes``,
``swash_plate_wear``, ``pressure_course``), prints tables and hands the arrays to
``pipelines._sim_plots``. Run ``python -m pipelines.simulate --help``.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

import simulate
from pipelines import _sim_plots as plots
from pipelines.cli import UserError, check_output, parser, run
from simulate.limit import one_revolution as loops_one_revolution
from simulate.support import atomic_path, progress
from simulate.sweep import (  # noqa: F401 - rms_acceleration: importable here as before
    LIGHT_DAMPING,
    RESONANCE_BAND,
    rms_acceleration,
    speed_sweep,
)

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
#: Samples per revolution of the phase trajectories (at least 4 per kept harmonic).
LOOP_SAMPLES = 2048
#: Largest number of speeds a sweep may have.
MAX_SWEEP_POINTS = 100_000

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


# ------------------------------------------------------------ option types --
def _points(text: str) -> list[str]:
    names = [s.strip().upper() for s in text.split(",") if s.strip()]
    if not names:
        raise argparse.ArgumentTypeError("expected a comma-separated list such as P1,P4,P7")
    bad = [s for s in names if s not in simulate.POINTS]
    if bad:
        raise argparse.ArgumentTypeError(
            f"unknown point(s) {', '.join(bad)}; known: {', '.join(simulate.POINTS)}"
        )
    return list(dict.fromkeys(names))


def _wear(text: str) -> list[float]:
    try:
        factors = [float(s) for s in text.split(",") if s.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{text!r} is not a comma-separated list of numbers such as 1,2,5,10,100"
        ) from None
    bad = [f for f in factors if not (math.isfinite(f) and f >= 1.0)]
    if not factors or bad:
        raise argparse.ArgumentTypeError(f"wear factors must be finite numbers >= 1, got {text!r}")
    return sorted(set(factors))


def _sweep(text: str) -> np.ndarray:
    parts = text.split(":")
    try:
        lo, hi, step = (float(s) for s in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected LO:HI:STEP in rpm (e.g. 500:3000:5), got {text!r}"
        ) from None
    if not all(math.isfinite(v) for v in (lo, hi, step)) or lo <= 0 or hi < lo or step <= 0:
        raise argparse.ArgumentTypeError(f"need 0 < LO <= HI and STEP > 0 [rpm], got {text!r}")
    count = int(math.floor((hi - lo) / step + 1e-9)) + 1
    if count > MAX_SWEEP_POINTS:
        raise argparse.ArgumentTypeError(
            f"{count} speeds is too many (at most {MAX_SWEEP_POINTS}); raise STEP"
        )
    return lo + step * np.arange(count)


def _assignment(text: str) -> tuple[str, str]:
    name, sep, value = text.partition("=")
    if not sep or not name.strip():
        raise UserError(f"--set expects NAME=VALUE (e.g. K_Sw=8.6e7), got {text!r}")
    return name.strip(), value.strip()


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``python -m pipelines.simulate``.

    Formatted like ``pipelines.cli.parser``; every bad option (unknown option,
    bad ``--points``, ``--wear``, ``--course``, ``--speed-sweep``) becomes a
    one-line ``UserError``.
    """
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
        type=_points,
        default=list(DEFAULT_POINTS),
        metavar="P1,P4,...",
        help=f"measurement points, each read along its own axis ({axes}) "
        f"(default: {','.join(DEFAULT_POINTS)})",
    )
    ap.add_argument(
        "--wear",
        type=_wear,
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
    ap.add_argument(
        "--fs",
        type=float,
        default=20000.0,
        metavar="HZ",
        help="sampling rate of signals.csv and Fig. 7 [Hz] (default: 20000)",
    )
    ap.add_argument(
        "--duration",
        type=float,
        default=1.0,
        metavar="S",
        help="length of signals.csv [s] (default: 1.0)",
    )
    ap.add_argument(
        "--harmonics",
        type=int,
        default=200,
        metavar="N",
        help="highest shaft order kept [1]; only multiples of n are non-zero; "
        "N omega / 2 pi must stay below fs / 2 (default: 200)",
    )
    ap.add_argument(
        "--speed-sweep",
        type=_sweep,
        default=None,
        metavar="LO:HI:STEP",
        help="also sweep the shaft speed from LO to HI in steps of STEP [rpm]; "
        "writes campbell.png and speed_sweep.csv",
    )
    ap.add_argument(
        "--quiet", action="store_true", help="print nothing but errors (files are still written)"
    )
    return ap


# --------------------------------------------------------------- helpers ----
def load_parameters(config: Path | None, sets: Sequence[str]) -> simulate.PumpParameters:
    """``PumpParameters`` from an optional TOML file and ``NAME=VALUE`` overrides.

    Parameters
    ----------
    config : Path or None
        TOML file of ``PumpParameters`` fields (SI units); ``None``: Table 1.
    sets : sequence of str
        ``"NAME=VALUE"`` overrides, applied after ``config``; VALUE in the
        field's SI unit.

    Returns
    -------
    PumpParameters

    Raises
    ------
    UserError, ValueError
        One line naming the field, on a bad key, a value that is not a number or
        an invalid value.
    """
    base = simulate.PumpParameters.from_toml(config) if config else simulate.PumpParameters()
    if not sets:
        return base
    changes: dict[str, float] = {}
    for text in sets:
        name, value = _assignment(text)
        try:
            changes[name] = float(value)
        except ValueError:
            raise UserError(f"--set {name}: {value!r} is not a number") from None
    return simulate.PumpParameters.from_dict({**base.to_dict(), **changes}, source="--set")


def _label(point: str) -> str:
    return f"{point} ({simulate.POINTS[point].axis.upper()})"


def _orders(params: simulate.PumpParameters, harmonics: int) -> np.ndarray:
    return np.arange(0, harmonics + 1, params.n)


def one_revolution(
    params: simulate.PumpParameters, points: Sequence[str], course: str, harmonics: int
) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """``simulate.limit.one_revolution`` with ``LOOP_SAMPLES`` (or ``4 * harmonics``) samples."""
    return loops_one_revolution(
        params,
        points,
        course=course,
        harmonics=harmonics,
        samples_per_rev=max(LOOP_SAMPLES, 4 * harmonics),
    )


# --------------------------------------------------------------- printing ---
def format_modes(m: simulate.Modes) -> str:
    """Tables of the 13 undamped natural frequencies and the damped eigenvalues."""
    lines = ["Undamped natural frequencies sqrt(eig(K, M)) / 2 pi:", "  mode      f [Hz]"]
    lines += [f"  {i:4d}  {f:10.4f}" for i, f in enumerate(m.frequency_hz, 1)]
    lam = m.eigenvalues
    osc = np.nonzero(lam.imag > 0)[0]
    real = np.nonzero(lam.imag == 0)[0]
    lines.append(
        f"Damped eigenvalues of M, C + G, K: {len(osc)} oscillatory pairs, "
        f"{len(real)} real (overdamped); stable: {'yes' if m.is_stable else 'NO'}"
    )
    lines.append("  |lambda|/2pi [Hz]  Im/2pi [Hz]  damping ratio [1]  decay time [s]")
    for i in osc[np.argsort(np.abs(lam[osc]))]:
        light = "  lightly damped" if m.damping_ratio[i] < LIGHT_DAMPING else ""
        lines.append(
            f"  {abs(lam[i]) / (2 * math.pi):17.4f}  {lam[i].imag / (2 * math.pi):11.4f}"
            f"  {m.damping_ratio[i]:17.3e}  {-1 / lam[i].real:14.4g}{light}"
        )
    if len(real):
        tau = -1.0 / lam[real].real
        lines.append(
            f"  real eigenvalues: decay times {tau.min():.3g} .. {tau.max():.3g} s "
            "(damping ratio 1)"
        )
    return "\n".join(lines)


def format_rms(table: dict[float, dict[str, np.ndarray]], course: str, harmonics: int) -> str:
    """RMS accelerations (X, Y, Z) per wear factor and point."""
    lines = [
        f"RMS acceleration [m/s^2], {course} course, exact steady state "
        f"(shaft orders <= {harmonics}):",
        f"  {'wear factor':>11}  {'point':>5}  {'X':>11}  {'Y':>11}  {'Z':>11}",
    ]
    for factor, row in table.items():
        for pt, v in row.items():
            lines.append(f"  {factor:11g}  {pt:>5}  {v[0]:11.4e}  {v[1]:11.4e}  {v[2]:11.4e}")
    return "\n".join(lines)


def _write_csv(path: Path, columns: dict[str, np.ndarray]) -> None:
    data = np.column_stack(list(columns.values()))
    with atomic_path(path) as tmp:
        np.savetxt(tmp, data, delimiter=",", header=",".join(columns), comments="", fmt="%.10e")


# ------------------------------------------------------------------ main ----
def _figures_and_csv(
    params: simulate.PumpParameters, args: argparse.Namespace, out: Path
) -> list[Path]:
    """Figs. 4, 7, 8/9 and signals.csv of the base case."""
    course, H, points = args.course, args.harmonics, args.points
    base = simulate.steady_state(params, args.fs, args.duration, course=course, harmonics=H)
    alpha = np.linspace(-math.pi, math.pi, 3601)
    pressures = {c: simulate.pressure_course(alpha, params, c) for c in simulate.COURSES}
    plots.save(
        plots.pressure_courses(alpha, pressures, params.delivery_start),
        out / "pressure_courses.png",
    )
    n7 = min(len(base.t), int(round(FIG7_REVOLUTIONS * 2 * math.pi / params.omega * args.fs)))
    signals = {_label(p): base.channel(p, simulate.POINTS[p].axis)[:n7] for p in points}
    plots.save(
        plots.acceleration_courses(
            base.t[:n7], signals, f"Vibration accelerations, {course} course (Fig. 7)"
        ),
        out / "acceleration.png",
    )
    cols = {"t_s": base.t}
    for p in points:
        axis = simulate.POINTS[p].axis
        for q, unit in (("displacement", "m"), ("velocity", "m_s"), ("acceleration", "m_s2")):
            cols[f"{simulate.channel_name(p, axis)}_{q}_{unit}"] = base.channel(p, axis, q)
    _write_csv(out / "signals.csv", cols)
    loops = {
        c: {_label(p): xv for p, xv in one_revolution(params, points, c, H).items()}
        for c in simulate.COURSES
    }
    plots.save(plots.phase_courses(loops), out / "phase_courses.png")
    return [
        out / n
        for n in ("pressure_courses.png", "acceleration.png", "signals.csv", "phase_courses.png")
    ]


def _wear_study(
    params: simulate.PumpParameters, args: argparse.Namespace, out: Path
) -> tuple[dict[float, dict[str, np.ndarray]], list[Path]]:
    """Figs. 10-12 and the RMS table (X, Y, Z per point) for every wear factor."""
    course, H, points = args.course, args.harmonics, args.points
    orders = _orders(params, H)
    loops: dict[str, dict[float, tuple[np.ndarray, np.ndarray]]] = {p: {} for p in points}
    table: dict[float, dict[str, np.ndarray]] = {}
    for f in progress(args.wear, total=len(args.wear), desc="wear factors", quiet=args.quiet):
        worn = simulate.swash_plate_wear(params, f)
        X = simulate.harmonic_amplitudes(worn, orders, course=course)
        table[f] = {p: rms_acceleration(X, orders, worn.omega, p, worn) for p in points}
        for p, xv in one_revolution(worn, points, course, H).items():
            loops[p][f] = xv
    written = []
    for p in points:
        title = f"Phase trajectories at {_label(p)}, {course} course, swash-plate wear"
        plots.save(
            plots.phase_wear(_label(p), loops[p], title + " (Figs. 10-12)"),
            out / f"phase_wear_{p}.png",
        )
        written.append(out / f"phase_wear_{p}.png")
    return table, written


def _sweep_study(
    params: simulate.PumpParameters, args: argparse.Namespace, out: Path, say
) -> list[Path]:
    """campbell.png, speed_sweep.csv and the printed clear speed ranges."""
    points = args.points
    try:
        sw = speed_sweep(
            params, args.speed_sweep, points, args.course, args.harmonics, quiet=args.quiet
        )
    except ValueError as exc:
        raise UserError(f"--harmonics: {exc}") from None
    rpm, k_orders = sw.rpm, sw.k_orders
    rms = {_label(p): sw.rms[:, j] for j, p in enumerate(points)}
    title = f"Speed sweep, {args.course} course, piston orders up to {k_orders[-1]}x shaft"
    plots.save(
        plots.speed_sweep(
            rpm,
            sw.order_hz,
            [f"{k}x" for k in k_orders],
            simulate.modes(params).frequency_hz,
            sw.light_hz,
            rms,
            sw.near,
            sw.hits,
            params.omega * 30.0 / math.pi,
            title,
        ),
        out / "campbell.png",
    )
    cols = {"speed_rpm": rpm, "omega_rad_s": rpm * math.pi / 30.0}
    for j, p in enumerate(points):
        cols[f"{simulate.channel_name(p, simulate.POINTS[p].axis)}_rms_m_s2"] = sw.rms[:, j]
    cols["near_lightly_damped_mode"] = sw.near.astype(float)
    _write_csv(out / "speed_sweep.csv", cols)

    light = ", ".join(f"{f:.1f}" for f in np.nanmean(sw.light_hz, axis=0))
    say(
        f"Speed sweep {rpm[0]:g} .. {rpm[-1]:g} rpm ({len(rpm)} speeds). Speed ranges where "
        f"every piston order {k_orders[0]}x .. {k_orders[-1]}x shaft is at least "
        f"{100 * RESONANCE_BAND:g} % away from each lightly damped mode ({light} Hz), "
        "to the sweep's resolution:"
    )
    ranges = sw.clear_ranges()
    for lo, hi in ranges:
        say(
            f"  {lo:8.1f} .. {hi:8.1f} rpm   ({lo * math.pi / 30:7.2f} .. "
            f"{hi * math.pi / 30:7.2f} rad/s)"
        )
    if not ranges:
        say("  none in the sweep")
    for label, r in rms.items():
        s = int(np.argmax(r))
        say(
            f"  {label}: RMS acceleration {r.min():.3e} .. {r[s]:.3e} m/s^2, "
            f"largest at {rpm[s]:g} rpm"
        )
    return [out / "campbell.png", out / "speed_sweep.csv"]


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
    params = load_parameters(args.config, args.sets)
    check_signal_size(params, args)  # before --out is created: a bad value writes nothing
    check_output(args.out, [p for p in (args.config,) if p is not None], folder=True)
    out: Path = args.out
    created = not out.exists()
    out.mkdir(parents=True, exist_ok=True)
    try:
        written = _figures_and_csv(params, args, out)
    except BaseException:
        if created and not any(out.iterdir()):
            out.rmdir()  # ours and empty: leave no folder behind
        raise
    table, more = _wear_study(params, args, out)
    written += more
    say(
        f"pump: {args.config or 'Table 1 defaults'}"
        + (f" with {', '.join(args.sets)}" if args.sets else "")
        + f"; omega = {params.omega:g} rad/s ({params.omega * 30 / math.pi:.1f} rpm)"
    )
    say(format_modes(simulate.modes(params)))
    say(format_rms(table, args.course, args.harmonics))
    if args.speed_sweep is not None:
        written += _sweep_study(params, args, out, say)
    for path in written:
        say(f"wrote {path}")
    return 0


def console() -> int:
    """The console script ``pumpwear-simulate`` ([project.scripts]): main through run."""
    return run(main, prog=PROG)


if __name__ == "__main__":
    raise SystemExit(console())
