"""Reading a dataset written by ``generate``: one reader and one rule for every command.

A dataset directory is usable when its ``_manifest.json`` says ``complete``, its schema
version is one this package reads, and every part file the manifest names is present
with the number of rows the manifest gives and the columns of the others.
``check_dataset`` applies that rule; ``read_dataset`` applies it, reads the recordings as
one ``pandas.DataFrame`` (sorted by ``recording_id``), with the ``role`` column filled in
(``"test"``) for datasets written before baseline recordings existed (schema version 1),
and checks their labels against the manifest (``check_labels``): an edited part file
that contradicts itself is refused, never trained on.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from ..schema import DATASET_SCHEMA_VERSION
from .store import MANIFEST, dataset_identity, read_manifest

__all__ = ["check_dataset", "check_labels", "dataset_files", "read_dataset", "split_roles"]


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
    planned_files = manifest.get("planned_files")
    if planned_files is not None and sorted(planned_files) != sorted(f["name"] for f in files):
        raise ValueError(f"{directory / MANIFEST}: its file table does not match the plan")
    missing = [f["name"] for f in files if not (directory / f["name"]).is_file()]
    if missing:
        more = f" and {len(missing) - 3} more" if len(missing) > 3 else ""
        raise ValueError(f"{directory}: part file(s) missing: {', '.join(missing[:3])}{more}")
    first = None
    for f in files:
        path = directory / f["name"]
        try:
            meta = pq.read_metadata(path)
            schema = meta.schema.to_arrow_schema()
        except (OSError, pa.ArrowException) as exc:
            raise ValueError(f"{path}: not a readable Parquet file ({exc})") from None
        if meta.num_rows != f.get("rows"):
            raise ValueError(
                f"{path}: holds {meta.num_rows} recordings, the manifest says "
                f"{f.get('rows')}; regenerate the dataset"
            )
        if first is None:
            first = (path, schema)
        elif not schema.equals(first[1]):
            raise ValueError(f"{path}: {_schema_difference(schema, first[1], first[0].name)}")
    manifest["identity"] = manifest.get("identity") or dataset_identity(manifest)
    return manifest


def _schema_difference(schema: pa.Schema, other: pa.Schema, other_name: str) -> str:
    """One line saying how a part file's columns differ from another's."""
    mine = dict(zip(schema.names, schema.types, strict=True))
    theirs = dict(zip(other.names, other.types, strict=True))
    missing = [n for n in theirs if n not in mine]
    extra = [n for n in mine if n not in theirs]
    typed = [
        f"{n} ({mine[n]}, not {theirs[n]})" for n in mine if n in theirs and mine[n] != theirs[n]
    ]
    parts = [
        ("lacks", missing),
        ("has the extra", extra),
        ("has other types of", typed),
    ]
    said = "; ".join(
        f"{what} column(s) {', '.join(cols[:4])}{' ...' if len(cols) > 4 else ''}"
        for what, cols in parts
        if cols
    )
    return (
        f"its columns differ from those of {other_name} ({said or 'column order'}): not a part "
        "file of this dataset; regenerate the dataset"
    )


#: Relative slack of a wear factor at its grade's edges [1]: the generator draws
#: ``exp(uniform(log low, log high))``, exact to a few ulps.
_EDGE = 1e-9


def check_labels(table: pd.DataFrame, manifest: dict[str, Any], where: str | Path) -> None:
    """``ValueError`` naming a recording whose labels contradict the manifest or each other.

    The rules of the generator: ``recording_id`` unique; ``grade`` one of the manifest's
    grades and ``grade_index`` its position; a test recording's ``wear_factor`` within
    its grade's ``[low, high)``, a baseline recording's exactly 1 in the first grade;
    ``beyond_limit`` true exactly when ``wear_factor >= limit_factor`` (never without a
    limit factor). Only the columns the table holds, and what the manifest gives, are
    checked.
    """
    cols = set(table.columns)
    ids = table["recording_id"].astype(str)
    dup = ids[ids.duplicated()]
    if not dup.empty:
        raise ValueError(f"{where}: recording_id {dup.iloc[0]!r} occurs more than once")
    grades = manifest.get("grades") or []
    names = [g["name"] for g in grades]

    def refuse(i: int, what: str) -> None:
        raise ValueError(f"{where}: recording {ids.iloc[i]!r}: {what}; regenerate the dataset")

    if "grade" in cols and names:
        grade = table["grade"].astype(str).to_numpy()
        unknown = [i for i, g in enumerate(grade) if g not in names]
        if unknown:
            refuse(
                unknown[0],
                f"grade {grade[unknown[0]]!r} is none of the manifest's "
                f"grades ({', '.join(names)})",
            )
        index = np.array([names.index(g) for g in grade])
        if "grade_index" in cols:
            bad = np.flatnonzero(table["grade_index"].to_numpy() != index)
            if bad.size:
                i = int(bad[0])
                refuse(
                    i,
                    f"grade_index {table['grade_index'].iloc[i]} is not that of its "
                    f"grade {grade[i]!r} ({index[i]})",
                )
        if "wear_factor" in cols:
            f = table["wear_factor"].to_numpy(dtype=float)
            low = np.array([grades[k]["low"] for k in index]) * (1 - _EDGE)
            high = np.array([grades[k]["high"] for k in index]) * (1 + _EDGE)
            base = (
                table["role"].astype(str).to_numpy() == "baseline"
                if "role" in cols
                else np.zeros(len(table), dtype=bool)
            )
            ok = np.where(base, (f == 1.0) & (index == 0), (f >= low) & (f <= high))
            bad = np.flatnonzero(~ok)
            if bad.size:
                i = int(bad[0])
                g = grades[index[i]]
                rule = (
                    f"a baseline recording has wear factor 1 in the grade {names[0]!r}"
                    if base[i]
                    else f"its grade {g['name']!r} holds [{g['low']:g}, {g['high']:g})"
                )
                refuse(i, f"wear_factor {f[i]:g} with grade {grade[i]!r}, but {rule}")
    if "beyond_limit" in cols and "wear_factor" in cols and "limit_factor" in manifest:
        lim = manifest["limit_factor"]
        f = table["wear_factor"].to_numpy(dtype=float)
        want = np.zeros(len(f), dtype=bool) if lim is None else f >= float(lim)
        bad = np.flatnonzero(table["beyond_limit"].to_numpy(dtype=bool) != want)
        if bad.size:
            i = int(bad[0])
            refuse(
                i,
                f"beyond_limit {bool(table['beyond_limit'].iloc[i])} but wear_factor "
                f"{f[i]:g} against the limit factor {lim if lim is None else f'{lim:g}'}",
            )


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
    check_labels(table, manifest, directory)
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
