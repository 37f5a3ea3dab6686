"""``python -m benchmarks.startup``: how fast the command lines start, and score one file.

Times, in fresh interpreters, ``python -m pipelines.<command> --help`` for every command
and the scoring of one CSV recording with a forest grade model (trained first, in a
temporary folder, on a tiny generated dataset: 4 units, 2 recordings per grade, 0.5 s at
5 kHz). Each figure is the best of ``--repeats`` runs (the best is the least disturbed by
other work on the machine), printed beside the peer ``python -c "import numpy"`` measured
in the same run (the ratio travels between machines better than the seconds) and against
the targets: ``--help`` <= 0.5 s (issue #19: every command parses its arguments before it
imports the library), scoring one CSV with a forest model <= 3 s (issue #12, on 2 cores).
``--help-only`` skips the scoring (no dataset is generated).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

from pipelines.cli import run

PROG = "python -m benchmarks.startup"
ROOT = Path(__file__).resolve().parents[1]
#: Every command line, ``python -m pipelines.<name>``.
COMMANDS = (
    "simulate",
    "generate",
    "features",
    "limit",
    "train",
    "evaluate",
    "score",
    "calibrate",
    "monitor",
    "demo",
)
#: Targets [s]: ``--help`` of a command, scoring one CSV with a forest model.
HELP_TARGET = 0.5
SCORE_TARGET = 3.0
TINY = """
recordings_per_grade = 2
fs = 5000.0
duration = 0.5
harmonics = 98
[units]
count = 4
[operating_points]
count = 1
[noise]
snr_db = [30.0]
"""


def _env() -> dict[str, str]:
    path = os.environ.get("PYTHONPATH")
    return dict(os.environ, PYTHONPATH=str(ROOT) + (os.pathsep + path if path else ""))


def best_of(argv: Sequence[str], repeats: int) -> float:
    """Best wall time [s] of ``repeats`` runs of ``argv`` (each must succeed)."""
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        proc = subprocess.run(list(argv), cwd=ROOT, env=_env(), capture_output=True, text=True)
        dt = time.perf_counter() - t0
        if proc.returncode != 0:
            raise RuntimeError(f"{' '.join(argv)} failed:\n{proc.stderr[-2000:]}")
        best = min(best, dt)
    return best


def _prepare(folder: Path) -> tuple[Path, Path]:
    """A forest grade model trained on a tiny dataset, and one CSV recording of it."""
    import numpy as np

    from features.readers import write_recording
    from simulate.dataset import read_dataset

    cfg = folder / "tiny.toml"
    cfg.write_text(TINY)
    data, model = folder / "data", folder / "grade.zip"
    py = sys.executable
    steps = [
        [py, "-m", "pipelines.generate", "--config", str(cfg), "--out", str(data)],
        [py, "-m", "pipelines.train", "--data", str(data), "--model", "forest"],
    ]
    steps[0] += ["--quiet", "--workers", "1"]
    steps[1] += ["--target", "grade", "--out", str(model), "--quiet"]
    for argv in steps:
        best_of(argv, 1)
    from features.tables import channel_columns

    table, _ = read_dataset(data)
    row = table.iloc[-1]
    signals = {c: np.asarray(row[c], dtype=float) for c in channel_columns(table)}
    csv = write_recording(folder / "recording.csv", signals, fs=float(row["fs"]))
    return model, Path(csv)


def measure(repeats: int = 3, scoring: bool = True) -> list[tuple[str, float, float | None]]:
    """``(what, best time [s], target [s] or None)``, the peer first."""
    py = sys.executable
    rows: list[tuple[str, float, float | None]] = [
        ('python -c "import numpy"', best_of([py, "-c", "import numpy"], repeats), None)
    ]
    for name in COMMANDS:
        argv = [py, "-m", f"pipelines.{name}", "--help"]
        rows.append((f"pipelines.{name} --help", best_of(argv, repeats), HELP_TARGET))
    if not scoring:
        return rows
    with tempfile.TemporaryDirectory(prefix="startup-") as tmp:
        model, csv = _prepare(Path(tmp))
        argv = [py, "-m", "pipelines.score", "--model", str(model), str(csv)]
        rows.append(("pipelines.score, one CSV, forest", best_of(argv, repeats), SCORE_TARGET))
    return rows


def report(rows: list[tuple[str, float, float | None]]) -> str:
    """The table: time, ratio to the peer, target and whether it is met."""
    peer = rows[0][1]
    width = max(len(r[0]) for r in rows)
    lines = [f"{'':{width}}  {'best [s]':>8}  {'x numpy':>7}  target"]
    for what, t, target in rows:
        verdict = "" if target is None else f"<= {target:g} s {'met' if t <= target else 'MISSED'}"
        lines.append(f"{what:{width}}  {t:8.2f}  {t / peer:7.1f}  {verdict}".rstrip())
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0])
    p.add_argument("--repeats", type=int, default=3, help="runs per figure; the best counts")
    p.add_argument("--help-only", action="store_true", help="time --help only, not scoring")
    args = p.parse_args(argv)
    if args.repeats < 1:
        p.error(f"--repeats must be >= 1, got {args.repeats}")
    print(report(measure(args.repeats, scoring=not args.help_only)))
    return 0


if __name__ == "__main__":
    sys.exit(run(main, prog=PROG))
