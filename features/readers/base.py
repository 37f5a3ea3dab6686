"""The shared parts of the readers: the :class:`Recording` type, :class:`RecordingError`,
the size limits (:data:`MAX_BYTES`, :data:`MAX_SAMPLES`, :data:`MAX_GZIP_RATIO`), the
acceleration units and the cleaning of column names and time bases.
"""

from __future__ import annotations

import contextvars
import dataclasses
import os
import re
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np

from simulate.arguments import MARK, ArgumentText, text_of
from simulate.schema import STANDARD_GRAVITY

from ..signals import check_fs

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


_TIME_RE = re.compile(r"^(?:time|t|zeit)(?:[\[(_]?(?P<unit>s|sec|ms|us|µs|μs)[\])]?)?$", re.I)


_TIME_SCALE = {None: 1.0, "s": 1.0, "sec": 1.0, "ms": 1e-3, "us": 1e-6, "µs": 1e-6, "μs": 1e-6}


_TACHO_RE = re.compile(
    r"^(?:tach(?:o.*)?|key[-_]?phasor.*|rpm[-_]?pulses?|"
    r"once[-_]?per[-_]?rev(?:olution)?|1/?rev)$",
    re.I,
)


_FS_SNAP_REL = 1e-5  # UFF keeps 6 significant digits of the increment; text ~1e-10


class RecordingError(ValueError):
    """A recording file that cannot be read: ``str(err) == f"{path}: {problem}"``.

    Attributes
    ----------
    path : str
        The file.
    problem : str
        One line saying what is wrong; a :class:`simulate.arguments.ArgumentText` where
        one argument of the read fixes it (``fs=``, ``max_samples=``).
    argument : str or None
        That argument's name (``"fs"``), or None.
    """

    def __init__(self, path: str | os.PathLike, problem: str) -> None:
        self.path = str(path)
        if isinstance(problem, ArgumentText):
            self.problem: str = problem.one_line()
            self.argument: str | None = problem.argument
        else:
            self.problem = " ".join(str(problem).split())  # one line
            self.argument = None
        super().__init__(f"{self.path}: {self.problem}")

    def __reduce__(self) -> tuple[Any, ...]:  # to worker processes and back, whole
        return (type(self), (self.path, self.problem))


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
    shaft_hz : float or None
        Shaft frequency [Hz] when it is known (a recordings table's ``omega``, a given
        speed), else None: ``features.speed.resolve_shaft_hz`` then reads it off a
        tachometer or estimates it. The readers leave it None.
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
    shaft_hz: float | None = None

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
        try:
            check_fs(self.fs)
        except ValueError as exc:
            raise RecordingError(self.source, text_of(exc)) from None
        if self.shaft_hz is not None:
            if not (np.isfinite(self.shaft_hz) and self.shaft_hz > 0):
                raise RecordingError(
                    self.source, f"shaft speed must be positive [Hz], got {self.shaft_hz!r}"
                )
            object.__setattr__(self, "shaft_hz", float(self.shaft_hz))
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
    """Raised inside readers with a problem text; turned into RecordingError with the path.

    The text is ``args[0]``: an :class:`~simulate.arguments.ArgumentText` where one
    argument fixes it (``text_of`` keeps it).
    """


def _limit(value: int | None, default: int, name: str) -> int:
    if value is None:
        return int(default)
    if isinstance(value, bool) or int(value) != value or value < 1:
        raise ValueError(f"{name} must be a positive integer, got {value!r}")
    return int(value)


def _check_samples(n: int, what: str = "the recording") -> None:
    """``_Failed`` when ``n`` samples exceed the ``max_samples`` of this read."""
    limit = _LIMIT_SAMPLES.get()
    if n > limit:
        raise _Failed(
            ArgumentText(
                f"{what} holds {n:,} samples, more than the limit {limit:,} "
                f"({MARK}): refusing to read it",
                "max_samples",
            )
        )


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


def _is_unit(label: str) -> bool:
    """Whether ``label`` reads as a unit the readers know (of acceleration or not)."""
    key = _unit_key(label)
    return _canonical_unit(label) is not None or key in _NOT_ACCELERATION or key in _NO_UNIT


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


def _time(chans: Mapping[str, np.ndarray], fs: float, offset: float) -> np.ndarray:
    return offset + np.arange(next(iter(chans.values())).size) / fs
