"""Loading a generated dataset for the train/evaluate commands (one line errors)."""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from simulate.dataset import dataset_identity, read_manifest

from ._cli import UserError


def load_dataset(directory: Path) -> tuple[pd.DataFrame, dict]:
    """The recording table and manifest of a dataset directory written by pipelines.generate."""
    directory = Path(directory)
    if not directory.is_dir():
        raise UserError(f"{directory}: no such dataset directory (make one with "
                        "python -m pipelines.generate)")  # fmt: skip
    manifest = read_manifest(directory)
    if manifest.get("status") != "complete":
        raise UserError(f"{directory}: the dataset is incomplete (rerun pipelines.generate "
                        "with the same arguments to finish it)")  # fmt: skip
    missing = [f["name"] for f in manifest["files"] if not (directory / f["name"]).is_file()]
    if missing:
        raise UserError(f"{directory}: part file(s) missing: {', '.join(missing[:3])}")
    try:
        table = pd.read_parquet(directory)
    except Exception as exc:  # noqa: BLE001 - pyarrow raises many kinds for bad files
        raise UserError(f"{directory}: cannot read the Parquet files ({exc})") from None
    table = table.sort_values("recording_id", kind="stable").reset_index(drop=True)
    manifest["identity"] = manifest.get("identity") or dataset_identity(manifest)
    return table, manifest
