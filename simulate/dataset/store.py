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
import functools
import hashlib
import json
import math
import multiprocessing
import os
from collections.abc import Callable, Iterator
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from ..matrices import assemble
from ..parameters import UNITS as PARAM_UNITS
from ..parameters import PumpParameters
from ..schema import CHANNEL_UNIT, COLUMN_UNITS, DATASET_SCHEMA_VERSION
from ..support import atomic_path, atomic_write_text, exit_with_parent, jsonable
from ..sweep import resonance_margin
from .config import ConfigError, GenerateConfig, Grade, build_config
from .plan import Plan, Shard, light_modes, make_plan
from .synth import (
    ChannelSynth,
    clean_amplitudes,
    draw_baseline,
    draw_recording,
    measure_into,
    recording_params,
    recording_rng,
)

MANIFEST = "_manifest.json"

DESCRIPTIONS = {
    "recording_id": "unique id u<unit>-op<op>-g<grade_index>-r<k>, or u<unit>-op<op>-base-r<k>",
    "role": "baseline (the unit as commissioned, wear factor exactly 1) or test",
    "unit_id": "simulated pump unit (parameter realisation)",
    "operating_point": "operating point index within the unit",
    "grade": "wear grade name",
    "grade_index": "wear grade index (0 = least worn)",
    "beyond_limit": "wear_factor >= limit_factor (the limit trajectory)",
    "wear_factor": "multiplier of the graded element's damping and stiffness",
    "course": "pressure course: real (Fig. 4b) or theoretical (Fig. 4a)",
    "start_angle": "shaft angle of piston 1 at the first sample",
    "snr_db": "signal-to-noise ratio 20 log10(clean RMS / noise RMS); inf = noiseless",
    "fs": "sampling rate",
    "duration": "recording length",
    "seed": "dataset seed (recording k: SeedSequence(seed, spawn_key=(unit, op, grade, k)))",
    "resonance_margin": "min |piston order - lightly damped mode| / mode over orders and modes",
}


@functools.lru_cache(maxsize=1)
def package_version() -> str:
    try:
        from importlib.metadata import version

        return version("pumpwear")
    except Exception:  # noqa: BLE001 - running from a source tree without metadata
        return "0+unknown"


def config_hash(cfg: GenerateConfig) -> str:
    """Identity of what a configuration produces: sha256 of its TOML, schema and version."""
    text = cfg.to_toml() + f"\nschema={DATASET_SCHEMA_VERSION}\nversion={package_version()}\n"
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
        return json.loads(path.read_text(encoding="utf-8"), parse_constant=_json_constant)
    except FileNotFoundError:
        raise ValueError(f"{directory}: not a pumpwear dataset (no {MANIFEST})") from None
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: corrupt manifest ({exc})") from None


def _json_constant(name: str) -> float:
    return {"Infinity": math.inf, "-Infinity": -math.inf, "NaN": math.nan}[name]


# ------------------------------------------------------------------ schema --
def arrow_schema(cfg: GenerateConfig, sweep_elements: list[str], chash: str) -> pa.Schema:
    """The Parquet schema, with units and descriptions as field and schema metadata."""

    def fld(name: str, typ: pa.DataType, unit: str = "", desc: str = "") -> pa.Field:
        meta = {"unit": unit} if unit else {}
        if desc:
            meta["description"] = desc
        return pa.field(name, typ, metadata=meta or None)

    fields = [
        fld("recording_id", pa.string(), desc=DESCRIPTIONS["recording_id"]),
        fld("unit_id", pa.int64(), desc=DESCRIPTIONS["unit_id"]),
        fld("operating_point", pa.int64(), desc=DESCRIPTIONS["operating_point"]),
        fld("role", pa.string(), desc=DESCRIPTIONS["role"]),
        fld("grade", pa.string(), desc=DESCRIPTIONS["grade"]),
        fld("grade_index", pa.int64(), desc=DESCRIPTIONS["grade_index"]),
        fld("beyond_limit", pa.bool_(), desc=DESCRIPTIONS["beyond_limit"]),
        fld("wear_factor", pa.float64(), "1", DESCRIPTIONS["wear_factor"]),
        fld("course", pa.string(), desc=DESCRIPTIONS["course"]),
        fld("start_angle", pa.float64(), "rad", DESCRIPTIONS["start_angle"]),
        fld("snr_db", pa.float64(), "dB", DESCRIPTIONS["snr_db"]),
        fld("fs", pa.float64(), "Hz", DESCRIPTIONS["fs"]),
        fld("duration", pa.float64(), "s", DESCRIPTIONS["duration"]),
        fld("seed", pa.int64(), desc=DESCRIPTIONS["seed"]),
        fld("resonance_margin", pa.float64(), "1", DESCRIPTIONS["resonance_margin"]),
    ]
    for el in sweep_elements:
        fields.append(fld(f"wear_{el}", pa.float64(), "1", f"wear factor of {el}"))
    for name, unit in PARAM_UNITS.items():
        typ = pa.int64() if name == "n" else pa.float64()
        fields.append(fld(name, typ, unit, f"PumpParameters.{name} of this recording"))
    for ch in cfg.channels:
        fields.append(
            fld(f"{ch}_clean_rms", pa.float64(), CHANNEL_UNIT, f"exact RMS of {ch} before noise")
        )
        fields.append(
            fld(f"{ch}_noise_rms", pa.float64(), CHANNEL_UNIT, f"RMS of the noise added to {ch}")
        )
    for ch in cfg.channels:
        fields.append(fld(ch, pa.list_(pa.float32()), CHANNEL_UNIT, f"acceleration at {ch}"))
    column_units = {**COLUMN_UNITS, **PARAM_UNITS, **{ch: CHANNEL_UNIT for ch in cfg.channels}}
    meta = {
        "schema_version": DATASET_SCHEMA_VERSION,
        "channels": list(cfg.channels),
        "units": column_units,  # physical units (the manifest's "units" are the pumps)
        "descriptions": DESCRIPTIONS,
        "config_hash": chash,
        "package_version": package_version(),
    }
    return pa.schema(fields, metadata={"pumpwear": json.dumps(meta, sort_keys=True)})


# ------------------------------------------------------------------ shards --
def build_shard(raw: dict[str, Any], plan_data: dict[str, Any], shard: Shard) -> bytes:
    """Compute one shard and return it as Parquet bytes (runs in a worker process)."""
    from threadpoolctl import threadpool_limits

    cfg = build_config(raw, source="config")
    with threadpool_limits(1):  # same BLAS path in every process: bit-identical output
        return _shard_parquet(cfg, plan_data, shard, _schema(cfg, plan_data)).to_pybytes()


def write_shards(
    raw: dict[str, Any], plan_data: dict[str, Any], shards: list[Shard], out: str | Path
) -> list[tuple[str, str]]:
    """Compute shards and write each to ``out`` atomically (runs in a worker process).

    The shards are best those of one operating point, which share the sample-time basis.
    Returns ``(name, sha256)`` of each part file, in the order of ``shards``.
    """
    from threadpoolctl import threadpool_limits

    cfg = build_config(raw, source="config")
    schema = _schema(cfg, plan_data)
    done = []
    with threadpool_limits(1):  # same BLAS path in every process: bit-identical output
        for shard in shards:
            data = _shard_parquet(cfg, plan_data, shard, schema)
            done.append((shard.name, _write_part(Path(out), shard.name, data)))
    return done


def _schema(cfg: GenerateConfig, plan_data: dict[str, Any]) -> pa.Schema:
    sweep_elements = [sw["element"] for sw in cfg.wear["sweep"]]
    return arrow_schema(cfg, sweep_elements, plan_data["config_hash"])


def _shard_parquet(
    cfg: GenerateConfig, plan_data: dict[str, Any], shard: Shard, schema: pa.Schema
) -> pa.Buffer:
    table = _shard_table(cfg, plan_data, shard, schema)
    sink = pa.BufferOutputStream()
    # Float signals (noise above all) do not compress: snappy saved 0.1 % and cost 40 %
    # of the write time, so the pages are stored uncompressed.
    pq.write_table(table, sink, compression="none", use_dictionary=False, write_statistics=False)
    return sink.getvalue()


def _shard_table(
    cfg: GenerateConfig, plan_data: dict[str, Any], shard: Shard, schema: pa.Schema
) -> pa.Table:
    grades = plan_data["grades"]
    pump = PumpParameters.from_dict(plan_data["units"][shard.unit_id])  # the pump unit
    op = plan_data["operating_points"][f"{shard.unit_id}/{shard.op_id}"]
    limit = plan_data["limit_factor"]
    damping = float(cfg.operating_points["resonance_damping"])
    N = int(round(cfg.fs * cfg.duration))
    orders = np.arange(0, cfg.harmonics + 1, pump.n)
    synth = ChannelSynth(op["omega"], cfg.fs, N, orders)
    cols: dict[str, list] = {f.name: [] for f in schema}
    pending = []
    for grade_index, k, role in shard.items:
        g = grades[grade_index]
        grade = Grade(g["name"], g["low"], g["high"])
        base = role == "baseline"
        rng = recording_rng(cfg.seed, shard.unit_id, shard.op_id, grade_index, k, baseline=base)
        draw = draw_baseline(cfg, rng) if base else draw_recording(cfg, rng, grade)
        params = recording_params(pump, op["omega"], op["p1"], op["dp"], cfg.wear["element"], draw)
        system = assemble(params)  # once per recording: the response and the light modes
        A, clean_rms = clean_amplitudes(cfg, synth, params, draw, system=system)
        modes_hz = light_modes(params, damping, system=system)
        margin = resonance_margin(params.omega, params.n, cfg.harmonics, modes_hz)
        pending.append((grade_index, k, role, grade, rng, draw, params, A, clean_rms, margin))
    # All clean signals of the shard in one matrix product (the sample-time basis is read
    # once instead of once per recording), cast to float32 (what is stored; noise is added
    # in float32) straight into the layout of the list columns: channel, recording, sample.
    C, R = len(cfg.channels), len(pending)
    signals = np.empty((C, R, N), dtype=np.float32)
    clean = synth.evaluate_rows(np.concatenate([p[7] for p in pending], axis=1))  # (R C, N)
    signals.transpose(1, 0, 2)[...] = clean.reshape(R, C, N)
    del clean
    for i, (grade_index, k, role, grade, rng, draw, params, _, clean_rms, margin) in enumerate(
        pending
    ):
        noise_rms = measure_into(signals[:, i, :].T, clean_rms, draw, cfg, rng)
        tag = "base" if role == "baseline" else f"g{grade_index}"
        row = {
            "recording_id": f"u{shard.unit_id:03d}-op{shard.op_id:02d}-{tag}-r{k:03d}",
            "unit_id": shard.unit_id,
            "operating_point": shard.op_id,
            "role": role,
            "grade": grade.name,
            "grade_index": grade_index,
            "beyond_limit": bool(limit is not None and draw.wear_factor >= limit),
            "wear_factor": draw.wear_factor,
            "course": draw.course,
            "start_angle": draw.start_angle,
            "snr_db": draw.snr_db,
            "fs": cfg.fs,
            "duration": N / cfg.fs,
            "seed": cfg.seed,
            "resonance_margin": margin,
        }
        for el, f in draw.sweep:
            row[f"wear_{el}"] = f
        row.update(params.to_dict())
        for j, ch in enumerate(cfg.channels):
            row[f"{ch}_clean_rms"] = float(clean_rms[j])
            row[f"{ch}_noise_rms"] = float(noise_rms[j])
        for key, value in row.items():
            cols[key].append(value)
    offsets = pa.array(np.arange(0, R * N + 1, N, dtype=np.int32))
    arrays = []
    for f in schema:
        if f.name in cfg.channels:  # zero-copy views of the shard's signal block
            values = pa.array(signals[cfg.channels.index(f.name)].reshape(-1))
            arrays.append(pa.ListArray.from_arrays(offsets, values))
        else:
            arrays.append(pa.array(cols[f.name], type=f.type))
    return pa.Table.from_arrays(arrays, schema=schema)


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
            old = json.loads(manifest_path.read_text(encoding="utf-8"))
        except (json.JSONDecodeError, UnicodeDecodeError):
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


def _write_part(out: Path, name: str, data: bytes | pa.Buffer) -> str:
    """Write one part file atomically; return the sha256 of its bytes."""
    with atomic_path(out / name) as tmp:
        tmp.write_bytes(data)
    return hashlib.sha256(data).hexdigest()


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
    methods = multiprocessing.get_all_start_methods()
    ctx = multiprocessing.get_context("fork" if "fork" in methods else "spawn")
    import pandas  # noqa: F401 - pyarrow imports it on the first table (0.2 s): once, here

    with cf.ProcessPoolExecutor(
        max_workers=workers,
        mp_context=ctx,  # workers end with us
        initializer=exit_with_parent,
        initargs=(os.getpid(),),
    ) as ex:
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
            yield s, _write_part(out, s.name, fut.result())
    finally:
        if isinstance(address, str):
            client.close()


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
    manifest: dict[str, Any] = {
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
        "operating_points": [asdict(o) for o in plan.operating_points],
        "planned_files": [s.name for s in plan.shards],
    }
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
    atomic_write_text(out / MANIFEST, json.dumps(manifest, indent=1, sort_keys=True))
    return manifest
