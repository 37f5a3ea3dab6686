"""What a ``features.FeatureExtractor`` accepts, made recordings: tables, mappings, arrays.

``transform`` (and ``fit``) accept

- a **recordings table** (:mod:`features.tables`): one row per recording, a column per
  channel holding a 1-D array of acceleration samples [m/s^2], ``fs`` [Hz] and,
  optionally, ``omega`` [rad/s];
- a **mapping** ``{channel: 1-D array}``: one recording, with ``fs`` (and
  ``shaft_hz``, else estimated) taken from the hyperparameters;
- a **numeric 2-D array** (or numeric DataFrame): each row is one recording of a
  single channel (named ``channels[0]``, default ``"ch0"``) sampled at the ``fs``
  hyperparameter, at shaft speed ``shaft_hz`` (estimated when None). This is the
  form scikit-learn's estimator checks use.

Here: the channels ``fit`` learns from each form (``named_channels``, ``numeric_channel``),
the recordings ``transform`` reads (``input_recordings``) and those of a baseline given as
a table or a mapping (``baseline_recordings``). The extractor itself:
:mod:`features.extractor`; the features: :mod:`features.groups`; the table form:
:mod:`features.tables`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pandas as pd
from sklearn.utils.validation import validate_data

from simulate.schema import FEATURE_SEP

from .readers.base import Recording
from .tables import is_table, recording_table, table_recordings

__all__ = ["NUMERIC_CHANNEL"]

#: The channel of a numeric 2-D array's rows, unless ``channels`` names it.
NUMERIC_CHANNEL = "ch0"


def named_channels(channels: Sequence[str] | None, found: list[str]) -> list[str]:
    """The channels of a table or mapping input: ``channels`` (each in ``found``) or ``found``."""
    if channels is not None:
        missing = [c for c in channels if c not in found]
        if missing:
            raise ValueError(
                f"channel(s) {', '.join(missing)} not in the input; it has "
                f"{', '.join(found) or 'no channel columns'}"
            )
        chans = [str(c) for c in channels]
    else:
        chans = found
    if not chans:
        raise ValueError("the input holds no channel (no column of sample arrays)")
    bad = [c for c in chans if FEATURE_SEP in c]
    if bad:
        raise ValueError(f"channel names may not contain {FEATURE_SEP!r}: {bad}")
    return chans


def numeric_channel(est: Any, X: Any) -> list[str]:
    """The one channel of a numeric 2-D array (``validate_data`` records its shape on ``est``)."""
    validate_data(est, X, dtype="numeric", reset=True)
    if est.channels is not None and len(est.channels) != 1:
        raise ValueError(
            "a numeric 2-D array holds one channel per row; "
            f"channels must name one channel, got {est.channels!r}"
        )
    return [str(est.channels[0]) if est.channels else NUMERIC_CHANNEL]


def input_recordings(est: Any, X: Any) -> tuple[list[Recording], pd.Index, pd.DataFrame | None]:
    """Any accepted input of the fitted extractor ``est`` as recordings, the output index and
    the grouping columns (None for a numeric array)."""
    if isinstance(X, Mapping) and not isinstance(X, pd.DataFrame):
        if est.fs is None:
            raise ValueError(
                "a mapping {channel: samples} is one recording: give its "
                "sampling rate as FeatureExtractor(fs=...)"
            )
        X = recording_table(X, est.fs, est.shaft_hz)
    if is_table(X):
        return table_recordings(X, est.channels_, fs=est.fs, shaft_hz=est.shaft_hz)
    if getattr(est, "_numeric_", False) is False:
        raise ValueError(
            f"this extractor was fitted on named channels {est.channels_}; "
            "pass a recordings table or a mapping {channel: samples}"
        )
    A = validate_data(est, X, dtype="numeric", ensure_all_finite=False, reset=False)
    A = np.asarray(A, dtype=float)
    if est.fs is None:
        raise ValueError(
            "a numeric 2-D array holds one recording per row: give its "
            "sampling rate as FeatureExtractor(fs=...)"
        )
    index = X.index if isinstance(X, pd.DataFrame) else pd.RangeIndex(A.shape[0])
    recs = [
        Recording({est.channels_[0]: A[i]}, float(est.fs), f"row {i}", shaft_hz=est.shaft_hz)
        for i in range(A.shape[0])
    ]
    return recs, index, None


def baseline_recordings(est: Any) -> list[Recording]:
    """The recordings of ``est.baseline`` given as a recordings table or a mapping."""
    base = est.baseline
    if isinstance(base, Mapping) and not isinstance(base, pd.DataFrame):
        if est.fs is None:
            raise ValueError("baseline given as a mapping needs FeatureExtractor(fs=...)")
        base = recording_table(base, est.fs, est.shaft_hz, recording_id="baseline")
    if not is_table(base) or len(base) == 0:
        raise ValueError("baseline must be a recordings table with at least one row")
    recs, _, _ = table_recordings(base, est.channels_, fs=est.fs, shaft_hz=est.shaft_hz)
    return recs
