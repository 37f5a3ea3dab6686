"""Features with the pump-to-pump spread projected out, by the physics model's sensitivities.

A classifier trained on a few pump units has to learn, from them alone, which changes
of the features are wear and which are the spread of units built within a tolerance
(and of the operating conditions). The model knows the second part: the sensitivity of
every feature to every toleranced parameter of the pump and to the operating point.
:class:`PhysicsProjection` computes it once, at fit time, and removes the directions it
spans from the features, so that the classifier sees what the spread cannot move.

Fit, for training recordings ``X`` (a recordings table):

1. The feature stage (``extractor`` -> ``features.LogAngleTransformer`` ->
   ``StandardScaler``) is fitted on ``X``, as in the plain pipeline.
2. Noiseless recordings of the nominal pump (``pump``, default Table 1) at the median
   operating point of ``X`` (``omega``, ``p1``, ``dp`` columns where present) and wear
   factors ``wear_factors`` are simulated with each toleranced parameter (every
   ``PumpParameters`` field but those of ``fixed``) changed by ``+-h`` in its logarithm,
   and with ``p1``, ``dp``, ``omega`` changed by ``+-h`` of their spread; their features,
   differenced, give the sensitivity matrix ``J`` (features x parameters) in the
   standardised units of step 1, each column scaled by its prior standard deviation
   (``tolerance / sqrt(3)`` for a uniform draw, the spread of the operating point).
3. The left singular vectors of ``J`` that carry ``variance`` of its squared singular
   values are the nuisance directions ``U``; ``transform`` returns ``Z - Z U U^T``.

Only the plain and scale-free variants use it: the baseline variant already removes the
unit's own spread by referencing each recording to the unit as commissioned. The
projection removes only what a linearised model of the *nominal* pump predicts: it
knows nothing of a real casing's other dynamics (see ``docs/models.md``).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pandas as pd
from sklearn.base import BaseEstimator, TransformerMixin, clone
from sklearn.preprocessing import StandardScaler
from sklearn.utils.validation import check_is_fitted

from simulate.parameters import fixed_fields

__all__ = ["DEFAULT_FIXED", "PhysicsProjection"]

#: Fields of ``PumpParameters`` that the unit-to-unit spread does not change: every field but
#: ``simulate.parameters.TOLERANCED``, in the order of the generator's default ``units.fixed``.
DEFAULT_FIXED: tuple[str, ...] = fixed_fields()
_OP_SPREAD = {"p1": 0.577e6, "dp": 0.115e6, "omega": 2.89}  # SD of the default ranges


def _median(X: pd.DataFrame, col: str, default: float) -> float:
    if col in X.columns:
        v = pd.to_numeric(X[col], errors="coerce").to_numpy(float)
        v = v[np.isfinite(v)]
        if v.size:
            return float(np.median(v))
    return default


class PhysicsProjection(TransformerMixin, BaseEstimator):
    """The feature stage with the model-predicted pump-to-pump spread removed (module docstring).

    Parameters
    ----------
    extractor : transformer
        The feature extractor (``features.FeatureExtractor``), cloned at fit.
    variance : float
        Fraction of the nuisance variance whose directions are removed [1], in (0, 1).
    tolerance : float
        Relative tolerance of the toleranced parameters (uniform, ``+-tolerance``) [1].
    pump : mapping, optional
        ``PumpParameters`` fields of the nominal pump (default Table 1).
    fixed : sequence of str
        Fields not toleranced.
    wear_factors : sequence of float
        Swash-plate wear factors at which the sensitivities are taken [1].
    operating_spread : mapping, optional
        Standard deviations of ``p1`` [Pa], ``dp`` [Pa], ``omega`` [rad/s] (default: those
        of the generator's default ranges).
    step : float
        Relative finite-difference step ``h`` [1].
    revolutions : int
        Length of the simulated recordings in shaft revolutions.

    Attributes
    ----------
    extractor_, additive_, scaler_ : fitted feature stage
    components_ : ndarray (p, k)
        The nuisance directions removed.
    singular_values_ : ndarray
        Of the scaled sensitivity matrix (all of them).
    n_components_ : int
    """

    def __init__(
        self,
        extractor: Any = None,
        variance: float = 0.95,
        tolerance: float = 0.02,
        pump: Mapping | None = None,
        fixed: Sequence[str] = DEFAULT_FIXED,
        wear_factors: Sequence[float] = (1.0, 2.8, 8.0),
        operating_spread: Mapping | None = None,
        step: float = 1e-3,
        revolutions: int = 8,
    ) -> None:
        self.extractor = extractor
        self.variance = variance
        self.tolerance = tolerance
        self.pump = pump
        self.fixed = fixed
        self.wear_factors = wear_factors
        self.operating_spread = operating_spread
        self.step = step
        self.revolutions = revolutions

    # ---------------------------------------------------------------- fitting
    def fit(self, X: Any, y: Any = None) -> PhysicsProjection:
        """Fit the feature stage on ``X`` and the nuisance directions from the physics."""
        if not 0.0 < float(self.variance) < 1.0:
            raise ValueError(f"variance must lie in (0, 1), got {self.variance!r}")
        if not 0.0 < float(self.tolerance) < 0.5:
            raise ValueError(f"tolerance must lie in (0, 0.5), got {self.tolerance!r}")
        if self.extractor is None:
            raise ValueError("PhysicsProjection needs its feature extractor (extractor=...)")
        extractor = clone(self.extractor).fit(X)
        return self.fit_features(extractor, extractor.transform(X), X)

    def fit_features(self, extractor: Any, F: pd.DataFrame, X: Any) -> PhysicsProjection:
        """Fit from a fitted ``extractor``, its features ``F`` of the training rows, and ``X``.

        ``X`` needs only the columns the operating point is read from (``omega``, ``p1``,
        ``dp``, ``fs``); the signals are not used. This is ``fit`` for callers that hold
        the features already.
        """
        from features.transform import LogAngleTransformer

        self.extractor_ = extractor
        self.additive_ = LogAngleTransformer().fit(F)
        self.scaler_ = StandardScaler().fit(self.additive_.transform(F))
        J = self._sensitivities(X)
        U, s, _ = np.linalg.svd(J, full_matrices=False)
        share = np.cumsum(s**2) / max(float(np.sum(s**2)), np.finfo(float).tiny)
        k = int(np.searchsorted(share, float(self.variance)) + 1)
        self.singular_values_ = s
        self.n_components_ = min(k, U.shape[1])
        self.components_ = U[:, : self.n_components_]
        self.n_features_in_ = getattr(self.extractor_, "n_features_in_", None)
        return self

    def _stage(self, X: Any) -> np.ndarray:
        return self.scaler_.transform(self.additive_.transform(self.extractor_.transform(X)))

    def _sensitivities(self, X: Any) -> np.ndarray:
        """Scaled sensitivity matrix (features, parameters) from noiseless simulations."""
        from simulate import PumpParameters

        base = PumpParameters.from_dict({**PumpParameters().to_dict(), **dict(self.pump or {})})
        table = X if isinstance(X, pd.DataFrame) else pd.DataFrame()
        base = base.replace(
            omega=_median(table, "omega", base.omega),
            p1=_median(table, "p1", base.p1),
            dp=_median(table, "dp", base.dp),
        )
        fs = _median(table, "fs", 20000.0)
        spread = _OP_SPREAD | dict(self.operating_spread or {})
        layout = {
            k: v
            for k, v in self.extractor_.get_params().items()
            if k not in ("scale_free", "baseline", "baseline_match", "fs", "shaft_hz")
        }
        layout["channels"] = tuple(self.extractor_.channels_)
        key = (
            _freeze(layout),
            _freeze(base.to_dict()),
            float(fs),
            tuple(float(f) for f in self.wear_factors),
            float(self.tolerance),
            tuple(sorted(self.fixed)),
            float(self.step),
            int(self.revolutions),
            _freeze(spread),
        )
        absolute, scale = _synthetic_features(key)
        F = self.extractor_.from_absolute(absolute)
        Z = self.scaler_.transform(self.additive_.transform(F))
        J = (Z[0::2] - Z[1::2]) * scale[:, None]
        return J.T

    # ------------------------------------------------------------- transform
    def transform(self, X: Any) -> np.ndarray:
        """Standardised features with the nuisance directions removed (n, p)."""
        check_is_fitted(self, "components_")
        return self._project(self._stage(X))

    def transform_features(self, F: pd.DataFrame) -> np.ndarray:
        """``transform`` from the extractor's features ``F`` (see ``fit_features``)."""
        check_is_fitted(self, "components_")
        return self._project(self.scaler_.transform(self.additive_.transform(F)))

    def _project(self, Z: np.ndarray) -> np.ndarray:
        U = self.components_
        return Z - (Z @ U) @ U.T

    @property
    def channels_(self) -> list[str]:
        """The channels of the feature extractor."""
        return list(self.extractor_.channels_)

    def get_feature_names_out(self, input_features: Any = None) -> np.ndarray:
        """Names of the output columns (those of ``features.LogAngleTransformer``)."""
        check_is_fitted(self, "components_")
        return self.additive_.get_feature_names_out()


def _freeze(d: Mapping) -> tuple:
    return tuple(sorted((k, tuple(v) if isinstance(v, list | tuple) else v) for k, v in d.items()))


@functools.lru_cache(maxsize=8)
def _synthetic_features(key: tuple) -> tuple[pd.DataFrame, np.ndarray]:
    """Absolute features of the perturbed noiseless recordings, and each pair's scale.

    Cached per (feature layout, nominal pump, operating point, ...): the variants and
    targets trained on one dataset share one set of simulations.
    """
    from features import FeatureExtractor
    from simulate import PumpParameters, consistent_geometry, steady_state, swash_plate_wear

    layout, base_items, fs, wear_factors, tolerance, fixed, h, revolutions, spread = key
    layout, spread = dict(layout), dict(spread)
    base = PumpParameters.from_dict(dict(base_items))
    chans = list(layout["channels"])
    omega = base.omega
    harmonics = max(
        base.n, min(int(layout["max_order"]), int(fs / 2 / (omega / (2 * math.pi))) - 1)
    )
    duration = revolutions * 2 * math.pi / omega
    sd_log = tolerance / math.sqrt(3)
    names = [k for k in base.to_dict() if k not in set(fixed)]

    def recording(p: PumpParameters, f: float) -> dict:
        p = swash_plate_wear(consistent_geometry(p), f)
        r = steady_state(p, fs, duration, harmonics=harmonics)
        row = {"recording_id": "physics", "fs": fs, "omega": p.omega}
        for c in chans:
            point, axis = c.split("_")
            row[c] = r.channel(point, axis)
        return row

    rows, scale = [], []
    for f in wear_factors:
        for nm in names:
            v = getattr(base, nm)
            rows += [recording(base.replace(**{nm: v * math.exp(s * h)}), f) for s in (1, -1)]
            scale.append(sd_log / (2 * h))
        for nm in ("p1", "dp", "omega"):
            v, d = getattr(base, nm), h * spread[nm] * 10
            rows += [recording(base.replace(**{nm: v + s * d}), f) for s in (1, -1)]
            scale.append(spread[nm] / (2 * d))
    table = pd.DataFrame(rows)
    ext = FeatureExtractor(**{k: v for k, v in layout.items()}).fit(table)
    absolute, _, _ = ext.absolute_features(table)
    return absolute, np.asarray(scale)
