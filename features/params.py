"""Checks of the :class:`features.FeatureExtractor` hyperparameters, at ``fit``.

Each hyperparameter is checked by itself (type and range), with a one-line message that
names it; what depends on the data (channels present, ``fs`` high enough) is checked
where the data are read.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
import pandas as pd

from simulate.schema import FEATURE_SEP

from ._comb import check_range as _check_range
from .naming import GROUPS
from .reference import MATCHES

__all__ = ["check_params"]


def check_params(est: Any) -> None:
    """Raise ``ValueError`` naming the first bad hyperparameter of the extractor ``est``."""
    if not isinstance(est.scale_free, bool | np.bool_):
        raise ValueError(f"scale_free must be True or False, got {est.scale_free!r}")
    b = est.baseline
    if not (b is True or b is False or isinstance(b, pd.DataFrame | Mapping)):
        raise ValueError(
            "baseline must be True, False, a recordings table or a mapping "
            f"{{channel: samples}}, got {type(b).__name__}"
        )
    if est.baseline_match not in MATCHES:
        raise ValueError(
            f"baseline_match must be one of {', '.join(MATCHES)}, got {est.baseline_match!r}"
        )
    if est.groups is not None:
        g = est.groups
        if isinstance(g, str) or not g or any(x not in GROUPS for x in g):
            raise ValueError(
                f"groups must be a non-empty sequence of {', '.join(GROUPS)}, got {g!r}"
            )
    chans = est.channels
    if chans is not None:
        if (
            isinstance(chans, str)
            or not all(isinstance(c, str) for c in chans)
            or len(chans) == 0
            or len(set(chans)) != len(chans)
        ):
            raise ValueError(
                f"channels must be a non-empty sequence of distinct names, got {est.channels!r}"
            )
        bad = [c for c in est.channels if FEATURE_SEP in c or not c]
        if bad:
            raise ValueError(f"channel names may not contain {FEATURE_SEP!r}: {bad}")
    n = _count(est.n_pistons, "n_pistons", 1)
    _count(est.max_order, "max_order", n)
    _count(est.shaft_orders, "shaft_orders", 0)
    _count(est.piston_orders, "piston_orders", 1)
    _count(est.phase_orders, "phase_orders", 0)
    _count(est.sidebands, "sidebands", 0)
    _count(est.n_fourier, "n_fourier", 0)
    _count(est.min_revolutions, "min_revolutions", 1)
    if est.samples_per_rev is not None:
        _count(est.samples_per_rev, "samples_per_rev", 2 * est.max_order + 1)
    _positive(est.fs, "fs [Hz]", allow_none=True)
    _positive(est.shaft_hz, "shaft_hz [Hz]", allow_none=True)
    _check_range(est.shaft_hz_range)


def _positive(value: Any, name: str, *, allow_none: bool = False) -> float | None:
    if value is None and allow_none:
        return None
    if (
        isinstance(value, bool)
        or not isinstance(value, int | float | np.number)
        or not math.isfinite(float(value))
        or value <= 0
    ):
        raise ValueError(f"{name} must be a positive number, got {value!r}")
    return float(value)


def _count(value: Any, name: str, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)
