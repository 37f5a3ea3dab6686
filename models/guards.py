"""Checks that a model can be trained, or used, without giving a wrong answer.

``check_trainable`` refuses a split whose training or held-out rows hold a single class
(a classifier of one class answers that class with probability 1 whatever it is shown);
``check_bundles`` refuses a set of loaded model files that scoring could misread: two
files for one target, or a classifier whose labels are not what its target needs;
``check_baseline`` reads the commissioning recording itself by the plain features and
says when it does not look like the pump as new (every wear read against it would be
relative to a worn state).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import pandas as pd

__all__ = ["check_baseline", "check_bundles", "check_trainable"]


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
    from .scoring_variants import _target_of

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


def check_baseline(
    bundles: Sequence[Any],
    signals: Any,
    fs: float,
    *,
    name: str = "baseline",
    shaft_hz: float | None = None,
    tachometer: Any = None,
    pulses_per_rev: int = 1,
) -> list[str]:
    """Warnings when a baseline recording does not read as the pump when it was new.

    The recording is scored on its own by the ``plain`` variant of each model that has
    one (``models.scoring.score_recording``, no baseline): a grade model reading another
    grade than its first (``grade_order``, the least worn), or a ``beyond_limit`` model
    reading true, gives a warning; a baseline out of distribution, or no plain variant,
    gives none (nothing to judge by).

    Parameters
    ----------
    bundles : sequence of ModelBundle
    signals : mapping of str to array_like (N,)
        The baseline's channels [m/s^2].
    fs : float
        Its sampling rate [Hz].
    name : str
        How the warnings name it (its file).
    shaft_hz, tachometer, pulses_per_rev
        Its speed, as for ``score_recording``.
    """
    from .scoring import score_recording
    from .scoring_variants import _target_of

    out = []
    for bundle in bundles:
        if "plain" not in (bundle.variants or ()):
            continue
        target = _target_of(bundle.metadata["components"]["plain"], bundle.metadata)
        if target == "severity":
            continue
        res = score_recording(
            [bundle],
            signals,
            fs,
            shaft_hz=shaft_hz,
            name=name,
            tachometer=tachometer,
            pulses_per_rev=pulses_per_rev,
            use_variants=["plain"],
        )
        if res.ood:
            continue
        order = bundle.metadata.get("grade_order") or []
        if target == "grade" and order and res.grade not in (None, order[0]):
            out.append(
                f"the baseline {name} reads as {res.grade} (p {res.grade_probability:.2f}, "
                f"plain features), not {order[0]}: is it the pump as commissioned? Wear "
                "read against it is relative to its state"
            )
        if target == "beyond_limit" and res.beyond_limit:
            out.append(
                f"the baseline {name} reads as beyond the limit (p "
                f"{res.beyond_limit_probability:.2f}, plain features): is it the pump as "
                "commissioned? Wear read against it is relative to its state"
            )
    return out
