"""Read and write vibration recordings: CSV/TSV, Parquet, WAV, MATLAB, NumPy, TDMS and UFF 58.

This is the edge where real measurements enter the toolkit. Every reader returns a
:class:`Recording`: float64 acceleration [m/s^2] per channel, an explicit sampling rate
[Hz], an optional tachometer signal and the warnings raised on the way. Every problem
with a file is a :class:`RecordingError` (a ``ValueError``) whose one-line message
starts with the file path; no library traceback escapes.

Conventions
-----------
- Any file may be gzip-compressed (suffix ``.gz`` or gzip magic bytes); it is
  decompressed as a stream. Memory is bounded: a file above :data:`MAX_BYTES`
  (decompressed), a gzip stream expanding more than :data:`MAX_GZIP_RATIO` times and a
  recording of more than :data:`MAX_SAMPLES` samples are refused (``max_bytes=``,
  ``max_samples=``); text tables are parsed in chunks, never held whole as text.
- Column names are *cleaned* by removing all whitespace: the centrifugal-pump files'
  ``Time``, ``ch 0`` ... ``ch 4`` become ``Time``, ``ch0`` ... ``ch4``. Names given in
  ``channel_map`` are cleaned the same way, so ``"ch 0"`` and ``"ch0"`` both work.
  Unnamed columns are ``ch0``, ``ch1``, ...
- Text tables: delimiter sniffed (tab, ``;``, ``,``, whitespace; with ``;`` or tab a
  decimal comma is accepted); lines starting with ``%`` or ``#`` are comments; the
  header, optional, is the last line (comment or not) before the first numeric row.
- MAT/NPZ: arrays with one non-singleton dimension ((N,), (N, 1), MATLAB's (1, N)) are
  channels; CWRU names ``X097_DE_time`` become ``DE``; a scalar ``fs``/``Fs``/
  ``sample_rate``/``SampleRate`` gives the rate, ``X097RPM`` goes to ``metadata["rpm"]``.
- A column named like ``time``, ``t``, ``Time [s]``, ``time_ms`` is the time base.
  A column named like ``tacho*``, ``tach``, ``keyphasor``, ``rpm-pulse`` or
  ``once-per-rev`` is the tachometer: returned apart and never unit-converted.
- Sampling rate: from the time column or the file's metadata (WAV header, TDMS
  ``wf_increment``, UFF abscissa increment, a scalar ``fs`` in MAT/NPZ, Parquet
  metadata); otherwise from ``fs=``. A rate derived from a rounded time base (text
  time columns, UFF's 6-digit increment) is snapped to the nearest integer [Hz] when
  within 10 ppm of it.
- Units: ``units=`` applies to every channel and wins over the file's own unit labels
  (a warning says so when they differ); without it, the file's labels are used where it
  has them (TDMS ``unit_string``, UFF ordinate label, the writer's comment/metadata) and
  m/s^2 is assumed elsewhere. A channel labelled with a unit that is not an
  acceleration (e.g. ``Pa``) is dropped with a warning.
- WAV has no channel names: this module's writer stores them, with the unit, in a RIFF
  ``LIST/INFO`` ``ICMT`` chunk (``pumpwear channels=P1_x,P2_x; units=m/s^2``) that the
  reader understands; other WAV files give channels ``ch0``, ``ch1``, ... (map them with
  ``channel_map``). Integer PCM is scaled to full scale [-1, 1) with a warning, since the
  physical scale of the counts is unknown.
"""

from __future__ import annotations

import contextlib
import contextvars
import dataclasses
import gzip
import io
import json
import logging
import os
import re
import struct
import tempfile
import warnings
import zlib
from collections.abc import Iterable, Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from simulate.schema import STANDARD_GRAVITY, is_channel_name
from simulate.support import atomic_write_bytes

__all__ = [
    "FORMATS",
    "Recording",
    "RecordingError",
    "read_recording",
    "read_recordings",
    "shaft_hz_from_tachometer",
    "write_recording",
]

#: Formats understood by :func:`read_recording` and :func:`write_recording`.
FORMATS: tuple[str, ...] = ("csv", "parquet", "wav", "mat", "npz", "tdms", "uff")

#: Default cap on a file's (decompressed) size [B]: bigger files are refused before they
#: are read (``max_bytes=`` of the readers, ``--max-bytes`` of ``pipelines.score``).
MAX_BYTES: int = 4 << 30
#: Default cap on the samples of a recording, all channels together (``max_samples=``,
#: ``--max-samples``): 100 million samples are 800 MB as float64.
MAX_SAMPLES: int = 100_000_000
#: A gzip stream that expands more than this is refused (real recordings compress a few
#: times at most; a "gzip bomb" of zeros expands a thousand times).
MAX_GZIP_RATIO: float = 200.0
_LIMIT_SAMPLES: contextvars.ContextVar[int] = contextvars.ContextVar(
    "max_samples", default=MAX_SAMPLES
)

#: Acceleration units accepted by ``units=`` and their factor to [m/s^2].
ACCELERATION_UNITS: dict[str, float] = {"m/s2": 1.0, "g": STANDARD_GRAVITY, "mm/s2": 1e-3}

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
_UNIT_ALIASES = {
    "m/s2": "m/s2",
    "ms-2": "m/s2",
    "m/s/s": "m/s2",
    "g": "g",
    "gn": "g",
    "mm/s2": "mm/s2",
    "mms-2": "mm/s2",
    "mm/s/s": "mm/s2",
}
_NOT_ACCELERATION = {
    "pa",
    "kpa",
    "bar",
    "v",
    "mv",
    "m/s",
    "mm/s",
    "in/s",
    "m",
    "mm",
    "um",
    "µm",
    "n",
    "a",
    "c",
    "°c",
    "k",
    "rpm",
    "hz",
    "db",
}
_NO_UNIT = {"", "none", "-", "1", "eu", "?"}
_FS_NAMES = {"fs", "sample_rate", "samplerate", "sampling_rate", "samplingrate", "sr"}
_TIME_RE = re.compile(r"^(?:time|t|zeit)(?:[\[(_]?(?P<unit>s|sec|ms|us|µs|μs)[\])]?)?$", re.I)
_TIME_SCALE = {None: 1.0, "s": 1.0, "sec": 1.0, "ms": 1e-3, "us": 1e-6, "µs": 1e-6, "μs": 1e-6}
_TACHO_RE = re.compile(
    r"^(?:tach(?:o.*)?|key[-_]?phasor.*|rpm[-_]?pulses?|"
    r"once[-_]?per[-_]?rev(?:olution)?|1/?rev)$",
    re.I,
)
_CWRU_RE = re.compile(r"^X\d+_(?P<loc>DE|FE|BA)_time$")
# comment lines such as "# pumpwear recording, units m/s^2" or "% fs = 6400"
_UNITS_COMMENT_RE = re.compile(r"\bunits?\s*[:=]?\s*(m/s\^?2|m/s²|mm/s\^?2|mm/s²|g)(?![\w/])", re.I)
_FS_COMMENT_RE = re.compile(r"\b(?:fs|sampl\w*\s*rate)\s*[:=]\s*([0-9.eE+-]+)", re.I)
_HDF5_MAGIC = b"\x89HDF\r\n\x1a\n"
_FS_SNAP_REL = 1e-5  # UFF keeps 6 significant digits of the increment; text ~1e-10


class RecordingError(ValueError):
    """A recording file that cannot be read: ``str(err) == f"{path}: {problem}"``.

    Attributes
    ----------
    path : str
        The file.
    problem : str
        One line saying what is wrong.
    """

    def __init__(self, path: str | os.PathLike, problem: str) -> None:
        self.path = str(path)
        self.problem = " ".join(str(problem).split())  # one line
        super().__init__(f"{self.path}: {self.problem}")


@dataclasses.dataclass(frozen=True, eq=False)
class Recording:
    """A multichannel vibration recording, in SI units.

    Parameters
    ----------
    channels : dict of str to ndarray
        Acceleration [m/s^2] per channel, 1-D float64 arrays of one length (stored
        read-only: copies, except arrays that are already read-only contiguous float64,
        which nobody can change and which are kept as they are). Keys are
        ``P<k>_<axis>`` where mapped, else the cleaned file names.
    fs : float
        Sampling rate [Hz].
    source : str
        The file it was read from (or a description).
    format : str
        One of :data:`FORMATS`.
    tachometer : ndarray or None
        Tachometer / once-per-revolution signal in the file's own units, or None.
    time_offset : float
        Time of the first sample [s] (0 where the file has no time base).
    units : str
        The unit the samples had in the file (``"m/s2"``, ``"g"``, ``"mm/s2"``; sorted and
        comma-joined if the file's channels differ, e.g. ``"g,m/s2"``).
    warnings : tuple of str
        Things the reader noticed but tolerated.
    metadata : dict
        Scalars found in the file (e.g. ``rpm`` in CWRU MAT files, ``omega`` [rad/s] of a
        dataset row).
    """

    channels: dict[str, np.ndarray]
    fs: float
    source: str = "<memory>"
    format: str = "memory"
    tachometer: np.ndarray | None = None
    time_offset: float = 0.0
    units: str = "m/s2"
    warnings: tuple[str, ...] = ()
    metadata: dict[str, Any] = dataclasses.field(default_factory=dict)

    def __post_init__(self) -> None:
        if not self.channels:
            raise RecordingError(self.source, "no channels")
        chans = {str(k): _frozen(v) for k, v in self.channels.items()}
        lengths = {v.shape for v in chans.values()}
        if len(lengths) != 1 or next(iter(lengths)) == () or len(next(iter(lengths))) != 1:
            raise RecordingError(self.source, "channels must be 1-D arrays of one length")
        n = next(iter(chans.values())).size
        if n < 2:
            raise RecordingError(self.source, f"{n} sample(s); a recording needs at least 2")
        if not (np.isfinite(self.fs) and self.fs > 0):
            raise RecordingError(self.source, f"sampling rate must be > 0 Hz, got {self.fs}")
        object.__setattr__(self, "channels", chans)
        object.__setattr__(self, "fs", float(self.fs))
        if self.tachometer is not None:
            tacho = _frozen(self.tachometer)
            if tacho.shape != (n,):
                raise RecordingError(self.source, "tachometer length differs from the channels")
            object.__setattr__(self, "tachometer", tacho)
        object.__setattr__(self, "warnings", tuple(self.warnings))

    @property
    def n_samples(self) -> int:
        """Samples per channel."""
        return int(next(iter(self.channels.values())).size)

    @property
    def duration(self) -> float:
        """Length of the recording [s] (``n_samples / fs``)."""
        return self.n_samples / self.fs

    @property
    def names(self) -> tuple[str, ...]:
        """Channel names, in file order."""
        return tuple(self.channels)

    def select(self, names: Iterable[str]) -> Recording:
        """This recording restricted to ``names``, in that order (RecordingError if absent)."""
        names = list(names)
        missing = [n for n in names if n not in self.channels]
        if missing:
            raise RecordingError(
                self.source,
                f"channel(s) {', '.join(map(repr, missing))} not in "
                f"the recording; available: {', '.join(self.channels)}",
            )
        return dataclasses.replace(self, channels={n: self.channels[n] for n in names})

    def as_array(self, names: Iterable[str] | None = None) -> np.ndarray:
        """Channels stacked as an ``(n_channels, n_samples)`` array [m/s^2]."""
        rec = self if names is None else self.select(names)
        return np.stack(list(rec.channels.values()))


def _frozen(values: Any) -> np.ndarray:
    """``values`` as a read-only float64 array: a copy, so the caller's array stays writable.

    An array that is already read-only, float64 and contiguous is kept as it is (nobody
    can write it): the readers hand their own arrays over without a second copy.
    """
    if (
        isinstance(values, np.ndarray)
        and values.dtype == np.float64
        and values.ndim == 1
        and values.flags.c_contiguous
        and not values.flags.writeable
    ):
        return values
    arr = np.array(values, dtype=np.float64)
    arr.setflags(write=False)
    return arr


@dataclasses.dataclass
class _Raw:
    """What a format reader found, before time base, units and mapping are applied."""

    columns: dict[str, np.ndarray]
    fs: float | None = None
    time_offset: float = 0.0
    units: str | None = None
    column_units: dict[str, str] = dataclasses.field(default_factory=dict)
    warnings: list[str] = dataclasses.field(default_factory=list)
    metadata: dict[str, Any] = dataclasses.field(default_factory=dict)


class _Failed(Exception):  # noqa: N818 (a private signal inside the readers)
    """Raised inside readers with a problem text; turned into RecordingError with the path."""


# --------------------------------------------------------------------------------------
# public entry points
# --------------------------------------------------------------------------------------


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
            raise RecordingError(path, str(exc)) from None
    finally:
        _LIMIT_SAMPLES.reset(token)


def _limit(value: int | None, default: int, name: str) -> int:
    if value is None:
        return int(default)
    if isinstance(value, bool) or int(value) != value or value < 1:
        raise ValueError(f"{name} must be a positive integer, got {value!r}")
    return int(value)


def _read_source(src: _Source, fmt: str, *, row: int | None, **assemble: Any) -> Recording:
    """Parse ``src`` as ``fmt`` and assemble the Recording (``_Failed`` on a problem).

    Binary formats are read whole (within the caps) and their bytes are released as soon
    as the format's reader has parsed them; text tables are parsed as a stream.
    """
    try:
        if fmt == "csv":
            raw = _read_csv_stream(src)
        else:
            box = [src.read_all()]
            reader = _READERS[fmt]
            raw = reader(box.pop(), row=row) if fmt == "parquet" else reader(box.pop())
    except (_Failed, MemoryError):
        raise
    except Exception as exc:  # a library's own error on a damaged file
        raise _Failed(
            f"cannot read as {fmt}, the file is corrupt or truncated ({type(exc).__name__}: {exc})"
        ) from exc
    return _assemble(src.path, fmt, raw, **assemble)


def _check_samples(n: int, what: str = "the recording") -> None:
    """``_Failed`` when ``n`` samples exceed the ``max_samples`` of this read."""
    limit = _LIMIT_SAMPLES.get()
    if n > limit:
        raise _Failed(
            f"{what} holds {n:,} samples, more than the limit {limit:,} "
            "(max_samples=, --max-samples): refusing to read it"
        )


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
    kw = {"fs": fs, "units": units, "channel_map": channel_map, "channels": channels}
    if fmt != "parquet":
        token = _LIMIT_SAMPLES.set(limit)
        try:
            rec = _read_source(src, fmt, row=None, **kw)
        except _Failed as exc:
            raise RecordingError(path, str(exc)) from None
        finally:
            _LIMIT_SAMPLES.reset(token)
        yield rec
        return
    try:
        try:
            box = [src.read_all()]
            table, meta, listy = _parquet_table(box.pop())
        except _Failed:
            raise
        except Exception as exc:  # pyarrow's own error on a damaged file
            raise _Failed(
                f"cannot read as parquet, the file is corrupt or truncated "
                f"({type(exc).__name__}: {exc})"
            ) from exc
    except _Failed as exc:
        raise RecordingError(path, str(exc)) from None
    rows = table.num_rows if listy else 1
    for r in range(rows):
        token = _LIMIT_SAMPLES.set(limit)
        try:
            raw = _parquet_row(table, meta, listy, r) if listy else _parquet_columns(table, meta)
            rec = _assemble(path, fmt, raw, **kw)
        except _Failed as exc:
            raise RecordingError(path, f"row {r}: {exc}" if listy else str(exc)) from None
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
    if fs is None or not (np.isfinite(fs) and fs > 0):
        raise RecordingError(path, f"a sampling rate fs > 0 [Hz] is needed, got {fs}")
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
        raise RecordingError(path, str(exc)) from None
    if path.suffix.lower() == ".gz":
        payload = gzip.compress(payload, compresslevel=6, mtime=0)
    atomic_write_bytes(path, payload)
    return path


def shaft_hz_from_tachometer(signal: Any, fs: float, pulses_per_rev: int = 1) -> float:
    """Shaft frequency [Hz] from a tachometer (pulse or once-per-revolution) signal.

    Rising crossings of the 70 % level (between min and max) that follow a dip below
    the 30 % level are the pulses (the hysteresis ignores noise); their times are
    interpolated between samples, and the mean period is the least-squares slope of the
    pulse times against the pulse count.

    Parameters
    ----------
    signal : array_like
        Tachometer samples, any unit.
    fs : float
        Sampling rate [Hz].
    pulses_per_rev : int
        Pulses per shaft revolution.

    Returns
    -------
    float
        Shaft rotation frequency [Hz].

    Raises
    ------
    ValueError
        Fewer than 3 pulses, a constant or non-finite signal, or bad ``fs``.
    """
    x = np.asarray(signal, dtype=np.float64).ravel()
    if not (np.isfinite(fs) and fs > 0):
        raise ValueError(f"fs must be > 0 Hz, got {fs}")
    if int(pulses_per_rev) != pulses_per_rev or pulses_per_rev < 1:
        raise ValueError(f"pulses_per_rev must be a positive integer, got {pulses_per_rev}")
    if x.size < 3 or not np.all(np.isfinite(x)):
        raise ValueError("tachometer signal must have at least 3 finite samples")
    lo, hi = float(x.min()), float(x.max())
    if not hi - lo > 1e-12 * max(abs(hi), abs(lo), 1e-300):
        raise ValueError("tachometer signal is constant: no pulses")
    upper, lower = lo + 0.7 * (hi - lo), lo + 0.3 * (hi - lo)
    state = np.where(x >= upper, 1.0, np.where(x <= lower, 0.0, np.nan))
    last = np.maximum.accumulate(np.where(~np.isnan(state), np.arange(x.size), -1))
    filled = np.where(last >= 0, state[np.maximum(last, 0)], np.nan)  # hysteresis state
    rise = np.flatnonzero((filled[1:] == 1.0) & (filled[:-1] == 0.0)) + 1
    # the sample that first reached `upper` after the rise, and sub-sample interpolation
    times = rise - 1 + (upper - x[rise - 1]) / (x[rise] - x[rise - 1])
    if times.size < 3:
        raise ValueError(f"only {times.size} tachometer pulse(s) found; at least 3 are needed")
    # least-squares slope of pulse time against pulse number: the mean period [s], less
    # sensitive to the jitter of single crossings than the first-to-last span
    period = np.polyfit(np.arange(times.size), times, 1)[0] / fs
    return float(1.0 / (period * pulses_per_rev))


# --------------------------------------------------------------------------------------
# bytes, gzip and format detection
# --------------------------------------------------------------------------------------


class _Capped(io.RawIOBase):
    """A read-only stream of a file's (decompressed) bytes that stops past the limits.

    More than ``max_bytes`` decompressed bytes, or (for gzip) an expansion beyond
    :data:`MAX_GZIP_RATIO` once past :data:`_RATIO_FREE` bytes, raise ``_Failed``.
    """

    def __init__(self, path: Path, gz: bool, size: int, max_bytes: int) -> None:
        super().__init__()
        self._raw = path.open("rb")
        self._stream: Any = gzip.GzipFile(fileobj=self._raw, mode="rb") if gz else self._raw
        self._gz, self._size, self._max, self._read = gz, size, int(max_bytes), 0

    def readable(self) -> bool:
        return True

    def readinto(self, buffer: Any) -> int:
        try:
            n = self._stream.readinto(buffer)
        except EOFError:
            raise _Failed("truncated gzip stream (the compressed file is cut short)") from None
        except (OSError, zlib.error) as exc:
            raise _Failed(f"corrupt gzip data ({exc})") from None
        self._read += n
        if self._read > self._max:
            what = "decompresses to" if self._gz else "holds"
            raise _Failed(
                f"{what} more than {self._max:,} bytes, the limit (max_bytes=, "
                "--max-bytes): refusing to read it"
            )
        if self._gz and self._read > max(_RATIO_FREE, MAX_GZIP_RATIO * self._size):
            raise _Failed(
                f"gzip data expands more than {MAX_GZIP_RATIO:g} times (a gzip bomb?): "
                "refusing to read it"
            )
        return n

    def close(self) -> None:
        if not self.closed:
            self._stream.close()
            self._raw.close()
        super().close()


@dataclasses.dataclass
class _Source:
    """A recording file: its name without ``.gz``, its first bytes and capped streams."""

    path: Path
    inner: Path
    gz: bool
    size: int
    max_bytes: int
    head: bytes = b""

    def stream(self) -> io.BufferedReader:
        """The (decompressed) content from its start, capped (``_Failed`` past the limits)."""
        return io.BufferedReader(
            _Capped(self.path, self.gz, self.size, self.max_bytes), buffer_size=1 << 20
        )

    def read_all(self) -> bytes:
        """The whole (decompressed) content, capped."""
        with self.stream() as fh:
            return fh.read()


#: Bytes of a file read to identify its format and sniff a text table.
_HEAD_BYTES = 1 << 20
#: Decompressed bytes below which the gzip ratio is not checked [B].
_RATIO_FREE = 64 << 20


def _open_source(path: Path, max_bytes: int) -> _Source:
    """The file as a ``_Source`` (RecordingError if missing, empty or not what it says)."""
    try:
        size = path.stat().st_size
        if path.is_dir():
            raise IsADirectoryError(path)
        with path.open("rb") as fh:
            magic = fh.read(2)
    except FileNotFoundError:
        raise RecordingError(path, "no such file") from None
    except IsADirectoryError:
        raise RecordingError(path, "is a directory, not a recording file") from None
    except PermissionError:
        raise RecordingError(path, "permission denied") from None
    except OSError as exc:
        raise RecordingError(path, f"cannot read the file ({exc.strerror or exc})") from None
    if size == 0:
        raise RecordingError(path, "empty file")
    gz_suffix = path.suffix.lower() == ".gz"
    inner = path.with_suffix("") if gz_suffix else path
    gz = magic == b"\x1f\x8b"
    if gz_suffix and not gz:
        raise RecordingError(path, "named .gz but not gzip-compressed data")
    if not gz and size > max_bytes:
        raise RecordingError(
            path,
            f"holds {size:,} bytes, more than the limit {max_bytes:,} "
            "(max_bytes=, --max-bytes): refusing to read it",
        )
    src = _Source(path, inner, gz, size, int(max_bytes))
    try:
        with src.stream() as fh:
            src.head = fh.read(_HEAD_BYTES)
    except _Failed as exc:
        raise RecordingError(path, str(exc)) from None
    if not src.head:
        raise RecordingError(path, "empty file (after gzip decompression)")
    return src


def _magic_format(data: bytes) -> str | None:
    head = data[:16]
    if head[:4] in (b"RIFF", b"RF64") and data[8:12] == b"WAVE":
        return "wav"
    if head[:4] == b"PAR1":
        return "parquet"
    if head[:4] in (b"PK\x03\x04", b"PK\x05\x06"):
        return "npz"
    if head[:6] == b"MATLAB" or head[:8] == _HDF5_MAGIC or data[512:520] == _HDF5_MAGIC:
        return "mat"
    if head[:4] in (b"TDSm", b"TDSh"):
        return "tdms"
    if head[:2] in (b"\xff\xfe", b"\xfe\xff"):  # UTF-16 text, as some Windows tools write
        return "csv"
    if _is_text(data):
        first = next((ln.strip() for ln in data[:4096].splitlines() if ln.strip()), b"")
        return "uff" if first == b"-1" else "csv"
    return None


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


def _is_text(data: bytes) -> bool:
    sample = data[:65536]
    if b"\x00" in sample:
        return False
    control = sum(sample.count(bytes([c])) for c in range(32) if c not in (9, 10, 12, 13))
    if control > 0.001 * len(sample):
        return False
    try:
        sample.decode("utf-8")
        return True
    except UnicodeDecodeError as exc:  # a cut multi-byte character at the end is fine
        return exc.start >= len(sample) - 3


# --------------------------------------------------------------------------------------
# common assembly: time base, sampling rate, tachometer, units, mapping
# --------------------------------------------------------------------------------------


def _assemble(
    path: Path,
    fmt: str,
    raw: _Raw,
    *,
    fs: float | None,
    units: str | None,
    channel_map: Mapping[str, str] | None,
    channels: Iterable[str] | None,
) -> Recording:
    cols = dict(raw.columns)
    warn = list(raw.warnings)
    if not cols:
        raise _Failed("no numeric channels in the file")
    lengths = {k: int(v.size) for k, v in cols.items()}
    if len(set(lengths.values())) > 1:
        listing = ", ".join(f"{k} {n}" for k, n in lengths.items())
        raise _Failed(f"channels have different lengths ({listing} samples)")
    n = next(iter(lengths.values()))
    if n < 2:
        raise _Failed(
            f"{'no samples' if n == 0 else 'a single sample'}; a recording needs at least 2"
        )
    for name, v in cols.items():
        bad = np.flatnonzero(~np.isfinite(v))
        if bad.size:
            what = "a NaN" if np.isnan(v[bad[0]]) else "an infinite"
            raise _Failed(
                f"column {name!r} has {what} sample at index {bad[0]} "
                f"({bad.size} bad samples in all)"
            )

    file_fs, offset = raw.fs, raw.time_offset
    if file_fs is not None and not (np.isfinite(file_fs) and file_fs > 0):
        raise _Failed(f"the file's sampling rate is {file_fs} Hz")
    time_name = next((k for k in cols if _TIME_RE.match(k)), None)
    if time_name is not None:
        scale = _TIME_SCALE[(_TIME_RE.match(time_name).group("unit") or "s").lower()]
        t = cols.pop(time_name)
        t = t * scale if scale != 1.0 else t
        fs_t = _fs_from_time(time_name, t)
        if file_fs is not None and abs(fs_t - file_fs) > 1e-3 * file_fs:
            raise _Failed(
                f"the time column {time_name!r} gives {fs_t:.6g} Hz but the file's "
                f"metadata says {file_fs:.6g} Hz"
            )
        file_fs, offset = (file_fs or fs_t), float(t[0])
        del t
        if not cols:
            raise _Failed(f"only a time column ({time_name!r}), no channels")
    _check_samples(n * len(cols))
    if fs is not None:
        if not (np.isfinite(fs) and fs > 0):
            raise _Failed(f"fs must be > 0 Hz, got {fs}")
        if file_fs is not None and abs(fs - file_fs) > 1e-3 * file_fs:
            raise _Failed(f"--fs {fs:g} Hz disagrees with the file's time base, {file_fs:.6g} Hz")
    if file_fs is None and fs is None:
        raise _Failed("no time base in the file and no --fs given")
    rate = float(file_fs if file_fs is not None else fs)

    resolved = _resolve_map(cols, channel_map, time_name)
    mapped_sources = set(resolved.values())
    tachos = [k for k in cols if _TACHO_RE.match(k) and k not in mapped_sources]
    tachometer = cols.pop(tachos[0]) if tachos else None
    for extra in tachos[1:]:
        cols.pop(extra)
        warn.append(f"several tachometer columns; used {tachos[0]!r}, ignored {extra!r}")

    explicit = _canonical_unit(units) if units is not None else None
    if units is not None and explicit is None:
        raise _Failed(f"unknown unit {units!r}; use one of {', '.join(ACCELERATION_UNITS)}")
    used_units = set()
    for name in list(cols):
        label = raw.column_units.get(name, raw.units)
        declared = _canonical_unit(label) if label is not None else None
        if explicit is not None:
            if label is not None and label.strip().lower() not in _NO_UNIT and declared != explicit:
                warn.append(
                    f"column {name!r} is labelled {label!r} in the file; "
                    f"read as {explicit} as requested"
                )
            unit = explicit
        elif label is None or label.strip().lower() in _NO_UNIT:
            unit = "m/s2"
        elif declared is not None:
            unit = declared
        elif _unit_key(label) in _NOT_ACCELERATION:
            if name in mapped_sources:
                raise _Failed(f"column {name!r} is in {label!r}, not an acceleration")
            cols.pop(name)
            warn.append(f"column {name!r} in {label!r} is not an acceleration: skipped")
            continue
        else:
            warn.append(f"column {name!r} has unknown unit {label!r}; assumed m/s^2")
            unit = "m/s2"
        if ACCELERATION_UNITS[unit] != 1.0:
            cols[name] = cols[name] * ACCELERATION_UNITS[unit]
        used_units.add(unit)
    if not cols:
        raise _Failed("no acceleration channels in the file")
    warn += _clipping_warnings(cols)

    inverse = {src: dst for dst, src in resolved.items()}
    out: dict[str, np.ndarray] = {}
    for name, values in cols.items():
        new = inverse.get(name, name)
        if new in out:
            raise _Failed(
                f"channel {new!r} is both a column of the file and mapped from {resolved[new]!r}"
            )
        out[new] = values
    if channels is not None:
        wanted = list(channels)
        missing = [c for c in wanted if c not in out]
        if missing:
            raise _Failed(
                f"channel(s) {', '.join(map(repr, missing))} not in the file; "
                f"available: {', '.join(out)}"
            )
        out = {c: out[c] for c in wanted}
    for values in out.values():  # the readers' own arrays: no second copy in Recording
        if values.flags.c_contiguous and values.flags.writeable:
            values.setflags(write=False)
    return Recording(
        channels=out,
        fs=rate,
        source=str(path),
        format=fmt,
        tachometer=tachometer,
        time_offset=float(offset),
        units=",".join(sorted(used_units)) or "m/s2",
        warnings=tuple(warn),
        metadata=dict(raw.metadata),
    )


#: A flat top: at least this many samples, and this fraction of them, sit at a channel's
#: maximum (or minimum) in runs of two or more (isolated equal peaks are no flat top) ...
_CLIP_MIN_SAMPLES, _CLIP_MIN_FRACTION = 5, 1e-4
#: ... and the extreme holds this many times the samples of the next value inside it: a
#: smooth peak, even quantised, passes through its top levels about equally fast.
_CLIP_RATIO = 4.0


def _clipping_warnings(cols: Mapping[str, np.ndarray]) -> list[str]:
    """A warning for each channel with flat tops at its extremes (clipped at ADC rails?)."""
    out = []
    for name, v in cols.items():
        hi, lo = float(v.max()), float(v.min())
        if not hi > lo:
            continue
        need = max(_CLIP_MIN_SAMPLES, _CLIP_MIN_FRACTION * v.size)
        for edge, inner in (
            (hi, float(np.max(v, where=v < hi, initial=-np.inf))),
            (lo, float(np.min(v, where=v > lo, initial=np.inf))),
        ):
            eq = v == edge
            held = eq[1:] & eq[:-1]  # the extreme held from one sample to the next
            at = (
                int(np.count_nonzero(held))
                + int(np.count_nonzero(np.diff(held.view(np.int8)) == 1))
                + int(held[0])
            )
            near = int(np.count_nonzero(v == inner))
            if at >= need and at >= _CLIP_RATIO * near:
                out.append(
                    f"channel {name!r}: {at} samples ({100 * at / v.size:.2g} %) sit at "
                    f"its {'maximum' if edge == hi else 'minimum'} {edge:.6g}: clipped at "
                    "the ADC's range? Clipping distorts the features"
                )
                break
    return out


def _resolve_map(
    cols: Mapping[str, np.ndarray], channel_map: Mapping[str, str] | None, time_name: str | None
) -> dict[str, str]:
    """Measurement channel -> column name in ``cols`` (cleaned), validated."""
    resolved: dict[str, str] = {}
    for target, source in (channel_map or {}).items():
        if not is_channel_name(target):
            raise _Failed(f"channel map target {target!r} is not a channel name like 'P1_x'")
        want = _clean(source)
        hit = want if want in cols else None
        if hit is None:
            folded = [k for k in cols if k.lower() == want.lower()]
            hit = folded[0] if len(folded) == 1 else None
        if hit is None:
            why = "is the time base" if want == time_name else "is not in the file"
            raise _Failed(
                f"column {source!r} (for {target}) {why}; available columns: {', '.join(cols)}"
            )
        if hit in resolved.values():
            raise _Failed(f"column {hit!r} is mapped to more than one channel")
        resolved[target.strip()] = hit
    return resolved


def _fs_from_time(name: str, t: np.ndarray) -> float:
    """Sampling rate [Hz] of a uniform time column ``t`` [s]."""
    dt = (t[-1] - t[0]) / (t.size - 1)
    worst, off = 0, 0.0
    block = 1 << 20  # in blocks: a long time column needs no more than a few blocks' memory
    for a in range(0, t.size, block):
        seg = t[a : a + block + 1]
        steps = np.diff(seg)
        if not np.all(steps > 0):
            raise _Failed(
                f"time column {name!r} is not strictly increasing "
                f"(at sample {a + int(np.argmin(steps > 0)) + 1})"
            )
        grid = np.abs(seg - (t[0] + dt * np.arange(a, a + seg.size)))
        i = int(np.argmax(grid))
        if grid[i] > off:
            worst, off = a + i, float(grid[i])
    # 10 % of a step tolerates printed rounding and float32 time stamps, and still
    # catches one missing or duplicated sample (which shifts the rest by a whole step)
    if off > 0.1 * dt:
        raise _Failed(
            f"time column {name!r} is not uniform: sample {worst} is "
            f"{off / dt:.2g} steps off the grid of {dt:.6g} s"
        )
    return _snap(1.0 / dt)


def _snap(fs: float) -> float:
    """``fs`` rounded to an integer [Hz] when within :data:`_FS_SNAP_REL` of it."""
    near = round(fs)
    return float(near) if near > 0 and abs(fs - near) <= _FS_SNAP_REL * fs else float(fs)


def _unit_key(label: str) -> str:
    key = "".join(str(label).split()).lower()
    return key.replace("²", "2").replace("**", "").replace("^", "")


def _canonical_unit(label: str | None) -> str | None:
    """``"m/s2"``, ``"g"`` or ``"mm/s2"`` for an acceleration unit label, else None."""
    return None if label is None else _UNIT_ALIASES.get(_unit_key(label))


def _clean(name: Any) -> str:
    return "".join(str(name).split())


def _named(names: Iterable[Any], values: Iterable[np.ndarray]) -> dict[str, np.ndarray]:
    """Columns under cleaned, unique names (``ch<i>`` for blanks)."""
    out: dict[str, np.ndarray] = {}
    for i, (name, v) in enumerate(zip(names, values, strict=True)):
        key = _clean(name) or f"ch{i}"
        if key in out:
            raise _Failed(f"duplicate column name {key!r} (names are compared without spaces)")
        out[key] = v
    return out


def _as_float(name: str, values: Any) -> np.ndarray:
    arr = np.asarray(values)
    if arr.dtype.kind not in "biuf":
        raise _Failed(f"column {name!r} is not numeric (dtype {arr.dtype})")
    return np.asarray(arr, dtype=np.float64).ravel()


def _vector_or_scalar(name: str, arr: np.ndarray, raw: _Raw, skipped: list[str]) -> None:
    """Sort one MAT/NPZ variable into channel, fs, units or metadata."""
    if arr.dtype.kind in "US" and name.lower() == "units":
        raw.units = str(arr.ravel()[0]) if arr.size else None
    elif arr.dtype.kind not in "biuf":
        skipped.append(name)
    elif arr.size == 1:
        value = float(arr.ravel()[0])
        if name.lower() in _FS_NAMES:
            raw.fs = value
        elif name.lower() == "time_offset":  # written by write_recording: first sample [s]
            raw.time_offset = value
        else:
            raw.metadata["rpm" if name.lower().endswith("rpm") else name] = value
    elif sum(d > 1 for d in arr.shape) == 1:  # (N,), (N, 1) or MATLAB's (1, N)
        match = _CWRU_RE.match(name)
        key = match.group("loc") if match and match.group("loc") not in raw.columns else name
        raw.columns[_clean(key)] = np.asarray(arr, dtype=np.float64).ravel()
    else:
        skipped.append(f"{name} {arr.shape}")


# --------------------------------------------------------------------------------------
# readers: bytes -> _Raw
# --------------------------------------------------------------------------------------


def _split(line: str, delim: str | None) -> list[str]:
    fields = [f.strip() for f in (line.split() if delim is None else line.split(delim))]
    fields = [f[1:-1].strip() if len(f) > 1 and f[0] == f[-1] == '"' else f for f in fields]
    while fields and not fields[-1] and delim is not None:
        fields.pop()  # a trailing delimiter, as in the TDMS-to-ASCII exports
    return fields


#: Text-table lines (not comments or blank) read before the layout is decided.
_CSV_SAMPLE_LINES = 200
#: Data lines parsed at a time (np.loadtxt on a list of lines).
_CSV_CHUNK_LINES = 1 << 16
#: Comment lines kept after the first data row (for units and fs comments).
_CSV_MAX_COMMENTS = 1000


def _text_lines(src: _Source) -> Iterator[str]:
    """The lines of a text table, decoded as a stream (``_Failed`` for binary data)."""
    head = src.head
    utf16 = head[:2] in (b"\xff\xfe", b"\xfe\xff")
    probe = head.decode("utf-16", errors="replace").encode("utf-8") if utf16 else head
    if not _is_text(probe):
        hint = _magic_format(head)
        raise _Failed(
            "binary data, not a text table"
            + (f" (it looks like {hint}; pass --format {hint})" if hint and hint != "csv" else "")
        )
    with (
        src.stream() as raw,
        io.TextIOWrapper(
            raw, encoding="utf-16" if utf16 else "utf-8-sig", errors="replace", newline=None
        ) as text,
    ):
        yield from text


def _read_csv_stream(src: _Source) -> _Raw:
    """A text table, parsed as a stream: its layout from the first lines, then in chunks.

    The delimiter, decimal comma, header and first data row are decided from the first
    :data:`_CSV_SAMPLE_LINES` lines that are not comments; the rows are then parsed by
    ``np.loadtxt`` :data:`_CSV_CHUNK_LINES` at a time and kept as float64 columns, so
    memory stays near the size of the numbers (never the text). A chunk that does not
    parse is read again line by line to say which line and column is the problem.
    """
    lines = _text_lines(src)
    content: list[tuple[int, str]] = []  # (line number, text) of the first non-comment lines
    comments: list[tuple[int, str]] = []
    number, last = 0, ""
    for number, line in enumerate(lines, start=1):  # noqa: B007 - numbering goes on below
        last = line
        stripped = line.strip()
        if not stripped:
            continue
        if stripped[0] in "%#":
            comments.append((number, stripped.lstrip("%#").strip()))
            continue
        content.append((number, line.rstrip("\r\n")))
        if len(content) >= _CSV_SAMPLE_LINES:
            break
    if not content:
        raise _Failed("no data rows (only comments or blank lines)")
    delim, ncols = _sniff(line for _, line in content[-50:])
    decimal_comma = delim != "," and "," in content[-1][1]

    def num(field: str) -> bool:
        try:
            float(field.replace(",", ".") if decimal_comma else field)
        except ValueError:
            return False
        return True

    def numeric(fields: list[str]) -> bool:
        return len(fields) == ncols and all(map(num, fields))

    first = next((i for i, (_, ln) in enumerate(content) if numeric(_split(ln, delim))), None)
    if first is None:  # no numeric row among the first lines: say which cell is the problem
        rows = [(n, _split(ln, delim)) for n, ln in content if len(_split(ln, delim)) == ncols]
        header = rows[0][1] if rows else []
        for n, fields in rows[1:2]:
            for j, f in enumerate(fields):
                if not num(f):
                    raise _Failed(f"column {header[j]!r} is not numeric (line {n}: {f!r})")
        raise _Failed("no numeric data rows")
    # the header is the last line (plain or comment) before the first numeric row
    start_line = content[first][0]
    before = sorted(content[:first] + [c for c in comments if c[0] < start_line])
    names: list[str] = [f"ch{j}" for j in range(ncols)]
    warn = []
    if before:
        fields = _split(before[-1][1], delim)
        if len(fields) == ncols:
            names = fields
        elif first > 0 and before[-1] == content[first - 1]:
            warn.append(
                f"line {before[-1][0]} has {len(fields)} names for {ncols} columns; "
                "columns named ch0, ch1, ..."
            )
    trailing = delim is not None and content[first][1].rstrip().endswith(delim)

    def clean(line: str) -> str:
        if trailing:  # a trailing delimiter, as in the TDMS-to-ASCII exports
            line = line.rstrip()
            while line.endswith(delim):
                line = line[:-1]
        return line.replace(",", ".") if decimal_comma else line

    pieces: list[list[np.ndarray]] = [[] for _ in range(ncols)]
    rows_read = 0
    per_row = max(1, sum(not _TIME_RE.match(_clean(n)) for n in names))  # samples, not time

    def parse(chunk: list[str], numbers: list[int], final: bool) -> None:
        nonlocal rows_read
        try:
            table = np.loadtxt(
                chunk, delimiter=delim, dtype=np.float64, ndmin=2, comments=None, quotechar='"'
            )
        except ValueError:
            table = None
        if table is None or table.shape != (len(chunk), ncols):
            _diagnose(chunk, numbers, final)
            raise _Failed(f"lines {numbers[0]}-{numbers[-1]} do not parse as {ncols} numbers each")
        rows_read += len(chunk)
        _check_samples(rows_read * per_row, f"the table (at line {numbers[-1]})")
        for j in range(ncols):
            pieces[j].append(np.ascontiguousarray(table[:, j]))

    def _diagnose(chunk: list[str], numbers: list[int], final: bool) -> None:
        for k, (line, n) in enumerate(zip(chunk, numbers, strict=True)):
            fields = _split(line, delim)
            if len(fields) != ncols:
                cut = final and k == len(chunk) - 1
                raise _Failed(
                    f"line {n} has {len(fields)} fields, expected {ncols}"
                    + (" (truncated file?)" if cut else "")
                )
            for j, f in enumerate(fields):
                try:
                    float(f)
                except ValueError:
                    raise _Failed(f"column {names[j]!r} is not numeric (line {n}: {f!r})") from None

    chunk = [clean(ln) for _, ln in content[first:]]
    numbers = [n for n, _ in content[first:]]
    start = number + 1
    for number, line in enumerate(lines, start=start):
        last = line
        stripped = line.strip()
        if not stripped:
            continue
        if stripped[0] in "%#":
            if len(comments) < _CSV_MAX_COMMENTS + len(before):
                comments.append((number, stripped.lstrip("%#").strip()))
            continue
        chunk.append(clean(line.rstrip("\r\n")))
        numbers.append(number)
        if len(chunk) >= _CSV_CHUNK_LINES:
            parse(chunk, numbers, False)
            chunk, numbers = [], []
    if chunk:
        parse(chunk, numbers, True)
    columns = []
    for j in range(ncols):  # one column at a time: the pieces of a column go as it is made
        parts, pieces[j] = pieces[j], []
        columns.append(parts[0] if len(parts) == 1 else np.concatenate(parts))
        del parts
    raw = _Raw(columns=_named(names, columns), warnings=warn)
    if not last.endswith(("\n", "\r")):  # a cut between rows is otherwise invisible
        raw.warnings.append("the last line has no line end: the file may be truncated")
    for _, txt in comments:
        if m := _UNITS_COMMENT_RE.search(txt):
            raw.units = m.group(1)
        if m := _FS_COMMENT_RE.search(txt):
            with contextlib.suppress(ValueError):
                raw.fs = float(m.group(1))
    return raw


def _sniff(lines: Iterable[str]) -> tuple[str | None, int]:
    """Delimiter (None = whitespace) and column count, from sample data lines."""
    sample = list(lines)
    for delim in ("\t", ";", ","):
        counts = [len(_split(ln, delim)) for ln in sample]
        mode = max(set(counts), key=counts.count)
        if mode > 1 and counts.count(mode) > 0.5 * len(counts):
            return delim, mode
    counts = [len(ln.split()) for ln in sample]
    return None, max(set(counts), key=counts.count)


def _parquet_table(data: bytes) -> tuple[Any, dict[str, Any], list[str]]:
    """The table of a Parquet file, its ``pumpwear`` metadata and its list columns."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    if data[:4] != b"PAR1" or data[-4:] != b"PAR1":
        raise _Failed("not a Parquet file, or a truncated one (no PAR1 marker at both ends)")
    table = pq.read_table(io.BytesIO(data))
    try:
        meta = json.loads((table.schema.metadata or {}).get(b"pumpwear", b"{}"))
    except ValueError:
        meta = {}
    listy = [
        f.name
        for f in table.schema
        if pa.types.is_list(f.type)
        or pa.types.is_large_list(f.type)
        or pa.types.is_fixed_size_list(f.type)
    ]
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


def _riff_chunks(data: bytes) -> Iterator[tuple[bytes, bytes]]:
    """``(id, body)`` of each chunk of a RIFF/WAVE file; _Failed if one is cut short."""
    if len(data) < 12 or data[:4] != b"RIFF" or data[8:12] != b"WAVE":
        raise _Failed("not a WAV file (no RIFF/WAVE header)")
    pos = 12
    while pos + 8 <= len(data):
        cid, size = data[pos : pos + 4], struct.unpack("<I", data[pos + 4 : pos + 8])[0]
        if pos + 8 + size > len(data):
            raise _Failed(
                f"truncated WAV file: chunk {cid.decode('latin-1')!r} declares {size} "
                f"bytes, {len(data) - pos - 8} present"
            )
        yield cid, data[pos + 8 : pos + 8 + size]
        pos += 8 + size + (size & 1)


def _read_wav(data: bytes) -> _Raw:
    from scipy.io import wavfile

    names, units, offset = None, None, 0.0
    if data[:4] not in (b"RIFF", b"RF64") or data[8:12] != b"WAVE":
        raise _Failed("not a WAV file (no RIFF/WAVE header)")
    if data[:4] == b"RIFF":
        ids = []
        for cid, body in _riff_chunks(data):
            ids.append(cid)
            if cid == b"LIST" and body[:4] == b"INFO":
                pos = 4
                while pos + 8 <= len(body):
                    sid, size = body[pos : pos + 4], struct.unpack("<I", body[pos + 4 : pos + 8])[0]
                    text = body[pos + 8 : pos + 8 + size].split(b"\0")[0].decode("utf-8", "replace")
                    if sid == b"ICMT" and (m := re.search(r"channels=([^;]*)", text)):
                        names = m.group(1).split(",")
                        if u := re.search(r"units=([^;\s]+)", text):
                            units = u.group(1)
                        if o := re.search(r"time_offset=([^;\s]+)", text):
                            with contextlib.suppress(ValueError):
                                offset = float(o.group(1))
                    pos += 8 + size + (size & 1)
        if b"fmt " not in ids or b"data" not in ids:
            raise _Failed("truncated or incomplete WAV file (no 'fmt ' or 'data' chunk)")
    raw = _Raw(columns={})
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # WavFileWarning about chunks scipy skips
            rate, samples = wavfile.read(io.BytesIO(data))
    except Exception as scipy_exc:
        import soundfile

        try:
            samples, rate = soundfile.read(io.BytesIO(data), dtype="float64", always_2d=True)
            subtype = soundfile.info(io.BytesIO(data)).subtype
        except Exception:
            raise _Failed(f"cannot decode the WAV data ({scipy_exc})") from None
        if subtype not in ("FLOAT", "DOUBLE"):
            raw.warnings.append(
                f"{subtype} samples scaled to full scale [-1, 1): the physical scale is unknown"
            )
    samples = np.asarray(samples)
    if samples.ndim == 1:
        samples = samples[:, None]
    if samples.dtype.kind in "iu":
        bits = 8 * samples.dtype.itemsize
        zero = 2.0 ** (bits - 1) if samples.dtype.kind == "u" else 0.0
        samples = samples.astype(np.float64)
        samples -= zero
        samples /= 2.0 ** (bits - 1)
        raw.warnings.append(
            f"integer PCM ({bits}-bit) scaled to full scale [-1, 1): the "
            "physical scale of the counts is unknown"
        )
    if names is None or len(names) != samples.shape[1]:
        names = [f"ch{j}" for j in range(samples.shape[1])]
    _check_samples(samples.size)
    raw.columns = _named(
        names, [np.array(samples[:, j], dtype=np.float64) for j in range(samples.shape[1])]
    )
    del samples
    raw.fs, raw.units = float(rate), units
    raw.time_offset = offset if np.isfinite(offset) else 0.0
    return raw


def _read_mat(data: bytes) -> _Raw:
    raw, skipped = _Raw(columns={}), []
    if data[:8] == _HDF5_MAGIC or data[512:520] == _HDF5_MAGIC:
        import h5py

        with h5py.File(io.BytesIO(data), "r") as h5:
            for name, obj in h5.items():
                if not isinstance(obj, h5py.Dataset) or name.startswith("#"):
                    skipped.append(name)
                    continue
                _check_samples(int(np.prod(obj.shape, dtype=np.int64)), f"variable {name!r}")
                arr = obj[()]
                if obj.attrs.get("MATLAB_class", b"") in (b"char", "char"):
                    arr = np.array("".join(map(chr, np.asarray(arr).ravel())))
                _vector_or_scalar(name, np.asarray(arr), raw, skipped)
    else:
        import scipy.io

        if data[:6] == b"MATLAB" and b"MATLAB 7.3" in data[:128]:
            raise _Failed("truncated MAT v7.3 file (no HDF5 block)")
        total = 0
        with contextlib.suppress(Exception):  # the sizes first; loadmat reports damage
            total = sum(
                int(np.prod(shape, dtype=np.int64))
                for _, shape, _ in scipy.io.whosmat(io.BytesIO(data))
                if sum(d > 1 for d in shape) == 1
            )
        _check_samples(total)
        mat = scipy.io.loadmat(io.BytesIO(data), squeeze_me=False, chars_as_strings=True)
        for name, arr in mat.items():
            if not name.startswith("__"):
                _vector_or_scalar(name, np.asarray(arr), raw, skipped)
    if skipped:
        raw.warnings.append(f"skipped variables that are not vectors: {', '.join(skipped)}")
    return raw


def _read_npz(data: bytes) -> _Raw:
    if data[:4] not in (b"PK\x03\x04", b"PK\x05\x06"):
        raise _Failed("not an NPZ (zip) archive")
    raw, skipped = _Raw(columns={}), []
    with np.load(io.BytesIO(data), allow_pickle=False) as npz:
        _check_samples(_npz_samples(npz))  # from the headers, before any array is loaded
        for name in npz.files:
            try:
                arr = npz[name]
            except ValueError as exc:  # object arrays would need pickle: never
                raise _Failed(f"array {name!r} cannot be loaded without pickle ({exc})") from None
            _vector_or_scalar(name, arr, raw, skipped)
    if skipped:
        raw.warnings.append(f"skipped arrays that are not vectors: {', '.join(skipped)}")
    return raw


def _npz_samples(npz: Any) -> int:
    """Elements of the vector arrays of an NPZ archive, from their ``.npy`` headers."""
    total = 0
    for name in npz.files:
        try:
            with npz.zip.open(f"{name}.npy") as fh:
                version = np.lib.format.read_magic(fh)
                read = (
                    np.lib.format.read_array_header_1_0
                    if version == (1, 0)
                    else np.lib.format.read_array_header_2_0
                )
                shape, _, _ = read(fh)
        except Exception:  # noqa: BLE001 - an odd member: np.load says what is wrong
            continue
        if sum(d > 1 for d in shape) == 1:
            total += int(np.prod(shape, dtype=np.int64))
    return total


class _Capture(logging.Filter):
    def __init__(self) -> None:
        super().__init__()
        self.messages: list[str] = []

    def filter(self, record: logging.LogRecord) -> bool:
        self.messages.append(record.getMessage())
        return False  # silenced: the reader reports the problem itself


def _read_tdms(data: bytes) -> _Raw:
    from nptdms import TdmsFile
    from nptdms.log import log_manager

    if data[:4] == b"TDSh":
        raise _Failed("a TDMS index file (.tdms_index), not the data file")
    if data[:4] != b"TDSm":
        raise _Failed("not a TDMS file (no TDSm header)")
    capture = _Capture()
    loggers = list(log_manager.loggers.values())
    for log in loggers:
        log.addFilter(capture)
    try:
        tdms = TdmsFile.read(io.BytesIO(data))
    finally:
        for log in loggers:
            log.removeFilter(capture)
    cut = [
        m
        for m in capture.messages
        if "less data" in m or "incomplete" in m or "not a multiple" in m
    ]
    if cut:
        raise _Failed(f"truncated TDMS file ({cut[0]})")
    raw, names, values, increments, skipped = _Raw(columns={}), [], [], {}, []
    entries = [(g.name, c) for g in tdms.groups() for c in g.channels()]
    short = [c.name for _, c in entries]
    for group, chan in entries:
        arr = chan[:]
        if arr.dtype.kind == "M":  # a timestamp channel: seconds from its first sample
            arr = (arr - arr[0]) / np.timedelta64(1, "s") if arr.size else arr
        elif arr.dtype.kind not in "biuf" or arr.size == 0:
            skipped.append(chan.name)
            continue
        name = chan.name if short.count(chan.name) == 1 else f"{group}/{chan.name}"
        names.append(name)
        values.append(np.asarray(arr, dtype=np.float64))
        props = chan.properties
        if "wf_increment" in props and float(props["wf_increment"]) > 0:
            increments[_clean(name)] = float(props["wf_increment"])
            raw.time_offset = float(props.get("wf_start_offset", 0.0))
        if "unit_string" in props:
            raw.column_units[_clean(name)] = str(props["unit_string"])
    raw.columns = _named(names, values)
    if increments:
        lo, hi = min(increments.values()), max(increments.values())
        if hi - lo > 1e-9 * hi:
            raise _Failed(
                f"channels have different sampling increments (wf_increment {lo:g} .. {hi:g} s)"
            )
        raw.fs = _snap(1.0 / lo)
    if skipped:
        raw.warnings.append(f"skipped non-numeric or empty channels: {', '.join(skipped)}")
    return raw


def _read_uff(data: bytes) -> _Raw:
    import pyuff

    text_lines = data.splitlines()
    if sum(ln.strip() == b"-1" for ln in text_lines) % 2:
        raise _Failed("truncated UFF file (a data set has no closing '-1' line)")
    with tempfile.TemporaryDirectory() as tmp:
        name = Path(tmp) / "recording.uff"
        name.write_bytes(data)
        with contextlib.redirect_stdout(io.StringIO()):
            sets = pyuff.UFF(str(name)).read_sets()
    sets = [sets] if isinstance(sets, dict) else list(sets)
    if not sets:
        raise _Failed("no UFF data sets found (not a Universal File?)")
    series = [
        s
        for s in sets
        if s.get("type") == 58
        and s.get("func_type") in (0, 1)
        and not np.iscomplexobj(s.get("data"))
    ]
    if not series:
        kinds = sorted({f"{s.get('type')}/{s.get('func_type', '-')}" for s in sets})
        raise _Failed(f"no time-response data sets (type 58, function type 1); found {kinds}")
    raw = _Raw(columns={})
    if len(series) < len(sets):
        raw.warnings.append(
            f"skipped {len(sets) - len(series)} UFF sets that are not real time responses"
        )
    ids = [str(s.get("id1", "")).strip() for s in series]
    use_ids = all(i and i.upper() != "NONE" for i in ids) and len(set(ids)) == len(ids)
    names, values, increments = [], [], []
    for s, ident in zip(series, ids, strict=True):
        name = ident if use_ids else f"node{s.get('rsp_node')}_dir{s.get('rsp_dir')}"
        values_s = np.asarray(s["data"], dtype=np.float64)
        if "num_pts" in s and int(s["num_pts"]) != values_s.size:
            raise _Failed(
                f"truncated UFF data set {name!r}: {values_s.size} of {int(s['num_pts'])} values"
            )
        scale = _TIME_SCALE.get(str(s.get("abscissa_axis_units_lab", "s")).strip().lower(), 1.0)
        if s.get("abscissa_spacing") == 1 and float(s.get("abscissa_inc", 0)) > 0:
            increments.append(float(s["abscissa_inc"]) * scale)
            raw.time_offset = float(s.get("abscissa_min", 0.0)) * scale
        elif s.get("x") is not None:
            increments.append(1.0 / _fs_from_time(f"{name} abscissa", np.asarray(s["x"]) * scale))
        names.append(name)
        values.append(values_s)
        label = str(s.get("ordinate_axis_units_lab", "")).strip()
        if label and label.upper() != "NONE":
            raw.column_units[_clean(name)] = label
    raw.columns = _named(names, values)
    if increments:
        lo, hi = min(increments), max(increments)
        if hi - lo > _FS_SNAP_REL * hi:
            raise _Failed(f"data sets have different abscissa increments ({lo:g} .. {hi:g} s)")
        raw.fs = _snap(1.0 / lo)
    return raw


_READERS = {
    "parquet": _read_parquet,
    "wav": _read_wav,
    "mat": _read_mat,
    "npz": _read_npz,
    "tdms": _read_tdms,
    "uff": _read_uff,
}


# --------------------------------------------------------------------------------------
# writers: channels -> bytes
# --------------------------------------------------------------------------------------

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


def _time(chans: Mapping[str, np.ndarray], fs: float, offset: float) -> np.ndarray:
    return offset + np.arange(next(iter(chans.values())).size) / fs


def _write_csv(chans: dict[str, np.ndarray], fs: float, offset: float) -> bytes:
    buf = io.StringIO()
    table = np.column_stack([_time(chans, fs, offset), *chans.values()])
    header = "pumpwear recording, units m/s^2\ntime," + ",".join(chans)
    np.savetxt(buf, table, fmt="%.17g", delimiter=",", header=header, comments="# ")
    return buf.getvalue().replace("# time,", "time,", 1).encode("utf-8")


def _write_parquet(chans: dict[str, np.ndarray], fs: float, offset: float) -> bytes:
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.table({"time": _time(chans, fs, offset), **chans})
    meta = {b"pumpwear": json.dumps({"fs": fs, "units": "m/s^2"}).encode()}
    sink = pa.BufferOutputStream()
    pq.write_table(table.replace_schema_metadata(meta), sink)
    return sink.getvalue().to_pybytes()


def _write_wav(chans: dict[str, np.ndarray], fs: float, offset: float) -> bytes:
    from scipy.io import wavfile

    if fs != round(fs):
        raise _Failed(f"WAV stores an integer sampling rate; fs={fs} Hz is not one")
    buf = io.BytesIO()
    wavfile.write(buf, int(round(fs)), np.column_stack(list(chans.values())).astype(np.float32))
    text = (
        f"pumpwear channels={','.join(chans)}; units=m/s^2; time_offset={float(offset)!r}"
    ).encode("ascii") + b"\0"
    info = b"INFO" + b"ICMT" + struct.pack("<I", len(text)) + text + b"\0" * (len(text) & 1)
    out = bytearray(buf.getvalue()) + b"LIST" + struct.pack("<I", len(info)) + info
    out[4:8] = struct.pack("<I", len(out) - 8)
    return bytes(out)


def _write_mat(chans: dict[str, np.ndarray], fs: float, offset: float) -> bytes:
    import scipy.io

    buf = io.BytesIO()
    variables = {k: v[:, None] for k, v in chans.items()}
    scipy.io.savemat(
        buf, {**variables, "fs": fs, "units": "m/s^2", "time_offset": offset}, format="5"
    )
    return buf.getvalue()


def _write_npz(chans: dict[str, np.ndarray], fs: float, offset: float) -> bytes:
    buf = io.BytesIO()
    np.savez(
        buf, **chans, fs=np.float64(fs), units=np.array("m/s^2"), time_offset=np.float64(offset)
    )
    return buf.getvalue()


def _write_tdms(chans: dict[str, np.ndarray], fs: float, offset: float) -> bytes:
    from nptdms import ChannelObject, TdmsWriter

    buf = io.BytesIO()
    objects = [
        ChannelObject(
            "pumpwear",
            name,
            values,
            properties={
                "wf_increment": 1.0 / fs,
                "wf_start_offset": offset,
                "unit_string": "" if _TACHO_RE.match(name) else "m/s^2",
            },
        )
        for name, values in chans.items()
    ]
    with TdmsWriter(buf) as writer:
        writer.write_segment(objects)
    return buf.getvalue()


def _write_uff(chans: dict[str, np.ndarray], fs: float, offset: float) -> bytes:
    import pyuff

    t = _time(chans, fs, offset)
    sets = []
    for i, (name, values) in enumerate(chans.items()):
        m = re.match(r"^P(\d+)_([xyz])$", name)
        node, direction = (int(m.group(1)), "xyz".index(m.group(2)) + 1) if m else (i + 1, 0)
        tacho = bool(_TACHO_RE.match(name))
        sets.append(
            pyuff.prepare_58(
                binary=0,
                func_type=1,
                id1=name,
                rsp_node=node,
                rsp_dir=direction,
                ref_node=0,
                ref_dir=0,
                data=values,
                x=t,
                abscissa_spacing=1,
                abscissa_spec_data_type=17,
                abscissa_axis_units_lab="s",
                ordinate_spec_data_type=0 if tacho else 12,
                ordinate_axis_units_lab="NONE" if tacho else "m/s^2",
                orddenom_spec_data_type=0,
                z_axis_spec_data_type=0,
            )
        )
    with tempfile.TemporaryDirectory() as tmp:
        name = Path(tmp) / "recording.uff"
        with contextlib.redirect_stdout(io.StringIO()):
            pyuff.UFF(str(name)).write_sets(sets, mode="overwrite")
        return name.read_bytes()


_WRITERS = {
    "csv": _write_csv,
    "parquet": _write_parquet,
    "wav": _write_wav,
    "mat": _write_mat,
    "npz": _write_npz,
    "tdms": _write_tdms,
    "uff": _write_uff,
}
