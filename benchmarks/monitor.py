"""``python -m benchmarks.monitor``: the hours left to the wear limit, forecast on simulated lives.

    python -m benchmarks.monitor [--units 20] [--recordings 30] [--snr 20] [--workers 2]
                                 [--data DIR] [--seed 17] [--no-timing] [--out FILE.json]

Lives. A dataset of histories (``pipelines.generate`` with ``[history]``, defaults otherwise):
``--units`` pump units built within the default 2 % tolerance, each with ``--recordings``
recordings (1 s at 20 kHz, 7 channels, ``--snr`` dB) evenly spread over 1.2 of its life,
the first at hour 0 as commissioned; its life ``L`` (hours until the wear factor reaches the
limit factor 8) log-normal around 20 000 h (SD 0.3 in ``ln L``), its shape ``p`` uniform in
[1, 2] (``ln f = ln 8 (h / L)^p``); each later recording at one of the unit's three
operating points (speed, delivery pressure and fluctuation drawn in the default ranges).

Protocol per unit (what ``pipelines.monitor --twin`` does): the twin is calibrated on the
unit's hour-0 recording (``models.twin.calibrate``, speed and start angle estimated), then
``models.monitor.monitor`` reads every recording (the twin's wear factor with its 90 %
interval, the change since commissioning). At a fraction of the life (the Target: half,
``h <= L / 2``), the forecast (``models.forecast.forecast_limit``) is made from the
consistent readings up to then, and compared with the truth, ``L_twin - h_now``: the hours
from the last reading used until the unit's wear factor reaches the twin's own limit
factor (8 for every unit here). Metrics: the median of ``|forecast - truth| / truth`` and
the fraction of 90 % intervals that hold the truth; forecasts the readings cannot support
(``hours_to_limit`` None) are counted apart. Beside it the naive peer: the straight line in
``ln f`` through the last two readings, extrapolated to the limit
(``models.forecast.naive_forecast``; inf when those two show no growth).

Timing: ``python -m pipelines.monitor --twin`` on the first unit's 30 recordings (its part
files, hours from the column) with ``--workers 2``, wall clock, beside ``python -m
pipelines.score --twin`` on the same files (one process; what scoring them alone costs).

Fleet (``--fleet-pumps 10,100``): folders of that many pumps, pump ``i`` being unit ``i mod
10`` with its twin and five of its recordings (hours 0 to about half its life, a
``hours.csv``; files linked, not copied), run as ``python -m pipelines.monitor --fleet DIR
--workers 2``: wall clock and the peak resident memory of the largest process (the
command or one of its workers): flat when it does not grow with the fleet.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time
import tomllib
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from pipelines.cli import UserError, run

PROG = "python -m benchmarks.monitor"
FRACTIONS = (0.25, 0.5, 0.75)


def life_config(units: int, recordings: int, snr: float, seed: int):
    """The history dataset's configuration (the module docstring)."""
    from simulate.dataset import load_config
    from simulate.dataset.config import build_config

    raw = tomllib.loads(load_config().to_toml())
    raw["seed"] = seed
    raw["units"]["count"] = units
    raw["operating_points"]["count"] = 3
    raw["noise"]["snr_db"] = [snr]
    raw["history"].update(recordings=recordings, operating_point="draw")
    return build_config(raw, source="benchmarks.monitor")


def unit_files(data: Path, unit: int) -> list[Path]:
    return sorted(data.glob(f"part-u{unit:03d}-op*.parquet"))


def run_unit(data: str, unit: int, twin_out: str | None = None) -> dict:
    """Calibrate the unit's twin at hour 0 and monitor its life (runs in a worker)."""
    from features.readers import read_recordings
    from models.monitor import monitor
    from models.twin import calibrate

    files = unit_files(Path(data), unit)
    first = next(
        r
        for f in files
        for r in read_recordings(f)
        if r.metadata.get("hours") == 0 and r.metadata.get("role") == "baseline"
    )
    t0 = time.perf_counter()
    twin = calibrate([first])
    t_cal = time.perf_counter() - t0
    (Path(data) / "_twins").mkdir(exist_ok=True)
    twin.save(twin_out or Path(data) / "_twins" / f"u{unit:03d}.zip")
    t0 = time.perf_counter()
    res = monitor(files, read_recordings, twin=twin, name=f"unit {unit}")
    t_mon = time.perf_counter() - t0
    truth = {}
    for f in files:
        for r in read_recordings(f):
            m = r.metadata
            truth[m["recording_id"]] = (float(m["wear_factor"]), float(m["life_hours"]))
    rows = []
    for r in res.readings:
        w = r.wear()
        f_true, life = truth[r.recording_id]
        rows.append(
            {
                "hours": r.hours,
                "factor": None if w is None else w[0],
                "interval": None if w is None else list(w[1]),
                "consistent": r.scores.get("twin_consistent"),
                "changed": None if r.change is None else r.change.changed,
                "true_factor": f_true,
                "life_hours": life,
                "error": r.error,
            }
        )
    return {
        "unit": unit,
        "limit_factor": twin.limit_factor,
        "max_factor": twin.max_factor,
        "calibration_s": t_cal,
        "monitor_s": t_mon,
        "readings": rows,
    }


def _twin_life(rows: list[dict], limit: float, dataset_limit: float) -> float:
    """Hours at which the unit's wear factor reaches the twin's limit factor [h]."""
    life = rows[0]["life_hours"]
    r = next(r for r in rows if r["hours"] and 1 < r["true_factor"] < 1e4)
    p = math.log(math.log(r["true_factor"]) / math.log(dataset_limit)) / math.log(r["hours"] / life)
    return life * (math.log(limit) / math.log(dataset_limit)) ** (1 / p)


def evaluate(units: list[dict], fraction: float, dataset_limit: float) -> dict:
    """The forecast and the naive peer at ``fraction`` of each unit's life (module docstring)."""
    from models.forecast import forecast_limit, naive_forecast

    ours, naive, covered, none = [], [], [], 0
    for u in units:
        limit = u["limit_factor"]
        L = _twin_life(u["readings"], limit, dataset_limit)
        ok = [
            r
            for r in u["readings"]
            if r["factor"] is not None and r["hours"] is not None and r["hours"] <= fraction * L
        ]
        if not ok:
            none += 1
            continue
        h = [r["hours"] for r in ok]
        fc = forecast_limit(
            h,
            [r["factor"] for r in ok],
            [r["interval"] for r in ok],
            limit,
            max_factor=u["max_factor"],
        )
        truth = L - max(h)
        later = [r for r in ok if r["hours"] > 0]
        nv = naive_forecast([r["hours"] for r in later], [r["factor"] for r in later], limit)
        naive.append(abs(nv - truth) / truth)
        if fc.hours_to_limit is None:
            none += 1
            continue
        ours.append(abs(fc.hours_to_limit - truth) / truth)
        covered.append(fc.interval[0] <= truth <= fc.interval[1])
    return {
        "fraction": fraction,
        "units": len(units),
        "forecasts": len(ours),
        "no_forecast": none,
        "median_error": float(np.median(ours)) if ours else math.nan,
        "coverage": float(np.mean(covered)) if covered else math.nan,
        "naive_median_error": float(np.median(naive)) if naive else math.nan,
        "naive_no_growth": int(sum(math.isinf(v) for v in naive)),
    }


def time_cli(data: Path, twin: Path, workers: int) -> dict:
    """Wall seconds of pipelines.monitor --twin and of pipelines.score --twin on one unit."""
    files = [str(f) for f in unit_files(data, 0)]
    env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1", MKL_NUM_THREADS="1")
    import resource

    out = {}
    for name, cmd in (
        ("monitor", ["pipelines.monitor", "--twin", str(twin), "--workers", str(workers)]),
        ("score", ["pipelines.score", "--twin", str(twin)]),
    ):
        r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        proc = subprocess.run(
            [sys.executable, "-m", *cmd, *files, "--json"], capture_output=True, text=True, env=env
        )
        out[name] = time.perf_counter() - t0
        r1 = resource.getrusage(resource.RUSAGE_CHILDREN)  # the command and its workers
        out[f"{name}_cpu"] = r1.ru_utime - r0.ru_utime + r1.ru_stime - r0.ru_stime
        if proc.returncode != 0:
            raise UserError(f"{name}: exit {proc.returncode}: {proc.stderr.strip()[-300:]}")
    out["recordings"] = len(json.loads(proc.stdout))
    return out


def _fleet_member(data: Path, unit: int, work: Path) -> tuple[Path, list[tuple[Path, float]]]:
    """A unit's twin and five of its recordings (single files), made once."""
    from features.readers import read_recordings, write_recording
    from models.twin import calibrate

    twin = data / "_twins" / f"u{unit:03d}.zip"
    recs = sorted(
        (r for f in unit_files(data, unit) for r in read_recordings(f)),
        key=lambda r: r.metadata["hours"],
    )
    if not twin.is_file():
        twin.parent.mkdir(exist_ok=True)
        calibrate([recs[0]]).save(twin)
    out = []
    for k in sorted({int(v) for v in np.linspace(0, (len(recs) - 1) // 2, 5)}):
        path = work / f"u{unit:03d}-r{k:02d}.parquet"
        if not path.is_file():
            write_recording(path, recs[k])
        out.append((path, float(recs[k].metadata["hours"])))
    return twin, out


def fleet_benchmark(data: Path, sizes: Sequence[int], workers: int, units: int) -> list[dict]:
    """Wall clock and peak memory of ``pipelines.monitor --fleet`` at each fleet size."""
    work = data / "_fleet_files"
    work.mkdir(exist_ok=True)
    members = [_fleet_member(data, u, work) for u in range(min(10, units))]
    out = []
    for n in sizes:
        root = data / f"_fleet_{n}"
        for i in range(n):
            d = root / f"pump{i:03d}"
            d.mkdir(parents=True, exist_ok=True)
            twin, recs = members[i % len(members)]
            if not (d / "twin.zip").exists():
                (d / "twin.zip").symlink_to(twin.resolve())
            lines = ["file,hours"]
            for path, hours in recs:
                if not (d / path.name).exists():
                    (d / path.name).symlink_to(path.resolve())
                lines.append(f"{path.name},{hours}")
            (d / "hours.csv").write_text("\n".join(lines) + "\n")
        probe = (
            "import resource, subprocess, sys, time\n"
            "t = time.perf_counter()\n"
            "p = subprocess.run(sys.argv[1:], capture_output=True, text=True)\n"
            "print(p.returncode, time.perf_counter() - t,"
            " resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)\n"
            "sys.stderr.write(p.stderr[-500:])\n"
        )
        cmd = [sys.executable, "-m", "pipelines.monitor", "--fleet", str(root), "--json"]
        cmd += ["--workers", str(workers)]
        proc = subprocess.run([sys.executable, "-c", probe, *cmd], capture_output=True, text=True)
        code, wall, rss = proc.stdout.split()
        if int(code) != 0:
            raise UserError(f"pipelines.monitor --fleet exit {code}: {proc.stderr.strip()}")
        out.append({"pumps": n, "seconds": float(wall), "peak_rss_mb": int(rss) / 1024})
    return out


def report(evals: list[dict], timing: dict | None) -> str:
    lines = [
        "| at this fraction of the life | units | forecasts | median abs error / remaining "
        "| 90 % coverage | no forecast | naive: median abs error | naive: no growth |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for e in evals:
        lines.append(
            f"| {e['fraction']:g} | {e['units']} | {e['forecasts']} | {e['median_error']:.3f} "
            f"| {e['coverage']:.2f} | {e['no_forecast']} | {e['naive_median_error']:.3f} | "
            f"{e['naive_no_growth']} |"
        )
    for f in (timing or {}).get("fleet", []):
        lines.append(
            f"\npipelines.monitor --fleet, {f['pumps']} pumps x 5 recordings, --workers "
            f"{timing['workers']}: {f['seconds']:.0f} s, peak memory of the largest process "
            f"{f['peak_rss_mb']:.0f} MB"
        )
    if timing and "monitor" in timing:
        lines.append(
            f"\npipelines.monitor --twin, {timing['recordings']} recordings, --workers "
            f"{timing['workers']}: {timing['monitor']:.1f} s wall, {timing['monitor_cpu']:.1f} s "
            f"CPU (target 15 s wall); pipelines.score --twin on the same files, one process: "
            f"{timing['score']:.1f} s wall, {timing['score_cpu']:.1f} s CPU (wall ratio "
            f"{timing['monitor'] / timing['score']:.2f})"
        )
    return "\n".join(lines) + "\n"


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog=PROG,
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--units", type=int, default=20)
    p.add_argument("--recordings", type=int, default=30, help="per unit over its life")
    p.add_argument("--snr", type=float, default=20.0, help="[dB]")
    p.add_argument("--seed", type=int, default=17)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument(
        "--data", type=Path, default=Path("data/benchmark_lives"), help="the history dataset"
    )
    p.add_argument("--no-timing", action="store_true", help="skip the command-line timing")
    p.add_argument(
        "--fleet-pumps", default="10,100", help="fleet sizes to time (0: none; default 10,100)"
    )
    p.add_argument("--out", type=Path, help="write the results (JSON) here")
    p.add_argument(
        "--results",
        type=Path,
        metavar="JSON",
        help="the units of a run saved with --out (no calibration or monitoring again)",
    )
    p.add_argument("--quiet", action="store_true")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.units < 1 or args.recordings < 3 or args.workers < 1:
        raise UserError("--units and --workers must be >= 1 and --recordings >= 3")
    from simulate.dataset import generate
    from simulate.support import process_pool

    load0 = os.getloadavg()
    t_all = time.perf_counter()
    cfg = life_config(args.units, args.recordings, args.snr, args.seed)
    t0 = time.perf_counter()
    manifest = generate(cfg, args.data, workers=args.workers)  # resumes a complete one
    t_gen = time.perf_counter() - t0
    twin0 = args.data / "_benchmark_twin_u000.zip"
    units = []
    if args.results is not None:
        try:
            units = json.loads(args.results.read_text())["units"]
        except (OSError, ValueError, KeyError) as exc:
            raise UserError(f"--results {args.results}: not a run of {PROG} ({exc})") from None
    with process_pool(args.workers) as ex:
        futs = [
            ex.submit(run_unit, str(args.data), u, str(twin0) if u == 0 else None)
            for u in range(args.units)
            if not units
        ]
        for fut in futs:
            units.append(fut.result())
            if not args.quiet:
                u = units[-1]
                print(
                    f"unit {u['unit']}: calibrated in {u['calibration_s']:.1f} s, monitored in "
                    f"{u['monitor_s']:.1f} s",
                    file=sys.stderr,
                    flush=True,
                )
    evals = [evaluate(units, q, manifest["limit_factor"]) for q in FRACTIONS]
    timing = None
    if not args.no_timing:
        timing = time_cli(args.data, twin0, args.workers) | {"workers": args.workers}
        sizes = [int(v) for v in args.fleet_pumps.split(",") if int(v) > 0]
        timing["fleet"] = fleet_benchmark(args.data, sizes, args.workers, args.units)
    load1 = os.getloadavg()
    sys.stdout.write(report(evals, timing))
    print(
        f"\n{PROG}: {time.perf_counter() - t_all:.0f} s ({t_gen:.0f} s generating) on "
        f"{os.cpu_count()} cores, load average {load0[0]:.1f} at the start and {load1[0]:.1f} "
        "at the end (the machine is shared: timings are as measured)"
    )
    if args.out is not None:
        from simulate.support import atomic_write_text, jsonable

        doc = {"evaluations": evals, "timing": timing, "units": units}
        atomic_write_text(args.out, json.dumps(jsonable(doc), indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(run(main, prog=PROG))
