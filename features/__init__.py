"""Features of vibration recordings, computed from acceleration alone.

Phase trajectories (displacement-velocity and velocity-acceleration loops of one
synchronously averaged revolution), their area and shape descriptors, order
spectra and time-domain statistics; ``FeatureExtractor`` maps recordings to a
``pandas.DataFrame`` of named features for scikit-learn; ``extract_dataset`` writes
the feature table of a whole generated dataset. See ``docs/features.md``.
"""

from typing import Any

from .descriptors import (
    DESCRIPTOR_KINDS,
    descriptor_change,
    descriptor_kind,
    descriptor_names,
    loop_descriptors,
    trajectory_descriptors,
)
from .extractor import FeatureExtractor, extract
from .integrate import (
    SynchronousFit,
    complete_revolutions,
    integrate_orders,
    synchronous_average,
    synchronous_fit,
    synchronous_orders,
    synthesize_revolution,
)
from .naming import GROUPS, FeatureInfo, FeatureName, feature_info, parse_feature_name
from .readers import (
    Recording,
    RecordingError,
    read_recording,
    shaft_hz_from_tachometer,
    write_recording,
)
from .reference import MATCHES, baseline_rows, reference_to_baseline
from .signals import check_signal
from .spectral import band_edges, band_features, order_features, order_set, time_statistics
from .speed import DEFAULT_SHAFT_HZ_RANGE, SpeedEstimate, estimate_shaft_hz, refine_shaft_hz
from .tables import channel_columns, recording_table
from .trajectory import Trajectory, phase_trajectory
from .transform import LogAngleTransformer

__all__ = [
    "DEFAULT_SHAFT_HZ_RANGE",
    "DESCRIPTOR_KINDS",
    "DatasetFeatures",
    "FeatureExtractor",
    "FeatureInfo",
    "FeatureName",
    "GROUPS",
    "LogAngleTransformer",
    "MATCHES",
    "Recording",
    "RecordingError",
    "SpeedEstimate",
    "SynchronousFit",
    "Trajectory",
    "band_edges",
    "baseline_rows",
    "band_features",
    "channel_columns",
    "check_signal",
    "complete_revolutions",
    "descriptor_change",
    "descriptor_kind",
    "descriptor_names",
    "estimate_shaft_hz",
    "extract",
    "extract_dataset",
    "feature_info",
    "integrate_orders",
    "loop_descriptors",
    "order_features",
    "order_set",
    "parse_feature_name",
    "phase_trajectory",
    "read_recording",
    "refine_shaft_hz",
    "recording_table",
    "reference_to_baseline",
    "shaft_hz_from_tachometer",
    "synchronous_average",
    "synchronous_fit",
    "synchronous_orders",
    "synthesize_revolution",
    "time_statistics",
    "trajectory_descriptors",
    "write_recording",
]


def __getattr__(name: str) -> Any:
    """``extract_dataset`` and ``DatasetFeatures``, imported when first used (Parquet I/O)."""
    if name in ("extract_dataset", "DatasetFeatures"):
        from . import dataset

        return getattr(dataset, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
