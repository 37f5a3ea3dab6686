"""NI TDMS recordings: one channel object per channel, ``wf_increment`` [s] and
``wf_start_offset`` [s] for the time base, ``unit_string`` for the unit.
"""

from __future__ import annotations

import io
import logging

import numpy as np

from .base import _TACHO_RE, _clean, _Failed, _named, _Raw, _snap


class _Capture(logging.Filter):
    def __init__(self) -> None:
        super().__init__()
        self.messages: list[str] = []

    def filter(self, record: logging.LogRecord) -> bool:
        self.messages.append(record.getMessage())
        return False  # silenced: the reader reports the problem itself


def _read_tdms(data: bytes) -> _Raw:
    from nptdms import TdmsFile
    from nptdms.log import log_manager

    if data[:4] == b"TDSh":
        raise _Failed("a TDMS index file (.tdms_index), not the data file")
    if data[:4] != b"TDSm":
        raise _Failed("not a TDMS file (no TDSm header)")
    capture = _Capture()
    loggers = list(log_manager.loggers.values())
    for log in loggers:
        log.addFilter(capture)
    try:
        tdms = TdmsFile.read(io.BytesIO(data))
    finally:
        for log in loggers:
            log.removeFilter(capture)
    cut = [
        m
        for m in capture.messages
        if "less data" in m or "incomplete" in m or "not a multiple" in m
    ]
    if cut:
        raise _Failed(f"truncated TDMS file ({cut[0]})")
    raw, names, values, increments, skipped = _Raw(columns={}), [], [], {}, []
    entries = [(g.name, c) for g in tdms.groups() for c in g.channels()]
    short = [c.name for _, c in entries]
    for group, chan in entries:
        arr = chan[:]
        if arr.dtype.kind == "M":  # a timestamp channel: seconds from its first sample
            arr = (arr - arr[0]) / np.timedelta64(1, "s") if arr.size else arr
        elif arr.dtype.kind not in "biuf" or arr.size == 0:
            skipped.append(chan.name)
            continue
        name = chan.name if short.count(chan.name) == 1 else f"{group}/{chan.name}"
        names.append(name)
        values.append(np.asarray(arr, dtype=np.float64))
        props = chan.properties
        if "wf_increment" in props and float(props["wf_increment"]) > 0:
            increments[_clean(name)] = float(props["wf_increment"])
            raw.time_offset = float(props.get("wf_start_offset", 0.0))
        if "unit_string" in props:
            raw.column_units[_clean(name)] = str(props["unit_string"])
    raw.columns = _named(names, values)
    if increments:
        lo, hi = min(increments.values()), max(increments.values())
        if hi - lo > 1e-9 * hi:
            raise _Failed(
                f"channels have different sampling increments (wf_increment {lo:g} .. {hi:g} s)"
            )
        raw.fs = _snap(1.0 / lo)
    if skipped:
        raw.warnings.append(f"skipped non-numeric or empty channels: {', '.join(skipped)}")
    return raw


def _write_tdms(chans: dict[str, np.ndarray], fs: float, offset: float) -> bytes:
    from nptdms import ChannelObject, TdmsWriter

    buf = io.BytesIO()
    objects = [
        ChannelObject(
            "pumpwear",
            name,
            values,
            properties={
                "wf_increment": 1.0 / fs,
                "wf_start_offset": offset,
                "unit_string": "" if _TACHO_RE.match(name) else "m/s^2",
            },
        )
        for name, values in chans.items()
    ]
    with TdmsWriter(buf) as writer:
        writer.write_segment(objects)
    return buf.getvalue()
