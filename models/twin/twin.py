"""``calibrate`` and the ``Twin``: the 13-DOF model fitted to one pump from its healthy recordings.

See ``models.twin.calibration`` for the estimation problem and ``docs/twin.md`` for its use.
"""

from __future__ import annotations

import functools
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

from simulate.dataset.config import GenerateConfig, Grade
from simulate.parameters import PumpParameters

from .calibration import GAIN_SD, Problem, sensitivity, solve
from .data import as_signal_list, measurement_channels, order_data
from .forward import Forward, UnitMap, toleranced_fields

#: Highest shaft order the twin uses by default: the generator's default band (``harmonics``).
DEFAULT_MAX_ORDER = 196
#: Default relative model-error floor of the whitening (``models.twin.data``) [1].
DEFAULT_MODEL_ERROR = 1e-3
#: Default prior tolerance of the pressure-course shape (``calibrate``) [1].
DEFAULT_SHAPE_TOLERANCE = 0.25
#: A parameter is calibrated by default when one prior SD of it moves the whitened data by
#: at least this many noise SDs (to first order, start angles and loads refitted) [1].
MIN_SENSITIVITY = 0.05
#: Singular value of the prior-scaled whitened Jacobian above which a direction counts as
#: determined by the data [1] (posterior SD below ~ 1 / s prior SDs).
IDENTIFIED = 1.0
#: ``chi^2 / dof`` of a channel at the calibration above which a warning is given [1]: the
#: generator's recordings give 0.6-1.5 on a converged fit.
CALIBRATION_CHI2_WARNING = 2.0
COURSES = ("real", "theoretical")


@functools.lru_cache(maxsize=4)
def _config_grades(cfg_toml: str) -> tuple[tuple[Grade, ...], float | None]:
    import tomllib

    from simulate.dataset.config import build_config
    from simulate.dataset.plan import resolve_grades
    from simulate.limit import limit_factor

    cfg = build_config(tomllib.loads(cfg_toml), source="config")
    lim = limit_factor(cfg.pump, tol=float(cfg.wear["limit_tol"]), element=cfg.wear["element"])
    return resolve_grades(cfg, lim["limit_factor"]), lim["limit_factor"]


def resolve_twin_grades(grades: Any = None) -> tuple[Grade, ...]:
    """The grades of a twin: those a generator config resolves to (default: the shipped one).

    ``grades`` may be None (the default config), a ``GenerateConfig``, or a sequence of
    ``Grade``, ``(name, low, high)`` tuples or ``{"name", "low", "high"}`` mappings, contiguous
    and increasing from 1.
    """
    if grades is None or isinstance(grades, GenerateConfig):
        from simulate.dataset import load_config

        cfg = load_config() if grades is None else grades
        return _config_grades(cfg.to_toml())[0]
    out = []
    for i, g in enumerate(grades):
        if isinstance(g, Grade):
            out.append(g)
        elif isinstance(g, Mapping):
            out.append(Grade(str(g["name"]), float(g["low"]), float(g["high"])))
        else:
            name, low, high = g
            out.append(Grade(str(name), float(low), float(high)))
        lo, hi = out[-1].low, out[-1].high
        if not (math.isfinite(lo) and math.isfinite(hi) and 1.0 <= lo < hi):
            raise ValueError(f"grades[{i}]: need 1 <= low < high, got [{lo}, {hi})")
        if i and abs(lo - out[-2].high) > 1e-9 * hi:
            raise ValueError(f"grades[{i}]: low {lo} does not continue the previous grade's "
                             f"high {out[-2].high}")
    if not out:
        raise ValueError("grades: at least one grade is needed")
    if len({g.name for g in out}) != len(out):
        raise ValueError("grades: a grade name is used twice")
    return tuple(out)


@dataclass(frozen=True, eq=False)
class Twin:
    """The 13-DOF model calibrated to one pump (``calibrate``); ``identify`` reads wear.

    Attributes
    ----------
    params : PumpParameters
        The calibrated unit (MAP), SI units; its ``omega``, ``p1``, ``dp`` are those of the
        first calibration recording.
    nominal : PumpParameters
        The prior's centre (Table 1 or the given pump).
    free : tuple of str
        The calibrated fields; ``mean`` holds their ``log|x|`` at the MAP.
    prior_sd : ndarray (J,)
        Prior SD of each free ``log|x|`` [1].
    log_gains : ndarray (C,)
        Natural log of each channel's gain (zeros when gains were not fitted).
    covariance : ndarray (J + G, J + G)
        Laplace posterior of ``[log|x| of free, log gains (G = C if fitted, else 0)]``.
    channels, max_order, courses, model_error, tolerance
        What the twin reads and how (see ``calibrate``).
    grades : tuple of Grade
        Grade names and wear-factor ranges; ``max_factor`` is the top of the last one.
    limit_factor : float or None
        The limit trajectory of the twin's own parameters (``models.sweep_limit``).
    chi2 : dict of str to float
        ``chi^2 / dof`` per channel at the calibration.
    operating_points : tuple of dict
        Per calibration recording: name, shaft_hz, omega, p1, dp, course, start_angle, chi2.
    singular_values : ndarray
        Of the prior-scaled whitened Jacobian (nuisance projected out), descending.
    directions : ndarray (J + G, q)
        Its right singular vectors (prior-scaled coordinates ``xi``, ``gamma``).
    sensitivity : dict of str to float
        Per candidate parameter, the data's response to one prior SD (in noise SDs).
    info : dict
        Seconds taken, iterations, cost.
    """

    params: PumpParameters
    nominal: PumpParameters
    free: tuple[str, ...]
    mean: np.ndarray
    prior_sd: np.ndarray
    log_gains: np.ndarray
    fit_gains: bool
    covariance: np.ndarray
    channels: tuple[str, ...]
    max_order: int
    courses: tuple[str, ...]
    model_error: float
    tolerance: float
    grades: tuple[Grade, ...]
    limit_factor: float | None
    chi2: dict[str, float]
    operating_points: tuple[dict, ...]
    singular_values: np.ndarray
    directions: np.ndarray
    sensitivity: dict[str, float]
    info: dict = field(default_factory=dict)

    @property
    def max_factor(self) -> float:
        """Largest wear factor considered: the top of the last grade [1]."""
        return float(self.grades[-1].high)

    @property
    def unit(self) -> UnitMap:
        return UnitMap(self.nominal, self.free)

    @functools.cached_property
    def _forwards(self) -> dict:
        return {}

    def forward(self, orders: np.ndarray) -> Forward:
        """The twin's forward model at these piston orders (cached)."""
        key = tuple(int(k) for k in orders)
        cache = self._forwards
        if key not in cache:
            cache.clear() if len(cache) > 4 else None
            cache[key] = Forward(self.unit, self.mean, self.channels, np.asarray(key),
                                 self.courses)
        return cache[key]

    def scale_tril(self) -> np.ndarray:
        """Cholesky factor of ``covariance`` (eigenvalue-floored for a PSD round-off)."""
        w, V = np.linalg.eigh(0.5 * (self.covariance + self.covariance.T))
        return V * np.sqrt(np.maximum(w, 0.0))[None, :]

    def identified(self, threshold: float = IDENTIFIED) -> list[dict]:
        """The directions the data determine (``s > threshold``) with their main parameters."""
        names = list(self.free) + [f"gain {c}" for c in (self.channels if self.fit_gains
                                                          else ())]
        out = []
        for s, v in zip(self.singular_values, self.directions.T, strict=False):
            if s <= threshold:
                break
            top = np.argsort(-np.abs(v))[:3]
            out.append({"singular_value": float(s),
                        "loadings": {names[i]: float(v[i]) for i in top}})
        return out

    def identify(self, recording: Any, *, shaft_hz: float | None = None):
        """Wear factor of a later recording of this pump (see ``models.twin.identification``).

        Returns a ``WearEstimate``.
        """
        from .identification import identify

        return identify(self, recording, shaft_hz=shaft_hz)

    def save(self, path) -> Any:
        """Write the twin to one verified zip file (``models.twin.persist``)."""
        from .persist import save_twin

        return save_twin(self, path)

    def generator_config(self, cfg: GenerateConfig | None = None) -> GenerateConfig:
        """A dataset config around this pump (``pipelines.generate --twin``).

        ``cfg`` (default: the shipped config) with ``[pump]`` the calibrated parameters,
        ``units.posterior`` the twin's posterior of its free fields (so every generated unit
        is a draw of this pump as the healthy data leave it), the twin's channels and its
        grades. Operating points, noise, sizes and seed stay ``cfg``'s.
        """
        from simulate.dataset import load_config
        from simulate.dataset.config import build_config

        cfg = cfg if cfg is not None else load_config()
        raw = {k: (dict(v) if isinstance(v, dict) else v) for k, v in cfg.raw.items()}
        raw["pump"] = self.params.to_dict()
        J = len(self.free)
        raw["units"] = dict(raw["units"], posterior={
            "names": list(self.free), "mean": [float(v) for v in self.mean],
            "covariance": [[float(v) for v in row] for row in self.covariance[:J, :J]]})
        raw["channels"] = list(self.channels)
        raw["wear"] = dict(raw["wear"], max_factor=self.max_factor, grades=[
            {"name": g.name, "low": g.low, "high": g.high} for g in self.grades])
        return build_config(raw, source=f"{cfg.source} + twin")

    def summary(self) -> dict:
        """Plain-data summary (JSON-able) of the calibration."""
        return {
            "free": list(self.free), "channels": list(self.channels),
            "chi2": dict(self.chi2), "operating_points": [dict(o) for o in self.operating_points],
            "identified": self.identified(), "singular_values": self.singular_values.tolist(),
            "limit_factor": self.limit_factor,
            "grades": [{"name": g.name, "low": g.low, "high": g.high} for g in self.grades],
            "gains": dict(zip(self.channels, np.exp(self.log_gains).tolist(), strict=True)),
            "info": dict(self.info),
        }


def _check_tolerance(value: float, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not (
            math.isfinite(value) and 0 < value < 0.5):
        raise ValueError(f"{what} must be a relative tolerance in (0, 0.5), got {value!r}")
    return float(value)


def calibrate(recordings: Any, params: PumpParameters | None = None, *,
              tolerance: float = 0.02, free: Sequence[str] | None = None,
              channels: Sequence[str] | None = None, grades: Any = None,
              gains: bool = True, model_error: float = DEFAULT_MODEL_ERROR,
              max_order: int = DEFAULT_MAX_ORDER, courses: Sequence[str] = COURSES,
              shape_tolerance: float | None = DEFAULT_SHAPE_TOLERANCE) -> Twin:
    """Calibrate the 13-DOF model to one pump from its as-commissioned recordings.

    Parameters
    ----------
    recordings : recording, sequence of recordings, or table
        One or more recordings of ONE pump in its as-commissioned state (wear factor 1), at
        one or more operating points: ``features.Recording``, mappings ``{"channels": {name:
        samples [m/s^2]}, "fs": Hz, "shaft_hz": Hz (optional)}``, or the generator's rows
        (a ``DataFrame``: only rows with ``role == "baseline"`` are used when it has a
        ``role`` column; their ``omega`` gives the speed).
    params : PumpParameters, optional
        The prior's centre: the pump as designed (default Table 1).
    tolerance : float
        Build tolerance of the unit parameters, relative [1]: prior SD ``tolerance / sqrt(3)``
        of each ``log|x|`` (the SD of ``x (1 + tolerance U(-1, 1))``).
    free : sequence of str, optional
        The fields to calibrate; default those of ``toleranced_fields`` that the data respond
        to under some allowed course (``sensitivity >= MIN_SENSITIVITY``, the recordings'
        start angles and loads refitted); the others keep ``params``' values.
    channels : sequence of str, optional
        Channels to use (``P<k>_<axis>``); default every measurement channel of the first
        recording. Every recording must have them.
    grades : optional
        Grade names and ranges (``resolve_twin_grades``): default the generator's default.
    gains : bool
        Fit a gain per channel (sensor sensitivity, prior SD ``GAIN_SD``).
    model_error : float
        Relative floor of the whitening [1] (``models.twin.data``).
    max_order : int
        Highest shaft order used (the model's band; the generator simulates up to 196).
    courses : sequence of str
        Pressure courses a recording may follow (``"real"``, ``"theoretical"``).
    shape_tolerance : float or None
        Prior tolerance of the pressure course's timing (``ramp_width``, ``delivery_start``)
        [1]; None: ``tolerance``. The default is wide (``DEFAULT_SHAPE_TOLERANCE``): the
        paper does not print the course (Fig. 4), so its shape is a documented choice, not a
        build tolerance; the data determine both far better than either prior (posterior
        SD 0.3-1 % of a 2 % prior's). The ringing keeps ``tolerance`` (see ``_SHAPE``).

    Returns
    -------
    Twin

    Raises
    ------
    ValueError
        For no usable recordings, missing channels, no synchronous content, bad options.
    """
    t0 = time.perf_counter()
    tolerance = _check_tolerance(tolerance, "tolerance")
    shape_tol = tolerance if shape_tolerance is None else _check_tolerance(
        shape_tolerance, "shape_tolerance")
    if not (isinstance(model_error, int | float) and 0 <= model_error < 1):
        raise ValueError(f"model_error must be in [0, 1), got {model_error!r}")
    courses = tuple(courses)
    bad = [c for c in courses if c not in COURSES] or ([] if courses else ["(none)"])
    if bad:
        raise ValueError(f"courses must be some of {COURSES}, got {bad}")
    nominal = params if params is not None else PumpParameters()
    table = _baseline_rows(recordings)
    sigs = as_signal_list(table)
    if not sigs:
        raise ValueError("calibrate: no recordings given")
    if channels is None:
        channels = measurement_channels(list(sigs[0].channels))
        if not channels:
            raise ValueError(f"{sigs[0].name}: no measurement channels named like P1_x (it has "
                             f"{', '.join(sigs[0].channels)}); map the columns to channels")
    channels = tuple(channels)
    bad_ch = [c for c in channels if c not in measurement_channels([c])]
    if bad_ch:
        raise ValueError(f"channels: {', '.join(bad_ch)} are not measurement channels like P1_x")
    grades_t = resolve_twin_grades(grades)
    with threadpool_limits(1):
        data = [order_data(s, channels, nominal.n, max_order) for s in sigs]
        candidates = toleranced_fields(nominal) if free is None else tuple(free)
        unit = UnitMap(nominal, candidates)
        sd = np.array([(shape_tol if n in _SHAPE else tolerance) / math.sqrt(3)
                       for n in candidates])
        problem = Problem(unit, data, sd, gains, float(model_error), courses)
        # The sensitivity under every course the twin allows: a later recording may follow
        # another course than the commissioning ones (the ringing enters the real one only).
        sens = np.zeros(len(candidates))
        for c in courses:
            problem.init_states(np.zeros(len(candidates) + problem.Cg), (c,) * len(data))
            x0 = problem.pack(np.zeros(len(candidates)), np.zeros(problem.Cg))
            sens = np.maximum(sens, sensitivity(problem, x0))
        if free is None:
            keep = [i for i, s in enumerate(sens) if s >= MIN_SENSITIVITY]
            unit = UnitMap(nominal, tuple(candidates[i] for i in keep))
            sd = sd[keep]
            problem = Problem(unit, data, sd, gains, float(model_error), courses)
        sol = _solve_continued(problem, unit, data, sd, tolerance, gains, float(model_error),
                               courses)
        J = len(unit.names)
        u = unit.u0 + sd * sol.x[:J]
        scale = np.concatenate([sd, np.full(problem.Cg, GAIN_SD)])
        cov = sol.covariance * np.outer(scale, scale)
        log_g = problem.log_gains(sol.x)
        calibrated = unit.params(u)
        first = sol.states[0]
        calibrated = calibrated.replace(omega=data[0].omega, p1=float(first.beta[1]),
                                        dp=float(first.beta[2]) if first.course == "real"
                                        else calibrated.dp)
        from models.limit import sweep_limit

        limit = sweep_limit(calibrated.replace(omega=data[0].omega)).factor
    warnings = [f"channel {c}: chi2/dof {x / d:.3g} at the calibration; the model does not "
                "reproduce this channel within its noise and model-error floor"
                for c, x, d in zip(channels, sol.chi2, sol.dof, strict=True)
                if x / d > CALIBRATION_CHI2_WARNING]
    ops = []
    for d, s, chi in zip(data, sol.states, sol.chi2_recording, strict=True):
        ops.append({"name": d.name, "shaft_hz": d.shaft_hz, "shaft_source": d.shaft_source,
                    "omega": d.omega, "p1": float(s.beta[1]),
                    "dp": float(s.beta[2]) if s.course == "real" else None,
                    "course": s.course, "start_angle": s.phi, "chi2": float(chi),
                    "orders": int(d.orders[-1])})
    return Twin(
        params=calibrated, nominal=nominal, free=unit.names, mean=u, prior_sd=sd,
        log_gains=log_g, fit_gains=bool(gains), covariance=cov, channels=channels,
        max_order=int(max_order), courses=courses, model_error=float(model_error),
        tolerance=tolerance, grades=grades_t, limit_factor=limit,
        chi2={c: float(x / d) for c, x, d in zip(channels, sol.chi2, sol.dof, strict=True)},
        operating_points=tuple(ops), singular_values=sol.singular_values,
        directions=sol.directions,
        sensitivity={n: float(s) for n, s in zip(candidates, sens, strict=True)},
        info={"seconds": time.perf_counter() - t0, "iterations": sol.iterations,
              "cost": sol.cost, "recordings": len(data), "shape_tolerance": shape_tol,
              "warnings": warnings})


#: The fields ``shape_tolerance`` applies to: the timing of the pressure course, which both
#: courses share. The ringing (``ring_decay``, ``ring_period``) enters the real course only,
#: so a calibration on theoretical-course recordings cannot determine it; it keeps the
#: build tolerance, within which the identification's first-order propagation of the
#: twin's uncertainty holds (a 25 % prior on the ringing period turns the high orders'
#: phases by radians: measured, every real-course recording of a twin calibrated on a
#: theoretical-course one then came out inconsistent).
_SHAPE = ("ramp_width", "delivery_start")


def _solve_continued(problem: Problem, unit: UnitMap, data, sd: np.ndarray, tolerance: float,
                     gains: bool, model_error: float, courses: tuple[str, ...]):
    """``solve``, by continuation when some priors are wider than the build tolerance.

    The pressure-course shape moves the high piston orders' phases by many radians over a
    wide prior, so a fit started there can settle in a wrong basin; the shape is, on the
    other hand, the best determined part of the model (its posterior SD is 0.3-5 % of the
    tolerance's). So the fit is first made with every prior SD at most the tolerance's,
    which follows the shape out of the prior as far as the data pull it, and then with
    the given priors from that point.
    """
    tight = np.minimum(sd, tolerance / math.sqrt(3))
    if np.allclose(tight, sd):
        return solve(problem)
    first = Problem(unit, data, tight, gains, model_error, courses)
    sol0 = solve(first)
    x_unit = sol0.x[:first.J + first.Cg].copy()
    x_unit[:first.J] *= tight / sd
    return solve(problem, start=(x_unit, sol0.states))


def _baseline_rows(recordings: Any) -> Any:
    try:
        import pandas as pd
    except ImportError:  # pragma: no cover
        return recordings
    if isinstance(recordings, pd.DataFrame) and "role" in recordings.columns:
        base = recordings[recordings["role"].astype(str) == "baseline"]
        if base.empty:
            raise ValueError("calibrate: the table has no rows with role == 'baseline' (the "
                             "as-commissioned recordings; generate with baseline_recordings "
                             ">= 1)")
        return base
    return recordings
