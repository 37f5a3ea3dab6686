"""The Łatas & Stojek 13-DOF model of the WPTO2-10 axial piston swash-plate pump.

parameters (Table 1) -> matrices (eqs. 1-14) -> harmonic solution (Fourier series
and superposition) -> motion at measurement points.

Every name is imported from its module on first use (PEP 562): ``import simulate`` (and
``simulate.support``, which every layer uses) costs no SciPy until the physics runs.
"""

from .support import lazy_names

#: Where each public name lives (imported on first use).
_HOMES: dict[str, str] = {
    "assemble": "matrices",
    "AXES": "schema",
    "channel_name": "schema",
    "consistent_geometry": "parameters",
    "COURSES": "pressure",
    "DEFAULT_CHANNELS": "schema",
    "DOFS": "schema",
    "element_wear": "parameters",
    "frf": "solve",
    "geometry_residual": "parameters",
    "harmonic_amplitudes": "solve",
    "harmonic_response": "solve",
    "load_distribution": "matrices",
    "load_sum_harmonics": "pressure",
    "load_sums": "pressure",
    "MeasurementPoint": "points",
    "Modes": "modal",
    "modes": "modal",
    "parse_channel": "schema",
    "POINTS": "points",
    "pressure_course": "pressure",
    "pressure_fourier": "pressure",
    "PumpParameters": "parameters",
    "Response": "solve",
    "steady_state": "solve",
    "swash_plate_wear": "parameters",
    "SystemMatrices": "matrices",
    "time_domain": "timedomain",
    "WEAR_ELEMENTS": "parameters",
}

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

__getattr__, __dir__ = lazy_names(__name__, _HOMES)
