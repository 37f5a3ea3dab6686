"""Many pumps: each followed by ``models.monitor`` in a worker process, a summary line each.

A fleet is a folder with one sub-folder per pump (``discover_fleet``). In a pump's folder:

* ``twin.zip`` (or any ``*twin*.zip``): its twin (``pipelines.calibrate``);
* files whose names start with ``commissioning`` or ``baseline``: its commissioning
  recordings (for the change detector);
* ``hours.csv``: its sidecar table ``file,hours`` (``models.monitor_tasks.read_hours``);
* every other recording file: its recordings.

``monitor_fleet`` scores the pumps in ``workers`` processes (``simulate.support.
process_pool``), at most two pumps per worker in flight, each pump serially inside its
worker, so memory stays that of a few pumps whatever the size of the fleet; each worker
returns one summary line (and writes the pump's report itself when asked). The lines come
back sorted by the hours left to the limit (pumps without a forecast last).
"""

from __future__ import annotations

import concurrent.futures as cf
import math
import os
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from simulate.support import process_pool

__all__ = ["PumpFolder", "discover_fleet", "is_recording_file", "monitor_fleet"]

#: Suffixes of recording files (before an optional ``.gz``).
RECORDING_SUFFIXES = (
    ".csv", ".tsv", ".txt", ".dat", ".parquet", ".wav", ".mat", ".npz", ".tdms", ".uff",
)  # fmt: skip
_BASELINE_PREFIXES = ("commissioning", "baseline")


@dataclass(frozen=True)
class PumpFolder:
    """One pump of a fleet: its name (the folder's) and its files."""

    name: str
    recordings: tuple[Path, ...]
    twin: Path | None = None
    baselines: tuple[Path, ...] = ()
    hours: Path | None = None


def is_recording_file(p: Path) -> bool:
    """A file whose suffix (before an optional ``.gz``) is a recording format's."""
    name = p.name.lower().removesuffix(".gz")
    return p.is_file() and any(name.endswith(s) for s in RECORDING_SUFFIXES)


def discover_fleet(root: str | os.PathLike) -> list[PumpFolder]:
    """The pumps of a fleet folder (module docstring), sorted by name.

    ``ValueError`` naming the folder when it is not a folder, holds no pump, or a pump
    folder has no recording or neither a twin nor a commissioning recording.
    """
    root = Path(root)
    if not root.is_dir():
        raise ValueError(f"--fleet {root}: not a folder")
    pumps = []
    for d in sorted(p for p in root.iterdir() if p.is_dir() and not p.name.startswith(".")):
        files = sorted(p for p in d.iterdir() if p.is_file())
        twins = [p for p in files if p.suffix == ".zip" and "twin" in p.name.lower()]
        hours = d / "hours.csv"
        base = [
            p
            for p in files
            if is_recording_file(p) and p.name.lower().startswith(_BASELINE_PREFIXES)
        ]
        recs = [p for p in files if is_recording_file(p) and p not in base and p != hours]
        if not recs:
            raise ValueError(f"{d}: a pump folder of the fleet holds no recording")
        if len(twins) > 1:
            raise ValueError(f"{d}: holds {len(twins)} twin files; keep one")
        if not twins and not base:
            raise ValueError(
                f"{d}: needs its twin (twin.zip) or a commissioning recording "
                "(a file named commissioning* or baseline*)"
            )
        pumps.append(
            PumpFolder(
                d.name,
                tuple(recs),
                twins[0] if twins else None,
                tuple(base),
                hours if hours.is_file() else None,
            )
        )
    if not pumps:
        raise ValueError(f"--fleet {root}: holds no pump folder (one sub-folder per pump)")
    return pumps


@dataclass
class _Fleet:
    read: Callable[[Path], Iterable[Any]]
    bundles: Sequence[Any]
    shaft_hz: float | None
    write: Callable[[Any, str], None] | None
    pulses_per_rev: int = 1


_FLEET: _Fleet | None = None


def _pump_task(pump: PumpFolder) -> dict[str, Any]:
    """Follow one pump (in a worker); a failure is this pump's line, not the fleet's."""
    from .monitor import monitor
    from .monitor_tasks import read_hours

    ctx = _FLEET
    assert ctx is not None
    try:
        twin = None
        if pump.twin is not None:
            from .twin import load_twin

            twin = load_twin(pump.twin)
        baselines = [next(iter(ctx.read(p))) for p in pump.baselines]
        hours = None if pump.hours is None else read_hours(pump.hours)
        result = monitor(
            pump.recordings,
            ctx.read,
            twin=twin,
            baselines=baselines,
            bundles=ctx.bundles,
            hours=hours,
            shaft_hz=ctx.shaft_hz,
            workers=1,
            name=pump.name,
            pulses_per_rev=ctx.pulses_per_rev,
        )
        if ctx.write is not None:
            ctx.write(result, pump.name)
        return result.summary()
    except (ValueError, OSError, MemoryError, StopIteration) as exc:
        msg = " ".join(str(exc).split()) or type(exc).__name__
        return {"pump": pump.name, "recordings": len(pump.recordings), "error": msg}


def _sort_key(line: dict[str, Any]) -> tuple:
    h = line.get("hours_to_limit")
    return (h is None, math.inf if h is None else h, str(line.get("pump")))


def monitor_fleet(
    pumps: Sequence[PumpFolder],
    read: Callable[[Path], Iterable[Any]],
    *,
    bundles: Sequence[Any] = (),
    shaft_hz: float | None = None,
    workers: int = 1,
    write: Callable[[Any, str], None] | None = None,
    on_pump: Callable[[dict[str, Any]], None] | None = None,
    pulses_per_rev: int = 1,
) -> list[dict[str, Any]]:
    """Follow every pump (``models.monitor.monitor``) and return one line each, sorted by
    the hours left to the limit.

    Parameters
    ----------
    pumps : sequence of PumpFolder
        From ``discover_fleet``.
    read : callable
        ``read(path)`` -> iterable of ``features.Recording``.
    bundles : sequence of ModelBundle
        Models every pump is scored with as well.
    shaft_hz : float, optional
        Starting value of the shaft speed [Hz].
    workers : int
        Worker processes (one pump each at a time).
    write : callable, optional
        ``write(result, pump_name)`` in the worker, e.g. the pump's report.
    on_pump : callable, optional
        Called with each line as it arrives (a progress bar).
    pulses_per_rev : int
        Of a tachometer channel in the recordings [1].
    """
    global _FLEET
    _FLEET = _Fleet(read, tuple(bundles), shaft_hz, write, int(pulses_per_rev))
    lines: list[dict[str, Any]] = []

    def done(line: dict[str, Any]) -> None:
        lines.append(line)
        if on_pump is not None:
            on_pump(line)

    try:
        if workers <= 1 or len(pumps) <= 1:
            for p in pumps:
                done(_pump_task(p))
        else:
            # fork: the workers inherit the models and the reader; at most two pumps per
            # worker are in flight, so the memory does not grow with the fleet.
            with process_pool(min(workers, len(pumps)), start_method="fork") as ex:
                it = iter(pumps)
                pending = set()
                for p in it:
                    pending.add(ex.submit(_pump_task, p))
                    if len(pending) >= 2 * workers:
                        break
                while pending:
                    finished, pending = cf.wait(pending, return_when=cf.FIRST_COMPLETED)
                    for fut in finished:
                        done(fut.result())
                        nxt = next(it, None)
                        if nxt is not None:
                            pending.add(ex.submit(_pump_task, nxt))
    finally:
        _FLEET = None
    return sorted(lines, key=_sort_key)
