"""A recording made ready for scoring: its signals checked, its windows.

Its shaft speed is resolved by ``features.speed.resolve_shaft_hz`` (given, read off a
tachometer channel, or estimated from the comb of piston orders). The windows have the
training duration, each in float64 with its own mean removed (and, for scale-free
features, an exact power-of-two scale).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pandas as pd

from features.signals import check_fs, check_signal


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
