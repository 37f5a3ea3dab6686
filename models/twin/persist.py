"""Save and load a ``Twin`` as one verified zip file: JSON and NumPy arrays, never pickle.

Layout (``models.persist`` conventions)::

    metadata.json   format "pumpwear-twin", schema_version, sha256 of each payload, versions
    twin.json       parameters, free fields, channels, grades, chi-square, operating points, ...
    arrays.npz      mean, prior_sd, log_gains, covariance, singular_values, directions (float64)

``load_twin`` verifies the format, the schema version (a newer file is refused), every
payload's sha256 (a modified or truncated file is refused), parses ``twin.json`` within
size and depth limits, reads the arrays with ``allow_pickle=False`` (the ``.npz``'s
members capped), and validates every field (``check_twin``), raising ``ValueError``
naming the file. A sha256 table is easy to recompute: the content itself must be what
``calibrate`` can write, and ``save_twin`` applies the same ``check_twin`` before
writing.
"""

from __future__ import annotations

import io
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from simulate.dataset.grades import Grade
from simulate.parameters import PumpParameters
from simulate.support import jsonable, load_json, unjsonable

from .._archive import (
    check_zip_bytes,
    open_archive,
    package_versions,
    read_verified,
    sha256s,
    write_archive,
)
from .data import measurement_channels
from .reference import Reference

#: Version of the twin file layout written by ``save_twin``.
TWIN_SCHEMA_VERSION = 2
_FORMAT = "pumpwear-twin"
_ARRAYS = ("mean", "prior_sd", "log_gains", "covariance", "singular_values", "directions")
_PACKAGES = ("pumpwear", "numpy", "scipy")


#: Round-off allowed in the covariance's symmetry and positive semi-definiteness, in
#: prior variances (``check_twin``; calibrations give 1e-16 and eigenvalues >= 2e-9) [1].
_COVARIANCE_RTOL = 1e-8
#: ... and above the prior: the pseudo-inverse of the Laplace Hessian exceeds it by up to
#: 6e-5 prior variances in the directions the data barely determine (measured) [1].
_PRIOR_EXCESS = 1e-3
#: Largest ``max_order`` of a twin (the generator simulates up to 196) [1].
_MAX_ORDER = 100_000


def check_twin(twin, where: str) -> None:
    """``ValueError`` naming ``where`` and the field unless ``twin`` is one ``calibrate`` writes.

    The one validator of a twin's content, applied by ``save_twin`` before writing and by
    ``load_twin`` after reading: the rules of the code that makes each field.

    * ``free``: distinct fields of ``PumpParameters``; ``params`` has at each the value
      ``exp(mean)`` (with the sign of ``nominal``'s) and the piston count of ``nominal``.
    * ``mean``, ``prior_sd``, ``log_gains``: finite, of shapes (J,), (J,), (C,);
      ``0 < prior_sd <= 0.5 / sqrt(3)`` (``tolerance < 0.5``); no gains fitted: zeros.
    * ``covariance`` (J + G): finite, symmetric, positive semi-definite and at most the
      prior (the Laplace posterior of a Gaussian prior and data: ``D^-1 C D^-1 <= I``
      with ``D`` the prior SDs, gains ``GAIN_SD``), to ``_COVARIANCE_RTOL`` and
      ``_PRIOR_EXCESS``.
    * ``singular_values`` non-negative, finite, descending; ``directions`` finite,
      (J + G, q).
    * ``channels``: distinct measurement channels; ``chi2``: finite >= 0 for exactly
      them; ``courses``: distinct, some of ``COURSES``; ``max_order`` an integer in
      [1, 100000]; ``model_error`` in [0, 1); ``tolerance`` in (0, 0.5).
    * ``grades``: ``resolve_twin_grades``' rules (non-empty, distinct names, contiguous,
      increasing from >= 1); ``limit_factor``: None or finite > 1.
    * ``operating_points``: at least one, each with a name, a finite positive shaft
      speed and ``omega``, a finite ``p1``, ``dp`` finite or None, a course of
      ``courses``, a finite start angle and ``chi2 >= 0``; ``sensitivity``: finite >= 0.
    * ``gyroscopic_sign`` 1 or -1; ``references``: at least one, each of the twin's
      channels at increasing piston orders (multiples of ``n``), finite coefficients,
      noise SDs >= 0, a course of ``courses``, a positive speed, ``p1``, ``dp`` >= 0.
    """

    def bad(field: str, why: str) -> ValueError:
        return ValueError(f"{where}: {field} {why}")

    _, C, G = _check_layout(twin, bad)
    _check_posterior(twin, bad, G)
    _check_params(twin, bad)
    _check_settings(twin, bad)
    _check_operating_points(twin, bad)
    _check_references(twin, bad, C)


def _finite(x: Any) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)


def _check_layout(twin, bad) -> tuple[int, int, int]:
    """``free``, ``channels``, ``fit_gains`` and the arrays' shapes; returns ``J, C, G``."""
    names = set(PumpParameters().to_dict())
    free = list(twin.free)
    if len(set(free)) != len(free) or not all(isinstance(n, str) and n in names for n in free):
        raise bad("free", f"{free!r} are not distinct PumpParameters fields")
    channels = list(twin.channels)
    if (
        not channels
        or len(set(channels)) != len(channels)
        or measurement_channels(channels) != channels
    ):
        raise bad("channels", f"{channels!r} are not distinct measurement channels like P1_x")
    if not isinstance(twin.fit_gains, bool):
        raise bad("fit_gains", f"must be true or false, got {twin.fit_gains!r}")
    J, C = len(free), len(channels)
    G = C if twin.fit_gains else 0
    shapes = {
        "mean": (J,),
        "prior_sd": (J,),
        "log_gains": (C,),
        "covariance": (J + G, J + G),
    }
    for name, shape in shapes.items():
        value = getattr(twin, name)
        if value.shape != shape:
            raise bad(
                name,
                f"has shape {value.shape}, expected {shape} for {J} free "
                f"parameters and {C} channels",
            )
        if not np.all(np.isfinite(value)):
            raise bad(name, "holds non-finite values")
    return J, C, G


def _check_posterior(twin, bad, G: int) -> None:
    """``prior_sd``, ``log_gains``, ``covariance``, ``singular_values``, ``directions``."""
    from .problem import GAIN_SD

    J = len(twin.free)
    sd = twin.prior_sd
    if not np.all((sd > 0) & (sd <= 0.5 / math.sqrt(3))):
        raise bad("prior_sd", "must lie in (0, 0.5 / sqrt(3)] (a tolerance below 0.5)")
    if not twin.fit_gains and np.any(twin.log_gains != 0):
        raise bad("log_gains", "must be zeros when no gains were fitted")
    scale = np.concatenate([sd, np.full(G, GAIN_SD)])
    R = twin.covariance / np.outer(scale, scale)  # the posterior in prior SDs
    if R.size and np.max(np.abs(R - R.T)) > _COVARIANCE_RTOL * max(1.0, np.max(np.abs(R))):
        raise bad("covariance", "is not symmetric")
    w = np.linalg.eigvalsh(0.5 * (R + R.T)) if R.size else np.zeros(0)
    if w.size and w[0] < -_COVARIANCE_RTOL:
        raise bad("covariance", f"is not positive semi-definite (eigenvalue {w[0]:.3g})")
    if w.size and w[-1] > 1 + _PRIOR_EXCESS:
        raise bad(
            "covariance",
            f"is wider than the prior (eigenvalue {w[-1]:.3g} prior variances; a posterior "
            "of the calibration is at most 1)",
        )
    s = twin.singular_values
    if s.ndim != 1 or not np.all(np.isfinite(s)) or np.any(s < 0) or np.any(np.diff(s) > 0):
        raise bad("singular_values", "must be finite, non-negative and descending")
    if twin.directions.shape != (J + G, s.size) or not np.all(np.isfinite(twin.directions)):
        raise bad("directions", f"must be finite of shape {(J + G, s.size)}")


def _check_params(twin, bad) -> None:
    """``params``: the nominal piston count, ``exp(mean)`` at the free fields."""
    nominal, params = twin.nominal.to_dict(), twin.params.to_dict()
    if params["n"] != nominal["n"]:
        raise bad("params", f"have {params['n']} pistons, the nominal pump {nominal['n']}")
    for name, m in zip(twin.free, twin.mean, strict=True):
        v, base = params[name], nominal[name] or 1.0
        if v == 0 or (v > 0) != (base > 0) or abs(math.log(abs(v)) - m) > 1e-9:
            raise bad("params", f"{name} = {v!r} is not exp(mean) = {math.exp(m)!r}")


def _check_settings(twin, bad) -> None:
    """``courses``, ``max_order``, ``model_error``, ``tolerance``, ``grades``,
    ``limit_factor``, ``chi2``, ``sensitivity``."""
    from .twin import COURSES, resolve_twin_grades

    courses = list(twin.courses)
    if not courses or len(set(courses)) != len(courses) or not set(courses) <= set(COURSES):
        raise bad("courses", f"{courses!r} must be distinct, some of {COURSES}")
    mo = twin.max_order
    if isinstance(mo, bool) or not isinstance(mo, int) or not 1 <= mo <= _MAX_ORDER:
        raise bad("max_order", f"must be an integer in [1, {_MAX_ORDER}], got {mo!r}")
    if not (_finite(twin.model_error) and 0 <= twin.model_error < 1):
        raise bad("model_error", f"must be in [0, 1), got {twin.model_error!r}")
    if not (_finite(twin.tolerance) and 0 < twin.tolerance < 0.5):
        raise bad("tolerance", f"must be in (0, 0.5), got {twin.tolerance!r}")
    try:
        resolve_twin_grades(twin.grades)
    except (ValueError, TypeError) as exc:
        raise bad("grades", f"are invalid: {exc}") from None
    lim = twin.limit_factor
    if lim is not None and not (_finite(lim) and lim > 1):
        raise bad("limit_factor", f"must be a finite factor above 1 or null, got {lim!r}")
    chi2 = twin.chi2
    if set(chi2) != set(twin.channels) or not all(_finite(v) and v >= 0 for v in chi2.values()):
        raise bad("chi2", "must give a finite chi2/dof >= 0 for each channel")
    if not all(_finite(v) and v >= 0 for v in twin.sensitivity.values()):
        raise bad("sensitivity", "must be finite and >= 0")


def _check_operating_points(twin, bad) -> None:
    """``operating_points``, ``info``, ``gyroscopic_sign``; ``references`` not empty."""
    courses = list(twin.courses)
    ops = twin.operating_points
    if not ops:
        raise bad("operating_points", "are empty (a twin is calibrated on a recording)")
    for i, op in enumerate(ops):
        ok = (
            isinstance(op, dict)
            and isinstance(op.get("name"), str)
            and all(_finite(op.get(k)) for k in ("shaft_hz", "omega", "p1", "start_angle"))
            and op["shaft_hz"] > 0
            and op["omega"] > 0
            and (op.get("dp") is None or _finite(op["dp"]))
            and op.get("course") in courses
            and _finite(op.get("chi2"))
            and op["chi2"] >= 0
        )
        if not ok:
            raise bad(f"operating_points[{i}]", "is not a calibration recording's summary")
    if not isinstance(twin.info, dict):
        raise bad("info", "must be a mapping")
    if twin.gyroscopic_sign not in (1, -1) or isinstance(twin.gyroscopic_sign, bool):
        raise bad("gyroscopic_sign", f"must be 1 or -1, got {twin.gyroscopic_sign!r}")
    if not twin.references:
        raise bad("references", "are empty (a twin keeps its commissioning recordings)")


def _check_references(twin, bad, C: int) -> None:
    """``references``: the commissioning recordings' coefficients and fitted states."""
    n, courses = twin.params.n, list(twin.courses)
    for i, r in enumerate(twin.references):
        y, sdr, k = np.asarray(r.y), np.asarray(r.sd), np.asarray(r.orders)
        ok = (
            y.ndim == 2
            and y.shape[0] == C
            and sdr.shape == y.shape
            and k.shape == (y.shape[1],)
            and k.size >= 2
            and np.all(np.isfinite(y))
            and np.all(np.isfinite(sdr))
            and np.all(sdr >= 0)
            and np.all(k > 0)
            and np.all(k % n == 0)
            and np.all(np.diff(k) > 0)
            and r.course in courses
            and _finite(r.shaft_hz)
            and r.shaft_hz > 0
            and all(_finite(v) and v >= 0 for v in (r.p1, r.dp))
            and _finite(r.start_angle)
        )
        if not ok:
            raise bad(
                f"references[{i}]",
                f"is not a commissioning recording of {C} channels at piston orders "
                f"(multiples of {n}), with finite coefficients and noise >= 0",
            )


def save_twin(twin, path: str | Path) -> Path:
    """Write ``twin`` to ``path`` (one zip, written under a temporary name and renamed).

    ``check_twin`` first: a twin that loading would refuse is never written.
    """
    path = Path(path)
    check_twin(twin, f"{path} (twin to write)")
    body = {
        "params": twin.params.to_dict(),
        "nominal": twin.nominal.to_dict(),
        "free": list(twin.free),
        "fit_gains": twin.fit_gains,
        "channels": list(twin.channels),
        "max_order": twin.max_order,
        "courses": list(twin.courses),
        "model_error": twin.model_error,
        "tolerance": twin.tolerance,
        "grades": [{"name": g.name, "low": g.low, "high": g.high} for g in twin.grades],
        "limit_factor": twin.limit_factor,
        "chi2": twin.chi2,
        "operating_points": list(twin.operating_points),
        "sensitivity": twin.sensitivity,
        "info": twin.info,
        "gyroscopic_sign": twin.gyroscopic_sign,
        "references": [r.to_dict() for r in twin.references],
    }
    text = json.dumps(jsonable(body), indent=1, allow_nan=False).encode()
    buf = io.BytesIO()
    arrays = {name: np.asarray(getattr(twin, name), dtype=float) for name in _ARRAYS}
    for i, r in enumerate(twin.references):
        arrays[f"ref{i}_orders"] = np.asarray(r.orders, dtype=float)
        arrays[f"ref{i}_y_re"] = np.asarray(r.y.real, dtype=float)
        arrays[f"ref{i}_y_im"] = np.asarray(r.y.imag, dtype=float)
        arrays[f"ref{i}_sd"] = np.asarray(r.sd, dtype=float)
    # mypy matches **arrays against the stub's keyword `allow_pickle: bool` too
    np.savez(buf, **arrays)  # type: ignore[arg-type]
    files = {"twin.json": text, "arrays.npz": buf.getvalue()}
    meta = {
        "format": _FORMAT,
        "schema_version": TWIN_SCHEMA_VERSION,
        "versions": package_versions(_PACKAGES),
        "sha256": sha256s(files),
    }
    return write_archive(path, files, meta)


def _reference(r: dict, i: int, npz, path) -> Reference:
    """Reference ``i`` from its scalars and arrays (``check_twin`` validates them)."""
    orders = np.array(npz[f"ref{i}_orders"], dtype=float)
    y = np.array(npz[f"ref{i}_y_re"], dtype=float) + 1j * np.array(npz[f"ref{i}_y_im"], dtype=float)
    sd = np.array(npz[f"ref{i}_sd"], dtype=float)
    if not np.all(orders == np.round(orders)):
        raise ValueError(f"{path}: reference {i} orders must be integers")
    return Reference(
        name=str(r["name"]),
        shaft_hz=float(r["shaft_hz"]),
        course=str(r["course"]),
        start_angle=float(r["start_angle"]),
        p1=float(r["p1"]),
        dp=float(r["dp"]),
        orders=orders.astype(int),
        y=y,
        sd=sd,
    )


def load_twin(path: str | Path):
    """Load and verify a twin written by ``save_twin`` (``ValueError`` naming the file)."""
    from .twin import Twin

    path, zf, meta = open_archive(
        path,
        "twin",
        _FORMAT,
        TWIN_SCHEMA_VERSION,
        "; a model file? load it with models.load_bundle",
    )
    with zf:
        if meta["schema_version"] < TWIN_SCHEMA_VERSION:
            raise ValueError(
                f"{path}: a twin of schema {meta['schema_version']} has no commissioning "
                f"references to read the change since commissioning against (schema "
                f"{TWIN_SCHEMA_VERSION}): calibrate it again with pipelines.calibrate"
            )
        sha = meta["sha256"]
        body = unjsonable(
            load_json(read_verified(zf, "twin.json", path, sha), f"{path}: twin.json")
        )
        raw = read_verified(zf, "arrays.npz", path, sha)
    if not isinstance(body, dict):
        raise ValueError(f"{path}: twin.json is not a JSON object")
    check_zip_bytes(raw, f"{path}: arrays.npz")  # an .npz is a zip: its members capped
    try:
        with np.load(io.BytesIO(raw), allow_pickle=False) as npz:
            arrays = {name: np.array(npz[name], dtype=float) for name in _ARRAYS}
            references = tuple(
                _reference(r, i, npz, path) for i, r in enumerate(body["references"])
            )
        twin = Twin(
            params=PumpParameters.from_dict(body["params"], source=f"{path}: params"),
            nominal=PumpParameters.from_dict(body["nominal"], source=f"{path}: nominal"),
            free=tuple(body["free"]),
            fit_gains=bool(body["fit_gains"]),
            channels=tuple(body["channels"]),
            max_order=int(body["max_order"]),
            courses=tuple(body["courses"]),
            model_error=float(body["model_error"]),
            tolerance=float(body["tolerance"]),
            grades=tuple(
                Grade(str(g["name"]), float(g["low"]), float(g["high"])) for g in body["grades"]
            ),
            limit_factor=None if body["limit_factor"] is None else float(body["limit_factor"]),
            chi2={str(k): float(v) for k, v in body["chi2"].items()},
            operating_points=tuple(body["operating_points"]),
            sensitivity={str(k): float(v) for k, v in body["sensitivity"].items()},
            info=dict(body["info"]),
            references=references,
            gyroscopic_sign=int(body["gyroscopic_sign"]),
            **arrays,
        )
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise ValueError(f"{path}: twin.json or arrays.npz is malformed ({exc})") from None
    check_twin(twin, str(path))
    return twin
