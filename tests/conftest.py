"""Test-session settings shared by every test module."""

import os

# CI runs the suite with `pytest -n 2` on 2 cores: one BLAS/OpenMP thread per worker
# avoids oversubscription (HistGradientBoosting slowed down 4-5x without it). Set before
# numpy, scipy and scikit-learn are imported by the test modules.
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
