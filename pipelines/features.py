"""python -m pipelines.features: the feature table of a dataset, streamed part by part."""

from __future__ import annotations

import concurrent.futures as cf
import json
import multiprocessing
import os
import time
from collections import deque
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from features import FeatureExtractor, reference_to_baseline
from simulate.dataset import dataset_files
from simulate.support import atomic_path, exit_with_parent, progress

from .cli import UserError, parser, run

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

_INFO = ("shaft_hz", "shaft_hz_estimated", "speed_score", "revolutions")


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
        metavar="K",
        help="highest shaft order of the synchronous average (default 200)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar or summary")
    return p


def _part_files(data: Path) -> list[Path]:
    """The part files of a complete dataset: the rule of every command (``check_dataset``)."""
    try:
        return dataset_files(data)
    except ValueError as exc:  # missing, incomplete, a part file absent or cut short
        raise UserError(str(exc)) from None


def _schema_columns(files: list[Path], channels: list[str] | None) -> tuple[list[str], list[str]]:
    """Channel columns (lists of numbers) and scalar columns of the dataset; checks the schema."""
    try:
        schema = pq.read_schema(files[0])
    except (OSError, pa.ArrowException) as exc:
        raise UserError(f"{files[0]}: not a readable Parquet file ({exc})") from None
    lists = [f.name for f in schema if pa.types.is_list(f.type) or pa.types.is_large_list(f.type)]
    scalars = [f.name for f in schema if f.name not in lists]
    if "fs" not in scalars:
        raise UserError(f"{files[0]}: no 'fs' column [Hz]; columns: {', '.join(schema.names)}")
    if channels is None:
        channels = lists
    missing = [c for c in channels if c not in lists]
    if missing:
        raise UserError(
            f"{files[0]}: no channel column(s) {', '.join(missing)} (list columns: "
            f"{', '.join(lists) or 'none'})"
        )
    if not channels:
        raise UserError(f"{files[0]}: no channel columns (columns holding sample lists)")
    clash = [c for c in _INFO if c in scalars]
    if clash:
        raise UserError(f"{files[0]}: column(s) {', '.join(clash)} clash with the output's")
    for f in files[1:]:
        try:
            names = set(pq.read_schema(f).names)
        except (OSError, pa.ArrowException) as exc:
            raise UserError(f"{f}: not a readable Parquet file ({exc})") from None
        lost = [c for c in [*channels, *scalars] if c not in names]
        if lost:
            raise UserError(f"{f}: missing column(s) {', '.join(lost)}")
    return channels, scalars


def _tasks(files: list[Path]) -> list[tuple[str, int, int]]:
    """(file, row group, rows) for every row group: the unit of work."""
    out = []
    for f in files:
        md = pq.ParquetFile(f).metadata
        out += [(str(f), g, md.row_group(g).num_rows) for g in range(md.num_row_groups)]
    return out


def _extract(
    params: dict[str, Any], channels: list[str], scalars: list[str], task: tuple[str, int, int]
) -> pa.Table:
    """Features of one row group as an Arrow table (runs in a worker process)."""
    path, group, _ = task
    try:
        part = pq.ParquetFile(path).read_row_group(group, columns=[*scalars, *channels])
    except (OSError, pa.ArrowException) as exc:
        raise UserError(f"{path}: cannot read row group {group} ({exc})") from None
    frame = part.to_pandas()
    ext = FeatureExtractor(**params).fit(frame)
    feats, info = ext.transform_with_info(frame)
    left = pa.Table.from_pandas(pd.concat([frame[scalars], info], axis=1), preserve_index=False)
    values = np.asfortranarray(feats.to_numpy(dtype=np.float64))  # contiguous columns
    arrays = [*left.columns, *(pa.array(values[:, j]) for j in range(values.shape[1]))]
    return pa.Table.from_arrays(arrays, names=[*left.column_names, *feats.columns])


def _results(params, channels, scalars, tasks, workers) -> Iterator[pa.Table]:
    """Results in task order, at most ``2 * workers`` tasks in flight."""
    if workers <= 1:
        for t in tasks:
            yield _extract(params, channels, scalars, t)
        return
    ctx = multiprocessing.get_context("spawn")
    with cf.ProcessPoolExecutor(
        max_workers=workers,
        mp_context=ctx,  # workers end with us
        initializer=exit_with_parent,
        initargs=(os.getpid(),),
    ) as ex:
        pending: deque[cf.Future] = deque()
        it = iter(tasks)
        for t in it:
            pending.append(ex.submit(_extract, params, channels, scalars, t))
            if len(pending) >= 2 * workers:
                break
        while pending:
            yield pending.popleft().result()
            t = next(it, None)
            if t is not None:
                pending.append(ex.submit(_extract, params, channels, scalars, t))


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.workers < 1:
        raise UserError(f"--workers must be >= 1, got {args.workers}")
    files = _part_files(args.data)
    wanted = (
        None
        if args.channels is None
        else [c.strip() for c in args.channels.split(",") if c.strip()]
    )
    channels, scalars = _schema_columns(files, wanted)
    ext = FeatureExtractor(channels=channels, scale_free=args.scale_free, max_order=args.max_order)
    n_features = len(ext.fit(_probe(channels)).feature_names_out_)  # bad options fail here
    params = ext.get_params()
    tasks = _tasks(files)
    total = sum(t[2] for t in tasks)
    if not args.out.parent.exists():
        raise UserError(f"{args.out.parent}: output directory does not exist")
    meta = {
        "pumpwear.features": json.dumps(
            {
                "params": {k: v for k, v in params.items() if k != "baseline"},
                "baseline": bool(args.baseline),
                "data": str(args.data),
            }
        )
    }
    t0 = time.perf_counter()
    frames = progress(
        _results(params, channels, scalars, tasks, args.workers),
        total=len(tasks),
        desc="row groups",
        quiet=args.quiet,
    )
    rows = 0
    with atomic_path(args.out) as tmp:
        if args.baseline:
            table = pa.concat_tables(list(frames)).to_pandas()
            missing = [c for c in ("unit_id", "operating_point", "grade_index") if c not in table]
            if missing:
                raise UserError(f"{args.data}: --baseline needs column(s) {', '.join(missing)}")
            names = [c for c in table.columns if c not in scalars and c not in _INFO]
            table[names] = reference_to_baseline(table[names], table)
            out = pa.Table.from_pandas(table, preserve_index=False)
            pq.write_table(
                out.replace_schema_metadata({**(out.schema.metadata or {}), **meta}), tmp
            )
            rows = len(table)
        else:
            writer = None
            try:
                for part in frames:
                    if writer is None:
                        schema = part.schema.with_metadata({**(part.schema.metadata or {}), **meta})
                        writer = pq.ParquetWriter(tmp, schema)
                    writer.write_table(part.cast(writer.schema))
                    rows += part.num_rows
            finally:
                if writer is not None:
                    writer.close()
            if writer is None:
                raise UserError(f"{args.data}: the part files hold no recordings")
    if not args.quiet:
        print(
            f"wrote {rows} of {total} recordings x {n_features} features to {args.out} "
            f"in {time.perf_counter() - t0:.1f} s"
        )
    return 0


def _probe(channels: list[str]) -> pd.DataFrame:
    """A one-row table with the channel columns, to learn the feature names."""
    return pd.DataFrame({"fs": [1.0], **{c: [[0.0]] for c in channels}})


if __name__ == "__main__":
    raise SystemExit(run(main, prog="pipelines.features"))
