"""Score one recording with saved models: windows, probability averaging, OOD flag, warnings.

``score_recording`` is the library behind ``pipelines.score``. Given one or more
loaded model files (``models.load_bundle``: one target each, possibly several
feature variants) and a recording as channel arrays [m/s^2] at ``fs`` [Hz]:

1. **Variant.** With a healthy ``baseline`` recording of the same pump and a
   ``baseline`` variant in the file, that variant is used; otherwise the
   ``scale_free`` variant (the simulator's absolute levels need not match a real
   casing; a warning says so), and only failing that ``plain`` (with a warning).
2. **Channels.** A variant needs every channel it was trained on. A recording that
   lacks one for every variant of a model is an error (``ValueError`` naming the
   channels), not "out of distribution"; a baseline recording lacking one only rules
   out the ``baseline`` variant (a warning says so).
3. **Shaft speed.** Given (``shaft_hz``), else read off a ``tachometer`` channel
   (``features.readers.shaft_hz_from_tachometer``; an unusable one is a warning), else
   estimated from all channels with
   ``features.estimate_shaft_hz`` (its comb score is ``speed_score``; below 0.5 a
   warning), over the middle ``SPEED_MAX_SAMPLES`` samples of a longer recording;
   ``shaft_source`` says which.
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
from dataclasses import dataclass, fields
from typing import Any

import numpy as np
import pandas as pd

from .evaluation import severity_reading
from .guards import check_bundles
from .ood import model_features, row_scores
from .persist import ModelBundle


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
#: Comb score of an estimated shaft speed below which a warning is given [1].
SPEED_SCORE_WARNING = 0.5
#: Samples per channel the shaft speed is estimated from at most: the middle of a longer
#: recording (6.6 s at 20 kHz; the comb search costs memory and time in proportion to
#: the length, and the speed of a steady pump needs no more).
SPEED_MAX_SAMPLES = 1 << 17
_VARIANT_ORDER = ("baseline", "scale_free", "plain")


def _check_signals(signals: Mapping[str, Any], fs: float, what: str) -> dict[str, np.ndarray]:
    if not (isinstance(fs, int | float) and math.isfinite(fs) and fs > 0):
        raise ValueError(f"{what}: fs must be a positive sampling rate [Hz], got {fs!r}")
    out = {}
    for name, x in signals.items():
        a = np.asarray(x, dtype=float).ravel()
        if a.size == 0:
            raise ValueError(f"{what}, channel {name}: no samples")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"{what}, channel {name}: NaN or infinite samples")
        out[str(name)] = a
    if not out:
        raise ValueError(f"{what}: no channels")
    n = {a.size for a in out.values()}
    if len(n) > 1:
        raise ValueError(f"{what}: channels have different lengths {sorted(n)}")
    return out


def estimate_shaft_hz(signals: np.ndarray, fs: float, *, n_pistons: int = 7) -> tuple[float, float]:
    """Shaft frequency [Hz] from acceleration ``signals`` (C, N) at ``fs`` [Hz], and its score.

    ``features.estimate_shaft_hz``: the comb of piston orders; the score is near 1
    for a clear axial-piston comb and near 0 without one.
    """
    from features import estimate_shaft_hz as estimate

    x = np.atleast_2d(np.asarray(signals, dtype=float))
    peak = float(np.max(np.abs(x))) if x.size else 0.0
    if peak > 0 and math.isfinite(peak):  # an exact power of two: the estimate is scale-free
        x = np.ldexp(x, -int(np.frexp(peak)[1]))
    est = estimate(x, fs, n_pistons=n_pistons)
    return float(est.shaft_hz), float(est.score)


def tachometer_speed(
    tachometer: Any, fs: float, pulses_per_rev: int = 1
) -> tuple[float | None, list[str]]:
    """Shaft frequency [Hz] read off a tachometer channel, or None and why not.

    ``features.readers.shaft_hz_from_tachometer``; a channel it cannot read (too few
    pulses, no edges) gives None and a warning, and the speed is then estimated.
    """
    if tachometer is None:
        return None, []
    from features.readers import shaft_hz_from_tachometer

    try:
        return shaft_hz_from_tachometer(tachometer, fs, pulses_per_rev), []
    except ValueError as exc:
        return None, [f"tachometer channel unusable ({exc}); speed estimated"]


def _excerpt(signals: Mapping[str, np.ndarray]) -> np.ndarray:
    """The channels (C, n) over the middle ``SPEED_MAX_SAMPLES`` samples (all if fewer)."""
    n = next(iter(signals.values())).size
    a = max(0, (n - SPEED_MAX_SAMPLES) // 2)
    return np.stack([v[a : a + SPEED_MAX_SAMPLES] for v in signals.values()])


def _target_of(info: Mapping, metadata: Mapping) -> str:
    if metadata.get("target") in ("grade", "beyond_limit", "severity"):
        return str(metadata["target"])
    if info.get("kind") == "regressor":
        return "severity"
    labels = info.get("labels") or []
    return "beyond_limit" if labels and all(isinstance(v, bool) for v in labels) else "grade"


def _candidates(
    bundle: ModelBundle, available: set[str], base_available: set[str] | None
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
            if not has_baseline:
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


def scale_exponent(signals: Mapping[str, np.ndarray]) -> int:
    """``e`` with ``max |x| 2^-e`` in [0.5, 1): the exact power-of-two scale of a recording.

    Multiplying by ``2^-e`` (``np.ldexp``) is exact in binary floating point, so
    dimensionless features of the scaled windows are those of the recording itself, at
    any magnitude float64 can hold (no overflow in squares or spectra).
    """
    peak = max((float(np.max(np.abs(a))) for a in signals.values()), default=0.0)
    return int(np.frexp(peak)[1]) if peak > 0 and math.isfinite(peak) else 0


def _window_table(
    signals: Mapping[str, np.ndarray],
    fs: float,
    shaft_hz: float,
    duration: float | None,
    channels: Sequence[str],
    what: str,
    role: str,
    exponent: int = 0,
) -> pd.DataFrame:
    """Consecutive windows of the training duration, one row each, in float64.

    Each window is multiplied by ``2^-exponent`` (exact) and its own mean is removed, in
    float64, before anything else sees it: a DC offset, a large magnitude or a storage in
    other units loses nothing (a cast to float32 first would round a small signal on a
    large offset away, and turn values beyond 3.4e38 into infinities).
    """
    n = next(iter(signals.values())).size
    w = n if duration is None else int(round(duration * fs))
    if w < 1 or n < w:
        raise ValueError(
            f"{what}: {n / fs:.4g} s is shorter than one window of the model's "
            f"training duration ({w / fs:.4g} s)"
        )
    k = n // w

    def window(x: np.ndarray) -> np.ndarray:
        x = np.ldexp(x, -exponent) if exponent else np.array(x, dtype=np.float64)
        x -= x.mean()
        return x

    rows = {c: [window(signals[c][i * w : (i + 1) * w]) for i in range(k)] for c in channels}
    # One pump (unit 0) at one condition: the baseline windows (role "baseline", the pump
    # as commissioned) are the references of the baseline variant's features.
    return pd.DataFrame(
        {
            "recording_id": [f"{what} window {i}" for i in range(k)],
            "unit_id": 0,
            "operating_point": 0,
            "grade_index": 0 if role == "baseline" else 1,
            "role": role,
            "fs": float(fs),
            "omega": 2 * math.pi * shaft_hz,
            **rows,
            "duration": w / fs,
        }
    )


def _split_model(model: Any, table: pd.DataFrame) -> tuple[Any, Any, np.ndarray]:
    """(final estimator, its input, OOD representation): features are computed once."""
    feats = model_features(model, table)
    if hasattr(model, "steps") and len(model.steps) > 1:
        return model[-1], feats, feats
    return model, table, feats


def _ood_score(ood: Any, feats: np.ndarray) -> float | None:
    """Median over the windows of their OOD scores (None without a detector)."""
    return None if ood is None else float(np.median(row_scores(ood, feats)))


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
    source = "given"
    if shaft_hz is None and tachometer is not None:
        shaft_hz, out["warnings"] = tachometer_speed(tachometer, fs, pulses_per_rev)
        source = "tachometer"
    if shaft_hz is None:
        shaft_hz, score = estimate_shaft_hz(_excerpt(sig), fs)
        out["shaft_source"], out["speed_score"] = "estimated", score
        if score < SPEED_SCORE_WARNING:
            out["warnings"].append(
                f"shaft speed estimate {shaft_hz:.4g} Hz is uncertain (comb "
                f"score {score:.2f}: no clear comb of piston orders)"
            )
    else:
        if not (math.isfinite(shaft_hz) and shaft_hz > 0):
            raise ValueError(f"{name}: shaft speed must be positive [Hz], got {shaft_hz!r}")
        out["shaft_source"] = source
    out["shaft_hz"] = float(shaft_hz)
    ood_scores, variants = [], []
    for bundle in bundles:
        usable, general, missing = _candidates(
            bundle, set(sig), None if base is None else set(base)
        )
        first = (bundle.variants or ("model",))[0]
        target = _target_of(
            bundle.metadata["components"][usable[0][0] if usable else first], bundle.metadata
        )
        out["warnings"].extend(general)
        if not usable:  # this recording cannot be scored: an error, not "out of distribution"
            if missing:
                raise ValueError(
                    f"{name}: the {target} model needs channel(s) "
                    f"{', '.join(missing)}, which the recording lacks (it has "
                    f"{', '.join(sig)}); name the signals after the channels (POINT_AXIS, "
                    "e.g. P1_x)"
                )
            raise ValueError(
                f"{name}: the {target} model ({bundle.path}) has only a baseline "
                "variant; give a baseline recording"
            )
        first_flagged = None
        for i, (variant, warn) in enumerate(usable):
            more = i + 1 < len(usable)
            model, ood, info = bundle.get(variant if bundle.variants else None)
            chans = (
                info.get("channels")
                or bundle.metadata.get("channels")
                or sorted(set(sig) if base is None else set(sig) & set(base))
            )
            duration = bundle.metadata.get("duration")
            # Dimensionless features: the recording at an exact power-of-two scale.
            exponent = scale_exponent({c: sig[c] for c in chans}) if variant == "scale_free" else 0
            table = _window_table(sig, fs, shaft_hz, duration, chans, name, "test", exponent)
            n_win = len(table)
            if variant == "baseline":
                b_hz = (
                    shaft_hz
                    if out["shaft_source"] == "given"
                    else estimate_shaft_hz(_excerpt(base), baseline_fs or fs)[0]
                )
                btab = _window_table(
                    base,
                    baseline_fs or fs,
                    b_hz,
                    duration,
                    chans,
                    f"baseline of {name}",
                    "baseline",
                )
                table = pd.concat([btab, table], ignore_index=True)
            rows = np.arange(len(table) - n_win, len(table))
            out["windows"] = n_win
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
                    f"{shaft_hz:.4g} Hz (comb score {out['speed_score']:.2f}): {exc}; treated "
                    "as out of distribution (give shaft_hz= if the speed is known)"
                )
                break
            score = _ood_score(ood, feats[rows])
            flagged = score is not None and not score <= 1.0
            if flagged and more:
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
                if withhold_when_ood:
                    out["warnings"].append(
                        f"{target} model: out of distribution (score "
                        f"{score:.3g} > 1); wear state not reported"
                    )
                    break
            _predict_into(out, target, final, inputs, rows, bundle, variant)
            break
    out["warnings"] = list(dict.fromkeys(out["warnings"]))  # each warning once
    out["ood_score"] = max(ood_scores) if ood_scores else None
    out["feature_variant"] = (
        variants[0] if len(set(variants)) == 1 else (",".join(dict.fromkeys(variants)) or None)
    )
    interval = out["severity_interval"]
    return ScoreResult(
        **out
        | {
            "warnings": tuple(out["warnings"]),
            "severity_interval": None if interval is None else tuple(interval),
        }
    )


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


#: Keys that ``score_twin`` adds to a result.
TWIN_KEYS: tuple[str, ...] = (
    "wear_factor",
    "wear_factor_interval",
    "twin_grade",
    "twin_grade_probability",
    "twin_probabilities",
    "twin_beyond_limit_probability",
    "twin_consistent",
    "twin_chi2",
)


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
    ``twin_chi2_channels``). A recording the twin cannot explain (``twin_consistent`` False)
    gets a warning and no wear verdict: its wear fields are None.
    """
    sig = _check_signals(signals, fs, name)
    warnings: list[str] = []
    tacho = shaft_hz is None and tachometer is not None
    if tacho:
        shaft_hz, warnings = tachometer_speed(tachometer, fs, pulses_per_rev)
        tacho = shaft_hz is not None
    est = twin.identify({"channels": sig, "fs": fs, "shaft_hz": shaft_hz, "name": name})
    out: dict[str, Any] = {
        "wear_factor": est.factor,
        "wear_factor_interval": list(est.interval),
        "twin_grade": est.grade,
        "twin_grade_probability": est.grade_probability,
        "twin_probabilities": dict(est.probabilities),
        "twin_beyond_limit_probability": est.beyond_limit_probability,
        "twin_consistent": est.consistent,
        "twin_chi2": est.chi2_total,
        "twin_chi2_channels": dict(est.chi2),
        "shaft_hz": est.shaft_hz,
        "shaft_source": "tachometer" if tacho else est.shaft_source,
        "speed_score": est.speed_score,
        "warnings": warnings + list(est.warnings),
    }
    if not est.consistent:
        for k in (
            "wear_factor",
            "wear_factor_interval",
            "twin_grade",
            "twin_grade_probability",
            "twin_probabilities",
            "twin_beyond_limit_probability",
        ):
            out[k] = None
        out["warnings"].append("twin: no wear verdict for a recording it cannot explain")
    return out
