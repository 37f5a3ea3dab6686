"""Change since commissioning, model-free: has this machine changed since its healthy recordings?

``ChangeDetector(false_alarm=0.01).fit(baselines).score(recording) -> ChangeResult``. No pump
model is involved: it works on any rotating machine whose speed is known or can be estimated.

**What is compared.** Each recording is cut into segments of ``segment_revolutions`` whole
revolutions at its own shaft speed. In each segment:

* the **order amplitudes** ``ln|c_k|`` of the exact synchronous average
  (``features.synchronous_fit``), at the orders ``k <= max_order`` that stand out of the
  commissioning recordings' noise (the median over their segments of ``|c_k| / sd_k`` at
  least ``order_snr``, ``sd_k`` the coefficient noise SD the fit measures);
* the **band levels** ``ln sqrt(PSD)`` (``features.band_levels``), third-octave bands from
  half the shaft frequency to ``band_top`` times the lowest Nyquist frequency, of what those
  orders do not explain (the segment minus its fitted orders): broadband flow noise,
  cavitation, the resonances a bearing defect rings, and any line that was not there at
  commissioning.

Levels are natural logarithms of amplitudes, so a gain, a unit or a sensor sensitivity
common to both recordings cancels, and a difference ``d`` reads ``20 d / ln 10`` dB.

**The statistics** (the null estimated from the commissioning recordings, the operating
point's allowance, the decision): ``models.change_stats``. The result types
(``ChangeResult``, ``ChangedFeature``, a recording's ``Signature``): ``models.change_result``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, cast

import numpy as np

from features.bands import frequency_bands
from features.readers import as_recording
from features.segments import (
    revolution_segments,
    segment_levels,
    segment_orders,
)
from features.speed import resolve_shaft_hz
from features.speed_estimate import locate_shaft_hz

from .change_result import ChangedFeature, ChangeResult, Signature
from .change_stats import allowance_p_values, welch_difference
from .recording import check_signals

__all__ = ["ChangeDetector"]


def _as_recording(rec: Any, name: str) -> tuple[dict[str, np.ndarray], float, float | None, str]:
    """``(channels, fs, shaft_hz or None, name)`` of a recording (``features.readers.
    as_recording``: a ``features.Recording``, a mapping ``{"channels", "fs", "shaft_hz"?,
    "name"?}`` or a generator table row); the own speed is the Recording's ``shaft_hz``
    (a row's ``omega``, a mapping's ``shaft_hz``), None where unknown."""
    r = as_recording(rec, name)
    return check_signals(r.channels, r.fs, r.source), r.fs, r.shaft_hz, r.source


class ChangeDetector:
    """Has a machine changed since its commissioning recordings? (module docstring)

    Parameters
    ----------
    false_alarm : float
        Family-wise false-alarm rate of ``changed`` on an unchanged machine [1].
    segment_revolutions : int
        Whole revolutions per segment.
    max_order : int
        Highest shaft order compared.
    order_snr : float
        An order is compared when its median ``|c_k| / sd_k`` over the commissioning
        segments is at least this [1] (its log amplitude is then about normal).
    bands_per_octave : int
        Bands per octave of the non-synchronous levels.
    min_band_bins : int
        Periodogram bins of a segment per band at least (narrow low bands are merged).
    band_top : float
        Top of the bands and orders, as a fraction of the lowest Nyquist frequency [1]
        (above it an anti-aliasing filter may shape the spectrum).
    speed_exponent : float
        Operating-point allowance: levels may change as ``speed^speed_exponent`` [1].
    speed_tolerance : float
        A given speed is a starting value: the shaft speed is searched within this
        relative distance of it (``features.locate_shaft_hz``); 0 takes it as exact.
    comb_order : int
        Spacing of the comb of lines searched when no speed is given at all (1: every
        shaft order; a piston pump: its piston count).
    n_most : int
        Features reported in ``changed_most``.

    Attributes
    ----------
    baselines_ : tuple of Signature
    keys_ : tuple
        The features compared: ``(channel, kind, index)``.
    bands_ : list of (lo, hi)
        Band edges [Hz].
    shaft_hz_ : float
        Geometric mean of the commissioning speeds [Hz].
    mean_, within_var_, between_var_ : ndarray (J,)
        Commissioning mean, pooled within-recording variance, between-recording variance.
    """

    def __init__(
        self,
        false_alarm: float = 0.01,
        *,
        segment_revolutions: int = 4,
        max_order: int = 40,
        order_snr: float = 3.0,
        bands_per_octave: int = 3,
        min_band_bins: int = 8,
        band_top: float = 0.8,
        speed_exponent: float = 2.0,
        speed_tolerance: float = 0.05,
        comb_order: int = 1,
        n_most: int = 5,
    ) -> None:
        self.false_alarm = false_alarm
        self.segment_revolutions = segment_revolutions
        self.max_order = max_order
        self.order_snr = order_snr
        self.bands_per_octave = bands_per_octave
        self.min_band_bins = min_band_bins
        self.band_top = band_top
        self.speed_exponent = speed_exponent
        self.speed_tolerance = speed_tolerance
        self.comb_order = comb_order
        self.n_most = n_most

    # ---------------------------------------------------------------- helpers --
    def _check_params(self) -> None:
        if not (0 < float(self.false_alarm) < 1):
            raise ValueError(f"false_alarm must be in (0, 1), got {self.false_alarm!r}")
        for name, least in (
            ("segment_revolutions", 2),
            ("max_order", 1),
            ("min_band_bins", 1),
            ("comb_order", 1),
            ("n_most", 0),
        ):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < least:
                raise ValueError(f"{name} must be an integer >= {least}, got {v!r}")
        if not (0 < float(self.band_top) <= 1):
            raise ValueError(f"band_top must be in (0, 1], got {self.band_top!r}")
        if not (math.isfinite(self.speed_exponent) and self.speed_exponent >= 0):
            raise ValueError(f"speed_exponent must be >= 0, got {self.speed_exponent!r}")

    def _speed(self, x: np.ndarray, fs: float, start: float | None, name: str) -> float:
        speed = resolve_shaft_hz(x, fs, shaft_hz=start, n_pistons=int(self.comb_order), what=name)
        return locate_shaft_hz(x, fs, speed.shaft_hz, tolerance=float(self.speed_tolerance))

    def _segments(self, x: np.ndarray, fs: float, f: float, name: str) -> np.ndarray:
        return revolution_segments(x, fs, f, int(self.segment_revolutions), name=name)

    def _orders_top(self, fs: float, f: float) -> int:
        return int(min(self.max_order, math.floor(self.band_top * fs / 2 / f)))

    def signature(
        self,
        recording: Any,
        *,
        shaft_hz: float | None = None,
        name: str = "recording",
        exact: bool = False,
    ) -> Signature:
        """The segment features of one recording at the fitted feature set (``keys_``).

        ``exact``: ``shaft_hz`` is the speed itself (measured, or already refined), not a
        starting value.
        """
        chans, fs, own, name = _as_recording(recording, name)
        use = [c for c in self.channels_ if c in chans]
        if not use:
            raise ValueError(
                f"{name}: none of the commissioning channels ({', '.join(self.channels_)}) "
                f"is in the recording (it has {', '.join(chans)})"
            )
        x = np.stack([chans[c] for c in use])
        start = shaft_hz if shaft_hz is not None else (own if own is not None else self.shaft_hz_)
        f = float(start) if exact and shaft_hz is not None else self._speed(x, fs, start, name)
        return self._signature(x, use, fs, f, name, self.keys_)

    def _signature(self, x, channels, fs, f, name, keys) -> Signature:
        segs = self._segments(x, fs, f, name)  # (S, C, n)
        S, C, n = segs.shape
        K = max(1, self._orders_top(fs, f))
        ci = {c: i for i, c in enumerate(channels)}
        bands = [b for b in self.bands_ if b[1] <= fs / 2]
        present = np.zeros((C, K), dtype=bool)
        for c, kind, j in keys:
            if kind == "order" and c in ci and j <= K:
                present[ci[c], j - 1] = True
        coef, _ = segment_orders(segs, fs, f, K)
        # The bands: what the compared orders do not explain.
        amp, lev = segment_levels(segs, fs, f, coef, present, bands)  # (S, C, K), (S, C, B)
        out = np.full((S, len(keys)), np.nan)  # NaN: a channel, order or band not here
        for col, (c, kind, j) in enumerate(keys):
            i = ci.get(c)
            if i is not None and kind == "order" and j <= K:
                out[:, col] = amp[:, i, j - 1]
            elif i is not None and kind == "band" and j < len(bands):
                out[:, col] = lev[:, i, j]
        return Signature(name, out, tuple(keys), float(f), float(fs))

    # -------------------------------------------------------------------- fit --
    def fit(self, baselines: Any, *, shaft_hz: float | Sequence[float] | None = None):
        """Learn the commissioning state from one or several healthy recordings.

        Parameters
        ----------
        baselines : recording or sequence of recordings
            ``features.Recording``, mappings ``{"channels": {name: samples}, "fs": Hz,
            "shaft_hz"?: Hz, "name"?: str}`` or generator rows, of the same machine.
        shaft_hz : float or sequence of float, optional
            Starting value of each one's shaft speed [Hz] (refined, ``speed_tolerance``);
            default each one's own (a Recording's ``shaft_hz``, a row's ``omega``, a
            mapping's ``shaft_hz``), else estimated (``comb_order``).
        """
        self._check_params()
        recs = baselines if isinstance(baselines, list | tuple) else [baselines]
        if not recs:
            raise ValueError("fit: no commissioning recording given")
        starts: list[float | None] = (
            list(shaft_hz)
            if isinstance(shaft_hz, list | tuple)
            else [cast(float | None, shaft_hz)] * len(recs)
        )
        if len(starts) != len(recs):
            raise ValueError(f"fit: {len(starts)} speeds for {len(recs)} recordings")
        parsed = [_as_recording(r, f"baseline {i}") for i, r in enumerate(recs)]
        common = [c for c in parsed[0][0] if all(c in p[0] for p in parsed)]
        if not common:
            raise ValueError("fit: the commissioning recordings share no channel name")
        self.channels_ = tuple(common)
        speeds, xs = [], []
        for (chans, fs, own, name), start in zip(parsed, starts, strict=True):
            x = np.stack([chans[c] for c in common])
            speeds.append(self._speed(x, fs, start if start is not None else own, name))
            xs.append(x)
        fs_min = min(p[1] for p in parsed)
        self.shaft_hz_ = float(np.exp(np.mean(np.log(speeds))))
        df = max(speeds) / self.segment_revolutions  # coarsest periodogram resolution [Hz]
        top = self.band_top * fs_min / 2
        low = 0.5 * min(speeds)
        if top <= low + self.min_band_bins * df:
            raise ValueError(
                f"fit: fs = {fs_min:g} Hz leaves no band between {low:.4g} and {top:.4g} Hz"
            )
        self.bands_ = frequency_bands(
            low, top, per_octave=int(self.bands_per_octave), min_width=self.min_band_bins * df
        )
        # Orders that stand out of the noise in the commissioning segments.
        K = max(1, min(self._orders_top(p[1], f) for p, f in zip(parsed, speeds, strict=True)))
        snr = []
        for (_, fs, _, name), x, f in zip(parsed, xs, speeds, strict=True):
            coef, sd = segment_orders(self._segments(x, fs, f, name), fs, f, K)
            snr.append(np.abs(coef) / np.maximum(sd[..., None], 1e-300))
        present = np.median(np.concatenate(snr), axis=0) >= self.order_snr  # (C, K)
        keys: list[tuple[str, str, int]] = [
            (c, "order", int(k) + 1)
            for i, c in enumerate(common)
            for k in np.flatnonzero(present[i])
        ]
        keys += [(c, "band", b) for c in common for b in range(len(self.bands_))]
        self.keys_ = tuple((c, kind, int(j)) for c, kind, j in keys)
        self.baselines_ = tuple(
            self._signature(x, common, p[1], f, p[3], self.keys_)
            for p, x, f in zip(parsed, xs, speeds, strict=True)
        )
        means = np.stack([b.values.mean(axis=0) for b in self.baselines_])
        S = np.array([b.segments for b in self.baselines_], dtype=float)
        var = np.stack([b.values.var(axis=0, ddof=1) for b in self.baselines_])
        self.dispersion_ = np.array([b.dispersion() for b in self.baselines_])
        self.within_dof_ = float(np.sum(S - 1))
        self.within_var_ = np.sum((S - 1)[:, None] * var, axis=0) / self.within_dof_
        # Var(mean of recording r) = kappa_r v / S_r: mean over the recordings of kappa / S.
        self.inv_segments_ = float(np.mean(self.dispersion_ / S))
        self.mean_ = means.mean(axis=0)
        R = len(self.baselines_)
        if R > 1:
            B = means.var(axis=0, ddof=1)
            self.between_var_ = np.maximum(B - self.within_var_ * self.inv_segments_, 0.0)
        else:
            self.between_var_ = np.zeros_like(self.mean_)
        return self

    # ------------------------------------------------------------------ score --
    def score(
        self,
        recording: Any,
        *,
        shaft_hz: float | None = None,
        name: str = "recording",
        exact: bool = False,
    ) -> ChangeResult:
        """Has the machine changed since commissioning? (module docstring)

        ``shaft_hz``: starting value of the recording's shaft speed [Hz] (refined within
        ``speed_tolerance``); default the recording's own (a Recording's ``shaft_hz``, a
        row's ``omega``, a mapping's ``shaft_hz``), else the commissioning speed.
        ``exact``: ``shaft_hz`` is the speed itself (e.g. the twin's estimate, ~1e-9).
        """
        if not hasattr(self, "keys_"):
            raise ValueError("ChangeDetector: call fit(baselines) before score()")
        sig = self.signature(recording, shaft_hz=shaft_hz, name=name, exact=exact)
        ok = np.all(np.isfinite(sig.values), axis=0)
        warnings = self._coverage(sig, ok)
        d, se, nu = self._difference(sig, ok)
        S_n = sig.segments
        ratio = sig.shaft_hz / self.shaft_hz_
        allow = float(self.speed_exponent) * abs(math.log(ratio))
        if abs(ratio - 1) > self.speed_tolerance:
            warnings.append(
                f"shaft speed {sig.shaft_hz:.4g} Hz is {100 * (ratio - 1):+.1f} % from the "
                f"commissioning {self.shaft_hz_:.4g} Hz: the allowance covers the speed only"
            )
        z, p = allowance_p_values(d, se, nu, allow)
        J = int(ok.sum())
        p_family = float(min(1.0, J * float(p.min())))
        keys = [k for k, good in zip(self.keys_, ok, strict=True) if good]
        order = np.lexsort((-z, p))[: int(self.n_most)]
        most = tuple(
            ChangedFeature(
                channel=keys[i][0],
                kind=keys[i][1],
                label=self._label(keys[i]),
                change_db=float(20 / math.log(10) * d[i]),
                z=float(z[i]),
                p_value=float(p[i]),
            )
            for i in order
        )
        return ChangeResult(
            changed=bool(p_family <= self.false_alarm),
            change_score=float(z.max()),
            change_p_value=p_family,
            changed_most=most,
            false_alarm=float(self.false_alarm),
            n_features=J,
            shaft_hz=sig.shaft_hz,
            baseline_shaft_hz=self.shaft_hz_,
            allowance_db=float(20 / math.log(10) * allow),
            segments=S_n,
            warnings=tuple(warnings),
        )

    def _coverage(self, sig: Signature, ok: np.ndarray) -> list[str]:
        """Warnings of what the recording lacks: channels of the commissioning recordings,
        features above its Nyquist frequency (``ok``: the features it has)."""
        warnings: list[str] = []
        here = {k[0] for k, good in zip(self.keys_, ok, strict=True) if good}
        lost = [c for c in self.channels_ if c not in here]
        if lost:
            warnings.append(f"channel(s) {', '.join(lost)} of the commissioning recordings missing")
        lost_bands = sum(
            1 for k, good in zip(self.keys_, ok, strict=True) if k[0] in here and not good
        )
        if lost_bands:
            warnings.append(
                f"{lost_bands} feature(s) above this recording's Nyquist frequency (fs "
                f"{sig.fs:g} Hz) not compared"
            )
        return warnings

    def _difference(
        self, sig: Signature, ok: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(d, se, nu)`` of each feature ``ok`` against the commissioning null
        (``models.change_stats.welch_difference``)."""
        return welch_difference(
            sig.values[:, ok],
            sig.dispersion(),
            self.mean_[ok],
            self.within_var_[ok],
            self.between_var_[ok],
            self.inv_segments_,
            self.within_dof_,
            len(self.baselines_),
        )

    def _label(self, key: tuple[str, str, int]) -> str:
        _, kind, j = key
        if kind == "order":
            return f"order {j}"
        lo, hi = self.bands_[j]
        return f"{lo:.4g}-{hi:.4g} Hz"
