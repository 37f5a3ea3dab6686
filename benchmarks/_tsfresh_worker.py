"""tsfresh side of ``benchmarks.features``, run as a script by the benchmark venv's Python.

    python benchmarks/_tsfresh_worker.py SIGNALS.npz FEATURES.npz [--workers N] [--progress]

Reads ``signals`` (recordings, channels, samples) float32 acceleration [m/s^2] and
``channels`` (names) from ``SIGNALS.npz``, builds tsfresh's input (a frame with
``id``, ``time`` and one value column per channel, which tsfresh melts to its long
format ``id, time, kind, value`` itself) and times ``tsfresh.extract_features``
with ``EfficientFCParameters`` (``n_jobs = 0``, serial in this process, for one
worker; ``n_jobs = N`` pool processes otherwise), each process with one BLAS /
OpenMP thread (``*_NUM_THREADS=1``, set before numpy is imported: with the
libraries' default threads, ``N`` pool processes oversubscribe the cores and
tsfresh ran several times slower here). Building the frame is not timed.
The features, NaN/inf imputed by ``tsfresh.utilities.dataframe_functions.impute``
(after the timing), go to ``FEATURES.npz`` (``features`` (recordings, F) float64,
``names``); one JSON line on stdout gives the time and counts.

It imports numpy, pandas and tsfresh only (no pumpwear module), so it runs in a
venv that holds tsfresh alone. Exit code 3 with a one-line message when tsfresh
cannot be imported. No pickle is written or read (``allow_pickle=False``).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
import warnings

#: Environment variables that bound the BLAS / OpenMP threads of each process.
_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS")
#: Exit code when tsfresh is not importable (the benchmark turns it into a clear message).
NO_TSFRESH = 3


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="_tsfresh_worker.py", description=__doc__.split("\n\n")[0])
    ap.add_argument("signals")
    ap.add_argument("out")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--progress", action="store_true", help="tsfresh's progress bar on stderr")
    args = ap.parse_args(argv)
    for var in _THREAD_VARS:
        os.environ[var] = "1"  # inherited by tsfresh's pool processes
    try:
        import numpy as np
        import pandas as pd
        import tsfresh
        from tsfresh import extract_features
        from tsfresh.feature_extraction import EfficientFCParameters
        from tsfresh.utilities.dataframe_functions import impute
    except ImportError as exc:
        print(f"tsfresh is not importable by {sys.executable}: {exc}", file=sys.stderr)
        return NO_TSFRESH

    with np.load(args.signals, allow_pickle=False) as z:
        signals = z["signals"]
        channels = [str(c) for c in z["channels"]]
    n_rec, n_ch, n_samp = signals.shape
    frame = pd.DataFrame(
        {
            "id": np.repeat(np.arange(n_rec), n_samp),
            "time": np.tile(np.arange(n_samp), n_rec),
            **{c: signals[:, j, :].astype(np.float64).ravel() for j, c in enumerate(channels)},
        }
    )
    del signals
    warnings.simplefilter("ignore")  # tsfresh's calculators warn on every degenerate series
    t0 = time.perf_counter()
    feats = extract_features(
        frame,
        column_id="id",
        column_sort="time",
        default_fc_parameters=EfficientFCParameters(),
        n_jobs=0 if args.workers <= 1 else args.workers,
        disable_progressbar=not args.progress,
    )
    seconds = time.perf_counter() - t0
    feats = feats.loc[np.arange(n_rec)]
    values = feats.to_numpy(dtype=np.float64)
    nonfinite = int((~np.isfinite(values)).sum())
    all_bad = int((~np.isfinite(values)).all(axis=0).sum())
    feats = impute(feats)
    tmp = f"{args.out}.tmp-{os.getpid()}.npz"
    np.savez(
        tmp, features=feats.to_numpy(dtype=np.float64), names=np.asarray(feats.columns, dtype=str)
    )
    os.replace(tmp, args.out)
    print(
        json.dumps(
            {
                "seconds": seconds,
                "recordings": n_rec,
                "series": n_rec * n_ch,
                "samples": n_samp,
                "features": int(feats.shape[1]),
                "nonfinite_values": nonfinite,
                "nonfinite_columns": all_bad,
                "tsfresh": tsfresh.__version__,
                "numpy": np.__version__,
                "pandas": pd.__version__,
                "python": sys.version.split()[0],
                "n_jobs": 0 if args.workers <= 1 else args.workers,
            }
        )
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
