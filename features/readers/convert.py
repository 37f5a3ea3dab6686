"""The one conversion of what users hand over as a recording into a :class:`Recording`.

:func:`as_recording` accepts a :class:`Recording` (returned as it is), any object with
``channels`` and ``fs`` attributes, a mapping ``{"channels": {name: samples}, "fs": Hz,
"shaft_hz": Hz (optional), "name": str (optional)}`` or a row of the generator's table (a
``pandas.Series`` with channel columns ``P<k>_<axis>``, ``fs`` [Hz] and ``omega`` [rad/s];
its speed is then known). Consumers call it once at their public edge instead of parsing
dicts or rows their own way.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from simulate.schema import is_channel_name

from .base import Recording


def as_recording(recording: Any, name: str = "recording") -> Recording:
    """One recording as a :class:`Recording` (see the module docstring).

    Parameters
    ----------
    recording : Recording, object with ``channels`` and ``fs``, mapping or table row
    name : str
        Its name in messages (its ``source``) when it carries none of its own.

    Raises
    ------
    ValueError
        Naming what is wrong: a row without ``fs``, a mapping without ``channels`` or
        ``fs``, ``channels`` that is not a mapping, or a type that is none of these.
    """
    if isinstance(recording, Recording):
        return recording
    try:
        import pandas as pd
    except ImportError:  # pragma: no cover - pandas is a dependency
        pd = None
    if pd is not None and isinstance(recording, pd.Series):
        if "fs" not in recording.index:
            raise ValueError(f"{name}: a table row needs an 'fs' column [Hz]")
        return _row_recording(recording, name)
    if (
        hasattr(recording, "channels")
        and hasattr(recording, "fs")
        and not isinstance(recording, Mapping)
    ):
        return Recording(
            _samples(recording.channels, name),
            float(recording.fs),
            source=str(getattr(recording, "source", name)),
            shaft_hz=getattr(recording, "shaft_hz", None),
        )
    if isinstance(recording, Mapping):
        if "channels" not in recording or "fs" not in recording:
            raise ValueError(f"{name}: a recording mapping needs 'channels' and 'fs' keys")
        chans = recording["channels"]
        if not isinstance(chans, Mapping):
            raise ValueError(f"{name}: 'channels' must map channel names to sample arrays")
        shaft = recording.get("shaft_hz")
        return Recording(
            _samples(chans, name),
            float(recording["fs"]),
            source=str(recording.get("name", name)),
            shaft_hz=None if shaft is None else float(shaft),
        )
    raise ValueError(
        f"{name}: expected a features.Recording, a mapping with 'channels' and "
        f"'fs', or a table row; got {type(recording).__name__}"
    )


def _samples(chans: Mapping[Any, Any], name: str) -> dict[str, np.ndarray]:
    # flattened, as every consumer read them: an (n, 1) column of a MAT or NPZ file is n samples
    out = {str(k): np.asarray(v, dtype=float).ravel() for k, v in chans.items()}
    n = {a.size for a in out.values()}
    if len(n) > 1:
        raise ValueError(f"{name}: channels have different lengths {sorted(n)}")
    return out


def _row_recording(row: Any, name: str) -> Recording:
    chans = {
        str(c): np.asarray(row[c], dtype=float)
        for c in row.index
        if is_channel_name(str(c)) and _is_samples(row[c])
    }
    omega = row.get("omega")
    shaft = float(omega) / (2 * math.pi) if omega is not None and np.isfinite(omega) else None
    rid = row.get("recording_id")
    return Recording(
        chans, float(row["fs"]), source=str(rid) if rid is not None else name, shaft_hz=shaft
    )


def _is_samples(value: Any) -> bool:
    return isinstance(value, np.ndarray | list | tuple) and np.ndim(value) == 1 and len(value) > 1
