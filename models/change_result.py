"""What the change detector returns: ``ChangeResult``, its ``ChangedFeature`` and a ``Signature``.

``models.change.ChangeDetector.score`` returns a ``ChangeResult`` (``to_dict()`` for JSON);
``CHANGE_KEYS`` are the fields a scoring result carries (``pipelines.score --baseline``,
``models.monitor``). A ``Signature`` is one recording's segment features, what the
detector fits to and compares (its batch-means dispersion: ``features.segments``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from features.segments import batch_dispersion

__all__ = ["CHANGE_KEYS", "ChangeResult", "ChangedFeature", "Signature"]

#: The fields of a ``ChangeResult`` that a scoring result carries (``pipelines.score
#: --baseline``, ``pipelines.monitor``).
CHANGE_KEYS: tuple[str, ...] = ("changed", "change_score", "change_p_value")


@dataclass(frozen=True)
class ChangedFeature:
    """One feature of a ``ChangeResult``: where, how much, how sure.

    Attributes
    ----------
    channel : str
    kind : {"order", "band"}
    label : str
        ``"order 6"`` or ``"1122-1413 Hz"``.
    change_db : float
        Level of the later recording over the commissioning level [dB] (amplitude).
    z : float
        The allowance-corrected standardised change ``(|d| - a) / se`` [1].
    p_value : float
        This feature's p-value alone (before Bonferroni) [1].
    """

    channel: str
    kind: str
    label: str
    change_db: float
    z: float
    p_value: float

    def to_dict(self) -> dict[str, Any]:
        return {f: getattr(self, f) for f in self.__dataclass_fields__}


@dataclass(frozen=True)
class ChangeResult:
    """The verdict of ``ChangeDetector.score`` on one recording; ``to_dict()`` for JSON.

    Attributes
    ----------
    changed : bool
        ``change_p_value <= false_alarm``.
    change_score : float
        The largest allowance-corrected standardised change over the features [1].
    change_p_value : float
        Family-wise (Bonferroni) p-value of "nothing changed" [1].
    changed_most : tuple of ChangedFeature
        The features with the smallest p-values, smallest first.
    false_alarm : float
        The stated false-alarm rate [1].
    n_features : int
        Features compared.
    shaft_hz, baseline_shaft_hz : float
        The recording's and the commissioning recordings' (geometric mean) shaft speeds [Hz].
    allowance_db : float
        The operating-point allowance ``a`` [dB].
    segments : int
        Segments of the recording.
    warnings : tuple of str
    """

    changed: bool
    change_score: float
    change_p_value: float
    changed_most: tuple[ChangedFeature, ...]
    false_alarm: float
    n_features: int
    shaft_hz: float
    baseline_shaft_hz: float
    allowance_db: float
    segments: int
    warnings: tuple[str, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        out = {f: getattr(self, f) for f in self.__dataclass_fields__}
        out["changed_most"] = [c.to_dict() for c in self.changed_most]
        out["warnings"] = list(self.warnings)
        return out


@dataclass(frozen=True, eq=False)
class Signature:
    """Segment features of one recording: ``values`` (S, J) [ln units] named by ``keys``."""

    name: str
    values: np.ndarray
    keys: tuple[tuple[str, str, int], ...]  # (channel, "order" | "band", order or band index)
    shaft_hz: float
    fs: float

    @property
    def segments(self) -> int:
        return int(self.values.shape[0])

    def dispersion(self, blocks: int = 4) -> float:
        """Batch-means inflation of the variance of the segment mean, >= 1 [1]
        (``features.segments.batch_dispersion``)."""
        return batch_dispersion(self.values, blocks)
