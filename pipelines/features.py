"""python -m pipelines.features: the feature table of a dataset (``features.extract_dataset``)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from .cli import UserError, check_output, dataset_inputs, parser, run

EPILOG = """\
examples:
  python -m pipelines.features --data data/default --out data/default-features.parquet
  python -m pipelines.features --data data/default --out f.parquet --workers 2 --scale-free
  python -m pipelines.features --data data/default --out f.parquet --baseline

Output: one row per recording, in the order of the sorted part files. The dataset's
scalar columns (recording_id, unit_id, grade, omega, ...) are kept; shaft_hz [Hz],
shaft_hz_estimated, speed_score and revolutions say which shaft speed was used
(omega when the dataset has it, else estimated); every other column is a feature
<channel>__<group>__<name> (see docs/features.md). Results are identical for any
--workers. --baseline references each recording to the healthy (lowest grade_index)
recordings of its unit and operating point; it holds the feature table (not the
signals) in memory.
"""


def build_parser():
    p = parser(
        "python -m pipelines.features",
        "Compute phase-trajectory, order-spectrum and time-domain features of every "
        "recording of a dataset and write them to one Parquet file.",
        EPILOG,
    )
    p.add_argument("--data", type=Path, required=True, help="dataset directory (part-*.parquet)")
    p.add_argument("--out", type=Path, required=True, help="output Parquet file")
    p.add_argument(
        "--workers", type=int, default=1, metavar="N", help="worker processes (default 1)"
    )
    p.add_argument(
        "--channels",
        metavar="LIST",
        help="comma-separated channels (default: every list column of the dataset)",
    )
    p.add_argument("--scale-free", action="store_true", help="only dimensionless features")
    p.add_argument(
        "--baseline",
        action="store_true",
        help="reference to the healthy recordings of the same unit and operating point",
    )
    p.add_argument(
        "--max-order",
        type=int,
        default=200,
        metavar="ORDER",
        help="highest shaft order of the synchronous average (default 200)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar or summary")
    return p


#: Library argument -> command-line flag, in the library's error messages.
_FLAGS = {"workers must": "--workers must", "baseline=True needs": "--baseline needs"}


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    check_output(args.out, dataset_inputs(args.data))  # before the work
    from features.dataset import extract_dataset  # after parsing: --help stays fast

    channels = (
        None
        if args.channels is None
        else [c.strip() for c in args.channels.split(",") if c.strip()]
    )
    try:
        result = extract_dataset(
            args.data,
            args.out,
            channels=channels,
            scale_free=args.scale_free,
            max_order=args.max_order,
            baseline=args.baseline,
            workers=args.workers,
            show_progress=not args.quiet,
        )
    except ValueError as exc:
        msg = str(exc)
        for arg, flag in _FLAGS.items():
            msg = msg.replace(arg, flag)
        raise UserError(msg) from None
    if not args.quiet:
        print(
            f"wrote {result.rows} of {result.recordings} recordings x {result.n_features} "
            f"features to {args.out} in {result.seconds:.1f} s"
        )
    return 0


def console() -> int:
    """The console script ``pumpwear-features`` ([project.scripts]): main through run."""
    return run(main, prog="pipelines.features")


if __name__ == "__main__":
    raise SystemExit(console())
