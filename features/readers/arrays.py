"""MATLAB (v5 and v7.3/HDF5) and NumPy NPZ recordings: one variable per channel.

Arrays with one non-singleton dimension ((N,), (N, 1), MATLAB's (1, N)) are channels;
CWRU names ``X097_DE_time`` become ``DE``; a scalar ``fs``/``Fs``/``sample_rate``/
``SampleRate`` gives the rate [Hz], ``X097RPM`` goes to ``metadata["rpm"]``, a scalar
``time_offset`` [s] and a ``units`` string are the writer's own. NPZ archives are read
without pickle.
"""

from __future__ import annotations

import contextlib
import io
import re
import zipfile
from typing import Any

import numpy as np

from .base import _check_samples, _clean, _Failed, _Raw
from .source import _HDF5_MAGIC

_FS_NAMES = {"fs", "sample_rate", "samplerate", "sampling_rate", "samplingrate", "sr"}


_CWRU_RE = re.compile(r"^X\d+_(?P<loc>DE|FE|BA)_time$")


def _vector_or_scalar(name: str, arr: np.ndarray, raw: _Raw, skipped: list[str]) -> None:
    """Sort one MAT/NPZ variable into channel, fs, units or metadata."""
    if arr.dtype.kind in "US" and name.lower() == "units":
        raw.units = str(arr.ravel()[0]) if arr.size else None
    elif arr.dtype.kind not in "biuf":
        skipped.append(name)
    elif arr.size == 1:
        value = float(arr.ravel()[0])
        if name.lower() in _FS_NAMES:
            raw.fs = value
        elif name.lower() == "time_offset":  # written by write_recording: first sample [s]
            raw.time_offset = value
        else:
            raw.metadata["rpm" if name.lower().endswith("rpm") else name] = value
    elif sum(d > 1 for d in arr.shape) == 1:  # (N,), (N, 1) or MATLAB's (1, N)
        match = _CWRU_RE.match(name)
        key = match.group("loc") if match and match.group("loc") not in raw.columns else name
        raw.columns[_clean(key)] = np.asarray(arr, dtype=np.float64).ravel()
    else:
        skipped.append(f"{name} {arr.shape}")


def _read_mat(data: bytes) -> _Raw:
    raw, skipped = _Raw(columns={}), []
    if data[:8] == _HDF5_MAGIC or data[512:520] == _HDF5_MAGIC:
        import h5py

        with h5py.File(io.BytesIO(data), "r") as h5:
            for name, obj in h5.items():
                if not isinstance(obj, h5py.Dataset) or name.startswith("#"):
                    skipped.append(name)
                    continue
                _check_samples(int(np.prod(obj.shape, dtype=np.int64)), f"variable {name!r}")
                arr = obj[()]
                if obj.attrs.get("MATLAB_class", b"") in (b"char", "char"):
                    arr = np.array("".join(map(chr, np.asarray(arr).ravel())))
                _vector_or_scalar(name, np.asarray(arr), raw, skipped)
    else:
        import scipy.io

        if data[:6] == b"MATLAB" and b"MATLAB 7.3" in data[:128]:
            raise _Failed("truncated MAT v7.3 file (no HDF5 block)")
        total = 0
        with contextlib.suppress(Exception):  # the sizes first; loadmat reports damage
            total = sum(
                int(np.prod(shape, dtype=np.int64))
                for _, shape, _ in scipy.io.whosmat(io.BytesIO(data))
                if sum(d > 1 for d in shape) == 1
            )
        _check_samples(total)
        mat = scipy.io.loadmat(io.BytesIO(data), squeeze_me=False, chars_as_strings=True)
        for name, arr in mat.items():
            if not name.startswith("__"):
                _vector_or_scalar(name, np.asarray(arr), raw, skipped)
    if skipped:
        raw.warnings.append(f"skipped variables that are not vectors: {', '.join(skipped)}")
    return raw


def _read_npz(data: bytes) -> _Raw:
    if data[:4] not in (b"PK\x03\x04", b"PK\x05\x06"):
        raise _Failed("not an NPZ (zip) archive")
    raw = _Raw(columns={})
    skipped: list[str] = []
    with np.load(io.BytesIO(data), allow_pickle=False) as npz:
        _check_samples(_npz_samples(npz))  # from the headers, before any array is loaded
        for name in npz.files:
            try:
                arr = npz[name]
            except ValueError as exc:  # object arrays would need pickle: never
                raise _Failed(f"array {name!r} cannot be loaded without pickle ({exc})") from None
            _vector_or_scalar(name, arr, raw, skipped)
    if skipped:
        raw.warnings.append(f"skipped arrays that are not vectors: {', '.join(skipped)}")
    return raw


def _npz_samples(npz: Any) -> int:
    """Elements of the vector arrays of an NPZ archive, from their ``.npy`` headers."""
    total = 0
    for name in npz.files:
        try:
            with npz.zip.open(f"{name}.npy") as fh:
                version = np.lib.format.read_magic(fh)
                read = (
                    np.lib.format.read_array_header_1_0
                    if version == (1, 0)
                    else np.lib.format.read_array_header_2_0
                )
                shape, _, _ = read(fh)
        except Exception:  # noqa: BLE001 - an odd member: np.load says what is wrong
            continue
        if sum(d > 1 for d in shape) == 1:
            total += int(np.prod(shape, dtype=np.int64))
    return total


def _write_mat(chans: dict[str, np.ndarray], fs: float, offset: float) -> bytes:
    import scipy.io

    buf = io.BytesIO()
    variables = {k: v[:, None] for k, v in chans.items()}
    scipy.io.savemat(
        buf, {**variables, "fs": fs, "units": "m/s^2", "time_offset": offset}, format="5"
    )
    return buf.getvalue()


def _write_npz(chans: dict[str, np.ndarray], fs: float, offset: float) -> bytes:
    # What np.savez writes, without its keyword arguments: a channel named ``file`` or
    # ``allow_pickle`` would collide with savez's own parameters.
    arrays = {**chans, "fs": np.float64(fs), "units": np.array("m/s^2")}
    arrays["time_offset"] = np.float64(offset)
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, mode="w", compression=zipfile.ZIP_STORED, allowZip64=True) as zf:
        for name, value in arrays.items():
            with zf.open(f"{name}.npy", "w", force_zip64=True) as fid:
                np.lib.format.write_array(fid, np.asanyarray(value), allow_pickle=False)
    return buf.getvalue()
