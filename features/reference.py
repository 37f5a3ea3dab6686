"""Referencing features to a baseline recording of the same pump.

A feature of kind ``"ratio"`` is divided by the baseline's, one of kind
``"difference"`` has the baseline's subtracted, and an ``"angle"`` the wrapped
difference (:func:`reference`). Which recording serves as a row's baseline
(:func:`baseline_rows`):

* **As commissioned** (the data hold rows with ``role == "baseline"``: the unit as
  built, wear factor exactly 1): one baseline row of the same ``unit_id``, at the same
  ``operating_point`` (``match="same_op"``) or at another one (``match="other_op"``: the
  next operating point of that unit in sorted order, cyclically), which is what a user
  has who recorded the pump once when it was commissioned and later at other
  conditions. A baseline row itself is referenced to another baseline row of its own
  (unit, operating point) when there is one, else to itself.
* **Without baseline rows** (datasets written before schema version 2, or tables
  without ``role``): one *other* recording of the same unit and operating point with
  their lowest ``grade_index`` (the first in row order that is not the row itself),
  i.e. a random healthy recording; the row itself when it is its group's only one.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd

from .naming import REF_SUFFIX, feature_info, parse_feature_name

__all__ = [
    "MATCHES",
    "baseline_rows",
    "mean_features",
    "reference",
    "reference_names",
    "reference_to_baseline",
]

#: How a row is matched to an as-commissioned baseline row.
MATCHES: tuple[str, ...] = ("same_op", "other_op")
_META = ("unit_id", "operating_point", "grade_index")


def _kinds(names: Sequence[str]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Masks of ratio / difference features and the period of angle features (NaN if none)."""
    infos = [feature_info(nm) for nm in names]
    ratio = np.array([i.kind == "ratio" for i in infos], dtype=bool)
    diff = np.array([i.kind == "difference" for i in infos], dtype=bool)
    period = np.array([i.period if i.kind == "angle" else np.nan for i in infos], dtype=float)
    return ratio, diff, period


def mean_features(vals: np.ndarray, names: Sequence[str]) -> np.ndarray:
    """Column means of feature rows (n, m), circular means for angles."""
    _, _, period = _kinds(names)
    mean = vals.mean(axis=0)
    ang = np.isfinite(period)
    if ang.any():
        z = np.exp(2j * np.pi * vals[:, ang] / period[ang]).mean(axis=0)
        mean[ang] = np.angle(z) * period[ang] / (2 * np.pi)
    return mean


def reference(vals: np.ndarray, base: np.ndarray, names: Sequence[str]) -> np.ndarray:
    """Features (n, m) referenced to baseline features (n, m) or (m,) of the same names."""
    ratio, diff, period = _kinds(names)
    out = np.array(vals, dtype=float, copy=True)
    b = np.broadcast_to(base, vals.shape)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = vals[:, ratio] / b[:, ratio]
    both_zero = (vals[:, ratio] == 0) & (b[:, ratio] == 0)
    out[:, ratio] = np.where(both_zero, 1.0, r)
    out[:, diff] = vals[:, diff] - b[:, diff]
    ang = np.isfinite(period)
    if ang.any():
        p = period[ang]
        out[:, ang] = np.mod(vals[:, ang] - b[:, ang] + p / 2, p) - p / 2
    return out


def reference_names(names: Sequence[str]) -> list[str]:
    """Names of the referenced features: group ``<group>_ref``."""
    out = []
    for nm in names:
        ch, group, short = parse_feature_name(nm)
        out.append(f"{ch}__{group}{REF_SUFFIX}__{short}")
    return out


def _check_meta(meta: pd.DataFrame, n: int) -> pd.DataFrame:
    missing = [c for c in _META if c not in meta.columns]
    if missing:
        raise ValueError(f"referencing to a baseline needs the column(s) {', '.join(missing)}")
    if len(meta) != n:
        raise ValueError("features and meta must have the same rows")
    return meta.reset_index(drop=True)


def baseline_rows(meta: pd.DataFrame, *, match: str = "same_op") -> tuple[np.ndarray, str]:
    """Position of each row's baseline row, and which rule chose it.

    Parameters
    ----------
    meta : pandas.DataFrame
        ``unit_id``, ``operating_point``, ``grade_index`` and, optionally, ``role``.
    match : {"same_op", "other_op"}
        With as-commissioned rows: the same operating point or another one.

    Returns
    -------
    positions : ndarray of int
        ``positions[i]`` is the row whose features serve as row ``i``'s baseline.
    rule : str
        ``"as_commissioned"`` or ``"lowest_grade"`` (see the module docstring).

    Raises
    ------
    ValueError
        For an unknown ``match``, a unit without baseline rows (when others have them), or
        ``"other_op"`` for a unit recorded at one operating point only.
    """
    if match not in MATCHES:
        raise ValueError(f"match must be one of {', '.join(MATCHES)}, got {match!r}")
    m = _check_meta(meta, len(meta))
    n = len(m)
    unit = m["unit_id"].to_numpy().tolist()  # plain Python values (and in messages)
    op = m["operating_point"].to_numpy().tolist()
    role = m["role"].astype(str).to_numpy() if "role" in m.columns else np.full(n, "test")
    is_base = role == "baseline"
    out = np.empty(n, dtype=int)
    if is_base.any():
        by_cell: dict[tuple, list[int]] = {}
        for b in np.flatnonzero(is_base):
            by_cell.setdefault((unit[b], op[b]), []).append(int(b))
        ops_of: dict = {}
        for u, o in by_cell:
            ops_of.setdefault(u, []).append(o)
        for u in ops_of:
            ops_of[u] = sorted(ops_of[u])
        for i in range(n):
            u, o = unit[i], op[i]
            if u not in ops_of:
                raise ValueError(f"unit {u} has no baseline (as-commissioned) recording")
            if is_base[i] or match == "same_op":
                cell = by_cell.get((u, o))
                if cell is None:
                    raise ValueError(f"unit {u} has no baseline recording at operating point {o}")
                others = [j for j in cell if j != i]
                out[i] = others[0] if others else cell[0]
            else:
                others = [x for x in ops_of[u] if x != o]
                if not others:
                    raise ValueError(
                        f"match='other_op': unit {u} has no baseline recording "
                        f"at an operating point other than {o}"
                    )
                nxt = next((x for x in others if x > o), others[0])
                out[i] = by_cell[(u, nxt)][0]
        return out, "as_commissioned"
    grade = m["grade_index"].to_numpy()
    for _, idx in m.groupby(["unit_id", "operating_point"], sort=False).indices.items():
        healthy = idx[grade[idx] == grade[idx].min()]
        out[idx] = np.where(
            idx == healthy[0], healthy[1] if healthy.size > 1 else healthy[0], healthy[0]
        )
    return out, "lowest_grade"


def reference_to_baseline(
    features: pd.DataFrame, meta: pd.DataFrame, *, match: str = "same_op"
) -> pd.DataFrame:
    """Reference each row's features to its baseline row (:func:`baseline_rows`).

    Parameters
    ----------
    features : pandas.DataFrame
        Feature columns ``<channel>__<group>__<name>`` (absolute values), one row per
        recording.
    meta : pandas.DataFrame
        Same rows (aligned by position): ``unit_id``, ``operating_point``,
        ``grade_index`` and, when the data hold as-commissioned recordings, ``role``.
    match : {"same_op", "other_op"}
        Which as-commissioned recording (see the module docstring).

    Returns
    -------
    pandas.DataFrame
        Same shape, labels and column names: each feature divided by (kind ``"ratio"``) or
        minus (``"difference"``, wrapped for ``"angle"``) that of the row's baseline.

    Notes
    -----
    One baseline recording, not the mean of several, is what scoring has: one recording
    of the pump, with its own noise. Referencing the training rows the same way keeps the
    referenced features' spread (and so the OOD detector's threshold) the same at training
    and at scoring time.
    """
    pos, _ = baseline_rows(_check_meta(meta, len(features)), match=match)
    vals = features.to_numpy(dtype=float)
    out = reference(vals, vals[pos], list(features.columns))
    return pd.DataFrame(out, columns=features.columns, index=features.index)
