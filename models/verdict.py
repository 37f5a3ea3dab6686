"""One recording's verdict: the classifiers', the twin's and the change since commissioning.

``assess`` is the library behind ``pipelines.score``: it scores one recording with the
saved models (``models.scoring.score_recording``), reads it with the pump's twin
(``models.twin_score.score_twin``) and compares it with the commissioning recording
(``models.change.ChangeDetector``), whichever are given, and merges the three into one
``Verdict``:

- With models, the twin is given the speed the models used when it was given or read off
  a tachometer (else it estimates its own); its fields (``TWIN_KEYS``) are added.
- Without models, the twin's answer is the verdict: its speed, ``feature_variant``
  ``"twin"`` and, when it explains the recording, its grade, probability, wear factor
  (as ``severity``) and limit probability; ``ood`` is the twin's inconsistency.
- With a change detector its fields (``CHANGE_KEYS``) and the features that changed most
  are added; where there is no wear verdict (out of distribution, or the twin cannot
  explain the recording) a warning says what the model-free detector saw.
- A non-finite ``ood_score`` (features unusable: no finite distance) is reported as None
  with ``ood`` True (JSON has no infinity).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

from .change_result import CHANGE_KEYS
from .results import RESULT_KEYS, TWIN_KEYS

#: The twin's fields a verdict shows (its per-grade probabilities are not).
SHOWN_TWIN_KEYS: tuple[str, ...] = tuple(k for k in TWIN_KEYS if k != "twin_probabilities")


@dataclass(frozen=True)
class Verdict:
    """One recording's merged verdict (read-only).

    Attributes
    ----------
    fields : mapping of str to Any
        ``RESULT_KEYS`` (``models.results.ScoreResult``); with a twin also ``TWIN_KEYS``;
        with a change detector also ``CHANGE_KEYS`` and ``changed_most`` (the three
        features that changed most, ``"P1_x order 7 +3.1 dB"``). ``warnings`` is a list
        of str.
    """

    fields: Mapping[str, Any]

    def __getitem__(self, key: str) -> Any:
        return self.fields[key]

    def to_dict(self) -> dict[str, Any]:
        """The fields as a plain dict (``warnings`` a new list)."""
        out = dict(self.fields)
        out["warnings"] = list(out.get("warnings") or [])
        return out


def recording_label(source: Any, recording_id: Any) -> str:
    """How a recording is named: its file, and its ``recording_id`` in a dataset shard."""
    return str(source) if recording_id is None else f"{source} [{recording_id}]"


def assess(
    recording: Any,
    bundles: Sequence[Any] = (),
    *,
    twin: Any = None,
    detector: Any = None,
    baseline: Any = None,
    shaft_hz: float | None = None,
    pulses_per_rev: int = 1,
) -> Verdict:
    """The verdict of one recording from the models, the twin and the change detector.

    Parameters
    ----------
    recording : features.Recording
        The recording (``channels`` [m/s^2], ``fs`` [Hz], ``tachometer``, ``warnings``,
        ``source`` and ``metadata["recording_id"]`` name it in messages).
    bundles : sequence of ModelBundle
        Loaded model files (``models.load_bundle``), one per target; may be empty.
    twin : models.twin.Twin, optional
        The pump's twin (``models.twin.load_twin``).
    detector : models.change.ChangeDetector, optional
        Fitted to the commissioning recording.
    baseline : features.Recording, optional
        The commissioning recording, for the models' baseline variant.
    shaft_hz : float, optional
        Shaft frequency [Hz] when known (else a tachometer, else estimated).
    pulses_per_rev : int
        Tachometer pulses per revolution [1].

    Returns
    -------
    Verdict

    Raises
    ------
    ValueError
        What ``score_recording`` or ``score_twin`` raise for this recording (bad samples,
        a missing channel, ...); the change detector's failure is a warning instead.
    """
    name = recording_label(recording.source, recording.metadata.get("recording_id"))
    res = _from_models(recording, bundles, baseline, shaft_hz, pulses_per_rev, name)
    if twin is not None:
        if bundles:  # the speed the models used, unless they estimated it themselves
            known = res["shaft_source"] in ("given", "tachometer")
            twin_hz = res["shaft_hz"] if known else None
        else:
            twin_hz = shaft_hz
        _twin_into(res, twin, recording, twin_hz, pulses_per_rev, name, bool(bundles))
    if detector is not None:
        _change_into(res, detector, recording, shaft_hz, name)
    score = res.get("ood_score")
    if isinstance(score, float) and not math.isfinite(score):
        res["ood_score"], res["ood"] = None, True
    return Verdict(MappingProxyType(res))


def _from_models(
    rec: Any,
    bundles: Sequence[Any],
    baseline: Any,
    shaft_hz: float | None,
    pulses_per_rev: int,
    name: str,
) -> dict[str, Any]:
    """The models' fields (``RESULT_KEYS``), the reader's warnings first; None without."""
    if not bundles:  # the twin alone, or only the change detector
        return {k: None for k in RESULT_KEYS} | {"warnings": list(rec.warnings)}
    from .scoring import score_recording

    res = score_recording(
        bundles,
        rec.channels,
        rec.fs,
        shaft_hz=shaft_hz,
        baseline=None if baseline is None else baseline.channels,
        baseline_fs=None if baseline is None else baseline.fs,
        name=name,
        tachometer=rec.tachometer,
        pulses_per_rev=pulses_per_rev,
    ).to_dict()
    res["warnings"] = list(rec.warnings) + list(res.get("warnings") or [])
    return res


def _twin_into(
    res: dict[str, Any],
    twin: Any,
    rec: Any,
    shaft_hz: float | None,
    pulses_per_rev: int,
    name: str,
    has_models: bool,
) -> None:
    """Add the twin's fields to a result (and, without models, its grade and severity)."""
    from .twin_score import score_twin

    tw = score_twin(
        twin,
        rec.channels,
        rec.fs,
        shaft_hz=shaft_hz,
        name=name,
        tachometer=None if has_models else rec.tachometer,
        pulses_per_rev=pulses_per_rev,
    )
    for k in SHOWN_TWIN_KEYS:
        res[k] = tw[k]
    res["warnings"] = list(res.get("warnings") or []) + tw["warnings"]
    if has_models:
        return
    res["shaft_hz"], res["speed_score"] = tw["shaft_hz"], tw["speed_score"]
    res["shaft_source"] = tw["shaft_source"]
    res["feature_variant"] = "twin"
    if tw["twin_consistent"] and tw["twin_grade"] is not None:  # the swash plate's answer
        res["grade"], res["grade_probability"] = tw["twin_grade"], tw["twin_grade_probability"]
        res["probabilities"] = tw["twin_probabilities"]
        res["severity"] = tw["wear_factor"]
        res["severity_interval"] = tw["wear_factor_interval"]
        p = tw["twin_beyond_limit_probability"]
        res["beyond_limit_probability"], res["beyond_limit"] = p, p >= 0.5
    res["ood"] = not tw["twin_consistent"]


def _change_into(
    res: dict[str, Any], detector: Any, rec: Any, shaft_hz: float | None, name: str
) -> None:
    """Add the change since commissioning and say it where it is all there is."""
    try:
        ch = detector.score(rec, shaft_hz=shaft_hz, name=name)
    except ValueError as exc:
        res.update(dict.fromkeys(CHANGE_KEYS))
        res["warnings"] = list(res.get("warnings") or []) + [f"change detector: {exc}"]
        return
    res.update({k: getattr(ch, k) for k in CHANGE_KEYS})
    res["changed_most"] = [
        f"{c.channel} {c.label} {c.change_db:+.1f} dB" for c in ch.changed_most[:3]
    ]
    res["warnings"] = list(res.get("warnings") or []) + [
        f"change detector: {w}" for w in ch.warnings
    ]
    if res.get("ood") or res.get("twin_consistent") is False:
        res["warnings"].append(
            "no wear verdict; since commissioning (model-free): "
            + ("changed" if ch.changed else "no change")
            + f" (p = {ch.change_p_value:.2g})"
        )


def commissioning(
    baseline: Any,
    bundles: Sequence[Any] = (),
    *,
    twin: Any = None,
    shaft_hz: float | None = None,
    pulses_per_rev: int = 1,
    name: str = "baseline",
) -> tuple[Any, list[str]]:
    """The change detector of a commissioning recording, and what every verdict says of it.

    Parameters
    ----------
    baseline : features.Recording
        The pump's commissioning recording.
    bundles : sequence of ModelBundle
        The models it will serve as the baseline variant's reference (checked with
        ``models.guards.check_baseline``; one they cannot read is said by each verdict).
    twin : models.twin.Twin, optional
        The pump's twin: with models or a twin, a recording too short for the change
        detector is a warning, not an error.
    shaft_hz : float, optional
        Shaft frequency [Hz] when known; else the piston comb gives it.
    pulses_per_rev : int
        Tachometer pulses per revolution [1].
    name : str
        The recording's name in messages.

    Returns
    -------
    detector : models.change.ChangeDetector or None
        Fitted to ``baseline`` (comb order 7); None when it cannot be.
    warnings : list of str
        Added to every verdict scored against this baseline.

    Raises
    ------
    ValueError
        The change detector cannot be fitted and is all there is (no models, no twin).
    """
    from .change import ChangeDetector
    from .guards import check_baseline

    warnings: list[str] = []
    if bundles:
        try:
            warnings = check_baseline(
                bundles,
                baseline.channels,
                baseline.fs,
                name=name,
                shaft_hz=shaft_hz,
                tachometer=baseline.tachometer,
                pulses_per_rev=pulses_per_rev,
            )
        except ValueError:  # a baseline the models cannot read: each result says why
            warnings = []
    # Without a speed the pump's piston comb gives the commissioning speed, as for the models.
    try:
        detector = ChangeDetector(comb_order=7).fit(baseline, shaft_hz=shaft_hz)
    except ValueError as exc:  # too short for a null of its own: the models still score
        if not bundles and twin is None:
            raise
        return None, [*warnings, f"no model-free change since commissioning: {exc}"]
    return detector, warnings
