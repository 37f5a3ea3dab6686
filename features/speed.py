"""The shaft speed of a recording: given, read off a tachometer, or estimated.

:func:`resolve_shaft_hz` (the one rule of the project)
------------------------------------------------------
Every consumer of a recording (the features, the scoring of ``models``, the twin, the
command lines) takes its shaft speed from :func:`resolve_shaft_hz`, so that the
classifier and the twin read the same speed from one file:

1. a **given** speed (``shaft_hz``, e.g. ``--rpm``), checked to be positive;
2. else a **tachometer** channel (``features.readers.shaft_hz_from_tachometer``); one
   it cannot read (flat, too few or irregular pulses) is a warning, and so is one that
   disagrees with a clear piston-order comb (score >= :data:`SPEED_SCORE_WARNING`) by
   more than :data:`TACHOMETER_TOLERANCE` (a wrong pulse count per revolution, a
   glitching channel); the speed is then estimated;
3. else **estimated** by :func:`estimate_shaft_hz` from all the recording's channels
   (in their order) over its one excerpt rule (:mod:`features.speed_estimate`); a comb
   score below :data:`SPEED_SCORE_WARNING` is a warning.

The estimate itself (the comb of piston orders, its refinement by the phase slope, the
excerpt rule of a long recording) is :mod:`features.speed_estimate`; the tachometer's
pulses are read by ``features.readers.shaft_hz_from_tachometer``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from ._comb import check_n_pistons, stacked_channels
from .speed_estimate import DEFAULT_SHAFT_HZ_RANGE, estimate_shaft_hz

__all__ = [
    "SPEED_SCORE_WARNING",
    "SPEED_SOURCES",
    "TACHOMETER_TOLERANCE",
    "ShaftSpeed",
    "resolve_shaft_hz",
    "tachometer_shaft_hz",
]

#: Comb score of an estimated shaft speed below which it is uncertain (a warning), and
#: above which a comb is clear enough to check a tachometer against [1].
SPEED_SCORE_WARNING = 0.5
#: Largest relative difference between a tachometer's speed and a clear piston-order
#: comb's [1]: both measure the mean speed to far better than this; a wrong pulse count
#: per revolution or a glitching channel is a factor off.
TACHOMETER_TOLERANCE = 0.01
#: Where a resolved shaft speed came from (:attr:`ShaftSpeed.source`).
SPEED_SOURCES = ("given", "tachometer", "estimated")


@dataclass(frozen=True)
class ShaftSpeed:
    """Result of :func:`resolve_shaft_hz`: a recording's shaft speed and where it came from.

    Attributes
    ----------
    shaft_hz : float
        Shaft frequency [Hz].
    source : str
        ``"given"``, ``"tachometer"`` or ``"estimated"`` (:data:`SPEED_SOURCES`).
    score : float or None
        Comb score [1] of an estimate (:attr:`SpeedEstimate.score`); None otherwise.
    warnings : tuple of str
        An unusable or disagreeing tachometer, an uncertain estimate.
    """

    shaft_hz: float
    source: str
    score: float | None = None
    warnings: tuple[str, ...] = ()

    @property
    def omega(self) -> float:
        """Shaft angular speed [rad/s]."""
        return 2 * math.pi * self.shaft_hz


def tachometer_shaft_hz(
    tachometer: Any,
    fs: float,
    pulses_per_rev: int = 1,
    *,
    signals: Any = None,
    n_pistons: int = 7,
) -> tuple[float | None, tuple[str, ...]]:
    """The tachometer step of :func:`resolve_shaft_hz`: its speed [Hz], or None and why not.

    For a caller that leaves the estimate to another stage (the twin estimates a speed it
    is not given, with the same :func:`resolve_shaft_hz`).

    Parameters
    ----------
    tachometer : array_like (N,)
        Tachometer channel at ``fs`` (pulses, any unit).
    fs : float
        Sampling rate [Hz].
    pulses_per_rev : int
        Tachometer pulses per revolution [1].
    signals : features.Recording, mapping or array_like, optional
        The recording's acceleration channels [m/s^2]: the tachometer is not used when a
        clear piston-order comb (score >= :data:`SPEED_SCORE_WARNING`) disagrees with it
        by more than :data:`TACHOMETER_TOLERANCE`.
    n_pistons : int
        Number of pistons of that comb.

    Returns
    -------
    shaft_hz : float or None
        The tachometer's shaft frequency [Hz]; None when it is unusable or disagrees.
    warnings : tuple of str
        Why it is not used.
    """
    from .readers.tachometer import shaft_hz_from_tachometer

    try:
        tacho = shaft_hz_from_tachometer(tachometer, fs, pulses_per_rev)
    except ValueError as exc:
        return None, (f"tachometer channel unusable ({exc}); speed estimated",)
    if signals is None:
        return tacho, ()
    try:
        comb = estimate_shaft_hz(stacked_channels(signals), fs, n_pistons=n_pistons)
    except ValueError:  # no comb to check against (constant channels): the tachometer
        return tacho, ()
    if comb.score >= SPEED_SCORE_WARNING and abs(tacho / comb.shaft_hz - 1) > TACHOMETER_TOLERANCE:
        return None, (
            f"tachometer reads {tacho * 60:.1f} rpm but the piston-order comb "
            f"{comb.shaft_hz * 60:.1f} rpm (score {comb.score:.2f}): tachometer not used, "
            "speed estimated (check --pulses-per-rev, or a glitching tachometer)",
        )
    return tacho, ()


def resolve_shaft_hz(
    signals: Any,
    fs: float,
    *,
    shaft_hz: float | None = None,
    tachometer: Any = None,
    pulses_per_rev: int = 1,
    n_pistons: int = 7,
    shaft_hz_range: tuple[float, float] = DEFAULT_SHAFT_HZ_RANGE,
    what: str | None = None,
) -> ShaftSpeed:
    """A recording's shaft speed: given, else read off a tachometer, else estimated.

    The one rule of the project (the module docstring): the features, the scoring, the
    twin and the command lines all resolve a recording's speed here.

    Parameters
    ----------
    signals : features.Recording, mapping of str to array_like (N,), or array_like
        The recording's acceleration channels [m/s^2] (all of them, in their order), or
        the channels (C, N) or one channel (N,) as an array.
    fs : float
        Sampling rate [Hz].
    shaft_hz : float, optional
        A given shaft frequency [Hz] (e.g. ``--rpm / 60``): used as it is; default a
        ``features.Recording``'s own ``shaft_hz`` (None: read or estimated).
    tachometer : array_like (N,), optional
        A tachometer channel at ``fs`` (pulses, any unit), read when ``shaft_hz`` is None.
    pulses_per_rev : int
        Tachometer pulses per revolution [1].
    n_pistons : int
        Number of pistons ``n`` of the estimate's comb (:func:`estimate_shaft_hz`).
    shaft_hz_range : (float, float)
        Shaft frequencies an estimate searches [Hz].
    what : str, optional
        Names the recording in the message of a bad given speed.

    Returns
    -------
    ShaftSpeed

    Raises
    ------
    ValueError
        A given speed that is not a positive frequency; from :func:`estimate_shaft_hz`
        when the speed must be estimated and cannot be (bad ``fs``, non-finite or
        constant channels, a range that ``fs`` cannot resolve).
    """
    if shaft_hz is None:  # a recording that knows its speed (a table's omega)
        shaft_hz = getattr(signals, "shaft_hz", None)
    if shaft_hz is not None:
        try:
            given = float(shaft_hz)
        except (TypeError, ValueError):
            given = math.nan
        if not (math.isfinite(given) and given > 0):
            head = "" if what is None else f"{what}: "
            raise ValueError(f"{head}shaft speed must be positive [Hz], got {shaft_hz!r}")
        return ShaftSpeed(given, "given")
    n = check_n_pistons(n_pistons)
    x = stacked_channels(signals)
    warnings: list[str] = []
    if tachometer is not None:
        tacho, why = tachometer_shaft_hz(tachometer, fs, pulses_per_rev, signals=x, n_pistons=n)
        if tacho is not None:
            return ShaftSpeed(float(tacho), "tachometer")
        warnings.extend(why)
    est = estimate_shaft_hz(x, fs, n_pistons=n, shaft_hz_range=shaft_hz_range)
    if est.score < SPEED_SCORE_WARNING:
        warnings.append(
            f"shaft speed estimate {est.shaft_hz:.4g} Hz is uncertain (comb "
            f"score {est.score:.2f}: no clear comb of piston orders)"
        )
    return ShaftSpeed(float(est.shaft_hz), "estimated", float(est.score), tuple(warnings))
