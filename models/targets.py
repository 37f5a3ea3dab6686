"""The rows and targets of an evaluation: test rows, their targets, a saved model's rows.

Targets (``target_values``): ``"grade"`` (the grade names), ``"beyond_limit"``
(bool, the limit-trajectory detector; positive class ``True``) and ``"severity"``
(the natural logarithm of ``wear_factor``, at most that of the limit factor: beyond
the limit the phase trajectories change by less than 1 % per doubling of the factor,
so no recording tells 10 from 1e4; a severity at the limit reads ``>= limit``).

Rows with ``role == "baseline"`` (recordings of a unit as commissioned) serve as
references for the ``baseline`` variant and are never counted as test rows
(``is_test_row``); they go along with the rows they serve (``with_references``).
``evaluation_rows`` picks the rows a saved model is evaluated on (the held-out part of
its split on its own dataset). Used by ``models.training`` and ``models.evaluation`` (the
metrics of a model on these rows).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
import pandas as pd

from .kinds import TARGETS
from .metrics import _limit
from .splits import apply_split

__all__ = [
    "evaluation_rows",
    "grade_order",
    "infer_limit_factor",
    "is_test_row",
    "target_values",
    "with_references",
]


def target_values(
    table: pd.DataFrame, target: str, *, limit_factor: float | None = None
) -> np.ndarray:
    """The target of each row: grade names, ``beyond_limit`` (bool) or ``log(wear_factor)``.

    For ``"severity"`` with ``limit_factor`` [1], the log factor is capped at
    ``log(limit_factor)``: what the recordings can tell (see the module docstring).
    Raises ``ValueError`` for an unknown target or a missing column.
    """
    if target not in TARGETS:
        raise ValueError(f"target must be one of {', '.join(TARGETS)}, got {target!r}")
    col = {"grade": "grade", "beyond_limit": "beyond_limit", "severity": "wear_factor"}[target]
    if col not in table.columns:
        raise ValueError(f"table has no column {col!r} for target {target!r}")
    if target == "grade":
        return table["grade"].astype(str).to_numpy()
    if target == "beyond_limit":
        return table["beyond_limit"].astype(bool).to_numpy()
    f = pd.to_numeric(table["wear_factor"], errors="coerce").to_numpy(float)
    if not np.all(np.isfinite(f) & (f > 0)):
        raise ValueError("wear_factor must be finite and positive for the severity target")
    out = np.log(f)
    if limit_factor is not None:
        out = np.minimum(out, math.log(_limit(limit_factor)))
    return out


def is_test_row(table: pd.DataFrame) -> np.ndarray:
    """Boolean mask of the rows that count as test rows (``role != "baseline"``)."""
    if "role" not in table.columns:
        return np.ones(len(table), dtype=bool)
    return (table["role"].astype(str) != "baseline").to_numpy()


def with_references(table: pd.DataFrame, rows: np.ndarray) -> np.ndarray:
    """``rows`` plus the baseline rows of the units they belong to (sorted positions).

    The baseline variant references every recording to one of its unit's baseline
    recordings, so they go along with the rows they serve (never counted as test rows).
    """
    if "role" not in table.columns or "unit_id" not in table.columns:
        return np.sort(rows)
    units = set(table["unit_id"].iloc[rows])
    base = np.flatnonzero(~is_test_row(table) & table["unit_id"].isin(units).to_numpy())
    return np.union1d(rows, base)


def evaluation_rows(
    table: pd.DataFrame,
    metadata: Mapping[str, Any],
    identity: str | None,
    *,
    all_rows: bool = False,
) -> tuple[np.ndarray, str]:
    """The rows of ``table`` on which a saved model is evaluated, and what they are.

    On the dataset the model was trained on (``identity`` equals the dataset identity in
    the model's ``metadata``, which holds its ``split``) only the held-out part of the
    split counts; on any other dataset every test row does; ``all_rows`` takes every
    recording, training rows included. The baseline rows of the evaluated units go along
    (``with_references``).

    Parameters
    ----------
    table : DataFrame
        The dataset's recordings table.
    metadata : mapping
        The model file's metadata (``dataset``, ``split``).
    identity : str or None
        The identity of the dataset of ``table`` (its manifest's ``identity``).
    all_rows : bool
        Evaluate every recording.

    Returns
    -------
    rows : ndarray of int
        Sorted positions in ``table``.
    which : str
        A one-line description of the rows, for reports.
    """
    trained_on = (metadata.get("dataset") or {}).get("identity")
    is_test = is_test_row(table)
    if all_rows:
        rows, which = (
            np.arange(len(table)),
            "all recordings (all_rows=True; includes training rows)",
        )
    elif trained_on == identity and metadata.get("split"):
        split = apply_split(table[is_test].reset_index(drop=True), metadata["split"])
        rows = np.flatnonzero(is_test)[split.test]
        which = f"held-out part of the training split: {split.description}"
    else:
        rows = np.arange(len(table))
        which = "all recordings (a dataset the model was not trained on)"
    rows = rows[is_test[rows]]
    if len(rows):
        rows = with_references(table, rows)
    return rows, which


def infer_limit_factor(table: pd.DataFrame) -> float | None:
    """The limit factor bracketed by a table's labels: the smallest ``wear_factor`` of its
    ``beyond_limit`` rows (None when it has none or lacks the columns)."""
    if not {"wear_factor", "beyond_limit"} <= set(table.columns):
        return None
    beyond = table["beyond_limit"].astype(bool).to_numpy()
    if not beyond.any():
        return None
    return float(pd.to_numeric(table["wear_factor"]).to_numpy(float)[beyond].min())


def grade_order(table: pd.DataFrame) -> list[str]:
    """Grade names ordered by ``grade_index`` (healthy first), for tables and confusion matrices."""
    if "grade_index" not in table.columns:
        return sorted(table["grade"].astype(str).unique().tolist())
    pairs = table[["grade_index", "grade"]].drop_duplicates().sort_values("grade_index")
    return [str(g) for g in pairs["grade"]]
