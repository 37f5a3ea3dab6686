"""``FeatureExtractor``: recordings in, one row of named features per recording out.

Inputs
------
A recordings table (:mod:`features.tables`), a mapping ``{channel: 1-D array}`` (one
recording) or a numeric 2-D array (one single-channel recording per row, the form
scikit-learn's estimator checks use): :mod:`features.extractor_input`.

Output
------
A ``pandas.DataFrame``, one row per recording (the table's index), float64 columns
named ``<channel>__<group>__<name>`` (:mod:`features.naming`), for the ``groups``
chosen (default all). All come from the exact synchronous average
(:func:`features.synchronous_fit`) except the ``time`` statistics of the raw signal.

The groups, and why these defaults: :mod:`features.groups`.

Variants
--------
``scale_free=True`` keeps only dimensionless features (:func:`feature_info`).
``baseline=True`` adds, beside the absolute features, each recording's features
referenced to a baseline recording of its pump in the same call (columns of group
``<group>_ref``; :mod:`features.reference`): an as-commissioned recording (rows with
``role == "baseline"``) of the same unit, at the same operating point or at another one
(``baseline_match``), or, without such rows, one other recording of the lowest
``grade_index`` of its unit and operating point. ``baseline=<table or mapping>``
references every row to that recording (the mean over its rows), for scoring a real
pump against a recording of it when it was new.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pandas as pd
from sklearn.base import BaseEstimator, TransformerMixin
from sklearn.utils.validation import check_is_fitted

from .extractor_input import baseline_recordings, input_recordings, named_channels, numeric_channel
from .groups import feature_layout, group_keys, recording_features
from .naming import GROUPS, FeatureInfo, FeatureName, feature_info, parse_feature_name
from .params import check_params
from .readers.base import Recording
from .reference import (
    baseline_rows,
    mean_features,
    reference,
    reference_names,
    reference_to_baseline,
)
from .spectral import band_edges
from .speed_estimate import DEFAULT_SHAFT_HZ_RANGE
from .tables import channel_columns, is_table, recording_table
from .trajectory import default_samples_per_rev

__all__ = [
    "FeatureExtractor",
    "FeatureInfo",
    "FeatureName",
    "extract",
    "feature_info",
    "parse_feature_name",
    "recording_table",
    "reference_to_baseline",
]


class FeatureExtractor(TransformerMixin, BaseEstimator):
    """Phase-trajectory, order-spectrum and time-domain features of vibration recordings.

    Features are computed from the acceleration, ``fs`` and the shaft speed only
    (never from simulated displacement), in the order domain of the exact synchronous
    average, so that they mean the same on simulated and real recordings. See the
    module docstring for the inputs, the output columns and the variants.

    Parameters
    ----------
    scale_free : bool
        Keep only dimensionless features (order ratios, crest factor, kurtosis,
        normalised shape, ratios between channels, phases).
    baseline : bool, pandas.DataFrame or mapping
        False: absolute features. True: absolute features and the same referenced to a
        baseline recording of the same unit in the table (needs ``unit_id``,
        ``operating_point``, ``grade_index``; ``role`` marks as-commissioned rows). A
        recordings table or a mapping ``{channel: samples}`` (with the ``fs``
        hyperparameter): referenced to that recording of the pump when it was new.
    baseline_match : {"same_op", "other_op"}
        With as-commissioned rows: reference each row to the one at its own operating
        point, or to one at another operating point of the same unit.
    groups : sequence of str, optional
        Feature groups to compute, a subset of ``features.GROUPS`` (default all).
    channels : sequence of str, optional
        Channels to use, in this order; default every column of the table that
        holds arrays, in table order (``["ch0"]`` for numeric arrays).
    n_pistons : int
        Number of pistons ``n``.
    max_order : int
        Highest shaft order of the synchronous average; ``max_order * f`` must lie
        below ``fs / 2`` for every recording. 200 keeps every piston order of the
        default dataset (7 ... 196).
    shaft_orders : int
        Amplitudes of shaft orders ``1 ... shaft_orders``.
    piston_orders : int
        Amplitudes of piston orders ``j n``, ``j = 1 ... piston_orders``.
    phase_orders : int
        Phases of piston orders ``j n``, ``j = 1 ... phase_orders``.
    sidebands : int
        Amplitudes of the sidebands ``j n +- 1 ... +- sidebands``.
    n_fourier : int
        Fourier shape descriptors per direction and plane.
    samples_per_rev : int, optional
        Samples of the averaged revolution; default the smallest power of two above
        ``4 * max_order``.
    reference_channel : str, optional
        Channel of the phase and ratio reference; default the first channel.
    fs : float, optional
        Sampling rate [Hz] of mapping, numeric and baseline-mapping inputs.
    shaft_hz : float, optional
        Shaft frequency [Hz] where the input does not give it (``omega``); None:
        estimated.
    shaft_hz_range : (float, float)
        Shaft frequencies searched by the estimate [Hz].
    min_revolutions : int
        Fewest complete revolutions a recording must hold.

    Attributes
    ----------
    channels_ : list of str
    reference_channel_ : str
    groups_ : tuple of str
    samples_per_rev_ : int
    bands_ : list of (int, int)
        Inclusive order bands of the ``band`` group.
    absolute_names_ : ndarray of str
        Every absolute feature computed (before ``scale_free`` selection).
    feature_names_out_ : ndarray of str
    n_features_in_ : int
        Channels (recordings table or mapping) or samples per row (numeric arrays).
    feature_names_in_ : ndarray of str
        The channels (recordings table or mapping), or the columns of a numeric
        DataFrame.
    """

    def __init__(
        self,
        scale_free: bool = False,
        baseline: Any = False,
        baseline_match: str = "same_op",
        groups: Sequence[str] | None = None,
        channels: Sequence[str] | None = None,
        n_pistons: int = 7,
        max_order: int = 200,
        shaft_orders: int = 0,
        piston_orders: int = 14,
        phase_orders: int = 5,
        sidebands: int = 0,
        n_fourier: int = 3,
        samples_per_rev: int | None = None,
        reference_channel: str | None = None,
        fs: float | None = None,
        shaft_hz: float | None = None,
        shaft_hz_range: tuple[float, float] = DEFAULT_SHAFT_HZ_RANGE,
        min_revolutions: int = 2,
    ) -> None:
        self.scale_free = scale_free
        self.baseline = baseline
        self.baseline_match = baseline_match
        self.groups = groups
        self.channels = channels
        self.n_pistons = n_pistons
        self.max_order = max_order
        self.shaft_orders = shaft_orders
        self.piston_orders = piston_orders
        self.phase_orders = phase_orders
        self.sidebands = sidebands
        self.n_fourier = n_fourier
        self.samples_per_rev = samples_per_rev
        self.reference_channel = reference_channel
        self.fs = fs
        self.shaft_hz = shaft_hz
        self.shaft_hz_range = shaft_hz_range
        self.min_revolutions = min_revolutions

    # ------------------------------------------------------------------ sklearn API
    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.input_tags.allow_nan = False
        tags.transformer_tags.preserves_dtype = ["float64"]
        tags.requires_fit = True
        return tags

    def fit(self, X: Any, y: Any = None) -> FeatureExtractor:
        """Check the hyperparameters, learn the channels and the feature names.

        Nothing is learned from the signal values; ``y`` is ignored.
        """
        self._check_params()
        if isinstance(X, Mapping) and not isinstance(X, pd.DataFrame):
            self._fit_named([str(k) for k in X])
        elif is_table(X):
            self._fit_named(channel_columns(X))
        else:
            self.channels_ = numeric_channel(self, X)
            self._numeric_ = True
        ref = self.reference_channel if self.reference_channel is not None else self.channels_[0]
        if ref not in self.channels_:
            raise ValueError(
                f"reference_channel {ref!r} is not one of the channels {self.channels_}"
            )
        self.reference_channel_ = str(ref)
        self.groups_ = tuple(
            GROUPS if self.groups is None else [g for g in GROUPS if g in set(self.groups)]
        )
        self.samples_per_rev_ = (
            default_samples_per_rev(self.max_order)
            if self.samples_per_rev is None
            else int(self.samples_per_rev)
        )
        self.bands_ = band_edges(self.n_pistons, self.max_order)
        keys, layout, names = self._layout()
        self._keys_, self._layout_ = keys, layout
        self.absolute_names_ = np.asarray(names, dtype=object)
        keep = [
            i for i, nm in enumerate(names) if not self.scale_free or feature_info(nm).scale_free
        ]
        self._keep_ = np.asarray(keep, dtype=int)
        out = [names[i] for i in keep]
        if self.baseline is not False and self.baseline is not None:
            out += reference_names(out)
        self.feature_names_out_ = np.asarray(out, dtype=object)
        return self

    def transform(self, X: Any) -> pd.DataFrame:
        """Features of each recording of ``X``: a DataFrame, one row per recording."""
        return self.transform_with_info(X)[0]

    def get_feature_names_out(self, input_features: Any = None) -> np.ndarray:
        """Names ``<channel>__<group>__<name>`` of the output columns.

        ``input_features``, if given, must match what ``fit`` saw (the channels, or
        the columns of a numeric DataFrame, or ``n_features_in_`` names).
        """
        check_is_fitted(self, "feature_names_out_")
        if input_features is not None:
            given = np.asarray(input_features, dtype=object)
            known = getattr(self, "feature_names_in_", None)
            # The messages are scikit-learn's own (its estimator checks match them).
            if known is not None and not np.array_equal(given, known):
                raise ValueError("input_features is not equal to feature_names_in_")
            if given.size != self.n_features_in_:
                raise ValueError(
                    "input_features should have length equal to number of "
                    f"features ({self.n_features_in_}), got {given.size}"
                )
        return self.feature_names_out_.copy()

    # ------------------------------------------------------------------ public extras
    def transform_with_info(self, X: Any) -> tuple[pd.DataFrame, pd.DataFrame]:
        """Features, and per recording the shaft speed used and how it was obtained.

        Returns
        -------
        features : pandas.DataFrame
            As :meth:`transform`.
        info : pandas.DataFrame
            Same index; ``shaft_hz`` [Hz], ``shaft_hz_estimated`` (bool),
            ``speed_score`` (comb score of the estimate, NaN when given) and
            ``revolutions`` (complete revolutions averaged).
        """
        absolute, info, meta = self.absolute_features(X)
        return self.from_absolute(absolute, meta), info

    def absolute_features(self, X: Any) -> tuple[pd.DataFrame, pd.DataFrame, pd.DataFrame | None]:
        """Every absolute feature (``absolute_names_``), the speed info, and the grouping columns.

        The expensive part of :meth:`transform`: extractors that differ only in
        ``scale_free``, ``baseline`` and ``baseline_match`` compute the same absolute
        features, and :meth:`from_absolute` derives each one's output from them.
        """
        check_is_fitted(self, "feature_names_out_")
        recordings, index, meta = input_recordings(self, X)  # features.extractor_input
        values = np.empty((len(recordings), len(self.absolute_names_)))
        info = np.empty((len(recordings), 4))
        for i, rec in enumerate(recordings):
            values[i], info[i] = self._features(rec)
        absolute = pd.DataFrame(values, columns=list(self.absolute_names_), index=index)
        inf = pd.DataFrame(
            {
                "shaft_hz": info[:, 0],
                "shaft_hz_estimated": info[:, 1].astype(bool),
                "speed_score": info[:, 2],
                "revolutions": info[:, 3].astype(np.int64),
            },
            index=index,
        )
        return absolute, inf, meta

    def from_absolute(
        self, absolute: pd.DataFrame, meta: pd.DataFrame | None = None
    ) -> pd.DataFrame:
        """This extractor's output from absolute features (``absolute_features``' first result).

        ``absolute`` may hold more columns (e.g. of more groups) than this extractor uses.
        ``meta`` (``unit_id``, ``operating_point``, ``grade_index``, ``role``) is needed for
        ``baseline=True``.
        """
        check_is_fitted(self, "feature_names_out_")
        missing = [c for c in self.absolute_names_ if c not in absolute.columns]
        if missing:
            raise ValueError(
                f"absolute features do not match this extractor's layout "
                f"({len(missing)} of its features missing, e.g. {missing[0]}): "
                "compute them with the same channels and orders and at least the "
                "same groups"
            )
        if list(absolute.columns) != list(self.absolute_names_):
            absolute = absolute[list(self.absolute_names_)]
        feats = absolute.to_numpy(dtype=float)[:, self._keep_]
        names = list(self.absolute_names_[self._keep_])
        if self.baseline is True:
            if meta is None:
                raise ValueError(
                    "baseline=True needs a recordings table with columns "
                    "unit_id, operating_point, grade_index (and role); or pass "
                    "baseline=<a recording of the pump when it was new>"
                )
            pos, _ = baseline_rows(meta, match=self.baseline_match)
            feats = np.hstack([feats, reference(feats, feats[pos], names)])
        elif self.baseline is not False and self.baseline is not None:
            ref = self._baseline_features()
            feats = np.hstack([feats, reference(feats, ref[None, :], names)])
        return pd.DataFrame(feats, columns=list(self.feature_names_out_), index=absolute.index)

    # ------------------------------------------------------------------ internals
    def _check_params(self) -> None:
        check_params(self)

    def _fit_named(self, found: list[str]) -> None:
        chans = named_channels(self.channels, found)
        self.channels_ = chans
        self.n_features_in_ = len(chans)
        self.feature_names_in_ = np.asarray(chans, dtype=object)
        self._numeric_ = False

    def _order_params(self) -> dict[str, int]:
        return {
            "shaft_orders": self.shaft_orders,
            "piston_orders": self.piston_orders,
            "sidebands": self.sidebands,
            "phase_orders": self.phase_orders,
        }

    def _layout(self) -> tuple[list[str], np.ndarray, list[str]]:
        keys = group_keys(
            self.groups_,
            n_pistons=self.n_pistons,
            max_order=self.max_order,
            n_fourier=self.n_fourier,
            bands=self.bands_,
            orders=self._order_params(),
        )
        layout, names = feature_layout(
            keys, self.channels_, self.reference_channel_, self.n_pistons
        )
        return keys, layout, names

    def _features(self, rec: Recording) -> tuple[np.ndarray, np.ndarray]:
        """All absolute feature values (``absolute_names_`` order) and info of one recording."""
        return recording_features(
            rec,
            channels=self.channels_,
            reference_channel=self.reference_channel_,
            groups=self.groups_,
            keys=self._keys_,
            layout=self._layout_,
            n_pistons=self.n_pistons,
            max_order=self.max_order,
            samples_per_rev=self.samples_per_rev_,
            min_revolutions=self.min_revolutions,
            shaft_hz_range=self.shaft_hz_range,
            n_fourier=self.n_fourier,
            bands=self.bands_,
            orders=self._order_params(),
        )

    def _baseline_features(self) -> np.ndarray:
        """Mean (circular for angles) of the selected features of the baseline recording(s)."""
        recs = baseline_recordings(self)
        vals = np.stack([self._features(r)[0] for r in recs])[:, self._keep_]
        return mean_features(vals, list(self.absolute_names_[self._keep_]))


def extract(
    channels: Mapping[str, Any], fs: float, shaft_hz: float | None = None, **params: Any
) -> pd.DataFrame:
    """Features of one recording given as ``{channel: samples}``: a one-row DataFrame.

    Parameters
    ----------
    channels : mapping of str to array_like (N,)
        Acceleration [m/s^2] per channel.
    fs : float
        Sampling rate [Hz].
    shaft_hz : float, optional
        Shaft frequency [Hz]; estimated when None.
    **params
        :class:`FeatureExtractor` hyperparameters.
    """
    table = recording_table(channels, fs, shaft_hz)
    return FeatureExtractor(**params).fit_transform(table)
