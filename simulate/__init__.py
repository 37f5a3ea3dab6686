"""The Łatas & Stojek 13-DOF model of the WPTO2-10 axial piston swash-plate pump.

parameters (Table 1) -> matrices (eqs. 1-14) -> harmonic solution (Fourier series
and superposition) -> motion at measurement points.

Every name is imported from its module on first use (PEP 562): ``import simulate`` (and
``simulate.support``, which every layer uses) costs no SciPy until the physics runs.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from .support import lazy_package

# The public names: each imported from its module on first use (PEP 562), so that importing
# the package is cheap; type checkers and IDEs read this block as plain imports.
if TYPE_CHECKING:
    from .matrices import SystemMatrices as SystemMatrices
    from .matrices import assemble as assemble
    from .modal import Modes as Modes
    from .modal import modes as modes
    from .parameters import WEAR_ELEMENTS as WEAR_ELEMENTS
    from .parameters import PumpParameters as PumpParameters
    from .parameters import consistent_geometry as consistent_geometry
    from .parameters import element_wear as element_wear
    from .parameters import swash_plate_wear as swash_plate_wear
    from .points import POINTS as POINTS
    from .points import MeasurementPoint as MeasurementPoint
    from .pressure import COURSES as COURSES
    from .pressure import pressure_course as pressure_course
    from .pressure import pressure_fourier as pressure_fourier
    from .schema import AXES as AXES
    from .schema import DEFAULT_CHANNELS as DEFAULT_CHANNELS
    from .schema import DOFS as DOFS
    from .schema import channel_name as channel_name
    from .schema import parse_channel as parse_channel
    from .solve import Response as Response
    from .solve import frf as frf
    from .solve import harmonic_amplitudes as harmonic_amplitudes
    from .solve import harmonic_response as harmonic_response
    from .solve import steady_state as steady_state
    from .timedomain import time_domain as time_domain

__getattr__, __dir__, __all__ = lazy_package(__name__, __file__)
