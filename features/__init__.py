"""Features of vibration recordings, computed from acceleration alone.

Phase trajectories (displacement-velocity and velocity-acceleration loops of one
synchronously averaged revolution), their area and shape descriptors, order
spectra and time-domain statistics; ``FeatureExtractor`` maps recordings to a
``pandas.DataFrame`` of named features for scikit-learn; ``extract_dataset`` writes
the feature table of a whole generated dataset. See ``docs/features.md``.

Every name is imported from its module on first use (PEP 562): ``import features`` and
``import features.readers`` load no scikit-learn, so command lines start fast.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from simulate.support import lazy_package

# The public names: each imported from its module on first use (PEP 562), so that importing
# the package is cheap; type checkers and IDEs read this block as plain imports.
if TYPE_CHECKING:
    from .dataset import DatasetFeatures as DatasetFeatures
    from .dataset import extract_dataset as extract_dataset
    from .descriptors import loop_descriptors as loop_descriptors
    from .descriptors import trajectory_descriptors as trajectory_descriptors
    from .extractor import FeatureExtractor as FeatureExtractor
    from .extractor import extract as extract
    from .integrate import SynchronousFit as SynchronousFit
    from .integrate import synchronous_average as synchronous_average
    from .integrate import synchronous_fit as synchronous_fit
    from .naming import FeatureInfo as FeatureInfo
    from .naming import feature_info as feature_info
    from .readers import Recording as Recording
    from .readers import RecordingError as RecordingError
    from .readers import as_recording as as_recording
    from .readers import read_recording as read_recording
    from .readers import write_recording as write_recording
    from .reference import reference_to_baseline as reference_to_baseline
    from .signals import check_fs as check_fs
    from .signals import check_signal as check_signal
    from .spectral import order_features as order_features
    from .speed import ShaftSpeed as ShaftSpeed
    from .speed import resolve_shaft_hz as resolve_shaft_hz
    from .speed_estimate import SpeedEstimate as SpeedEstimate
    from .speed_estimate import estimate_shaft_hz as estimate_shaft_hz
    from .trajectory import Trajectory as Trajectory
    from .trajectory import phase_trajectory as phase_trajectory

__getattr__, __dir__, __all__ = lazy_package(__name__, __file__)
