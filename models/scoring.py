"""Score one recording with saved models: windows, probability averaging, OOD flag, warnings.

``score_recording`` is the library behind ``pipelines.score``. Given one or more
loaded model files (``models.load_bundle``: one target each, possibly several
feature variants) and a recording as channel arrays [m/s^2] at ``fs`` [Hz]:

1. **Variant** and 2. **channels**: which feature variant of each model file can score
   the recording, and the window table it reads (``models.scoring_variants``).
3. **Shaft speed.** Given (``shaft_hz``), else read off a ``tachometer`` channel
   (``features.readers.shaft_hz_from_tachometer``; an unusable one is a warning), else
   estimated from all channels (its comb score is ``speed_score``; below 0.5 a
   warning): ``features.speed.resolve_shaft_hz``, as the twin; ``shaft_source`` says
   which.
4. **Windows.** The recording is cut into consecutive windows of the training
   duration (``metadata["duration"]`` [s]); a recording shorter than one window is
   a ``ValueError``. Each window is kept in float64 with its own mean removed (and,
   for the ``scale_free`` variant, multiplied by an exact power of two), so that a DC
   offset, a gain or the magnitude of the numbers changes nothing. Class
   probabilities (and the log-factor predictions of a severity model) are averaged
   over the windows.
5. **Out of distribution.** The variant's OOD detector scores each window
   (``models.ood``); the recording's ``ood_score`` is the median over windows, and
   non-finite features count as infinitely far. Above 1 the variant is out of
   distribution and the next usable variant is tried (a warning says so); if every
   variant is out, the recording is flagged with the preferred variant's score, and
   (``withhold_when_ood``, default) its grade, severity and ``beyond_limit`` are
   withheld (None) with a warning, so that a recording from another machine is
   never reported as a confident wear grade. When the shaft speed was estimated
   from the signal and the features cannot be computed at that speed (e.g. the
   sampling rate does not cover the model's highest order there), the recording is
   likewise flagged rather than failed; with a given speed that is an error.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from features.speed import resolve_shaft_hz
from simulate.arguments import MARK, ArgumentText

from .guards import check_bundles
from .metrics import severity_reading
from .persist import ModelBundle
from .recording import check_signals as _check_signals
from .results import RESULT_KEYS, ScoreResult
from .scoring_variants import _ood_score, _Scored, _split_model, _usable, _variant_table

__all__ = ["score_recording"]


def _empty() -> dict[str, Any]:
    return {k: None for k in RESULT_KEYS} | {"warnings": [], "ood": False}


def score_recording(
    bundles: ModelBundle | Sequence[ModelBundle],
    signals: Mapping[str, Any],
    fs: float,
    *,
    shaft_hz: float | None = None,
    baseline: Mapping[str, Any] | None = None,
    baseline_fs: float | None = None,
    withhold_when_ood: bool = True,
    name: str = "recording",
    tachometer: Any = None,
    pulses_per_rev: int = 1,
    use_variants: Sequence[str] | None = None,
) -> ScoreResult:
    """Wear grade, severity, ``beyond_limit`` and OOD flag of one recording.

    Parameters
    ----------
    bundles : ModelBundle or sequence of ModelBundle
        Loaded model files (``models.load_bundle``), one target each (from
        ``metadata["target"]``, else inferred from the estimator).
    signals : mapping of str to array_like (N,)
        Acceleration [m/s^2] per channel, named ``<point>_<axis>`` like the training data.
    fs : float
        Sampling rate [Hz].
    shaft_hz : float, optional
        Shaft frequency [Hz]; estimated from the signal when None.
    baseline : mapping of str to array_like, optional
        A recording of the same pump in a known healthy state, same channels [m/s^2].
    baseline_fs : float, optional
        Its sampling rate [Hz] (default ``fs``).
    withhold_when_ood : bool
        Report no wear state for a recording flagged out of distribution.
    name : str
        Name of the recording in error messages.
    tachometer : array_like (N,), optional
        A tachometer channel at ``fs`` [Hz] (pulses), read when ``shaft_hz`` is None.
    pulses_per_rev : int
        Tachometer pulses per revolution [1].
    use_variants : sequence of str, optional
        Use only these feature variants (``["plain"]``: as ``check_baseline`` scores a
        baseline); a model with none of them is an error.

    Returns
    -------
    ScoreResult
        Fields ``RESULT_KEYS`` (``to_dict()`` for JSON): ``grade`` (str or None),
        ``grade_probability``,
        ``probabilities`` (label -> probability), ``severity`` (wear factor [1]; None
        when the prediction is at the limit factor: then ``severity_at_limit`` is True, the
        recording says ">= limit" and cannot tell how far beyond), ``severity_interval``
        ([lo, hi] [1] from the held-out residuals, hi = inf at the limit, or None),
        ``beyond_limit`` (bool), ``beyond_limit_probability``, ``ood_score`` (max over
        models), ``ood`` (bool), ``shaft_hz`` [Hz], ``shaft_source`` ("given",
        "tachometer" or "estimated"), ``speed_score`` (comb score of an estimate, else None),
        ``feature_variant``, ``windows``, ``warnings`` (tuple of str).

    Raises
    ------
    ValueError
        For bad samples (NaN, empty, unequal lengths), a bad ``fs`` or shaft speed, a
        recording shorter than one training window, a channel a model needs, a feature
        extraction failure, or models that ``models.guards.check_bundles`` refuses (two
        for one target, a classifier of one class).
    """
    bundles = [bundles] if isinstance(bundles, ModelBundle) else list(bundles)
    if not bundles:
        raise ValueError("no model to score with")
    check_bundles(bundles)  # one model per target, labels its target can be read from
    sig = _check_signals(signals, fs, name)
    base = (
        _check_signals(baseline, baseline_fs or fs, f"baseline of {name}")
        if baseline is not None
        else None
    )
    out = _empty()
    rec = _Scored(
        sig=sig,
        fs=fs,
        base=base,
        base_fs=baseline_fs or fs,
        shaft_hz=_shaft_speed(out, sig, fs, shaft_hz, tachometer, pulses_per_rev, name),
        name=name,
        use_variants=use_variants,
        withhold=withhold_when_ood,
    )
    ood_scores: list[float] = []
    variants: list[str] = []
    for bundle in bundles:
        _score_bundle(out, bundle, rec, ood_scores, variants)
    out["warnings"] = list(dict.fromkeys(out["warnings"]))  # each warning once
    out["ood_score"] = max(ood_scores) if ood_scores else None
    out["feature_variant"] = (
        variants[0] if len(set(variants)) == 1 else (",".join(dict.fromkeys(variants)) or None)
    )
    interval = out["severity_interval"]
    final: dict[str, Any] = {
        "warnings": tuple(out["warnings"]),
        "severity_interval": None if interval is None else tuple(interval),
    }
    return ScoreResult(**out | final)


def _shaft_speed(
    out: dict[str, Any],
    sig: dict[str, np.ndarray],
    fs: float,
    shaft_hz: float | None,
    tachometer: Any,
    pulses_per_rev: int,
    name: str,
) -> float:
    """The shaft frequency [Hz]: given, else a tachometer's, else estimated (step 3).

    Sets ``out``'s ``shaft_hz``, ``shaft_source``, ``speed_score`` and its warnings.
    """
    speed = resolve_shaft_hz(
        sig, fs, shaft_hz=shaft_hz, tachometer=tachometer, pulses_per_rev=pulses_per_rev, what=name
    )
    out["shaft_hz"], out["shaft_source"], out["speed_score"] = (
        speed.shaft_hz,
        speed.source,
        speed.score,
    )
    out["warnings"].extend(speed.warnings)
    return speed.shaft_hz


def _score_bundle(
    out: dict[str, Any],
    bundle: ModelBundle,
    rec: _Scored,
    ood_scores: list[float],
    variants: list[str],
) -> None:
    """Score with one model file (steps 1, 2, 4, 5): its first variant in distribution,
    else the preferred one flagged; its predictions into ``out``."""
    usable, target = _usable(out, bundle, rec)
    first_flagged = None
    for i, (variant, warn) in enumerate(usable):
        model, ood, info = bundle.get(variant if bundle.variants else None)
        table, rows = _variant_table(out, bundle, rec, variant, model, info)
        try:
            final, inputs, feats = _split_model(model, table)
        except ValueError as exc:
            if out["shaft_source"] != "estimated":
                raise
            # The speed came from the signal itself: a recording whose features cannot
            # be computed at its own estimated speed is unlike the training data.
            out["ood"] = True
            ood_scores.append(math.inf)
            out["warnings"].append(
                ArgumentText(
                    f"{target} model: features cannot be computed at the estimated shaft "
                    f"speed {rec.shaft_hz:.4g} Hz (comb score {out['speed_score']:.2f}): "
                    f"{exc}; treated as out of distribution (give {MARK} if the speed is known)",
                    "shaft_hz",
                )
            )
            return
        score = _ood_score(ood, feats[rows])
        flagged = score is not None and not score <= 1.0
        if flagged and i + 1 < len(usable):
            # Try the next variant; if every variant is out of distribution, the
            # preferred one is reported below.
            first_flagged = first_flagged or (variant, warn, score, final, inputs, rows)
            continue
        if flagged and first_flagged is not None:
            variant, warn, score, final, inputs, rows = first_flagged
        elif first_flagged is not None:
            out["warnings"].append(
                f"{target} model: {first_flagged[0]} features out of "
                f"distribution (score {first_flagged[2]:.3g} > 1); "
                f"used {variant} features"
            )
        if score is not None:
            ood_scores.append(float(score))
        if warn:
            out["warnings"].append(warn)
        variants.append(variant if bundle.variants else bundle.metadata.get("variant", "plain"))
        if flagged:
            out["ood"] = True
            if rec.withhold:
                out["warnings"].append(
                    f"{target} model: out of distribution (score "
                    f"{score:.3g} > 1); wear state not reported"
                )
                return
        _predict_into(out, target, final, inputs, rows, bundle, variant)
        return


def _predict_into(
    out: dict,
    target: str,
    model: Any,
    inputs: Any,
    rows: np.ndarray,
    bundle: ModelBundle,
    variant: str,
) -> None:
    if target == "severity":
        pred = np.asarray(model.predict(inputs), dtype=float)[rows]
        mean_log = float(np.mean(pred))
        band = bundle.metadata.get("severity_interval_log")
        if isinstance(band, Mapping):
            band = band.get(variant)
        out.update(severity_reading(mean_log, bundle.metadata.get("limit_factor"), band))
        return
    proba = np.asarray(model.predict_proba(inputs), dtype=float)[rows].mean(axis=0)
    classes = [v.item() if isinstance(v, np.generic) else v for v in model.classes_]
    if target == "beyond_limit":
        if sorted(map(repr, classes)) != ["False", "True"]:  # check_bundles refuses these
            raise ValueError(
                f"{bundle.path}: beyond_limit classes {classes} are not False and True"
            )
        pos = classes.index(True)
        out["beyond_limit_probability"] = float(proba[pos])
        out["beyond_limit"] = bool(proba[pos] >= 0.5)
        return
    j = int(np.argmax(proba))
    out["grade"] = str(classes[j])
    out["grade_probability"] = float(proba[j])
    out["probabilities"] = {str(c): float(p) for c, p in zip(classes, proba, strict=True)}
