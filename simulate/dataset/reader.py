"""Reading a dataset written by ``generate``: one reader and one rule for every command.

A dataset directory is usable when its ``_manifest.json`` says ``complete``, its schema
version is one this package reads, and every part file the manifest names is present
with the number of rows the manifest gives. ``check_dataset`` applies that rule;
``read_dataset`` applies it and returns the recordings as one ``pandas.DataFrame``
(sorted by ``recording_id``), with the ``role`` column filled in (``"test"``) for
datasets written before baseline recordings existed (schema version 1).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from ..schema import DATASET_SCHEMA_VERSION
from .store import MANIFEST, dataset_identity, read_manifest

__all__ = ["check_dataset", "dataset_files", "read_dataset", "split_roles"]


def check_dataset(directory: str | Path) -> dict[str, Any]:
    """The manifest of a complete, readable dataset; ``ValueError`` naming what is wrong.

    Checks: the directory exists and holds a manifest; ``status == "complete"``; the schema
    version is not newer than this package's; every planned part file exists and its
    Parquet footer holds the row count the manifest records.
    """
    directory = Path(directory)
    if not directory.is_dir():
        raise ValueError(
            f"{directory}: no such dataset directory (make one with python -m pipelines.generate)"
        )
    manifest = read_manifest(directory)
    if manifest.get("format") != "pumpwear-dataset":
        raise ValueError(f"{directory / MANIFEST}: not a pumpwear dataset manifest")
    version = manifest.get("schema_version")
    if not isinstance(version, int) or version < 1:
        raise ValueError(f"{directory / MANIFEST}: invalid schema_version {version!r}")
    if version > DATASET_SCHEMA_VERSION:
        raise ValueError(
            f"{directory}: dataset schema version {version} is newer than this "
            f"pumpwear reads ({DATASET_SCHEMA_VERSION}); upgrade pumpwear"
        )
    if manifest.get("status") != "complete":
        planned = len(manifest.get("planned_files") or [])
        have = sum(1 for n in manifest.get("planned_files") or [] if (directory / n).is_file())
        raise ValueError(
            f"{directory}: the dataset is incomplete ({have} of {planned} part "
            "files written); rerun pipelines.generate with the same arguments "
            "to finish it"
        )
    files = manifest.get("files")
    if not isinstance(files, list) or not files:
        raise ValueError(f"{directory / MANIFEST}: lists no part files")
    planned = manifest.get("planned_files")
    if planned is not None and sorted(planned) != sorted(f["name"] for f in files):
        raise ValueError(f"{directory / MANIFEST}: its file table does not match the plan")
    missing = [f["name"] for f in files if not (directory / f["name"]).is_file()]
    if missing:
        more = f" and {len(missing) - 3} more" if len(missing) > 3 else ""
        raise ValueError(f"{directory}: part file(s) missing: {', '.join(missing[:3])}{more}")
    for f in files:
        path = directory / f["name"]
        try:
            rows = pq.read_metadata(path).num_rows
        except (OSError, pa.ArrowException) as exc:
            raise ValueError(f"{path}: not a readable Parquet file ({exc})") from None
        if rows != f.get("rows"):
            raise ValueError(
                f"{path}: holds {rows} recordings, the manifest says "
                f"{f.get('rows')}; regenerate the dataset"
            )
    manifest["identity"] = manifest.get("identity") or dataset_identity(manifest)
    return manifest


def dataset_files(directory: str | Path, manifest: dict[str, Any] | None = None) -> list[Path]:
    """The part files of a checked dataset, in sorted order (never other ``*.parquet``)."""
    directory = Path(directory)
    manifest = check_dataset(directory) if manifest is None else manifest
    return [directory / name for name in sorted(f["name"] for f in manifest["files"])]


def read_dataset(
    directory: str | Path, *, columns: Sequence[str] | None = None
) -> tuple[pd.DataFrame, dict[str, Any]]:
    """All recordings of a dataset (``check_dataset`` first) and its manifest.

    Parameters
    ----------
    directory : path
        A directory written by ``python -m pipelines.generate``.
    columns : sequence of str, optional
        Read only these columns (``recording_id`` is always read).

    Returns
    -------
    table : pandas.DataFrame
        One row per recording, sorted by ``recording_id``, index ``0 ... n - 1``. Datasets
        of schema version 1 get ``role = "test"`` on every row.
    manifest : dict
    """
    manifest = check_dataset(directory)
    files = dataset_files(directory, manifest)
    cols = None
    if columns is not None:
        cols = list(dict.fromkeys(["recording_id", *columns]))
        names = set(pq.read_schema(files[0]).names)
        wanted = [c for c in cols if c in names]
        lost = [c for c in cols if c not in names and c != "role"]
        if lost:
            raise ValueError(f"{directory}: the dataset has no column(s) {', '.join(lost)}")
        cols = wanted
    try:
        table = pa.concat_tables([pq.read_table(f, columns=cols) for f in files]).to_pandas()
    except (OSError, pa.ArrowException) as exc:
        raise ValueError(f"{directory}: cannot read the Parquet files ({exc})") from None
    if "role" not in table.columns and (columns is None or "role" in columns):
        table["role"] = "test"
    table = table.sort_values("recording_id", kind="stable").reset_index(drop=True)
    return table, manifest


def split_roles(table: pd.DataFrame) -> tuple[pd.DataFrame, pd.DataFrame]:
    """``(test rows, baseline rows)`` of a recording table (all rows are test without ``role``).

    Raises ``ValueError`` for a ``role`` value other than ``"baseline"`` and ``"test"``.
    """
    if "role" not in table.columns:
        return table, table.iloc[0:0]
    role = table["role"].astype(str)
    bad = sorted(set(role) - {"baseline", "test"})
    if bad:
        raise ValueError(
            f"unknown role value(s) {', '.join(map(repr, bad))}; expected 'baseline' or 'test'"
        )
    return table[role == "test"], table[role == "baseline"]
