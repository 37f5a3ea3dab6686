"""aeon side of ``benchmarks.classifiers``, run as a script by the benchmark venv's Python.

    python benchmarks/_minirocket_worker.py DATA.npz PRED.npz [--threads N] [--seed S]

Reads ``X_train`` (cases, channels, samples) float32 acceleration [m/s^2],
``y_train`` (cases,) labels (str) and ``X_test`` from ``DATA.npz``, and times
``aeon.classification.convolution_based.MiniRocketClassifier`` (MiniRocket's
10 000 features, ``StandardScaler(with_mean=False)`` and
``RidgeClassifierCV(alphas=logspace(-3, 3, 10))``, as in the MiniRocket paper;
``random_state = S``, ``n_jobs = N``): ``fit`` on the training cases, then
``predict`` of the test cases, each timed by wall clock.

MiniRocket is compiled by numba on first use (about 20 s here); a warm-up fit and
predict on 4 random series of 64 samples with the same channels runs first, and
its time is reported separately (``warmup_s``), not counted. Every BLAS / OpenMP /
numba pool is limited to ``N`` threads (``*_NUM_THREADS``, set before numpy and
numba are imported).

The test predictions go to ``PRED.npz`` (``y_pred``, str); one JSON line on
stdout gives the times, sizes and versions. It imports numpy and aeon only (no
pumpwear module), so it runs in a venv that holds aeon alone. Exit code 3 with a
one-line message when aeon cannot be imported. No pickle is written or read
(``allow_pickle=False``).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

#: Environment variables that bound the BLAS / OpenMP / numba threads.
_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS")
#: Exit code when aeon is not importable (the benchmark turns it into a clear message).
NO_AEON = 3


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="_minirocket_worker.py", description=__doc__.split("\n\n")[0])
    ap.add_argument("data")
    ap.add_argument("out")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    threads = max(1, int(args.threads))
    for var in _THREAD_VARS:
        os.environ[var] = str(threads)
    try:
        import numpy as np
        from aeon import __version__ as aeon_version
        from aeon.classification.convolution_based import MiniRocketClassifier
    except ImportError as exc:
        print(f"aeon is not importable by {sys.executable}: {exc}", file=sys.stderr)
        return NO_AEON
    import numba
    import sklearn

    with np.load(args.data, allow_pickle=False) as z:
        X_train = np.ascontiguousarray(z["X_train"], dtype=np.float32)
        y_train = z["y_train"].astype(str)
        X_test = np.ascontiguousarray(z["X_test"], dtype=np.float32)

    def model() -> MiniRocketClassifier:
        return MiniRocketClassifier(random_state=args.seed, n_jobs=threads)

    rng = np.random.default_rng(args.seed)
    t0 = time.perf_counter()
    warm_X = rng.standard_normal((4, X_train.shape[1], 64)).astype(np.float32)
    model().fit(warm_X, np.array(["a", "b", "a", "b"])).predict(warm_X)
    warmup = time.perf_counter() - t0

    clf = model()
    t0 = time.perf_counter()
    clf.fit(X_train, y_train)
    t1 = time.perf_counter()
    y_pred = np.asarray(clf.predict(X_test)).astype(str)
    t2 = time.perf_counter()

    tmp = f"{args.out}.tmp-{os.getpid()}.npz"
    np.savez(tmp, y_pred=y_pred)
    os.replace(tmp, args.out)
    params = getattr(getattr(clf, "_transformer", None), "parameters", None)
    dilations = [int(d) for d in params[2]] if params is not None else []
    print(
        json.dumps(
            {
                "fit_s": t1 - t0,
                "predict_s": t2 - t1,
                "warmup_s": warmup,
                "n_train": int(X_train.shape[0]),
                "n_test": int(X_test.shape[0]),
                "channels": int(X_train.shape[1]),
                "samples": int(X_train.shape[2]),
                "n_features": int(len(params[4])) if params is not None else None,
                "dilations": dilations,
                "threads": threads,
                "seed": int(args.seed),
                "aeon": aeon_version,
                "numba": numba.__version__,
                "numpy": np.__version__,
                "sklearn": sklearn.__version__,
                "python": sys.version.split()[0],
            }
        )
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
