"""Score one recording with saved models: windows, probability averaging, OOD flag, warnings.

``score_recording`` is the library behind ``pipelines.score``. Given one or more
loaded model files (``models.load_bundle``: one target each, possibly several
feature variants) and a recording as channel arrays [m/s^2] at ``fs`` [Hz]:

1. **Variant.** With a healthy ``baseline`` recording of the same pump and a
   ``baseline`` variant in the file, that variant is used (a model trained with
   ``baseline_match="other_op"`` takes the baseline to be at another operating point
   than the recording, its speed estimated from its own signal); otherwise the
   ``scale_free`` variant (the simulator's absolute levels need not match a real
   casing; a warning says so), and only failing that ``plain`` (with a warning).
2. **Channels.** A variant needs every channel it was trained on. A recording that
   lacks one for every variant of a model is an error (``ValueError`` naming the
   channels), not "out of distribution"; a baseline recording lacking one only rules
   out the ``baseline`` variant (a warning says so).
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
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from features.readers import Recording
from features.speed import resolve_shaft_hz, tachometer_shaft_hz

from .guards import check_bundles
from .metrics import severity_reading
from .ood import model_features, row_scores
from .persist import ModelBundle
from .recording import check_signals as _check_signals
from .recording import scale_exponent
from .recording import window_table as _window_table
from .results import RESULT_KEYS, TWIN_KEYS, ScoreResult

__all__ = ["score_recording", "score_twin"]


_VARIANT_ORDER = ("baseline", "scale_free", "plain")


def _target_of(info: Mapping, metadata: Mapping) -> str:
    if metadata.get("target") in ("grade", "beyond_limit", "severity"):
        return str(metadata["target"])
    if info.get("kind") == "regressor":
        return "severity"
    labels = info.get("labels") or []
    return "beyond_limit" if labels and all(isinstance(v, bool) for v in labels) else "grade"


def _candidates(
    bundle: ModelBundle,
    available: set[str],
    base_available: set[str] | None,
    only: Sequence[str] | None = None,
) -> tuple[list[tuple[str, str | None]], list[str], list[str]]:
    """Usable variants in order of preference, each with the warning its use implies.

    Returns ``([(variant, warning or None), ...], general warnings, missing channels of
    the preferred variant)``. Order: ``baseline`` (only with a baseline recording that
    has its channels), ``scale_free``, ``plain``; a variant needing a channel the
    recording lacks is skipped. ``base_available`` is None without a baseline recording.
    """
    has_baseline = base_available is not None
    comps = bundle.metadata["components"]
    names = list(bundle.variants) or ["model"]
    order = [v for v in _VARIANT_ORDER if v in names] + [
        v for v in names if v not in _VARIANT_ORDER
    ]
    if not has_baseline:
        order = [v for v in order if v != "baseline"] or order
    if only is not None:
        order = [v for v in order if v in only]
    general: list[str] = []
    if has_baseline and "baseline" not in names:
        general.append("baseline recording not used: this model has no baseline variant")
    first_missing: list[str] = []
    usable: list[tuple[str, str | None]] = []
    for v in order:
        need = comps[v].get("channels") or bundle.metadata.get("channels") or []
        missing = [c for c in need if c not in available]
        if missing:
            first_missing = first_missing or missing
            continue
        if v == "baseline":
            if base_available is None:  # no baseline recording
                continue
            lacking = [c for c in need if c not in base_available]
            if lacking:
                general.append(
                    f"baseline recording lacks channel(s) {', '.join(lacking)}: "
                    "baseline features not used"
                )
                continue
        warn = None
        if v == "scale_free" and "baseline" in names and not has_baseline:
            warn = "no baseline recording: scale-free features only"
        elif v == "plain" and bundle.variants:
            warn = "plain features: absolute levels of the simulator need not match a real casing"
        usable.append((v, warn))
    return usable, general, ([] if usable else first_missing)


def _split_model(model: Any, table: pd.DataFrame) -> tuple[Any, Any, np.ndarray]:
    """(final estimator, its input, OOD representation): features are computed once."""
    feats = model_features(model, table)
    if hasattr(model, "steps") and len(model.steps) > 1:
        return model[-1], feats, feats
    return model, table, feats


def _ood_score(ood: Any, feats: np.ndarray) -> float | None:
    """Median over the windows of their OOD scores (None without a detector)."""
    return None if ood is None else float(np.median(row_scores(ood, feats)))


def _baseline_match(model: Any, bundle: ModelBundle) -> str:
    """How the baseline variant ``model`` pairs a recording with its baseline."""
    first = model[0] if hasattr(model, "steps") else model
    match = getattr(first, "baseline_match", None)
    return str(match or bundle.metadata.get("baseline_match") or "same_op")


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


@dataclass(frozen=True)
class _Scored:
    """The recording being scored: checked signals, rates [Hz], speed [Hz] and settings."""

    sig: dict[str, np.ndarray]
    fs: float
    base: dict[str, np.ndarray] | None
    base_fs: float
    shaft_hz: float
    name: str
    use_variants: Sequence[str] | None
    withhold: bool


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


def _usable(
    out: dict[str, Any], bundle: ModelBundle, rec: _Scored
) -> tuple[list[tuple[str, str | None]], str]:
    """The usable variants of a model and its target; a ``ValueError`` when none is."""
    usable, general, missing = _candidates(
        bundle, set(rec.sig), None if rec.base is None else set(rec.base), rec.use_variants
    )
    first = (bundle.variants or ("model",))[0]
    target = _target_of(
        bundle.metadata["components"][usable[0][0] if usable else first], bundle.metadata
    )
    out["warnings"].extend(general)
    if usable:
        return usable, target
    name = rec.name  # this recording cannot be scored: an error, not "out of distribution"
    if missing:
        raise ValueError(
            f"{name}: the {target} model needs channel(s) "
            f"{', '.join(missing)}, which the recording lacks (it has "
            f"{', '.join(rec.sig)}); name the signals after the channels (POINT_AXIS, "
            "e.g. P1_x)"
        )
    if rec.use_variants is not None:
        raise ValueError(
            f"{name}: the {target} model ({bundle.path}) has none of the "
            f"variants {', '.join(rec.use_variants)}"
        )
    raise ValueError(
        f"{name}: the {target} model ({bundle.path}) has only a baseline "
        "variant; give a baseline recording"
    )


def _variant_table(
    out: dict[str, Any], bundle: ModelBundle, rec: _Scored, variant: str, model: Any, info: Any
) -> tuple[pd.DataFrame, np.ndarray]:
    """The windows of the recording (after the baseline's, for that variant) and their rows."""
    sig, base = rec.sig, rec.base
    chans = (
        info.get("channels")
        or bundle.metadata.get("channels")
        or sorted(set(sig) if base is None else set(sig) & set(base))
    )
    duration = bundle.metadata.get("duration")
    # Dimensionless features: the recording at an exact power-of-two scale.
    exponent = scale_exponent({c: sig[c] for c in chans}) if variant == "scale_free" else 0
    # One baseline recording references this one, whatever the training's rule:
    # with "other_op" the recording's windows lie at another operating point.
    other = variant == "baseline" and _baseline_match(model, bundle) == "other_op"
    table = _window_table(
        sig, rec.fs, rec.shaft_hz, duration, chans, rec.name, "test", exponent, int(other)
    )
    n_win = len(table)
    if variant == "baseline":
        assert base is not None  # _candidates offers the baseline variant only with one
        b_hz = (  # a baseline at another operating point has its own speed
            rec.shaft_hz
            if out["shaft_source"] == "given" and not other
            else resolve_shaft_hz(base, rec.base_fs).shaft_hz
        )
        btab = _window_table(
            base, rec.base_fs, b_hz, duration, chans, f"baseline of {rec.name}", "baseline"
        )
        table = pd.concat([btab, table], ignore_index=True)
    out["windows"] = n_win
    return table, np.arange(len(table) - n_win, len(table))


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
                f"{target} model: features cannot be computed at the estimated shaft speed "
                f"{rec.shaft_hz:.4g} Hz (comb score {out['speed_score']:.2f}): {exc}; treated "
                "as out of distribution (give shaft_hz= if the speed is known)"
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
