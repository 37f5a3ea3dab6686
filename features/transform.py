"""Feature columns on additive scales, for models: logarithms of ratios, angles as (cos, sin).

A wear grade changes the order amplitudes of a pump by factors, and pumps (``unit_id``) built
within a tolerance differ by factors too: on a logarithmic scale both become
additive shifts, the form that linear models and the OOD detector's Gaussian distances
handle, and that gives amplitudes spanning decades a common scale. A phase is a point
on a circle: its raw value jumps by ``2 pi`` where it wraps, so a linear model cannot
use it, while ``(cos, sin)`` is continuous. :class:`LogAngleTransformer` maps each
feature by its kind (:func:`features.feature_info`):

- ``"ratio"`` (positive, scale-like): ``log(max(x, floor))``, the floor ``1e-12`` of the
  column's median absolute training value (a zero amplitude, e.g. a shaft order that
  identical pistons do not excite, stays finite);
- ``"difference"``: unchanged;
- ``"angle"`` of period ``P``: ``cos(2 pi x / P)`` and ``sin(2 pi x / P)``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pandas as pd
from sklearn.base import BaseEstimator, TransformerMixin
from sklearn.utils.validation import check_is_fitted, validate_data

from .naming import feature_info

__all__ = ["LogAngleTransformer"]

_FLOOR = 1e-12


class LogAngleTransformer(TransformerMixin, BaseEstimator):
    """Logarithms of ratio-kind features, (cos, sin) of angles, differences unchanged.

    Columns are recognised by their names ``<channel>__<group>__<name>``
    (a ``pandas.DataFrame`` from :class:`features.FeatureExtractor`); an array, or
    columns that are not feature names, pass through unchanged.

    Attributes
    ----------
    kinds_ : ndarray of str
        ``"ratio"``, ``"difference"``, ``"angle"`` or ``"other"`` per input column.
    periods_ : ndarray of float
        Period [rad] of each angle column (NaN for the others).
    floor_ : ndarray of float
        Floor of the logarithm per column (NaN for non-ratio columns).
    feature_names_out_ : ndarray of str
        ``log:<name>``, ``<name>``, ``cos:<name>``, ``sin:<name>``.
    """

    def fit(self, X: Any, y: Any = None) -> LogAngleTransformer:
        """Learn each column's kind (from its name) and the floor of its logarithm."""
        names = list(X.columns) if isinstance(X, pd.DataFrame) else None
        A = validate_data(self, X, dtype="numeric", ensure_all_finite=False, reset=True)
        kinds, periods = [], []
        for j in range(A.shape[1]):
            kind, period = "other", math.nan
            if names is not None:
                try:
                    info = feature_info(str(names[j]))
                    kind, period = info.kind, (info.period or math.nan)
                except ValueError:
                    pass
            kinds.append(kind)
            periods.append(period)
        self.kinds_ = np.asarray(kinds, dtype=object)
        self.periods_ = np.asarray(periods, dtype=float)
        ratio = self.kinds_ == "ratio"
        floor = np.full(A.shape[1], np.nan)
        if ratio.any():
            with np.errstate(invalid="ignore"):
                med = np.nanmedian(np.abs(A[:, ratio]), axis=0)
            med = np.where(np.isfinite(med) & (med > 0), med, 1.0)
            floor[ratio] = _FLOOR * med
        self.floor_ = floor
        cols = (
            [str(c) for c in names] if names is not None else [f"x{j}" for j in range(A.shape[1])]
        )
        out = []
        for c, k in zip(cols, self.kinds_, strict=True):
            if k == "ratio":
                out.append(f"log:{c}")
            elif k == "angle":
                out += [f"cos:{c}", f"sin:{c}"]
            else:
                out.append(c)
        self.feature_names_out_ = np.asarray(out, dtype=object)
        return self

    def transform(self, X: Any) -> np.ndarray:
        """The transformed columns (n, len(feature_names_out_)), float64."""
        check_is_fitted(self, "kinds_")
        A = validate_data(self, X, dtype="numeric", ensure_all_finite=False, reset=False)
        A = np.asarray(A, dtype=float)
        parts = []
        for j, k in enumerate(self.kinds_):
            col = A[:, j]
            if k == "ratio":
                with np.errstate(invalid="ignore"):
                    parts.append(np.log(np.maximum(np.abs(col), self.floor_[j]))[:, None])
            elif k == "angle":
                w = 2 * math.pi * col / self.periods_[j]
                parts += [np.cos(w)[:, None], np.sin(w)[:, None]]
            else:
                parts.append(col[:, None])
        if not parts:
            return np.empty((A.shape[0], 0))
        out = np.hstack(parts)
        out[np.isnan(A[:, self._source()])] = np.nan  # NaN in, NaN out
        return out

    def _source(self) -> np.ndarray:
        src = []
        for j, k in enumerate(self.kinds_):
            src += [j, j] if k == "angle" else [j]
        return np.asarray(src, dtype=int)

    def get_feature_names_out(self, input_features: Any = None) -> np.ndarray:
        """``log:<name>`` for ratios, ``cos:``/``sin:<name>`` for angles, else the name."""
        check_is_fitted(self, "kinds_")
        return self.feature_names_out_.copy()

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.input_tags.allow_nan = True
        return tags
