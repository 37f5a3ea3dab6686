"""Common assembly of what a format reader found: time base, sampling rate, tachometer,
units, channel mapping and selection, clipping warnings (package-internal).
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Mapping
from pathlib import Path

import numpy as np

from simulate.arguments import MARK, ArgumentText, text_of
from simulate.schema import is_channel_name, parse_channel

from ..signals import check_fs
from .base import (
    _NO_UNIT,
    _NOT_ACCELERATION,
    _TACHO_RE,
    _TIME_RE,
    _TIME_SCALE,
    ACCELERATION_UNITS,
    Recording,
    _canonical_unit,
    _check_samples,
    _clean,
    _Failed,
    _fs_from_time,
    _is_unit,
    _Raw,
    _unit_key,
)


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
    """The Recording of a reader's raw columns: checked, timed, mapped, in SI units."""
    cols = dict(raw.columns)
    warn = list(raw.warnings)
    n = _check_columns(cols)
    cols, column_units, aliases = _channel_names(cols, raw.column_units)
    rate, offset, time_name = _time_base(cols, raw, fs, n)
    resolved = _resolve_map(cols, channel_map, time_name, aliases)
    mapped_sources = set(resolved.values())
    tachos = [k for k in cols if _TACHO_RE.match(k) and k not in mapped_sources]
    tachometer = cols.pop(tachos[0]) if tachos else None
    for extra in tachos[1:]:
        cols.pop(extra)
        warn.append(f"several tachometer columns; used {tachos[0]!r}, ignored {extra!r}")
    used_units = _to_si(cols, column_units, raw.units, units, mapped_sources, warn)
    if not cols:
        raise _Failed("no acceleration channels in the file")
    warn += _clipping_warnings(cols)
    out = _renamed(cols, resolved, channels)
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


def _check_columns(cols: dict[str, np.ndarray]) -> int:
    """The samples per column, or ``_Failed``: no columns, unequal lengths, fewer than two
    samples, a NaN or infinite sample."""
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
    return n


def _time_base(
    cols: dict[str, np.ndarray], raw: _Raw, fs: float | None, n: int
) -> tuple[float, float, str | None]:
    """The sampling rate [Hz], the first sample's time [s] and the time column's name (taken
    out of ``cols``), from the file's time column or metadata and the given ``fs``."""
    file_fs, offset = raw.fs, raw.time_offset
    if file_fs is not None and not (np.isfinite(file_fs) and file_fs > 0):
        raise _Failed(f"the file's sampling rate is {file_fs} Hz")
    time_name: str | None = None
    time_match = next(filter(None, map(_TIME_RE.match, cols)), None)
    if time_match is not None:
        time_name = time_match.string
        scale = _TIME_SCALE[(time_match.group("unit") or "s").lower()]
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
        try:
            check_fs(fs)
        except ValueError as exc:
            raise _Failed(text_of(exc)) from None
        if file_fs is not None and abs(fs - file_fs) > 1e-3 * file_fs:
            raise _Failed(
                ArgumentText(
                    f"the given {MARK} Hz disagrees with the file's time base, {file_fs:.6g} Hz",
                    "fs",
                    f"{fs:g}",
                )
            )
    rate = file_fs if file_fs is not None else fs
    if rate is None:
        raise _Failed(ArgumentText(f"no time base in the file and no {MARK} given", "fs"))
    return float(rate), offset, time_name


def _to_si(
    cols: dict[str, np.ndarray],
    column_units: Mapping[str, str],
    file_units: str | None,
    units: str | None,
    mapped_sources: set[str],
    warn: list[str],
) -> set[str]:
    """Convert ``cols`` to m/s^2 in place (columns that are not accelerations dropped, with a
    warning in ``warn``); the units they were in."""
    explicit = _canonical_unit(units) if units is not None else None
    if units is not None and explicit is None:
        raise _Failed(f"unknown unit {units!r}; use one of {', '.join(ACCELERATION_UNITS)}")
    used_units = set()
    for name in list(cols):
        label = column_units.get(name, file_units)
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
    return used_units


def _renamed(
    cols: dict[str, np.ndarray], resolved: Mapping[str, str], channels: Iterable[str] | None
) -> dict[str, np.ndarray]:
    """The columns under their mapped names, restricted to ``channels`` when given."""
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
    return out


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


#: A column name ending in a unit: ``P1_x[m/s^2]``, ``Pressure(bar)`` (spaces removed).
_UNIT_SUFFIX_RE = re.compile(r"^(?P<base>.*?[^\[(])[\[(](?P<unit>[^\[\]()]+)[\])]$")
#: A measurement point of the model, in any case: ``P1``, ``p7``.
_POINT_RE = re.compile(r"^[Pp](?P<k>[0-9]+)$")


def _channel_names(
    cols: dict[str, np.ndarray], column_units: Mapping[str, str]
) -> tuple[dict[str, np.ndarray], dict[str, str], dict[str, str]]:
    """Columns under their channel names: a unit suffix taken off and used, the case fixed.

    ``P1_x [m/s^2]`` is channel ``P1_x`` in m/s^2, ``p1_X`` and ``P1_X`` are ``P1_x``
    (the model's points in upper case, axes in lower case); a unit the file gives for a
    column otherwise (a units row, metadata) wins over its suffix. Time columns keep
    their names (their unit is read off them). Returns the columns, their units and the
    renames (old cleaned name -> new), so that ``--channel`` may still name a column as
    the file does.
    """
    out: dict[str, np.ndarray] = {}
    units = dict(column_units)
    aliases: dict[str, str] = {}
    for name, values in cols.items():
        new, suffix = name, None
        m = None if _TIME_RE.match(name) else _UNIT_SUFFIX_RE.match(name)
        if m and _is_unit(m.group("unit")):
            new, suffix = m.group("base"), m.group("unit")
        if is_channel_name(new):
            point, axis = parse_channel(new)
            if p := _POINT_RE.match(point):
                point = f"P{int(p.group('k'))}"
            new = f"{point}_{axis}"
        if new in out:
            first = next((k for k, v in aliases.items() if v == new), new)
            raise _Failed(f"columns {first!r} and {name!r} both name channel {new!r}")
        if new != name:
            aliases[name] = new
            label = units.pop(name, None) or suffix
            if label is not None:
                units[new] = label
        out[new] = values
    return out, units, aliases


def _resolve_map(
    cols: Mapping[str, np.ndarray],
    channel_map: Mapping[str, str] | None,
    time_name: str | None,
    aliases: Mapping[str, str] | None = None,
) -> dict[str, str]:
    """Measurement channel -> column name in ``cols`` (cleaned), validated.

    A column may be named as the file does or as ``_channel_names`` renamed it.
    """
    resolved: dict[str, str] = {}
    for target, source in (channel_map or {}).items():
        if not is_channel_name(target):
            raise _Failed(f"channel map target {target!r} is not a channel name like 'P1_x'")
        want = _clean(source)
        want = (aliases or {}).get(want, want)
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
