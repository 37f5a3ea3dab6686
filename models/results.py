"""What scoring a recording returns: ``ScoreResult`` (``models.score_recording``) and
the names of the fields the twin adds (``models.twin_score.score_twin``)."""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any


@dataclass(frozen=True)
class ScoreResult:
    """The reading of one recording (``score_recording``); ``to_dict()`` for JSON.

    Attributes
    ----------
    grade : str or None
        The most probable wear grade (None: no grade model, or withheld).
    grade_probability : float or None
        Its probability [1].
    probabilities : dict of str to float, or None
        Every grade's probability [1].
    severity : float or None
        Wear factor [1]; None at the limit factor (``severity_at_limit``).
    severity_at_limit : bool or None
        The prediction is at the limit factor: the recording reads ``>= limit``.
    severity_interval : tuple (lo, hi) or None
        The 90 % interval of the factor [1] from the held-out residuals (hi = inf at
        the limit).
    beyond_limit : bool or None
        Whether the wear is beyond the limit trajectory.
    beyond_limit_probability : float or None
        Its probability [1].
    ood_score : float or None
        The out-of-distribution score (max over models; > 1: out) [1].
    ood : bool
        Flagged out of distribution.
    shaft_hz : float
        Shaft frequency [Hz].
    shaft_source : str
        ``"given"``, ``"tachometer"`` or ``"estimated"``.
    speed_score : float or None
        Comb score of an estimated speed [1].
    feature_variant : str or None
        The feature variant(s) used.
    windows : int or None
        Windows the recording was cut into.
    warnings : tuple of str
        What the reader should know, each once.
    """

    grade: str | None = None
    grade_probability: float | None = None
    probabilities: dict[str, float] | None = None
    severity: float | None = None
    severity_at_limit: bool | None = None
    severity_interval: tuple[float, float] | None = None
    beyond_limit: bool | None = None
    beyond_limit_probability: float | None = None
    ood_score: float | None = None
    ood: bool = False
    shaft_hz: float | None = None
    shaft_source: str | None = None
    speed_score: float | None = None
    feature_variant: str | None = None
    windows: int | None = None
    warnings: tuple[str, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        """The result as a dict of ``RESULT_KEYS`` (lists for the interval and warnings)."""
        out = {f.name: getattr(self, f.name) for f in fields(self)}
        out["probabilities"] = None if self.probabilities is None else dict(self.probabilities)
        interval = self.severity_interval
        out["severity_interval"] = None if interval is None else list(interval)
        out["warnings"] = list(self.warnings)
        return out


#: Fields of ``ScoreResult`` (the keys of its ``to_dict()``), in order.
RESULT_KEYS: tuple[str, ...] = tuple(f.name for f in fields(ScoreResult))
#: Keys that ``models.twin_score.score_twin`` adds to a result.
TWIN_KEYS: tuple[str, ...] = (
    "wear_factor",
    "wear_factor_interval",
    "twin_grade",
    "twin_grade_probability",
    "twin_probabilities",
    "twin_beyond_limit_probability",
    "twin_consistent",
    "twin_chi2",
    "twin_element",
    "twin_element_probability",
    "twin_element_factor",
    "twin_element_interval",
)
