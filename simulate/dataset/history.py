"""Histories: each pump unit's life over operating hours (the ``[history]`` section).

Off by default (``history.recordings = 0``): the dataset is the graded design of
``docs/dataset.md``, byte for byte as without this module. On, each unit's dataset is its
life instead: ``recordings`` recordings at operating hours ``h_0 = 0 < h_1 < ...``, the first
the unit as commissioned (role ``baseline``, wear factor exactly 1), the others at the wear
factor its life has reached,

    ln f(h) = ln f_lim (h / L)^p,        f(L) = f_lim  (the limit factor),

with the unit's life ``L`` [h] (hours from commissioning to the limit trajectory) drawn as
``ln L ~ N(ln life_hours, life_spread^2)`` and its shape ``p ~ U(shape)``: ``p = 1`` is ``ln
f`` linear in hours (a constant relative wear rate), ``p > 1`` accelerating wear. ``f`` is
capped just below the top of the last grade. The hours are ``hours`` when given (the same for every
unit), else ``recordings`` hours spread over ``[0, span L]`` (``spacing = "even"``, or
``"random"``: uniform and sorted); each recording is at operating point 0 (``operating_point =
"first"``) or at one of the unit's operating points drawn per recording (``"draw"``; hour 0
stays at point 0). Course, start angle and SNR are drawn per recording as for any
recording. Two columns are added: ``hours`` [h] and ``life_hours`` [h] (the unit's ``L``).

Random draws (``SeedSequence(seed, spawn_key=...)``), every key ending in 3, a mark no key
of ``simulate.dataset.plan`` or ``synth`` has at that place (they end in 0, 1 or 2): a unit's
life, shape, random hours and operating points from ``(unit, 0, 3)``; recording ``k`` of a
life from ``(unit, 0, 0, k, 3)``, its world (ripple phase, sensor drift) from ``(unit, 0, 0,
k, 3, 2)``. The course is the unit's or operating point's (``course_draw``) as for any
recording. The graded design's draws are untouched, and the files are the same serial,
parallel or resumed.
"""

from __future__ import annotations

import dataclasses
import math
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

if TYPE_CHECKING:
    from .config import GenerateConfig
    from .grades import Grade
    from .plan import OperatingPoint, Shard
    from .synth import Draw, WorldDraw

SPACINGS = ("even", "random")
OPERATING_POINTS = ("first", "draw")


class LifeItem(NamedTuple):
    """One recording of a unit's life: grade, index ``k`` in the life, role, hours, factor."""

    grade_index: int
    k: int
    role: str
    hours: float  # [h]
    wear_factor: float  # [1]
    life_hours: float  # [h] the unit's hours to the limit factor


def _section(raw: dict[str, Any]) -> dict[str, Any]:
    return raw.get("history") or {}


def recordings(raw: dict[str, Any]) -> int:
    """Recordings per unit of a configuration's histories (0: histories are off)."""
    h = _section(raw)
    hours = h.get("hours") or []
    return len(hours) if hours else int(h.get("recordings", 0) or 0)


def enabled(cfg: GenerateConfig) -> bool:
    return recordings(cfg.raw) > 0


def identity_raw(raw: dict[str, Any]) -> dict[str, Any]:
    """``raw`` without a disabled ``[history]``: what the data depend on (the config hash)."""
    if "history" in raw and recordings(raw) == 0:
        return {k: v for k, v in raw.items() if k != "history"}
    return raw


def check(cfg: GenerateConfig) -> None:
    """``ConfigError`` naming the first invalid ``history.*`` key."""
    from .config import ConfigError, _num, _range

    h, src = _section(cfg.raw), cfg.source
    if not isinstance(h, dict):
        raise ConfigError(f"{src}: '[history]' must be a table")
    _num(cfg, h.get("recordings", 0), "history.recordings", low=0, strict=False, integer=True)
    _num(cfg, h.get("life_hours", 1.0), "history.life_hours", low=0)
    _num(cfg, h.get("life_spread", 0.0), "history.life_spread", low=0, strict=False)
    lo, _ = _range(cfg, h.get("shape", [1.0, 1.0]), "history.shape")
    if lo <= 0:
        raise ConfigError(f"{src}: 'history.shape' must be > 0, got {h.get('shape')}")
    _num(cfg, h.get("span", 1.0), "history.span", low=0)
    hours = h.get("hours", [])
    if not isinstance(hours, list):
        raise ConfigError(f"{src}: 'history.hours' must be a list of hours [h]")
    for i, v in enumerate(hours):
        _num(cfg, v, f"history.hours[{i}]", low=0, strict=False)
    if hours and (hours[0] != 0 or any(b <= a for a, b in zip(hours, hours[1:], strict=False))):
        raise ConfigError(
            f"{src}: 'history.hours' must start at 0 (commissioning) and increase, got {hours}"
        )
    if h.get("spacing", "even") not in SPACINGS:
        raise ConfigError(f"{src}: 'history.spacing' must be one of {SPACINGS}")
    if h.get("operating_point", "first") not in OPERATING_POINTS:
        raise ConfigError(f"{src}: 'history.operating_point' must be one of {OPERATING_POINTS}")
    if 0 < recordings(cfg.raw) < 2:
        raise ConfigError(f"{src}: a history needs at least 2 recordings (hour 0 and a later one)")


def _rng(seed: int, *key: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=tuple(key)))


def wear_factor(hours: float, life: float, shape: float, limit: float, top: float) -> float:
    """``f(h) = exp(ln f_lim (h / L)^p)`` [1], below ``top``; exactly 1 at ``h = 0``.

    The cap is the largest float below ``top``: a grade is ``[low, high)``, so the factor
    stays inside the last one.
    """
    if hours <= 0:
        return 1.0
    cap = float(np.nextafter(top, 0.0))
    log_f = math.log(limit) * (hours / life) ** shape
    return cap if log_f >= math.log(top) else float(min(math.exp(log_f), cap))


def life_of(cfg: GenerateConfig, unit_id: int, n_ops: int) -> tuple[float, float, list, list]:
    """A unit's life ``L`` [h], shape ``p``, hours [h] and operating point of each recording."""
    h = _section(cfg.raw)
    rng = _rng(cfg.seed, unit_id, 0, 3)
    life = float(h["life_hours"]) * math.exp(float(h["life_spread"]) * rng.standard_normal())
    shape = float(rng.uniform(*h["shape"]))
    n = recordings(cfg.raw)
    if h.get("hours"):
        hours = [float(v) for v in h["hours"]]
    elif h["spacing"] == "random":
        hours = [0.0] + sorted(float(v) for v in rng.uniform(0, float(h["span"]) * life, n - 1))
    else:
        hours = [float(v) for v in np.linspace(0.0, float(h["span"]) * life, n)]
    ops = [0] * n
    if h["operating_point"] == "draw" and n_ops > 1:
        ops = [0] + [int(v) for v in rng.integers(0, n_ops, n - 1)]
    return life, shape, hours, ops


def life_shards(
    cfg: GenerateConfig,
    ops: tuple[OperatingPoint, ...],
    limit: float | None,
    grades: tuple[Grade, ...],
) -> tuple[Shard, ...]:
    """The shards of every unit's life: per (unit, operating point), in chunks of shard_size."""
    from .config import ConfigError
    from .plan import Shard

    if limit is None:
        raise ConfigError(
            f"{cfg.source}: [history] needs the limit factor, and the loop areas do not "
            "converge within the sweep for this pump"
        )
    top = max(g.high for g in grades)
    n_ops = cfg.operating_points.count
    units = sorted({o.unit_id for o in ops})
    shards = []
    for u in units:
        life, shape, hours, where = life_of(cfg, u, n_ops)
        items: dict[int, list[LifeItem]] = {}
        for k, (h, op) in enumerate(zip(hours, where, strict=True)):
            f = wear_factor(h, life, shape, limit, top)
            g = next((i for i, gr in enumerate(grades) if gr.low <= f < gr.high), len(grades) - 1)
            role = "baseline" if k == 0 else "test"
            items.setdefault(op, []).append(LifeItem(g, k, role, h, f, life))
        for op in sorted(items):
            its = items[op]
            size = cfg.shard_size
            shards += [
                Shard(u, op, c, tuple(its[c * size : (c + 1) * size]))
                for c in range(math.ceil(len(its) / size))
            ]
    return tuple(shards)


def life_draw(
    cfg: GenerateConfig, unit_id: int, item: LifeItem, *, course: str | None = None
) -> tuple[np.random.Generator, Draw, WorldDraw]:
    """The generator, draws and world draws of one recording of a life (its wear factor is
    the life's; ``course`` the unit's or operating point's, None: drawn per recording)."""
    from .synth import draw_baseline, draw_world

    rng = _rng(cfg.seed, unit_id, 0, 0, item.k, 3)
    draw = draw_baseline(cfg, rng, course=course)  # start angle, SNR; swept elements new
    world = draw_world(cfg, _rng(cfg.seed, unit_id, 0, 0, item.k, 3, 2))
    return rng, dataclasses.replace(draw, wear_factor=item.wear_factor), world


#: Columns a history adds: name -> (unit, description).
COLUMNS = {
    "hours": ("h", "operating hours since commissioning at this recording"),
    "life_hours": ("h", "operating hours at which this unit's wear factor reaches limit_factor"),
}


def columns(item: Any) -> dict[str, float]:
    """The history columns of one recording (none for a recording of the graded design)."""
    if isinstance(item, LifeItem):
        return {"hours": item.hours, "life_hours": item.life_hours}
    return {}
