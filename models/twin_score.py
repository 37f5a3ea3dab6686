"""The twin's reading of one recording as the fields of a scoring result (``score_twin``).

``models.twin.Twin.identify`` reads a recording's wear through the pump's physics; here its
``WearEstimate`` becomes the ``TWIN_KEYS`` of ``models.results`` (and the speed's fields),
with the tachometer rule of ``models.scoring.score_recording`` and no wear verdict for a
recording the twin cannot explain. Used by ``models.verdict`` and ``models.monitor``.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from features.readers import Recording
from features.speed import tachometer_shaft_hz

from .recording import check_signals as _check_signals
from .results import TWIN_KEYS

__all__ = ["score_twin"]


def score_twin(
    twin: Any,
    signals: Mapping[str, Any],
    fs: float,
    *,
    shaft_hz: float | None = None,
    name: str = "recording",
    tachometer: Any = None,
    pulses_per_rev: int = 1,
) -> dict[str, Any]:
    """The twin's reading of one recording (``models.twin.Twin.identify``) as result fields.

    The shaft speed: ``shaft_hz`` [Hz], else a ``tachometer`` channel (as in
    ``score_recording``), else the twin's estimate.

    Returns the ``TWIN_KEYS`` plus ``shaft_hz``, ``shaft_source``, ``speed_score`` and
    ``warnings``. ``twin_chi2`` is the total ``chi^2 / dof`` (per channel in
    ``twin_chi2_channels``); ``twin_element`` is the most probable change since commissioning
    (``WearEstimate.element``; every hypothesis' probability in
    ``twin_element_probabilities``). A recording the twin cannot explain (``twin_consistent``
    False) gets a warning and no wear verdict: its wear and element fields are None.
    """
    sig = _check_signals(signals, fs, name)
    warnings: list[str] = []
    tacho = shaft_hz is None and tachometer is not None
    if tacho:
        shaft_hz, why = tachometer_shaft_hz(tachometer, fs, pulses_per_rev, signals=sig)
        warnings = list(why)
        tacho = shaft_hz is not None
    shaft = None if shaft_hz is None else float(shaft_hz)
    est = twin.identify(Recording(sig, float(fs), source=name, shaft_hz=shaft))
    out: dict[str, Any] = {
        "wear_factor": est.factor,
        "wear_factor_interval": list(est.interval),
        "twin_grade": est.grade,
        "twin_grade_probability": est.grade_probability,
        "twin_probabilities": dict(est.probabilities),
        "twin_beyond_limit_probability": est.beyond_limit_probability,
        "twin_consistent": est.consistent,
        "twin_chi2": est.chi2_total,
        "twin_element": est.element,
        "twin_element_probability": est.element_probability,
        "twin_element_factor": est.element_factor,
        "twin_element_interval": (
            None if est.element_interval is None else list(est.element_interval)
        ),
        "twin_element_probabilities": dict(est.element_probabilities),
        "twin_chi2_channels": dict(est.chi2),
        "shaft_hz": est.shaft_hz,
        "shaft_source": "tachometer" if tacho else est.shaft_source,
        "speed_score": est.speed_score,
        "warnings": warnings + list(est.warnings),
    }
    if not est.consistent:
        for k in TWIN_KEYS:
            if k not in ("twin_consistent", "twin_chi2"):  # the verdict's fields
                out[k] = None
        out["warnings"].append("twin: no wear verdict for a recording it cannot explain")
    return out
