"""The studies of ``pipelines.simulate``: the paper's figures, signals.csv, wear and speed.

Each study calls the library (``simulate``), hands the arrays to ``pipelines._sim_plots``
and returns the files it wrote; imported once the command has parsed its arguments.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

import simulate
from pipelines import _sim_plots as plots
from pipelines._figures import save
from pipelines.cli import UserError
from simulate.limit import one_revolution as loops_one_revolution
from simulate.pressure import piston_orders
from simulate.support import atomic_path, progress
from simulate.sweep import RESONANCE_BAND, rms_acceleration, speed_sweep

#: Samples per revolution of the phase trajectories (at least 4 per kept harmonic).
LOOP_SAMPLES = 2048


def _label(point: str) -> str:
    return f"{point} ({simulate.POINTS[point].axis.upper()})"


def _orders(params: simulate.PumpParameters, harmonics: int) -> np.ndarray:
    return piston_orders(params.n, harmonics, mean=True)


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


def _write_csv(path: Path, columns: dict[str, np.ndarray]) -> None:
    data = np.column_stack(list(columns.values()))
    with atomic_path(path) as tmp:
        np.savetxt(tmp, data, delimiter=",", header=",".join(columns), comments="", fmt="%.10e")


def figures_and_csv(
    params: simulate.PumpParameters, args: argparse.Namespace, out: Path, revolutions: int
) -> list[Path]:
    """Figs. 4, 7 (its first ``revolutions``), 8/9 and signals.csv of the base case."""
    course, H, points = args.course, args.harmonics, args.points
    base = simulate.steady_state(params, args.fs, args.duration, course=course, harmonics=H)
    alpha = np.linspace(-math.pi, math.pi, 3601)
    pressures = {c: simulate.pressure_course(alpha, params, c) for c in simulate.COURSES}
    save(
        plots.pressure_courses(alpha, pressures, params.delivery_start),
        out / "pressure_courses.png",
    )
    n7 = min(len(base.t), int(round(revolutions * 2 * math.pi / params.omega * args.fs)))
    signals = {_label(p): base.channel(p, simulate.POINTS[p].axis)[:n7] for p in points}
    save(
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
    save(plots.phase_courses(loops), out / "phase_courses.png")
    return [
        out / n
        for n in ("pressure_courses.png", "acceleration.png", "signals.csv", "phase_courses.png")
    ]


def wear_study(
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
        save(
            plots.phase_wear(_label(p), loops[p], title + " (Figs. 10-12)"),
            out / f"phase_wear_{p}.png",
        )
        written.append(out / f"phase_wear_{p}.png")
    return table, written


def sweep_study(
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
    save(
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
