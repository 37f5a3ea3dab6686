"""Which feature variant of a model file scores a recording, and the windows it reads.

Steps 1-2 of ``models.scoring.score_recording`` (its module docstring has the whole flow):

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

Here: the order of preference and the warning each choice implies (``_candidates``), the
error for a recording no variant can score (``_usable``), the window table of a variant
with its baseline's windows (``_variant_table``) and the split of a model into its final
estimator and the OOD detector's input. Used by ``models.scoring`` (and ``models.guards``
for a model file's target).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from features.speed import resolve_shaft_hz
from simulate.arguments import MARK, ArgumentText

from .ood import model_features, row_scores
from .persist import ModelBundle
from .recording import scale_exponent
from .recording import window_table as _window_table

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
            ArgumentText(
                f"{name}: the {target} model needs channel(s) "
                f"{', '.join(missing)}, which the recording lacks (it has "
                f"{', '.join(rec.sig)}); map the columns to channels named like P1_x "
                f"({MARK})",
                "channel_map",
            )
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
