"""The verified zip archive behind model files (``models.persist``) and twin files
(``models.twin.persist``): payload files, each with its sha256 in ``metadata.json``.

Writing: the payloads and ``metadata.json`` go into one zip, written under a temporary
name and renamed (never half-written). Reading: the archive is opened, ``metadata.json``
read and its ``format`` and ``schema_version`` checked (a newer file is refused), and
every payload is verified against its sha256 before anyone parses it. Every failure is
a ``ValueError`` naming the file.
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import json
import platform
import zipfile
import zlib
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from simulate.support import atomic_path

#: What reading a zip member can raise when the archive is damaged.
_CORRUPT = (zipfile.BadZipFile, zipfile.LargeZipFile, zlib.error, OSError, EOFError, ValueError)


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
    except (zipfile.BadZipFile, OSError, EOFError) as exc:
        raise ValueError(
            f"{path}: not a pumpwear {what} file (not a readable zip archive: "
            f"truncated or corrupt? {exc})"
        ) from None
    try:
        meta = _metadata(zf, path, what, fmt, schema_version, hint)
    except ValueError:
        zf.close()
        raise
    return path, zf, meta


def _metadata(
    zf: zipfile.ZipFile, path: Path, what: str, fmt: str, schema_version: int, hint: str
) -> dict:
    try:
        meta = json.loads(zf.read("metadata.json"))
    except KeyError:
        raise ValueError(f"{path}: not a pumpwear {what} file (no metadata.json)") from None
    except _CORRUPT as exc:
        raise ValueError(f"{path}: metadata.json is corrupt ({exc})") from None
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


def read_verified(zf: zipfile.ZipFile, name: str, path: Path, sha: Mapping[str, Any]) -> bytes:
    """The bytes of member ``name``, verified against its sha256 in ``sha``."""
    if not isinstance(sha.get(name), str):
        raise ValueError(f"{path}: {name} has no sha256 in metadata.json")
    try:
        data = zf.read(name)
    except KeyError:
        raise ValueError(f"{path}: {name} is missing from the archive") from None
    except _CORRUPT as exc:
        raise ValueError(f"{path}: {name} is corrupt ({exc})") from None
    if hashlib.sha256(data).hexdigest() != sha[name]:
        raise ValueError(
            f"{path}: {name} fails its sha256 check (the file was modified or is "
            "corrupt); refusing to load"
        )
    return data
