"""The Łatas & Stojek 13-DOF model of the WPTO2-10 axial piston swash-plate pump.

parameters (Table 1) -> matrices (eqs. 1-14) -> harmonic solution (Fourier series
and superposition) -> motion at measurement points.
"""

from typing import Any

from .matrices import SystemMatrices, assemble, load_distribution
from .modal import Modes, modes
from .parameters import (
    WEAR_ELEMENTS,
    PumpParameters,
    consistent_geometry,
    element_wear,
    geometry_residual,
    swash_plate_wear,
)
from .points import POINTS, MeasurementPoint
from .pressure import COURSES, load_sum_harmonics, load_sums, pressure_course, pressure_fourier
from .schema import AXES, DEFAULT_CHANNELS, DOFS, channel_name, parse_channel
from .solve import Response, frf, harmonic_amplitudes, harmonic_response, steady_state

__all__ = [
    "AXES",
    "COURSES",
    "DEFAULT_CHANNELS",
    "DOFS",
    "POINTS",
    "WEAR_ELEMENTS",
    "MeasurementPoint",
    "Modes",
    "PumpParameters",
    "Response",
    "SystemMatrices",
    "assemble",
    "channel_name",
    "consistent_geometry",
    "element_wear",
    "frf",
    "geometry_residual",
    "harmonic_amplitudes",
    "harmonic_response",
    "load_distribution",
    "load_sum_harmonics",
    "load_sums",
    "modes",
    "parse_channel",
    "pressure_course",
    "pressure_fourier",
    "steady_state",
    "swash_plate_wear",
    "time_domain",
]


def __getattr__(name: str) -> Any:
    """``time_domain``, imported when first used (it needs scipy.integrate)."""
    if name == "time_domain":
        from .timedomain import time_domain

        return time_domain
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
