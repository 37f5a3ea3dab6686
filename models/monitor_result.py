"""What following a pump returns: one ``Reading`` per recording and the ``MonitorResult``.

Built by ``models.monitor.monitor`` (the readings by its worker tasks,
``models.monitor_tasks``); rendered by ``pipelines._render`` and ``pipelines._monitor_plots``
from ``to_dict()``; a fleet's table line is ``MonitorResult.summary()`` (``models.fleet``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from .change_result import CHANGE_KEYS, ChangeResult
from .forecast import Forecast

__all__ = ["MonitorResult", "Reading"]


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
