"""Labelled vibration datasets across graded wear (the engine of ``pipelines.generate``).

``load_config`` -> ``make_plan`` (limit, grades, units, operating points, shards)
-> ``generate`` (Parquet shards + ``_manifest.json``); ``world_config`` builds the
configuration of a pump that is not exactly the model (``WORLDS``). See ``docs/dataset.md``.
"""

from .config import ConfigError, GenerateConfig, build_config, default_raw, load_config
from .grades import Grade
from .plan import ROLES, Item, Plan, Shard, make_plan
from .reader import check_dataset, dataset_files, read_dataset, split_roles
from .store import MANIFEST, config_hash, dataset_identity, generate, read_manifest
from .worlds import WORLDS, world_config

__all__ = [
    "MANIFEST",
    "ROLES",
    "WORLDS",
    "Item",
    "ConfigError",
    "GenerateConfig",
    "Grade",
    "Plan",
    "Shard",
    "build_config",
    "check_dataset",
    "config_hash",
    "dataset_files",
    "dataset_identity",
    "default_raw",
    "generate",
    "load_config",
    "make_plan",
    "read_dataset",
    "read_manifest",
    "split_roles",
    "world_config",
]
