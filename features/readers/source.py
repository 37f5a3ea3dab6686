"""A recording file as bytes: capped, gzip-decompressing streams (:data:`MAX_BYTES`,
:data:`MAX_GZIP_RATIO`) and the magic bytes that identify a format.
"""

from __future__ import annotations

import dataclasses
import gzip
import io
import zlib
from pathlib import Path
from typing import Any

from simulate.arguments import MARK, ArgumentText, text_of

from .base import MAX_GZIP_RATIO, RecordingError, _Failed

_HDF5_MAGIC = b"\x89HDF\r\n\x1a\n"


class _Capped(io.RawIOBase):
    """A read-only stream of a file's (decompressed) bytes that stops past the limits.

    More than ``max_bytes`` decompressed bytes, or (for gzip) an expansion beyond
    :data:`MAX_GZIP_RATIO` of the compressed bytes consumed so far once past ``ratio_free``
    bytes (default :data:`_RATIO_FREE`), raise ``_Failed``.
    """

    def __init__(
        self, path: Path, gz: bool, size: int, max_bytes: int, ratio_free: int | None = None
    ) -> None:
        super().__init__()
        self._raw = path.open("rb")
        self._free = _RATIO_FREE if ratio_free is None else int(ratio_free)
        # gzip reads 128 kB of compressed data at a time; a strict ratio check feeds it
        # in small pieces, so that the bytes consumed so far are known closely
        feed = _Trickle(self._raw) if self._free < _RATIO_FREE else self._raw
        self._stream: Any = gzip.GzipFile(fileobj=feed, mode="rb") if gz else self._raw
        self._gz, self._size, self._max, self._read = gz, size, int(max_bytes), 0

    def readable(self) -> bool:
        return True

    def readinto(self, buffer: Any) -> int:
        try:
            n = self._stream.readinto(buffer)
        except EOFError:
            raise _Failed("truncated gzip stream (the compressed file is cut short)") from None
        except (OSError, zlib.error) as exc:
            raise _Failed(f"corrupt gzip data ({exc})") from None
        self._read += n
        if self._read > self._max:
            what = "decompresses to" if self._gz else "holds"
            raise _Failed(
                ArgumentText(
                    f"{what} more than {self._max:,} bytes, the limit ({MARK}): "
                    "refusing to read it",
                    "max_bytes",
                )
            )
        # the expansion so far against the compressed bytes consumed so far (at most the
        # file): a bomb is stopped once past _RATIO_FREE, not at MAX_GZIP_RATIO x its size
        if self._gz and self._read > max(self._free, MAX_GZIP_RATIO * self._raw.tell()):
            raise _Failed(
                f"gzip data expands more than {MAX_GZIP_RATIO:g} times (a gzip bomb?): "
                "refusing to read it"
            )
        return n

    def close(self) -> None:
        if not self.closed:
            self._stream.close()
            self._raw.close()
        super().close()


class _Trickle:
    """A binary file read at most :data:`_TRICKLE` bytes at a time."""

    def __init__(self, raw: Any) -> None:
        self._raw = raw

    def read(self, n: int = -1) -> bytes:
        return self._raw.read(_TRICKLE if n is None or n < 0 else min(n, _TRICKLE))

    def __getattr__(self, name: str) -> Any:  # seek, tell, close: the file's own
        return getattr(self._raw, name)


_TRICKLE = 4096


@dataclasses.dataclass
class _Source:
    """A recording file: its name without ``.gz``, its first bytes and capped streams."""

    path: Path
    inner: Path
    gz: bool
    size: int
    max_bytes: int
    head: bytes = b""
    ratio_free: int | None = None

    def stream(self) -> io.BufferedReader:
        """The (decompressed) content from its start, capped (``_Failed`` past the limits)."""
        return io.BufferedReader(
            _Capped(self.path, self.gz, self.size, self.max_bytes, self.ratio_free),
            buffer_size=1 << 20,
        )

    def read_all(self) -> bytes:
        """The whole (decompressed) content, capped."""
        with self.stream() as fh:
            return fh.read()


#: Bytes of a file read to identify its format and sniff a text table.
_HEAD_BYTES = 1 << 20


#: Decompressed bytes below which the gzip ratio is not checked [B].
_RATIO_FREE = 64 << 20


def _open_source(path: Path, max_bytes: int) -> _Source:
    """The file as a ``_Source`` (RecordingError if missing, empty or not what it says)."""
    try:
        size = path.stat().st_size
        if path.is_dir():
            raise IsADirectoryError(path)
        with path.open("rb") as fh:
            magic = fh.read(2)
    except FileNotFoundError:
        raise RecordingError(path, "no such file") from None
    except IsADirectoryError:
        raise RecordingError(path, "is a directory, not a recording file") from None
    except PermissionError:
        raise RecordingError(path, "permission denied") from None
    except OSError as exc:
        raise RecordingError(path, f"cannot read the file ({exc.strerror or exc})") from None
    if size == 0:
        raise RecordingError(path, "empty file")
    gz_suffix = path.suffix.lower() == ".gz"
    inner = path.with_suffix("") if gz_suffix else path
    gz = magic == b"\x1f\x8b"
    if gz_suffix and not gz:
        raise RecordingError(path, "named .gz but not gzip-compressed data")
    if not gz and size > max_bytes:
        raise RecordingError(
            path,
            ArgumentText(
                f"holds {size:,} bytes, more than the limit {max_bytes:,} "
                f"({MARK}): refusing to read it",
                "max_bytes",
            ),
        )
    # a trailer declaring a bomb: the ratio is checked from the first bytes on
    free = _HEAD_BYTES // 4 if gz and _declares_a_bomb(path, size) else _RATIO_FREE
    src = _Source(path, inner, gz, size, int(max_bytes), ratio_free=free)
    try:
        with src.stream() as fh:
            src.head = fh.read(_HEAD_BYTES)
    except _Failed as exc:
        raise RecordingError(path, text_of(exc)) from None
    if not src.head:
        raise RecordingError(path, "empty file (after gzip decompression)")
    return src


def _declares_a_bomb(path: Path, size: int) -> bool:
    """Whether a gzip file's trailer declares an expansion beyond :data:`MAX_GZIP_RATIO`.

    The last 4 bytes of a gzip stream hold its decompressed size modulo 2^32 (ISIZE, RFC
    1952). In a truncated file they are whatever the cut left, so they are only a hint:
    such a file is read with the ratio checked from its first bytes on (``_Capped``), and
    a bomb is refused while its head is read, a cut recording read as far as it goes.
    """
    if size < 18:  # shorter than a gzip header and trailer: the stream reports it
        return False
    with path.open("rb") as fh:
        fh.seek(size - 4)
        declared = int.from_bytes(fh.read(4), "little")
    return declared > max(_RATIO_FREE, MAX_GZIP_RATIO * size)


def _magic_format(data: bytes) -> str | None:
    head = data[:16]
    if head[:4] in (b"RIFF", b"RF64") and data[8:12] == b"WAVE":
        return "wav"
    if head[:4] == b"PAR1":
        return "parquet"
    if head[:4] in (b"PK\x03\x04", b"PK\x05\x06"):
        return "npz"
    if head[:6] == b"MATLAB" or head[:8] == _HDF5_MAGIC or data[512:520] == _HDF5_MAGIC:
        return "mat"
    if head[:4] in (b"TDSm", b"TDSh"):
        return "tdms"
    if head[:2] in (b"\xff\xfe", b"\xfe\xff"):  # UTF-16 text, as some Windows tools write
        return "csv"
    if _is_text(data):
        first = next((ln.strip() for ln in data[:4096].splitlines() if ln.strip()), b"")
        return "uff" if first == b"-1" else "csv"
    return None


def _is_text(data: bytes) -> bool:
    sample = data[:65536]
    if b"\x00" in sample:
        return False
    control = sum(sample.count(bytes([c])) for c in range(32) if c not in (9, 10, 12, 13))
    if control > 0.001 * len(sample):
        return False
    try:
        sample.decode("utf-8")
        return True
    except UnicodeDecodeError as exc:  # a cut multi-byte character at the end is fine
        return exc.start >= len(sample) - 3
