"""Save and load a ``Twin`` as one verified zip file: JSON and NumPy arrays, never pickle.

Layout (``models.persist`` conventions)::

    metadata.json   format "pumpwear-twin", schema_version, sha256 of each payload, versions
    twin.json       parameters, free fields, channels, grades, chi-square, operating points, ...
    arrays.npz      mean, prior_sd, log_gains, covariance, singular_values, directions (float64)

``load_twin`` verifies the format, the schema version (a newer file is refused), every
payload's sha256 (a modified or truncated file is refused), reads the arrays with
``allow_pickle=False`` and checks their shapes against the JSON, raising ``ValueError``
naming the file.
"""

from __future__ import annotations

import io
import json
import math
from pathlib import Path

import numpy as np

from simulate.dataset.config import Grade
from simulate.parameters import PumpParameters

from .._archive import open_archive, package_versions, read_verified, sha256s, write_archive
from .reference import Reference

#: Version of the twin file layout written by ``save_twin``.
TWIN_SCHEMA_VERSION = 2
_FORMAT = "pumpwear-twin"
_ARRAYS = ("mean", "prior_sd", "log_gains", "covariance", "singular_values", "directions")
_PACKAGES = ("pumpwear", "numpy", "scipy")


def _jsonable(obj):
    from models.persist import jsonable

    return jsonable(obj)


def _unjson(obj):
    """Undo ``jsonable``'s strings for non-finite floats."""
    if isinstance(obj, dict):
        return {k: _unjson(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_unjson(v) for v in obj]
    if obj in ("inf", "-inf", "nan"):
        return float(obj)
    return obj


def save_twin(twin, path: str | Path) -> Path:
    """Write ``twin`` to ``path`` (one zip, written under a temporary name and renamed)."""
    path = Path(path)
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
    text = json.dumps(_jsonable(body), indent=1, allow_nan=False).encode()
    buf = io.BytesIO()
    arrays = {name: np.asarray(getattr(twin, name), dtype=float) for name in _ARRAYS}
    for i, r in enumerate(twin.references):
        arrays[f"ref{i}_orders"] = np.asarray(r.orders, dtype=float)
        arrays[f"ref{i}_y_re"] = np.asarray(r.y.real, dtype=float)
        arrays[f"ref{i}_y_im"] = np.asarray(r.y.imag, dtype=float)
        arrays[f"ref{i}_sd"] = np.asarray(r.sd, dtype=float)
    np.savez(buf, **arrays)
    files = {"twin.json": text, "arrays.npz": buf.getvalue()}
    meta = {
        "format": _FORMAT,
        "schema_version": TWIN_SCHEMA_VERSION,
        "versions": package_versions(_PACKAGES),
        "sha256": sha256s(files),
    }
    return write_archive(path, files, meta)


def _reference(r: dict, i: int, npz, path) -> Reference:
    """Reference ``i`` from its scalars and arrays (shapes checked)."""
    orders = np.array(npz[f"ref{i}_orders"], dtype=float)
    y = np.array(npz[f"ref{i}_y_re"], dtype=float) + 1j * np.array(npz[f"ref{i}_y_im"], dtype=float)
    sd = np.array(npz[f"ref{i}_sd"], dtype=float)
    if y.ndim != 2 or sd.shape != y.shape or orders.shape != (y.shape[1],):
        raise ValueError(f"{path}: reference {i} arrays have inconsistent shapes")
    if not (np.all(np.isfinite(y)) and np.all(np.isfinite(sd)) and np.all(sd >= 0)):
        raise ValueError(f"{path}: reference {i} holds non-finite or negative values")
    if not np.all(orders == np.round(orders)) or np.any(orders <= 0):
        raise ValueError(f"{path}: reference {i} orders must be positive integers")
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
        sha = meta["sha256"]
        body = _unjson(json.loads(read_verified(zf, "twin.json", path, sha)))
        raw = read_verified(zf, "arrays.npz", path, sha)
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
    except (KeyError, TypeError, ValueError) as exc:
        raise ValueError(f"{path}: twin.json or arrays.npz is malformed ({exc})") from None
    J, C = len(twin.free), len(twin.channels)
    G = C if twin.fit_gains else 0
    shapes = {"mean": (J,), "prior_sd": (J,), "log_gains": (C,), "covariance": (J + G, J + G)}
    for name, shape in shapes.items():
        if getattr(twin, name).shape != shape:
            raise ValueError(
                f"{path}: {name} has shape {getattr(twin, name).shape}, expected "
                f"{shape} for {J} free parameters and {C} channels"
            )
    if not all(math.isfinite(float(v)) for v in twin.mean):
        raise ValueError(f"{path}: non-finite calibrated parameters")
    return twin
