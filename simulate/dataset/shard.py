"""One shard of a dataset: its recordings computed, as an Arrow table and Parquet bytes.

``build_shard`` and ``write_shards`` run in worker processes (or a Dask worker): each
reads only the config, the plan's plain data and its shard, so the output is
bit-identical whatever runs it. ``simulate.dataset.store`` plans, schedules and writes
the manifest.
"""

from __future__ import annotations

import functools
import json
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from ..matrices import assemble
from ..parameters import UNITS as PARAM_UNITS
from ..parameters import PumpParameters
from ..pressure import piston_orders
from ..schema import CHANNEL_UNIT, COLUMN_UNITS, DATASET_SCHEMA_VERSION
from ..sweep import resonance_margin
from . import history
from .config import GenerateConfig, build_config
from .grades import Grade
from .parts import PARQUET_OPTIONS, write_table_part
from .plan import Shard, fixed_course, light_modes
from .synth import (
    ChannelSynth,
    Draw,
    WorldDraw,
    channel_rows,
    clean_amplitudes,
    draw_baseline,
    draw_recording,
    draw_world,
    measure_into,
    model_system,
    recording_params,
    recording_rng,
    ripple_angle,
    rippled_amplitudes,
    sensor_chain,
    world_rng,
)
from .worlds import model_variant, sensors_active, setting

DESCRIPTIONS = {
    "recording_id": "unique id u<unit>-op<op>-g<grade_index>-r<k>, or u<unit>-op<op>-base-r<k>",
    "role": "baseline (the unit as commissioned, wear factor exactly 1) or test",
    "unit_id": "simulated pump unit (parameter realisation)",
    "operating_point": "operating point index within the unit",
    "grade": "wear grade name",
    "grade_index": "wear grade index (0 = least worn)",
    "beyond_limit": "wear_factor >= limit_factor (the limit trajectory)",
    "wear_factor": "multiplier of the graded element's damping and stiffness",
    "course": "pressure course: real (Fig. 4b), theoretical (Fig. 4a) or ported (a world)",
    "start_angle": "shaft angle of piston 1 at the first sample",
    "snr_db": "signal-to-noise ratio 20 log10(clean RMS / noise RMS); inf = noiseless",
    "fs": "sampling rate",
    "duration": "recording length",
    "seed": "dataset seed (recording k: SeedSequence(seed, spawn_key=(unit, op, grade, k)))",
    "resonance_margin": "min |piston order - lightly damped mode| / mode over orders and modes",
    "speed_ripple": "relative amplitude eps of the speed omega (1 + eps cos(k omega t + phase))",
    "speed_ripple_order": "ripple cycles per revolution k",
    "speed_ripple_phase": "ripple phase at the first sample",
}


@functools.lru_cache(maxsize=1)
def package_version() -> str:
    try:
        from importlib.metadata import version

        return version("pumpwear")
    except Exception:  # noqa: BLE001 - running from a source tree without metadata
        return "0+unknown"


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
    if history.enabled(cfg):
        fields += [fld(n, pa.float64(), u, d) for n, (u, d) in history.COLUMNS.items()]
    for el in sweep_elements:
        fields.append(fld(f"wear_{el}", pa.float64(), "1", f"wear factor of {el}"))
    if setting(cfg, "operating_points.speed_ripple") > 0:
        fields.append(fld("speed_ripple", pa.float64(), "1", DESCRIPTIONS["speed_ripple"]))
        fields.append(
            fld("speed_ripple_order", pa.float64(), "1", DESCRIPTIONS["speed_ripple_order"])
        )
        fields.append(
            fld("speed_ripple_phase", pa.float64(), "rad", DESCRIPTIONS["speed_ripple_phase"])
        )
    if sensors_active(cfg):
        for ch in cfg.channels:
            fields.append(
                fld(f"{ch}_gain", pa.float64(), "1", f"gain (sign included) applied to {ch}")
            )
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
        table = _shard_table(cfg, plan_data, shard, _schema(cfg, plan_data))
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink, **PARQUET_OPTIONS)
    return sink.getvalue().to_pybytes()


def write_shards(
    raw: dict[str, Any], plan_data: dict[str, Any], shards: list[Shard], out: str | Path
) -> list[tuple[str, str]]:
    """Compute shards and write each to ``out`` atomically (runs in a worker process).

    The shards are best those of one operating point, which share the sample-time basis.
    Each table is encoded straight into its file (``write_table_part``): no copy of the
    file in memory. Returns ``(name, sha256)`` of each part file, in the order of ``shards``.
    """
    from threadpoolctl import threadpool_limits

    cfg = build_config(raw, source="config")
    schema = _schema(cfg, plan_data)
    done = []
    with threadpool_limits(1):  # same BLAS path in every process: bit-identical output
        for shard in shards:
            table = _shard_table(cfg, plan_data, shard, schema)
            done.append((shard.name, write_table_part(Path(out), shard.name, table)))
    return done


def _schema(cfg: GenerateConfig, plan_data: dict[str, Any]) -> pa.Schema:
    sweep_elements = [sw.element for sw in cfg.wear.sweep]
    return arrow_schema(cfg, sweep_elements, plan_data["config_hash"])


class _Recording(NamedTuple):
    """One recording of a shard between its amplitudes and its row."""

    grade_index: int
    k: int
    role: str
    grade: Grade
    rng: np.random.Generator
    draw: Draw
    params: PumpParameters
    A: np.ndarray  # (H, C) or, rippled exactly, (F, C) one-sided [m/s^2]
    freq: np.ndarray | None  # (F,) the frequencies of A as multiples of omega, or None
    clean_rms: np.ndarray
    margin: float
    world: WorldDraw
    gains: np.ndarray | None


class _Context(NamedTuple):
    """What every recording of one shard shares: its pump, operating point and settings."""

    pump: PumpParameters  # the unit, before its operating point and wear
    op: dict[str, Any]  # omega [rad/s], p1, dp [Pa]
    synth: ChannelSynth
    course: str | None  # the unit's or operating point's course; None: per recording
    ripple: float  # speed ripple amplitude [1]; 0: steady
    exact_ripple: bool
    variant: bool  # a [model] structure variant
    sensors: bool  # a sensor world (gains, axes)
    rows: np.ndarray  # (C, 13) the channels' sensing rows (geometry only: not worn)


def _context(cfg: GenerateConfig, plan_data: dict[str, Any], shard: Shard) -> _Context:
    pump = PumpParameters.from_dict(plan_data["units"][shard.unit_id])  # the pump unit
    op = plan_data["operating_points"][f"{shard.unit_id}/{shard.op_id}"]
    N = int(round(cfg.fs * cfg.duration))
    orders = piston_orders(pump.n, cfg.harmonics, mean=True)
    ripple = float(setting(cfg, "operating_points.speed_ripple"))
    exact = ripple > 0 and setting(cfg, "operating_points.speed_ripple_model") == "exact"
    return _Context(
        pump=pump,
        op=op,
        synth=ChannelSynth(op["omega"], cfg.fs, N, orders),
        course=fixed_course(cfg, shard.unit_id, shard.op_id),
        ripple=ripple,
        exact_ripple=exact,
        variant=model_variant(cfg),
        sensors=sensors_active(cfg),
        rows=channel_rows(pump, cfg.channels),  # wear changes no length: every recording's
    )


def _draws(
    cfg: GenerateConfig, shard: Shard, item: Any, grade: Grade, course: str | None
) -> tuple[np.random.Generator, Draw, WorldDraw]:
    """The generator, draws and world draws of one recording (``plan``'s seed keys)."""
    grade_index, k, role = item[:3]
    if isinstance(item, history.LifeItem):  # a unit's life: its wear factor is planned
        return history.life_draw(cfg, shard.unit_id, item, course=course)
    base = role == "baseline"
    rng = recording_rng(cfg.seed, shard.unit_id, shard.op_id, grade_index, k, baseline=base)
    if base:
        draw = draw_baseline(cfg, rng, course=course)
    else:
        draw = draw_recording(cfg, rng, grade, course=course)
    world = draw_world(
        cfg, world_rng(cfg.seed, shard.unit_id, shard.op_id, grade_index, k, baseline=base)
    )
    return rng, draw, world


def _recording(
    cfg: GenerateConfig, ctx: _Context, shard: Shard, item: Any, grade: Grade
) -> _Recording:
    """One recording's draws, parameters, clean amplitudes, RMS and resonance margin."""
    grade_index, k, role = item[:3]
    rng, draw, world = _draws(cfg, shard, item, grade, ctx.course)
    op = ctx.op
    params = recording_params(ctx.pump, op["omega"], op["p1"], op["dp"], cfg.wear.element, draw)
    # once per recording: the response and the light modes
    system = model_system(cfg, params) if ctx.variant else assemble(params)
    rows, gains = sensor_chain(cfg, params, role, world) if ctx.sensors else (ctx.rows, None)
    freq = None  # the frequencies of an exactly rippled recording (else the orders)
    if ctx.exact_ripple:
        freq, A, clean_rms = rippled_amplitudes(
            cfg, ctx.synth, params, draw, world.ripple_phase, system=system, rows=rows, gains=gains
        )
    else:
        A, clean_rms = clean_amplitudes(
            cfg, ctx.synth, params, draw, system=system, rows=rows, gains=gains
        )
    damping = cfg.operating_points.resonance_damping
    modes_hz = light_modes(params, damping, system=system)
    margin = resonance_margin(params.omega, params.n, cfg.harmonics, modes_hz)
    return _Recording(
        grade_index, k, role, grade, rng, draw, params, A, freq, clean_rms, margin, world, gains
    )


def _clean_signals(cfg: GenerateConfig, ctx: _Context, pending: list[_Recording]) -> np.ndarray:
    """The clean signals (C, R, N) float32 of a shard, in the layout of its list columns.

    All in one matrix product (the sample-time basis is read once instead of once per
    recording), cast to float32 (what is stored; noise is added in float32) straight into
    the layout channel, recording, sample. A rippled speed has its own sample phases (or
    frequencies): one recording at a time.
    """
    synth = ctx.synth
    C, R, N = len(cfg.channels), len(pending), synth.n_samples
    signals = np.empty((C, R, N), dtype=np.float32)
    if ctx.ripple > 0:
        for i, p in enumerate(pending):
            if ctx.exact_ripple:
                assert p.freq is not None  # an exactly rippled recording carries them
                signals[:, i, :] = synth.evaluate_frequencies(p.A, p.freq)
            else:
                phi = ripple_angle(cfg, synth, p.world.ripple_phase)
                signals[:, i, :] = synth.evaluate_at_angle(p.A, phi)
    else:
        clean = synth.evaluate_rows(np.concatenate([p.A for p in pending], axis=1))  # (R C, N)
        signals.transpose(1, 0, 2)[...] = clean.reshape(R, C, N)
    return signals


def _row(
    cfg: GenerateConfig,
    ctx: _Context,
    shard: Shard,
    item: Any,
    p: _Recording,
    noise_rms: np.ndarray,
    limit: float | None,
) -> dict[str, Any]:
    """The scalar columns of one recording (``arrow_schema``'s, less the signals)."""
    draw, N = p.draw, ctx.synth.n_samples
    tag = "base" if p.role == "baseline" else f"g{p.grade_index}"
    tag = "h" if isinstance(item, history.LifeItem) else tag
    row = {
        "recording_id": f"u{shard.unit_id:03d}-op{shard.op_id:02d}-{tag}-r{p.k:03d}",
        "unit_id": shard.unit_id,
        "operating_point": shard.op_id,
        "role": p.role,
        "grade": p.grade.name,
        "grade_index": p.grade_index,
        "beyond_limit": bool(limit is not None and draw.wear_factor >= limit),
        "wear_factor": draw.wear_factor,
        "course": draw.course,
        "start_angle": draw.start_angle,
        "snr_db": draw.snr_db,
        "fs": cfg.fs,
        "duration": N / cfg.fs,
        "seed": cfg.seed,
        "resonance_margin": p.margin,
        **history.columns(item),
    }
    for el, f in draw.sweep:
        row[f"wear_{el}"] = f
    if ctx.ripple > 0:
        row["speed_ripple"] = ctx.ripple
        row["speed_ripple_order"] = float(setting(cfg, "operating_points.speed_ripple_order"))
        row["speed_ripple_phase"] = p.world.ripple_phase
    if ctx.sensors:
        assert p.gains is not None  # a sensor world draws them (_recording)
        for j, ch in enumerate(cfg.channels):
            row[f"{ch}_gain"] = float(p.gains[j])
    row.update(p.params.to_dict())
    for j, ch in enumerate(cfg.channels):
        row[f"{ch}_clean_rms"] = float(p.clean_rms[j])
        row[f"{ch}_noise_rms"] = float(noise_rms[j])
    return row


def _shard_table(
    cfg: GenerateConfig, plan_data: dict[str, Any], shard: Shard, schema: pa.Schema
) -> pa.Table:
    """Compute one shard: its recordings, their signals with noise, as an Arrow table."""
    ctx = _context(cfg, plan_data, shard)
    grades = [Grade(g["name"], g["low"], g["high"]) for g in plan_data["grades"]]
    pending = [_recording(cfg, ctx, shard, it, grades[it[0]]) for it in shard.items]
    signals = _clean_signals(cfg, ctx, pending)
    cols: dict[str, list] = {f.name: [] for f in schema}
    R, N = len(pending), ctx.synth.n_samples
    noise = np.empty((N, len(cfg.channels)), dtype=np.float32)  # one draw buffer per shard
    for i, (item, p) in enumerate(zip(shard.items, pending, strict=True)):
        x = signals[:, i, :].T
        noise_rms = measure_into(x, p.clean_rms, p.draw, cfg, p.rng, buffer=noise)
        row = _row(cfg, ctx, shard, item, p, noise_rms, plan_data["limit_factor"])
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
