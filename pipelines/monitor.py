"""python -m pipelines.monitor: a pump's life (or a fleet's): verdicts in time, trend, time left."""

from __future__ import annotations

import functools
import json
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ._reading import add_reading_options, add_size_limits, channel_map, check_reading_options
from ._reading import reading as reading_options
from ._render import fleet_table, monitor_csv, monitor_table
from .cli import UserError, parser, run

#: The files ``--out`` writes (in each pump's folder with ``--fleet``).
OUTPUTS = ("report.html", "trend.png", "monitor.json", "monitor.csv")
FORMAT = "pumpwear-monitor"

EPILOG = """\
examples:
  python -m pipelines.monitor --twin twin.zip --hours hours.csv recordings/
  python -m pipelines.monitor --baseline commissioning.csv --rpm 1500 --json r1.csv r2.csv
  python -m pipelines.monitor --baseline c1.csv --baseline c2.csv --model sev.zip later/
  python -m pipelines.monitor --twin twin.zip --out report/ data/life/part-u000-*.parquet
  python -m pipelines.monitor --fleet pumps/ --out reports/

Hours of each recording [h] (operating hours since commissioning): --hours CSV with the
columns file,hours (a file's name or path), else the recording's own hours column (a
dataset of histories, pipelines.generate [history]), else the file's modification time
(hours since the earliest file). Recordings are put in time order.

--twin (pipelines.calibrate) reads each recording's wear factor with its 90 % interval;
the trend of those readings gives the forecast of the hours until the limit factor
(a Bayesian power law ln f = ln f_lim (h/L)^p, docs/monitor.md), or no number with the
reason when the readings cannot support one. Without a twin a severity --model gives
the readings. --baseline FILE (repeat it) are the pump's commissioning recordings for the
model-free change detector (models.change, 1 % false alarms); without them the earliest
recording(s) are. --model adds the models' verdicts to each recording.

--fleet DIR: one sub-folder per pump, each with its recordings and twin.zip and/or
commissioning*/baseline* recordings (and hours.csv); scored in parallel (--workers),
one summary table sorted by the hours left.

--out DIR writes report.html (self-contained), trend.png, monitor.json and monitor.csv
(with --fleet: one folder per pump, and fleet.json, fleet.csv). Exit status: 0 when every
recording was scored, 2 for bad input or when any recording failed.
"""


def build_parser():
    p = parser(
        "python -m pipelines.monitor",
        "Follow a pump over its life: change since commissioning, wear trend, hours left.",
        EPILOG,
    )
    p.add_argument("recordings", nargs="*", type=Path, metavar="RECORDING")
    p.add_argument("--twin", type=Path, help="twin of this pump (pipelines.calibrate)")
    p.add_argument(
        "--baseline",
        type=Path,
        action="append",
        default=[],
        metavar="FILE",
        help="a commissioning recording of this pump (repeat for several)",
    )
    p.add_argument("--model", type=Path, action="append", default=[], help="model file")
    p.add_argument("--hours", type=Path, metavar="CSV", help="table file,hours [h]")
    p.add_argument("--fleet", type=Path, metavar="DIR", help="one sub-folder per pump")
    add_reading_options(p, "shaft speed [rev/min], a starting value refined per recording")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--out", type=Path, metavar="DIR", help="write the report files here")
    add_size_limits(p, explain=False)
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="processes")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


def _expand(paths: Sequence[Path]) -> list[Path]:
    """Files as given; a folder gives its recording files (sorted)."""
    from models.fleet import is_recording_file

    out = []
    for p in paths:
        if p.is_dir():
            found = sorted(q for q in p.iterdir() if is_recording_file(q) and q.name != "hours.csv")
            if not found:
                raise UserError(f"{p}: the folder holds no recording file")
            out += found
        elif not p.is_file():
            raise UserError(f"{p}: no such recording file")
        else:
            out.append(p)
    return out


def _check_out(out: Path, inputs: Sequence[Path]) -> None:
    """``--out`` is a folder we may write: not an input, and no file there we did not write."""
    if out.exists() and not out.is_dir():
        raise UserError(f"--out {out}: exists and is not a folder")
    resolved = {p.resolve() for p in inputs}
    for name in (*OUTPUTS, "fleet.json", "fleet.csv"):
        target = out / name
        if target.resolve() in resolved:
            raise UserError(f"--out {out}: {name} is one of the inputs; choose another folder")
    present = [n for n in OUTPUTS if (out / n).exists()]
    if present:
        try:
            ours = json.loads((out / "monitor.json").read_text(encoding="utf-8")).get("format")
        except (OSError, ValueError, AttributeError):
            ours = None
        if ours != FORMAT:
            raise UserError(
                f"--out {out}: holds {present[0]}, not written by pipelines.monitor; it is "
                "not replaced: choose another folder"
            )


def write_outputs(result: Any, out: Path) -> None:
    """report.html, trend.png, monitor.json, monitor.csv of one pump, each atomically."""
    from simulate.support import atomic_write_bytes, atomic_write_text, jsonable

    from ._monitor_plots import png_bytes, report_html, trend_figure

    out.mkdir(parents=True, exist_ok=True)
    _check_out(out, [])
    data = jsonable(result.to_dict())
    png = png_bytes(trend_figure(data, result.forecast.curve))
    doc = {"format": FORMAT, **data, "forecast_curve": jsonable(result.forecast.curve)}
    atomic_write_text(out / "monitor.json", json.dumps(doc, indent=1) + "\n")
    atomic_write_text(out / "monitor.csv", monitor_csv(data["recordings"]))
    atomic_write_bytes(out / "trend.png", png)
    atomic_write_text(out / "report.html", report_html(data, png))


def _write_pump(result: Any, name: str, root: Path) -> None:
    write_outputs(result, root / name)


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    check_reading_options(args)
    limits = {"--workers": args.workers, "--max-samples": args.max_samples}
    for flag, value in (limits | {"--max-bytes": args.max_bytes}).items():
        if value < 1:
            raise UserError(f"{flag} must be >= 1, got {value}")
    if args.fleet is None and not args.recordings:
        raise UserError("give the pump's RECORDINGS (files or a folder), or --fleet DIR")
    if args.fleet is not None and (args.recordings or args.twin or args.baseline or args.hours):
        raise UserError("--fleet takes each pump's files from its folder: give no RECORDING, "
                        "--twin, --baseline or --hours with it")  # fmt: skip
    if args.fleet is None and args.twin is None and not args.baseline and not args.model:
        raise UserError("give the pump's --twin, its --baseline recording(s), or a --model")
    mapping = channel_map(args.channel)
    files = [] if args.fleet is not None else _expand(args.recordings)
    inputs = [*files, *args.baseline, *args.model, *[p for p in (args.twin, args.hours) if p]]
    if args.out is not None:
        _check_out(args.out, inputs)
    from features.readers import read_recording, read_recordings

    opts = reading_options(args, mapping)
    read = functools.partial(read_recordings, **opts)
    from models import load_bundle
    from models.guards import check_bundles
    from simulate.support import jsonable

    bundles = [load_bundle(m) for m in args.model]
    if bundles:
        check_bundles(bundles)
    shaft_hz = None if args.rpm is None else args.rpm / 60.0
    if args.fleet is not None:
        return _main_fleet(args, read, bundles, shaft_hz, jsonable)
    from models.monitor import monitor
    from models.monitor_tasks import read_hours

    twin = None
    if args.twin is not None:
        from models.twin import load_twin

        twin = load_twin(args.twin)
    baselines = [read_recording(b, **opts) for b in args.baseline]
    hours = None if args.hours is None else read_hours(args.hours)
    result = monitor(
        files,
        read,
        twin=twin,
        baselines=baselines,
        bundles=bundles,
        hours=hours,
        shaft_hz=shaft_hz,
        workers=args.workers,
        name=files[0].parent.name or str(files[0]),
        pulses_per_rev=args.pulses_per_rev,
    )
    data = jsonable(result.to_dict())
    for r in data["recordings"]:
        if r["error"]:
            print(f"pipelines.monitor: error: {r['file']}: {r['error']}", file=sys.stderr)
    sys.stdout.write(json.dumps(data, indent=1) + "\n" if args.json else monitor_table(data))
    if args.out is not None:
        write_outputs(result, args.out)
    return 2 if any(r["error"] for r in data["recordings"]) else 0


def _main_fleet(args, read, bundles, shaft_hz, jsonable) -> int:
    from models.fleet import discover_fleet, monitor_fleet
    from simulate.support import atomic_write_text, progress

    pumps = discover_fleet(args.fleet)
    write = None
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        for p in pumps:
            _check_out(args.out / p.name, [f for q in pumps for f in q.recordings])
        write = functools.partial(_write_pump, root=args.out)
    bar = progress(iter(()), total=len(pumps), desc="pumps", quiet=args.quiet, unit="pump")
    update = getattr(bar, "update", None)
    lines = monitor_fleet(
        pumps,
        read,
        bundles=bundles,
        shaft_hz=shaft_hz,
        workers=args.workers,
        write=write,
        on_pump=None if update is None else (lambda _line: update(1)),
        pulses_per_rev=args.pulses_per_rev,
    )
    if hasattr(bar, "close"):
        bar.close()
    data = jsonable(lines)
    for s in data:
        if s.get("error"):
            print(f"pipelines.monitor: error: pump {s['pump']}: {s['error']}", file=sys.stderr)
    sys.stdout.write(json.dumps(data, indent=1) + "\n" if args.json else fleet_table(data))
    if args.out is not None:
        atomic_write_text(args.out / "fleet.json", json.dumps(data, indent=1) + "\n")
        atomic_write_text(args.out / "fleet.csv", monitor_csv(data))
    return 2 if any(s.get("error") or s.get("failed") for s in data) else 0


def console() -> int:
    """The console script ``pumpwear-monitor`` ([project.scripts]): main through run."""
    return run(main, prog="pipelines.monitor")


if __name__ == "__main__":
    sys.exit(console())
