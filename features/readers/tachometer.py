"""Shaft frequency [Hz] from a tachometer (once-per-revolution pulse) signal."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..signals import check_fs

#: Largest relative deviation of one pulse interval from the median one [1]: a split or
#: extra pulse makes an interval a fraction of the period, a missing one doubles it; the
#: timing jitter of a tachometer and the speed wander of a steady pump are far below.
MAX_PULSE_DEVIATION = 0.25


def shaft_hz_from_tachometer(signal: Any, fs: float, pulses_per_rev: int = 1) -> float:
    """Shaft frequency [Hz] from a tachometer (pulse or once-per-revolution) signal.

    Rising crossings of the 70 % level (between min and max) that follow a dip below
    the 30 % level are the pulses (the hysteresis ignores noise); their times are
    interpolated between samples, and the mean period is the least-squares slope of the
    pulse times against the pulse count. A pulse train with an interval more than
    ``MAX_PULSE_DEVIATION`` off the median (a split, extra or missing pulse) is refused:
    its count no longer says how many revolutions passed.

    Parameters
    ----------
    signal : array_like
        Tachometer samples, any unit.
    fs : float
        Sampling rate [Hz].
    pulses_per_rev : int
        Pulses per shaft revolution.

    Returns
    -------
    float
        Shaft rotation frequency [Hz].

    Raises
    ------
    ValueError
        Fewer than 3 pulses, irregular pulses, a constant or non-finite signal, or bad
        ``fs``.
    """
    x = np.asarray(signal, dtype=np.float64).ravel()
    check_fs(fs)
    if int(pulses_per_rev) != pulses_per_rev or pulses_per_rev < 1:
        raise ValueError(f"pulses_per_rev must be a positive integer, got {pulses_per_rev}")
    if x.size < 3 or not np.all(np.isfinite(x)):
        raise ValueError("tachometer signal must have at least 3 finite samples")
    lo, hi = float(x.min()), float(x.max())
    if not hi - lo > 1e-12 * max(abs(hi), abs(lo), 1e-300):
        raise ValueError("tachometer signal is constant: no pulses")
    upper, lower = lo + 0.7 * (hi - lo), lo + 0.3 * (hi - lo)
    state = np.where(x >= upper, 1.0, np.where(x <= lower, 0.0, np.nan))
    last = np.maximum.accumulate(np.where(~np.isnan(state), np.arange(x.size), -1))
    filled = np.where(last >= 0, state[np.maximum(last, 0)], np.nan)  # hysteresis state
    rise = np.flatnonzero((filled[1:] == 1.0) & (filled[:-1] == 0.0)) + 1
    # the sample that first reached `upper` after the rise, and sub-sample interpolation
    times = rise - 1 + (upper - x[rise - 1]) / (x[rise] - x[rise - 1])
    if times.size < 3:
        raise ValueError(f"only {times.size} tachometer pulse(s) found; at least 3 are needed")
    gaps = np.diff(times)
    typical = float(np.median(gaps))
    odd = int(np.count_nonzero(np.abs(gaps / typical - 1) > MAX_PULSE_DEVIATION))
    if odd:
        raise ValueError(
            f"irregular tachometer pulses: {odd} of {gaps.size} intervals differ from the "
            f"median period by more than {MAX_PULSE_DEVIATION:.0%} (split, extra or "
            "missing pulses?)"
        )
    # least-squares slope of pulse time against pulse number: the mean period [s], less
    # sensitive to the jitter of single crossings than the first-to-last span
    period = np.polyfit(np.arange(times.size), times, 1)[0] / fs
    return float(1.0 / (period * pulses_per_rev))
