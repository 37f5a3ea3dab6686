"""The ``Twin``: the 13-DOF model calibrated to one pump (``models.twin.calibrate``), its grades.

See ``models.twin.problem`` for the estimation problem and ``docs/twin.md`` for its use.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from simulate.dataset.config import GenerateConfig
from simulate.dataset.grades import Grade, resolve_grades, validate_grades
from simulate.parameters import PumpParameters
from simulate.pressure import COURSES as PAPER_COURSES

from .forward import Forward, UnitMap
from .reference import Reference, ReferenceModel, reference_model

#: Singular value of the prior-scaled whitened Jacobian above which a direction counts as
#: determined by the data [1] (posterior SD below ~ 1 / s prior SDs).
IDENTIFIED = 1.0
#: The pressure courses a twin reads recordings with: the paper's (``simulate.pressure.
#: COURSES``), the real one first (the order they are tried and stored in).
COURSES: tuple[str, ...] = tuple(sorted(PAPER_COURSES, key=lambda c: c != "real"))

#: Forward models a twin keeps (one per order set of the recordings it read last).
MAX_FORWARDS = 4


@dataclass(eq=False)
class ModelCache:
    """What a ``Twin`` builds from its fields on demand and keeps: forward models per order
    set (``Twin.forward``) and each commissioning reference's model (``Twin.reference_for``)."""

    forwards: dict[tuple[int, ...], Forward] = field(default_factory=dict)
    references: dict[int, ReferenceModel] = field(default_factory=dict)


@functools.lru_cache(maxsize=4)
def _config_grades(cfg_toml: str) -> tuple[tuple[Grade, ...], float | None]:
    import tomllib

    from simulate.dataset.config import build_config
    from simulate.limit import limit_factor

    cfg = build_config(tomllib.loads(cfg_toml), source="config")
    lim = limit_factor(cfg.pump, tol=cfg.wear.limit_tol, element=cfg.wear.element)
    return resolve_grades(cfg, lim.factor), lim.factor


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
    return validate_grades(grades)  # the generator's rule (simulate.dataset.grades)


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
        The limit trajectory of the twin's own parameters (``simulate.limit.limit_factor``).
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
    references : tuple of Reference
        The commissioning recordings' coefficients and fitted states: what later recordings
        are read against (``models.twin.reference``).
    gyroscopic_sign : int
        The rotation's handedness the calibration found (``simulate.assemble``).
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
    references: tuple[Reference, ...] = ()
    gyroscopic_sign: int = 1
    #: The models built from the fields above on demand (``forward``, ``reference_for``):
    #: derived, not state; a new twin starts with none.
    models: ModelCache = field(default_factory=ModelCache, init=False, repr=False)

    @property
    def max_factor(self) -> float:
        """Largest wear factor considered: the top of the last grade [1]."""
        return float(self.grades[-1].high)

    @property
    def unit(self) -> UnitMap:
        return UnitMap(self.nominal, self.free)

    def forward(self, orders: np.ndarray) -> Forward:
        """The twin's forward model at these piston orders (the last few kept)."""
        key = tuple(int(k) for k in orders)
        cache = self.models.forwards
        if key not in cache:
            if len(cache) >= MAX_FORWARDS:
                cache.pop(next(iter(cache)))
            cache[key] = Forward(
                self.unit,
                self.mean,
                self.channels,
                np.asarray(key),
                self.courses,
                self.gyroscopic_sign,
            )
        return cache[key]

    def reference_for(self, shaft_hz: float) -> ReferenceModel:
        """The commissioning reference nearest in speed to ``shaft_hz`` [Hz], with its model."""
        if not self.references:
            raise ValueError("this twin holds no commissioning reference (calibrate it again)")
        i = int(np.argmin([abs(math.log(shaft_hz / r.shaft_hz)) for r in self.references]))
        cache = self.models.references
        if i not in cache:
            cache[i] = reference_model(self, self.references[i])
        return cache[i]

    def scale_tril(self) -> np.ndarray:
        """Cholesky factor of ``covariance`` (eigenvalue-floored for a PSD round-off)."""
        w, V = np.linalg.eigh(0.5 * (self.covariance + self.covariance.T))
        return V * np.sqrt(np.maximum(w, 0.0))[None, :]

    def identified(self, threshold: float = IDENTIFIED) -> list[dict]:
        """The directions the data determine (``s > threshold``) with their main parameters."""
        names = list(self.free) + [f"gain {c}" for c in (self.channels if self.fit_gains else ())]
        out = []
        for s, v in zip(self.singular_values, self.directions.T, strict=False):
            if s <= threshold:
                break
            top = np.argsort(-np.abs(v))[:3]
            out.append(
                {"singular_value": float(s), "loadings": {names[i]: float(v[i]) for i in top}}
            )
        return out

    def identify(
        self,
        recording: Any,
        *,
        shaft_hz: float | None = None,
        elements: bool = True,
        relative: bool = True,
    ):
        """What changed since commissioning, and the swash plate's wear factor, of a later
        recording of this pump (``models.twin.identification``). Returns a ``WearEstimate``."""
        from .identification import identify

        return identify(self, recording, shaft_hz=shaft_hz, elements=elements, relative=relative)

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
        raw["units"] = dict(
            raw["units"],
            posterior={
                "names": list(self.free),
                "mean": [float(v) for v in self.mean],
                "covariance": [[float(v) for v in row] for row in self.covariance[:J, :J]],
            },
        )
        raw["channels"] = list(self.channels)
        raw["wear"] = dict(
            raw["wear"],
            max_factor=self.max_factor,
            grades=[{"name": g.name, "low": g.low, "high": g.high} for g in self.grades],
        )
        return build_config(raw, source=f"{cfg.source} + twin")

    def summary(self) -> dict:
        """Plain-data summary (JSON-able) of the calibration."""
        return {
            "free": list(self.free),
            "channels": list(self.channels),
            "chi2": dict(self.chi2),
            "operating_points": [dict(o) for o in self.operating_points],
            "identified": self.identified(),
            "singular_values": self.singular_values.tolist(),
            "limit_factor": self.limit_factor,
            "grades": [{"name": g.name, "low": g.low, "high": g.high} for g in self.grades],
            "gains": dict(zip(self.channels, np.exp(self.log_gains).tolist(), strict=True)),
            "info": dict(self.info),
        }
