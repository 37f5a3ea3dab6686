"""Out-of-distribution scores: is a recording like anything the model was trained on?

A classifier always answers with one of its classes, even for a centrifugal pump or
a bearing test rig. ``OODDetector`` measures how far a recording's representation
lies from the training set, so that such a recording is flagged instead of
confidently graded.

Method (documented choice): robust Mahalanobis distance.

1. Each feature is centred on its training median and divided by its robust
   spread (1.4826 MAD; the standard deviation where the MAD is 0; 1 for a
   constant feature, so that any departure from a constant is large), then
   clipped to ``+-clip`` (default 8) robust standard deviations. The clip keeps a
   few heavy-tailed features (e.g. ratios of noise-dominated bands to a quieter
   baseline, which reach 1e5) from inflating the covariance and the threshold,
   which would make every recording look typical; a recording of another machine
   departs in hundreds of features and still lies far out.
2. The covariance of the standardised features is the Ledoit-Wolf shrinkage
   estimate (well conditioned even with more features than recordings), kept in
   spectral form: the principal directions of the training rows, their shrunk
   variances, and one shrunk variance for every other direction.
3. The distance is ``d = sqrt(z^T P z / p)`` (p features, P the inverse covariance), an RMS
   distance in standard deviations: about 1 for typical training rows.
4. The threshold is the ``quantile`` (default 0.99) of *out-of-fold* distances:
   each fold (whole groups, e.g. pump units, when ``groups`` is given) is scored
   by a detector fitted on the other folds. So the threshold reflects recordings
   of an unseen unit of the same pump, not the optimistic in-sample distances;
   roughly ``1 - quantile`` of new in-distribution recordings are flagged.

``ood_score = d / threshold``: 1 is the boundary, above is out of distribution.
Non-finite features raise ``ValueError`` (as scikit-learn estimators do); a caller
that wants a score for them anyway (``models.scoring``) treats them as infinitely far.

``model_features(model, X)`` gives the representation for a model: the scaled
features before the final estimator of a ``Pipeline``, the pooled convolutional
features of the CNN (``embed``), or ``X`` itself.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
from sklearn.base import BaseEstimator, OutlierMixin
from sklearn.covariance import ledoit_wolf_shrinkage
from sklearn.utils.validation import check_array, check_is_fitted, validate_data

_MAD_TO_SD = 1.4826


class _Fit(NamedTuple):
    center: np.ndarray  # (p,)
    scale: np.ndarray  # (p,)
    mean: np.ndarray  # (p,) mean of the standardised features
    components: np.ndarray  # (p, r) principal directions of the standardised features
    variances: np.ndarray  # (r,) shrunk variances along them
    rest: float  # shrunk variance in every other direction


def _robust_fit(X: np.ndarray, clip: float) -> _Fit:
    """Robust standardisation and the Ledoit-Wolf shrunk covariance, in spectral form.

    With ``Zc`` the centred standardised rows (n, p), ``S = Zc^T Zc / n`` and shrinkage
    ``a``, the covariance is ``(1 - a) S + a mu I`` (``mu = trace(S) / p``). Its inverse
    needs only the thin SVD of ``Zc`` (``r = min(n, p)`` directions), so a detector
    with more features than recordings stays cheap to fit and to store.
    """
    center = np.median(X, axis=0)
    scale = _MAD_TO_SD * np.median(np.abs(X - center), axis=0)
    sd = X.std(axis=0)
    tiny = np.finfo(float).tiny
    scale = np.where(scale > tiny, scale, np.where(sd > tiny, sd, 1.0))
    Z = np.clip((X - center) / scale, -clip, clip)
    mean = Z.mean(axis=0)
    Zc = Z - mean
    n, p = Zc.shape
    _, sv, Vt = np.linalg.svd(Zc, full_matrices=False)
    ev = sv**2 / n
    mu = float(ev.sum() / p)
    a = float(ledoit_wolf_shrinkage(Zc, assume_centered=True)) if n > 1 else 1.0
    floor = max(mu, 1.0) * 1e-12
    variances = np.maximum((1 - a) * ev + a * mu, floor)
    return _Fit(center, scale, mean, Vt.T, variances, max(a * mu, floor))


def _distance(X: np.ndarray, fit: _Fit, clip: float) -> np.ndarray:
    Z = np.clip((X - fit.center) / fit.scale, -clip, clip) - fit.mean
    proj = Z @ fit.components  # (n, r)
    inside = np.sum(proj**2 / fit.variances, axis=1)
    resid = np.maximum(np.sum(Z**2, axis=1) - np.sum(proj**2, axis=1), 0.0)
    d2 = (inside + resid / fit.rest) / X.shape[1]
    return np.sqrt(d2)


class OODDetector(OutlierMixin, BaseEstimator):
    """Robust Mahalanobis novelty detector with an out-of-fold quantile threshold.

    Parameters
    ----------
    quantile : float
        Quantile of the out-of-fold training distances used as threshold [1], in (0, 1].
    n_folds : int
        Folds for the out-of-fold distances (fewer if there are fewer groups or rows;
        with fewer than 2 the in-sample distances are used).
    margin : float
        Factor [1] applied to the threshold (>= 1 makes the flag more conservative).
    random_state : int
        Seed of the fold assignment.
    clip : float
        Standardised features are clipped to ``+-clip`` robust standard deviations
        before the covariance and the distance (``inf``: no clipping).

    Attributes
    ----------
    center_, scale_ : ndarray (p,)
        Robust centre and spread of each feature.
    mean_ : ndarray (p,)
        Mean of the standardised training features.
    components_ : ndarray (p, r)
        Principal directions of the standardised features (``r = min(n, p)``).
    variances_ : ndarray (r,)
        Shrunk variances along them.
    rest_variance_ : float
        Shrunk variance in every direction orthogonal to them.
    threshold_ : float
        Distance at which ``ood_score`` is 1.
    offset_ : float
        ``-threshold_``, so that ``decision_function = score_samples - offset_``.
    train_distances_ : ndarray (n,)
        Out-of-fold distances of the training rows.
    """

    def __init__(
        self,
        quantile: float = 0.99,
        n_folds: int = 5,
        margin: float = 1.0,
        random_state: int = 0,
        clip: float = 8.0,
    ) -> None:
        self.quantile = quantile
        self.n_folds = n_folds
        self.margin = margin
        self.random_state = random_state
        self.clip = clip

    def fit(self, X: Any, y: Any = None, groups: Any = None) -> OODDetector:
        """Fit on training features ``X`` (n, p); ``groups`` (n,) keeps groups within one fold."""
        q = float(self.quantile)
        if not 0.0 < q <= 1.0:
            raise ValueError(f"quantile must lie in (0, 1], got {self.quantile!r}")
        if not (math.isfinite(float(self.margin)) and float(self.margin) > 0):
            raise ValueError(f"margin must be a positive number, got {self.margin!r}")
        if isinstance(self.n_folds, bool) or int(self.n_folds) != self.n_folds or self.n_folds < 1:
            raise ValueError(f"n_folds must be a positive integer, got {self.n_folds!r}")
        clip = float(self.clip)
        if not clip > 0:
            raise ValueError(f"clip must be > 0 (robust standard deviations), got {self.clip!r}")
        X = validate_data(self, X, dtype=np.float64)
        n = len(X)
        rng = np.random.default_rng(self.random_state)
        if groups is not None:
            groups = np.asarray(groups)
            if groups.shape != (n,):
                raise ValueError(f"groups must have shape ({n},), got {groups.shape}")
            uniq, g = np.unique(groups, return_inverse=True)
        else:
            uniq, g = np.arange(n), np.arange(n)
        k = min(int(self.n_folds), len(uniq))
        if k >= 2 and n >= 4:
            fold_of_group = rng.permutation(len(uniq)) % k
            fold = fold_of_group[g]
            oof = np.empty(n)
            for f in range(k):
                test = fold == f
                oof[test] = _distance(X[test], _robust_fit(X[~test], clip), clip)
        else:
            oof = None
        fit = _robust_fit(X, clip)
        self.center_, self.scale_, self.mean_ = fit.center, fit.scale, fit.mean
        self.components_, self.variances_, self.rest_variance_ = (
            fit.components,
            fit.variances,
            fit.rest,
        )
        if oof is None:
            oof = _distance(X, fit, clip)
        self.train_distances_ = oof
        finite = oof[np.isfinite(oof)]
        thr = float(np.quantile(finite, q)) if finite.size else 1.0
        self.threshold_ = max(thr, np.finfo(float).tiny) * float(self.margin)
        self.offset_ = -self.threshold_
        return self

    def _features(self, X: Any) -> np.ndarray:
        check_is_fitted(self, "threshold_")
        return validate_data(self, X, reset=False, dtype=np.float64)

    def distance(self, X: Any) -> np.ndarray:
        """Robust Mahalanobis RMS distance (n,) [standard deviations]."""
        X = self._features(X)
        fit = _Fit(
            self.center_,
            self.scale_,
            self.mean_,
            self.components_,
            self.variances_,
            self.rest_variance_,
        )
        return _distance(X, fit, float(self.clip))

    def ood_score(self, X: Any) -> np.ndarray:
        """``distance / threshold_`` (n,): above 1 means out of distribution."""
        return self.distance(X) / self.threshold_

    def is_ood(self, X: Any) -> np.ndarray:
        """Boolean flag (n,): ``ood_score > 1``."""
        return self.ood_score(X) > 1.0

    def score_samples(self, X: Any) -> np.ndarray:
        """``-distance`` (n,): higher is more typical (scikit-learn's convention)."""
        return -self.distance(X)

    def decision_function(self, X: Any) -> np.ndarray:
        """``threshold_ - distance`` (n,): negative for outliers."""
        return self.score_samples(X) - self.offset_

    def predict(self, X: Any) -> np.ndarray:
        """``-1`` for out-of-distribution rows, ``1`` otherwise (n,)."""
        return np.where(self.decision_function(X) < 0, -1, 1)


def model_features(model: Any, X: Any) -> np.ndarray:
    """The representation (n, p) in which ``model``'s novelty is measured.

    A ``Pipeline`` gives the output of all steps but the last (features after
    scaling); a ``models.cnn`` estimator its pooled convolutional features
    (``embed``); anything else ``X`` as a float array.
    """
    if hasattr(model, "steps") and len(model.steps) > 1:
        out = model[:-1].transform(X)
        return np.asarray(out, dtype=np.float64)
    if hasattr(model, "embed"):
        return np.asarray(model.embed(X), dtype=np.float64)
    return check_array(X, dtype=np.float64, ensure_all_finite=False)


def row_scores(ood: OODDetector, features: np.ndarray) -> np.ndarray:
    """``ood.ood_score`` of each row (n,); a row with non-finite features is infinitely far.

    ``OODDetector`` itself rejects non-finite input (as scikit-learn estimators do);
    scoring and evaluation want a score for every recording, and a recording whose
    features cannot be finite is certainly unlike the training data.
    """
    feats = np.asarray(features, dtype=np.float64)
    finite = np.all(np.isfinite(feats), axis=1)
    scores = np.full(len(feats), np.inf)
    if finite.any():
        scores[finite] = ood.ood_score(feats[finite])
    return scores


def fit_ood(
    model: Any, X: Any, *, groups: Any = None, quantile: float = 0.99, random_state: int = 0
) -> OODDetector:
    """An ``OODDetector`` fitted on ``model_features(model, X)`` of the training data."""
    feats = model_features(model, X)
    return OODDetector(quantile=quantile, random_state=random_state).fit(feats, groups=groups)
