"""Logistic regression whose regularisation is chosen on unseen pump units, optionally ordinal.

Recordings of one pump unit are near-identical apart from wear and noise, so a
regularisation strength chosen by an ordinary cross-validation of rows is chosen on
units the model has already seen: it is too weak for a new unit.
:class:`GroupedLogisticCV` chooses ``C`` by an inner cross-validation that holds out
whole groups (``fit(X, y, groups=unit_ids)``), scoring each candidate by the held-out
log-loss, and refits on all rows with the best one.

With ``order`` (the classes from least to most worn) and more than two classes, the
model is *ordinal*: one binary logistic regression per threshold ``rank >= j``
(cumulative logits, each with its own coefficients), their probabilities made
non-increasing in ``j``, and the class probabilities their differences. The grades of
wear are intervals of one quantity, the wear factor, and a threshold model uses that:
each boundary is learnt from all the rows on both of its sides.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from sklearn.base import BaseEstimator, ClassifierMixin
from sklearn.linear_model import LogisticRegression
from sklearn.model_selection import GroupKFold, StratifiedKFold
from sklearn.utils.multiclass import check_classification_targets
from sklearn.utils.validation import check_is_fitted, validate_data

__all__ = ["DEFAULT_CS", "GroupedLogisticCV"]

#: Candidate inverse regularisation strengths.
DEFAULT_CS: tuple[float, ...] = (0.01, 0.03, 0.1, 0.3, 1.0, 3.0)
_EPS = 1e-12


class GroupedLogisticCV(ClassifierMixin, BaseEstimator):
    """Logistic regression with ``C`` chosen by a grouped inner cross-validation.

    Parameters
    ----------
    Cs : sequence of float
        Candidate inverse regularisation strengths (of ``LogisticRegression``'s ``C``).
    n_splits : int
        Inner folds (fewer when there are fewer groups, or fewer rows in a class).
    order : sequence, optional
        The classes in their natural order (least worn first): an ordinal model when
        given and there are more than two classes. Classes absent from ``order`` are an
        error.
    class_weight : {"balanced"} or None
        Passed to each ``LogisticRegression``.
    max_iter : int
        Iterations of the solver (lbfgs).

    Attributes
    ----------
    classes_ : ndarray
        The classes, sorted (scikit-learn's convention; ``predict_proba`` columns).
    C_ : float
        The chosen ``C``.
    cv_scores_ : ndarray
        Mean held-out log-loss of each candidate (NaN when no inner CV was possible).
    ordinal_ : bool
    estimators_ : list of LogisticRegression
        One multinomial model, or one binary model per threshold (ordinal).
    n_iter_ : ndarray of int
        Solver iterations of each final model.
    n_features_in_ : int
    """

    def __init__(
        self,
        Cs: Sequence[float] = DEFAULT_CS,
        n_splits: int = 4,
        order: Sequence | None = None,
        class_weight: str | None = "balanced",
        max_iter: int = 2000,
    ) -> None:
        self.Cs = Cs
        self.n_splits = n_splits
        self.order = order
        self.class_weight = class_weight
        self.max_iter = max_iter

    # ------------------------------------------------------------------ fitting
    def fit(self, X: Any, y: Any, groups: Any = None) -> GroupedLogisticCV:
        """Choose ``C`` on held-out groups (``groups``: e.g. unit ids), then fit on all rows."""
        X, y = validate_data(self, X, y, dtype="numeric")
        check_classification_targets(y)
        Cs = [float(c) for c in np.atleast_1d(np.asarray(self.Cs, dtype=float))]
        if not Cs or not all(math.isfinite(c) and c > 0 for c in Cs):
            raise ValueError(f"Cs must be positive numbers, got {self.Cs!r}")
        if (
            isinstance(self.n_splits, bool)
            or int(self.n_splits) != self.n_splits
            or self.n_splits < 2
        ):
            raise ValueError(f"n_splits must be an integer >= 2, got {self.n_splits!r}")
        self.classes_ = np.unique(y)
        if self.classes_.size < 2:
            raise ValueError(f"got 1 class ({self.classes_[0]!r}); a classifier needs at least 2")
        rank = self._ranks(y)
        splits = self._splits(y, groups)
        scores = np.full(len(Cs), np.nan)
        if splits:
            for i, C in enumerate(Cs):
                losses = []
                for tr, te in splits:
                    if np.unique(y[tr]).size < self.classes_.size:
                        continue
                    models = self._fit_models(X[tr], y[tr], None if rank is None else rank[tr], C)
                    P = self._proba(models, X[te])
                    col = np.searchsorted(self.classes_, y[te])
                    losses.append(-np.mean(np.log(np.clip(P[np.arange(te.size), col], _EPS, 1.0))))
                if losses:
                    scores[i] = float(np.mean(losses))
        best = int(np.nanargmin(scores)) if np.isfinite(scores).any() else len(Cs) // 2
        self.C_ = Cs[best]
        self.cv_scores_ = scores
        self.estimators_ = self._fit_models(X, y, rank, self.C_)
        self.n_iter_ = np.array(
            [int(np.max(m.n_iter_)) for m in self.estimators_ if isinstance(m, LogisticRegression)]
            or [0]
        )
        return self

    def _ranks(self, y: np.ndarray) -> np.ndarray | None:
        self.ordinal_ = self.order is not None and self.classes_.size > 2
        if not self.ordinal_:
            return None
        order = list(self.order or ())
        missing = [c for c in self.classes_.tolist() if c not in order]
        if missing:
            raise ValueError(f"class(es) {missing!r} are not in order={order!r}")
        present = [c for c in order if c in set(self.classes_.tolist())]
        self._order_ = np.asarray(present, dtype=self.classes_.dtype)
        pos = {c: i for i, c in enumerate(present)}
        return np.array([pos[v] for v in y.tolist()])

    def _splits(self, y: np.ndarray, groups: Any) -> list[tuple[np.ndarray, np.ndarray]]:
        k = int(self.n_splits)
        if groups is not None:
            g = np.asarray(groups)
            if g.shape[0] != y.shape[0]:
                raise ValueError(f"groups has {g.shape[0]} entries for {y.shape[0]} rows")
            n_groups = np.unique(g).size
            if n_groups >= 2:
                return list(GroupKFold(min(k, n_groups)).split(y, y, g))
            return []
        _, counts = np.unique(y, return_counts=True)
        k = min(k, int(counts.min()))
        if k < 2:
            return []
        return list(StratifiedKFold(k, shuffle=True, random_state=0).split(y, y))

    def _fit_models(
        self, X: np.ndarray, y: np.ndarray, rank: np.ndarray | None, C: float
    ) -> list[LogisticRegression]:
        def make() -> LogisticRegression:
            return LogisticRegression(
                C=C, max_iter=int(self.max_iter), class_weight=self.class_weight
            )

        if rank is None:
            return [make().fit(X, y)]
        models = []
        for j in range(1, self._order_.size):
            target = rank >= j
            if target.all() or not target.any():
                models.append(float(target.all()))  # one side empty: the rows say 0 or 1
                continue
            models.append(make().fit(X, target))
        return models

    # ---------------------------------------------------------------- prediction
    def _proba(self, models: list, X: np.ndarray) -> np.ndarray:
        if not self.ordinal_:
            m = models[0]
            P = np.zeros((X.shape[0], self.classes_.size))
            P[:, np.searchsorted(self.classes_, m.classes_)] = m.predict_proba(X)
            return P
        n, J = X.shape[0], self._order_.size
        ge = np.ones((n, J + 1))
        ge[:, J] = 0.0
        for j, m in enumerate(models, start=1):
            if isinstance(m, float):
                ge[:, j] = m
                continue
            ge[:, j] = m.predict_proba(X)[:, list(m.classes_).index(True)]
        ge[:, 1:J] = np.minimum.accumulate(ge[:, 1:J], axis=1)  # non-increasing in j
        by_rank = ge[:, :J] - ge[:, 1:]
        P = np.zeros((n, self.classes_.size))
        P[:, np.searchsorted(self.classes_, self._order_)] = by_rank
        return P

    def predict_proba(self, X: Any) -> np.ndarray:
        """Class probabilities (n, len(classes_))."""
        check_is_fitted(self, "estimators_")
        X = validate_data(self, X, dtype="numeric", reset=False)
        return self._proba(self.estimators_, X)

    def predict(self, X: Any) -> np.ndarray:
        """The most probable class of each row."""
        P = self.predict_proba(X)
        return self.classes_[np.argmax(P, axis=1)]

    def decision_function(self, X: Any) -> np.ndarray:
        """Log-odds of the positive class (two classes) or log-probabilities (n, classes)."""
        P = np.clip(self.predict_proba(X), _EPS, 1.0)
        if self.classes_.size == 2:
            return np.log(P[:, 1]) - np.log(P[:, 0])
        return np.log(P)
