"""Labelled vibration datasets across graded wear (the engine of ``pipelines.generate``).

``load_config`` -> ``make_plan`` (limit, grades, units, operating points, shards)
-> ``generate`` (Parquet shards + ``_manifest.json``). See ``docs/dataset.md``.
"""

from .config import ConfigError, GenerateConfig, Grade, build_config, default_raw, load_config
from .plan import Plan, Shard, make_plan, resonance_margin
from .store import MANIFEST, config_hash, dataset_identity, generate, read_manifest

__all__ = [
    "MANIFEST",
    "ConfigError",
    "GenerateConfig",
    "Grade",
    "Plan",
    "Shard",
    "build_config",
    "config_hash",
    "dataset_identity",
    "default_raw",
    "generate",
    "load_config",
    "make_plan",
    "read_manifest",
    "resonance_margin",
]
