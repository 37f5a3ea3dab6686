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

from simulate.support import lazy_names

#: Where each public name lives (imported on first use).
_HOMES: dict[str, str] = {
    "band_edges": "spectral",
    "band_levels": "bands",
    "batch_dispersion": "segments",
    "band_features": "spectral",
    "baseline_rows": "reference",
    "channel_columns": "tables",
    "check_signal": "signals",
    "complete_revolutions": "integrate",
    "DatasetFeatures": "dataset",
    "DEFAULT_SHAFT_HZ_RANGE": "speed",
    "descriptor_change": "descriptors",
    "descriptor_kind": "descriptors",
    "DESCRIPTOR_KINDS": "descriptors",
    "descriptor_names": "descriptors",
    "estimate_shaft_hz": "speed",
    "extract": "extractor",
    "extract_dataset": "dataset",
    "feature_info": "naming",
    "FeatureExtractor": "extractor",
    "FeatureInfo": "naming",
    "FeatureName": "naming",
    "frequency_bands": "bands",
    "GROUPS": "naming",
    "integrate_orders": "integrate",
    "locate_shaft_hz": "speed",
    "LogAngleTransformer": "transform",
    "loop_descriptors": "descriptors",
    "MATCHES": "reference",
    "order_features": "spectral",
    "order_set": "spectral",
    "parse_feature_name": "naming",
    "phase_trajectory": "trajectory",
    "read_recording": "readers",
    "Recording": "readers",
    "recording_table": "tables",
    "RecordingError": "readers",
    "reference_to_baseline": "reference",
    "refine_shaft_hz": "speed",
    "revolution_segments": "segments",
    "segment_levels": "segments",
    "segment_orders": "segments",
    "shaft_hz_from_tachometer": "readers",
    "SpeedEstimate": "speed",
    "synchronous_average": "integrate",
    "synchronous_fit": "integrate",
    "synchronous_orders": "integrate",
    "SynchronousFit": "integrate",
    "synthesize_revolution": "integrate",
    "time_statistics": "spectral",
    "Trajectory": "trajectory",
    "trajectory_descriptors": "descriptors",
    "write_recording": "readers",
}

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
    "band_levels",
    "batch_dispersion",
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
    "frequency_bands",
    "integrate_orders",
    "locate_shaft_hz",
    "loop_descriptors",
    "order_features",
    "order_set",
    "parse_feature_name",
    "phase_trajectory",
    "read_recording",
    "refine_shaft_hz",
    "revolution_segments",
    "segment_levels",
    "segment_orders",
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


__getattr__, __dir__ = lazy_names(__name__, _HOMES)
