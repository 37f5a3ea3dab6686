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
    from .bands import band_levels as band_levels, frequency_bands as frequency_bands
    from .dataset import DatasetFeatures as DatasetFeatures, extract_dataset as extract_dataset
    from .descriptors import (
        DESCRIPTOR_KINDS as DESCRIPTOR_KINDS,
        descriptor_change as descriptor_change,
        descriptor_kind as descriptor_kind,
        descriptor_names as descriptor_names,
        loop_descriptors as loop_descriptors,
        trajectory_descriptors as trajectory_descriptors,
    )
    from .extractor import FeatureExtractor as FeatureExtractor, extract as extract
    from .integrate import (
        SynchronousFit as SynchronousFit,
        complete_revolutions as complete_revolutions,
        integrate_orders as integrate_orders,
        synchronous_average as synchronous_average,
        synchronous_fit as synchronous_fit,
        synchronous_orders as synchronous_orders,
        synthesize_revolution as synthesize_revolution,
    )
    from .naming import (
        GROUPS as GROUPS,
        FeatureInfo as FeatureInfo,
        FeatureName as FeatureName,
        feature_info as feature_info,
        parse_feature_name as parse_feature_name,
    )
    from .readers import (
        Recording as Recording,
        RecordingError as RecordingError,
        read_recording as read_recording,
        shaft_hz_from_tachometer as shaft_hz_from_tachometer,
        write_recording as write_recording,
    )
    from .reference import (
        MATCHES as MATCHES,
        baseline_rows as baseline_rows,
        reference_to_baseline as reference_to_baseline,
    )
    from .segments import (
        batch_dispersion as batch_dispersion,
        revolution_segments as revolution_segments,
        segment_levels as segment_levels,
        segment_orders as segment_orders,
    )
    from .signals import check_signal as check_signal
    from .spectral import (
        band_edges as band_edges,
        band_features as band_features,
        order_features as order_features,
        order_set as order_set,
        time_statistics as time_statistics,
    )
    from .speed import (
        DEFAULT_SHAFT_HZ_RANGE as DEFAULT_SHAFT_HZ_RANGE,
        SpeedEstimate as SpeedEstimate,
        estimate_shaft_hz as estimate_shaft_hz,
        locate_shaft_hz as locate_shaft_hz,
        refine_shaft_hz as refine_shaft_hz,
    )
    from .tables import channel_columns as channel_columns, recording_table as recording_table
    from .trajectory import Trajectory as Trajectory, phase_trajectory as phase_trajectory
    from .transform import LogAngleTransformer as LogAngleTransformer

__getattr__, __dir__, __all__ = lazy_package(__name__, __file__)
