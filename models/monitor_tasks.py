"""The work of following a pump, one file per task: hours, verdicts, change, worker processes.

``models.monitor.monitor`` builds a ``_Context`` and runs ``_task`` on every file
(``_run``: in forked workers when ``workers > 1``, the context inherited rather than sent).
A task reads the file's recordings, gives each its hours (a sidecar table read by
``read_hours``, else the recording's ``hours``, else the file's timestamp), its verdicts
(``models.score_recording``, ``models.twin_score.score_twin``) and its change since
commissioning (``models.change.ChangeDetector.score``); a failure is that recording's
``Reading.error``, never the others'.
"""

from __future__ import annotations

import concurrent.futures as cf
import csv
import math
import os
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from simulate.support import process_pool

from .change import ChangeDetector
from .monitor_result import Reading
from .results import TWIN_KEYS

__all__ = ["HOURS_SOURCES", "read_hours"]

#: Where the hours of a recording came from, in order of precedence.
HOURS_SOURCES = ("sidecar", "column", "timestamp")


def read_hours(path: str | os.PathLike) -> dict[str, float]:
    """A sidecar table ``file,hours`` (CSV with a header): file name or path -> hours [h].

    ``ValueError`` naming the file and line for a missing column, a value that is not a
    number of hours >= 0, or a file listed twice.
    """
    path = Path(path)
    try:
        with path.open(newline="", encoding="utf-8") as fh:
            rows = list(csv.DictReader(fh))
            names = set(rows[0]) if rows else set()
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise ValueError(f"{path}: cannot read the hours table ({exc})") from None
    if not rows or not {"file", "hours"} <= names:
        raise ValueError(f"{path}: the hours table needs a header with the columns file,hours")
    out: dict[str, float] = {}
    for i, row in enumerate(rows, start=2):
        name = (row.get("file") or "").strip()
        try:
            h = float(row.get("hours") or "")
        except ValueError:
            h = math.nan
        if not name or not (math.isfinite(h) and h >= 0):
            raise ValueError(f"{path}, line {i}: need a file and its hours >= 0, got {row}")
        if name in out:
            raise ValueError(f"{path}, line {i}: {name} is listed twice")
        out[name] = h
    return out


@dataclass
class _Context:
    """What every task needs (inherited by forked workers, never written to disk)."""

    files: list[Path]
    read: Callable[[Path], Iterable[Any]]
    twin: Any = None
    bundles: Sequence[Any] = ()
    detector: ChangeDetector | None = None
    baseline: Any = None
    shaft_hz: float | None = None
    sidecar: Mapping[str, float] | None = None
    t0: float | None = None
    speeds: dict[tuple[str, str | None], float] = field(default_factory=dict)
    pulses_per_rev: int = 1


_CTX: _Context | None = None


def _hours(path: Path, rec: Any, ctx: _Context) -> tuple[float | None, str | None, list[str]]:
    rid = rec.metadata.get("recording_id") if hasattr(rec, "metadata") else None
    if ctx.sidecar:
        for key in (str(path), path.name, str(rid)):
            if key in ctx.sidecar:
                return ctx.sidecar[key], "sidecar", []
    v = rec.metadata.get("hours") if hasattr(rec, "metadata") else None
    if isinstance(v, int | float) and math.isfinite(v):
        return float(v), "column", []
    warn = [f"{path.name} is not in the hours table: its timestamp used"] if ctx.sidecar else []
    return (os.stat(path).st_mtime - (ctx.t0 or 0.0)) / 3600.0, "timestamp", warn


def _scores(rec: Any, ctx: _Context, name: str) -> tuple[dict[str, Any], list[str]]:
    from .scoring import score_recording
    from .twin_score import score_twin

    out: dict[str, Any] = {}
    warnings: list[str] = []
    if ctx.bundles:
        base = ctx.baseline
        res = score_recording(
            list(ctx.bundles),
            rec.channels,
            rec.fs,
            shaft_hz=ctx.shaft_hz,
            baseline=None if base is None else base.channels,
            baseline_fs=None if base is None else base.fs,
            name=name,
            tachometer=getattr(rec, "tachometer", None),
            pulses_per_rev=ctx.pulses_per_rev,
        ).to_dict()
        warnings += res.pop("warnings")
        out |= res
    if ctx.twin is not None:
        tw = score_twin(
            ctx.twin,
            rec.channels,
            rec.fs,
            shaft_hz=ctx.shaft_hz,
            name=name,
            tachometer=getattr(rec, "tachometer", None),
            pulses_per_rev=ctx.pulses_per_rev,
        )
        out |= {k: tw[k] for k in TWIN_KEYS}
        if not ctx.bundles:
            out |= {k: tw[k] for k in ("shaft_hz", "shaft_source", "speed_score")}
        warnings += tw["warnings"]
    return out, warnings


def _task(index: int, phase: str) -> list[Reading]:
    """Read file ``index`` and score each of its recordings (``phase``: "scores", "change" or
    "all"); a failure is that recording's (or file's) error, never the others'."""
    ctx = _CTX
    assert ctx is not None
    path = ctx.files[index]
    out: list[Reading] = []
    try:
        for rec in ctx.read(path):
            rid = rec.metadata.get("recording_id")
            rid = rid if isinstance(rid, str) else None
            name = str(path) if rid is None else f"{path} [{rid}]"
            hours, source, warns = _hours(path, rec, ctx)
            try:
                scores: dict[str, Any] = {}
                change = None
                if phase in ("scores", "all"):
                    scores, w = _scores(rec, ctx, name)
                    warns += w
                if phase in ("change", "all") and ctx.detector is not None:
                    # The speed the twin or the models measured, when they did (~1e-9).
                    measured = scores.get("shaft_source") in ("estimated", "tachometer")
                    known = scores.get("shaft_hz") if measured else None
                    known = known or ctx.speeds.get((str(path), rid))
                    change = ctx.detector.score(
                        rec,
                        shaft_hz=known or ctx.shaft_hz,
                        name=name,
                        exact=known is not None,
                    )
                out.append(
                    Reading(
                        str(path),
                        rid,
                        hours,
                        source,
                        "later",
                        change,
                        scores,
                        tuple(list(rec.warnings) + warns),
                    )
                )
            except (ValueError, MemoryError) as exc:
                out.append(Reading(str(path), rid, hours, source, error=_one_line(exc)))
    except (ValueError, MemoryError, OSError) as exc:
        out.append(Reading(str(path), None, None, None, error=_one_line(exc)))
    return out


def _one_line(exc: BaseException) -> str:
    if isinstance(exc, MemoryError):
        return "not enough memory to read or score it (MemoryError)"
    return " ".join(str(exc).split()) or type(exc).__name__


def _run(ctx: _Context, phase: str, workers: int) -> list[list[Reading]]:
    """``_task`` for every file, in file order; in ``workers`` forked processes when > 1."""
    global _CTX
    _CTX = ctx
    n = len(ctx.files)
    try:
        if workers <= 1 or n <= 1:
            return [_task(i, phase) for i in range(n)]
        # fork: the workers inherit the context (twin, models, detector) instead of
        # unpickling it per task; each returns only its readings.
        with process_pool(min(workers, n), start_method="fork") as ex:
            futures = [ex.submit(_task, i, phase) for i in range(n)]
            cf.wait(futures)
            return [f.result() for f in futures]
    finally:
        _CTX = None
