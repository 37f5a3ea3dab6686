"""A model's feature stage fitted from the absolute features its variants share.

Training several feature variants of one dataset computes the expensive part, the
absolute features of every recording, once (``shared_absolute_features``); each variant's
pipeline whose first stage can use them (``shared_stage``) is fitted from them
(``fit_feature_stage``). Used by ``models.training.train_model`` and
``benchmarks.detectability``.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import pandas as pd
from sklearn.base import clone
from sklearn.pipeline import Pipeline

from .estimators import extractor_params
from .physics_projection import PhysicsProjection


def shared_absolute_features(table: pd.DataFrame, feature_params: Mapping | None):
    """Absolute features of every row (shared by the variants) and the grouping columns."""
    from features import FeatureExtractor

    params = extractor_params("plain", feature_params)
    params |= {"scale_free": False, "baseline": False}
    ext = FeatureExtractor(**params).fit(table)
    absolute, _, meta = ext.absolute_features(table)
    return absolute, meta


def reference_rule(meta: pd.DataFrame | None, match: str) -> str | None:
    """The baseline variant's reference rule (``features.baseline_rows``) for ``match``."""
    if meta is None:
        return None
    from features.reference import baseline_rows

    return baseline_rows(meta, match=match)[1]


def shared_stage(est: Any) -> str | None:
    """How the feature stage of ``est`` can use the shared absolute features, if it can."""
    from features import FeatureExtractor

    if not isinstance(est, Pipeline):
        return None
    first = est[0]
    if isinstance(first, PhysicsProjection) and isinstance(first.extractor, FeatureExtractor):
        return "physics"
    if isinstance(first, FeatureExtractor):
        return "extractor"
    return None


def fit_feature_stage(
    est: Pipeline,
    stage: str,
    shared: tuple[pd.DataFrame, Any],
    table: pd.DataFrame,
    train: np.ndarray,
    test: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Fit a pipeline's feature stage on the training rows from shared absolute features.

    Parameters
    ----------
    est : Pipeline
        From ``make_model``; ``stage = shared_stage(est)`` (``"physics"`` or
        ``"extractor"``).
    shared : (DataFrame, DataFrame or None)
        ``FeatureExtractor.absolute_features`` of every row of ``table`` (at least the
        groups the pipeline uses) and its grouping columns.
    table : DataFrame
        The rows: channel columns (their cells may be placeholders: only the channel names
        are read), ``omega``, ``p1``, ``dp``, ``fs``.
    train, test : ndarray of int
        Positions of the training and of the held-out rows.

    Returns
    -------
    (ndarray, ndarray)
        The final estimator's inputs of the training and of the held-out rows.
    """
    absolute, meta = shared
    if stage == "physics":
        proj = est[0]
        ext = clone(proj.extractor).fit(table)
        F = ext.from_absolute(absolute, meta)
        proj.fit_features(ext, F.iloc[train], table.iloc[train])
        return proj.transform_features(F.iloc[train]), proj.transform_features(F.iloc[test])
    est[0].fit(table)
    F = est[0].from_absolute(absolute, meta)
    return est[1:-1].fit_transform(F.iloc[train]), est[1:-1].transform(F.iloc[test])
