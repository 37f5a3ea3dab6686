"""Universal File Format data set 58 (time responses), via ``pyuff``: one data set per
channel, the abscissa increment [s] for the rate, the ordinate label for the unit.
"""

from __future__ import annotations

import contextlib
import io
import re
import tempfile
from pathlib import Path

import numpy as np

from .base import (
    _FS_SNAP_REL,
    _TACHO_RE,
    _TIME_SCALE,
    _clean,
    _Failed,
    _fs_from_time,
    _named,
    _Raw,
    _snap,
    _time,
)


def _read_uff(data: bytes) -> _Raw:
    import pyuff

    text_lines = data.splitlines()
    if sum(ln.strip() == b"-1" for ln in text_lines) % 2:
        raise _Failed("truncated UFF file (a data set has no closing '-1' line)")
    with tempfile.TemporaryDirectory() as tmp:
        uff_path = Path(tmp) / "recording.uff"
        uff_path.write_bytes(data)
        with contextlib.redirect_stdout(io.StringIO()):
            sets = pyuff.UFF(str(uff_path)).read_sets()
    sets = [sets] if isinstance(sets, dict) else list(sets)
    if not sets:
        raise _Failed("no UFF data sets found (not a Universal File?)")
    series = [
        s
        for s in sets
        if s.get("type") == 58
        and s.get("func_type") in (0, 1)
        and not np.iscomplexobj(s.get("data"))
    ]
    if not series:
        kinds = sorted({f"{s.get('type')}/{s.get('func_type', '-')}" for s in sets})
        raise _Failed(f"no time-response data sets (type 58, function type 1); found {kinds}")
    raw = _Raw(columns={})
    if len(series) < len(sets):
        raw.warnings.append(
            f"skipped {len(sets) - len(series)} UFF sets that are not real time responses"
        )
    ids = [str(s.get("id1", "")).strip() for s in series]
    use_ids = all(i and i.upper() != "NONE" for i in ids) and len(set(ids)) == len(ids)
    names, values, increments = [], [], []
    for s, ident in zip(series, ids, strict=True):
        name = ident if use_ids else f"node{s.get('rsp_node')}_dir{s.get('rsp_dir')}"
        values_s = np.asarray(s["data"], dtype=np.float64)
        if "num_pts" in s and int(s["num_pts"]) != values_s.size:
            raise _Failed(
                f"truncated UFF data set {name!r}: {values_s.size} of {int(s['num_pts'])} values"
            )
        scale = _TIME_SCALE.get(str(s.get("abscissa_axis_units_lab", "s")).strip().lower(), 1.0)
        if s.get("abscissa_spacing") == 1 and float(s.get("abscissa_inc", 0)) > 0:
            increments.append(float(s["abscissa_inc"]) * scale)
            raw.time_offset = float(s.get("abscissa_min", 0.0)) * scale
        elif s.get("x") is not None:
            increments.append(1.0 / _fs_from_time(f"{name} abscissa", np.asarray(s["x"]) * scale))
        names.append(name)
        values.append(values_s)
        label = str(s.get("ordinate_axis_units_lab", "")).strip()
        if label and label.upper() != "NONE":
            raw.column_units[_clean(name)] = label
    raw.columns = _named(names, values)
    if increments:
        lo, hi = min(increments), max(increments)
        if hi - lo > _FS_SNAP_REL * hi:
            raise _Failed(f"data sets have different abscissa increments ({lo:g} .. {hi:g} s)")
        raw.fs = _snap(1.0 / lo)
    return raw


def _write_uff(chans: dict[str, np.ndarray], fs: float, offset: float) -> bytes:
    import pyuff

    t = _time(chans, fs, offset)
    sets = []
    for i, (name, values) in enumerate(chans.items()):
        m = re.match(r"^P(\d+)_([xyz])$", name)
        node, direction = (int(m.group(1)), "xyz".index(m.group(2)) + 1) if m else (i + 1, 0)
        tacho = bool(_TACHO_RE.match(name))
        sets.append(
            pyuff.prepare_58(
                binary=0,
                func_type=1,
                id1=name,
                rsp_node=node,
                rsp_dir=direction,
                ref_node=0,
                ref_dir=0,
                data=values,
                x=t,
                abscissa_spacing=1,
                abscissa_spec_data_type=17,
                abscissa_axis_units_lab="s",
                ordinate_spec_data_type=0 if tacho else 12,
                ordinate_axis_units_lab="NONE" if tacho else "m/s^2",
                orddenom_spec_data_type=0,
                z_axis_spec_data_type=0,
            )
        )
    with tempfile.TemporaryDirectory() as tmp:
        uff_path = Path(tmp) / "recording.uff"
        with contextlib.redirect_stdout(io.StringIO()):
            pyuff.UFF(str(uff_path)).write_sets(sets, mode="overwrite")
        return uff_path.read_bytes()
