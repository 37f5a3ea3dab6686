"""Recordings tables: one row per recording, a column of samples per channel.

The dataset format of ``pipelines.generate`` (``simulate.dataset.read_dataset``): channel
columns holding 1-D arrays or lists of acceleration samples [m/s^2], ``fs`` [Hz] and,
optionally, ``omega`` [rad/s] (shaft speed; estimated from the signals when the column is
missing or NaN). ``recording_id``, ``unit_id``, ``operating_point``, ``grade_index`` and
``role`` are used when present (error messages, baseline referencing). A real file's
channels become such a table with :func:`recording_table`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from .signals import check_fs, check_signal

if TYPE_CHECKING:
    from .readers.base import Recording

__all__ = ["channel_columns", "is_table", "recording_table", "table_recordings"]

#: Columns that describe where a recording comes from (used for baseline referencing).
META_COLUMNS = ("unit_id", "operating_point", "grade_index")


def is_array_cell(value: Any) -> bool:
    """True for a 1-D array, list or tuple (a channel's samples in a table cell)."""
    return isinstance(value, np.ndarray | list | tuple) and np.ndim(value) == 1


def is_table(X: Any) -> bool:
    """A recordings table: a DataFrame with an ``fs`` column or a column of sample arrays."""
    if not isinstance(X, pd.DataFrame):
        return False
    if "fs" in X.columns:
        return True
    return len(X) > 0 and any(
        X[c].dtype == object and is_array_cell(X[c].iloc[0]) for c in X.columns
    )


def channel_columns(X: Any) -> list[str]:
    """The channel columns of a recordings table: those holding sample arrays, in order.

    The one rule of the project for which columns are channels: a column is a channel when
    its cells hold 1-D arrays of samples, whatever its name.

    Parameters
    ----------
    X : pandas.DataFrame or pyarrow.Schema
        A recordings table (object columns whose first cell is a 1-D array, list or
        tuple), or the schema of a Parquet dataset before it is read (list, large-list
        and fixed-size-list columns).

    Returns
    -------
    list of str
    """
    if isinstance(X, pd.DataFrame):
        return [
            str(c)
            for c in X.columns
            if X[c].dtype == object and len(X) and is_array_cell(X[c].iloc[0])
        ]
    import pyarrow as pa

    if isinstance(X, pa.Schema):
        kinds = (pa.types.is_list, pa.types.is_large_list, pa.types.is_fixed_size_list)
        return [f.name for f in X if any(kind(f.type) for kind in kinds)]
    raise TypeError(f"a DataFrame or a pyarrow.Schema is needed, got {type(X).__name__}")


def recording_table(
    channels: Mapping[str, Any],
    fs: float,
    shaft_hz: float | None = None,
    *,
    recording_id: str = "recording",
) -> pd.DataFrame:
    """A one-row recordings table from a mapping ``{channel: samples}``.

    Parameters
    ----------
    channels : mapping of str to array_like (N,)
        Acceleration [m/s^2] per channel, all sampled together at ``fs``.
    fs : float
        Sampling rate [Hz].
    shaft_hz : float, optional
        Shaft frequency [Hz]; None (``omega`` = NaN) lets the extractor estimate it.
    recording_id : str
        Name used in error messages.
    """
    if not isinstance(channels, Mapping) or not channels:
        raise ValueError("channels must be a non-empty mapping {name: 1-D array}")
    check_fs(fs, what=f"recording {recording_id!r}")
    omega = math.nan if shaft_hz is None else 2 * math.pi * float(shaft_hz)
    row: dict[str, Any] = {"recording_id": recording_id, "fs": float(fs), "omega": omega}
    for name, samples in channels.items():
        arr = np.asarray(samples, dtype=float)
        if arr.ndim != 1:
            raise ValueError(
                f"recording {recording_id!r}, channel {name}: samples must be 1-D, "
                f"got shape {arr.shape}"
            )
        row[str(name)] = arr
    return pd.DataFrame({k: [v] for k, v in row.items()})


def _row_channels(label: str, channels: Sequence[str], cells: list[Any]) -> dict[str, np.ndarray]:
    """One row's channel cells as 1-D float arrays of one length, or ``ValueError``."""
    arrays = []
    for c, cell in zip(channels, cells, strict=True):
        try:
            a = np.asarray(cell, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"{label}, channel {c}: samples are not numbers") from None
        if a.ndim != 1:
            raise ValueError(f"{label}, channel {c}: samples must be 1-D, got shape {a.shape}")
        if a.size < 2:  # a Recording holds two samples at least
            check_signal(a, what=f"{label}, channel {c}", min_samples=2)
        arrays.append(a)
    sizes = [a.size for a in arrays]
    if len(set(sizes)) > 1:
        lengths = ", ".join(f"{c}: {k}" for c, k in zip(channels, sizes, strict=True))
        raise ValueError(f"{label}, channels of different lengths ({lengths} samples)")
    return dict(zip(channels, arrays, strict=True))


def table_recordings(
    X: pd.DataFrame,
    channels: Sequence[str],
    *,
    fs: float | None = None,
    shaft_hz: float | None = None,
) -> tuple[list[Recording], pd.Index, pd.DataFrame | None]:
    """The recordings of a table, its index, and its grouping columns (or None).

    Parameters
    ----------
    X : pandas.DataFrame
        A recordings table.
    channels : sequence of str
        Channel columns to read, in this order.
    fs : float, optional
        Sampling rate [Hz] when the table has no ``fs`` column.
    shaft_hz : float, optional
        Shaft frequency [Hz] where ``omega`` is missing or NaN (None: estimated later).

    Returns
    -------
    recordings : list of features.Recording
        One per row: its ``channels`` in the order of ``channels``, ``source`` the row's
        label (``"recording '<id>'"`` or ``"row <i>"``) and ``shaft_hz`` from ``omega``.
    index : pandas.Index
    meta : pandas.DataFrame or None
        ``unit_id``, ``operating_point``, ``grade_index`` (and ``role`` when present) when
        the table has the first three.

    Raises
    ------
    ValueError
        Naming the recording and channel: missing columns, a bad ``fs`` or ``omega``,
        samples that are not numbers or not 1-D, channels of different lengths.
    """
    from .readers.base import Recording  # the readers import this module (channel_columns)

    missing = [c for c in channels if c not in X.columns]
    if missing:
        raise ValueError(f"channel column(s) {', '.join(missing)} missing from the table")
    n = len(X)
    if "fs" in X.columns:
        fs_all = pd.to_numeric(X["fs"], errors="coerce").to_numpy(float)
    elif fs is not None:
        fs_all = np.full(n, float(fs))
    else:
        raise ValueError(
            "the recordings table has no 'fs' column [Hz] (and no FeatureExtractor(fs=...) is set)"
        )
    has_id = "recording_id" in X.columns
    ids = X["recording_id"].astype(str).tolist() if has_id else [f"row {i}" for i in X.index]
    omega = (
        pd.to_numeric(X["omega"], errors="coerce").to_numpy(float)
        if "omega" in X.columns
        else np.full(n, np.nan)
    )
    cols = [X[c].to_numpy() for c in channels]
    recs = []
    for i in range(n):
        label = f"recording {ids[i]!r}" if has_id else ids[i]
        check_fs(fs_all[i], what=label)
        chans = _row_channels(label, channels, [col[i] for col in cols])
        shaft = omega[i] / (2 * math.pi) if math.isfinite(omega[i]) else shaft_hz
        if shaft is not None and not (math.isfinite(shaft) and shaft > 0):
            raise ValueError(
                f"{label}: omega must be a positive shaft speed [rad/s], got {omega[i]!r}"
            )
        recs.append(Recording(chans, float(fs_all[i]), label, "table", shaft_hz=shaft))
    meta = None
    if all(c in X.columns for c in META_COLUMNS):
        meta = X[[*META_COLUMNS, *(["role"] if "role" in X.columns else [])]]
    return recs, X.index, meta
