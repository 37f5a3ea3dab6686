"""Typed sections of a dataset configuration: one frozen dataclass per TOML table.

``GenerateConfig.units``, ``.operating_points``, ``.wear`` and ``.noise`` are these,
built from the validated ``raw`` dict (``config.validate`` checks the values; here they
are only given their types). The worlds' keys of the same tables (``speed_ripple``,
``shape_tolerance``, the ``[sensors]`` and ``[model]`` tables) have defaults for configs
written before they existed and are read with ``worlds.setting``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from .grades import Grade


def _pair(value: Any) -> tuple[float, float]:
    low, high = value
    return float(low), float(high)


@dataclass(frozen=True)
class Posterior:
    """``[units.posterior]``: ``log|x| ~ N(mean, covariance)`` of the named fields [1]."""

    names: tuple[str, ...] = ()
    mean: tuple[float, ...] = ()
    covariance: tuple[tuple[float, ...], ...] = ()


@dataclass(frozen=True)
class UnitsSection:
    """``[units]``: how many pump units, and how each is drawn from ``[pump]``.

    Attributes
    ----------
    count : int
        Pump units (parameter realisations).
    tolerance : float
        Each non-fixed field times ``1 + tolerance U(-1, 1)`` [1].
    fixed : tuple of str
        Fields not perturbed.
    posterior : Posterior
        Fields drawn from a calibrated pump's posterior instead (empty: none).
    """

    count: int
    tolerance: float
    fixed: tuple[str, ...]
    posterior: Posterior

    @classmethod
    def from_raw(cls, u: dict[str, Any]) -> UnitsSection:
        post = u.get("posterior") or {}
        return cls(
            count=int(u["count"]),
            tolerance=float(u["tolerance"]),
            fixed=tuple(u["fixed"]),
            posterior=Posterior(
                names=tuple(post.get("names", ())),
                mean=tuple(float(v) for v in post.get("mean", ())),
                covariance=tuple(
                    tuple(float(v) for v in row) for row in post.get("covariance", ())
                ),
            ),
        )


@dataclass(frozen=True)
class OperatingPointsSection:
    """``[operating_points]``: the draws of (omega, p1, dp) and the resonance rule.

    Attributes
    ----------
    count : int
        Operating points per unit.
    omega : (float, float)
        Shaft speed range [rad/s].
    p1, dp : (float, float)
        Delivery pressure and pressure fluctuation ranges [Pa].
    resonance_margin : float
        Least relative distance of every piston order from each lightly damped mode [1].
    resonance_damping : float
        Damping ratio below which a mode is lightly damped [1].
    allow_resonance : bool
        Allow a speed range across such a mode.
    """

    count: int
    omega: tuple[float, float]
    p1: tuple[float, float]
    dp: tuple[float, float]
    resonance_margin: float
    resonance_damping: float
    allow_resonance: bool

    @classmethod
    def from_raw(cls, op: dict[str, Any]) -> OperatingPointsSection:
        return cls(
            count=int(op["count"]),
            omega=_pair(op["omega"]),
            p1=_pair(op["p1"]),
            dp=_pair(op["dp"]),
            resonance_margin=float(op["resonance_margin"]),
            resonance_damping=float(op["resonance_damping"]),
            allow_resonance=bool(op["allow_resonance"]),
        )


@dataclass(frozen=True)
class Sweep:
    """One ``[[wear.sweep]]`` entry: another element's factor, log-uniform in ``range`` [1]."""

    element: str
    range: tuple[float, float]


@dataclass(frozen=True)
class WearSection:
    """``[wear]``: the graded element, its grades and the limit rule, other worn elements.

    Attributes
    ----------
    element : str
        The graded element (``simulate.element_wear``).
    grades : tuple of Grade or None
        The explicit grades; ``None``: ``"auto"`` (from the measured limit).
    max_factor : float
        Top of the last grade [1].
    limit_tol : float
        The limit rule's change of the loop area per doubling [1].
    sweep : tuple of Sweep
        Other elements worn per test recording.
    """

    element: str
    grades: tuple[Grade, ...] | None
    max_factor: float
    limit_tol: float
    sweep: tuple[Sweep, ...]

    @classmethod
    def from_raw(cls, w: dict[str, Any]) -> WearSection:
        g = w["grades"]
        grades = (
            None
            if g == "auto"
            else tuple(Grade(str(d["name"]), float(d["low"]), float(d["high"])) for d in g)
        )
        return cls(
            element=str(w["element"]),
            grades=grades,
            max_factor=float(w["max_factor"]),
            limit_tol=float(w["limit_tol"]),
            sweep=tuple(Sweep(str(s["element"]), _pair(s["range"])) for s in w["sweep"]),
        )


@dataclass(frozen=True)
class NoiseSection:
    """``[noise]``: the measurement chain.

    Attributes
    ----------
    snr_db : tuple of float
        SNRs drawn per recording [dB]; ``inf`` noiseless.
    band_limit_hz : float
        Accelerometer band limit [Hz]; 0 ideal.
    adc_bits : int
        ADC quantisation bits; 0 none.
    adc_full_scale : float
        ADC full scale +- [m/s^2].
    """

    snr_db: tuple[float, ...]
    band_limit_hz: float
    adc_bits: int
    adc_full_scale: float

    @classmethod
    def from_raw(cls, nz: dict[str, Any]) -> NoiseSection:
        return cls(
            snr_db=tuple(float(v) for v in nz["snr_db"]),
            band_limit_hz=float(nz["band_limit_hz"]),
            adc_bits=int(nz["adc_bits"]),
            adc_full_scale=float(nz["adc_full_scale"]),
        )
