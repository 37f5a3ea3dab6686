"""A recording made ready for scoring: its signals checked, its shaft speed, its windows.

The shaft speed is given, read off a tachometer channel, or estimated from the comb of
piston orders (``features.estimate_shaft_hz``) over the middle ``SPEED_MAX_SAMPLES`` of a
long recording. The windows have the training duration, each in float64 with its own mean
removed (and, for scale-free features, an exact power-of-two scale).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pandas as pd

from features.signals import check_fs, check_signal

#: Comb score of an estimated shaft speed below which a warning is given [1].
SPEED_SCORE_WARNING = 0.5
#: Samples per channel the shaft speed is estimated from at most: the middle of a longer
#: recording (6.6 s at 20 kHz; the comb search costs memory and time in proportion to
#: the length, and the speed of a steady pump needs no more).
SPEED_MAX_SAMPLES = 1 << 17
#: Largest relative difference between a tachometer's speed and a clear piston-order
#: comb's [1] (``tachometer_speed``): both measure the mean speed to far better than
#: this; a wrong pulse count per revolution or a glitching channel is a factor off.
TACHOMETER_TOLERANCE = 0.01


def check_signals(signals: Mapping[str, Any], fs: float, what: str) -> dict[str, np.ndarray]:
    check_fs(fs, what=what)
    out = {}
    for name, x in signals.items():
        # the one signal check (features.check_signal); constant channels are left to the
        # feature stage, which refuses those it uses (a tachometer may be constant here)
        a = check_signal(
            np.asarray(x, dtype=float).ravel(), what=f"{what}, channel {name}", constant=False
        )
        out[str(name)] = a
    if not out:
        raise ValueError(f"{what}: no channels")
    n = {a.size for a in out.values()}
    if len(n) > 1:
        raise ValueError(f"{what}: channels have different lengths {sorted(n)}")
    return out


def estimate_shaft_hz(signals: np.ndarray, fs: float, *, n_pistons: int = 7) -> tuple[float, float]:
    """Shaft frequency [Hz] from acceleration ``signals`` (C, N) at ``fs`` [Hz], and its score.

    ``features.estimate_shaft_hz``: the comb of piston orders; the score is near 1
    for a clear axial-piston comb and near 0 without one.
    """
    from features import estimate_shaft_hz as estimate

    x = np.atleast_2d(np.asarray(signals, dtype=float))
    peak = float(np.max(np.abs(x))) if x.size else 0.0
    if peak > 0 and math.isfinite(peak):  # an exact power of two: the estimate is scale-free
        x = np.ldexp(x, -int(np.frexp(peak)[1]))
    est = estimate(x, fs, n_pistons=n_pistons)
    return float(est.shaft_hz), float(est.score)


def tachometer_speed(
    tachometer: Any,
    fs: float,
    pulses_per_rev: int = 1,
    *,
    signals: Mapping[str, np.ndarray] | None = None,
) -> tuple[float | None, list[str]]:
    """Shaft frequency [Hz] read off a tachometer channel, or None and why not.

    ``features.readers.shaft_hz_from_tachometer``; a channel it cannot read (flat, too
    few pulses, irregular pulses) gives None and a warning, and the speed is then
    estimated. With the recording's ``signals`` [m/s^2], the tachometer's speed is
    checked against the piston-order comb (``estimate_shaft_hz`` over the middle
    ``SPEED_MAX_SAMPLES``): when the comb is clear (score >= ``SPEED_SCORE_WARNING``)
    and the two differ by more than ``TACHOMETER_TOLERANCE``, the tachometer is not
    used (a warning says both). The one rule of every command (``pipelines.score``,
    ``pipelines.calibrate``).
    """
    if tachometer is None:
        return None, []
    from features.readers import shaft_hz_from_tachometer

    try:
        tacho = shaft_hz_from_tachometer(tachometer, fs, pulses_per_rev)
    except ValueError as exc:
        return None, [f"tachometer channel unusable ({exc}); speed estimated"]
    if signals:
        try:
            comb, score = estimate_shaft_hz(excerpt(signals), fs)
        except ValueError:  # no comb to check against (constant channels): the tachometer
            return tacho, []
        if score >= SPEED_SCORE_WARNING and abs(tacho / comb - 1) > TACHOMETER_TOLERANCE:
            return None, [
                f"tachometer reads {tacho * 60:.1f} rpm but the piston-order comb "
                f"{comb * 60:.1f} rpm (score {score:.2f}): tachometer not used, speed "
                f"estimated (check --pulses-per-rev, or a glitching tachometer)"
            ]
    return tacho, []


def excerpt(signals: Mapping[str, np.ndarray]) -> np.ndarray:
    """The channels (C, n) over the middle ``SPEED_MAX_SAMPLES`` samples (all if fewer)."""
    n = next(iter(signals.values())).size
    a = max(0, (n - SPEED_MAX_SAMPLES) // 2)
    return np.stack([v[a : a + SPEED_MAX_SAMPLES] for v in signals.values()])


def scale_exponent(signals: Mapping[str, np.ndarray]) -> int:
    """``e`` with ``max |x| 2^-e`` in [0.5, 1): the exact power-of-two scale of a recording.

    Multiplying by ``2^-e`` (``np.ldexp``) is exact in binary floating point, so
    dimensionless features of the scaled windows are those of the recording itself, at
    any magnitude float64 can hold (no overflow in squares or spectra).
    """
    peak = max((float(np.max(np.abs(a))) for a in signals.values()), default=0.0)
    return int(np.frexp(peak)[1]) if peak > 0 and math.isfinite(peak) else 0


def window_table(
    signals: Mapping[str, np.ndarray],
    fs: float,
    shaft_hz: float,
    duration: float | None,
    channels: Sequence[str],
    what: str,
    role: str,
    exponent: int = 0,
    operating_point: int = 0,
) -> pd.DataFrame:
    """Consecutive windows of the training duration, one row each, in float64.

    ``operating_point``: the value of that column (a model referencing each recording to
    its unit as commissioned at another operating point, ``baseline_match="other_op"``,
    needs the baseline's windows at another one than the recording's).

    Each window is multiplied by ``2^-exponent`` (exact) and its own mean is removed, in
    float64, before anything else sees it: a DC offset, a large magnitude or a storage in
    other units loses nothing (a cast to float32 first would round a small signal on a
    large offset away, and turn values beyond 3.4e38 into infinities).
    """
    n = next(iter(signals.values())).size
    w = n if duration is None else int(round(duration * fs))
    if w < 1 or n < w:
        raise ValueError(
            f"{what}: {n / fs:.4g} s is shorter than one window of the model's "
            f"training duration ({w / fs:.4g} s)"
        )
    k = n // w

    def window(x: np.ndarray) -> np.ndarray:
        x = np.ldexp(x, -exponent) if exponent else np.array(x, dtype=np.float64)
        x -= x.mean()
        return x

    rows = {c: [window(signals[c][i * w : (i + 1) * w]) for i in range(k)] for c in channels}
    # One pump (unit 0) at one condition: the baseline windows (role "baseline", the pump
    # as commissioned) are the references of the baseline variant's features.
    return pd.DataFrame(
        {
            "recording_id": [f"{what} window {i}" for i in range(k)],
            "unit_id": 0,
            "operating_point": operating_point,
            "grade_index": 0 if role == "baseline" else 1,
            "role": role,
            "fs": float(fs),
            "omega": 2 * math.pi * shaft_hz,
            **rows,
            "duration": w / fs,
        }
    )
