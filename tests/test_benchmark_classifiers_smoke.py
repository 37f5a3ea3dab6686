"""benchmarks.classifiers without aeon: the shared split, scoring, verdicts, the report."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from benchmarks import classifiers as bench
from models import group_split
from pipelines._cli import UserError

GRADES = ("healthy", "mild", "moderate", "limit")
SNRS = (20.0, 40.0, math.inf)


def _table(units: int = 4, per_cell: int = 3, samples: int = 64) -> pd.DataFrame:
    """Fake recordings whose every sample holds the row's position (to trace the rows)."""
    rows = []
    for u in range(units):
        for gi, g in enumerate(GRADES):
            for k in range(per_cell):
                i = len(rows)
                chans = {c: np.full(samples, i, dtype=np.float32) for c in ("P1_x", "P7_z")}
                rows.append({"recording_id": f"r{i}", "unit_id": u, "operating_point": 0,
                             "grade": g, "grade_index": gi, "fs": 20000.0, "omega": 157.0,
                             "snr_db": SNRS[k % len(SNRS)], **chans})
    return pd.DataFrame(rows)


def test_every_model_gets_the_same_unit_held_out_split(monkeypatch):
    table = _table()
    seen = {}

    def fake_ours(cand, train, y_train, test, *, seed, threads):
        seen[cand.name] = (train["recording_id"].tolist(), test["recording_id"].tolist())
        assert list(y_train) == train["grade"].tolist()
        # Right on every test row but the first: accuracy (n - 1) / n.
        pred = test["grade"].to_numpy().astype(str).copy()
        pred[0] = "limit" if pred[0] != "limit" else "healthy"
        return {"y_pred": pred, "fit_s": 1.0, "predict_s": 0.5}

    def fake_peer(X_train, y_train, X_test, *, python, seed, threads):
        seen["peer"] = (X_train[:, 0, 0].astype(int).tolist(), X_test[:, 0, 0].astype(int).tolist())
        assert X_train.shape[1:] == (2, 64) and X_train.dtype == np.float32
        return {"y_pred": np.full(len(X_test), "healthy"), "fit_s": 30.0, "predict_s": 10.0,
                "warmup_s": 2.0, "aeon": "x", "n_train": len(X_train), "n_test": len(X_test),
                "channels": 2, "n_features": 9996, "dilations": [1, 2], "threads": threads,
                "numba": "x", "numpy": "x", "sklearn": "x", "python": "x"}

    monkeypatch.setattr(bench, "run_ours", fake_ours)
    monkeypatch.setattr(bench, "run_minirocket", fake_peer)
    r = bench.run_benchmark(table, seed=3, cnn=False, python="unused", quiet=True)
    train, test = group_split(table, ("unit_id",), test_size=bench.TEST_SIZE, seed=3)
    ids = table["recording_id"].to_numpy()
    assert set(seen) == {"forest plain", "forest scale_free", "forest baseline", "peer"}
    for name in ("forest plain", "forest scale_free", "forest baseline"):
        assert seen[name] == (ids[train].tolist(), ids[test].tolist())
    assert seen["peer"] == (train.tolist(), test.tolist())  # the samples hold the positions
    held = set(table["unit_id"].iloc[test])
    assert held and held.isdisjoint(table["unit_id"].iloc[train])  # whole units held out
    n = len(test)
    assert [row["accuracy"] for row in r["rows"]] == [(n - 1) / n] * 3
    assert r["peer"]["accuracy"] == pytest.approx(0.25)  # "healthy" is 1 of 4 equal grades
    assert r["peer"]["total_s"] == 40.0 and r["rows"][0]["total_s"] == 1.5
    assert sum(r["snr_counts"].values()) == n and set(r["snr_counts"]) == set(SNRS)


def test_score_gives_the_accuracy_at_each_snr():
    y = np.array(["a", "a", "b", "b", "a", "b"])
    pred = np.array(["a", "b", "b", "b", "a", "a"])
    snr = np.array([20.0, 20.0, 20.0, math.inf, math.inf, math.inf])
    row = bench.score("m", y, pred, snr, fit_s=2.0, predict_s=0.25)
    assert row["accuracy"] == pytest.approx(4 / 6) and row["n"] == 6
    assert row["by_snr"] == {20.0: pytest.approx(2 / 3), math.inf: pytest.approx(2 / 3)}
    assert row["stderr"] == pytest.approx(math.sqrt((4 / 6) * (2 / 6) / 6))
    assert row["total_s"] == 2.25


def test_mcnemar_counts_the_discordant_rows_and_gives_the_exact_p():
    a = {"correct": np.array([True] * 5 + [False, True, False])}
    b = {"correct": np.array([False] * 5 + [False, True, False])}
    mc = bench.mcnemar(a, b)
    # 5 discordant rows, all for the first model: two-sided exact p = 2 * 0.5**5.
    assert (mc["only_ours"], mc["only_peer"]) == (5, 0)
    assert mc["p"] == pytest.approx(2 * 0.5**5)
    assert bench.mcnemar(a, a)["p"] == 1.0
    with pytest.raises(ValueError, match="different test sets"):
        bench.mcnemar(a, {"correct": np.ones(3, bool)})


def _row(name, acc, total, reference=False, ours=True, n=100):
    correct = np.arange(n) < round(acc * n)
    return {"name": name, "ours": ours, "reference": reference, "correct": correct,
            "accuracy": acc, "n": n, "stderr": 0.04, "by_snr": {20.0: acc, math.inf: acc},
            "fit_s": total * 0.8, "predict_s": total * 0.2, "total_s": total}


def _result(rows, peer):
    return {"seed": 0, "threads": 1, "split": "grouped split by unit_id: held out unit_id = 2",
            "rows": rows, "peer": peer, "n_rows": 300, "channels": ["P1_x"],
            "samples": 20000, "samples_full": 20000, "fs": 20000.0, "decimation": 1,
            "decimate_s": 0.0, "shaft_hz": 25.0, "snr_counts": {20.0: 50, math.inf: 50},
            "cpus": 2, "load_start": (1.0, 1.0, 1.0), "load_end": (1.0, 1.0, 1.0),
            "peer_info": {"n_train": 200, "n_test": 100, "channels": 7, "threads": 1,
                          "n_features": 9996, "dilations": [1, 64], "python": "3.11",
                          "aeon": "1.6.0", "numba": "0.63", "numpy": "2.3", "sklearn": "1.9",
                          "warmup_s": 0.5}}


def test_report_names_the_best_and_judges_each_target():
    peer = _row("aeon MiniRocket", 0.70, 50.0, ours=False)
    rows = [_row("forest plain", 0.72, 4.0), _row("forest baseline", 0.90, 5.0, True),
            _row("cnn plain", 0.72, 80.0)]
    text = bench.report(_result(rows, peer))
    assert "best of ours: forest baseline" in text
    # The best uses a reference: the reference-free best is judged too (tie 0.72: the faster).
    assert "best of ours without a reference recording: forest plain" in text
    assert text.count("accuracy >= MiniRocket's: met") == 2
    # 5 s of 50 s is exactly the tenth (met); 4 s too.
    assert text.count("time <= MiniRocket's / 10: met") == 2
    assert "noiseless" in text and "20 dB" in text and "90/100" in text
    assert "meeting both targets: forest plain, forest baseline\n" in text + "\n"

    slow = bench.report(_result([_row("forest plain", 0.60, 6.0)], peer))
    assert "accuracy >= MiniRocket's: NOT met (0.600 vs 0.700)" in slow
    assert "time <= MiniRocket's / 10: NOT met" in slow
    assert "without a reference" not in slow and "more accurate: MiniRocket" in slow
    assert "meeting both targets: none" in slow


def test_decimation_keeps_piston_orders_below_the_new_nyquist():
    fs, q, f = 20000.0, 8, 25.0
    t = np.arange(20000) / fs
    keep = np.sin(2 * np.pi * 7 * f * t)  # 175 Hz, well inside the passband
    drop = np.sin(2 * np.pi * 70 * f * t)  # 1750 Hz, above the new Nyquist (1250 Hz)
    y = bench.decimate((keep + drop)[None, None, :].astype(np.float32), q)[0, 0]
    assert y.shape == (2500,) and y.dtype == np.float32
    mid = slice(250, -250)  # away from the filter's edge transients
    # FIR passband ripple and the removed tone's leakage: both below 1 % of the unit amplitude.
    assert np.max(np.abs(y[mid] - keep[::q][mid])) < 0.01
    x = np.ones((1, 1, 8), np.float32)
    assert bench.decimate(x, 1) is x
    with pytest.raises(ValueError, match="positive integer"):
        bench.decimate(x, 0)
    # Nyquist 1250 Hz / 25.37 Hz = order 49.3: the highest multiple of 7 below is 49.
    assert bench.highest_piston_order(fs, 8, 25.37) == 49
    # Nyquist 1400 Hz is exactly order 56 of 25 Hz: not kept (aliased), so 49 is the highest.
    assert bench.highest_piston_order(2800.0, 1, 25.0) == 49


def test_signal_array_and_missing_interpreter_give_clear_errors(tmp_path):
    table = _table(units=2, per_cell=1, samples=16)
    X = bench.signal_array(table, ["P1_x", "P7_z"])
    assert X.shape == (8, 2, 16) and np.all(X[:, 1, 0] == np.arange(8))
    table["P1_x"] = [np.zeros(15 if i == 0 else 16, np.float32) for i in range(len(table))]
    with pytest.raises(ValueError, match="different lengths"):
        bench.signal_array(table, ["P1_x", "P7_z"])
    with pytest.raises(ValueError, match="P2_x"):
        bench.signal_array(table, ["P2_x"])
    with pytest.raises(UserError, match="bench-venv"):
        bench.find_aeon_python(tmp_path / "no-python")
