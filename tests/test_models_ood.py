"""models.ood: the detector passes new in-distribution data and flags shifted data."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.linear_model import LogisticRegression
from sklearn.pipeline import Pipeline
from sklearn.preprocessing import StandardScaler

from models import OODDetector
from models.ood import fit_ood, model_features


@pytest.fixture(scope="module")
def gauss():
    rng = np.random.default_rng(0)
    A = rng.standard_normal((8, 8))
    cov = A @ A.T / 8 + np.eye(8)  # correlated features
    L = np.linalg.cholesky(cov)
    train = rng.standard_normal((400, 8)) @ L.T
    fresh = rng.standard_normal((2000, 8)) @ L.T
    return train, fresh, L


def test_new_data_of_the_training_distribution_is_rarely_flagged(gauss):
    train, fresh, _ = gauss
    det = OODDetector(quantile=0.99).fit(train)
    rate = det.is_ood(fresh).mean()
    # The threshold is the 99 % quantile of out-of-fold distances, so about 1 % of fresh
    # rows exceed it; 2000 rows give a binomial spread of 0.2 %, and the out-of-fold
    # estimate is a little conservative: 3 % bounds it.
    assert rate <= 0.03
    assert np.mean(det.train_distances_ > det.threshold_) == pytest.approx(0.01, abs=0.005)


def test_shifted_or_rescaled_data_is_flagged(gauss):
    train, fresh, L = gauss
    det = OODDetector().fit(train)
    # 8 standard deviations along one whitened direction: d^2 = (chi2_8 + 64 + 16 z) / 8,
    # about 9 against a threshold of chi2_8(0.99) / 8 = 2.5, so nearly every row is flagged;
    # 3 deviations would not be (d^2 ~ 17 / 8): one direction in 8 is a mild shift.
    shift = fresh + 8.0 * L[:, 0]
    assert det.is_ood(shift).mean() >= 0.95
    # A machine 10 times louder (a real casing) is far outside: every row flagged.
    assert det.is_ood(10 * fresh).all()
    assert np.median(det.ood_score(10 * fresh)) > 3


def test_scores_follow_scikit_learns_outlier_conventions(gauss):
    train, fresh, _ = gauss
    det = OODDetector().fit(train, groups=np.arange(400) // 40)
    d = det.distance(fresh)
    np.testing.assert_allclose(det.decision_function(fresh), det.threshold_ - d)
    np.testing.assert_allclose(det.score_samples(fresh), -d)
    np.testing.assert_allclose(det.ood_score(fresh), d / det.threshold_)
    assert ((det.predict(fresh) == -1) == det.is_ood(fresh)).all()
    with pytest.raises(ValueError, match="NaN"):
        det.distance(np.full((1, 8), np.nan))


def test_more_features_than_rows_still_gives_a_finite_detector():
    rng = np.random.default_rng(1)
    X = rng.standard_normal((30, 200))  # Ledoit-Wolf shrinkage keeps this well posed
    det = OODDetector().fit(X)
    assert np.isfinite(det.threshold_)
    assert det.is_ood(X + 5).all()


def test_fit_ood_uses_a_pipelines_scaled_features(gauss):
    train, fresh, _ = gauss
    y = train[:, 0] > 0
    pipe = Pipeline([("s", StandardScaler()), ("m", LogisticRegression())]).fit(train, y)
    det = fit_ood(pipe, train)
    np.testing.assert_allclose(model_features(pipe, fresh), pipe[:-1].transform(fresh))
    assert det.n_features_in_ == 8
    assert det.is_ood(model_features(pipe, fresh)).mean() <= 0.03


@pytest.mark.parametrize(
    ("kw", "match"),
    [({"quantile": 0}, "quantile"), ({"margin": -1}, "margin"), ({"n_folds": 0}, "n_folds")],
)
def test_bad_parameters(kw, match):
    with pytest.raises(ValueError, match=match):
        OODDetector(**kw).fit(np.ones((10, 2)) + np.arange(10)[:, None])


@pytest.mark.parametrize("shape", [(300, 6), (40, 120)])
def test_distance_equals_the_ledoit_wolf_mahalanobis_distance(shape):
    from sklearn.covariance import LedoitWolf

    rng = np.random.default_rng(2)
    X = rng.standard_normal(shape) @ rng.standard_normal((shape[1], shape[1]))
    det = OODDetector().fit(X)
    # Independent route: sklearn's shrunk covariance of the robustly standardised rows,
    # inverted densely. Agreement to rounding (1e-8 relative) in both n > p and n < p.
    Z = (X - det.center_) / det.scale_
    lw = LedoitWolf().fit(Z)
    Zc = Z - Z.mean(axis=0)
    ref = np.sqrt(np.einsum("ij,jk,ik->i", Zc, lw.precision_, Zc) / shape[1])
    np.testing.assert_allclose(det.distance(X), ref, rtol=1e-8)


def test_a_few_heavy_tailed_features_do_not_blind_the_detector():
    """Ratios of noise-dominated bands reach 1e5 in a few training rows; the clip keeps
    them from inflating covariance and threshold (without it every row looks typical)."""
    rng = np.random.default_rng(5)
    X = rng.standard_normal((200, 50))
    X[:6, :3] = 1e5  # 3 % of the rows, 3 of 50 features, blown up
    shifted = rng.standard_normal((50, 50)) + 3.0  # another machine: every feature moves
    typical = rng.standard_normal((50, 50))
    clipped = OODDetector(random_state=0).fit(X)
    assert clipped.is_ood(shifted).mean() > 0.95
    assert clipped.is_ood(typical).mean() < 0.1
    blind = OODDetector(clip=np.inf, random_state=0).fit(X)
    assert blind.is_ood(shifted).mean() < 0.05  # what the clip protects against
