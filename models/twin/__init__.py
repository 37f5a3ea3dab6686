"""A digital twin of one pump: the 13-DOF model calibrated to its healthy recordings.

``calibrate(recordings)`` fits the unit's parameters (MAP with a tolerance prior, Laplace
posterior) to one pump's as-commissioned recordings; ``Twin.identify(recording)`` reads the
swash-plate wear factor of a later recording by inverting the physics, with an interval,
grade probabilities and a consistency check; ``Twin.save`` / ``load_twin`` keep it in one
verified zip file. See ``docs/twin.md``.
"""

from .calibration import calibrate
from .identification import identify
from .persist import TWIN_SCHEMA_VERSION, load_twin, save_twin
from .twin import Twin, resolve_twin_grades
from .wear_estimate import WearEstimate

__all__ = [
    "TWIN_SCHEMA_VERSION",
    "Twin",
    "WearEstimate",
    "calibrate",
    "identify",
    "load_twin",
    "resolve_twin_grades",
    "save_twin",
]
