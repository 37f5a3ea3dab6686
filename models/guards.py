"""Checks that a model can be trained, or used, without giving a wrong answer.

``check_trainable`` refuses a split whose training or held-out rows hold a single class
(a classifier of one class answers that class with probability 1 whatever it is shown);
``check_bundles`` refuses a set of loaded model files that scoring could misread: two
files for one target, or a classifier whose labels are not what its target needs.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import pandas as pd

__all__ = ["check_bundles", "check_trainable"]


def _shown(values: Sequence[Any]) -> str:
    return ", ".join(map(str, values[:5])) + (", ..." if len(values) > 5 else "")


def check_trainable(
    table: pd.DataFrame, y: np.ndarray, train: np.ndarray, test: np.ndarray, target: str
) -> None:
    """``ValueError`` unless the training and the held-out rows each hold two classes.

    Parameters
    ----------
    table : DataFrame
        The recordings the rows ``train`` and ``test`` index.
    y : ndarray (n,)
        The target values of ``table`` (labels, or the log wear factor for severity).
    train, test : ndarray of int
        Positions of the training and the held-out rows.
    target : {"grade", "beyond_limit", "severity"}
        For ``"severity"`` the classes are the wear grades (column ``grade``, else the
        distinct wear factors): a regressor fitted within one grade cannot tell another.
    """
    if target == "severity":
        labels = (
            table["grade"].astype(str).to_numpy() if "grade" in table.columns else np.asarray(y)
        )
        what, whats = "wear grade", "wear grades"
    else:
        labels, what, whats = np.asarray(y), "class", "classes"
    for rows, side in ((train, "training"), (test, "held-out")):
        found = list(pd.unique(labels[np.asarray(rows, dtype=int)]))
        if len(found) < 2:
            held = f"only the {what} {_shown(found)}" if found else "no recordings"
            raise ValueError(
                f"cannot train a {target} model: the {side} rows ({len(rows)} recordings) hold "
                f"{held}; the training and the held-out rows each need at least two "
                f"{whats} (generate a dataset with more grades, units or recordings)"
            )


def _target(bundle: Any) -> str:
    from .scoring import _target_of

    comps = bundle.metadata["components"]
    first = (bundle.variants or ("model",))[0]
    return _target_of(comps[first], bundle.metadata)


def check_bundles(bundles: Sequence[Any]) -> list[str]:
    """The target of each loaded model file; ``ValueError`` for a set scoring could misread.

    Refused: two files for the same target (which one would answer?), a classifier with
    fewer than two labels, and a ``beyond_limit`` classifier whose labels are not
    exactly ``False`` and ``True``.
    """
    targets: dict[str, Any] = {}
    for bundle in bundles:
        target = _target(bundle)
        if target in targets:
            raise ValueError(
                f"{targets[target].path} and {bundle.path} are both {target} "
                "models; give one model per target"
            )
        targets[target] = bundle
        if target == "severity":
            continue
        for name, info in bundle.metadata["components"].items():
            labels = info.get("labels")
            if labels is None:
                continue
            if len(labels) < 2:
                raise ValueError(
                    f"{bundle.path}: the {target} model ({name}) knows only the "
                    f"class {_shown(labels)}; it cannot tell anything apart "
                    "(retrain it on data with at least two classes)"
                )
            if target == "beyond_limit" and sorted(map(repr, labels)) != ["False", "True"]:
                raise ValueError(
                    f"{bundle.path}: the beyond_limit model ({name}) has labels "
                    f"{_shown(labels)}, not False and True"
                )
    return list(targets)
