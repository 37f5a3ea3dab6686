"""Reading a model file's payloads, each checked against what ``metadata.json`` says.

``check_components``: the ``layout`` and ``components`` of ``metadata.json`` are as
``models.persist.save`` writes them. ``load_component``: a torch estimator rebuilt from its
JSON state and safetensors weights, or a skops payload audited (its zip members capped,
every type it names judged by ``check_schema_types``, its untrusted types by the
allow-list) and built on first use; either way the object must be of the class and kind
that ``metadata.json`` gives its component (``check_built``). Every failure is a
``ValueError`` naming the file.
"""

from __future__ import annotations

import io
import re
import sys
import zipfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from sklearn.base import is_classifier, is_regressor

from simulate.support import load_json

from ._allowlist import _check_types, _resolve, check_schema_types
from ._archive import check_zip_bytes, read_member, read_verified

#: Torch estimator classes that ``load`` can rebuild from ``architecture.json``.
TORCH_CLASSES: tuple[str, ...] = ("models.cnn.CNNClassifier", "models.cnn.CNNRegressor")
_NAME_RE = re.compile(r"^[A-Za-z0-9_.-]+$")


def class_path(obj: Any) -> str:
    """``module.QualName`` of ``obj``'s class."""
    return f"{type(obj).__module__}.{type(obj).__qualname__}"


#: Packages that importing ``skops.io`` would import for nothing (see ``_skops_io``).
_SKIPPED_WHILE_LISTING = ("torch", "dask", "pytest")


def _skops_io() -> Any:
    """``skops.io``, imported without the packages its listing of estimators drags in.

    Importing ``skops.io`` lists every scikit-learn estimator (its trusted types), and
    ``pkgutil.walk_packages`` imports each subpackage of scikit-learn on the way, among
    them ``sklearn.externals.array_api_compat.torch`` and ``.dask``, which import torch
    (about 2 s, most of the start of a forest model's scoring) and dask (~0.6 s), and
    ``sklearn.utils.estimator_checks``, which imports pytest (~0.2 s) for its test marks.
    No estimator lives there, so the list is the same without them (checked: the same
    trusted-type names): while ``skops.io`` is imported, ``import torch`` (dask, pytest)
    fails (``sys.modules[name] = None``, Python's documented way), ``walk_packages`` skips
    that subpackage, ``sklearn.utils._testing`` goes without its pytest marks, and each
    package can be imported normally afterwards (a CNN model). A package already imported
    is left alone; scikit-learn is imported first (this module's own import), as SciPy
    must not meet the blocked torch while it loads.
    """
    if "skops.io" in sys.modules:
        import skops.io

        return skops.io
    blocked = [name for name in _SKIPPED_WHILE_LISTING if name not in sys.modules]
    for name in blocked:
        sys.modules[name] = None  # type: ignore[assignment]
    try:
        import skops.io
    finally:
        for name in blocked:
            if name in sys.modules and sys.modules[name] is None:
                del sys.modules[name]
    return skops.io


def load_component(
    zf: zipfile.ZipFile,
    files: list[str],
    fmt: str,
    path: Path,
    sha: Mapping[str, str],
    expect: tuple[str, str | None],
) -> Any:
    """The estimator (or, for skops, its checked payload) of one component's files.

    ``expect``: the ``(class, kind)`` that ``metadata.json`` gives it; what the payload
    holds must be that (``_check_built``).
    """
    if fmt == "torch":
        from safetensors.torch import load as st_load

        arch_name = next(f for f in files if f.endswith("architecture.json"))
        w_name = next(f for f in files if f.endswith("weights.safetensors"))
        state = load_json(read_verified(zf, arch_name, path, sha), f"{path}: {arch_name}")
        if not isinstance(state, dict):
            raise ValueError(f"{path}: {arch_name} is not a JSON object of the network's state")
        cls_path = state.get("class")
        if cls_path not in TORCH_CLASSES:
            raise ValueError(
                f"{path}: {arch_name} names class {cls_path!r}, not one of "
                f"{', '.join(TORCH_CLASSES)}"
            )
        try:
            tensors = st_load(read_verified(zf, w_name, path, sha))
        except ValueError as exc:
            if str(exc).startswith(str(path)):
                raise
            raise ValueError(f"{path}: {w_name} is not a valid safetensors file ({exc})") from None
        except Exception as exc:  # safetensors raises its own error type
            raise ValueError(f"{path}: {w_name} is not a valid safetensors file ({exc})") from None
        cls = _resolve(cls_path)
        try:
            est = cls._from_state(state, tensors)
        except ValueError as exc:
            raise ValueError(f"{path}: {arch_name}: {exc}") from None
        except (KeyError, RuntimeError, TypeError, AttributeError) as exc:
            raise ValueError(f"{path}: {arch_name} does not match its weights ({exc})") from None
        return check_built(est, expect, f"{path}: {arch_name}")
    if fmt == "skops":
        return _audited_skops(zf, files, path, sha, expect)
    raise ValueError(f"{path}: unknown payload format {fmt!r}")


def check_built(obj: Any, expect: tuple[str, str | None], where: str) -> Any:
    """``obj`` if it is of the class and kind ``metadata.json`` says; else ``ValueError``."""
    cls, kind = expect
    found = class_path(obj)
    if found != cls:
        raise ValueError(
            f"{where} holds a {found}, but metadata.json says {cls}; refusing to load it"
        )
    if kind in ("classifier", "regressor"):
        is_kind = {"classifier": is_classifier, "regressor": is_regressor}[kind](obj)
        if not is_kind or not hasattr(obj, "predict_proba" if kind == "classifier" else "predict"):
            raise ValueError(f"{where} holds a {found}, which is not a {kind}; refusing to load it")
    return obj


class _Audited:
    """A skops payload whose sha256 and types were checked; built on first use.

    Building the objects costs more than checking them (a forest of 300 trees per
    variant), and scoring uses one variant of a model file: the checks run when the file
    is loaded (a tampered or disallowed file is refused there), the construction when a
    variant is first asked for.
    """

    def __init__(
        self, data: bytes, trusted: list[str], where: str, expect: tuple[str, str | None]
    ) -> None:
        self.data, self.trusted, self.where, self.expect = data, trusted, where, expect

    def build(self) -> Any:
        sio = _skops_io()
        try:
            obj = sio.loads(self.data, trusted=self.trusted)
        except Exception as exc:
            raise ValueError(f"{self.where} could not be loaded ({exc})") from None
        return check_built(obj, self.expect, self.where)


def _built(component: Any) -> Any:
    """The estimator of a loaded component (a skops payload is built here, once)."""
    return component.build() if isinstance(component, _Audited) else component


#: Deepest nesting of a skops ``schema.json`` read (ours nest about 20 levels).
_SKOPS_SCHEMA_DEPTH = 256


def _audited_skops(
    zf: zipfile.ZipFile,
    files: list[str],
    path: Path,
    sha: Mapping[str, str],
    expect: tuple[str, str | None],
):
    """A skops payload whose members, every type it names, and untrusted types are checked."""
    (name,) = files
    where = f"{path}: {name}"
    data = read_verified(zf, name, path, sha)
    trusted = check_payload(data, where)
    return _Audited(data, trusted, where, expect)


def check_payload(data: bytes, where: str) -> list[str]:
    """The untrusted types of a skops payload, once it passed every check; else ``ValueError``.

    Its zip members are capped (``check_zip_bytes``), its ``schema.json`` read within
    limits, its untrusted types judged by the allow-list and every type it names by
    ``check_schema_types``.
    """
    sio = _skops_io()
    check_zip_bytes(data, where)  # a skops file is a zip: its members are capped too
    with zipfile.ZipFile(io.BytesIO(data)) as inner:
        try:
            schema = load_json(
                read_member(inner, "schema.json", where),
                f"{where}: schema.json",
                max_depth=_SKOPS_SCHEMA_DEPTH,
            )
        except KeyError:
            raise ValueError(f"{where} is not a valid skops file (no schema.json)") from None
    try:
        names = sio.get_untrusted_types(data=data)
    except Exception as exc:
        raise ValueError(f"{where} is not a valid skops file ({exc})") from None
    trusted = _check_types(names, where)
    check_schema_types(schema, where)  # every type, the trusted ones too
    return trusted


#: Payload formats and estimator kinds ``save`` writes.
_FORMATS, _KINDS = ("skops", "torch"), ("classifier", "regressor", "other")


def check_components(meta: Mapping[str, Any], path: Path) -> None:
    """``ValueError`` unless ``metadata.json``'s ``layout`` and ``components`` are as ``save``
    writes them: a non-empty mapping of valid variant names (``model`` alone for the
    single layout), each with its class, a kind scoring can use, a payload format, its
    files (each in the sha256 table), and well-typed labels, channels and feature names.
    """
    comps, layout = meta.get("components"), meta.get("layout", "single")
    if not isinstance(comps, dict):
        raise ValueError(f"{path}: metadata.json lacks sha256 or components")
    if not comps:
        raise ValueError(f"{path}: metadata.json names no components (no model in the file)")
    if layout not in ("single", "variants"):
        raise ValueError(f"{path}: metadata.json layout {layout!r} is not single or variants")
    if layout == "single" and list(comps) != ["model"]:
        raise ValueError(f"{path}: a single-model file's component must be 'model'")
    sha = meta["sha256"]
    for name, info in comps.items():
        where = f"{path}: metadata.json component {name!r}"
        if not _NAME_RE.match(name) or not isinstance(info, dict):
            raise ValueError(f"{where} is malformed")
        if not isinstance(info.get("class"), str) or info.get("kind") not in _KINDS:
            raise ValueError(
                f"{where} has class {info.get('class')!r} of kind {info.get('kind')!r}, "
                f"not one of kind {', '.join(_KINDS)}"
            )
        if info.get("format") not in _FORMATS:
            raise ValueError(f"{where} has payload format {info.get('format')!r}")
        for key in ("files", "ood_files"):
            files = info.get(key)
            if files is None and key == "ood_files":
                continue
            if (
                not isinstance(files, list)
                or not files
                or not all(isinstance(f, str) and f in sha for f in files)
            ):
                raise ValueError(f"{where} has {key} {files!r}, not files of its sha256 table")
        if info.get("ood_files") is not None and info.get("ood_class") != "models.ood.OODDetector":
            raise ValueError(
                f"{where} has an out-of-distribution detector of class "
                f"{info.get('ood_class')!r}, not models.ood.OODDetector"
            )
        for key in ("labels", "channels", "feature_names", "input_features"):
            value = info.get(key)
            if value is not None and not isinstance(value, list):
                raise ValueError(f"{where} has {key} {value!r}, not a list")
        for key in ("channels", "feature_names", "input_features"):
            if not all(isinstance(v, str) for v in info.get(key) or []):
                raise ValueError(f"{where} has {key} that are not all names")
