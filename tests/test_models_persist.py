"""models.save / models.load: one verified zip, identical predictions, refusal of bad files."""

from __future__ import annotations

import hashlib
import json
import math
import os
import zipfile

import numpy as np
import pandas as pd
import pytest
from helpers import CHANNELS, tiny_table
from sklearn.ensemble import HistGradientBoostingRegressor, RandomForestClassifier
from sklearn.linear_model import LogisticRegression
from sklearn.pipeline import Pipeline
from sklearn.preprocessing import FunctionTransformer, StandardScaler

import models
from models import OODDetector, load, load_bundle, read_metadata, save
from models.cnn import CNNClassifier
from simulate.schema import MODEL_SCHEMA_VERSION


@pytest.fixture(scope="module")
def data():
    rng = np.random.default_rng(0)
    X = pd.DataFrame(rng.standard_normal((60, 4)), columns=["a", "b", "c", "d"])
    y = np.where(X["a"] + 0.5 * X["b"] > 0, "worn", "healthy")
    return X, y


@pytest.fixture(scope="module")
def cnn_and_table():
    t = tiny_table(units=2, omegas=(157.0,))
    m = CNNClassifier(max_epochs=3, samples_per_rev=64, filters=(8, 8), num_threads=1)
    return m.fit(t, t["grade"]), t


def _rewrite(path, changes: dict[str, bytes]) -> None:
    """Rewrite the zip at ``path`` with some entries replaced (a valid zip, CRCs updated)."""
    with zipfile.ZipFile(path) as zf:
        entries = {n: zf.read(n) for n in zf.namelist()}
    entries |= changes
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
        for n, b in entries.items():
            zf.writestr(n, b)


@pytest.mark.parametrize(
    "make",
    [
        lambda: RandomForestClassifier(n_estimators=10, random_state=0),
        lambda: Pipeline([("s", StandardScaler()), ("m", LogisticRegression())]),
    ],
)
def test_sklearn_classifiers_round_trip_with_identical_predictions(tmp_path, data, make):
    X, y = data
    m = make().fit(X, y)
    path = save(m, tmp_path / "m.zip", {"target": "grade", "note": [1, 2.5, math.inf]})
    back = load(path)
    np.testing.assert_array_equal(back.predict(X), m.predict(X))
    np.testing.assert_array_equal(back.predict_proba(X), m.predict_proba(X))
    meta = read_metadata(path)
    assert meta["schema_version"] == MODEL_SCHEMA_VERSION
    assert meta["target"] == "grade" and meta["note"] == [1, 2.5, "inf"]
    info = meta["components"]["model"]
    assert info["labels"] == ["healthy", "worn"] and info["kind"] == "classifier"
    assert info["feature_names"] == ["a", "b", "c", "d"]
    assert {"numpy", "scikit-learn", "skops", "torch", "python"} <= set(meta["versions"])
    with zipfile.ZipFile(path) as zf:
        assert sorted(zf.namelist()) == ["metadata.json", "model.skops"]
        assert meta["sha256"]["model.skops"] == hashlib.sha256(zf.read("model.skops")).hexdigest()


def test_regressor_and_ood_detector_round_trip(tmp_path, data):
    X, _ = data
    m = HistGradientBoostingRegressor(max_iter=20, random_state=0).fit(X, X["c"] * 2)
    det = OODDetector().fit(X)
    bundle = load_bundle(save(m, tmp_path / "r.zip", ood=det))
    np.testing.assert_array_equal(bundle.model.predict(X), m.predict(X))
    np.testing.assert_array_equal(bundle.ood.ood_score(X), det.ood_score(X))
    assert bundle.metadata["components"]["model"]["kind"] == "regressor"


def test_cnn_round_trips_through_safetensors(tmp_path, cnn_and_table):
    m, t = cnn_and_table
    path = save(m, tmp_path / "cnn.zip")
    with zipfile.ZipFile(path) as zf:
        names = sorted(zf.namelist())
        arch = json.loads(zf.read("architecture.json"))
    assert names == ["architecture.json", "metadata.json", "weights.safetensors"]
    assert arch["class"] == "models.cnn.CNNClassifier" and arch["params"]["filters"] == [8, 8]
    back = load(path)
    assert isinstance(back, CNNClassifier) and back.get_params() == m.get_params()
    np.testing.assert_array_equal(back.predict_proba(t), m.predict_proba(t))
    np.testing.assert_array_equal(back.classes_, m.classes_)
    info = read_metadata(path)["components"]["model"]
    assert info["channels"] == list(CHANNELS) and info["labels"] == sorted(set(t["grade"]))


def test_variants_with_their_detectors_round_trip(tmp_path, data, cnn_and_table):
    X, y = data
    cnn, t = cnn_and_table
    forest = RandomForestClassifier(n_estimators=5, random_state=0).fit(X, y)
    oods = {"a": OODDetector().fit(X)}
    bundle = load_bundle(save({"a": forest, "b": cnn}, tmp_path / "v.zip", ood=oods))
    assert bundle.variants == ("a", "b")
    est, det, info = bundle.get("a")
    np.testing.assert_array_equal(est.predict(X), forest.predict(X))
    np.testing.assert_array_equal(det.distance(X), oods["a"].distance(X))
    est_b, det_b, _ = bundle.get("b")
    np.testing.assert_array_equal(est_b.predict(t), cnn.predict(t)) and det_b is None
    with pytest.raises(ValueError, match="variant must be one of a, b"):
        bundle.get("c")


def test_a_flipped_byte_in_the_payload_is_refused(tmp_path, data):
    X, y = data
    path = save(LogisticRegression().fit(X, y), tmp_path / "m.zip")
    raw = bytearray(path.read_bytes())
    with zipfile.ZipFile(path) as zf:
        info = zf.getinfo("model.skops")
    start = info.header_offset + 30 + len(info.filename) + len(info.extra)
    raw[start + info.compress_size // 2] ^= 0xFF  # inside the compressed model.skops
    path.write_bytes(bytes(raw))
    with pytest.raises(ValueError, match=r"m\.zip: model\.skops (is corrupt|fails its sha256)"):
        load(path)


def test_a_replaced_payload_fails_the_sha256_check(tmp_path, data):
    X, y = data
    path = save(LogisticRegression().fit(X, y), tmp_path / "m.zip")
    import skops.io as sio

    other = sio.dumps(LogisticRegression(C=0.01).fit(X, y))  # valid zip entry, other model
    _rewrite(path, {"model.skops": other})
    with pytest.raises(ValueError, match=r"m\.zip: model\.skops fails its sha256 check"):
        load(path)


def test_truncated_garbage_and_missing_files_are_refused(tmp_path, data):
    X, y = data
    path = save(LogisticRegression().fit(X, y), tmp_path / "m.zip")
    data_bytes = path.read_bytes()
    cut = tmp_path / "cut.zip"
    cut.write_bytes(data_bytes[: len(data_bytes) // 2])
    with pytest.raises(ValueError, match=r"cut\.zip: not a pumpwear model file"):
        load(cut)
    junk = tmp_path / "junk.zip"
    junk.write_bytes(os.urandom(2000))
    with pytest.raises(ValueError, match=r"junk\.zip: not a pumpwear model file"):
        load(junk)
    with pytest.raises(ValueError, match=r"none\.zip: no such model file"):
        load(tmp_path / "none.zip")
    plain = tmp_path / "plain.zip"
    with zipfile.ZipFile(plain, "w") as zf:
        zf.writestr("readme.txt", "hello")
    with pytest.raises(ValueError, match="no metadata.json"):
        load(plain)


def test_a_newer_schema_is_refused(tmp_path, data):
    X, y = data
    path = save(LogisticRegression().fit(X, y), tmp_path / "m.zip")
    meta = read_metadata(path)
    meta["schema_version"] = MODEL_SCHEMA_VERSION + 1
    _rewrite(path, {"metadata.json": json.dumps(meta).encode()})
    with pytest.raises(ValueError, match=r"m\.zip: model schema version 2 is newer"):
        load(path)


def test_types_outside_the_allow_list_are_refused(tmp_path):
    # skops would call math.sqrt / os.getcwd on load; neither is an allowed class.
    for func in (math.sqrt, os.getcwd):
        m = FunctionTransformer(func=func).fit(np.ones((3, 2)))
        path = save(m, tmp_path / "f.zip")
        with pytest.raises(ValueError, match="outside the allow-list"):
            load(path)


def test_save_refuses_bad_models_and_metadata_and_keeps_the_old_file(tmp_path, data):
    X, y = data
    path = tmp_path / "m.zip"
    save(LogisticRegression().fit(X, y), path)
    before = path.read_bytes()
    with pytest.raises(ValueError, match="not fitted"):
        save(LogisticRegression(), path)
    with pytest.raises(ValueError, match="reserved"):
        save(LogisticRegression().fit(X, y), path, {"sha256": "x"})
    with pytest.raises(ValueError, match="cannot be stored as JSON"):
        save(LogisticRegression().fit(X, y), path, {"f": object()})
    with pytest.raises(ValueError, match="variant name"):
        save({"bad name": LogisticRegression().fit(X, y)}, path)
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.zip"]  # no temporary left


@pytest.mark.parametrize(
    ("kind", "kw"), [("forest", {"n_estimators": 20}), ("gbm", {"max_iter": 10}), ("logistic", {})]
)
def test_feature_pipelines_round_trip(tmp_path, kind, kw):
    t = tiny_table(units=2, omegas=(157.0,))
    # The tiny table is sampled at 5 kHz: the synchronous average can keep orders <= 98.
    m = models.make_classifier(kind, variant="scale_free", feature_params={"max_order": 98}, **kw)
    m.fit(t, t["grade"])
    back = load(save(m, tmp_path / "p.zip"))
    np.testing.assert_array_equal(back.predict_proba(t), m.predict_proba(t))
    info = read_metadata(tmp_path / "p.zip")["components"]["model"]
    assert info["channels"] == list(CHANNELS)
    # The features the extractor computes (inside the physics projection of these variants).
    assert info["feature_names"] == list(m[0].extractor_.get_feature_names_out())
    assert all(n.split("__")[0] in CHANNELS for n in info["feature_names"])


def _evil_copy(path, tmp_path, module: str, cls: str):
    """``path`` with its OOD detector's skops root renamed to ``module.cls``, sha256 updated.

    An attacker can recompute the sha256 of a payload, so the checksum is no defence here:
    only the allow-list is.
    """
    import io

    with zipfile.ZipFile(path) as zf:
        entries = {n: zf.read(n) for n in zf.namelist()}
    with zipfile.ZipFile(io.BytesIO(entries["ood.skops"])) as inner:
        parts = {n: inner.read(n) for n in inner.namelist()}
    schema = json.loads(parts["schema.json"])
    schema["__module__"], schema["__class__"] = module, cls
    parts["schema.json"] = json.dumps(schema).encode()
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as out:
        for n, b in parts.items():
            out.writestr(n, b)
    meta = json.loads(entries["metadata.json"])
    meta["sha256"]["ood.skops"] = hashlib.sha256(buf.getvalue()).hexdigest()
    entries |= {"ood.skops": buf.getvalue(), "metadata.json": json.dumps(meta).encode()}
    evil = tmp_path / f"evil-{module}.zip"
    with zipfile.ZipFile(evil, "w") as out:
        for n, b in entries.items():
            out.writestr(n, b)
    return evil


def test_a_type_name_in_a_model_file_never_imports_a_module(tmp_path, data):
    # numpy.f2py.__main__ runs f2py's command line when imported: it used to be imported
    # while checking the allow-list, and it ended `pipelines.score` with exit 0 and no
    # output. Names are now judged as strings and looked up among loaded modules only.
    import subprocess
    import sys

    X, y = data
    good = save(
        LogisticRegression().fit(X, y), tmp_path / "m.zip", ood=OODDetector().fit(X.to_numpy())
    )
    rec = tmp_path / "r.csv"
    rec.write_text("time,P1_x\n0,0\n0.001,1\n")
    names = [
        ("numpy.f2py.__main__", "OODDetector"),  # the reported attack
        ("numpy.f2py", "__main__"),
        ("numpy.testing", "TestCase"),  # unittest's class under a numpy name
        ("scipy.odr._odrpack", "ODR"),  # a scipy class, of a module not yet loaded
        ("models.persist.zipfile", "ZipFile"),  # another package's class via an import
        ("models.ood", "OODDetector; import os"),
    ]  # not an identifier
    # The reported attack through the command line (importing it would end this process).
    evil = _evil_copy(good, tmp_path, *names[0])
    proc = subprocess.run(
        [sys.executable, "-m", "pipelines.score", "--model", str(evil), str(rec)],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert proc.returncode == 2, (proc.stdout, proc.stderr)
    assert "outside the allow-list" in proc.stderr and str(evil) in proc.stderr
    assert proc.stderr.count("\n") == 1 and "Unknown option" not in proc.stdout + proc.stderr
    for module, cls in names[1:]:  # names that import nothing harmful: checked here
        with pytest.raises(ValueError, match="outside the allow-list"):
            load_bundle(_evil_copy(good, tmp_path, module, cls))
    probe = (
        "import sys, models\n"
        f"try:\n    models.load_bundle({str(_evil_copy(good, tmp_path, *names[3]))!r})\n"
        "except ValueError:\n    pass\n"
        "print('scipy.odr' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True)
    assert out.stdout.strip() == "False", out.stderr


def test_a_cython_class_named_by_its_bare_module_is_found_among_loaded_modules(monkeypatch):
    # scikit-learn 1.6-1.8 wheels name the Cython loss of a multi-class gradient boosting
    # model "_loss.CyHalfMultinomialLoss" (its __module__ is "_loss"): it is accepted when
    # a loaded module of an allowed package ends in "._loss" and holds exactly that class.
    import sys
    import types

    from models._allowlist import _check_types

    ext = types.ModuleType("sklearn._fake._ext")
    cls = type("Loss", (), {"__module__": "_ext"})
    ext.Loss = cls
    monkeypatch.setitem(sys.modules, "sklearn._fake._ext", ext)
    assert _check_types(["_ext.Loss"], "m.skops") == ["_ext.Loss"]
    other = types.ModuleType("zipfile_like._ext")  # not an allowed package
    other.Other = type("Other", (), {"__module__": "_ext"})
    monkeypatch.setitem(sys.modules, "zipfile_like._ext", other)
    for bad in ("_ext.Other", "_ext.Missing", "_ext.__class__"):
        with pytest.raises(ValueError, match="outside the allow-list"):
            _check_types([bad], "m.skops")


def test_variants_are_checked_on_loading_and_built_on_first_use(tmp_path, data):
    # Scoring uses one variant of a file: every payload's sha256 and types are checked
    # by load_bundle, but an estimator is only built when it is first asked for.
    from sklearn.linear_model import LogisticRegression

    X, y = data
    fitted = {v: LogisticRegression(C=c).fit(X, y) for v, c in (("plain", 1.0), ("baseline", 0.1))}
    bundle = load_bundle(save(fitted, tmp_path / "v.zip", {"target": "grade"}))
    first, _, _ = bundle.get("plain")
    again, _, _ = bundle.get("plain")
    assert first is again  # built once
    for v, m in fitted.items():
        np.testing.assert_array_equal(bundle.get(v)[0].predict(X), m.predict(X))
    assert set(load(tmp_path / "v.zip")) == {"plain", "baseline"}
