"""The verified zip archive behind model files (``models.persist``) and twin files
(``models.twin.persist``): payload files, each with its sha256 in ``metadata.json``.

Writing: the payloads and ``metadata.json`` go into one zip, written under a temporary
name and renamed (never half-written). Reading: the archive is opened, ``metadata.json``
read and its ``format`` and ``schema_version`` checked (a newer file is refused), and
every payload is verified against its sha256 before anyone parses it. Every failure is
a ``ValueError`` naming the file.

An archive may lie about its members: ``check_members`` refuses, before anything is
read, a member that is encrypted, compressed by a method pumpwear never writes, or
declares more than ``MAX_MEMBER_BYTES`` (all of them together ``MAX_ARCHIVE_BYTES``);
``read_verified`` then reads a member in bounded chunks and stops as soon as it yields
more than it declared or than the cap. The same check applies to the zips inside a
payload (a skops file, an ``.npz``: ``check_zip_bytes``). JSON members are parsed within
size and depth limits (``simulate.support.load_json``).
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import io
import json
import platform
import zipfile
import zlib
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from simulate.support import atomic_path, load_json

#: What reading a zip member can raise when the archive is damaged.
_CORRUPT = (zipfile.BadZipFile, zipfile.LargeZipFile, zlib.error, OSError, EOFError, ValueError)
#: Largest member of a model or twin file, declared and read [B] (a forest of 300 trees
#: per variant is tens of MB).
MAX_MEMBER_BYTES = 1 << 30
#: Largest sum of the members' declared sizes [B].
MAX_ARCHIVE_BYTES = 4 << 30
#: Compression methods ``write_archive`` (and skops, and ``numpy.savez``) use.
_METHODS = {zipfile.ZIP_STORED: "stored", zipfile.ZIP_DEFLATED: "deflated"}
_CHUNK = 1 << 20


def package_versions(packages: Iterable[str]) -> dict[str, str]:
    """The Python version and each package's installed version ("not installed" if absent)."""
    out = {"python": platform.python_version()}
    for pkg in packages:
        try:
            out[pkg] = importlib.metadata.version(pkg)
        except importlib.metadata.PackageNotFoundError:
            out[pkg] = "not installed"
    return out


def sha256s(files: Mapping[str, bytes]) -> dict[str, str]:
    """The sha256 (hex) of each payload, by name, sorted."""
    return {name: hashlib.sha256(data).hexdigest() for name, data in sorted(files.items())}


def write_archive(path: Path, files: Mapping[str, bytes], metadata: Mapping[str, Any]) -> Path:
    """Write ``files`` and ``metadata.json`` (``metadata`` as indented JSON) atomically."""
    text = json.dumps(dict(metadata), indent=1, allow_nan=False)
    with atomic_path(path) as tmp, zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zf:
        for name, data in sorted(files.items()):
            zf.writestr(name, data)
        zf.writestr("metadata.json", text)
    return path


def open_archive(
    path: str | Path, what: str, fmt: str, schema_version: int, hint: str = ""
) -> tuple[Path, zipfile.ZipFile, dict]:
    """Open a ``what`` file ("model", "twin") of format ``fmt``: ``(path, zip, metadata)``.

    Checks that the file exists and is a zip with a ``metadata.json`` of this ``format``
    (``hint`` is added to that message), an integer ``schema_version`` of at most
    ``schema_version``, and a ``sha256`` table. The caller closes the zip.
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: no such {what} file")
    try:
        zf = zipfile.ZipFile(path)
    except (zipfile.BadZipFile, OSError, EOFError, ValueError) as exc:
        raise ValueError(
            f"{path}: not a pumpwear {what} file (not a readable zip archive: "
            f"truncated or corrupt? {exc})"
        ) from None
    try:
        check_members(zf, str(path))
        meta = _metadata(zf, path, what, fmt, schema_version, hint)
    except ValueError:
        zf.close()
        raise
    return path, zf, meta


def _metadata(
    zf: zipfile.ZipFile, path: Path, what: str, fmt: str, schema_version: int, hint: str
) -> dict:
    try:
        data = read_member(zf, "metadata.json", path)
    except KeyError:
        raise ValueError(f"{path}: not a pumpwear {what} file (no metadata.json)") from None
    try:
        meta = load_json(data, f"{path}: metadata.json")
    except ValueError as exc:
        raise ValueError(f"{exc} (metadata.json is corrupt)") from None
    if not isinstance(meta, dict) or meta.get("format") != fmt:
        raise ValueError(
            f"{path}: not a pumpwear {what} file (metadata.json format is not {fmt!r}{hint})"
        )
    version = meta.get("schema_version")
    if isinstance(version, bool) or not isinstance(version, int) or version < 1:
        raise ValueError(f"{path}: invalid {what} schema_version {version!r}")
    if version > schema_version:
        raise ValueError(
            f"{path}: {what} schema version {version} is newer than this pumpwear "
            f"reads ({schema_version}); upgrade pumpwear to load it"
        )
    if not isinstance(meta.get("sha256"), dict):
        raise ValueError(f"{path}: metadata.json lacks sha256")
    return meta


def _check_member(info: zipfile.ZipInfo, where: str, cap: int) -> None:
    name = info.filename
    if info.flag_bits & 0x1:
        raise ValueError(f"{where}: {name} is encrypted; refusing to read it")
    if info.compress_type not in _METHODS:
        raise ValueError(
            f"{where}: {name} is compressed by method {info.compress_type}, not "
            f"{' or '.join(_METHODS.values())} as pumpwear writes; refusing to read it"
        )
    if info.file_size > cap:
        raise ValueError(
            f"{where}: {name} declares {info.file_size:,} bytes, more than the limit "
            f"{cap:,}; refusing to read it"
        )


def check_members(zf: zipfile.ZipFile, where: str, cap: int | None = None) -> None:
    """``ValueError`` for an encrypted or oddly compressed member, or one declaring too much.

    ``cap`` [B]: default ``MAX_MEMBER_BYTES``. Also refused: declared sizes that add up to
    more than ``MAX_ARCHIVE_BYTES``. Nothing is decompressed: the central directory's
    entries are judged.
    """
    cap = MAX_MEMBER_BYTES if cap is None else cap
    infos = zf.infolist()
    for info in infos:
        _check_member(info, where, cap)
    total = sum(info.file_size for info in infos)
    if total > MAX_ARCHIVE_BYTES:
        raise ValueError(
            f"{where}: its members declare {total:,} bytes in all, more than the limit "
            f"{MAX_ARCHIVE_BYTES:,}; refusing to read it"
        )


def check_zip_bytes(data: bytes, where: str, cap: int | None = None) -> None:
    """``check_members`` of a zip held in ``data`` (a skops payload, an ``.npz``)."""
    try:
        with zipfile.ZipFile(io.BytesIO(data)) as inner:
            check_members(inner, where, cap)
    except (zipfile.BadZipFile, zipfile.LargeZipFile, EOFError, OSError) as exc:
        raise ValueError(f"{where}: not a readable zip archive ({exc})") from None


def read_member(zf: zipfile.ZipFile, name: str, path: str | Path, cap: int | None = None) -> bytes:
    """Member ``name`` read in chunks of 1 MiB, never more than it declares or ``cap`` [B]
    (default ``MAX_MEMBER_BYTES``).

    ``KeyError`` when the archive has no such member; ``ValueError`` naming the file for
    a member that is refused by ``check_members``'s rules, yields more than it declares,
    or is corrupt.
    """
    cap = MAX_MEMBER_BYTES if cap is None else cap
    info = zf.getinfo(name)
    _check_member(info, str(path), cap)
    limit = min(info.file_size, cap)
    parts, size = [], 0
    try:
        with zf.open(info) as fh:
            while size <= limit and (chunk := fh.read(_CHUNK)):
                size += len(chunk)
                parts.append(chunk)
    except (*_CORRUPT, RuntimeError, NotImplementedError) as exc:
        raise ValueError(f"{path}: {name} is corrupt ({exc})") from None
    if size > limit:
        raise ValueError(
            f"{path}: {name} inflates to more than the {limit:,} bytes it declares; "
            "refusing to read it"
        )
    return b"".join(parts)


def read_verified(zf: zipfile.ZipFile, name: str, path: Path, sha: Mapping[str, Any]) -> bytes:
    """The bytes of member ``name`` (``read_member``), verified against its sha256 in ``sha``."""
    if not isinstance(sha.get(name), str):
        raise ValueError(f"{path}: {name} has no sha256 in metadata.json")
    try:
        data = read_member(zf, name, path)
    except KeyError:
        raise ValueError(f"{path}: {name} is missing from the archive") from None
    if hashlib.sha256(data).hexdigest() != sha[name]:
        raise ValueError(
            f"{path}: {name} fails its sha256 check (the file was modified or is "
            "corrupt); refusing to load"
        )
    return data
