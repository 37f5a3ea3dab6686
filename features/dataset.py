"""The feature table of a whole dataset, streamed part by part: :func:`extract_dataset`.

A dataset written by the generator (``simulate.dataset``: Parquet part files of one
recording per row, a manifest) is read row group by row group; each row group's
features are computed (in worker processes with ``workers > 1``) and written to one
Parquet file as they come, in the order of the part files, so memory holds a few row
groups, never the dataset. With ``baseline=True`` the feature table (not the signals)
is held, to reference each recording to the healthy recordings of its unit and
operating point (:func:`features.reference_to_baseline`).

Results are identical for any ``workers``: every row group is computed alone, by the
same function (:func:`extract_row_group`), and written in task order.
"""

from __future__ import annotations

import dataclasses
import json
import os
import time
from collections import deque
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from simulate.dataset import dataset_files, read_dataset
from simulate.support import atomic_path, process_pool, progress

from .extractor import FeatureExtractor
from .reference import reference_to_baseline
from .tables import channel_columns

__all__ = ["INFO_COLUMNS", "DatasetFeatures", "extract_dataset", "extract_row_group"]

#: Columns the output adds beside the features: which shaft speed was used.
INFO_COLUMNS: tuple[str, ...] = ("shaft_hz", "shaft_hz_estimated", "speed_score", "revolutions")
#: Columns :func:`extract_dataset` needs with ``baseline=True``.
_BASELINE_COLUMNS = ("unit_id", "operating_point", "grade_index")


@dataclasses.dataclass(frozen=True)
class DatasetFeatures:
    """What :func:`extract_dataset` wrote.

    Attributes
    ----------
    out : Path
        The Parquet file written.
    rows : int
        Recordings written (rows of ``out``).
    recordings : int
        Recordings in the dataset's part files.
    n_features : int
        Feature columns per recording.
    channels : tuple of str
        Channels the features were computed from.
    seconds : float
        Wall-clock time of the extraction [s].
    """

    out: Path
    rows: int
    recordings: int
    n_features: int
    channels: tuple[str, ...]
    seconds: float

    def to_dict(self) -> dict[str, Any]:
        """The result as JSON-ready scalars (``out`` as a string)."""
        return {**dataclasses.asdict(self), "out": str(self.out), "channels": list(self.channels)}


def extract_dataset(
    data: str | os.PathLike,
    out: str | os.PathLike,
    *,
    channels: Sequence[str] | None = None,
    scale_free: bool = False,
    max_order: int = 200,
    baseline: bool = False,
    workers: int = 1,
    show_progress: bool = False,
) -> DatasetFeatures:
    """Compute the features of every recording of a dataset and write them to one Parquet file.

    Parameters
    ----------
    data : str or path-like
        Dataset directory (``part-*.parquet`` and ``_manifest.json``, complete).
    out : str or path-like
        Output Parquet file, written atomically (nothing is left on an error). One row
        per recording, in the order of the sorted part files: the dataset's scalar
        columns, :data:`INFO_COLUMNS` (``shaft_hz`` [Hz] from ``omega`` [rad/s] when the
        dataset has it, else estimated), then the features
        ``<channel>__<group>__<name>``. The schema metadata ``pumpwear.features`` holds
        the extractor's parameters, ``baseline`` and ``data``.
    channels : sequence of str, optional
        Channel columns to use; default every list column of the dataset.
    scale_free : bool
        Only dimensionless features (:class:`FeatureExtractor`).
    max_order : int
        Highest shaft order of the synchronous average.
    baseline : bool
        Reference each recording to the healthy (lowest ``grade_index``) recordings of
        its ``unit_id`` and ``operating_point``; holds the feature table in memory.
    workers : int
        Worker processes (1: in this process). The output does not depend on it.
    show_progress : bool
        A progress bar of row groups on stderr (when it is a terminal).

    Returns
    -------
    DatasetFeatures

    Raises
    ------
    ValueError
        An incomplete or unreadable dataset, a missing channel or ``fs`` column, a bad
        option, a recording whose signals cannot be used (named by ``recording_id``).
    """
    data, out = Path(data), Path(out)
    if isinstance(workers, bool) or int(workers) != workers or workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    files, used, scalars, ext = _prepare(data, channels, scale_free, max_order)
    params = ext.get_params()
    tasks = _tasks(files)
    total = sum(t[2] for t in tasks)
    if not out.parent.exists():
        raise ValueError(f"{out.parent}: output directory does not exist")
    written = {k: v for k, v in params.items() if k != "baseline"}
    about = {"params": written, "baseline": bool(baseline), "data": str(data)}
    meta = {"pumpwear.features": json.dumps(about)}
    t0 = time.perf_counter()
    frames = progress(
        _results(params, used, scalars, tasks, int(workers)),
        total=len(tasks),
        desc="row groups",
        quiet=not show_progress,
    )
    with atomic_path(out) as tmp:
        if baseline:
            rows = _write_referenced(frames, tmp, meta, data, scalars)
        else:
            rows = _write_parts(frames, tmp, meta, data)
    return DatasetFeatures(
        out=out,
        rows=rows,
        recordings=total,
        n_features=len(ext.feature_names_out_),
        channels=tuple(used),
        seconds=time.perf_counter() - t0,
    )


def _prepare(
    data: Path, channels: Sequence[str] | None, scale_free: bool, max_order: int
) -> tuple[list[Path], list[str], list[str], FeatureExtractor]:
    """The dataset's files (its labels checked), the channels used, the scalar columns kept
    and the extractor, fitted on a probe (bad options fail here)."""
    files = dataset_files(data)  # a ValueError names what is missing or cut short
    labels = ("grade", "grade_index", "wear_factor", "beyond_limit", "role")
    present = set(pq.read_schema(files[0]).names)
    read_dataset(data, columns=[c for c in labels if c in present])  # labels checked
    used, scalars = _schema_columns(files, None if channels is None else list(channels))
    ext = FeatureExtractor(channels=used, scale_free=scale_free, max_order=max_order)
    return files, used, scalars, ext.fit(_probe(used))


def _write_referenced(
    frames: Iterable[pa.Table], tmp: Path, meta: dict, data: Path, scalars: Sequence[str]
) -> int:
    """Write the features referenced to each unit's baseline (``baseline=True``) to ``tmp``
    at once; the rows written."""
    table = pa.concat_tables(list(frames)).to_pandas()
    missing = [c for c in _BASELINE_COLUMNS if c not in table]
    if missing:
        raise ValueError(f"{data}: baseline=True needs column(s) {', '.join(missing)}")
    names = [c for c in table.columns if c not in scalars and c not in INFO_COLUMNS]
    table[names] = reference_to_baseline(table[names], table)
    arrow = pa.Table.from_pandas(table, preserve_index=False)
    pq.write_table(arrow.replace_schema_metadata({**(arrow.schema.metadata or {}), **meta}), tmp)
    return len(table)


def _write_parts(frames: Iterable[pa.Table], tmp: Path, meta: dict, data: Path) -> int:
    """Write the row groups' tables to ``tmp`` as they come; the rows written."""
    writer, rows = None, 0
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
        raise ValueError(f"{data}: the part files hold no recordings")
    return rows


def _schema_columns(files: list[Path], channels: list[str] | None) -> tuple[list[str], list[str]]:
    """Channel columns (lists of numbers) and scalar columns of the dataset; checks the schema."""
    try:
        schema = pq.read_schema(files[0])
    except (OSError, pa.ArrowException) as exc:
        raise ValueError(f"{files[0]}: not a readable Parquet file ({exc})") from None
    lists = channel_columns(schema)
    scalars = [f.name for f in schema if f.name not in lists]
    if "fs" not in scalars:
        raise ValueError(f"{files[0]}: no 'fs' column [Hz]; columns: {', '.join(schema.names)}")
    if channels is None:
        channels = lists
    missing = [c for c in channels if c not in lists]
    if missing:
        raise ValueError(
            f"{files[0]}: no channel column(s) {', '.join(missing)} (list columns: "
            f"{', '.join(lists) or 'none'})"
        )
    if not channels:
        raise ValueError(f"{files[0]}: no channel columns (columns holding sample lists)")
    clash = [c for c in INFO_COLUMNS if c in scalars]
    if clash:
        raise ValueError(f"{files[0]}: column(s) {', '.join(clash)} clash with the output's")
    for f in files[1:]:
        try:
            names = set(pq.read_schema(f).names)
        except (OSError, pa.ArrowException) as exc:
            raise ValueError(f"{f}: not a readable Parquet file ({exc})") from None
        lost = [c for c in [*channels, *scalars] if c not in names]
        if lost:
            raise ValueError(f"{f}: missing column(s) {', '.join(lost)}")
    return channels, scalars


def _probe(channels: list[str]) -> pd.DataFrame:
    """A one-row table with the channel columns, to learn the feature names."""
    return pd.DataFrame({"fs": [1.0], **{c: [[0.0]] for c in channels}})


def _tasks(files: list[Path]) -> list[tuple[str, int, int]]:
    """(file, row group, rows) for every row group: the unit of work."""
    out = []
    for f in files:
        md = pq.ParquetFile(f).metadata
        out += [(str(f), g, md.row_group(g).num_rows) for g in range(md.num_row_groups)]
    return out


def extract_row_group(
    params: dict[str, Any], channels: list[str], scalars: list[str], task: tuple[str, int, int]
) -> pa.Table:
    """Features of one row group ``(file, group, rows)`` as an Arrow table.

    The unit of work of :func:`extract_dataset`, a plain module-level function so that
    any executor (a process pool, a Dask cluster) can run it.
    """
    path, group, _ = task
    try:
        part = pq.ParquetFile(path).read_row_group(group, columns=[*scalars, *channels])
    except (OSError, pa.ArrowException) as exc:
        raise ValueError(f"{path}: cannot read row group {group} ({exc})") from None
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
            yield extract_row_group(params, channels, scalars, t)
        return
    # spawn: the workers start clean (no copy of a parent holding the feature table);
    # one BLAS thread each: `workers` processes share the cores
    with process_pool(workers, start_method="spawn", threads=1) as ex:
        pending: deque = deque()
        it = iter(tasks)
        for t in it:
            pending.append(ex.submit(extract_row_group, params, channels, scalars, t))
            if len(pending) >= 2 * workers:
                break
        while pending:
            yield pending.popleft().result()
            t = next(it, None)
            if t is not None:
                pending.append(ex.submit(extract_row_group, params, channels, scalars, t))
