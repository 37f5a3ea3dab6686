"""WAV recordings (RIFF/WAVE, float or integer PCM).

WAV has no channel names: this package's writer stores them, with the unit and the time
offset, in a RIFF ``LIST/INFO`` ``ICMT`` chunk (``pumpwear channels=P1_x,P2_x;
units=m/s^2``) that the reader understands; other WAV files give channels ``ch0``,
``ch1``, ... Integer PCM is scaled to full scale [-1, 1) with a warning.
"""

from __future__ import annotations

import contextlib
import io
import re
import struct
import warnings
from collections.abc import Iterator

import numpy as np

from .base import _check_samples, _Failed, _named, _Raw


def _riff_chunks(data: bytes) -> Iterator[tuple[bytes, bytes]]:
    """``(id, body)`` of each chunk of a RIFF/WAVE file; _Failed if one is cut short."""
    if len(data) < 12 or data[:4] != b"RIFF" or data[8:12] != b"WAVE":
        raise _Failed("not a WAV file (no RIFF/WAVE header)")
    pos = 12
    while pos + 8 <= len(data):
        cid, size = data[pos : pos + 4], struct.unpack("<I", data[pos + 4 : pos + 8])[0]
        if pos + 8 + size > len(data):
            raise _Failed(
                f"truncated WAV file: chunk {cid.decode('latin-1')!r} declares {size} "
                f"bytes, {len(data) - pos - 8} present"
            )
        yield cid, data[pos + 8 : pos + 8 + size]
        pos += 8 + size + (size & 1)


def _read_wav(data: bytes) -> _Raw:
    from scipy.io import wavfile

    names, units, offset = None, None, 0.0
    if data[:4] not in (b"RIFF", b"RF64") or data[8:12] != b"WAVE":
        raise _Failed("not a WAV file (no RIFF/WAVE header)")
    if data[:4] == b"RIFF":
        ids = []
        for cid, body in _riff_chunks(data):
            ids.append(cid)
            if cid == b"LIST" and body[:4] == b"INFO":
                pos = 4
                while pos + 8 <= len(body):
                    sid, size = body[pos : pos + 4], struct.unpack("<I", body[pos + 4 : pos + 8])[0]
                    text = body[pos + 8 : pos + 8 + size].split(b"\0")[0].decode("utf-8", "replace")
                    if sid == b"ICMT" and (m := re.search(r"channels=([^;]*)", text)):
                        names = m.group(1).split(",")
                        if u := re.search(r"units=([^;\s]+)", text):
                            units = u.group(1)
                        if o := re.search(r"time_offset=([^;\s]+)", text):
                            with contextlib.suppress(ValueError):
                                offset = float(o.group(1))
                    pos += 8 + size + (size & 1)
        if b"fmt " not in ids or b"data" not in ids:
            raise _Failed("truncated or incomplete WAV file (no 'fmt ' or 'data' chunk)")
    raw = _Raw(columns={})
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # WavFileWarning about chunks scipy skips
            rate, samples = wavfile.read(io.BytesIO(data))
    except Exception as scipy_exc:
        import soundfile

        try:
            samples, rate = soundfile.read(io.BytesIO(data), dtype="float64", always_2d=True)
            subtype = soundfile.info(io.BytesIO(data)).subtype
        except Exception:
            raise _Failed(f"cannot decode the WAV data ({scipy_exc})") from None
        if subtype not in ("FLOAT", "DOUBLE"):
            raw.warnings.append(
                f"{subtype} samples scaled to full scale [-1, 1): the physical scale is unknown"
            )
    samples = np.asarray(samples)
    if samples.ndim == 1:
        samples = samples[:, None]
    if samples.dtype.kind in "iu":
        bits = 8 * samples.dtype.itemsize
        zero = 2.0 ** (bits - 1) if samples.dtype.kind == "u" else 0.0
        samples = samples.astype(np.float64)
        samples -= zero
        samples /= 2.0 ** (bits - 1)
        raw.warnings.append(
            f"integer PCM ({bits}-bit) scaled to full scale [-1, 1): the "
            "physical scale of the counts is unknown"
        )
    if names is None or len(names) != samples.shape[1]:
        names = [f"ch{j}" for j in range(samples.shape[1])]
    _check_samples(samples.size)
    raw.columns = _named(
        names, [np.array(samples[:, j], dtype=np.float64) for j in range(samples.shape[1])]
    )
    del samples
    raw.fs, raw.units = float(rate), units
    raw.time_offset = offset if np.isfinite(offset) else 0.0
    return raw


def _write_wav(chans: dict[str, np.ndarray], fs: float, offset: float) -> bytes:
    from scipy.io import wavfile

    if fs != round(fs):
        raise _Failed(f"WAV stores an integer sampling rate; fs={fs} Hz is not one")
    buf = io.BytesIO()
    wavfile.write(buf, int(round(fs)), np.column_stack(list(chans.values())).astype(np.float32))
    text = (
        f"pumpwear channels={','.join(chans)}; units=m/s^2; time_offset={float(offset)!r}"
    ).encode("ascii") + b"\0"
    info = b"INFO" + b"ICMT" + struct.pack("<I", len(text)) + text + b"\0" * (len(text) & 1)
    out = bytearray(buf.getvalue()) + b"LIST" + struct.pack("<I", len(info)) + info
    out[4:8] = struct.pack("<I", len(out) - 8)
    return bytes(out)
