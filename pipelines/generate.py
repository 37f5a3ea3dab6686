"""python -m pipelines.generate: labelled vibration datasets across graded swash-plate wear."""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from ._report import format_limit
from .cli import UserError, check_output, parser, run

EPILOG = """\
examples:
  python -m pipelines.generate                          # default dataset -> data/default/
  python -m pipelines.generate --print-config > my.toml # the effective config, editable
  python -m pipelines.generate --config my.toml --out data/mine --workers 2
  python -m pipelines.generate --recordings-per-grade 1 --seed 7 --out data/tiny
  python -m pipelines.generate --twin twin.zip --out data/my_pump   # one calibrated pump

The default config (24 units x 3 operating points x (4 grades x 4 recordings + 1 as
commissioned) = 1224 recordings, 1 s at 20 kHz, 7 channels) is shipped in
simulate/dataset/default.toml; every key is documented there. Output: part-*.parquet
files (one row per recording) and _manifest.json; read with pandas.read_parquet(DIR) or
pyarrow.dataset.dataset(DIR).
The same config and seed give bit-identical files whatever --workers; a killed run
resumes when rerun with the same arguments.

Worlds (docs/dataset.md): config keys that make pumps that are not exactly the model (the
course per unit, a speed ripple, sensor gain/sign/axis changes, another element's wear,
[model] structure variants); the docs list the TOML of each.

With --twin (a twin from pipelines.calibrate) the dataset is around that one pump: every
unit is a draw from the twin's posterior (units.posterior) instead of the population
tolerance, with the twin's parameters, channels and grades; the rest is the config's.
"""


def build_parser():
    p = parser(
        "python -m pipelines.generate",
        "Simulate the 13-DOF pump model across graded swash-plate wear and write a "
        "labelled Parquet dataset of accelerometer recordings [m/s^2].",
        EPILOG,
    )
    p.add_argument("--config", type=Path, help="dataset config TOML (default: the shipped one)")
    p.add_argument(
        "--out",
        type=Path,
        default=Path("data/default"),
        help="output directory (default: data/default)",
    )
    p.add_argument(
        "--recordings-per-grade",
        type=int,
        metavar="N",
        help="recordings per (unit, operating point, grade); overrides the config",
    )
    p.add_argument("--seed", type=int, metavar="N", help="dataset seed; overrides the config")
    p.add_argument(
        "--workers",
        type=int,
        default=0,
        metavar="N",
        help="local worker processes (default 0: one per CPU)",
    )
    p.add_argument(
        "--dask",
        metavar="ADDRESS",
        help="run the shards on a Dask scheduler at ADDRESS (extra pumpwear[dask])",
    )
    p.add_argument(
        "--overwrite", action="store_true", help="replace a different dataset found in --out"
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar or summary")
    p.add_argument(
        "--print-config", action="store_true", help="print the effective config as TOML and exit"
    )
    p.add_argument(
        "--twin",
        type=Path,
        metavar="TWIN",
        help="draw the units from this calibrated pump's posterior (pipelines.calibrate)",
    )
    return p


def _apply_twin(cfg, path: Path):
    from models.twin import load_twin

    return load_twin(path).generator_config(cfg)


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from simulate.dataset import generate, load_config  # after parsing: --help stays fast

    if args.recordings_per_grade is not None and args.recordings_per_grade < 1:
        raise UserError(f"--recordings-per-grade must be >= 1, got {args.recordings_per_grade}")
    if args.seed is not None and args.seed < 0:
        raise UserError(f"--seed must be >= 0, got {args.seed}")
    if args.workers < 0:
        raise UserError(f"--workers must be >= 0, got {args.workers}")
    cfg = load_config(args.config).with_overrides(
        recordings_per_grade=args.recordings_per_grade, seed=args.seed
    )
    if args.twin is not None:
        cfg = _apply_twin(cfg, args.twin)
    if args.print_config:
        sys.stdout.write(cfg.to_toml())
        return 0
    check_output(args.out, folder=True)  # before the plan: a folder that can be written
    workers = args.workers or (os.cpu_count() or 1)
    bar = None
    if not args.quiet and sys.stderr.isatty():
        from tqdm.auto import tqdm

        bar = tqdm(desc="recordings", unit="rec", file=sys.stderr)

    def on_shard(shard, rows):
        if bar is not None:
            bar.update(rows)

    t0 = time.perf_counter()
    try:
        manifest = generate(
            cfg,
            args.out,
            workers=workers,
            dask=args.dask,
            overwrite=args.overwrite,
            on_shard=on_shard,
        )
    finally:
        if bar is not None:
            bar.close()
    if not args.quiet:
        size = sum(f["bytes"] for f in manifest["files"]) / 1e6
        grades = ", ".join(f"{g['name']} [{g['low']:g}, {g['high']:g})" for g in manifest["grades"])
        print(
            f"wrote {manifest['rows']} recordings in {len(manifest['files'])} files "
            f"({size:.1f} MB) to {args.out} in {time.perf_counter() - t0:.1f} s"
        )
        print(
            f"limit_factor = {format_limit(manifest['limit_factor'])} (C_Sw, K_Sw x factor); "
            f"grades: {grades}"
        )
        print(f"dataset identity {manifest['identity']}")
    return 0


def console() -> int:
    """The console script ``pumpwear-generate`` ([project.scripts]): main through run."""
    return run(main, prog="pipelines.generate")


if __name__ == "__main__":
    raise SystemExit(console())
