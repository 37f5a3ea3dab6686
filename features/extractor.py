"""``FeatureExtractor``: recordings in, one row of named features per recording out.

Inputs
------
``transform`` (and ``fit``) accept

- a **recordings table**: a ``pandas.DataFrame`` in the dataset format of
  ``pipelines.generate``, one row per recording, a column per channel holding a
  1-D array or list of acceleration samples [m/s^2], ``fs`` [Hz] and, optionally,
  ``omega`` [rad/s] (shaft speed; estimated from the signals when the column is
  missing or NaN). ``recording_id``, ``unit_id``, ``operating_point`` and
  ``grade_index`` are used when present (error messages, ``baseline=True``);
  other columns are ignored. :func:`recording_table` builds one from a real file's
  channels;
- a **mapping** ``{channel: 1-D array}``: one recording, with ``fs`` (and
  ``shaft_hz``, else estimated) taken from the hyperparameters;
- a **numeric 2-D array** (or numeric DataFrame): each row is one recording of a
  single channel (named ``channels[0]``, default ``"ch0"``) sampled at the ``fs``
  hyperparameter, at shaft speed ``shaft_hz`` (estimated when None). This is the
  form scikit-learn's estimator checks use.

Output
------
A ``pandas.DataFrame``, one row per recording (the table's index), float64
columns named ``<channel>__<group>__<name>`` (:func:`parse_feature_name`):

- ``time``: ``rms``, ``peak`` [m/s^2], ``crest``, ``kurtosis``, ``skewness``, ``sync``;
- ``order``: ``amp_<k>`` [m/s^2], ``rel_<k>`` [1], ``phase_<jn>`` [rad], ``centroid``;
- ``band``: ``rms_<lo>_<hi>`` [m/s^2], ``frac_<lo>_<hi>`` [1];
- ``trajectory`` (displacement-velocity loop) and ``trajectory_va``
  (velocity-acceleration loop): :func:`features.trajectory_descriptors`;
- ``ratio`` (every channel but the reference): ``rms`` and ``area`` over the
  reference channel's.

The reference channel has no ``phase_<n>`` (it is zero by definition).

Variants
--------
``scale_free=True`` keeps only dimensionless features (:func:`feature_info`).
``baseline=True`` references each recording to the healthy state of its pump: the
mean features of the rows with the lowest ``grade_index`` of the same
``unit_id`` and ``operating_point`` in the same call (this makes ``transform``
depend on the other rows). ``baseline=<table or mapping>`` references every row to
that recording (or the mean over its rows), for scoring a real pump against a
recording of it in a known healthy state. Referencing divides features of kind
``"ratio"``, and subtracts (wrapping angles) those of kind ``"difference"`` and
``"angle"``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
import pandas as pd
from sklearn.base import BaseEstimator, TransformerMixin
from sklearn.utils.validation import check_is_fitted, validate_data

from simulate.schema import FEATURE_SEP

from .descriptors import descriptor_kind, descriptor_names, loop_descriptors
from .spectral import (
    band_edges,
    band_features,
    order_features,
    synchronous_rms,
    time_statistics,
)
from .speed import DEFAULT_SHAFT_HZ_RANGE, _check_range, estimate_shaft_hz
from .trajectory import default_samples_per_rev, trajectories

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

GROUPS: tuple[str, ...] = ("time", "order", "band", "trajectory", "trajectory_va", "ratio")
NUMERIC_CHANNEL = "ch0"
_META = ("unit_id", "operating_point", "grade_index")


class FeatureName(NamedTuple):
    """The three parts of a feature column name ``<channel>__<group>__<name>``."""

    channel: str
    group: str
    name: str


class FeatureInfo(NamedTuple):
    """What a feature is: its parts, unit, whether it is dimensionless, how it compares.

    ``kind`` is ``"ratio"`` (positive, scale-like: compared and referenced by
    ratio), ``"difference"`` (bounded or signed: by difference) or ``"angle"`` (by
    wrapped difference, ``period`` [rad]).
    """

    channel: str
    group: str
    name: str
    unit: str
    scale_free: bool
    kind: str
    period: float | None


def parse_feature_name(name: str) -> FeatureName:
    """Split ``"<channel>__<group>__<name>"`` (e.g. ``P7_z__trajectory__area``) into its parts.

    Raises
    ------
    ValueError
        If ``name`` does not have three non-empty parts.
    """
    parts = str(name).split(FEATURE_SEP)
    if len(parts) != 3 or not all(parts):
        raise ValueError(f"feature name {name!r} is not of the form "
                         f"'<channel>{FEATURE_SEP}<group>{FEATURE_SEP}<name>'")
    return FeatureName(*parts)


_TRAJ_UNITS = {
    "trajectory": {"area": "m^2/s", "x_pp": "m", "v_pp": "m/s"},
    "trajectory_va": {"area": "m^2/s^3", "v_pp": "m/s", "a_pp": "m/s^2"},
}


def feature_info(name: str) -> FeatureInfo:
    """Unit, dimensionless flag and comparison kind of a feature column name.

    Raises
    ------
    ValueError
        For a name that this extractor does not produce.
    """
    ch, group, short = parse_feature_name(name)
    unit, kind, period = "1", "ratio", None
    if group == "time":
        if short in ("rms", "peak"):
            unit = "m/s^2"
        elif short in ("skewness", "sync"):
            kind = "difference"
        elif short not in ("crest", "kurtosis"):
            raise ValueError(f"unknown time feature {name!r}")
    elif group == "order":
        if short.startswith("amp_"):
            unit = "m/s^2"
        elif short.startswith("phase_"):
            unit, kind, period = "rad", "angle", 2 * math.pi
        elif not (short.startswith("rel_") or short == "centroid"):
            raise ValueError(f"unknown order feature {name!r}")
    elif group == "band":
        if short.startswith("rms_"):
            unit = "m/s^2"
        elif short.startswith("frac_"):
            kind = "difference"
        else:
            raise ValueError(f"unknown band feature {name!r}")
    elif group in _TRAJ_UNITS:
        if short in _TRAJ_UNITS[group]:
            unit = _TRAJ_UNITS[group][short]
        else:
            kind, period = descriptor_kind(short)
            unit = "rad" if kind == "angle" else "1"
    elif group == "ratio":
        if short not in ("rms", "area"):
            raise ValueError(f"unknown ratio feature {name!r}")
    else:
        raise ValueError(f"unknown feature group {group!r} in {name!r}; known: {GROUPS}")
    return FeatureInfo(ch, group, short, unit, unit in ("1", "rad"), kind, period)


def recording_table(channels: Mapping[str, Any], fs: float, shaft_hz: float | None = None, *,
                    recording_id: str = "recording") -> pd.DataFrame:
    """A one-row recordings table from a mapping ``{channel: samples}``.

    Parameters
    ----------
    channels : mapping of str to array_like (N,)
        Acceleration [m/s^2] per channel, all sampled together at ``fs``.
    fs : float
        Sampling rate [Hz].
    shaft_hz : float, optional
        Shaft frequency [Hz]; None (``omega`` = NaN) lets the extractor estimate it.
    recording_id : str
        Name used in error messages.
    """
    if not isinstance(channels, Mapping) or not channels:
        raise ValueError("channels must be a non-empty mapping {name: 1-D array}")
    if fs is None or not (isinstance(fs, int | float | np.number) and math.isfinite(fs) and fs > 0):
        raise ValueError(f"recording {recording_id!r}: fs must be a positive sampling rate [Hz], "
                         f"got {fs!r}")
    omega = math.nan if shaft_hz is None else 2 * math.pi * float(shaft_hz)
    row: dict[str, Any] = {"recording_id": recording_id, "fs": float(fs), "omega": omega}
    for name, samples in channels.items():
        arr = np.asarray(samples, dtype=float)
        if arr.ndim != 1:
            raise ValueError(f"recording {recording_id!r}, channel {name}: samples must be 1-D, "
                             f"got shape {arr.shape}")
        row[str(name)] = arr
    table = pd.DataFrame({k: [v] for k, v in row.items()})
    return table


@dataclass
class _Recording:
    label: str
    arrays: np.ndarray  # (C, N)
    fs: float
    shaft_hz: float | None


def _is_array_cell(value: Any) -> bool:
    return isinstance(value, np.ndarray | list | tuple) and np.ndim(value) == 1


def _is_table(X: Any) -> bool:
    """A recordings table: a DataFrame with an ``fs`` column or a column of sample arrays."""
    if not isinstance(X, pd.DataFrame):
        return False
    if "fs" in X.columns:
        return True
    return len(X) > 0 and any(X[c].dtype == object and _is_array_cell(X[c].iloc[0])
                              for c in X.columns)


def _positive(value: Any, name: str, *, allow_none: bool = False) -> float | None:
    if value is None and allow_none:
        return None
    if isinstance(value, bool) or not isinstance(value, int | float | np.number) \
            or not math.isfinite(float(value)) or value <= 0:
        raise ValueError(f"{name} must be a positive number, got {value!r}")
    return float(value)


def _count(value: Any, name: str, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


class FeatureExtractor(TransformerMixin, BaseEstimator):
    """Phase-trajectory, order-spectrum and time-domain features of vibration recordings.

    Features are computed from the acceleration, ``fs`` and the shaft speed only
    (never from simulated displacement), in the order domain of the synchronous
    average, so that they mean the same on simulated and real recordings. See the
    module docstring for the inputs, the output columns and the variants.

    Parameters
    ----------
    scale_free : bool
        Keep only dimensionless features (order ratios, crest factor, kurtosis,
        normalised shape, ratios between channels, phases).
    baseline : bool, pandas.DataFrame or mapping
        False: absolute features. True: referenced to the same unit's healthy
        recordings at the same operating point (needs ``unit_id``,
        ``operating_point``, ``grade_index`` columns). A recordings table or a
        mapping ``{channel: samples}`` (with the ``fs`` hyperparameter): referenced
        to that healthy recording.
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
        Amplitudes and phases of piston orders ``j n``, ``j = 1 ... piston_orders``.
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
    samples_per_rev_ : int
    bands_ : list of (int, int)
        Inclusive order bands of the ``band`` group.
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
        channels: Sequence[str] | None = None,
        n_pistons: int = 7,
        max_order: int = 200,
        shaft_orders: int = 4,
        piston_orders: int = 8,
        sidebands: int = 2,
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
        self.channels = channels
        self.n_pistons = n_pistons
        self.max_order = max_order
        self.shaft_orders = shaft_orders
        self.piston_orders = piston_orders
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
            found = [str(k) for k in X]
            self._fit_named(found)
        elif _is_table(X):
            found = [str(c) for c in X.columns if X[c].dtype == object and len(X)
                     and _is_array_cell(X[c].iloc[0])]
            self._fit_named(found)
        else:
            validate_data(self, X, dtype="numeric", reset=True)
            if self.channels is not None and len(self.channels) != 1:
                raise ValueError("a numeric 2-D array holds one channel per row; "
                                 f"channels must name one channel, got {self.channels!r}")
            self.channels_ = [str(self.channels[0]) if self.channels else NUMERIC_CHANNEL]
            self._numeric_ = True
        ref = self.reference_channel if self.reference_channel is not None else self.channels_[0]
        if ref not in self.channels_:
            raise ValueError(f"reference_channel {ref!r} is not one of the channels "
                             f"{self.channels_}")
        self.reference_channel_ = str(ref)
        self.samples_per_rev_ = (default_samples_per_rev(self.max_order)
                                 if self.samples_per_rev is None else int(self.samples_per_rev))
        self.bands_ = band_edges(self.n_pistons, self.max_order)
        keys, layout, names = self._layout()
        self._keys_, self._layout_ = keys, layout
        self._all_names_ = names
        keep = [i for i, nm in enumerate(names)
                if not self.scale_free or feature_info(nm).scale_free]
        self._keep_ = np.asarray(keep, dtype=int)
        self.feature_names_out_ = np.asarray([names[i] for i in keep], dtype=object)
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
                raise ValueError("input_features should have length equal to number of "
                                 f"features ({self.n_features_in_}), got {given.size}")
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
        check_is_fitted(self, "feature_names_out_")
        recordings, index, meta = self._recordings(X)
        values = np.empty((len(recordings), len(self._all_names_)))
        info = np.empty((len(recordings), 4))
        for i, rec in enumerate(recordings):
            values[i], info[i] = self._features(rec)
        feats = values[:, self._keep_]
        names = list(self.feature_names_out_)
        if self.baseline is True:
            if meta is None:
                raise ValueError("baseline=True needs a recordings table with columns "
                                 f"{', '.join(_META)}; or pass baseline=<healthy recording>")
            feats = reference_to_baseline(pd.DataFrame(feats, columns=names), meta).to_numpy()
        elif self.baseline is not False and self.baseline is not None:
            ref = self._baseline_features()
            feats = _reference(feats, ref[None, :], names)
        out = pd.DataFrame(feats, columns=names, index=index)
        inf = pd.DataFrame({
            "shaft_hz": info[:, 0],
            "shaft_hz_estimated": info[:, 1].astype(bool),
            "speed_score": info[:, 2],
            "revolutions": info[:, 3].astype(np.int64),
        }, index=index)
        return out, inf

    # ------------------------------------------------------------------ internals
    def _check_params(self) -> None:
        if not isinstance(self.scale_free, bool | np.bool_):
            raise ValueError(f"scale_free must be True or False, got {self.scale_free!r}")
        b = self.baseline
        if not (b is True or b is False or isinstance(b, pd.DataFrame | Mapping)):
            raise ValueError("baseline must be True, False, a recordings table or a mapping "
                             f"{{channel: samples}}, got {type(b).__name__}")
        chans = self.channels
        if chans is not None:
            if isinstance(chans, str) or not all(isinstance(c, str) for c in chans) \
                    or len(chans) == 0 or len(set(chans)) != len(chans):
                raise ValueError("channels must be a non-empty sequence of distinct names, "
                                 f"got {self.channels!r}")
            bad = [c for c in self.channels if FEATURE_SEP in c or not c]
            if bad:
                raise ValueError(f"channel names may not contain {FEATURE_SEP!r}: {bad}")
        n = _count(self.n_pistons, "n_pistons", 1)
        _count(self.max_order, "max_order", n)
        _count(self.shaft_orders, "shaft_orders", 0)
        _count(self.piston_orders, "piston_orders", 1)
        _count(self.sidebands, "sidebands", 0)
        _count(self.n_fourier, "n_fourier", 0)
        _count(self.min_revolutions, "min_revolutions", 1)
        if self.samples_per_rev is not None:
            _count(self.samples_per_rev, "samples_per_rev", 2 * self.max_order + 1)
        _positive(self.fs, "fs [Hz]", allow_none=True)
        _positive(self.shaft_hz, "shaft_hz [Hz]", allow_none=True)
        _check_range(self.shaft_hz_range)

    def _fit_named(self, found: list[str]) -> None:
        if self.channels is not None:
            missing = [c for c in self.channels if c not in found]
            if missing:
                raise ValueError(f"channel(s) {', '.join(missing)} not in the input; it has "
                                 f"{', '.join(found) or 'no channel columns'}")
            chans = [str(c) for c in self.channels]
        else:
            chans = found
        if not chans:
            raise ValueError("the input holds no channel (no column of sample arrays)")
        bad = [c for c in chans if FEATURE_SEP in c]
        if bad:
            raise ValueError(f"channel names may not contain {FEATURE_SEP!r}: {bad}")
        self.channels_ = chans
        self.n_features_in_ = len(chans)
        self.feature_names_in_ = np.asarray(chans, dtype=object)
        self._numeric_ = False

    def _keys(self) -> list[str]:
        """Per-channel feature keys ``group__name`` computed for every channel."""
        n, K = self.n_pistons, self.max_order
        keys = [f"time{FEATURE_SEP}{k}" for k in
                ("rms", "peak", "crest", "kurtosis", "skewness", "sync")]
        dummy = np.ones((1, K + 1), dtype=complex)
        orders = order_features(dummy, n_pistons=n, shaft_orders=self.shaft_orders,
                                piston_orders=self.piston_orders, sidebands=self.sidebands)
        keys += [f"order{FEATURE_SEP}{k}" for k in orders]
        keys += [f"band{FEATURE_SEP}{k}" for k in band_features(dummy, self.bands_)]
        keys += [f"trajectory{FEATURE_SEP}{k}" for k in
                 descriptor_names(n_fourier=self.n_fourier, labels=("x", "v"))]
        keys += [f"trajectory_va{FEATURE_SEP}{k}" for k in
                 descriptor_names(n_fourier=self.n_fourier, labels=("v", "a"))]
        keys += [f"ratio{FEATURE_SEP}rms", f"ratio{FEATURE_SEP}area"]
        return keys

    def _layout(self) -> tuple[list[str], np.ndarray, list[str]]:
        keys = self._keys()
        ref_skip = {f"order{FEATURE_SEP}phase_{self.n_pistons}", f"ratio{FEATURE_SEP}rms",
                    f"ratio{FEATURE_SEP}area"}
        layout, names = [], []
        for ci, ch in enumerate(self.channels_):
            for ki, key in enumerate(keys):
                if ch == self.reference_channel_ and key in ref_skip:
                    continue
                layout.append((ki, ci))
                names.append(f"{ch}{FEATURE_SEP}{key}")
        return keys, np.asarray(layout, dtype=int).reshape(-1, 2), names

    def _recordings(self, X: Any) -> tuple[list[_Recording], pd.Index, pd.DataFrame | None]:
        """Normalise any accepted input to recordings, the output index and grouping columns."""
        if isinstance(X, Mapping) and not isinstance(X, pd.DataFrame):
            if self.fs is None:
                raise ValueError("a mapping {channel: samples} is one recording: give its "
                                 "sampling rate as FeatureExtractor(fs=...)")
            X = recording_table(X, self.fs, self.shaft_hz)
        if _is_table(X):
            return self._table_recordings(X)
        if getattr(self, "_numeric_", False) is False:
            raise ValueError(f"this extractor was fitted on named channels {self.channels_}; "
                             "pass a recordings table or a mapping {channel: samples}")
        A = validate_data(self, X, dtype="numeric", ensure_all_finite=False, reset=False)
        A = np.asarray(A, dtype=float)
        if self.fs is None:
            raise ValueError("a numeric 2-D array holds one recording per row: give its "
                             "sampling rate as FeatureExtractor(fs=...)")
        index = X.index if isinstance(X, pd.DataFrame) else pd.RangeIndex(A.shape[0])
        recs = [_Recording(f"row {i}", A[i:i + 1], float(self.fs), self.shaft_hz)
                for i in range(A.shape[0])]
        return recs, index, None

    def _table_recordings(self, X: pd.DataFrame) -> tuple[list[_Recording], pd.Index,
                                                          pd.DataFrame | None]:
        missing = [c for c in self.channels_ if c not in X.columns]
        if missing:
            raise ValueError(f"channel column(s) {', '.join(missing)} missing from the table")
        if "fs" not in X.columns and self.fs is None:
            raise ValueError("the recordings table has no 'fs' column [Hz] (and no "
                             "FeatureExtractor(fs=...) is set)")
        n = len(X)
        ids = (X["recording_id"].astype(str).tolist() if "recording_id" in X.columns
               else [f"row {i}" for i in X.index])
        fs = (pd.to_numeric(X["fs"], errors="coerce").to_numpy(float) if "fs" in X.columns
              else np.full(n, float(self.fs)))
        omega = (pd.to_numeric(X["omega"], errors="coerce").to_numpy(float)
                 if "omega" in X.columns else np.full(n, np.nan))
        cols = [X[c].to_numpy() for c in self.channels_]
        recs = []
        for i in range(n):
            label = f"recording {ids[i]!r}" if "recording_id" in X.columns else ids[i]
            if not (math.isfinite(fs[i]) and fs[i] > 0):
                raise ValueError(f"{label}: fs must be a positive sampling rate [Hz], "
                                 f"got {X['fs'].iloc[i]!r}")
            arrays = []
            for c, col in zip(self.channels_, cols, strict=True):
                try:
                    a = np.asarray(col[i], dtype=float)
                except (TypeError, ValueError):
                    raise ValueError(f"{label}, channel {c}: samples are not numbers") from None
                if a.ndim != 1:
                    raise ValueError(f"{label}, channel {c}: samples must be 1-D, got shape "
                                     f"{a.shape}")
                arrays.append(a)
            sizes = [a.size for a in arrays]
            if len(set(sizes)) > 1:
                lengths = ", ".join(f"{c}: {n}" for c, n in zip(self.channels_, sizes,
                                                                strict=True))
                raise ValueError(f"{label}, channels of different lengths ({lengths} samples)")
            shaft = omega[i] / (2 * math.pi) if math.isfinite(omega[i]) else self.shaft_hz
            if shaft is not None and not (math.isfinite(shaft) and shaft > 0):
                raise ValueError(f"{label}: omega must be a positive shaft speed [rad/s], "
                                 f"got {omega[i]!r}")
            recs.append(_Recording(label, np.vstack(arrays), float(fs[i]), shaft))
        meta = X[list(_META)] if all(c in X.columns for c in _META) else None
        return recs, X.index, meta

    def _check_recording(self, rec: _Recording) -> None:
        A = rec.arrays
        for ci, c in enumerate(self.channels_):
            row = A[ci]
            if row.size == 0:
                raise ValueError(f"{rec.label}, channel {c}: no samples")
            bad = ~np.isfinite(row)
            if bad.any():
                raise ValueError(f"{rec.label}, channel {c}: {int(bad.sum())} NaN or infinite "
                                 f"sample(s), the first at index {int(np.argmax(bad))}")
            span = float(np.ptp(row))
            if span == 0 or span <= 1e-12 * float(np.max(np.abs(row))):
                raise ValueError(f"{rec.label}, channel {c}: the signal is constant")

    def _features(self, rec: _Recording) -> tuple[np.ndarray, np.ndarray]:
        """All feature values (in ``_all_names_`` order) and info of one recording."""
        self._check_recording(rec)
        chans = ", ".join(self.channels_)
        A, fs, n, K = rec.arrays, rec.fs, self.n_pistons, self.max_order
        estimated, score = rec.shaft_hz is None, math.nan
        try:
            if estimated:
                est = estimate_shaft_hz(A, fs, n_pistons=n, shaft_hz_range=self.shaft_hz_range)
                shaft, score = est.shaft_hz, est.score
            else:
                shaft = float(rec.shaft_hz)
            if n * shaft >= fs / 2:
                raise ValueError(
                    f"fs = {fs:g} Hz is too low for the first piston order {n} at shaft speed "
                    f"{shaft:.4g} Hz ({n * shaft:.1f} Hz is not below fs/2)")
            x, v, a, c, R = trajectories(A, fs, shaft, max_order=K,
                                         samples_per_rev=self.samples_per_rev_,
                                         min_revolutions=self.min_revolutions)
        except ValueError as exc:
            how = (f" (shaft speed estimated from the signals, comb score {score:.2f})"
                   if estimated and math.isfinite(score) else "")
            raise ValueError(f"{rec.label}, channel(s) {chans}: {exc}{how}") from None
        ref = self.channels_.index(self.reference_channel_)
        srms = synchronous_rms(c)
        d: dict[str, np.ndarray] = {}
        for k, val in time_statistics(A, srms).items():
            d[f"time{FEATURE_SEP}{k}"] = val
        for k, val in order_features(c, n_pistons=n, reference=ref, shaft_orders=self.shaft_orders,
                                     piston_orders=self.piston_orders,
                                     sidebands=self.sidebands).items():
            d[f"order{FEATURE_SEP}{k}"] = val
        for k, val in band_features(c, self.bands_).items():
            d[f"band{FEATURE_SEP}{k}"] = val
        try:
            xv = loop_descriptors(x, v, cycles=n, n_fourier=self.n_fourier, labels=("x", "v"))
            va = loop_descriptors(v, a, cycles=n, n_fourier=self.n_fourier, labels=("v", "a"))
        except ValueError as exc:
            raise ValueError(f"{rec.label}, channel(s) {chans}: {exc}") from None
        for k, val in xv.items():
            d[f"trajectory{FEATURE_SEP}{k}"] = val
        for k, val in va.items():
            d[f"trajectory_va{FEATURE_SEP}{k}"] = val
        rms = d[f"time{FEATURE_SEP}rms"]
        area = xv["area"]
        with np.errstate(divide="ignore", invalid="ignore"):
            d[f"ratio{FEATURE_SEP}rms"] = rms / rms[ref]
            d[f"ratio{FEATURE_SEP}area"] = area / area[ref]
        table = np.stack([d[k] for k in self._keys_])  # (keys, C)
        values = table[self._layout_[:, 0], self._layout_[:, 1]]
        return values, np.array([shaft, float(estimated), score, R], dtype=float)

    def _baseline_features(self) -> np.ndarray:
        """Mean (circular for angles) of the selected features of the baseline recording(s)."""
        base = self.baseline
        if isinstance(base, Mapping) and not isinstance(base, pd.DataFrame):
            if self.fs is None:
                raise ValueError("baseline given as a mapping needs FeatureExtractor(fs=...)")
            base = recording_table(base, self.fs, self.shaft_hz, recording_id="baseline")
        if not _is_table(base) or len(base) == 0:
            raise ValueError("baseline must be a recordings table with at least one row")
        recs, _, _ = self._table_recordings(base)
        vals = np.stack([self._features(r)[0] for r in recs])[:, self._keep_]
        return _mean_features(vals, list(self.feature_names_out_))


def _kinds(names: Sequence[str]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Masks of ratio / difference features and the period of angle features (NaN if none)."""
    infos = [feature_info(nm) for nm in names]
    ratio = np.array([i.kind == "ratio" for i in infos], dtype=bool)
    diff = np.array([i.kind == "difference" for i in infos], dtype=bool)
    period = np.array([i.period if i.kind == "angle" else np.nan for i in infos], dtype=float)
    return ratio, diff, period


def _mean_features(vals: np.ndarray, names: Sequence[str]) -> np.ndarray:
    """Column means of feature rows (n, m), circular means for angles."""
    _, _, period = _kinds(names)
    mean = vals.mean(axis=0)
    ang = np.isfinite(period)
    if ang.any():
        z = np.exp(2j * np.pi * vals[:, ang] / period[ang]).mean(axis=0)
        mean[ang] = np.angle(z) * period[ang] / (2 * np.pi)
    return mean


def _reference(vals: np.ndarray, base: np.ndarray, names: Sequence[str]) -> np.ndarray:
    """Features referenced to a baseline: ratio, difference or wrapped angle difference."""
    ratio, diff, period = _kinds(names)
    out = np.array(vals, dtype=float, copy=True)
    b = np.broadcast_to(base, vals.shape)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = vals[:, ratio] / b[:, ratio]
    both_zero = (vals[:, ratio] == 0) & (b[:, ratio] == 0)
    out[:, ratio] = np.where(both_zero, 1.0, r)
    out[:, diff] = vals[:, diff] - b[:, diff]
    ang = np.isfinite(period)
    if ang.any():
        p = period[ang]
        d = np.mod(vals[:, ang] - b[:, ang] + p / 2, p) - p / 2
        out[:, ang] = d
    return out


def reference_to_baseline(features: pd.DataFrame, meta: pd.DataFrame) -> pd.DataFrame:
    """Reference each row to one healthy recording of its unit and operating point.

    Parameters
    ----------
    features : pandas.DataFrame
        Feature columns ``<channel>__<group>__<name>`` (absolute values), one row
        per recording.
    meta : pandas.DataFrame
        Same rows (aligned by position): ``unit_id``, ``operating_point``,
        ``grade_index``.

    Returns
    -------
    pandas.DataFrame
        Same shape and labels: each feature divided by (kind ``"ratio"``) or minus
        (``"difference"``, wrapped for ``"angle"``) that of *one* recording of the same
        ``unit_id`` and ``operating_point`` with their lowest ``grade_index``: the first
        such recording (in row order) that is not the row itself, or the row itself
        when it is the group's only healthy recording.

    Notes
    -----
    A single other recording, not the mean of the healthy ones, is what scoring
    has: one baseline recording of the pump, with its own noise. Referencing the
    training rows the same way keeps the referenced features' spread (and so the
    OOD detector's threshold) the same at training and at scoring time.
    """
    missing = [c for c in _META if c not in meta.columns]
    if missing:
        raise ValueError(f"baseline=True needs the column(s) {', '.join(missing)}")
    if len(meta) != len(features):
        raise ValueError("features and meta must have the same rows")
    names = list(features.columns)
    vals = features.to_numpy(dtype=float)
    out = np.empty_like(vals)
    m = meta.reset_index(drop=True)
    for _, idx in m.groupby(["unit_id", "operating_point"], sort=False).indices.items():
        grades = m["grade_index"].to_numpy()[idx]
        healthy = idx[grades == grades.min()]
        base_rows = np.where(idx == healthy[0], healthy[1] if healthy.size > 1 else healthy[0],
                             healthy[0])
        out[idx] = _reference(vals[idx], vals[base_rows], names)
    return pd.DataFrame(out, columns=features.columns, index=features.index)


def extract(channels: Mapping[str, Any], fs: float, shaft_hz: float | None = None,
            **params: Any) -> pd.DataFrame:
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
