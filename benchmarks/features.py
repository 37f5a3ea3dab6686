"""``python -m benchmarks.features``: the pumpwear feature extractor against tsfresh.

    python -m benchmarks.features [--data data/default] [--n 200] [--seed 0] [--workers 1]
                                  [--tsfresh-n 48] [--tsfresh-python PATH]

Both extractors see the same ``n`` recordings of the default dataset (generated
first with ``python -m pipelines.generate --out DIR --quiet`` when ``--data`` does
not exist), chosen deterministically by ``--seed``, stratified by grade (equal
shares) and, within each grade, by unit (every unit covered):

- ``features.FeatureExtractor()`` (defaults; the shaft speed from the table's
  ``omega``, as the dataset gives it), and the same with ``omega`` dropped, so
  that the shaft speed is estimated from the signals as tsfresh would have to;
- ``tsfresh.extract_features`` with ``EfficientFCParameters`` on every channel,
  NaN/inf imputed by ``tsfresh.utilities.dataframe_functions.impute``.

Both run with ``--workers`` processes (tsfresh ``n_jobs``; 1 = serial, in
process), each limited to one BLAS / OpenMP thread (tsfresh's pool otherwise
oversubscribes the cores: 2 recordings with ``n_jobs=2`` took 177 s here instead
of 21 s), on data already in memory: reading the dataset and building tsfresh's
frame are not timed. Ours is timed three times (median reported), tsfresh once.
tsfresh takes about 18 s per recording (7 channels x 20000 samples) with one
worker and 10-15 s with two on this 2-core machine, depending on its other load
(``augmented_dickey_fuller`` is more than half of it), so by default it is
measured on a stratified subset of ``--tsfresh-n`` = 48 of the ``n`` recordings
(2 per unit and grade) and its time for ``n`` is that time scaled linearly
(``x n / tsfresh-n``; its cost is the same per series); the speed-up is given
both on those 48 recordings (both measured) and for ``n``. ``--tsfresh-n``
equal to ``n`` measures all of them (35-50 min with 2 workers here). The
default run takes about 15 min here with one worker, 13 min with two.

Accuracy: the same random forest (:data:`FOREST`, fixed ``random_state``) on each
feature set, target ``grade``, out-of-fold predictions of a leave-one-unit-out
cross-validation (``LeaveOneGroupOut`` on ``unit_id``: the recordings of one unit
are near-identical, a random row split would leak them). The accuracy target is
judged on the recordings that both extractors computed.

Targets (issue 4): at least 100 times faster than tsfresh, with an accuracy no
lower. The printed table says whether each is met.

Environment. tsfresh is a benchmark-only dependency (extra ``bench``: tsfresh,
aeon, psutil) and is kept out of the project's venv: it brings numba, stumpy and
statsmodels, and the extra's aeon (1.6) holds numba, numpy (2.3) and pandas
(3.0) below the project venv's versions. The benchmark runs tsfresh in a
subprocess (``benchmarks/_tsfresh_worker.py``) of a separate venv, exchanging
``.npz`` files in a temporary directory; our extractor runs in the calling
interpreter. Make that venv once, from the repository root::

    python3 -m venv .bench-venv
    .bench-venv/bin/pip install "torch>=2.2,<2.14" -e ".[bench]"

(keep the torch bound on the same command line: ``-e .`` installs the project's
dependencies too, and an unbounded torch would be a CUDA build), or, lighter,
``.bench-venv/bin/pip install tsfresh``. Then run the benchmark with the
project's Python (``.venv/bin/python -m benchmarks.features``) or with
``.bench-venv/bin/python -m benchmarks.features``. tsfresh's interpreter is, in
order: ``--tsfresh-python``, the calling one if it imports tsfresh, then
``.bench-venv/bin/python``; if none imports tsfresh the benchmark stops at once
with these commands.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd
from sklearn.ensemble import RandomForestClassifier
from sklearn.model_selection import LeaveOneGroupOut
from threadpoolctl import threadpool_limits

from benchmarks._env import EnvironmentMissingError, find_python
from features import FeatureExtractor
from pipelines.cli import UserError, run
from simulate.schema import is_channel_name
from simulate.support import process_pool

PROG = "python -m benchmarks.features"
ROOT = Path(__file__).resolve().parent.parent
WORKER = Path(__file__).resolve().parent / "_tsfresh_worker.py"
#: Exit code of the worker when tsfresh is not importable (``_tsfresh_worker.NO_TSFRESH``).
NO_TSFRESH = 3
#: The one classifier every feature set is scored with (fixed hyperparameters and seed).
FOREST = {
    "n_estimators": 500,
    "max_features": "sqrt",
    "min_samples_leaf": 1,
    "class_weight": None,
    "random_state": 0,
}
SETUP = (
    'python3 -m venv .bench-venv && .bench-venv/bin/pip install "torch>=2.2,<2.14" '
    '-e ".[bench]"   (or: .bench-venv/bin/pip install tsfresh)'
)


# ---------------------------------------------------------------------------- selection
def _allocate(capacity: np.ndarray, n: int, priority: np.ndarray) -> np.ndarray:
    """Split ``n`` over cells in proportion to ``capacity`` (largest remainder).

    Remainders are handed out by largest fractional part, ties by ascending
    ``priority``. No cell gets more than its capacity (``n <= capacity.sum()``).
    """
    quota = n * capacity / capacity.sum()
    take = np.floor(quota + 1e-9).astype(int)
    frac = quota - take
    for i in np.lexsort((priority, -frac))[: n - int(take.sum())]:
        take[i] += 1
    return take


def select_recordings(meta: pd.DataFrame, n: int, seed: int = 0) -> np.ndarray:
    """Positions of ``n`` rows, stratified by ``grade`` then ``unit_id``, deterministic.

    Each grade gets a share of ``n`` proportional to its rows (equal for the
    default dataset); within a grade, its share is split over the units in
    proportion to their rows, the leftover picks going first to the units picked
    least so far, so that every unit is covered once ``n`` allows it; within a
    (grade, unit) cell the rows are drawn at random. Applied to its own result
    with a smaller ``n`` it gives a nested, equally stratified subset.

    Parameters
    ----------
    meta : pandas.DataFrame
        At least the columns ``grade`` and ``unit_id``, one row per recording.
    n : int
        Recordings to select.
    seed : int
        Seed of the draws and tie-breaks.

    Returns
    -------
    numpy.ndarray of int
        Sorted positions (``iloc``) into ``meta``.

    Raises
    ------
    ValueError
        If a column is missing, or ``n`` exceeds the rows or is smaller than the
        number of grades or of units (which could then not all be covered).
    """
    missing = [c for c in ("grade", "unit_id") if c not in meta.columns]
    if missing:
        raise ValueError(f"the dataset has no column(s) {', '.join(missing)}")
    grades = meta["grade"].astype(str).to_numpy()
    units = meta["unit_id"].to_numpy()
    g_names, u_names = np.unique(grades), np.unique(units)
    if (
        isinstance(n, bool)
        or not isinstance(n, int | np.integer)
        or n > len(meta)
        or n < max(len(g_names), len(u_names))
    ):
        raise ValueError(
            f"n must be an integer from {max(len(g_names), len(u_names))} (the "
            f"number of grades / units) to {len(meta)} (the recordings), got {n!r}"
        )
    rng = np.random.default_rng(seed)
    g_take = _allocate(
        np.array([(grades == g).sum() for g in g_names], float),
        int(n),
        rng.permutation(len(g_names)),
    )
    picked = np.zeros(len(u_names), dtype=int)  # picks per unit so far
    chosen = []
    for g, k in zip(g_names, g_take, strict=True):
        cells = [np.flatnonzero((grades == g) & (units == u)) for u in u_names]
        cap = np.array([len(c) for c in cells], float)
        order = np.lexsort((rng.permutation(len(u_names)), picked))  # least picked first
        priority = np.empty(len(u_names), dtype=int)
        priority[order] = np.arange(len(u_names))
        u_take = _allocate(cap, int(k), priority) if k else np.zeros(len(u_names), int)
        for j, (rows, m) in enumerate(zip(cells, u_take, strict=True)):
            if m:
                chosen.append(rng.choice(rows, size=int(m), replace=False))
                picked[j] += m
    return np.sort(np.concatenate(chosen))


def composition(meta: pd.DataFrame) -> str:
    """``"healthy 50, mild 50, ...; units 0..5, 33-34 each"`` for a selection."""
    g = meta["grade"].astype(str).value_counts(sort=False)
    order = (
        meta.drop_duplicates("grade").sort_values("grade_index")["grade"].astype(str)
        if "grade_index" in meta.columns
        else sorted(g.index)
    )
    u = meta["unit_id"].value_counts()
    span = f"{u.min()}" if u.min() == u.max() else f"{u.min()}-{u.max()}"
    return ", ".join(f"{name} {g[name]}" for name in order) + f"; {len(u)} units, {span} each"


# ---------------------------------------------------------------------------- extraction
def _extract_chunk(table: pd.DataFrame, channels: list[str]) -> pd.DataFrame:
    with threadpool_limits(limits=1):  # one core per worker, as tsfresh's side
        return FeatureExtractor(channels=channels).fit_transform(table)


def time_ours(
    table: pd.DataFrame, channels: Sequence[str], *, workers: int = 1, repeats: int = 3
) -> tuple[pd.DataFrame, list[float]]:
    """Features of ``table`` by ``FeatureExtractor(channels=channels)`` and the wall times.

    Parameters
    ----------
    table : pandas.DataFrame
        Recordings table (channel columns of sample arrays [m/s^2], ``fs`` [Hz],
        optionally ``omega`` [rad/s]; without it the shaft speed is estimated).
    channels : sequence of str
        Channels to use.
    workers : int
        1: in this process; more: the rows split into ``4 * workers`` chunks over a
        pool of that many processes (started, like tsfresh's, inside the timing).
    repeats : int
        Timed runs (the features of the last one are returned).

    Returns
    -------
    features : pandas.DataFrame
        One row per recording (the table's index).
    seconds : list of float
        Wall time of each run [s].
    """
    if workers < 1 or repeats < 1:
        raise ValueError(f"workers and repeats must be >= 1, got {workers}, {repeats}")
    channels = list(channels)
    times, feats = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        if workers == 1:
            feats = _extract_chunk(table, channels)
        else:
            parts = [p for p in np.array_split(np.arange(len(table)), 4 * workers) if p.size]
            with process_pool(workers, threads=None) as ex:  # fork where it exists
                futs = [ex.submit(_extract_chunk, table.iloc[p], channels) for p in parts]
                feats = pd.concat([f.result() for f in futs])
        times.append(time.perf_counter() - t0)
    return feats, times


def find_tsfresh_python(explicit: str | os.PathLike | None = None) -> str:
    """The interpreter that runs tsfresh: ``explicit``, this one, or ``.bench-venv``'s.

    Raises
    ------
    UserError
        If none of them imports tsfresh; the message says how to make the venv.
    """
    try:
        return find_python("tsfresh", "import tsfresh", SETUP, "--tsfresh-python", explicit)
    except EnvironmentMissingError as exc:
        raise UserError(str(exc)) from None


def run_tsfresh(
    table: pd.DataFrame,
    channels: Sequence[str],
    *,
    python: str,
    workers: int = 1,
    show_progress: bool = False,
) -> tuple[pd.DataFrame, dict]:
    """tsfresh ``EfficientFCParameters`` features of ``table``, in a subprocess of ``python``.

    Returns
    -------
    features : pandas.DataFrame
        Imputed tsfresh features, one row per recording (the table's index).
    info : dict
        The worker's JSON report: ``seconds`` (extraction wall time [s]), counts
        and versions.
    """
    channels = list(channels)
    arrays = [[np.asarray(v, dtype=np.float32) for v in table[c]] for c in channels]
    lengths = {a.size for col in arrays for a in col}
    if len(lengths) != 1:
        raise ValueError(
            f"recordings of different lengths ({sorted(lengths)} samples): "
            "the tsfresh frame needs one length"
        )
    signals = np.stack([np.stack(col) for col in arrays], axis=1)  # (recordings, channels, N)
    with tempfile.TemporaryDirectory(prefix="pumpwear-tsfresh-") as tmp:
        src, dst = Path(tmp) / "signals.npz", Path(tmp) / "features.npz"
        np.savez(src, signals=signals, channels=np.asarray(channels, dtype=str))
        del signals, arrays
        cmd = [python, str(WORKER), str(src), str(dst), "--workers", str(workers)]
        if show_progress:
            cmd.append("--progress")
        proc = subprocess.run(
            cmd,
            stdout=subprocess.PIPE,
            stderr=None if show_progress else subprocess.PIPE,
            text=True,
        )
        if proc.returncode == NO_TSFRESH:
            raise UserError(f"{(proc.stderr or '').strip()}. Make the benchmark venv: {SETUP}")
        if proc.returncode != 0:
            tail = "\n".join((proc.stderr or "").strip().splitlines()[-15:])
            raise RuntimeError(f"the tsfresh worker failed (exit {proc.returncode}):\n{tail}")
        info = json.loads(proc.stdout.strip().splitlines()[-1])
        with np.load(dst, allow_pickle=False) as z:
            feats = pd.DataFrame(
                z["features"], columns=[str(s) for s in z["names"]], index=table.index
            )
    return feats, info


# ---------------------------------------------------------------------------- scoring
def grouped_cv_accuracy(
    X: pd.DataFrame | np.ndarray,
    y: Sequence,
    groups: Sequence,
    *,
    workers: int = 1,
    forest: dict | None = None,
) -> dict:
    """Out-of-fold accuracy of a random forest in a leave-one-group-out CV.

    Non-finite features (inf) are set to NaN, which the forest handles.

    Parameters
    ----------
    X : array_like (recordings, features)
    y, groups : array_like (recordings,)
        Labels and groups (the held-out unit of each fold).
    workers : int
        Threads of the forest (no effect on the result).
    forest : dict, optional
        ``RandomForestClassifier`` hyperparameters; default :data:`FOREST`.

    Returns
    -------
    dict
        ``accuracy`` [1] (pooled over all out-of-fold predictions), ``correct``,
        ``total``, ``folds`` (accuracy of each held-out group) and
        ``stderr`` (binomial standard error of ``accuracy``).
    """
    A = np.asarray(X, dtype=float)
    A = np.where(np.isinf(A), np.nan, A)
    y = np.asarray(y)
    groups = np.asarray(groups)
    if len(np.unique(groups)) < 2:
        raise ValueError("grouped cross-validation needs at least two groups")
    pred = np.empty_like(y)
    folds = []
    for train, test in LeaveOneGroupOut().split(A, y, groups):
        model = RandomForestClassifier(**(FOREST if forest is None else forest), n_jobs=workers)
        pred[test] = model.fit(A[train], y[train]).predict(A[test])
        folds.append(float(np.mean(pred[test] == y[test])))
    correct = int(np.sum(pred == y))
    acc = correct / len(y)
    return {
        "accuracy": acc,
        "correct": correct,
        "total": len(y),
        "folds": folds,
        "stderr": math.sqrt(acc * (1 - acc) / len(y)),
    }


# ---------------------------------------------------------------------------- benchmark
def load_dataset(data: Path, *, quiet: bool = False) -> pd.DataFrame:
    """``pandas.read_parquet(data)``, generating the default dataset there first if missing."""
    if not data.exists():
        if not quiet:
            print(
                f"{data} does not exist: generating the default dataset there "
                "(python -m pipelines.generate --quiet)",
                file=sys.stderr,
            )
        subprocess.run(
            [sys.executable, "-m", "pipelines.generate", "--out", str(data), "--quiet"], check=True
        )
    try:
        return pd.read_parquet(data)
    except (OSError, ValueError) as exc:
        raise UserError(f"{data}: not a readable dataset ({exc})") from None


def run_benchmark(
    table: pd.DataFrame,
    *,
    n: int = 200,
    seed: int = 0,
    workers: int = 1,
    tsfresh_n: int = 48,
    tsfresh_python: str | None = None,
    quiet: bool = False,
) -> dict:
    """Select, extract with both, score; the numbers that :func:`report` prints.

    Parameters
    ----------
    table : pandas.DataFrame
        The dataset (``pandas.read_parquet``).
    n, seed : int
        Recordings compared and the seed of their selection.
    workers : int
        Processes of each extractor and of the forests.
    tsfresh_n : int
        Recordings (a stratified subset of the ``n``) that tsfresh is run on.
    tsfresh_python : str, optional
        Interpreter of the tsfresh worker; default :func:`find_tsfresh_python`.
    quiet : bool
        No status lines on stderr.
    """
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    if not 1 <= tsfresh_n <= n:
        raise ValueError(f"tsfresh-n must be from 1 to n = {n}, got {tsfresh_n}")
    python = tsfresh_python or find_tsfresh_python()  # fail before any work
    channels = [c for c in table.columns if is_channel_name(c)]
    if not channels:
        raise ValueError("the dataset has no channel columns (<point>_<axis>)")
    missing = [c for c in ("fs", "omega", "grade", "unit_id") if c not in table.columns]
    if missing:
        raise ValueError(f"the dataset has no column(s) {', '.join(missing)}")
    try:
        sel = select_recordings(table, n, seed)
    except ValueError as exc:
        raise ValueError(f"--n {n}: {exc}") from None
    data = table.iloc[sel].reset_index(drop=True)
    try:
        sub = select_recordings(data, tsfresh_n, seed)
    except ValueError as exc:
        raise ValueError(f"--tsfresh-n {tsfresh_n}: {exc}") from None
    inputs = data[["recording_id", "fs", "omega", *channels]]

    def say(msg: str) -> None:
        if not quiet:
            print(msg, file=sys.stderr, flush=True)

    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else math.nan
    say(f"pumpwear FeatureExtractor on {n} recordings (3 runs) ...")
    ours, t_ours = time_ours(inputs, channels, workers=workers)
    ours_sub, t_ours_sub = time_ours(inputs.iloc[sub], channels, workers=workers)
    say("... and with the shaft speed estimated (omega dropped) ...")
    est, t_est = time_ours(inputs.drop(columns="omega"), channels, workers=workers)
    _, t_est_sub = time_ours(inputs.drop(columns="omega").iloc[sub], channels, workers=workers)
    per_rec = 18.0 if workers == 1 else 21.0 / workers  # [s], measured on 2 cores
    say(
        f"tsfresh EfficientFCParameters on {tsfresh_n} recordings with {python} "
        f"(about {per_rec * tsfresh_n / 60:.0f} min on a 2-core machine) ..."
    )
    tsf, info = run_tsfresh(
        inputs.iloc[sub],
        channels,
        python=python,
        workers=workers,
        show_progress=not quiet and sys.stderr.isatty(),
    )
    say("grouped cross-validation of the forests ...")
    y, groups = data["grade"].astype(str).to_numpy(), data["unit_id"].to_numpy()
    acc = {
        "ours": grouped_cv_accuracy(ours, y, groups, workers=workers),
        "ours_sub": grouped_cv_accuracy(ours.iloc[sub], y[sub], groups[sub], workers=workers),
        "est": grouped_cv_accuracy(est, y, groups, workers=workers),
        "est_sub": grouped_cv_accuracy(est.iloc[sub], y[sub], groups[sub], workers=workers),
        "tsfresh_sub": grouped_cv_accuracy(tsf, y[sub], groups[sub], workers=workers),
    }
    med = statistics.median
    return {
        "n": n,
        "seed": seed,
        "workers": workers,
        "tsfresh_n": tsfresh_n,
        "rows": len(table),
        "composition": composition(data),
        "composition_sub": composition(data.iloc[sub]),
        "units": int(data["unit_id"].nunique()),
        "channels": channels,
        "samples": int(np.asarray(data[channels[0]].iloc[0]).size),
        "features_ours": ours.shape[1],
        "features_tsfresh": tsf.shape[1],
        "ours_s": med(t_ours),
        "ours_sub_s": med(t_ours_sub),
        "est_s": med(t_est),
        "est_sub_s": med(t_est_sub),
        "tsfresh_sub_s": info["seconds"],
        "tsfresh_info": info,
        "tsfresh_s": info["seconds"] * n / tsfresh_n,
        "accuracy": acc,
        "ours_nonfinite": int((~np.isfinite(ours.to_numpy())).sum()),
        "same_subset_check": bool(
            len(ours_sub) == len(sub)
            and np.allclose(ours_sub.to_numpy(), ours.iloc[sub].to_numpy(), equal_nan=True)
        ),
        "cpus": os.cpu_count(),
        "load": load,
    }


def report(r: dict) -> str:
    """The benchmark's printed summary (a table and the verdicts)."""
    n, k, info, a = r["n"], r["tsfresh_n"], r["tsfresh_info"], r["accuracy"]
    full = k == n
    w = r["workers"]

    def fmt_acc(d: dict | None) -> str:
        return "n/a" if d is None else f"{d['accuracy']:.3f} ({d['correct']}/{d['total']})"

    rows = [
        (
            "pumpwear FeatureExtractor",
            r["features_ours"],
            r["ours_sub_s"],
            r["ours_s"],
            False,
            a["ours_sub"],
            a["ours"],
        ),
        (
            "  same, shaft speed estimated",
            r["features_ours"],
            r["est_sub_s"],
            r["est_s"],
            False,
            a["est_sub"],
            a["est"],
        ),
        (
            f"tsfresh {info['tsfresh']} Efficient",
            r["features_tsfresh"],
            r["tsfresh_sub_s"],
            r["tsfresh_s"],
            not full,
            a["tsfresh_sub"],
            a["tsfresh_sub"] if full else None,
        ),
    ]
    head_k, head_n = f"time {k} rec [s]", f"time {n} rec [s]"
    lines = [
        f"recordings: {n} of the dataset's {r['rows']} (seed {r['seed']}; {r['composition']}), "
        f"{len(r['channels'])} channels x {r['samples']} samples",
    ]
    if full:
        lines.append(f"tsfresh: measured on all {n} recordings")
    else:
        lines.append(
            f"tsfresh: measured on a stratified subset of {k} of them "
            f"({r['composition_sub']}); its time for {n} is the measured time x "
            f"{n}/{k} (linear scaling), marked *"
        )
    lines += [
        f"workers: {w} for both (tsfresh n_jobs={info['n_jobs']}); ours: median of 3 runs, "
        "tsfresh: one run; data in memory (reading and tsfresh's frame not timed)",
        f"machine: {r['cpus']} CPUs, load average {r['load']:.1f} at the start; "
        f"tsfresh in Python {info['python']}, numpy {info['numpy']}, pandas {info['pandas']}",
        f"forest: RandomForestClassifier({', '.join(f'{k_}={v}' for k_, v in FOREST.items())}), "
        f"target grade; accuracy of the out-of-fold predictions of a leave-one-unit-out CV "
        f"({r['units']} folds, LeaveOneGroupOut on unit_id)",
        "",
        f"{'extractor':<31}{'features':>9}{head_k:>18}{'ms/rec':>10}{head_n:>18}"
        f"{'CV acc, ' + str(k) + ' rec':>18}{'CV acc, ' + str(n) + ' rec':>19}",
    ]
    for name, nf, t_k, t_n, extrap, acc_k, acc_n in rows:
        t_n_txt = f"{t_n:,.1f}{'*' if extrap else ' '}"
        lines.append(
            f"{name:<31}{nf:>9}{t_k:>18,.2f}{1e3 * t_k / k:>10,.1f}{t_n_txt:>18}"
            f"{fmt_acc(acc_k):>18}{fmt_acc(acc_n):>19}"
        )
    speed_k = r["tsfresh_sub_s"] / r["ours_sub_s"]
    speed_n = r["tsfresh_s"] / r["ours_s"]
    est_k = r["tsfresh_sub_s"] / r["est_sub_s"]
    ours_k, ts_k = a["ours_sub"], a["tsfresh_sub"]
    lines += [
        "",
        f"speed-up on the same {k} recordings (both measured): {speed_k:,.0f}x "
        f"({est_k:,.0f}x with the shaft speed estimated); for {n} recordings"
        f"{' (tsfresh extrapolated)' if not full else ''}: {speed_n:,.0f}x",
        f"accuracy standard error (binomial): ours {ours_k['stderr']:.3f}, "
        f"tsfresh {ts_k['stderr']:.3f} on {k}; per-fold accuracy ours "
        f"{min(ours_k['folds']):.2f}-{max(ours_k['folds']):.2f}, tsfresh "
        f"{min(ts_k['folds']):.2f}-{max(ts_k['folds']):.2f}",
        f"tsfresh features: {info['nonfinite_values']} non-finite values imputed "
        f"({info['nonfinite_columns']} all-NaN columns); ours: {r['ours_nonfinite']} non-finite",
        f"target >= 100x faster: {'met' if speed_k >= 100 else 'NOT met'} ({speed_k:,.0f}x)",
        f"target accuracy no lower (on the {k} recordings both computed): "
        f"{'met' if ours_k['accuracy'] >= ts_k['accuracy'] else 'NOT met'} "
        f"({ours_k['accuracy']:.3f} vs {ts_k['accuracy']:.3f})",
    ]
    if not r["same_subset_check"]:
        lines.append("WARNING: our features of the subset differ from those of the full run")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; see ``--help``."""
    ap = argparse.ArgumentParser(
        prog=PROG,
        description=__doc__.split("\n\n")[0],
        epilog="\n\n".join(__doc__.split("\n\n")[1:]),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument(
        "--data",
        type=Path,
        default=Path("data/default"),
        help="dataset directory; generated there if missing (default data/default)",
    )
    ap.add_argument("--n", type=int, default=200, help="recordings compared (default 200)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the selection (default 0)")
    ap.add_argument(
        "--workers", type=int, default=1, help="processes of each extractor (default 1)"
    )
    ap.add_argument(
        "--tsfresh-n",
        type=int,
        default=48,
        metavar="K",
        help="recordings tsfresh runs on, a stratified subset of the n "
        "(default 48; = n for the full measurement)",
    )
    ap.add_argument(
        "--tsfresh-python",
        metavar="PATH",
        help="Python that runs tsfresh (default: this one if it has tsfresh, "
        "else .bench-venv/bin/python)",
    )
    ap.add_argument("--quiet", action="store_true", help="no status lines on stderr")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    if args.workers < 1:
        raise UserError(f"--workers must be >= 1, got {args.workers}")
    if not 1 <= args.tsfresh_n <= args.n:
        raise UserError(f"--tsfresh-n must be from 1 to --n ({args.n}), got {args.tsfresh_n}")
    python = find_tsfresh_python(args.tsfresh_python)  # before generating or reading anything
    table = load_dataset(args.data, quiet=args.quiet)
    result = run_benchmark(
        table,
        n=args.n,
        seed=args.seed,
        workers=args.workers,
        tsfresh_n=args.tsfresh_n,
        tsfresh_python=python,
        quiet=args.quiet,
    )
    print(f"pumpwear features vs tsfresh (EfficientFCParameters) on {args.data}")
    print(report(result))
    print(f"benchmark wall time: {time.perf_counter() - t0:.0f} s (reading the data included)")
    return 0


if __name__ == "__main__":
    raise SystemExit(run(main, prog=PROG))
