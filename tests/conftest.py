"""Test-session settings shared by every test module."""

import os

# CI runs the suite with `pytest -n 2` on 2 cores: one BLAS/OpenMP thread per worker
# avoids oversubscription (HistGradientBoosting slowed down 4-5x without it). Set before
# numpy, scipy and scikit-learn are imported by the test modules.
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

from pathlib import Path  # noqa: E402

import pytest  # noqa: E402

#: The real recordings beside the clone (CI has them: ../shared/realdata). The variable
#: PUMPWEAR_REALDATA only serves to test the rule below with a folder that is absent.
REALDATA = Path(
    os.environ.get("PUMPWEAR_REALDATA")
    or Path(__file__).resolve().parents[2] / "shared" / "realdata"
)
REALDATA_FOLDERS = ("centrifugal_pump_cavitation", "cwru_bearing_npz")


def pytest_configure(config):
    config.addinivalue_line(
        "markers",
        "realdata: reads ../shared/realdata; where it is absent "
        "the test is skipped, and fails under CI=true",
    )


def pytest_runtest_setup(item):
    """Tests marked ``realdata`` need ../shared/realdata: under ``CI=true`` its absence fails."""
    if item.get_closest_marker("realdata") is None:
        return
    missing = [f for f in REALDATA_FOLDERS if not (REALDATA / f).is_dir()]
    if missing:
        msg = f"{REALDATA}: the real recordings ({', '.join(missing)}) are not present"
        if os.environ.get("CI") == "true":
            pytest.fail(f"{msg}; under CI=true the real-recording tests must run", pytrace=False)
        pytest.skip(msg)
