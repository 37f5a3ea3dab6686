"""How the command lines read a recording: the shared options and their checks.

``pipelines.score``, ``pipelines.calibrate`` and ``pipelines.monitor`` read recordings
with the same flags (--fs, --rpm, --pulses-per-rev, --units, --channel, --format,
--max-samples, --max-bytes). The readers' limits and formats are the library's
(``features.readers``), read without importing it (``pipelines._library.library_value``) so that
``--help`` stays instant.
"""

from __future__ import annotations

import argparse
import math
from typing import Any

from ._library import library_keys, library_value
from .cli import UserError

#: ``features.readers.FORMATS``, ``MAX_SAMPLES``, ``MAX_BYTES`` and the units of
#: ``ACCELERATION_UNITS``.
FORMATS: tuple[str, ...] = library_value("features.readers.dispatch", "FORMATS")
UNITS: tuple[str, ...] = library_keys("features.readers.base", "ACCELERATION_UNITS")
MAX_SAMPLES: int = library_value("features.readers.base", "MAX_SAMPLES")
MAX_BYTES: int = library_value("features.readers.base", "MAX_BYTES")


def add_reading_options(p: argparse.ArgumentParser, rpm_help: str) -> None:
    """The options of how a recording is read: --fs, --rpm, --pulses-per-rev, --units,
    --channel, --format (shared by pipelines.score, calibrate and monitor)."""
    p.add_argument("--fs", type=float, metavar="HZ", help="sampling rate for files without one")
    p.add_argument("--rpm", type=float, help=rpm_help)
    p.add_argument(
        "--pulses-per-rev",
        type=int,
        default=1,
        metavar="N",
        help="tachometer pulses per revolution (default 1)",
    )
    p.add_argument(
        "--units",
        choices=UNITS,
        help="unit of the samples (default: the file's label, else m/s2)",
    )
    p.add_argument(
        "--channel",
        action="append",
        default=[],
        metavar="POINT_AXIS=COLUMN",
        help="map a file column to a measurement channel, e.g. P1_x='ch 0'",
    )
    p.add_argument("--format", choices=("auto",) + FORMATS, default="auto")


def add_size_limits(p: argparse.ArgumentParser, *, explain: bool = True) -> None:
    """--max-samples and --max-bytes (with ``explain``: their defaults in the help)."""
    samples = "refuse a recording of more samples, all channels together"
    size = "refuse a file of more bytes once decompressed"
    if explain:
        samples += f" (default {MAX_SAMPLES:,}: {MAX_SAMPLES * 8 / 1e6:.0f} MB as float64)"
        size += f" (default {MAX_BYTES:,})"
    p.add_argument("--max-samples", type=int, default=MAX_SAMPLES, metavar="N", help=samples)
    p.add_argument("--max-bytes", type=int, default=MAX_BYTES, metavar="B", help=size)


def check_reading_options(args: argparse.Namespace) -> None:
    """Refuse a --fs, --rpm or --pulses-per-rev that no recording can have."""
    if args.fs is not None and not (math.isfinite(args.fs) and args.fs > 0):
        raise UserError(f"--fs must be a positive sampling rate [Hz], got {args.fs}")
    if args.rpm is not None and not (math.isfinite(args.rpm) and args.rpm > 0):
        raise UserError(f"--rpm must be positive [rev/min], got {args.rpm}")
    if args.pulses_per_rev < 1:
        raise UserError(f"--pulses-per-rev must be >= 1, got {args.pulses_per_rev}")


def channel_map(items: list[str]) -> dict[str, str] | None:
    """``{channel: column}`` from the ``--channel POINT_AXIS=COLUMN`` items (None: none)."""
    from simulate.schema import is_channel_name

    if not items:
        return None
    mapping = {}
    for item in items:
        name, sep, column = item.partition("=")
        name, column = name.strip(), column.strip()
        if not sep or not name or not column:
            raise UserError(f"--channel {item!r}: expected POINT_AXIS=COLUMN, e.g. P1_x=ch0")
        if not is_channel_name(name):
            raise UserError(f"--channel {item!r}: {name!r} is not a channel name like P1_x")
        if name in mapping:
            raise UserError(f"--channel: {name} is mapped twice")
        mapping[name] = column
    return mapping


def reading(args: argparse.Namespace, mapping: dict[str, str] | None) -> dict[str, Any]:
    """The options of ``features.readers.read_recording(s)`` that the flags give."""
    return {
        "format": args.format,
        "fs": args.fs,
        "units": args.units,
        "channel_map": mapping,
        "max_bytes": args.max_bytes,
        "max_samples": args.max_samples,
    }


def shaft_hz(args: argparse.Namespace) -> float | None:
    """The shaft frequency [Hz] that --rpm gives (None without it)."""
    return None if args.rpm is None else args.rpm / 60.0
