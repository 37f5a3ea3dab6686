"""Configuration of a generated dataset: a TOML file, validated, with every key documented.

The shipped default is ``default.toml`` beside this module. Every section and key
below may be given in a user's file; absent keys take the defaults, unknown keys
are errors (naming the key). ``GenerateConfig.to_toml()`` writes the effective
configuration, which reproduces the dataset when fed back.
"""

from __future__ import annotations

import copy
import functools
import math
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import tomli_w

from ..parameters import WEAR_ELEMENTS, PumpParameters
from ..points import POINTS
from ..pressure import ALL_COURSES
from ..schema import AXES, parse_channel
from ..support import read_toml
from . import history
from .grades import Grade, validate_grades
from .sections import NoiseSection, OperatingPointsSection, UnitsSection, WearSection
from .size_limits import check_size
from .worlds import check_worlds

_DEFAULT_FILE = "default.toml"


class ConfigError(ValueError):
    """An invalid dataset configuration; the message names the key and the value."""


@dataclass(frozen=True)
class GenerateConfig:
    """The effective dataset configuration (see ``default.toml`` for the meaning of each key)."""

    raw: dict[str, Any] = field(repr=False)
    source: str = "default"

    # -- convenience accessors (validated in ``validate``) -------------------
    @property
    def seed(self) -> int:
        return int(self.raw["seed"])

    @property
    def recordings_per_grade(self) -> int:
        return int(self.raw["recordings_per_grade"])

    @property
    def baseline_recordings(self) -> int:
        return int(self.raw.get("baseline_recordings", 0))

    @property
    def fs(self) -> float:
        return float(self.raw["fs"])

    @property
    def duration(self) -> float:
        return float(self.raw["duration"])

    @property
    def harmonics(self) -> int:
        return int(self.raw["harmonics"])

    @property
    def channels(self) -> tuple[str, ...]:
        return tuple(self.raw["channels"])

    @property
    def courses(self) -> tuple[str, ...]:
        return tuple(self.raw["courses"])

    @property
    def shard_size(self) -> int:
        return int(self.raw["shard_size"])

    @property
    def pump(self) -> PumpParameters:
        return PumpParameters.from_dict(self.raw["pump"], source=f"{self.source}: [pump]")

    # -- the tables as typed sections (``simulate.dataset.sections``) ---------
    @functools.cached_property
    def units(self) -> UnitsSection:
        return UnitsSection.from_raw(self.raw["units"])

    @functools.cached_property
    def operating_points(self) -> OperatingPointsSection:
        return OperatingPointsSection.from_raw(self.raw["operating_points"])

    @functools.cached_property
    def wear(self) -> WearSection:
        return WearSection.from_raw(self.raw["wear"])

    @functools.cached_property
    def noise(self) -> NoiseSection:
        return NoiseSection.from_raw(self.raw["noise"])

    def explicit_grades(self) -> list[Grade] | None:
        """The configured grades, or ``None`` when they follow from the limit (``"auto"``)."""
        return None if self.wear.grades is None else list(self.wear.grades)

    def with_overrides(self, **overrides: Any) -> GenerateConfig:
        """A copy with top-level keys replaced (``seed``, ``recordings_per_grade``, ...)."""
        raw = copy.deepcopy(self.raw)
        for key, value in overrides.items():
            if value is not None:
                raw[key] = value
        return build_config(raw, source=self.source)

    def to_toml(self, *, identity: bool = False) -> str:
        """The effective configuration as TOML text (feeding it back reproduces the dataset).

        ``identity``: only what the data depend on (a disabled ``[history]`` left out), for
        the config hash, so that a dataset without histories keeps its files and identity.
        """
        head = (
            "# pumpwear dataset configuration (effective). SI units: fs [Hz], duration [s],\n"
            "# omega [rad/s], p1/dp [Pa], band_limit_hz [Hz], adc_full_scale [m/s^2].\n"
        )
        raw = history.identity_raw(self.raw) if identity else self.raw
        return head + tomli_w.dumps(_toml_ready(raw))


def _toml_ready(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _toml_ready(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_toml_ready(v) for v in obj]
    return obj


def default_raw() -> dict[str, Any]:
    """The shipped default configuration as a nested dict."""
    text = resources.files(__package__).joinpath(_DEFAULT_FILE).read_text(encoding="utf-8")
    return tomllib.loads(text)


def _merge(base: dict[str, Any], user: dict[str, Any], path: str, source: str) -> dict[str, Any]:
    out = copy.deepcopy(base)
    for key, value in user.items():
        where = f"{path}{key}"
        if key not in base:
            if path == "pump.":
                out[key] = value  # validated by PumpParameters (names the field)
                continue
            raise ConfigError(f"{source}: unknown config key '{where}'")
        if isinstance(base[key], dict) and not base[key] and key != "pump":
            # An empty table in the default is a mapping whose keys the user names
            # (sensors.gain = {P1_x = 1.1}): replaced whole, checked by the validation.
            if not isinstance(value, dict):
                raise ConfigError(f"{source}: '{where}' must be a table")
            out[key] = copy.deepcopy(value)
        elif isinstance(base[key], dict) and key != "pump":
            if not isinstance(value, dict):
                raise ConfigError(f"{source}: '{where}' must be a table")
            out[key] = _merge(base[key], value, where + ".", source)
        elif key == "pump":
            if not isinstance(value, dict):
                raise ConfigError(f"{source}: '[pump]' must be a table of PumpParameters fields")
            out[key] = {**base[key], **value}
        else:
            out[key] = copy.deepcopy(value)
    return out


def load_config(path: str | Path | None = None) -> GenerateConfig:
    """Read a dataset configuration (``None``: the shipped default) and validate it."""
    base = default_raw()
    if path is None:
        return build_config(base, source="default config")
    path = Path(path)
    user = read_toml(path, "config", ConfigError)
    return build_config(_merge(base, user, "", str(path)), source=str(path))


def build_config(raw: dict[str, Any], source: str = "config") -> GenerateConfig:
    """Validate a complete nested dict and wrap it."""
    cfg = GenerateConfig(raw=raw, source=source)
    validate(cfg)
    return cfg


# ------------------------------------------------------------- validation --
def _num(
    cfg: GenerateConfig,
    value: Any,
    key: str,
    *,
    low: float | None = None,
    strict: bool = True,
    integer: bool = False,
    allow_inf: bool = False,
) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(f"{cfg.source}: '{key}' must be a number, got {value!r}")
    if integer and (not isinstance(value, int) or isinstance(value, bool)):
        raise ConfigError(f"{cfg.source}: '{key}' must be an integer, got {value!r}")
    if math.isnan(value) or (math.isinf(value) and not allow_inf):
        raise ConfigError(f"{cfg.source}: '{key}' must be finite, got {value!r}")
    if low is not None and (value <= low if strict else value < low):
        rel = ">" if strict else ">="
        raise ConfigError(f"{cfg.source}: '{key}' must be {rel} {low}, got {value!r}")
    return float(value)


def _range(cfg: GenerateConfig, value: Any, key: str, low: float = 0.0) -> tuple[float, float]:
    if not isinstance(value, list) or len(value) != 2:
        raise ConfigError(f"{cfg.source}: '{key}' must be a [low, high] pair, got {value!r}")
    a = _num(cfg, value[0], f"{key}[0]", low=low, strict=False)
    b = _num(cfg, value[1], f"{key}[1]", low=low, strict=False)
    if b < a:
        raise ConfigError(f"{cfg.source}: '{key}' is inverted ({a} > {b})")
    return a, b


def validate(cfg: GenerateConfig) -> None:
    """Raise ``ConfigError`` naming the first invalid key (the sections in file order)."""
    _check_top(cfg)
    _check_units(cfg)
    _check_operating_points(cfg)
    _check_wear(cfg)
    _check_noise(cfg)
    check_worlds(cfg)
    history.check(cfg)
    check_size(cfg)


def _check_top(cfg: GenerateConfig) -> None:
    """The top-level keys: counts, sampling, channels, courses and the ``[pump]`` table."""
    r, src = cfg.raw, cfg.source
    _num(cfg, r["seed"], "seed", low=0, strict=False, integer=True)
    _num(cfg, r["recordings_per_grade"], "recordings_per_grade", low=0, integer=True)
    _num(
        cfg,
        r.get("baseline_recordings", 0),
        "baseline_recordings",
        low=0,
        strict=False,
        integer=True,
    )
    _num(cfg, r["fs"], "fs", low=0)
    _num(cfg, r["duration"], "duration", low=0)
    _num(cfg, r["harmonics"], "harmonics", low=0, integer=True)
    _num(cfg, r["shard_size"], "shard_size", low=0, integer=True)
    if round(r["fs"] * r["duration"]) < 2:
        raise ConfigError(f"{src}: fs * duration gives fewer than 2 samples")
    _check_channels(cfg)
    if not isinstance(r["courses"], list) or not r["courses"]:
        raise ConfigError(f"{src}: 'courses' must be a non-empty list of {ALL_COURSES}")
    for c in r["courses"]:
        if c not in ALL_COURSES:
            raise ConfigError(f"{src}: courses: {c!r} is not one of {ALL_COURSES}")
    try:
        cfg.pump  # noqa: B018 - validates the [pump] table
    except ValueError as exc:
        raise ConfigError(str(exc)) from None


def _check_channels(cfg: GenerateConfig) -> None:
    """``channels``: a non-empty list of distinct ``<point>_<axis>`` names."""
    r, src = cfg.raw, cfg.source
    if not isinstance(r["channels"], list) or not r["channels"]:
        raise ConfigError(f"{src}: 'channels' must be a non-empty list like [\"P1_x\"]")
    for ch in r["channels"]:
        try:
            point, axis = parse_channel(str(ch))
        except ValueError as exc:
            raise ConfigError(f"{src}: channels: {exc}") from None
        if point not in POINTS or axis not in AXES:
            known = ", ".join(POINTS)
            raise ConfigError(f"{src}: channels: unknown point in {ch!r} (known: {known})")
    if len(set(r["channels"])) != len(r["channels"]):
        raise ConfigError(f"{src}: 'channels' lists a channel twice")


def _check_units(cfg: GenerateConfig) -> None:
    """``[units]``: count, tolerance, fixed fields and the posterior."""
    u, src = cfg.raw["units"], cfg.source
    _num(cfg, u["count"], "units.count", low=0, integer=True)
    _num(cfg, u["tolerance"], "units.tolerance", low=0, strict=False)
    if u["tolerance"] >= 0.5:
        raise ConfigError(
            f"{src}: 'units.tolerance' must be < 0.5 (relative), got {u['tolerance']}"
        )
    known = set(PumpParameters().to_dict())
    for name in u["fixed"]:
        if name not in known:
            raise ConfigError(f"{src}: units.fixed: {name!r} is not a PumpParameters field")
    _check_posterior(cfg, u.get("posterior", {}), known)


def _check_operating_points(cfg: GenerateConfig) -> None:
    """``[operating_points]``: ranges, the resonance rule, and ``fs`` above the top harmonic."""
    op, src = cfg.raw["operating_points"], cfg.source
    _num(cfg, op["count"], "operating_points.count", low=0, integer=True)
    om = _range(cfg, op["omega"], "operating_points.omega")
    if om[0] <= 0:
        raise ConfigError(f"{src}: 'operating_points.omega' must be > 0 rad/s, got {op['omega']}")
    _range(cfg, op["p1"], "operating_points.p1")
    _range(cfg, op["dp"], "operating_points.dp")
    _num(cfg, op["resonance_margin"], "operating_points.resonance_margin", low=0, strict=False)
    _num(cfg, op["resonance_damping"], "operating_points.resonance_damping", low=0)
    if not isinstance(op["allow_resonance"], bool):
        raise ConfigError(f"{src}: 'operating_points.allow_resonance' must be true or false")
    fs, h = float(cfg.raw["fs"]), float(cfg.raw["harmonics"])
    f_top = h * om[1] / (2 * math.pi)
    if fs <= 2 * f_top:
        raise ConfigError(
            f"{src}: 'fs' = {fs} Hz is not above twice the highest harmonic "
            f"({h} x {om[1]} rad/s / 2 pi = {f_top:.1f} Hz); raise fs or lower 'harmonics'"
        )


def _check_wear(cfg: GenerateConfig) -> None:
    """``[wear]``: the element, the sweep's top and rule, the grades, the other elements."""
    w, src = cfg.raw["wear"], cfg.source
    if w["element"] not in WEAR_ELEMENTS:
        raise ConfigError(f"{src}: 'wear.element' must be one of {sorted(WEAR_ELEMENTS)}")
    _num(cfg, w["max_factor"], "wear.max_factor", low=1)
    _num(cfg, w["limit_tol"], "wear.limit_tol", low=0)
    grades = w["grades"]
    if grades != "auto":
        if not isinstance(grades, list) or not grades:
            raise ConfigError(
                f"{src}: 'wear.grades' must be \"auto\" or a non-empty list of "
                "{name, low, high} tables"
            )
        for i, g in enumerate(grades):
            key = f"wear.grades[{i}]"
            if not isinstance(g, dict) or set(g) != {"name", "low", "high"}:
                raise ConfigError(f"{src}: '{key}' must have exactly the keys name, low, high")
            _num(cfg, g["low"], f"{key}.low")
            _num(cfg, g["high"], f"{key}.high")
        try:
            validate_grades(grades)  # the one rule of grades (simulate.dataset.grades)
        except ValueError as exc:
            raise ConfigError(f"{src}: wear.{exc}") from None
    for i, sw in enumerate(w["sweep"]):
        key = f"wear.sweep[{i}]"
        if not isinstance(sw, dict) or set(sw) != {"element", "range"}:
            raise ConfigError(f"{src}: '{key}' must have exactly the keys element, range")
        if sw["element"] not in WEAR_ELEMENTS or sw["element"] == w["element"]:
            raise ConfigError(f"{src}: '{key}.element' must be another of {sorted(WEAR_ELEMENTS)}")
        if _range(cfg, sw["range"], f"{key}.range")[0] <= 0:
            raise ConfigError(f"{src}: '{key}.range' must be > 0 (a factor [1]), got {sw['range']}")


def _check_noise(cfg: GenerateConfig) -> None:
    """``[noise]``: the SNR list, the band limit below fs/2 and the ADC."""
    nz, src = cfg.raw["noise"], cfg.source
    fs = float(cfg.raw["fs"])
    if not isinstance(nz["snr_db"], list) or not nz["snr_db"]:
        raise ConfigError(f"{src}: 'noise.snr_db' must be a non-empty list (inf = noiseless)")
    for i, s in enumerate(nz["snr_db"]):
        v = _num(cfg, s, f"noise.snr_db[{i}]", allow_inf=True)
        if v == -math.inf:
            raise ConfigError(f"{src}: 'noise.snr_db[{i}]' must not be -inf")
    bl = _num(cfg, nz["band_limit_hz"], "noise.band_limit_hz", low=0, strict=False)
    if bl >= fs / 2 and bl > 0:
        raise ConfigError(f"{src}: 'noise.band_limit_hz' = {bl} must be below fs/2 = {fs / 2}")
    _num(cfg, nz["adc_bits"], "noise.adc_bits", low=0, strict=False, integer=True)
    if nz["adc_bits"] > 32:
        raise ConfigError(f"{src}: 'noise.adc_bits' must be <= 32, got {nz['adc_bits']}")
    _num(cfg, nz["adc_full_scale"], "noise.adc_full_scale", low=0)


def _check_posterior(cfg: GenerateConfig, post: Any, known: set[str]) -> None:
    """``units.posterior``: names (fields, not fixed), mean (one per name), covariance (PSD)."""
    src = cfg.source
    if not isinstance(post, dict) or set(post) - {"names", "mean", "covariance"}:
        raise ConfigError(f"{src}: 'units.posterior' must be a table of names, mean, covariance")
    names, mean, cov = post.get("names", []), post.get("mean", []), post.get("covariance", [])
    if not (isinstance(names, list) and isinstance(mean, list) and isinstance(cov, list)):
        raise ConfigError(f"{src}: units.posterior names, mean and covariance must be lists")
    for name in names:
        if name not in known or name == "n":
            raise ConfigError(
                f"{src}: units.posterior.names: {name!r} is not a PumpParameters float field"
            )
        if name in cfg.raw["units"]["fixed"]:
            raise ConfigError(f"{src}: units.posterior.names: {name!r} is in units.fixed")
    if len(set(names)) != len(names):
        raise ConfigError(f"{src}: units.posterior.names lists a field twice")
    if (
        len(mean) != len(names)
        or len(cov) != len(names)
        or any(not isinstance(row, list) or len(row) != len(names) for row in cov)
    ):
        raise ConfigError(
            f"{src}: units.posterior: mean needs {len(names)} values and "
            f"covariance {len(names)} rows of {len(names)}"
        )
    for i, v in enumerate(mean):
        _num(cfg, v, f"units.posterior.mean[{i}]")
    if names:
        C = np.array([[_num(cfg, v, "units.posterior.covariance") for v in row] for row in cov])
        w = np.linalg.eigvalsh(0.5 * (C + C.T))
        if np.max(np.abs(C - C.T)) > 1e-9 * max(np.max(np.abs(C)), 1e-300) or w.min() < -1e-9 * max(
            w.max(), 1e-300
        ):
            raise ConfigError(
                f"{src}: units.posterior.covariance must be symmetric positive semi-definite"
            )
