"""What a dataset holds: pump units, operating points, wear grades, shards.

Everything here is deterministic in the config and its seed. Random draws use
``numpy.random.SeedSequence(seed, spawn_key=...)`` with distinct keys:
``(unit,)`` for a unit's parameter realisation, ``(unit, op, 0)`` for an
operating point, ``(unit, op, grade_index, k)`` for a recording and ``(unit, op, 0, k,
1)`` for the ``k``-th as-commissioned baseline recording of an operating point. The
worlds' draws have their own streams, the key of what they belong to with a last
element 2, so that they change no other draw: ``(unit, 2)`` a unit's course,
``(unit, op, 2)`` an operating point's course, a recording's key ``+ (2,)`` its speed
ripple phase and sensor gain drift (``synth.world_rng``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ..limit import limit_factor as measure_limit
from ..matrices import SystemMatrices
from ..modal import lightly_damped_hz, modes, state_eigenvalues
from ..parameters import PumpParameters, consistent_geometry, element_wear
from ..pressure import SHAPE_FIELDS, piston_orders
from ..sweep import resonant_omega
from . import history
from .config import ConfigError, GenerateConfig
from .grades import Grade, resolve_grades
from .synth import model_structure, model_system
from .worlds import model_variant, setting

#: Values of the dataset's ``role`` column.
ROLES = ("baseline", "test")


class Item(NamedTuple):
    """One recording of a shard: its grade, its index ``k`` and its role.

    ``role == "baseline"``: the unit as commissioned (wear factor exactly 1, every swept
    element new), labelled with the least-worn grade; ``"test"``: a recording drawn in
    the grade ``grade_index``.
    """

    grade_index: int
    k: int
    role: str = "test"


@dataclass(frozen=True)
class Unit:
    """One simulated pump: its parameter realisation and its lightly damped modes [Hz]."""

    unit_id: int
    params: PumpParameters
    light_modes_hz: tuple[float, ...]


@dataclass(frozen=True)
class OperatingPoint:
    unit_id: int
    op_id: int
    omega: float  # [rad/s]
    p1: float  # [Pa]
    dp: float  # [Pa]


@dataclass(frozen=True)
class Shard:
    """A unit of work (one part file): some recordings of one (unit, operating point)."""

    unit_id: int
    op_id: int
    chunk: int
    items: tuple[Item | history.LifeItem, ...]

    @property
    def name(self) -> str:
        return f"part-u{self.unit_id:03d}-op{self.op_id:02d}-c{self.chunk:03d}.parquet"


@dataclass(frozen=True)
class Plan:
    limit: dict
    grades: tuple[Grade, ...]
    units: tuple[Unit, ...]
    operating_points: tuple[OperatingPoint, ...]
    shards: tuple[Shard, ...]

    @property
    def n_recordings(self) -> int:
        return sum(len(s.items) for s in self.shards)


def _rng(seed: int, *key: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=tuple(key)))


def draw_unit(cfg: GenerateConfig, unit_id: int) -> PumpParameters:
    """The parameter realisation of one unit: each non-fixed field x (1 + tol U(-1, 1)).

    ``tol`` is ``units.tolerance``, or ``units.shape_tolerance`` for the course-shape
    fields (``simulate.pressure.SHAPE_FIELDS``) when it is a number (the same ``U``).

    Fields named in ``units.posterior`` are drawn instead as ``log|x| ~ N(mean, covariance)``
    (a calibrated pump, ``pipelines.generate --twin``), the sign of ``[pump]``'s value kept.

    Bearing positions from the rotor (``L_Cj``) are derived from ``L_Fj`` and
    ``L_CF`` afterwards (``consistent_geometry``), so each bearing stays in one place.
    """
    base = cfg.pump
    tol = cfg.units.tolerance
    shape = setting(cfg, "units.shape_tolerance")
    shape_tol = tol if shape == "tolerance" else float(shape)
    fixed = set(cfg.units.fixed)
    rng = _rng(cfg.seed, unit_id)
    values = base.to_dict()
    names = list(values)  # fixed field order: the draws do not depend on `fixed`
    u = rng.uniform(-1.0, 1.0, size=len(names))
    for name, ui in zip(names, u, strict=True):
        if name in fixed or name == "n":
            continue
        values[name] = values[name] * (1.0 + (shape_tol if name in SHAPE_FIELDS else tol) * ui)
    post = cfg.units.posterior
    if post.names:  # a calibrated pump: log|x| ~ N(mean, covariance), after the draws above
        w, V = np.linalg.eigh(np.asarray(post.covariance, dtype=float))
        z = rng.standard_normal(len(post.names))
        logs = np.asarray(post.mean, dtype=float) + V @ (np.sqrt(np.maximum(w, 0.0)) * z)
        for name, v in zip(post.names, logs, strict=True):
            values[name] = float(np.copysign(np.exp(v), base.to_dict()[name] or 1.0))
    try:
        params = consistent_geometry(PumpParameters.from_dict(values, source=f"unit {unit_id}"))
    except ValueError as exc:
        raise ConfigError(
            f"{cfg.source}: units.tolerance / shape_tolerance give an invalid unit: {exc}"
        ) from None
    return params


def fixed_course(cfg: GenerateConfig, unit_id: int, op_id: int) -> str | None:
    """The course of every recording of (unit, operating point), or ``None`` (per recording).

    ``course_draw = "unit"``: one draw from ``SeedSequence(seed, spawn_key=(unit, 2))``;
    ``"operating_point"``: from ``(unit, op, 2)``; ``"recording"``: ``None`` (each
    recording's own stream draws it). A recording's stream draws its course in every
    case (and ignores it here), so that its other draws do not depend on this key.
    """
    mode = setting(cfg, "course_draw")
    if mode == "recording":
        return None
    rng = _rng(cfg.seed, unit_id, 2) if mode == "unit" else _rng(cfg.seed, unit_id, op_id, 2)
    return cfg.courses[int(rng.integers(len(cfg.courses)))]


def light_modes(
    params: PumpParameters, damping: float, *, system: SystemMatrices | None = None
) -> tuple[float, ...]:
    """Frequencies [Hz] of the modes with damping ratio below ``damping`` [1].

    ``system``: the assembled matrices of ``params`` when the caller has them already (a
    recording of a planned unit, or a ``[model]`` variant); without it, ``simulate.modes``
    also checks that ``K`` is positive definite.
    """
    lam = modes(params).eigenvalues if system is None else state_eigenvalues(system)
    if not np.all(lam.real < 0):
        raise ConfigError("unstable parameter set: an eigenvalue has a non-negative real part")
    return tuple(float(f) for f in lightly_damped_hz(lam, damping))


def resonance_free_speeds(cfg: GenerateConfig, unit: Unit) -> list[tuple[float, float]]:
    """The parts ``[a, b]`` [rad/s] of ``operating_points.omega`` that keep ``unit`` off resonance.

    Every speed of them keeps each piston order up to ``harmonics`` at least
    ``operating_points.resonance_margin`` away from each of the unit's lightly damped
    modes (the rule of ``simulate.sweep``: the bands ``resonant_omega`` are taken out of
    the range). With ``allow_resonance`` the whole range.
    """
    op = cfg.operating_points
    lo, hi = (float(v) for v in op.omega)
    if op.allow_resonance:
        return [(lo, hi)]
    margin = op.resonance_margin
    bands = sorted(
        band
        for k in piston_orders(unit.params.n, cfg.harmonics)
        for fm in unit.light_modes_hz
        if (band := resonant_omega(fm, int(k), margin))[0] < hi and band[1] > lo
    )
    free, start = [], lo
    for a, b in bands:
        if a > start:
            free.append((start, a))
        start = max(start, b)
    if start < hi:
        free.append((start, hi))
    return free


def check_resonance(cfg: GenerateConfig, units: tuple[Unit, ...]) -> None:
    """Error when the speed range leaves a unit no speed off its lightly damped modes.

    A range that merely crosses a mode is no error: that unit's operating points are
    drawn from the rest of it (``resonance_free_speeds``, ``draw_operating_point``).
    """
    op = cfg.operating_points
    if op.allow_resonance:
        return
    lo, hi = (float(v) for v in op.omega)
    margin = op.resonance_margin
    for unit in units:
        if not resonance_free_speeds(cfg, unit):
            modes = ", ".join(f"{f:.1f}" for f in unit.light_modes_hz)
            raise ConfigError(
                f"{cfg.source}: operating_points.omega = [{lo}, {hi}] rad/s leaves unit "
                f"{unit.unit_id} no speed at which every piston order is {margin:.0%} away "
                f"from its lightly damped modes ({modes} Hz); widen or move the range, or "
                "set operating_points.allow_resonance = true"
            )


def draw_operating_point(
    cfg: GenerateConfig,
    unit_id: int,
    op_id: int,
    speeds: list[tuple[float, float]] | None = None,
) -> OperatingPoint:
    """One operating point of a unit: ``omega`` uniform over ``speeds`` (default the range).

    ``speeds``: the unit's ``resonance_free_speeds``. A range with no band taken out is
    drawn as it always was (``uniform`` over it: the same numbers as before, for the same
    seed); one with bands taken out maps the same single draw onto the parts that remain.
    """
    op = cfg.operating_points
    rng = _rng(cfg.seed, unit_id, op_id, 0)
    whole = [tuple(float(v) for v in op.omega)]
    if speeds is None or [tuple(s) for s in speeds] == whole:
        omega = rng.uniform(*op.omega)
    else:
        x = rng.uniform(0.0, sum(b - a for a, b in speeds))
        for a, b in speeds:
            omega = min(a + x, b)
            if x <= b - a:
                break
            x -= b - a
    p1 = rng.uniform(*op.p1)
    dp = rng.uniform(*op.dp)
    return OperatingPoint(unit_id, op_id, float(omega), float(p1), float(dp))


def make_plan(cfg: GenerateConfig) -> Plan:
    """Measure the limit, draw units, check resonance, draw operating points, cut shards."""
    limit = measure_limit(
        cfg.pump,
        tol=cfg.wear.limit_tol,
        element=cfg.wear.element,
        structure=model_structure(cfg),
    ).to_dict()
    grades = resolve_grades(cfg, limit["limit_factor"])
    damping = cfg.operating_points.resonance_damping
    top = max(g.high for g in grades)
    units = []
    for u in range(cfg.units.count):
        params = draw_unit(cfg, u)
        mid = params.replace(omega=float(np.mean(cfg.operating_points.omega)))
        worn = element_wear(mid, cfg.wear.element, top)
        if model_variant(cfg):  # the world's structure: its own modes and stability
            modes_hz = light_modes(mid, damping, system=model_system(cfg, mid))
            light_modes(worn, damping, system=model_system(cfg, worn))
        else:
            modes_hz = light_modes(mid, damping)
            light_modes(worn, damping)  # stable when worn
        units.append(Unit(u, params, modes_hz))
    units_t = tuple(units)
    check_resonance(cfg, units_t)
    ops = tuple(
        draw_operating_point(cfg, u.unit_id, o, resonance_free_speeds(cfg, u))
        for u in units_t
        for o in range(cfg.operating_points.count)
    )
    if history.enabled(cfg):  # each unit's life instead of the graded design
        return Plan(
            limit,
            grades,
            units_t,
            ops,
            history.life_shards(cfg, ops, limit["limit_factor"], grades),
        )
    items = tuple(Item(0, k, "baseline") for k in range(cfg.baseline_recordings)) + tuple(
        Item(g, k) for g in range(len(grades)) for k in range(cfg.recordings_per_grade)
    )
    size = cfg.shard_size
    shards = tuple(
        Shard(op.unit_id, op.op_id, c, items[c * size : (c + 1) * size])
        for op in ops
        for c in range(math.ceil(len(items) / size))
    )
    return Plan(limit, grades, units_t, ops, shards)
