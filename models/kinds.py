"""The names a model is built from: feature variants, estimator kinds, targets.

A module of constants with no imports, so that a command line can offer them as
choices before anything heavy is loaded. ``models.estimators`` and
``models.evaluation`` use them (and export them under the same names).
"""

from __future__ import annotations

__all__ = ["CLASSIFIER_KINDS", "REGRESSOR_KINDS", "TARGETS", "VARIANTS"]

#: Feature variants.
VARIANTS: tuple[str, ...] = ("plain", "scale_free", "baseline")
#: Estimator kinds of ``make_classifier`` and ``make_regressor``.
CLASSIFIER_KINDS: tuple[str, ...] = ("logistic", "forest", "gbm", "cnn")
REGRESSOR_KINDS: tuple[str, ...] = ("forest", "gbm", "cnn")
#: What a model predicts: the wear grade, whether the wear is beyond the limit, the severity.
TARGETS: tuple[str, ...] = ("grade", "beyond_limit", "severity")
