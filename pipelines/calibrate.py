"""python -m pipelines.calibrate: a digital twin of one pump from its as-commissioned recordings."""

from __future__ import annotations

import dataclasses
import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from ._library import library_value
from ._reading import add_reading_options, channel_map, check_reading_options
from .cli import UserError, check_output, dataset_inputs, parser, run

if TYPE_CHECKING:
    from features.readers import Recording

#: ``models.twin.calibrate``'s defaults, read without importing it (--help stays fast).
_CALIBRATE = "models.twin.calibration"
TOLERANCE: float = library_value(_CALIBRATE, "calibrate.tolerance")
SHAPE_TOLERANCE: float = library_value(_CALIBRATE, "DEFAULT_SHAPE_TOLERANCE")
MODEL_ERROR: float = library_value(_CALIBRATE, "DEFAULT_MODEL_ERROR")
MAX_ORDER: int = library_value(_CALIBRATE, "DEFAULT_MAX_ORDER")

EPILOG = """\
examples:
  python -m pipelines.calibrate --baseline healthy_a.csv healthy_b.csv --out twin.zip
  python -m pipelines.calibrate --baseline run.wav --rpm 1470 --channel P1_x=ch0 \\
      --channel P4_y=ch1 --channel P7_z=ch2 --units g --pump my_pump.toml --out twin.zip
  python -m pipelines.score --twin twin.zip later.csv        # read the wear off it

Record the pump healthy when it is commissioned, at one or (better) a few operating
points, with the sensors where they will stay. The 13-DOF model (Table 1, or your pump's
values in --pump, a TOML file of PumpParameters fields) is fitted to those recordings:
the unit's parameters within --tolerance of the design, a gain per channel, and per
recording the start angle, p1, dp and the pressure course (its shape searched on a grid,
both rotation handednesses tried). The twin file (one zip: JSON and arrays,
sha256-verified, no pickle) keeps the calibrated parameters, their posterior covariance and
the commissioning recordings themselves, against which later recordings are read (what
changed since commissioning, and in which element). A calibration that is not of a pump
as stated (a level that needs an absurd pressure, a channel the model cannot explain at
all, parameters moved far outside the tolerance, the same recording twice) is refused
with one line and exit 2; a commissioning recording that looks worn is warned about.
Formats, --channel, --units and --fs are those of pipelines.score.
The grades (names and wear-factor ranges) are the generator's default, or those of a
dataset config (--config dataset.toml) or of a generated dataset (--config DIR).
"""


def build_parser():
    p = parser(
        "python -m pipelines.calibrate",
        "Calibrate the 13-DOF pump model to one pump "
        "from its healthy recordings and save the twin.",
        EPILOG,
    )
    p.add_argument(
        "--baseline",
        type=Path,
        nargs="+",
        required=True,
        metavar="FILE",
        help="as-commissioned (healthy) recordings of the pump",
    )
    p.add_argument("--out", type=Path, required=True, help="twin file to write (.zip)")
    p.add_argument("--pump", type=Path, help="TOML of PumpParameters (default Table 1)")
    p.add_argument(
        "--tolerance",
        type=float,
        default=TOLERANCE,
        help=f"build tolerance of the parameters, relative (default {TOLERANCE:g})",
    )
    p.add_argument(
        "--shape-tolerance",
        type=float,
        default=SHAPE_TOLERANCE,
        metavar="TOL",
        help="prior tolerance of the pressure course's ramp width and delivery "
        f"start (default {SHAPE_TOLERANCE:g}; the paper does not print the course)",
    )
    p.add_argument(
        "--model-error",
        type=float,
        default=MODEL_ERROR,
        metavar="EPS",
        help=f"relative model-error floor of the whitening (default {MODEL_ERROR:g})",
    )
    p.add_argument(
        "--max-order",
        type=int,
        default=MAX_ORDER,
        metavar="K",
        help=f"highest shaft order used (default {MAX_ORDER})",
    )
    p.add_argument("--no-gains", action="store_true", help="do not fit a gain per channel")
    p.add_argument(
        "--config",
        type=Path,
        help="dataset config TOML or dataset directory whose grades the twin uses",
    )
    add_reading_options(
        p,
        "shaft speed [rev/min] of every baseline (default: a tachometer channel, else estimated)",
    )
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    return p


def _grades(path: Path | None):
    if path is None:
        return None
    if path.is_dir():
        from simulate.dataset import check_dataset

        manifest = check_dataset(path)
        return [(g["name"], g["low"], g["high"]) for g in manifest["grades"]]
    from simulate.dataset import load_config

    return load_config(path)


def _recording(path: Path, args, mapping) -> Recording:
    """One baseline recording for ``calibrate``; what the reader and the tachometer check
    noticed is printed as warnings naming the file, as ``pipelines.score`` reports them."""
    from features.readers import read_recording
    from features.speed import tachometer_shaft_hz

    rec = read_recording(
        path, format=args.format, fs=args.fs, units=args.units, channel_map=mapping
    )
    warnings = list(rec.warnings)
    shaft = None
    if args.rpm is not None:
        shaft = args.rpm / 60.0
    elif rec.tachometer is not None:  # the rule of pipelines.score (features.speed)
        shaft, more = tachometer_shaft_hz(
            rec.tachometer, rec.fs, args.pulses_per_rev, signals=rec.channels
        )
        warnings += more
    for w in warnings:
        print(f"pipelines.calibrate: warning: {path}: {w}", file=sys.stderr)
    return dataclasses.replace(rec, source=str(path), shaft_hz=shaft)


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    check_reading_options(args)
    if not (0 < args.tolerance < 0.5):
        raise UserError(f"--tolerance must be in (0, 0.5), got {args.tolerance}")
    if args.max_order < 1:
        raise UserError(f"--max-order must be >= 1, got {args.max_order}")
    config_files = [] if args.config is None else [args.config]
    if args.config is not None and args.config.is_dir():
        config_files = dataset_inputs(args.config)
    pump = [] if args.pump is None else [args.pump]
    check_output(args.out, [*args.baseline, *pump, *config_files])  # before the work
    from models.twin import calibrate  # after the checks: --help stays fast
    from pipelines._report import calibration_summary
    from simulate.parameters import PumpParameters

    mapping = channel_map(args.channel)
    params = PumpParameters.from_toml(args.pump) if args.pump is not None else None
    grades = _grades(args.config)
    recs = [_recording(p, args, mapping) for p in args.baseline]
    t0 = time.perf_counter()
    twin = calibrate(
        recs,
        params,
        tolerance=args.tolerance,
        grades=grades,
        gains=not args.no_gains,
        model_error=args.model_error,
        max_order=args.max_order,
        shape_tolerance=args.shape_tolerance,
    )
    twin.save(args.out)
    if args.json:
        from simulate.support import jsonable

        sys.stdout.write(
            json.dumps(jsonable(twin.summary() | {"out": str(args.out)}), indent=1) + "\n"
        )
    else:
        sys.stdout.write(calibration_summary(twin))
        print(f"wrote {args.out} ({time.perf_counter() - t0:.1f} s)")
    return 0


def console() -> int:
    """The console script ``pumpwear-calibrate`` ([project.scripts]): main through run."""
    return run(main, prog="pipelines.calibrate")


if __name__ == "__main__":
    sys.exit(console())
