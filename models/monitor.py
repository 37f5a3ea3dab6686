"""One pump over its life: each recording's verdicts in time order, the wear trend, the time left.

``monitor(files, read, twin=..., baselines=..., bundles=...) -> MonitorResult`` is the library
behind ``python -m pipelines.monitor``; ``monitor_fleet`` runs it for many pumps in parallel.

* **Hours** of each recording [h]: from a sidecar table ``file,hours``
  (``models.monitor_tasks.read_hours``), else the recording's own ``hours`` (a column of a
  history dataset), else the file's timestamp (hours since the earliest file of the pump).
* **Verdicts**: the twin's wear reading (``models.twin_score.score_twin``: factor, 90 %
  interval, grade, consistency), the models' (``models.score_recording``) where given, and
  the change since commissioning (``models.change.ChangeDetector``) against the given
  commissioning recordings, or else against the earliest recording(s) of the pump.
* **Trend and forecast** (``models.forecast.forecast_limit``): the consistent wear readings
  (the twin's, else a severity model's) in time, and the hours left until the limit with a
  90 % interval, or none with the reason.

Recordings are read and scored in worker processes (``simulate.support.process_pool``), one
file per task, so the memory holds one recording per worker; the results are small. The
tasks are ``models.monitor_tasks``; the result types (``Reading``, ``MonitorResult``)
``models.monitor_result``. Here: the run, the commissioning recordings when none is given,
the limit and the forecast.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from .change import ChangeDetector
from .change_result import ChangeResult
from .forecast import Forecast, forecast_limit
from .monitor_result import MonitorResult, Reading
from .monitor_tasks import _Context, _one_line, _run

__all__ = ["monitor"]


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
