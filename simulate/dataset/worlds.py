"""Generator worlds: pumps that are not exactly the model a twin inverts, as config keys.

The keys (all documented in ``default.toml`` and ``docs/dataset.md``; their defaults
reproduce the datasets made before them, except ``course_draw``):

* ``course_draw``: the pressure course drawn per ``"unit"`` (default), per
  ``"operating_point"`` or per ``"recording"`` (the behaviour before it existed);
  ``courses`` may name the ``"ported"`` world (``simulate.pressure.ALL_COURSES``).
* ``units.shape_tolerance``: the per-unit spread of the course-shape fields
  (``simulate.pressure.SHAPE_FIELDS``); ``"tolerance"``: ``units.tolerance``.
* ``operating_points.speed_ripple``, ``speed_ripple_order``, ``speed_ripple_model``: a
  shaft speed rippling within each recording (``simulate.ripple``).
* ``[sensors]``: gain drift per recording, and gain, sign and axis changes of the
  sensors since commissioning.
* ``[model]``: ``gyroscopic_sign`` and ``equations`` (``simulate.assemble``).

``check_worlds`` validates them (``simulate.dataset.config.validate`` calls it);
``world_config`` builds a world from a base configuration and dotted settings, and
``WORLDS`` names the worlds of issue 16's table.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

from ..matrices import EQUATIONS
from ..parameters import PumpParameters
from ..schema import AXES, parse_channel

if TYPE_CHECKING:
    from .config import GenerateConfig

#: Values of ``course_draw``.
COURSE_DRAWS = ("unit", "operating_point", "recording")
#: Values of ``operating_points.speed_ripple_model``.
RIPPLE_MODELS = ("exact", "angle")
#: Values of ``sensors.changes_apply_to``.
CHANGES_APPLY_TO = ("test", "all")

#: The world keys and their defaults, for configs that predate them (``setting``).
DEFAULTS: dict[str, Any] = {
    "course_draw": "unit",
    "units.shape_tolerance": "tolerance",
    "operating_points.speed_ripple": 0.0,
    "operating_points.speed_ripple_order": 1,
    "operating_points.speed_ripple_model": "exact",
    "sensors.drift_common_sd": 0.0,
    "sensors.drift_channel_sd": 0.0,
    "sensors.gain_common": 1.0,
    "sensors.gain": {},
    "sensors.sign": {},
    "sensors.axis": {},
    "sensors.changes_apply_to": "test",
    "model.gyroscopic_sign": 1,
    "model.equations": "corrected",
}

_DEG = math.pi / 180.0
_TABLE_1 = PumpParameters()
#: The worlds of issue 16 (and a few more), as dotted settings for ``world_config``. A
#: factor of another element given as ``range = [f, f]`` is that element changed after
#: commissioning: the test recordings have ``f``, the baselines 1 (``docs/dataset.md``).
WORLDS: dict[str, dict[str, Any]] = {
    "control": {},
    "ramp_and_delivery_start_0.6x": {
        "pump.ramp_width": 0.6 * _TABLE_1.ramp_width,
        "pump.delivery_start": 0.6 * _TABLE_1.delivery_start,
    },
    "ramp_40pct_narrower": {"pump.ramp_width": 0.6 * _TABLE_1.ramp_width},
    "shape_spread_10pct": {"units.shape_tolerance": 0.10},
    "speed_ripple_0.3pct_1x": {
        "operating_points.speed_ripple": 0.003,
        "operating_points.speed_ripple_order": 1,
    },
    "ported_course": {"courses": ["ported"]},
    "gyroscopic_sign_flipped": {"model.gyroscopic_sign": -1},
    "eq10_as_printed": {"model.equations": "printed"},
    "bearing1_x0.7": {"wear.sweep": [{"element": "bearing1", "range": [0.7, 0.7]}]},
    "bearing3_x0.7": {"wear.sweep": [{"element": "bearing3", "range": [0.7, 0.7]}]},
    "bearing2_x2": {"wear.sweep": [{"element": "bearing2", "range": [2.0, 2.0]}]},
    "valve_plate_x0.7-0.9": {"wear.sweep": [{"element": "valve_plate", "range": [0.7, 0.9]}]},
    "bearing3_x0.9": {"wear.sweep": [{"element": "bearing3", "range": [0.9, 0.9]}]},
    "bearing2_x1.3": {"wear.sweep": [{"element": "bearing2", "range": [1.3, 1.3]}]},
    "valve_plate_x0.95": {"wear.sweep": [{"element": "valve_plate", "range": [0.95, 0.95]}]},
    "separator_spring_x0.8": {"wear.sweep": [{"element": "separator_spring", "range": [0.8, 0.8]}]},
    "all_gains_10pct_off": {"sensors.gain_common": 1.1},
    "one_gain_10pct_off": {"sensors.gain": {"P1_x": 1.1}},
    "gain_drift_5pct": {"sensors.drift_common_sd": 0.05, "sensors.drift_channel_sd": 0.02},
    "P4_y_sign_flipped": {"sensors.sign": {"P4_y": -1}},
    "P1_x_axis_10deg_toward_y": {"sensors.axis": {"P1_x": {"toward": "y", "angle": 10 * _DEG}}},
}


def setting(cfg: GenerateConfig, key: str) -> Any:
    """The value of a dotted world key of ``cfg`` (its default where the config lacks it)."""
    node: Any = cfg.raw
    for part in key.split("."):
        if not isinstance(node, dict) or part not in node:
            return copy.deepcopy(DEFAULTS[key])
        node = node[part]
    return node


def world_config(
    base: GenerateConfig | None = None,
    settings: Mapping[str, Any] | str = "control",
    *,
    keep_grades: bool = True,
    source: str | None = None,
) -> GenerateConfig:
    """A world's configuration: ``base`` (default: the shipped one) with dotted settings.

    Parameters
    ----------
    base : GenerateConfig, optional
    settings : mapping or str
        ``{"model.equations": "printed", "pump.ramp_width": 0.1}``: each dotted key
        replaces that key of ``base`` (a table given whole replaces the table, e.g.
        ``"sensors.gain": {"P1_x": 1.1}``); or the name of a ``WORLDS`` entry.
    keep_grades : bool
        Give the world the base's grades explicitly (``wear.grades = "auto"`` resolved on
        the base, its limit measured), so that a swash-plate factor has the same grade in
        every world; the world's own ``limit_factor`` (and its ``beyond_limit`` column)
        is still measured on the world's pump and structure. A ``[pump]`` or ``[model]``
        change moves it: ramp width and delivery start 0.6x: 64, ramp 0.6x: 16, eq. (10)
        as printed: 32 (Table 1: 8). ``False``: the settings alone.
    source : str, optional
        Name used in error messages (default: the base's and the world's names).

    Returns
    -------
    GenerateConfig
        Validated (``ConfigError`` naming the key otherwise).
    """
    from .config import ConfigError, build_config, load_config

    base = load_config() if base is None else base
    name = settings if isinstance(settings, str) else "world"
    if isinstance(settings, str):
        if settings not in WORLDS:
            raise ConfigError(f"unknown world {settings!r}; known: {', '.join(WORLDS)}")
        settings = WORLDS[settings]
    raw = copy.deepcopy(base.raw)
    if keep_grades and "wear.grades" not in settings:
        raw["wear"]["grades"] = [
            {"name": g.name, "low": g.low, "high": g.high} for g in base_grades(base)
        ]
    sections = {k.split(".")[0] for k in DEFAULTS if "." in k}
    for key, value in settings.items():
        *path, last = key.split(".")
        node = raw
        for part in path:
            if part not in node and node is raw and part in sections:
                node[part] = {}  # a world section a config predating it lacks
            if not isinstance(node.get(part), dict):
                raise ConfigError(f"{name}: unknown config key {key!r}")
            node = node[part]
        if last not in node and path != ["pump"] and key not in DEFAULTS:
            raise ConfigError(f"{name}: unknown config key {key!r}")
        node[last] = copy.deepcopy(value)
    return build_config(raw, source=source or f"{base.source} + {name}")


def base_grades(cfg: GenerateConfig) -> tuple:
    """The grades of ``cfg``: explicit, or ``"auto"`` resolved from its measured limit."""
    from ..limit import limit_factor
    from .grades import resolve_grades
    from .synth import model_structure

    explicit = cfg.explicit_grades()
    if explicit is not None:
        return tuple(explicit)
    limit = limit_factor(
        cfg.pump,
        tol=cfg.wear.limit_tol,
        element=cfg.wear.element,
        structure=model_structure(cfg),
    ).factor
    return resolve_grades(cfg, limit)


# ------------------------------------------------------------- validation --
def check_worlds(cfg: GenerateConfig) -> None:
    """``ConfigError`` naming the first invalid world key of ``cfg``."""
    from .config import ConfigError

    src = cfg.source

    def choice(key: str, values: tuple) -> Any:
        v = setting(cfg, key)
        if isinstance(v, bool) or v not in values:
            raise ConfigError(f"{src}: '{key}' must be one of {list(values)}, got {v!r}")
        return v

    def number(key: str, value: Any, low: float, high: float | None = None) -> float:
        ok = isinstance(value, int | float) and not isinstance(value, bool)
        if (
            not ok
            or not math.isfinite(value)
            or value < low
            or (high is not None and value >= high)
        ):
            rng = f"in [{low}, {high})" if high is not None else f">= {low}"
            raise ConfigError(f"{src}: '{key}' must be a finite number {rng}, got {value!r}")
        return float(value)

    choice("course_draw", COURSE_DRAWS)
    shape = setting(cfg, "units.shape_tolerance")
    if shape != "tolerance":
        number("units.shape_tolerance", shape, 0.0, 1.0)

    eps = number(
        "operating_points.speed_ripple", setting(cfg, "operating_points.speed_ripple"), 0.0, 0.5
    )
    order = setting(cfg, "operating_points.speed_ripple_order")
    if number("operating_points.speed_ripple_order", order, 0.0) == 0.0:
        raise ConfigError(
            f"{src}: 'operating_points.speed_ripple_order' must be > 0, got {order!r}"
        )
    choice("operating_points.speed_ripple_model", RIPPLE_MODELS)
    top = (cfg.harmonics * (1 + eps) + float(order)) * cfg.operating_points.omega[1] / math.pi
    if eps > 0 and top >= cfg.fs:
        raise ConfigError(
            f"{src}: 'operating_points.speed_ripple' = {eps} at order {order} spreads the highest "
            f"harmonic to {top / 2:.1f} Hz, not below fs/2; raise fs or lower 'harmonics'"
        )

    number("sensors.drift_common_sd", setting(cfg, "sensors.drift_common_sd"), 0.0, 1.0)
    number("sensors.drift_channel_sd", setting(cfg, "sensors.drift_channel_sd"), 0.0, 1.0)
    if number("sensors.gain_common", setting(cfg, "sensors.gain_common"), 0.0) == 0.0:
        raise ConfigError(f"{src}: 'sensors.gain_common' must be > 0")
    choice("sensors.changes_apply_to", CHANGES_APPLY_TO)
    for table in ("gain", "sign", "axis"):
        key = f"sensors.{table}"
        value = setting(cfg, key)
        if not isinstance(value, dict):
            raise ConfigError(f"{src}: '{key}' must be a table of channels, e.g. {{P1_x = ...}}")
        for ch, v in value.items():
            where = f"{key}.{ch}"
            if ch not in cfg.channels:
                raise ConfigError(f"{src}: '{where}': {ch!r} is not one of 'channels'")
            if table == "gain" and number(where, v, 0.0) == 0.0:
                raise ConfigError(f"{src}: '{where}' must be > 0, got {v!r}")
            if table == "sign" and (isinstance(v, bool) or v not in (1, -1)):
                raise ConfigError(f"{src}: '{where}' must be 1 or -1, got {v!r}")
            if table == "axis":
                _check_axis(cfg, where, ch, v)

    choice("model.gyroscopic_sign", (1, -1))
    choice("model.equations", EQUATIONS)


def _check_axis(cfg: GenerateConfig, where: str, channel: str, value: Any) -> None:
    from .config import ConfigError

    own = parse_channel(channel)[1]
    others = [a for a in AXES if a != own]
    toward = value.get("toward") if isinstance(value, dict) else value
    if isinstance(value, dict) and set(value) != {"toward", "angle"}:
        raise ConfigError(
            f"{cfg.source}: '{where}' must be an axis (\"y\") or a table {{toward, angle}}"
        )
    if toward not in others:
        raise ConfigError(
            f"{cfg.source}: '{where}': the axis must be one of {others}, got {toward!r}"
        )
    if isinstance(value, dict):
        angle = value["angle"]
        ok = isinstance(angle, int | float) and not isinstance(angle, bool)
        if not ok or not math.isfinite(angle):
            raise ConfigError(
                f"{cfg.source}: '{where}.angle' must be a finite angle [rad], got {angle!r}"
            )


def sensor_axes(cfg: GenerateConfig) -> dict[str, tuple[str, float, float]]:
    """Per channel with an axis error: ``(toward, cos, sin)`` of its sensing direction.

    ``"y"`` (an axis): the channel reads that axis of its point exactly ``(y, 0, 1)``;
    ``{toward = "y", angle = a}``: it reads ``cos(a) u_own + sin(a) u_toward`` (the sensor
    rotated by ``a`` [rad] from its own axis towards ``toward``, in their plane).
    """
    out = {}
    for ch, v in setting(cfg, "sensors.axis").items():
        if isinstance(v, str):
            out[ch] = (v, 0.0, 1.0)
        else:
            out[ch] = (v["toward"], math.cos(v["angle"]), math.sin(v["angle"]))
    return out


def model_variant(cfg: GenerateConfig) -> bool:
    """Whether ``[model]`` asks for another structure than ``simulate.assemble``'s default."""
    return setting(cfg, "model.gyroscopic_sign") != 1 or setting(cfg, "model.equations") != (
        "corrected"
    )


def sensors_active(cfg: GenerateConfig) -> bool:
    """Whether ``[sensors]`` changes anything (then the dataset has ``<channel>_gain`` columns)."""
    return any(setting(cfg, k) != DEFAULTS[k] for k in DEFAULTS if k.startswith("sensors."))
