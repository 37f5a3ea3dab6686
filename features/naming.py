"""Feature column names ``<channel>__<group>__<name>``: what each one is, its unit, how it compares.

Groups
------
- ``time``: ``rms``, ``peak`` [m/s^2], ``crest``, ``kurtosis``, ``skewness``, ``sync``;
- ``order``: ``amp_<k>`` [m/s^2], ``rel_<k>`` [1], ``phase_<jn>`` [rad], ``centroid``;
- ``band``: ``rms_<lo>_<hi>`` [m/s^2], ``frac_<lo>_<hi>`` [1];
- ``trajectory`` (displacement-velocity loop) and ``trajectory_va``
  (velocity-acceleration loop): :func:`features.trajectory_descriptors`;
- ``ratio`` (every channel but the reference): ``rms`` and ``area`` over the
  reference channel's.

A group name with the suffix ``_ref`` (``order_ref``, ...) holds the same feature
referenced to a baseline recording (:mod:`features.reference`): a ratio for features of
kind ``"ratio"`` (dimensionless), a difference for ``"difference"``, a wrapped difference
for ``"angle"``.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from simulate.schema import FEATURE_SEP

from .descriptors import descriptor_kind

__all__ = [
    "GROUPS",
    "REF_SUFFIX",
    "FeatureInfo",
    "FeatureName",
    "feature_info",
    "parse_feature_name",
]

#: The feature groups, in the order they appear in a feature table.
GROUPS: tuple[str, ...] = ("time", "order", "band", "trajectory", "trajectory_va", "ratio")
#: Suffix of the group of a feature referenced to a baseline recording.
REF_SUFFIX = "_ref"

_TRAJ_UNITS = {
    "trajectory": {"area": "m^2/s", "x_pp": "m", "v_pp": "m/s"},
    "trajectory_va": {"area": "m^2/s^3", "v_pp": "m/s", "a_pp": "m/s^2"},
}


class FeatureName(NamedTuple):
    """The three parts of a feature column name ``<channel>__<group>__<name>``."""

    channel: str
    group: str
    name: str


class FeatureInfo(NamedTuple):
    """What a feature is: its parts, unit, whether it is dimensionless, how it compares.

    ``kind`` is ``"ratio"`` (positive, scale-like: compared and referenced by
    ratio), ``"difference"`` (bounded or signed: by difference) or ``"angle"`` (by
    wrapped difference, ``period`` [rad]).
    """

    channel: str
    group: str
    name: str
    unit: str
    scale_free: bool
    kind: str
    period: float | None


def parse_feature_name(name: str) -> FeatureName:
    """Split ``"<channel>__<group>__<name>"`` (e.g. ``P7_z__trajectory__area``) into its parts.

    Raises
    ------
    ValueError
        If ``name`` does not have three non-empty parts.
    """
    parts = str(name).split(FEATURE_SEP)
    if len(parts) != 3 or not all(parts):
        raise ValueError(
            f"feature name {name!r} is not of the form "
            f"'<channel>{FEATURE_SEP}<group>{FEATURE_SEP}<name>'"
        )
    return FeatureName(*parts)


def _absolute_info(name: str, ch: str, group: str, short: str) -> tuple[str, str, float | None]:
    unit, kind, period = "1", "ratio", None
    if group == "time":
        if short in ("rms", "peak"):
            unit = "m/s^2"
        elif short in ("skewness", "sync"):
            kind = "difference"
        elif short not in ("crest", "kurtosis"):
            raise ValueError(f"unknown time feature {name!r}")
    elif group == "order":
        if short.startswith("amp_"):
            unit = "m/s^2"
        elif short.startswith("phase_"):
            unit, kind, period = "rad", "angle", 2 * math.pi
        elif not (short.startswith("rel_") or short == "centroid"):
            raise ValueError(f"unknown order feature {name!r}")
    elif group == "band":
        if short.startswith("rms_"):
            unit = "m/s^2"
        elif short.startswith("frac_"):
            kind = "difference"
        else:
            raise ValueError(f"unknown band feature {name!r}")
    elif group in _TRAJ_UNITS:
        if short in _TRAJ_UNITS[group]:
            unit = _TRAJ_UNITS[group][short]
        else:
            kind, period = descriptor_kind(short)
            unit = "rad" if kind == "angle" else "1"
    elif group == "ratio":
        if short not in ("rms", "area"):
            raise ValueError(f"unknown ratio feature {name!r}")
    else:
        raise ValueError(
            f"unknown feature group {group!r} in {name!r}; known: {GROUPS} "
            f"(each also with the suffix {REF_SUFFIX!r})"
        )
    return unit, kind, period


def feature_info(name: str) -> FeatureInfo:
    """Unit, dimensionless flag and comparison kind of a feature column name.

    A referenced feature (group ``<group>_ref``) has the kind of its absolute feature and
    is dimensionless when that kind is ``"ratio"`` (a ratio of two values of one unit).

    Raises
    ------
    ValueError
        For a name that this extractor does not produce.
    """
    ch, group, short = parse_feature_name(name)
    base = group[: -len(REF_SUFFIX)] if group.endswith(REF_SUFFIX) else group
    unit, kind, period = _absolute_info(name, ch, base, short)
    if base != group and kind == "ratio":
        unit = "1"
    return FeatureInfo(ch, group, short, unit, unit in ("1", "rad"), kind, period)
