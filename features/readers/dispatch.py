"""The public entry points: :func:`read_recording`, :func:`read_recordings` and
:func:`write_recording` pick the format (``format=``, the suffix, then magic bytes) and
hand the file to the module of its format.
"""

from __future__ import annotations

import contextlib
import gzip
import os
import re
from collections.abc import Callable, Iterable, Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from simulate.arguments import prefixed, text_of
from simulate.support import atomic_write_bytes

from ..signals import check_fs
from ._assembly import _assemble
from .arrays import _read_mat, _read_npz, _write_mat, _write_npz
from .base import (
    _LIMIT_SAMPLES,
    MAX_BYTES,
    MAX_SAMPLES,
    Recording,
    RecordingError,
    _Failed,
    _limit,
    _Raw,
)
from .parquet import _parquet_columns, _parquet_row, _parquet_table, _read_parquet, _write_parquet
from .source import _magic_format, _open_source, _Source
from .tdms import _read_tdms, _write_tdms
from .text import _read_csv_stream, _write_csv
from .uff import _read_uff, _write_uff
from .wav import _read_wav, _write_wav

#: Formats understood by :func:`read_recording` and :func:`write_recording`.
FORMATS: tuple[str, ...] = ("csv", "parquet", "wav", "mat", "npz", "tdms", "uff")


_SUFFIXES = {
    ".csv": "csv",
    ".tsv": "csv",
    ".txt": "csv",
    ".dat": "csv",
    ".parquet": "parquet",
    ".pq": "parquet",
    ".wav": "wav",
    ".mat": "mat",
    ".npz": "npz",
    ".tdms": "tdms",
    ".uff": "uff",
    ".unv": "uff",
}


_AMBIGUOUS_SUFFIXES = {".txt", ".dat"}  # often binary files in disguise: trust magic bytes


_FORMAT_ALIASES = {"tsv": "csv", "txt": "csv", "dat": "csv", "pq": "parquet", "unv": "uff"}


def read_recording(
    path: str | os.PathLike,
    *,
    format: str = "auto",
    fs: float | None = None,
    units: str | None = None,
    channel_map: Mapping[str, str] | None = None,
    channels: Iterable[str] | None = None,
    row: int | None = None,
    max_bytes: int | None = None,
    max_samples: int | None = None,
) -> Recording:
    """Read a vibration recording from a file of any supported format.

    Parameters
    ----------
    path : str or path-like
        The file; ``.gz`` (or gzip content) is decompressed transparently.
    format : str
        ``"auto"`` (from the suffix, then magic bytes) or one of :data:`FORMATS`.
    fs : float, optional
        Sampling rate [Hz] for files without a time base. If the file has one and they
        differ by more than 0.1 %, that is an error.
    units : {"m/s2", "g", "mm/s2"}, optional
        Unit of the samples in the file, overriding the file's labels; default: the
        file's labels, else m/s^2.
    channel_map : mapping of str to str, optional
        Measurement channel -> file column, e.g. ``{"P1_x": "ch 0"}``. Columns already
        named ``P<k>_<axis>`` map to themselves.
    channels : iterable of str, optional
        Channel names (after mapping) to return, in this order; default all.
    row : int, optional
        For Parquet datasets with one recording per row (list columns): the row to read
        (default 0, with a warning when the file holds several).
    max_bytes : int, optional
        Refuse a file bigger than this [B] once decompressed (default :data:`MAX_BYTES`);
        a gzip stream expanding more than :data:`MAX_GZIP_RATIO` times is refused too.
    max_samples : int, optional
        Refuse a recording of more samples, all channels together (default
        :data:`MAX_SAMPLES`); checked before the samples are converted where the format
        says how many it holds. Text tables are parsed as a stream, never held whole.

    Returns
    -------
    Recording

    Raises
    ------
    RecordingError
        For every problem with the file or the options, message ``"<path>: <problem>"``.
    """
    path = Path(path)
    token = _LIMIT_SAMPLES.set(_limit(max_samples, MAX_SAMPLES, "max_samples"))
    try:
        src = _open_source(path, _limit(max_bytes, MAX_BYTES, "max_bytes"))
        fmt = _choose_format(path, src.head, src.inner, format)
        try:
            return _read_source(
                src, fmt, row=row, fs=fs, units=units, channel_map=channel_map, channels=channels
            )
        except _Failed as exc:
            raise RecordingError(path, text_of(exc)) from None
    finally:
        _LIMIT_SAMPLES.reset(token)


def _read_source(src: _Source, fmt: str, *, row: int | None, **assemble: Any) -> Recording:
    """Parse ``src`` as ``fmt`` and assemble the Recording (``_Failed`` on a problem).

    Binary formats are read whole (within the caps) and their bytes are released as soon
    as the format's reader has parsed them; text tables are parsed as a stream.
    """
    with _parsing(fmt):
        if fmt == "csv":
            raw = _read_csv_stream(src)
        elif fmt == "parquet":
            box = [src.read_all()]
            raw = _read_parquet(box.pop(), row=row)
        else:
            box = [src.read_all()]
            raw = _READERS[fmt](box.pop())
    return _assemble(src.path, fmt, raw, **assemble)


@contextlib.contextmanager
def _parsing(fmt: str) -> Iterator[None]:
    """A format library's own error on a damaged file becomes ``_Failed`` saying so.

    ``_Failed`` (our own diagnosis) and ``MemoryError`` (reported as such by the callers)
    pass through unchanged.
    """
    try:
        yield
    except (_Failed, MemoryError):
        raise
    except Exception as exc:
        raise _Failed(
            f"cannot read as {fmt}, the file is corrupt or truncated ({type(exc).__name__}: {exc})"
        ) from exc


def read_recordings(
    path: str | os.PathLike,
    *,
    format: str = "auto",
    fs: float | None = None,
    units: str | None = None,
    channel_map: Mapping[str, str] | None = None,
    channels: Iterable[str] | None = None,
    max_bytes: int | None = None,
    max_samples: int | None = None,
) -> Iterator[Recording]:
    """Every recording of a file, read once: one per row of a dataset shard, else one.

    A Parquet file in the generator's layout (list columns: one recording per row, as
    ``pipelines.generate`` writes) gives one :class:`Recording` per row, in file order,
    each with the row's scalar columns in ``metadata`` (``recording_id``, ``omega``
    [rad/s], ...); any other file gives what :func:`read_recording` returns. Parameters
    as :func:`read_recording` (``max_samples`` applies to each recording).

    Yields
    ------
    Recording

    Raises
    ------
    RecordingError
        When the file cannot be read (before the first recording is yielded), or a row
        cannot (when that row is reached).
    """
    path = Path(path)
    limit = _limit(max_samples, MAX_SAMPLES, "max_samples")
    src = _open_source(path, _limit(max_bytes, MAX_BYTES, "max_bytes"))
    fmt = _choose_format(path, src.head, src.inner, format)
    if fmt != "parquet":
        token = _LIMIT_SAMPLES.set(limit)
        try:
            rec = _read_source(
                src, fmt, row=None, fs=fs, units=units, channel_map=channel_map, channels=channels
            )
        except _Failed as exc:
            raise RecordingError(path, text_of(exc)) from None
        finally:
            _LIMIT_SAMPLES.reset(token)
        yield rec
        return
    try:
        with _parsing(fmt):
            box = [src.read_all()]
            table, meta, listy = _parquet_table(box.pop())
    except _Failed as exc:
        raise RecordingError(path, text_of(exc)) from None
    rows = table.num_rows if listy else 1
    # every row needs the channels: a one-shot iterable would be used up by the first
    wanted = None if channels is None else list(channels)
    for r in range(rows):
        token = _LIMIT_SAMPLES.set(limit)
        try:
            raw = _parquet_row(table, meta, listy, r) if listy else _parquet_columns(table, meta)
            rec = _assemble(
                path, fmt, raw, fs=fs, units=units, channel_map=channel_map, channels=wanted
            )
        except _Failed as exc:
            raise RecordingError(
                path, prefixed(f"row {r}: ", exc) if listy else text_of(exc)
            ) from None
        finally:
            _LIMIT_SAMPLES.reset(token)
        yield rec


def write_recording(
    path: str | os.PathLike,
    recording: Recording | Mapping[str, Any],
    fs: float | None = None,
    *,
    format: str = "auto",
) -> Path:
    """Write channels [m/s^2] to ``path`` atomically, gzip-compressed if it ends in ``.gz``.

    Parameters
    ----------
    path : str or path-like
        Output file; its suffix (before ``.gz``) picks the format with ``format="auto"``.
    recording : Recording or mapping of str to array_like
        The channels [m/s^2]. A Recording's tachometer is written as a channel ``tacho``.
    fs : float, optional
        Sampling rate [Hz]; required for a mapping, must match a Recording's.
    format : str
        ``"auto"`` or one of :data:`FORMATS`.

    Returns
    -------
    Path
        ``path``.

    Notes
    -----
    Stored precision: float64 everywhere except WAV (float32) and UFF (ASCII, 12
    significant digits; the increment 1/fs has 6). CSV and Parquet hold a ``time``
    column [s]; MAT and NPZ a scalar ``fs`` and a ``units`` string; WAV the channel
    names in a LIST/INFO chunk; TDMS ``wf_increment``/``unit_string`` properties. The
    time of the first sample (a Recording's ``time_offset`` [s]) is kept by every format:
    the time column (CSV, Parquet), a scalar ``time_offset`` (MAT, NPZ), the LIST/INFO
    comment (WAV), ``wf_start_offset`` (TDMS) and the abscissa minimum (UFF).
    """
    path = Path(path)
    if isinstance(recording, Recording):
        if fs is not None and not np.isclose(fs, recording.fs, rtol=1e-9, atol=0.0):
            raise RecordingError(path, f"fs={fs} Hz differs from the recording's {recording.fs} Hz")
        fs, offset = recording.fs, recording.time_offset
        chans = dict(recording.channels)
        if recording.tachometer is not None and "tacho" not in chans:
            chans["tacho"] = recording.tachometer
    else:
        chans, offset = dict(recording), 0.0
    try:
        fs = check_fs(fs)
    except ValueError as exc:
        raise RecordingError(path, text_of(exc)) from None
    chans = _check_channels_for_writing(path, chans)
    fmt = _FORMAT_ALIASES.get(format.lower(), format.lower())
    inner = path.with_suffix("") if path.suffix.lower() == ".gz" else path
    if fmt == "auto":
        fmt = _SUFFIXES.get(inner.suffix.lower(), "")
    if fmt not in _WRITERS:
        raise RecordingError(
            path,
            f"unknown format {format!r} for writing (suffix "
            f"{inner.suffix!r}); choose from {', '.join(FORMATS)}",
        )
    try:
        payload = _WRITERS[fmt](chans, float(fs), float(offset))
    except _Failed as exc:
        raise RecordingError(path, text_of(exc)) from None
    if path.suffix.lower() == ".gz":
        payload = gzip.compress(payload, compresslevel=6, mtime=0)
    atomic_write_bytes(path, payload)
    return path


def _choose_format(path: Path, data: bytes, inner: Path, format: str) -> str:
    fmt = _FORMAT_ALIASES.get(format.lower(), format.lower())
    if fmt != "auto":
        if fmt not in FORMATS:
            raise RecordingError(
                path, f"unknown format {format!r}; choose from auto, {', '.join(FORMATS)}"
            )
        return fmt
    suffix = inner.suffix.lower()
    by_suffix = _SUFFIXES.get(suffix)
    if by_suffix is not None and suffix not in _AMBIGUOUS_SUFFIXES:
        return by_suffix
    by_magic = _magic_format(data)
    if by_magic is not None:
        return by_magic
    if by_suffix is not None:  # .txt/.dat with binary content: the text reader says why
        return by_suffix
    raise RecordingError(
        path,
        f"unknown format: neither the suffix {suffix or '(none)'!r} nor "
        f"the content identifies one of {', '.join(FORMATS)}",
    )


#: The binary formats' readers (Parquet's also takes ``row=``: called by name).
_READERS: dict[str, Callable[[bytes], _Raw]] = {
    "parquet": _read_parquet,
    "wav": _read_wav,
    "mat": _read_mat,
    "npz": _read_npz,
    "tdms": _read_tdms,
    "uff": _read_uff,
}


_NAME_OK = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")


#: Names the writers use for the time base and the file's own scalars.
_RESERVED_NAMES = ("time", "fs", "units", "time_offset")


def _check_channels_for_writing(path: Path, chans: Mapping[str, Any]) -> dict[str, np.ndarray]:
    if not chans:
        raise RecordingError(path, "no channels to write")
    out = {}
    for name, values in chans.items():
        if not _NAME_OK.match(str(name)) or str(name).lower() in _RESERVED_NAMES:
            raise RecordingError(
                path,
                f"channel name {name!r} cannot be written: use letters, "
                "digits and '_', starting with a letter (not "
                f"{'/'.join(_RESERVED_NAMES)})",
            )
        arr = np.asarray(values, dtype=np.float64)
        if arr.ndim != 1 or arr.size < 2 or not np.all(np.isfinite(arr)):
            raise RecordingError(
                path, f"channel {name!r} must be a finite 1-D array of at least 2 samples"
            )
        out[str(name)] = arr
    if len({v.size for v in out.values()}) != 1:
        raise RecordingError(path, "channels have different lengths")
    return out


_WRITERS = {
    "csv": _write_csv,
    "parquet": _write_parquet,
    "wav": _write_wav,
    "mat": _write_mat,
    "npz": _write_npz,
    "tdms": _write_tdms,
    "uff": _write_uff,
}
