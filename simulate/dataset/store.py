"""Writing a dataset: Parquet shards, the manifest, resuming, local or Dask parallelism.

Layout of an output directory::

    _manifest.json           config, versions, seed, limit, grades, units, file table
    part-u000-op00-c000.parquet
    part-u000-op01-c000.parquet
    ...

Every shard is computed independently from the config and its own seeds, so
the output is bit-identical whatever the number of workers. A shard is
written under a temporary name and renamed when complete; a rerun with the
same configuration skips complete shards (resume), and a directory holding a
different dataset is never touched without ``overwrite``.
"""

from __future__ import annotations

import concurrent.futures as cf
import hashlib
import json
import math
import os
from collections.abc import Callable, Iterator
from dataclasses import asdict
from pathlib import Path
from typing import Any

import pyarrow.parquet as pq

from ..schema import DATASET_SCHEMA_VERSION
from ..support import atomic_write_text, jsonable, load_json, process_pool
from .config import ConfigError, GenerateConfig
from .parts import write_part
from .plan import Plan, Shard, fixed_course, make_plan
from .shard import build_shard, package_version, write_shards

MANIFEST = "_manifest.json"


def config_hash(cfg: GenerateConfig) -> str:
    """Identity of what a configuration produces: sha256 of its TOML, schema and version."""
    text = cfg.to_toml(identity=True)
    text += f"\nschema={DATASET_SCHEMA_VERSION}\nversion={package_version()}\n"
    return hashlib.sha256(text.encode()).hexdigest()


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def dataset_identity(manifest: dict[str, Any]) -> str:
    """sha256 of the manifest's sorted file table (name and sha256 of every part file)."""
    table = sorted((f["name"], f["sha256"]) for f in manifest["files"])
    return hashlib.sha256(json.dumps(table).encode()).hexdigest()


def read_manifest(directory: str | Path) -> dict[str, Any]:
    """The manifest of a dataset directory (``ValueError`` naming the path if absent/bad)."""
    path = Path(directory) / MANIFEST
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise ValueError(f"{directory}: not a pumpwear dataset (no {MANIFEST})") from None
    except IsADirectoryError:
        raise ValueError(f"{path}: is a directory, not a dataset manifest") from None
    try:
        return load_json(data, str(path), parse_constant=_json_constant)
    except ValueError as exc:
        raise ValueError(f"{exc} (a corrupt manifest)") from None


def _json_constant(name: str) -> float:
    return {"Infinity": math.inf, "-Infinity": -math.inf, "NaN": math.nan}[name]


def plan_data(cfg: GenerateConfig, plan: Plan, chash: str) -> dict[str, Any]:
    """The plan in plain data (sent to workers, written into the manifest)."""
    return {
        "limit_factor": plan.limit["limit_factor"],
        "grades": [asdict(g) for g in plan.grades],
        "units": {u.unit_id: u.params.to_dict() for u in plan.units},
        "operating_points": {f"{o.unit_id}/{o.op_id}": asdict(o) for o in plan.operating_points},
        "config_hash": chash,
    }


# --------------------------------------------------------------- execution --
def _manifest_names(manifest: Any) -> set[str]:
    """The part files a manifest names (planned and written); plain names only."""
    if not isinstance(manifest, dict):
        return set()
    names = list(manifest.get("planned_files") or [])
    names += [f.get("name") for f in manifest.get("files") or [] if isinstance(f, dict)]
    return {
        n for n in names if isinstance(n, str) and n and Path(n).name == n and n not in (".", "..")
    }


def _prepare_out(
    out: Path, chash: str, overwrite: bool, planned: set[str] | None = None
) -> set[str]:
    """Check ``out`` and return the names of complete shards that can be kept (resume).

    Only files that the folder's manifest names are ever removed: a different dataset
    (another config hash) is replaced with ``overwrite`` by deleting the files its
    manifest names; any other file (``my_results.parquet``) is left alone, and one that
    has the name of a part file of ``planned`` but no manifest naming it is an error.
    """
    if out.exists() and not out.is_dir():
        raise ConfigError(f"{out}: exists and is not a directory")
    out.mkdir(parents=True, exist_ok=True)
    if not os.access(out, os.W_OK):
        raise PermissionError(f"{out}: output directory is not writable")
    manifest_path = out / MANIFEST
    old: Any = None
    if manifest_path.exists():
        try:
            old = load_json(manifest_path.read_bytes(), str(manifest_path))
        except ValueError:
            old = None
    ours = _manifest_names(old)
    same = isinstance(old, dict) and old.get("config_hash") == chash
    if manifest_path.exists() and not same:
        if not overwrite:
            raise FileExistsError(
                f"{out}: holds a different dataset; use --overwrite to replace it (that "
                "removes the files its manifest names, nothing else), or choose another --out"
            )
        for name in sorted(ours):
            (out / name).unlink(missing_ok=True)
        manifest_path.unlink()
        ours = set()
    clash = sorted(n for n in (planned or ()) if (out / n).exists() and n not in ours)
    if clash:
        more = f" (and {len(clash) - 1} more)" if len(clash) > 1 else ""
        raise FileExistsError(
            f"{out / clash[0]}{more}: has the name of a part file of this dataset but no "
            "manifest of this folder names it; it is not replaced: move it away or choose "
            "another --out"
        )
    for tmp in out.glob(".part-*.tmp"):  # atomic_path's temporary names of our part files
        tmp.unlink()
    keep = set()
    for name in sorted(ours):
        p = out / name
        if not p.is_file():
            continue
        try:
            meta = json.loads(pq.read_schema(p).metadata[b"pumpwear"])
            if meta.get("config_hash") == chash:
                keep.add(p.name)
        except Exception:  # noqa: BLE001 - unreadable leftovers of ours are recomputed
            p.unlink()
    return keep


def _by_operating_point(shards: list[Shard]) -> list[list[Shard]]:
    """The shards in groups of one (unit, operating point), in their order."""
    groups: dict[tuple[int, int], list[Shard]] = {}
    for s in shards:
        groups.setdefault((s.unit_id, s.op_id), []).append(s)
    return list(groups.values())


def _iter_local(raw, pdata, shards, workers, out: Path) -> Iterator[tuple[Shard, str]]:
    """Compute and write the shards here or in worker processes; yield (shard, sha256)."""
    if workers <= 1:
        for s in shards:
            ((_, sha),) = write_shards(raw, pdata, [s], out)
            yield s, sha
        return
    # fork: the workers inherit the imported generator (spawn would re-import numpy, scipy
    # and pyarrow in each, about 1 s, more than the whole default dataset takes to compute);
    # spawn where fork does not exist. Each task only reads its arguments and writes its
    # own part files, so no signal travels back through a pipe; a task is the shards of
    # one operating point (they share the sample-time basis), computed one at a time.
    import pandas  # noqa: F401 - pyarrow imports it on the first table (0.2 s): once, here

    # threads=None: each shard limits its own BLAS threads (threadpool_limits in the
    # shard code), which also covers the serial and Dask paths.
    with process_pool(workers, threads=None) as ex:  # fork where it exists
        pending: dict[cf.Future, list[Shard]] = {}
        it = iter(_by_operating_point(shards))
        for g in it:  # keep at most 2 tasks per worker in flight
            pending[ex.submit(write_shards, raw, pdata, g, out)] = g
            if len(pending) >= 2 * workers:
                break
        while pending:
            done, _ = cf.wait(pending, return_when=cf.FIRST_COMPLETED)
            for fut in done:
                g = pending.pop(fut)
                for s, (_, sha) in zip(g, fut.result(), strict=True):
                    yield s, sha
                nxt = next(it, None)
                if nxt is not None:
                    pending[ex.submit(write_shards, raw, pdata, nxt, out)] = nxt


def _iter_dask(raw, pdata, shards, address, out: Path) -> Iterator[tuple[Shard, str]]:
    """Compute the shards on a Dask cluster (bytes come back), write them here."""
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise ConfigError("--dask needs the optional extra: pip install 'pumpwear[dask]'") from None
    client = address if not isinstance(address, str) else Client(address)
    try:
        futures = {client.submit(build_shard, raw, pdata, s, pure=False): s for s in shards}
        for fut in as_completed(futures):
            s = futures[fut]
            yield s, write_part(out, s.name, fut.result())
    finally:
        if isinstance(address, str):
            client.close()


def _with_course(cfg: GenerateConfig, op: dict[str, Any]) -> dict[str, Any]:
    """An operating point's manifest entry, with its course where it is not per recording."""
    course = fixed_course(cfg, op["unit_id"], op["op_id"])
    return op if course is None else {**op, "course": course}


def generate(
    cfg: GenerateConfig,
    out: str | Path,
    *,
    workers: int = 1,
    dask: Any = None,
    overwrite: bool = False,
    on_shard: Callable[[Shard, int], None] | None = None,
) -> dict[str, Any]:
    """Write the dataset of ``cfg`` to ``out`` and return its manifest.

    Parameters
    ----------
    cfg : GenerateConfig
    out : path
        Output directory (created).
    workers : int
        Local worker processes (1: in this process).
    dask : str or distributed.Client, optional
        Run the shards on a Dask cluster instead (same output).
    overwrite : bool
        Replace a different dataset found in ``out``.
    on_shard : callable, optional
        Called as ``on_shard(shard, n_rows)`` after each shard is written (progress).
    """
    out = Path(out)
    chash = config_hash(cfg)
    plan = make_plan(cfg)  # before touching the disk: config errors write nothing
    keep = _prepare_out(out, chash, overwrite, {s.name for s in plan.shards})
    pdata = plan_data(cfg, plan, chash)
    manifest = _incomplete_manifest(cfg, plan, chash)
    atomic_write_text(out / MANIFEST, json.dumps(manifest, indent=1, sort_keys=True))
    todo = [s for s in plan.shards if s.name not in keep]
    for s in plan.shards:
        if s.name in keep and on_shard is not None:
            on_shard(s, len(s.items))
    stream = (
        _iter_dask(cfg.raw, pdata, todo, dask, out)
        if dask is not None
        else _iter_local(cfg.raw, pdata, todo, max(1, int(workers)), out)
    )
    digests = {}
    for shard, sha in stream:
        digests[shard.name] = sha
        if on_shard is not None:
            on_shard(shard, len(shard.items))
    _complete(manifest, plan, out, digests)
    atomic_write_text(out / MANIFEST, json.dumps(manifest, indent=1, sort_keys=True))
    return manifest


def _incomplete_manifest(cfg: GenerateConfig, plan: Plan, chash: str) -> dict[str, Any]:
    """The manifest written before any shard: what the dataset is, ``status`` incomplete."""
    return {
        "format": "pumpwear-dataset",
        "schema_version": DATASET_SCHEMA_VERSION,
        "package_version": package_version(),
        "status": "incomplete",
        "config_hash": chash,
        "config_toml": cfg.to_toml(),
        "config": jsonable(cfg.raw),
        "seed": cfg.seed,
        "channels": list(cfg.channels),
        "fs": cfg.fs,
        "duration": cfg.duration,
        "limit": jsonable(plan.limit),
        "limit_factor": plan.limit["limit_factor"],
        "grades": [asdict(g) for g in plan.grades],
        "units": [
            {
                "unit_id": u.unit_id,
                "light_modes_hz": list(u.light_modes_hz),
                "params": u.params.to_dict(),
            }
            for u in plan.units
        ],
        "operating_points": [_with_course(cfg, asdict(o)) for o in plan.operating_points],
        "planned_files": [s.name for s in plan.shards],
    }


def _complete(manifest: dict[str, Any], plan: Plan, out: Path, digests: dict[str, str]) -> None:
    """Complete ``manifest`` in place: the file table (sha256 of kept shards read back),
    rows, roles and the identity."""
    files = []
    for s in plan.shards:
        p = out / s.name
        sha = digests.get(s.name) or _sha256(p)  # kept (resumed) shards are read back
        files.append(
            {"name": s.name, "rows": len(s.items), "bytes": p.stat().st_size, "sha256": sha}
        )
    n_base = sum(1 for s in plan.shards for it in s.items if it.role == "baseline")
    manifest.update(
        status="complete",
        rows=plan.n_recordings,
        files=files,
        roles={"baseline": n_base, "test": plan.n_recordings - n_base},
    )
    manifest["identity"] = dataset_identity(manifest)
