"""One pump over its life: each recording's verdicts in time order, the wear trend, the time left.

``monitor(files, read, twin=..., baselines=..., bundles=...) -> MonitorResult`` is the library
behind ``python -m pipelines.monitor``; ``monitor_fleet`` runs it for many pumps in parallel.

* **Hours** of each recording [h]: from a sidecar table ``file,hours`` (``read_hours``), else
  the recording's own ``hours`` (a column of a history dataset), else the file's timestamp
  (hours since the earliest file of the pump).
* **Verdicts**: the twin's wear reading (``models.twin_score.score_twin``: factor, 90 %
  interval, grade, consistency), the models' (``models.score_recording``) where given, and
  the change since commissioning (``models.change.ChangeDetector``) against the given
  commissioning recordings, or else against the earliest recording(s) of the pump.
* **Trend and forecast** (``models.forecast.forecast_limit``): the consistent wear readings
  (the twin's, else a severity model's) in time, and the hours left until the limit with a
  90 % interval, or none with the reason.

Recordings are read and scored in worker processes (``simulate.support.process_pool``), one
file per task, so the memory holds one recording per worker; the results are small.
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

from .change import CHANGE_KEYS, ChangeDetector, ChangeResult
from .forecast import Forecast, forecast_limit
from .results import TWIN_KEYS

__all__ = ["MonitorResult", "Reading", "monitor", "read_hours"]

#: Where the hours of a recording came from, in order of precedence.
HOURS_SOURCES = ("sidecar", "column", "timestamp")


@dataclass(frozen=True)
class Reading:
    """One recording of the pump: its hours, role and verdicts (``to_dict()`` for JSON).

    ``role`` is ``"commissioning"`` for the recordings the change detector was fitted to
    (their change fields are None) and ``"later"`` otherwise; ``scores`` holds the twin's
    (``TWIN_KEYS``) and the models' result fields where given.
    """

    file: str
    recording_id: str | None
    hours: float | None
    hours_source: str | None
    role: str = "later"
    change: ChangeResult | None = None
    scores: dict[str, Any] = field(default_factory=dict)
    warnings: tuple[str, ...] = ()
    error: str | None = None

    def wear(self) -> tuple[float, tuple[float, float]] | None:
        """The wear reading of the trend: the twin's factor and interval, else a severity
        model's (a reading at its limit as the interval ``[lo, inf)``), else None."""
        s = self.scores
        if s.get("wear_factor") is not None and s.get("wear_factor_interval"):
            lo, hi = s["wear_factor_interval"]
            return float(s["wear_factor"]), (float(lo), float(hi))
        if s.get("severity_interval") and (s.get("severity") or s.get("severity_at_limit")):
            lo, hi = s["severity_interval"]
            return float(s.get("severity") or lo), (float(lo), float(hi))
        return None

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "file": self.file,
            "recording_id": self.recording_id,
            "hours": self.hours,
            "hours_source": self.hours_source,
            "role": self.role,
        }
        ch = self.change
        out |= {k: None if ch is None else getattr(ch, k) for k in CHANGE_KEYS}
        out["changed_most"] = None if ch is None else [c.to_dict() for c in ch.changed_most]
        out |= dict(self.scores)
        out["warnings"] = list(self.warnings) + ([] if ch is None else list(ch.warnings))
        out["error"] = self.error
        return out


@dataclass(frozen=True)
class MonitorResult:
    """A pump's recordings in time order, its forecast and what it is (``monitor``)."""

    pump: dict[str, Any]
    readings: tuple[Reading, ...]
    forecast: Forecast

    def to_dict(self) -> dict[str, Any]:
        """``{"recordings": [...], "forecast": {...}, "pump": {...}}`` (pipelines.monitor)."""
        return {
            "recordings": [r.to_dict() for r in self.readings],
            "forecast": self.forecast.to_dict(),
            "pump": dict(self.pump),
        }

    def summary(self) -> dict[str, Any]:
        """One line of a fleet's table: the last reading's state and the time left."""
        ok = [r for r in self.readings if r.error is None and r.role == "later"]
        last = ok[-1] if ok else None
        wear = next((r.wear() for r in reversed(ok) if r.wear() is not None), None)
        fc = self.forecast
        return {
            "pump": self.pump.get("name"),
            "recordings": len(self.readings),
            "failed": sum(r.error is not None for r in self.readings),
            "last_hours": None if last is None else last.hours,
            "wear_factor": None if wear is None else wear[0],
            "wear_factor_interval": None if wear is None else list(wear[1]),
            "changed": None if last is None or last.change is None else last.change.changed,
            "change_p_value": None
            if last is None or last.change is None
            else last.change.change_p_value,
            "hours_to_limit": fc.hours_to_limit,
            "interval": None if fc.interval is None else list(fc.interval),
            "reason": fc.reason,
            "error": None,
        }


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


def monitor(
    files: Sequence[str | os.PathLike],
    read: Callable[[Path], Iterable[Any]],
    *,
    twin: Any = None,
    baselines: Sequence[Any] = (),
    bundles: Sequence[Any] = (),
    hours: Mapping[str, float] | None = None,
    shaft_hz: float | None = None,
    workers: int = 1,
    name: str = "pump",
    false_alarm: float = 0.01,
    pulses_per_rev: int = 1,
) -> MonitorResult:
    """Follow one pump: every recording's verdicts in time order, the trend, the forecast.

    Parameters
    ----------
    files : sequence of path
        The pump's recording files (a dataset shard holds several recordings).
    read : callable
        ``read(path)`` -> iterable of ``features.Recording`` (``features.readers.
        read_recordings`` with the reading options bound).
    twin : models.twin.Twin, optional
        The pump's twin: the wear factor of each recording, hence the forecast.
    baselines : sequence of Recording
        The commissioning recordings of the change detector; default the recording(s)
        with the fewest hours.
    bundles : sequence of ModelBundle
        Models to score with as well (``models.load_bundle``); a severity model gives
        the trend when there is no twin.
    hours : mapping of str to float, optional
        A sidecar table (``read_hours``): file name, path or recording id -> hours [h].
    shaft_hz : float, optional
        Starting value of the shaft speed [Hz] (the change detector refines it).
    workers : int
        Worker processes for the recordings.
    name : str
        The pump, in the result.
    false_alarm : float
        Of the change detector [1].
    pulses_per_rev : int
        Of a tachometer channel in the recordings [1] (read when ``shaft_hz`` is None).
    """
    if twin is None and not baselines and not bundles:
        raise ValueError("monitor: give the pump's twin, its commissioning recording(s) or models")
    paths = [Path(f) for f in files]
    if not paths:
        raise ValueError("monitor: no recording given")
    stamps = [p.stat().st_mtime for p in paths if p.exists()]
    stamps += [os.stat(b.source).st_mtime for b in baselines if os.path.exists(str(b.source))]
    if twin is not None or bundles:
        from . import scoring, twin_score  # noqa: F401 - imported once, before the workers fork
    comb = 7  # without a speed, the piston comb of the pump this toolkit is for
    detector = None
    if baselines:
        detector = ChangeDetector(false_alarm, comb_order=comb).fit(
            list(baselines), shaft_hz=shaft_hz
        )
    ctx = _Context(
        paths,
        read,
        twin,
        tuple(bundles),
        detector,
        baselines[0] if baselines else None,
        shaft_hz,
        hours,
        min(stamps) if stamps else None,
        pulses_per_rev=int(pulses_per_rev),
    )
    phase = "all" if detector is not None else "scores"
    readings = [r for group in _run(ctx, phase, workers) for r in group]
    commissioning: list[str] = [str(b.source) for b in baselines]
    notes: list[str] = []
    if detector is None:  # the earliest recording(s) are the commissioning ones
        readings, commissioning, notes = _commission_from_earliest(
            readings, ctx, ChangeDetector(false_alarm, comb_order=comb), workers
        )
    readings.sort(
        key=lambda r: (math.inf if r.hours is None else r.hours, r.file, r.recording_id or "")
    )
    limit, top, source = _limits(twin, bundles)
    pump = {
        "name": name,
        "recordings": len(readings),
        "commissioning": commissioning,
        "wear_source": source,
        "limit_factor": limit,
        "max_factor": None if top is None or not math.isfinite(top) else top,
        "grades": None
        if twin is None
        else [{"name": g.name, "low": g.low, "high": g.high} for g in twin.grades],
        "hours_sources": sorted({r.hours_source for r in readings if r.hours_source}),
        "warnings": notes,
    }
    return MonitorResult(pump, tuple(readings), _forecast(readings, limit, top))


def _commission_from_earliest(
    readings: list[Reading], ctx: _Context, detector: ChangeDetector, workers: int
) -> tuple[list[Reading], list[str], list[str]]:
    """With no commissioning recording given, the earliest readable one(s) are: ``detector``
    fitted on them, every later reading's change against it. Returns the readings with
    their role and change, the commissioning files and the notes."""
    ok = [r for r in readings if r.error is None and r.hours is not None]
    if not ok:
        return readings, [], []
    notes: list[str] = []
    first = min(float(r.hours) for r in ok if r.hours is not None)
    refs = [r for r in ok if r.hours == first]
    try:
        ctx.detector = detector.fit(_recordings_of(refs, ctx.read), shaft_hz=ctx.shaft_hz)
    except ValueError as exc:
        notes.append(f"no change since commissioning: {_one_line(exc)}")
    changes = {}
    ctx.speeds = {
        (r.file, r.recording_id): r.scores["shaft_hz"]
        for r in readings
        if r.scores.get("shaft_hz") and r.scores.get("shaft_source") in ("estimated", "tachometer")
    }
    if ctx.detector is not None:
        changes = {
            (r.file, r.recording_id): r.change for g in _run(ctx, "change", workers) for r in g
        }
    keys = {(r.file, r.recording_id) for r in refs}
    out = [
        _with(
            r,
            "commissioning" if (r.file, r.recording_id) in keys else "later",
            None if (r.file, r.recording_id) in keys else changes.get((r.file, r.recording_id)),
        )
        for r in readings
    ]
    commissioning = [
        r.file if r.recording_id is None else f"{r.file} [{r.recording_id}]" for r in refs
    ]
    return out, commissioning, notes


def _forecast(readings: Sequence[Reading], limit: float | None, top: float | None) -> Forecast:
    """The forecast of the hours to ``limit`` from the readings' wear, or none with the reason."""
    if limit is None:
        return Forecast(
            None,
            None,
            None,
            "none",
            reason=(
                "no wear factor to forecast from: give the pump's twin (--twin) or a severity model"
            ),
        )
    wear: list[tuple[float, float, tuple[float, float]]] = []
    for r in readings:
        w = r.wear()
        if r.error is None and w is not None and r.hours is not None:
            wear.append((r.hours, *w))
    return forecast_limit(
        [w[0] for w in wear], [w[1] for w in wear], [w[2] for w in wear], limit, max_factor=top
    )


def _with(r: Reading, role: str, change: ChangeResult | None) -> Reading:
    return Reading(
        r.file, r.recording_id, r.hours, r.hours_source, role, change, r.scores, r.warnings, r.error
    )


def _recordings_of(refs: Sequence[Reading], read: Callable[[Path], Iterable[Any]]) -> list[Any]:
    """The recordings of these readings, read again (only the commissioning ones)."""
    out = []
    for path in dict.fromkeys(r.file for r in refs):
        want = {r.recording_id for r in refs if r.file == path}
        for rec in read(Path(path)):
            rid = rec.metadata.get("recording_id")
            if (rid if isinstance(rid, str) else None) in want:
                out.append(rec)
    return out


def _limits(twin: Any, bundles: Sequence[Any]) -> tuple[float | None, float | None, str | None]:
    """(limit factor, top of the range, what gives the wear readings)."""
    if twin is not None and twin.limit_factor is not None:
        return float(twin.limit_factor), float(twin.max_factor), "twin"
    for b in bundles:
        if b.metadata.get("target") == "severity" and b.metadata.get("limit_factor"):
            return float(b.metadata["limit_factor"]), math.inf, "severity model"
    return None, None, None
