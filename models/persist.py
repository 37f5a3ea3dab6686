"""Save and load fitted models as one verified zip file: skops or safetensors, never pickle.

Layout of the file written by ``save`` (a zip archive)::

    metadata.json          schema version, sha256 of every payload file, package
                           versions, feature names, labels, channels, your metadata
    model.skops            a scikit-learn estimator (skops.io), or for the CNN:
    weights.safetensors    its tensors (network weights, channel normalisation) and
    architecture.json      its class, hyperparameters and learned non-tensor attributes
    ood.skops              the out-of-distribution detector, when given

A file may instead hold several feature variants of one model (``save`` given a
mapping such as ``{"plain": ..., "scale_free": ..., "baseline": ...}``): then each
variant's files lie under ``variants/<name>/``.

Loading never runs pickle. skops files are checked with
``skops.io.get_untrusted_types`` and accepted only when every type it reports is a
class (or a NumPy ufunc) defined in one of the allowed packages ``sklearn``,
``numpy``, ``scipy``, ``features`` or ``models``. The names are judged as strings
first (dotted identifiers, no ``__main__`` or other dunder part) and then looked up
only among the modules already imported: a name in a file never imports a module.
Torch models are rebuilt from their JSON architecture and safetensors weights, and
only the classes in ``TORCH_CLASSES`` can be named. ``load`` verifies each payload file's sha256 and
the schema version (``simulate.schema.MODEL_SCHEMA_VERSION``): a tampered,
truncated or newer file raises ``ValueError`` naming the file.
"""

from __future__ import annotations

import json
import re
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from sklearn.base import is_classifier, is_regressor
from sklearn.exceptions import NotFittedError
from sklearn.utils.validation import check_is_fitted

from simulate.schema import FEATURE_SEP, MODEL_SCHEMA_VERSION, is_channel_name
from simulate.support import jsonable

from ._allowlist import ALLOWED_PACKAGES as ALLOWED_PACKAGES  # public here
from ._archive import open_archive, package_versions, sha256s, write_archive
from ._payload import TORCH_CLASSES as TORCH_CLASSES  # public here
from ._payload import (
    _built,
    check_components,
    class_path,
    load_component,
)

#: Keys of ``metadata.json`` that ``save`` writes itself (your metadata may not use them).
RESERVED_KEYS: tuple[str, ...] = (
    "format",
    "schema_version",
    "sha256",
    "versions",
    "components",
    "layout",
)
_FORMAT = "pumpwear-model"
_NAME_RE = re.compile(r"^[A-Za-z0-9_.-]+$")
_PACKAGES = (
    "pumpwear",
    "numpy",
    "scipy",
    "scikit-learn",
    "pandas",
    "torch",
    "skops",
    "safetensors",
)


@dataclass(frozen=True)
class ModelBundle:
    """Everything a model file holds, as returned by ``load_bundle``.

    Attributes
    ----------
    model : estimator or mapping of str to estimator
        The fitted model, or the feature variants of one model by name (a read-only
        mapping; each variant is built from its checked payload when first used).
    ood : OODDetector, mapping, or None
        Out-of-distribution detector(s), keyed like ``model``.
    metadata : dict
        ``metadata.json``: your metadata plus ``schema_version``, ``versions``,
        ``sha256`` and ``components`` (per estimator: ``class``, ``kind``
        ("classifier"/"regressor"), ``feature_names``, ``labels``, ``channels``).
    path : Path
    """

    model: Any
    ood: Any
    metadata: dict
    path: Path
    variants: tuple[str, ...] = field(default=())

    def get(self, variant: str | None = None) -> tuple[Any, Any, dict]:
        """``(estimator, ood, component info)`` of one variant (None: the single model)."""
        comps = self.metadata["components"]
        if not self.variants:
            if variant not in (None, "model"):
                raise ValueError(f"{self.path}: holds a single model, not variant {variant!r}")
            return self.model, self.ood, comps["model"]
        if variant is None or variant not in self.variants:
            raise ValueError(
                f"{self.path}: variant must be one of {', '.join(self.variants)}, got {variant!r}"
            )
        ood = self.ood.get(variant) if isinstance(self.ood, Mapping) else None
        return self.model[variant], ood, comps[variant]


# ---------------------------------------------------------------- helpers --
def _is_torch_model(model: Any) -> bool:
    return class_path(model) in TORCH_CLASSES


def _describe(model: Any) -> dict:
    """Class, kind, feature names, labels and channels of a fitted estimator (where it has them)."""
    info: dict[str, Any] = {"class": class_path(model)}
    info["kind"] = (
        "classifier" if is_classifier(model) else "regressor" if is_regressor(model) else "other"
    )
    names = None
    if hasattr(model, "steps") and len(model.steps) > 1:
        try:  # the features the first step computes (the later ones only rescale them)
            first = getattr(model[0], "extractor_", model[0])  # PhysicsProjection holds one
            names = [str(v) for v in first.get_feature_names_out()]
        except Exception:  # a step without feature names: leave them out
            names = None
    if names is None and hasattr(model, "feature_names_in_"):
        names = [str(v) for v in model.feature_names_in_]
    info["feature_names"] = names
    if hasattr(model, "feature_names_in_"):
        info["input_features"] = [str(v) for v in model.feature_names_in_]
    classes = getattr(model, "classes_", None)
    info["labels"] = jsonable(np.asarray(classes)) if classes is not None else None
    chans = getattr(model, "channels_", None)
    if chans is None and hasattr(model, "steps"):
        chans = getattr(model.steps[0][1], "channels_", None)
    if chans is None and names:
        seen = [n.split(FEATURE_SEP)[0] for n in names if FEATURE_SEP in n]
        chans = list(dict.fromkeys(c for c in seen if is_channel_name(c))) or None
    info["channels"] = [str(c) for c in chans] if chans is not None else None
    return info


def _check_fitted(model: Any, what: str) -> None:
    try:
        check_is_fitted(model)
    except NotFittedError:
        raise ValueError(
            f"{what} ({type(model).__name__}) is not fitted; fit it before saving"
        ) from None
    except TypeError:
        raise ValueError(
            f"{what} ({type(model).__name__}) is not a scikit-learn estimator"
        ) from None


def _payload(
    model: Any, prefix: str, what: str, stem: str = "model"
) -> tuple[dict[str, bytes], str]:
    """Files of one estimator and its format ("skops" or "torch")."""
    _check_fitted(model, what)
    if _is_torch_model(model):
        from safetensors.torch import save as st_save

        state, tensors = model._get_state()
        state["class"] = class_path(model)
        arch = json.dumps(jsonable(state), indent=1, allow_nan=False).encode()
        return {
            f"{prefix}weights.safetensors": st_save(tensors),
            f"{prefix}architecture.json": arch,
        }, "torch"
    import skops.io as sio

    try:
        data = sio.dumps(model)
    except Exception as exc:  # skops cannot represent some object inside
        raise ValueError(
            f"{what} ({type(model).__name__}) cannot be saved with skops: {exc}"
        ) from None
    return {f"{prefix}{stem}.skops": data}, "skops"


# ------------------------------------------------------------------- save --
def save(model: Any, path: str | Path, metadata: Mapping | None = None, *, ood: Any = None) -> Path:
    """Write a fitted model (and optionally its OOD detector) to one zip file, atomically.

    Parameters
    ----------
    model : estimator or mapping of str to estimator
        Any fitted scikit-learn estimator (Pipelines with ``features.FeatureExtractor``
        included), a ``models.cnn`` estimator, or a mapping of variant names
        (letters, digits, ``_.-``) to such estimators.
    path : str or Path
        Output file (by convention ``*.zip``); its folder must exist. Written under a
        temporary name and renamed, so it is never left half-written.
    metadata : mapping, optional
        Free JSON-able data (training config, dataset identity, metrics, target,
        duration, ...). Its keys may not be one of ``RESERVED_KEYS``.
    ood : OODDetector or mapping, optional
        Fitted detector(s) from ``models.ood``; a mapping must use names of ``model``.

    Returns
    -------
    Path
        ``path``.
    """
    path = Path(path)
    user = jsonable(dict(metadata or {}))
    clash = sorted(set(user) & set(RESERVED_KEYS))
    if clash:
        raise ValueError(f"metadata keys {', '.join(clash)} are reserved for models.save")
    files: dict[str, bytes] = {}
    components: dict[str, dict] = {}
    if isinstance(model, Mapping):
        if not model:
            raise ValueError("model mapping is empty")
        if ood is not None and not isinstance(ood, Mapping):
            raise ValueError("with a mapping of variants, ood must be a mapping too (or None)")
        extra = sorted(set(ood or {}) - set(model))
        if extra:
            raise ValueError(f"ood names {', '.join(map(str, extra))} are not variants of model")
        layout, items = "variants", list(model.items())
    else:
        if isinstance(ood, Mapping):
            raise ValueError("ood must be a single detector when model is a single estimator")
        layout, items = "single", [("model", model)]
    for name, est in items:
        if not isinstance(name, str) or not _NAME_RE.match(name):
            raise ValueError(f"variant name {name!r} must be letters, digits, '_', '.' or '-'")
        prefix = f"variants/{name}/" if layout == "variants" else ""
        payload, fmt = _payload(est, prefix, f"model {name!r}")
        info = _describe(est) | {"format": fmt, "files": sorted(payload)}
        det = (ood or {}).get(name) if layout == "variants" else ood
        if det is not None:
            ood_files, _ = _payload(det, prefix, f"ood detector {name!r}", "ood")
            payload |= ood_files
            info["ood_files"] = sorted(ood_files)
            info["ood_class"] = class_path(det)
        files |= payload
        components[name] = info
    meta = {
        "format": _FORMAT,
        "schema_version": MODEL_SCHEMA_VERSION,
        "layout": layout,
        "components": components,
        "versions": package_versions(_PACKAGES),
        "sha256": sha256s(files),
    } | user
    return write_archive(path, files, meta)


class _Components(Mapping):
    """Variant name -> estimator, each built from its checked payload on first access."""

    def __init__(self, items: Mapping[str, Any]) -> None:
        self._items = dict(items)

    def __getitem__(self, key: str) -> Any:
        value = self._items[key] = _built(self._items[key])
        return value

    def __iter__(self):
        return iter(self._items)

    def __len__(self) -> int:
        return len(self._items)

    def __repr__(self) -> str:
        return f"<{len(self)} model components: {', '.join(self._items)}>"


def _open(path: str | Path) -> tuple[Path, zipfile.ZipFile, dict]:
    path, zf, meta = open_archive(path, "model", _FORMAT, MODEL_SCHEMA_VERSION)
    try:
        check_components(meta, path)
    except ValueError:
        zf.close()
        raise
    return path, zf, meta


def load_bundle(path: str | Path) -> ModelBundle:
    """Load and verify everything in a file written by ``save`` (model, OOD, metadata).

    Raises
    ------
    ValueError
        Naming the file, if it is missing, not a zip (truncated, garbage), of a
        newer schema, fails a sha256 check, or holds types outside the allow-list.
    """
    path, zf, meta = _open(path)
    with zf:
        sha = meta["sha256"]
        models, oods = {}, {}
        try:
            for name, info in meta["components"].items():
                expect = (info["class"], info["kind"])
                models[name] = load_component(zf, info["files"], info["format"], path, sha, expect)
                if info.get("ood_files"):
                    oods[name] = load_component(
                        zf, info["ood_files"], "skops", path, sha, (info["ood_class"], None)
                    )
        except (KeyError, TypeError, StopIteration) as exc:
            raise ValueError(f"{path}: metadata.json components are malformed ({exc!r})") from None
    if meta.get("layout") == "variants":
        return ModelBundle(
            _Components(models), _Components(oods) if oods else None, meta, path, tuple(models)
        )
    ood = _built(oods["model"]) if "model" in oods else None
    return ModelBundle(_built(models["model"]), ood, meta, path)


def load(path: str | Path) -> Any:
    """The fitted model in ``path`` (an estimator, or a dict of variants); see ``load_bundle``."""
    model = load_bundle(path).model
    return {k: model[k] for k in model} if isinstance(model, Mapping) else model


def read_metadata(path: str | Path) -> dict:
    """``metadata.json`` of a model file (schema checked; payload not loaded or verified)."""
    path, zf, meta = _open(path)
    zf.close()
    return meta
