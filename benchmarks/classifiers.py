"""``python -m benchmarks.classifiers``: our wear-grade classifiers against aeon's MiniRocket.

    python -m benchmarks.classifiers [--data data/default] [--seed 0] [--threads 1]
                                     [--no-cnn] [--decimate 1] [--minirocket-python PATH]

Every model sees the same grouped split of the dataset (generated first with
``python -m pipelines.generate --out DIR --quiet`` when ``--data`` does not exist):
``models.evaluation.group_split(table, ("unit_id",), test_size=0.25, seed=SEED)``,
the split ``models.train_model`` uses, so that whole pump units are held out (2 of
the default dataset's 6: 96 test, 192 training recordings). Target ``grade``;
each model is fitted on the training rows and predicts the test rows once.

Ours (``models.make_classifier(kind, variant=..., random_state=SEED)``): the
random forest on ``features.FeatureExtractor`` in its three variants ``plain``,
``scale_free`` and ``baseline``, and the CNN (``plain``; skipped with
``--no-cnn``). They take the recording table. ``baseline`` divides each test
recording's features by the mean of those of the *healthy* recordings of its unit
and operating point, which it finds by ``grade_index``: it is given a known-healthy
reference recording of every held-out pump (and so in effect told which test rows
are healthy) that no other model gets. The table marks it (``ref``), and the
verdicts are given both for the best model and for the best one without a reference.

The peer: ``aeon.classification.convolution_based.MiniRocketClassifier``
(MiniRocket's 9 996 features, ``StandardScaler(with_mean=False)``,
``RidgeClassifierCV(alphas=logspace(-3, 3, 10))``, the MiniRocket paper's
classifier; ``random_state=SEED``) on the 7-channel acceleration as an
``(n, 7, 20000)`` float32 array [m/s^2], the full 1 s at 20 kHz, neither resampled
nor normalised (MiniRocket's biases are quantiles of its own convolution outputs).
``--decimate Q`` hands it the signals decimated by ``Q`` instead
(``scipy.signal.decimate``, FIR, zero phase; timed as part of its train+predict),
which the report states with the shaft orders kept.

Times: wall clock of ``fit`` on the training rows plus ``predict`` of the test
rows, from data in memory (reading the Parquet files, building the array and the
``.npz`` exchange are not timed; our feature extraction and the CNN's resampling
are). numba compiles MiniRocket on first use (about 20 s the first time, then
cached): a warm-up on a tiny random set runs before its timing and is reported,
not counted. Every model runs
with ``--threads`` threads (forest ``n_jobs``, torch threads, numba threads,
BLAS), the CNN on the CPU.

Accuracy is given overall and at each SNR (the dataset's ``snr_db``; ``inf`` =
noiseless), with the binomial standard error and an exact McNemar test of the
best model against MiniRocket on the same test rows. The best model is chosen by
test accuracy (ties: the faster); choosing it on the test rows favours ours a
little. Targets (issue 5): accuracy at least MiniRocket's at no more than a tenth
of its train+predict time; the report says met / NOT met for each, for the best
model, the best one without a reference, and lists every model of ours that
meets both. The default run takes about 3 min on 2 cores.

Environment. aeon is a benchmark-only dependency (extra ``bench``: tsfresh,
aeon, psutil) kept out of the project's venv: aeon 1.6 brings numba and holds
numpy (2.3) and pandas (3.0) below the project venv's versions. MiniRocket runs in
a subprocess (``benchmarks/_minirocket_worker.py``) of a separate venv (the one
of ``benchmarks.features``), exchanging ``.npz`` files in a temporary directory;
our models run in the calling interpreter. Make that venv once, from the
repository root::

    python3 -m venv .bench-venv
    .bench-venv/bin/pip install "torch>=2.2,<2.14" -e ".[bench]"

(keep the torch bound on the same command line: ``-e .`` installs the project's
dependencies too, and an unbounded torch would be a CUDA build), or, lighter,
``.bench-venv/bin/pip install aeon``. Then run the benchmark with the project's
Python (``.venv/bin/python -m benchmarks.classifiers``). MiniRocket's interpreter
is, in order: ``--minirocket-python``, the calling one if it imports aeon, then
``.bench-venv/bin/python``; if none imports aeon the benchmark stops at once with
these commands.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import scipy.signal
import scipy.stats
from threadpoolctl import threadpool_limits

from benchmarks._env import EnvironmentMissing, find_python
from benchmarks.features import load_dataset
from models import group_split, make_classifier, metrics_by_snr, target_values
from pipelines._cli import UserError, run
from simulate.schema import is_channel_name

PROG = "python -m benchmarks.classifiers"
ROOT = Path(__file__).resolve().parent.parent
WORKER = Path(__file__).resolve().parent / "_minirocket_worker.py"
#: Exit code of the worker when aeon is not importable (``_minirocket_worker.NO_AEON``).
NO_AEON = 3
#: Fraction of the units held out (``models.train_model``'s default) [1].
TEST_SIZE = 0.25
#: The time target: at most this fraction of MiniRocket's train+predict time [1].
TIME_FRACTION = 0.1
#: Pistons of the pump: the signals hold the shaft orders that are multiples of it.
PISTONS = 7
SETUP = ('python3 -m venv .bench-venv && .bench-venv/bin/pip install "torch>=2.2,<2.14" '
         '-e ".[bench]"   (or: .bench-venv/bin/pip install aeon)')


@dataclass(frozen=True)
class Candidate:
    """One of our models: ``models.make_classifier(kind, variant=variant)``.

    ``reference`` is True when the model is given a known-healthy recording of each
    test unit (the ``baseline`` variant).
    """

    name: str
    kind: str
    variant: str
    reference: bool = False


#: Our candidates, in the order of the table.
CANDIDATES: tuple[Candidate, ...] = (
    Candidate("forest plain", "forest", "plain"),
    Candidate("forest scale_free", "forest", "scale_free"),
    Candidate("forest baseline", "forest", "baseline", reference=True),
    Candidate("cnn plain", "cnn", "plain"),
)


# ---------------------------------------------------------------------------- inputs
def signal_array(table: pd.DataFrame, channels: Sequence[str]) -> np.ndarray:
    """The channels of every row as one ``(rows, channels, samples)`` float32 array [m/s^2].

    Raises
    ------
    ValueError
        If a channel column is missing or the recordings differ in length.
    """
    channels = list(channels)
    missing = [c for c in channels if c not in table.columns]
    if missing:
        raise ValueError(f"the dataset has no channel column(s) {', '.join(missing)}")
    cols = [[np.asarray(v, dtype=np.float32).ravel() for v in table[c]] for c in channels]
    lengths = sorted({a.size for col in cols for a in col})
    if len(lengths) != 1:
        raise ValueError(f"recordings of different lengths ({lengths} samples): MiniRocket's "
                         "array needs one length")
    return np.stack([np.stack(col) for col in cols], axis=1)


def decimate(X: np.ndarray, q: int) -> np.ndarray:
    """``X`` (..., samples) decimated by ``q`` (``scipy.signal.decimate``, FIR, zero phase).

    ``q = 1`` returns ``X`` unchanged. The anti-alias filter cuts at the new Nyquist
    frequency ``fs / (2 q)``.
    """
    if isinstance(q, bool) or int(q) != q or q < 1:
        raise ValueError(f"the decimation factor must be a positive integer, got {q!r}")
    if q == 1:
        return X
    return scipy.signal.decimate(X, int(q), ftype="fir", zero_phase=True,
                                 axis=-1).astype(np.float32)


def highest_piston_order(fs: float, q: int, shaft_hz: float) -> int:
    """The highest piston order ``k * n`` below the Nyquist frequency of ``fs / q`` [Hz].

    ``shaft_hz`` [Hz] is the fastest shaft of the data (its orders lie highest).
    """
    nyquist = fs / (2 * q)
    return int(math.floor(nyquist / shaft_hz / PISTONS - 1e-9)) * PISTONS


# ---------------------------------------------------------------------------- models
def run_ours(candidate: Candidate, train: pd.DataFrame, y_train: np.ndarray,
             test: pd.DataFrame, *, seed: int = 0, threads: int = 1) -> dict:
    """Fit ``candidate`` on ``train`` and predict ``test``, timing each.

    Parameters
    ----------
    candidate : Candidate
        Which of our models.
    train, test : pandas.DataFrame
        Recording tables (channel columns [m/s^2], ``fs`` [Hz], ``omega`` [rad/s],
        ``unit_id``, ``operating_point``, ``grade_index``).
    y_train : numpy.ndarray
        Grade names of the training rows.
    seed : int
        ``random_state`` of the model.
    threads : int
        Forest ``n_jobs``, torch threads and the BLAS limit.

    Returns
    -------
    dict
        ``y_pred`` (test labels), ``fit_s``, ``predict_s`` [s].
    """
    kw: dict[str, Any] = ({"num_threads": threads, "device": "cpu"} if candidate.kind == "cnn"
                          else {"n_jobs": threads})
    model = make_classifier(candidate.kind, variant=candidate.variant, random_state=seed, **kw)
    with threadpool_limits(limits=threads):
        t0 = time.perf_counter()
        model.fit(train, y_train)
        t1 = time.perf_counter()
        y_pred = np.asarray(model.predict(test)).astype(str)
        t2 = time.perf_counter()
    return {"y_pred": y_pred, "fit_s": t1 - t0, "predict_s": t2 - t1}


def find_aeon_python(explicit: str | os.PathLike | None = None) -> str:
    """The interpreter that runs aeon: ``explicit``, this one, or ``.bench-venv``'s.

    Raises
    ------
    UserError
        If none of them imports aeon; the message says how to make the venv.
    """
    try:
        return find_python("aeon", "import aeon.classification.convolution_based", SETUP,
                           "--minirocket-python", explicit)
    except EnvironmentMissing as exc:
        raise UserError(str(exc)) from None


def run_minirocket(X_train: np.ndarray, y_train: np.ndarray, X_test: np.ndarray, *,
                   python: str, seed: int = 0, threads: int = 1) -> dict:
    """aeon's ``MiniRocketClassifier`` fitted on ``X_train`` and predicting ``X_test``.

    Runs ``benchmarks/_minirocket_worker.py`` with ``python``, exchanging ``.npz``
    files in a temporary directory.

    Parameters
    ----------
    X_train, X_test : numpy.ndarray (cases, channels, samples)
        Acceleration [m/s^2].
    y_train : numpy.ndarray
        Labels of the training cases.
    python : str
        Interpreter that imports aeon (:func:`find_aeon_python`).
    seed, threads : int
        ``random_state`` and ``n_jobs`` (and every thread pool's size).

    Returns
    -------
    dict
        The worker's JSON report (``fit_s``, ``predict_s``, ``warmup_s`` [s], sizes,
        versions) and ``y_pred``.
    """
    with tempfile.TemporaryDirectory(prefix="pumpwear-minirocket-") as tmp:
        src, dst = Path(tmp) / "data.npz", Path(tmp) / "pred.npz"
        np.savez(src, X_train=np.asarray(X_train, dtype=np.float32),
                 y_train=np.asarray(y_train).astype(str),
                 X_test=np.asarray(X_test, dtype=np.float32))
        cmd = [python, str(WORKER), str(src), str(dst), "--threads", str(threads),
               "--seed", str(seed)]
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode == NO_AEON:
            raise UserError(f"{proc.stderr.strip()}. Make the benchmark venv: {SETUP}")
        if proc.returncode != 0:
            tail = "\n".join(proc.stderr.strip().splitlines()[-15:])
            raise RuntimeError(f"the MiniRocket worker failed (exit {proc.returncode}):\n{tail}")
        info = json.loads(proc.stdout.strip().splitlines()[-1])
        with np.load(dst, allow_pickle=False) as z:
            info["y_pred"] = z["y_pred"].astype(str)
    if info["y_pred"].shape != (len(X_test),):
        raise RuntimeError(f"the MiniRocket worker returned {info['y_pred'].shape} predictions "
                           f"for {len(X_test)} test cases")
    return info


# ---------------------------------------------------------------------------- scoring
def score(name: str, y_true: np.ndarray, y_pred: np.ndarray, snr_db: np.ndarray, *,
          fit_s: float, predict_s: float, reference: bool = False, ours: bool = True) -> dict:
    """One row of the table: accuracy overall and per SNR, times, flags.

    Returns
    -------
    dict
        ``name``, ``ours``, ``reference``, ``correct`` (bool array), ``accuracy``
        [1], ``n``, ``stderr`` (binomial), ``by_snr`` (``{snr_db: accuracy}``),
        ``fit_s``, ``predict_s``, ``total_s`` [s].
    """
    y_true, y_pred = np.asarray(y_true).astype(str), np.asarray(y_pred).astype(str)
    correct = y_true == y_pred
    acc = float(correct.mean())
    curve = metrics_by_snr(snr_db, y_true, y_pred)
    return {"name": name, "ours": ours, "reference": reference, "correct": correct,
            "accuracy": acc, "n": int(correct.size),
            "stderr": math.sqrt(acc * (1 - acc) / correct.size),
            "by_snr": {float(s): float(a) for s, a in zip(curve["snr_db"], curve["accuracy"],
                                                          strict=True)},
            "fit_s": float(fit_s), "predict_s": float(predict_s),
            "total_s": float(fit_s) + float(predict_s)}


def best_of(rows: Sequence[dict]) -> dict:
    """The most accurate row (ties: the lowest train+predict time)."""
    if not rows:
        raise ValueError("no model to choose from")
    return min(rows, key=lambda r: (-r["accuracy"], r["total_s"]))


def mcnemar(ours: dict, peer: dict) -> dict:
    """Exact McNemar test of two rows scored on the same test rows.

    Returns
    -------
    dict
        ``only_ours`` (rows only ours classifies right), ``only_peer`` and ``p``
        (two-sided exact binomial p-value of the discordant rows; 1.0 if none).
    """
    a, b = np.asarray(ours["correct"]), np.asarray(peer["correct"])
    if a.shape != b.shape:
        raise ValueError(f"rows scored on different test sets ({a.size} vs {b.size} rows)")
    only_a, only_b = int(np.sum(a & ~b)), int(np.sum(~a & b))
    p = (scipy.stats.binomtest(only_a, only_a + only_b, 0.5).pvalue if only_a + only_b
         else 1.0)
    return {"only_ours": only_a, "only_peer": only_b, "p": float(p)}


def meets(ours: dict, peer: dict) -> tuple[bool, bool]:
    """Whether ``ours`` meets each target: accuracy >= the peer's, time <= the peer's / 10."""
    return (ours["accuracy"] >= peer["accuracy"],
            ours["total_s"] <= TIME_FRACTION * peer["total_s"])


def verdicts(ours: dict, peer: dict) -> list[str]:
    """The two target lines (accuracy >= peer's, time <= peer's / 10) with met / NOT met."""
    acc_ok, time_ok = meets(ours, peer)
    ratio = ours["total_s"] / peer["total_s"]
    return [
        f"  accuracy >= MiniRocket's: {'met' if acc_ok else 'NOT met'} "
        f"({ours['accuracy']:.3f} vs {peer['accuracy']:.3f})",
        f"  train+predict time <= MiniRocket's / 10: {'met' if time_ok else 'NOT met'} "
        f"({ours['total_s']:,.1f} s vs {peer['total_s']:,.1f} s: {ratio:.3f} of it, "
        f"{1 / ratio:,.1f}x faster)",
    ]


# ---------------------------------------------------------------------------- benchmark
def run_benchmark(table: pd.DataFrame, *, seed: int = 0, threads: int = 1, cnn: bool = True,
                  decimation: int = 1, python: str | None = None,
                  quiet: bool = False) -> dict:
    """Split, fit and predict every model, score; the numbers that :func:`report` prints.

    Parameters
    ----------
    table : pandas.DataFrame
        The dataset (``pandas.read_parquet``).
    seed : int
        Seed of the split and of every model.
    threads : int
        Threads of every model.
    cnn : bool
        Include the CNN.
    decimation : int
        Decimation factor of MiniRocket's input (1: the full signal).
    python : str, optional
        Interpreter of the MiniRocket worker; default :func:`find_aeon_python`.
    quiet : bool
        No status lines on stderr.
    """
    if isinstance(threads, bool) or int(threads) != threads or threads < 1:
        raise ValueError(f"threads must be a positive integer, got {threads!r}")
    python = python or find_aeon_python()  # fail before any work
    channels = [str(c) for c in table.columns if is_channel_name(c)]
    if not channels:
        raise ValueError("the dataset has no channel columns (<point>_<axis>)")
    missing = [c for c in ("fs", "omega", "grade", "grade_index", "unit_id", "operating_point",
                           "snr_db") if c not in table.columns]
    if missing:
        raise ValueError(f"the dataset has no column(s) {', '.join(missing)}")
    fs_values = pd.to_numeric(table["fs"]).unique()
    if fs_values.size != 1:
        raise ValueError(f"the dataset mixes sampling rates {sorted(fs_values)} Hz: "
                         "MiniRocket's array needs one")

    def say(msg: str) -> None:
        if not quiet:
            print(msg, file=sys.stderr, flush=True)

    load0 = os.getloadavg() if hasattr(os, "getloadavg") else (math.nan,) * 3
    split = group_split(table, ("unit_id",), test_size=TEST_SIZE, seed=seed)
    train, test = split
    y = target_values(table, "grade")
    snr = table["snr_db"].to_numpy(float)[test]
    tr_table, te_table = table.iloc[train], table.iloc[test]
    rows = []
    for cand in CANDIDATES:
        if cand.kind == "cnn" and not cnn:
            continue
        say(f"{cand.name}: fit on {len(train)} recordings, predict {len(test)} ...")
        res = run_ours(cand, tr_table, y[train], te_table, seed=seed, threads=threads)
        rows.append(score(cand.name, y[test], res["y_pred"], snr, fit_s=res["fit_s"],
                          predict_s=res["predict_s"], reference=cand.reference))
        say(f"  accuracy {rows[-1]['accuracy']:.3f}, {rows[-1]['total_s']:.1f} s")
    X = signal_array(table, channels)
    samples_full = int(X.shape[-1])
    t0 = time.perf_counter()
    X_train, X_test = decimate(X[train], decimation), decimate(X[test], decimation)
    decimate_s = time.perf_counter() - t0 if decimation > 1 else 0.0
    del X
    say(f"MiniRocket on {X_train.shape} with {python} (a few minutes) ...")
    info = run_minirocket(X_train, y[train], X_test, python=python, seed=seed, threads=threads)
    peer = score(f"aeon {info['aeon']} MiniRocket", y[test], info["y_pred"], snr,
                 fit_s=info["fit_s"] + decimate_s, predict_s=info["predict_s"], ours=False)
    say(f"  accuracy {peer['accuracy']:.3f}, {peer['total_s']:.1f} s")
    fs = float(fs_values[0])
    shaft_hz = float(pd.to_numeric(table["omega"]).max()) / (2 * math.pi)
    return {
        "seed": seed, "threads": threads, "split": split.description, "rows": rows,
        "peer": peer, "peer_info": {k: v for k, v in info.items() if k != "y_pred"},
        "n_rows": len(table), "channels": channels, "samples": int(X_train.shape[-1]),
        "samples_full": samples_full,
        "fs": fs, "decimation": decimation, "decimate_s": decimate_s, "shaft_hz": shaft_hz,
        "snr_counts": {float(s): int(np.sum(snr == s)) for s in np.unique(snr)},
        "cpus": os.cpu_count(), "load_start": load0,
        "load_end": os.getloadavg() if hasattr(os, "getloadavg") else (math.nan,) * 3,
    }


def _snr_label(s: float) -> str:
    return "noiseless" if math.isinf(s) else f"{s:g} dB"


def report(r: dict) -> str:
    """The benchmark's printed summary: setup, the table and the verdicts."""
    peer, info = r["peer"], r["peer_info"]
    snrs = sorted(r["snr_counts"])  # inf sorts last
    q = r["decimation"]
    if q == 1:
        mr_input = (f"the full signals, ({info['n_train']} | {info['n_test']}, "
                    f"{info['channels']}, {r['samples']}) float32 [m/s^2] at {r['fs']:g} Hz, "
                    "not resampled or normalised")
    else:
        mr_input = (f"the signals decimated by {q} (scipy.signal.decimate, FIR, zero phase, "
                    f"timed: {r['decimate_s']:.1f} s): {r['samples_full']} -> {r['samples']} "
                    f"samples, fs {r['fs']:g} -> {r['fs'] / q:g} Hz, keeping the piston orders "
                    f"up to {highest_piston_order(r['fs'], q, r['shaft_hz'])} of the fastest "
                    f"shaft ({r['shaft_hz']:.2f} Hz)")
    dil = info.get("dilations") or []
    lines = [
        f"split: {r['split']} (models.evaluation.group_split, test_size {TEST_SIZE}, "
        f"seed {r['seed']}); {r['n_rows']} recordings, target grade",
        "test recordings per SNR: " + ", ".join(f"{_snr_label(s)} {r['snr_counts'][s]}"
                                                for s in snrs),
        f"MiniRocket: MiniRocketClassifier(random_state={r['seed']}, n_jobs={info['threads']})"
        f" = MiniRocket ({info['n_features']} features, {len(dil)} dilations "
        f"{min(dil, default=0)}..{max(dil, default=0)}) + StandardScaler(with_mean=False) + "
        "RidgeClassifierCV(alphas=logspace(-3, 3, 10)); input: " + mr_input,
        f"MiniRocket in Python {info['python']}: aeon {info['aeon']}, numba {info['numba']}, "
        f"numpy {info['numpy']}, scikit-learn {info['sklearn']}; numba warm-up "
        f"{info['warmup_s']:.1f} s (not counted)",
        f"ours: models.make_classifier(kind, variant=..., random_state={r['seed']}) on the "
        "recording table (its fs and omega: the shaft speed; feature extraction / resampling "
        "included in the times); ref = given a known-healthy recording of each test unit and "
        "operating point",
        f"threads: {r['threads']} for every model; times: wall clock of fit on the training "
        "rows + predict of the test rows, data in memory",
        f"machine: {r['cpus']} CPUs; load average (1/5/15 min) "
        f"{'/'.join(f'{v:.2f}' for v in r['load_start'])} at the start, "
        f"{'/'.join(f'{v:.2f}' for v in r['load_end'])} at the end",
        "",
    ]
    head = (f"{'model':<26}{'ref':>4}{'accuracy':>16}"
            + "".join(f"{_snr_label(s):>11}" for s in snrs)
            + f"{'fit [s]':>10}{'predict [s]':>13}{'total [s]':>11}")
    lines += [head, "-" * len(head)]
    for row in [*r["rows"], peer]:
        acc = f"{row['accuracy']:.3f} ({int(row['correct'].sum())}/{row['n']})"
        lines.append(f"{row['name']:<26}{'yes' if row['reference'] else 'no':>4}{acc:>16}"
                     + "".join(f"{row['by_snr'].get(s, math.nan):>11.3f}" for s in snrs)
                     + f"{row['fit_s']:>10,.1f}{row['predict_s']:>13,.2f}"
                     f"{row['total_s']:>11,.1f}")
    n = peer["n"]
    lines += ["", f"binomial standard error of an accuracy on {n} test rows: <= "
              f"{0.5 / math.sqrt(n):.3f} overall, about {0.5 / math.sqrt(n / len(snrs)):.2f} "
              "per SNR"]
    best = best_of(r["rows"])
    free = best_of([row for row in r["rows"] if not row["reference"]] or r["rows"])
    groups = [("best of ours", best)]
    if free is not best:
        groups.append(("best of ours without a reference recording", free))
    for title, row in groups:
        mc = mcnemar(row, peer)
        winner = ("ours" if row["accuracy"] > peer["accuracy"] else
                  "MiniRocket" if row["accuracy"] < peer["accuracy"] else "neither")
        lines += [
            "",
            f"{title}: {row['name']} (accuracy {row['accuracy']:.3f} +- {row['stderr']:.3f}, "
            f"{row['total_s']:,.1f} s); MiniRocket {peer['accuracy']:.3f} +- "
            f"{peer['stderr']:.3f}, {peer['total_s']:,.1f} s",
            f"  more accurate: {winner}; same test rows: {mc['only_ours']} right only by ours, "
            f"{mc['only_peer']} only by MiniRocket (exact McNemar p = {mc['p']:.3g})",
            *verdicts(row, peer),
        ]
    both = [row["name"] for row in r["rows"] if all(meets(row, peer))]
    lines += ["", "our models meeting both targets: " + (", ".join(both) or "none")]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; see ``--help``."""
    ap = argparse.ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0],
                                 epilog="\n\n".join(__doc__.split("\n\n")[1:]),
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", type=Path, default=Path("data/default"),
                    help="dataset directory; generated there if missing (default data/default)")
    ap.add_argument("--seed", type=int, default=0,
                    help="seed of the split and of every model (default 0)")
    ap.add_argument("--threads", type=int, default=1,
                    help="threads of every model (default 1)")
    ap.add_argument("--no-cnn", action="store_true", help="leave the CNN out (about 2-3 min)")
    ap.add_argument("--decimate", type=int, default=1, metavar="Q",
                    help="decimate MiniRocket's input by Q (default 1: the full signal)")
    ap.add_argument("--minirocket-python", metavar="PATH",
                    help="Python that runs aeon (default: this one if it has aeon, "
                         "else .bench-venv/bin/python)")
    ap.add_argument("--quiet", action="store_true", help="no status lines on stderr")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    if args.threads < 1:
        raise UserError(f"--threads must be >= 1, got {args.threads}")
    if args.decimate < 1:
        raise UserError(f"--decimate must be >= 1, got {args.decimate}")
    python = find_aeon_python(args.minirocket_python)  # before generating or reading anything
    table = load_dataset(args.data, quiet=args.quiet)
    result = run_benchmark(table, seed=args.seed, threads=args.threads, cnn=not args.no_cnn,
                           decimation=args.decimate, python=python, quiet=args.quiet)
    print(f"pumpwear classifiers vs aeon MiniRocket on {args.data}")
    print(report(result))
    print(f"benchmark wall time: {time.perf_counter() - t0:.0f} s (reading the data included)")
    return 0


if __name__ == "__main__":
    raise SystemExit(run(main, prog=PROG))
