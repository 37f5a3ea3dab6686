"""The separate benchmark environment (``.bench-venv``) where the peer libraries live.

tsfresh and aeon pin older numpy/pandas than the project, so they run in their own
virtual environment, in a subprocess, exchanging data through ``.npz`` files.
"""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
BENCH_PYTHON = ROOT / ".bench-venv" / "bin" / "python"


class EnvironmentMissingError(ValueError):
    """The peer library is not importable by any candidate interpreter (one line)."""


def find_python(
    module: str,
    import_line: str,
    setup: str,
    option: str,
    explicit: str | os.PathLike | None = None,
) -> str:
    """The interpreter that imports ``module``: ``explicit``, this one, or ``.bench-venv``'s.

    Raises
    ------
    EnvironmentMissingError
        If none of them runs ``import_line``; the message says how to make the venv.
    """
    if explicit is not None:
        candidates = [str(explicit)]
    else:
        candidates = []
        if importlib.util.find_spec(module) is not None:
            candidates.append(sys.executable)
        if BENCH_PYTHON.exists():
            candidates.append(str(BENCH_PYTHON))
    tried = []
    for py in candidates:
        try:
            proc = subprocess.run([py, "-c", import_line], capture_output=True, text=True)
        except OSError as exc:
            tried.append(f"{py} ({exc.strerror})")
            continue
        if proc.returncode == 0:
            return py
        last = (proc.stderr.strip().splitlines() or ["failed"])[-1]
        tried.append(f"{py} ({last})")
    where = "; tried " + ", ".join(tried) if tried else ""
    raise EnvironmentMissingError(
        f"{module} is not importable{where}. Make the benchmark venv from "
        f"the repository root: {setup}; or pass {option} PATH"
    )
