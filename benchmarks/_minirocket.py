"""The MiniRocket peer (aeon), run in the benchmark venv through ``_minirocket_worker.py``.

aeon is a benchmark-only dependency kept out of the project's venv (it holds numpy and
pandas below the project's versions). Make the venv once, from the repository root::

    python3 -m venv .bench-venv && .bench-venv/bin/pip install aeon

The worker reads and writes ``.npz`` files only (``allow_pickle=False``).
"""

from __future__ import annotations

import json
import os
import subprocess
import tempfile
from pathlib import Path

import numpy as np
import scipy.stats

from benchmarks._env import EnvironmentMissingError, find_python

WORKER = Path(__file__).resolve().parent / "_minirocket_worker.py"
#: Exit code of the worker when aeon is not importable (``_minirocket_worker.NO_AEON``).
NO_AEON = 3
SETUP = "python3 -m venv .bench-venv && .bench-venv/bin/pip install aeon"

__all__ = ["SETUP", "EnvironmentMissingError", "find_aeon_python", "mcnemar", "run_minirocket"]


def find_aeon_python(explicit: str | os.PathLike | None = None) -> str:
    """The interpreter that runs aeon: ``explicit``, this one, or ``.bench-venv``'s.

    Raises
    ------
    EnvironmentMissingError
        If none of them imports aeon; the message says how to make the venv.
    """
    return find_python(
        "aeon",
        "import aeon.classification.convolution_based",
        SETUP,
        "--minirocket-python",
        explicit,
    )


def run_minirocket(
    X_train: np.ndarray,
    y_train: np.ndarray,
    X_test: np.ndarray,
    *,
    python: str,
    seed: int = 0,
    threads: int = 1,
) -> dict:
    """aeon's ``MiniRocketClassifier`` fitted on ``X_train`` and predicting ``X_test``.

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
        np.savez(
            src,
            X_train=np.asarray(X_train, dtype=np.float32),
            y_train=np.asarray(y_train).astype(str),
            X_test=np.asarray(X_test, dtype=np.float32),
        )
        cmd = [
            python,
            str(WORKER),
            str(src),
            str(dst),
            "--threads",
            str(threads),
            "--seed",
            str(seed),
        ]
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode == NO_AEON:
            raise EnvironmentMissingError(
                f"{proc.stderr.strip()}. Make the benchmark venv: {SETUP}"
            )
        if proc.returncode != 0:
            tail = "\n".join(proc.stderr.strip().splitlines()[-15:])
            raise RuntimeError(f"the MiniRocket worker failed (exit {proc.returncode}):\n{tail}")
        info = json.loads(proc.stdout.strip().splitlines()[-1])
        with np.load(dst, allow_pickle=False) as z:
            info["y_pred"] = z["y_pred"].astype(str)
    if info["y_pred"].shape != (len(X_test),):
        raise RuntimeError(
            f"the MiniRocket worker returned {info['y_pred'].shape} predictions "
            f"for {len(X_test)} test cases"
        )
    return info


def mcnemar(correct_a: np.ndarray, correct_b: np.ndarray) -> dict:
    """Exact McNemar test of two models scored on the same rows (boolean "right" arrays).

    Returns ``only_a``, ``only_b`` (rows only that model classifies right) and ``p`` (the
    two-sided exact binomial p-value of the discordant rows; 1.0 if there are none).
    """
    a, b = np.asarray(correct_a, dtype=bool), np.asarray(correct_b, dtype=bool)
    if a.shape != b.shape:
        raise ValueError(f"rows scored on different test sets ({a.size} vs {b.size} rows)")
    only_a, only_b = int(np.sum(a & ~b)), int(np.sum(~a & b))
    p = scipy.stats.binomtest(only_a, only_a + only_b, 0.5).pvalue if only_a + only_b else 1.0
    return {"only_a": only_a, "only_b": only_b, "p": float(p)}
