"""Is a calibration usable? One place that decides, with the thresholds stated.

``calibrate`` fits the model to whatever it is given; these checks ask whether what it found
is a pump of the stated design, recorded as stated, before a twin is written:

* **The prior shift** (Mahalanobis). The calibrated unit parameters are in prior-SD units
  ``xi`` (``models.twin.problem``). For each group (masses, interfaces, geometry, pressure
  course, sensor gains) ``rms(xi_g)``, and for the overall level, ``log A`` with the mean log
  gain (nearly one direction: the load's scale), its shift in SDs of their sum. A pump within
  its tolerance moves each group by less than one SD; ``SHIFT_WARNING`` SDs says it is not
  within the stated tolerance (calibrate with a larger ``tolerance``: the intervals of a twin
  whose prior is too narrow are too narrow), ``SHIFT_REFUSE`` SDs that the calibration is
  absorbing something else: a sensor chain scaled the same way in every recording (``--units
  g`` on m/s^2, a 16-bit WAV read as integers, a wrong sensitivity), which would then be read
  as wear in every later recording.
* **The fitted load** ``p1`` of every recording within ``[1 / P1_RATIO, P1_RATIO]`` times the
  design's: a level that needs ten times the design pressure is another machine, or a
  recording in other units.
* **How much of the recording the model explains**: per channel ``R^2 = 1 - ||r||^2 / ||y||^2``
  of the whitened piston-order coefficients. Below ``MIN_R2`` (0: the model is further from
  the recording than zero is) the model does not describe the channel at all (a wrong speed,
  swapped or moved sensors, another machine): refused; below ``WARN_R2`` a warning. A
  structurally different pump is left to the discrepancy (``models.twin.reference``).
* **What the data determine**: at least one direction with singular value above 1
  (``Twin.identified``); none means the recording holds nothing the model responds to.
* **Duplicates**: two recordings with the same coefficients (to 1e-9 relative) are one
  recording given twice, which would count its evidence twice.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from simulate.parameters import UNITS
from simulate.pressure import SHAPE_FIELDS

#: RMS shift of a parameter group, in prior SDs, above which calibration warns [1].
SHIFT_WARNING = 2.5
#: ... and above which it refuses [1] (a pump within tolerance: < 1).
SHIFT_REFUSE = 6.0
#: Allowed ratio of a recording's fitted ``p1`` to the design's, either way [1].
P1_RATIO = 5.0
#: ``R^2`` of a channel's piston-order coefficients below which calibration refuses [1]: the
#: model is further from the recording than zero is (its level is wrong: swapped channels,
#: a wrong speed, another machine).
MIN_R2 = 0.0
#: ... and below which it warns [1].
WARN_R2 = 0.5
#: Relative difference below which two recordings' coefficients are the same [1].
DUPLICATE_TOL = 1e-9


class CalibrationError(ValueError):
    """A calibration that the checks refuse; the message names the worst finding."""


def parameter_group(name: str) -> str:
    """``"masses"``, ``"interfaces"``, ``"geometry"`` or ``"pressure course"`` of a field."""
    if name in SHAPE_FIELDS:
        return "pressure course"
    unit = UNITS.get(name, "")
    if unit in ("kg", "kg m^2"):
        return "masses"
    if unit in ("N/m", "N s/m"):
        return "interfaces"
    return "geometry"


@dataclass(frozen=True)
class CalibrationChecks:
    """The findings (module docstring): ``problems`` refuse, ``warnings`` do not."""

    shifts: dict[str, float]
    level_shift: float
    p1_ratio: tuple[float, ...]
    r2: dict[str, float]
    identified: int
    problems: tuple[str, ...] = ()
    warnings: tuple[str, ...] = ()
    duplicates: tuple[tuple[int, int], ...] = field(default_factory=tuple)

    @property
    def usable(self) -> bool:
        return not self.problems

    def to_dict(self) -> dict:
        return {
            "shifts": dict(self.shifts),
            "level_shift": self.level_shift,
            "p1_ratio": list(self.p1_ratio),
            "r2": dict(self.r2),
            "identified": self.identified,
            "problems": list(self.problems),
            "warnings": list(self.warnings),
            "duplicates": [list(d) for d in self.duplicates],
            "usable": self.usable,
        }


def duplicate_pairs(ys: list[np.ndarray]) -> list[tuple[int, int]]:
    """Pairs ``(i, j)`` of recordings whose coefficients agree to ``DUPLICATE_TOL``."""
    out = []
    for i in range(len(ys)):
        for j in range(i + 1, len(ys)):
            a, b = ys[i], ys[j]
            if a.shape == b.shape:
                scale = max(float(np.max(np.abs(a))), 1e-300)
                if float(np.max(np.abs(a - b))) <= DUPLICATE_TOL * scale:
                    out.append((i, j))
    return out


def _shifts(
    names: tuple[str, ...],
    xi: np.ndarray,
    prior_sd: np.ndarray,
    log_gains: np.ndarray,
    gain_sd: float,
) -> tuple[dict[str, float], float, float]:
    """The RMS shift of each parameter group [prior SDs], the overall level (``log A`` and
    the mean log gain, which move the prediction by one factor) and its shift [SDs]."""
    groups: dict[str, list[float]] = {}
    for n, v in zip(names, xi, strict=True):
        groups.setdefault(parameter_group(n), []).append(float(v))
    if log_gains.size:
        groups["sensor gains"] = list(np.asarray(log_gains) / gain_sd)
    shifts = {g: float(math.sqrt(np.mean(np.square(v)))) for g, v in groups.items()}
    level, level_var = 0.0, 0.0
    if "A" in names:
        i = names.index("A")
        level += float(xi[i] * prior_sd[i])
        level_var += float(prior_sd[i]) ** 2
    if log_gains.size:
        level += float(np.mean(log_gains))
        level_var += gain_sd**2 / log_gains.size
    level_shift = abs(level) / math.sqrt(level_var) if level_var > 0 else 0.0
    return shifts, level, level_shift


def check_calibration(
    *,
    names: tuple[str, ...],
    xi: np.ndarray,
    prior_sd: np.ndarray,
    log_gains: np.ndarray,
    gain_sd: float,
    channels: tuple[str, ...],
    p1: list[float],
    p1_design: float,
    r2: np.ndarray,
    identified: int,
    recordings: list[str],
    duplicates: list[tuple[int, int]],
    tolerance: float,
) -> CalibrationChecks:
    """The findings of one calibration (module docstring)."""
    problems, warnings = [], []
    shifts, level, level_shift = _shifts(names, xi, prior_sd, log_gains, gain_sd)
    for g, s in sorted(shifts.items(), key=lambda t: -t[1]):
        if s > SHIFT_REFUSE:
            problems.append(
                f"the calibration moved the {g} by {s:.3g} prior SDs (RMS) from the design "
                f"at tolerance {tolerance:g}: not a pump within that tolerance, or recordings "
                "scaled the same way throughout (check --units and the sensor sensitivities)"
            )
        elif s > SHIFT_WARNING:
            warnings.append(
                f"the calibration moved the {g} by {s:.3g} prior SDs (RMS): the pump seems "
                f"outside the stated tolerance {tolerance:g}; a larger --tolerance gives "
                "honest intervals"
            )
    if level_shift > SHIFT_REFUSE:
        problems.append(
            f"the overall level (piston area with the sensor gains) moved by {level_shift:.3g} "
            f"SDs (x{math.exp(level):.3g}): check --units and the sensor sensitivities"
        )
    ratios = tuple(float(v / p1_design) if p1_design > 0 else math.inf for v in p1)
    for name, r in zip(recordings, ratios, strict=True):
        if not (1.0 / P1_RATIO <= r <= P1_RATIO):
            problems.append(
                f"{name}: the fitted delivery pressure is {r:.3g} x the design's "
                f"{p1_design / 1e6:.3g} MPa: another machine, or a recording in other units?"
            )
    r2d = {c: float(v) for c, v in zip(channels, r2, strict=True)}
    worst = min(r2d, key=r2d.__getitem__)
    if r2d[worst] < MIN_R2:  # the most specific finding: first
        problems.insert(
            0,
            f"channel {worst}: the model explains {max(r2d[worst], -99.9):.3g} of its "
            "piston-order energy (R^2 < 0: it is further from the recording than zero): a "
            "wrong speed, a swapped or moved sensor, or another machine?",
        )
    else:
        for c, v in r2d.items():
            if v < WARN_R2:
                warnings.append(
                    f"channel {c}: the model explains only {v:.2f} of its piston-order "
                    "energy (R^2); later recordings are read against the commissioning one"
                )
    if identified < 1:
        problems.append(
            "the recordings determine none of the model's directions (no singular value above "
            "1): nothing to calibrate"
        )
    for i, j in duplicates:
        problems.append(
            f"{recordings[i]} and {recordings[j]} are the same recording (identical "
            "coefficients): give each commissioning recording once"
        )
    return CalibrationChecks(
        shifts,
        float(level_shift),
        ratios,
        r2d,
        int(identified),
        tuple(problems),
        tuple(warnings),
        tuple(duplicates),
    )
