"""Splits that cannot leak: whole pump units, or a range of operating conditions, held out.

Recordings of one simulated pump unit (one draw of the Table 1 tolerances) are
near-identical apart from wear and noise; a random split of rows would put the
same unit, at the same operating point, on both sides and measure memory, not
diagnosis. The splits here hold out whole groups (``group_split``,
``leave_units_out``) or a range of operating conditions (``operating_range_split``).
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

__all__ = ["Split", "apply_split", "group_split", "leave_units_out", "operating_range_split"]


@dataclass(frozen=True)
class Split:
    """Row positions of a train/test split and what was held out.

    ``train, test = split`` unpacks it, and a list of splits can be given to
    scikit-learn as ``cv=``.

    Attributes
    ----------
    train, test : ndarray of int
        Positions (``table.iloc``) of the training and test rows.
    kind : str
        ``"group"`` or ``"operating_range"``.
    held_out : dict
        Column -> held-out values (``"group"``), or ``{column: [lo, hi]}`` of the test
        range (``"operating_range"``).
    description : str
        One line for reports.
    dropped : int
        Rows in neither part (a multi-column group split drops rows that share a
        value with both sides).
    """

    train: np.ndarray
    test: np.ndarray
    kind: str
    held_out: dict
    description: str
    dropped: int = 0
    params: dict = field(default_factory=dict)

    def __iter__(self) -> Iterator[np.ndarray]:
        return iter((self.train, self.test))

    def to_dict(self) -> dict:
        """JSON-able description (kind, held-out values, parameters, sizes) to store."""
        return {
            "kind": self.kind,
            "held_out": self.held_out,
            "params": self.params,
            "description": self.description,
            "n_train": int(self.train.size),
            "n_test": int(self.test.size),
            "dropped": int(self.dropped),
        }


def _columns(table: pd.DataFrame, by: str | Sequence[str]) -> list[str]:
    cols = [by] if isinstance(by, str) else list(by)
    if not cols:
        raise ValueError("by must name at least one column")
    missing = [c for c in cols if c not in table.columns]
    if missing:
        raise ValueError(f"table has no column(s) {', '.join(missing)} to group by")
    return cols


def _plain(v: Any) -> Any:
    return v.item() if isinstance(v, np.generic) else v


def _group_rows(
    table: pd.DataFrame, cols: list[str], held: dict[str, list]
) -> tuple[np.ndarray, np.ndarray, int]:
    in_test = np.ones(len(table), dtype=bool)
    in_train = np.ones(len(table), dtype=bool)
    for c in cols:
        isin = table[c].isin(held[c]).to_numpy()
        in_test &= isin
        in_train &= ~isin
    dropped = int(len(table) - in_test.sum() - in_train.sum())
    return np.flatnonzero(in_train), np.flatnonzero(in_test), dropped


def group_split(
    table: pd.DataFrame,
    by: str | Sequence[str] = ("unit_id",),
    *,
    test_size: float = 0.25,
    seed: int = 0,
) -> Split:
    """Hold out whole groups: no value of any ``by`` column is on both sides.

    For each column of ``by``, a random ``test_size`` fraction of its distinct values
    (at least one, at most all but one) is held out. Test rows hold a held-out value
    in every column; training rows hold none; rows with a mix are dropped. With the
    default ``by=("unit_id",)`` whole pump units are held out (and with them their
    operating points, which are drawn per unit).

    Parameters
    ----------
    table : DataFrame
        One row per recording.
    by : str or sequence of str
        Grouping column(s), e.g. ``"unit_id"`` or ``("unit_id", "operating_point")``.
    test_size : float
        Fraction of each column's distinct values held out [1], in (0, 1).
    seed : int
        Seed of the choice.
    """
    cols = _columns(table, by)
    if not 0.0 < float(test_size) < 1.0:
        raise ValueError(f"test_size must lie in (0, 1), got {test_size!r}")
    rng = np.random.default_rng(seed)
    held: dict[str, list] = {}
    for c in cols:
        values = np.sort(table[c].dropna().unique())
        if values.size < 2:
            raise ValueError(
                f"column {c!r} has {values.size} distinct value(s); a group split needs at least 2"
            )
        k = min(max(1, int(round(float(test_size) * values.size))), values.size - 1)
        held[c] = sorted(_plain(v) for v in rng.permutation(values)[:k])
    train, test, dropped = _group_rows(table, cols, held)
    if train.size == 0 or test.size == 0:
        raise ValueError(f"group split by {', '.join(cols)} leaves an empty side")
    desc = (
        f"grouped split by {', '.join(cols)}: held out "
        + "; ".join(f"{c} = {', '.join(map(str, held[c]))}" for c in cols)
        + f" ({test.size} test, {train.size} train rows"
        + (f", {dropped} dropped)" if dropped else ")")
    )
    return Split(
        train,
        test,
        "group",
        held,
        desc,
        dropped,
        {"by": cols, "test_size": float(test_size), "seed": int(seed)},
    )


def leave_units_out(
    table: pd.DataFrame, *, n_splits: int | None = None, by: str = "unit_id", seed: int = 0
) -> list[Split]:
    """Cross-validation folds that each hold out whole units (every unit is tested once).

    ``n_splits=None`` leaves one unit out per fold; otherwise the units are shuffled
    (``seed``) and dealt into ``n_splits`` folds.
    """
    (col,) = _columns(table, by)
    units = np.sort(table[col].dropna().unique())
    k = units.size if n_splits is None else int(n_splits)
    if not 2 <= k <= units.size:
        raise ValueError(
            f"n_splits must lie in [2, {units.size}] for {units.size} values of "
            f"{col!r}, got {n_splits!r}"
        )
    order = units if n_splits is None else np.random.default_rng(seed).permutation(units)
    folds = []
    for f in range(k):
        held = {col: sorted(_plain(v) for v in order[f::k])}
        train, test, _ = _group_rows(table, [col], held)
        desc = f"fold {f + 1}/{k}: held out {col} = {', '.join(map(str, held[col]))}"
        folds.append(
            Split(
                train,
                test,
                "group",
                held,
                desc,
                0,
                {"by": [col], "fold": f, "n_splits": k, "seed": int(seed)},
            )
        )
    return folds


def operating_range_split(
    table: pd.DataFrame,
    column: str = "omega",
    *,
    threshold: float | None = None,
    train: str = "low",
) -> Split:
    """Train on one range of an operating condition and test on the other.

    Rows with ``column <= threshold`` form the low range, the rest the high range
    (``threshold`` default: the median). ``train="low"`` trains on the low range
    and tests on the high one; ``"high"`` the reverse. Use it for ``omega``
    [rad/s], ``p1`` [Pa] or ``dp`` [Pa] to see whether a model extrapolates to
    speeds or pressures it has not seen.
    """
    (col,) = _columns(table, column)
    if train not in ("low", "high"):
        raise ValueError(f"train must be 'low' or 'high', got {train!r}")
    x = pd.to_numeric(table[col], errors="coerce").to_numpy(float)
    if not np.all(np.isfinite(x)):
        raise ValueError(f"column {col!r} must be numeric and finite")
    thr = float(np.median(x)) if threshold is None else float(threshold)
    low = x <= thr
    tr, te = (low, ~low) if train == "low" else (~low, low)
    if not tr.any() or not te.any():
        raise ValueError(
            f"threshold {thr!r} on {col!r} leaves an empty side (range {x.min()!r} .. {x.max()!r})"
        )
    lo, hi = float(x[te].min()), float(x[te].max())
    rel = "<=" if train == "low" else ">"
    desc = (
        f"operating-range split on {col}: train {train} ({col} {rel} {thr:.6g}), "
        f"test {lo:.6g} .. {hi:.6g} ({te.sum()} test, {tr.sum()} train rows)"
    )
    return Split(
        np.flatnonzero(tr),
        np.flatnonzero(te),
        "operating_range",
        {col: [lo, hi]},
        desc,
        0,
        {"column": col, "threshold": thr, "train": train},
    )


def apply_split(table: pd.DataFrame, split: dict) -> Split:
    """Rebuild a stored split (``Split.to_dict()``) on ``table`` from what it held out."""
    kind, held, params = split.get("kind"), split.get("held_out"), split.get("params", {})
    if kind == "group" and isinstance(held, dict):
        cols = _columns(table, list(held))
        train, test, dropped = _group_rows(table, cols, held)
        return Split(
            train, test, "group", held, str(split.get("description", "")), dropped, dict(params)
        )
    if kind == "operating_range":
        return operating_range_split(
            table, params["column"], threshold=params["threshold"], train=params["train"]
        )
    raise ValueError(f"unknown split description {split!r}")
