"""Parquet recordings: a table with one sample per row and one column per channel, or a
dataset shard of the generator (list columns: one recording per row).
"""

from __future__ import annotations

import io
import json
from typing import Any

import numpy as np

from simulate.support import load_json

from ..tables import channel_columns
from .base import _TIME_RE, _as_float, _check_samples, _clean, _Failed, _named, _Raw, _time


def _parquet_table(data: bytes) -> tuple[Any, dict[str, Any], list[str]]:
    """The table of a Parquet file, its ``pumpwear`` metadata and its list columns."""
    import pyarrow.parquet as pq

    if data[:4] != b"PAR1" or data[-4:] != b"PAR1":
        raise _Failed("not a Parquet file, or a truncated one (no PAR1 marker at both ends)")
    table = pq.read_table(io.BytesIO(data))
    try:  # within the size and depth limits of any JSON read from a file
        meta = load_json((table.schema.metadata or {}).get(b"pumpwear", b"{}"), "metadata")
    except ValueError:
        meta = {}
    listy = channel_columns(table.schema)  # one recording per row: list columns
    return table, (meta if isinstance(meta, dict) else {}), listy


def _parquet_raw(table: Any, meta: dict[str, Any]) -> _Raw:
    """An empty ``_Raw`` with what the ``pumpwear`` metadata says (rate and units).

    The generator's datasets store ``units`` as a mapping column -> unit, the writer of
    this module as one string for every channel.
    """
    fs = meta.get("fs")
    units = meta.get("units")
    raw = _Raw(
        columns={},
        fs=float(fs) if isinstance(fs, int | float) and not isinstance(fs, bool) else None,
    )
    if isinstance(units, str):
        raw.units = units
    elif isinstance(units, dict):
        raw.column_units = {_clean(k): v for k, v in units.items() if isinstance(v, str)}
    return raw


def _parquet_row(table: Any, meta: dict[str, Any], listy: list[str], r: int) -> _Raw:
    """Row ``r`` of a table with one recording per row (list columns) as a ``_Raw``."""
    raw = _parquet_raw(table, meta)
    raw.column_units = {k: v for k, v in raw.column_units.items() if k in map(_clean, listy)}
    _check_samples(sum(len(table.column(name)[r].values or ()) for name in listy))
    for name in listy:
        cell = table.column(name)[r].values
        if cell is None:
            raise _Failed(f"column {name!r} is empty (null) in row {r}")
        raw.columns[_clean(name)] = _as_float(name, cell.to_numpy(zero_copy_only=False))
    for f in table.schema:
        if f.name not in listy:
            value = table.column(f.name)[r].as_py()
            if f.name == "fs":
                raw.fs = float(value)
            elif isinstance(value, int | float | str | bool):
                raw.metadata[f.name] = value
    return raw


def _read_parquet(data: bytes, *, row: int | None = None) -> _Raw:
    table, meta, listy = _parquet_table(data)
    del data
    if listy:  # the generator's layout: one recording per row
        r = 0 if row is None else int(row)
        if not 0 <= r < table.num_rows:
            raise _Failed(f"row {r} out of range: the file holds {table.num_rows} recording(s)")
        raw = _parquet_row(table, meta, listy, r)
        if row is None and table.num_rows > 1:
            raw.warnings.append(f"the file holds {table.num_rows} recordings; read row 0")
        return raw
    if row is not None:
        raise _Failed("row= applies to files with one recording per row (list columns)")
    return _parquet_columns(table, meta)


def _parquet_columns(table: Any, meta: dict[str, Any]) -> _Raw:
    """A table with one sample per row and one column per channel as a ``_Raw``."""
    import pyarrow as pa

    raw = _parquet_raw(table, meta)
    _check_samples(
        table.num_rows
        * sum(
            not _TIME_RE.match(_clean(f.name)) and not pa.types.is_timestamp(f.type)
            for f in table.schema
        )
    )
    values, names = [], []
    for f in table.schema:
        if f.name.startswith("__index_level_"):  # a pandas index, not a channel
            continue
        col = table.column(f.name)
        if pa.types.is_timestamp(f.type):  # a clock: the time base, [s] from its first sample
            ticks = col.cast(pa.int64()).to_numpy(zero_copy_only=False).astype(np.float64)
            scale = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9}[f.type.unit]
            values.append((ticks - ticks[0]) * scale if ticks.size else ticks)
            names.append(f.name if _TIME_RE.match(_clean(f.name)) else "time")
            continue
        if not (
            pa.types.is_integer(f.type)
            or pa.types.is_floating(f.type)
            or pa.types.is_boolean(f.type)
        ):
            raise _Failed(f"column {f.name!r} is not numeric (type {f.type})")
        values.append(col.cast(pa.float64()).to_numpy(zero_copy_only=False))
        names.append(f.name)
    raw.columns = _named(names, values)
    return raw


def _write_parquet(chans: dict[str, np.ndarray], fs: float, offset: float) -> bytes:
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.table({"time": _time(chans, fs, offset), **chans})
    meta = {b"pumpwear": json.dumps({"fs": fs, "units": "m/s^2"}).encode()}
    sink = pa.BufferOutputStream()
    pq.write_table(table.replace_schema_metadata(meta), sink)
    return sink.getvalue().to_pybytes()
