"""A dataset's part files: how a shard's table is encoded, and its file written.

``write_table_part`` encodes a table straight into its part file (no copy of the file in
memory) and takes its sha256 as the bytes are written; ``write_part`` writes bytes
already encoded (a Dask worker's, ``simulate.dataset.shard.build_shard``). Both write to
a temporary name, then rename. The neighbours: ``simulate.dataset.shard`` computes a
shard's table, ``simulate.dataset.store`` schedules the shards and writes the manifest.
"""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from ..support import atomic_path

#: How a shard is encoded. The dataset is the table (values, types, schema and its
#: metadata): every Parquet reader reads it the same whatever these options. Float signals
#: (noise above all) do not compress (snappy saved 0.1 % for 40 % of the write time) and
#: do not dictionary-encode; no reader filters on statistics. ``write_batch_size``: the
#: levels and values of a list column are encoded in batches of this many values (1024 by
#: default: 140 batches per recording; one batch per column chunk is 0.3 ms less per
#: recording of 20,000 samples x 7 channels, the pages up to a few MB).
PARQUET_OPTIONS: dict[str, Any] = {
    "compression": "none",
    "use_dictionary": False,
    "write_statistics": False,
    "write_batch_size": 1 << 20,
}


def write_part(out: Path, name: str, data: bytes | pa.Buffer) -> str:
    """Write one part file atomically; return the sha256 of its bytes."""
    with atomic_path(out / name) as tmp:
        tmp.write_bytes(data)
    return hashlib.sha256(data).hexdigest()


def write_table_part(out: Path, name: str, table: pa.Table) -> str:
    """Encode ``table`` into the part file ``out / name`` atomically; return its sha256.

    The bytes are those of ``build_shard`` (the same ``PARQUET_OPTIONS``), hashed as the
    encoder hands them to the file instead of kept as a whole in memory first.
    """
    with atomic_path(out / name) as tmp, tmp.open("wb", buffering=0) as fh:
        sink = _Sha256File(fh)
        pq.write_table(table, sink, **PARQUET_OPTIONS)
    return sink.sha256.hexdigest()


class _Sha256File:
    """A binary file's ``write`` that also hashes what it writes (a sink for pyarrow)."""

    def __init__(self, fh: Any) -> None:
        self._fh = fh
        self.sha256 = hashlib.sha256()
        self.closed = False

    def write(self, data: bytes) -> int:
        self.sha256.update(data)
        return int(self._fh.write(data))

    def tell(self) -> int:
        return int(self._fh.tell())

    def flush(self) -> None:
        self._fh.flush()

    def close(self) -> None:  # the ``with`` that opened the file closes it
        self.closed = True
