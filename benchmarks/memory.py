"""Benchmark of scoring memory: peak RSS of ``pipelines.score`` against the recording's size.

    python -m benchmarks.memory [--seconds 600] [--formats npz,csv,csv.gz,wav] [--keep DIR]

Writes one long recording (``--seconds`` at 20 kHz, 3 channels P1_x, P4_y, P7_z: the
simulator's steady state of one pump unit, repeated, plus noise) in each format, trains
a small scale-free grade model on a tiny dataset of the same channels, then scores each
file with ``python -m pipelines.score`` in a fresh subprocess and reads its peak RSS
(``os.wait4``). It also feeds the command a gzip bomb (1 MB of gzip, 1 GiB of zeros).

Target (issue #11, item 3): peak RSS <= 3 x the recording's float64 size + 500 MB. The
table prints, per file: the float64 size of its channels, the peak RSS, the budget and
their ratio (<= 1 meets the target), the wall time and the exit code.

The twin's path (issue #18, item 7) is held to the same budget: ``pipelines.calibrate``
on the long ``.npz`` recording, and ``pipelines.score --twin`` of it with a twin
calibrated on its first second (``--no-twin`` skips them). Measured on 2 shared cores,
600 s x 3 channels (288 MB as float64), budget 1364 MB: the classifier path (npz) peaks
at 1079 MB; calibrate at 912 MB and score --twin at 987 MB, where they took 5752 and
5813 MB before the synchronous fit worked in blocks and the comb search on an excerpt.
"""

from __future__ import annotations

import argparse
import gzip
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

CHANNELS = ("P1_x", "P4_y", "P7_z")
FS = 20000.0  # [Hz]
BASE_MB = 500.0  # the target's allowance for the interpreter and its libraries [MB]
TINY = """
recordings_per_grade = 1
fs = 20000.0
duration = 1.0
channels = ["P1_x", "P4_y", "P7_z"]
[units]
count = 4
[operating_points]
count = 1
"""


def make_model(root: Path) -> Path:
    """A scale-free grade forest on a tiny 3-channel dataset (written under ``root``)."""
    from pipelines import generate, train

    (root / "tiny.toml").write_text(TINY)
    assert (
        generate.main(
            [
                "--config",
                str(root / "tiny.toml"),
                "--out",
                str(root / "data"),
                "--quiet",
                "--workers",
                "1",
            ]
        )
        == 0
    )
    model = root / "grade.zip"
    assert (
        train.main(
            [
                "--data",
                str(root / "data"),
                "--target",
                "grade",
                "--variants",
                "scale_free",
                "--out",
                str(model),
                "--quiet",
            ]
        )
        == 0
    )
    return model


def make_signals(seconds: float, seed: int = 0) -> dict:
    """``seconds`` of the 3 channels [m/s^2]: one second of steady state, tiled, with noise."""
    import numpy as np

    import simulate

    rec = simulate.steady_state(simulate.PumpParameters(), FS, 1.0, harmonics=200)
    n = int(round(seconds * FS))
    rng = np.random.default_rng(seed)
    out = {}
    for ch in CHANNELS:
        one = rec.channel(*ch.split("_"))
        x = np.resize(one, n)
        x += 0.03 * np.std(one) * rng.standard_normal(n)
        out[ch] = x
    return out


# The child reports the peak RSS of its own image (VmHWM, reset by exec): getrusage's
# ru_maxrss of a child would include the RSS of this (large) process it was forked from.
_WRAP = r"""
import runpy, sys
out, module = sys.argv[1], sys.argv[2]
sys.argv = [module, *sys.argv[3:]]
try:
    runpy.run_module(module, run_name="__main__", alter_sys=True)
finally:
    with open("/proc/self/status") as fh:
        kb = next(line.split()[1] for line in fh if line.startswith("VmHWM"))
    with open(out, "w") as fh:
        fh.write(kb)
"""


def peak_rss_mb(module: str, args: list[str]) -> tuple[float, float, int, str]:
    """Peak RSS [MB], wall time [s], exit code and last stderr line of ``python -m module``."""
    with tempfile.TemporaryDirectory() as tmp:
        report = Path(tmp) / "hwm"
        t0 = time.perf_counter()
        if Path("/proc/self/status").exists():
            proc = subprocess.run(
                [sys.executable, "-c", _WRAP, str(report), module, *args],
                stdout=subprocess.DEVNULL,
                stderr=subprocess.PIPE,
                text=True,
            )
            rss = float(report.read_text()) / 1024.0 if report.exists() else float("nan")
        else:  # elsewhere: getrusage of the child (includes the forked parent's pages)
            proc = subprocess.run(
                [sys.executable, "-m", module, *args],
                stdout=subprocess.DEVNULL,
                stderr=subprocess.PIPE,
                text=True,
            )
            import resource

            rss = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0
        wall = time.perf_counter() - t0
    err = proc.stderr.strip().splitlines()
    return rss, wall, proc.returncode, (err[-1] if err else "")


def twin_rows(root: Path, signals: dict, f64_mb: float) -> list[tuple]:
    """Rows of ``calibrate`` on the long recording and ``score --twin`` of it (``.npz``)."""
    from features.readers import write_recording

    path = root / "long.npz"
    if not path.exists():
        write_recording(path, signals, FS)
    short = write_recording(
        root / "first_second.npz", {c: v[: int(FS)] for c, v in signals.items()}, FS
    )
    twin = root / "twin.zip"
    out = []
    for label, args in (
        ("calibrate", ["--baseline", str(path), "--out", str(root / "twin_long.zip")]),
        ("score twin", ["--twin", str(twin), str(path)]),
    ):
        if label == "score twin":  # the twin of the first second, calibrated here
            code = subprocess.run(
                [
                    sys.executable,
                    "-m",
                    "pipelines.calibrate",
                    "--baseline",
                    str(short),
                    "--out",
                    str(twin),
                ],
                stdout=subprocess.DEVNULL,
            ).returncode
            assert code == 0, "calibrating the twin of the first second failed"
        module = "pipelines.calibrate" if label == "calibrate" else "pipelines.score"
        rss, wall, code, err = peak_rss_mb(module, args)
        out.append((label, path.stat().st_size / 1e6, f64_mb, rss, wall, code, err, 0.0))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m benchmarks.memory",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument("--seconds", type=float, default=600.0, help="recording length [s]")
    ap.add_argument(
        "--formats",
        default="npz,csv,csv.gz,wav",
        help="comma list of file suffixes to write and score",
    )
    ap.add_argument("--keep", type=Path, help="write the files here and keep them")
    ap.add_argument(
        "--no-twin", action="store_true", help="skip calibrate and score --twin (the twin's path)"
    )
    args = ap.parse_args(argv)
    root = args.keep or Path(tempfile.mkdtemp(prefix="pumpwear-memory-"))
    root.mkdir(parents=True, exist_ok=True)
    try:
        from features.readers import write_recording

        model = make_model(root)
        signals = make_signals(args.seconds)
        f64_mb = sum(x.nbytes for x in signals.values()) / 1e6
        rows = []
        for suffix in [s.strip() for s in args.formats.split(",") if s.strip()]:
            path = root / f"long.{suffix}"
            t0 = time.perf_counter()
            write_recording(path, signals, FS)
            written = time.perf_counter() - t0
            rss, wall, code, err = peak_rss_mb(
                "pipelines.score", ["--model", str(model), str(path)]
            )
            rows.append((suffix, path.stat().st_size / 1e6, f64_mb, rss, wall, code, err, written))
        if not args.no_twin:
            rows += twin_rows(root, signals, f64_mb)
        del signals
        bomb = root / "bomb.csv.gz"
        with gzip.open(bomb, "wb", compresslevel=9) as fh:
            block = b"\0" * (1 << 20)
            for _ in range(1024):
                fh.write(block)
        rss, wall, code, err = peak_rss_mb("pipelines.score", ["--model", str(model), str(bomb)])
        rows.append(("gzip bomb", bomb.stat().st_size / 1e6, 0.0, rss, wall, code, err, 0.0))
        rss0, _, _, _ = peak_rss_mb("pipelines.score", ["--help"])
        print(
            f"{args.seconds:g} s x {len(CHANNELS)} channels at {FS:g} Hz; the interpreter "
            f"with the scoring libraries alone peaks at {rss0:.0f} MB"
        )
        head = (
            f"{'file':10} {'file MB':>8} {'f64 MB':>7} {'peak MB':>8} {'budget':>7} "
            f"{'ratio':>6} {'wall s':>7} {'exit':>4}  message"
        )
        print(head)
        for suffix, size, f64, rss, wall, code, err, _ in rows:
            budget = 3 * f64 + BASE_MB
            print(
                f"{suffix:10} {size:8.1f} {f64:7.1f} {rss:8.0f} {budget:7.0f} "
                f"{rss / budget:6.2f} {wall:7.1f} {code:4d}  {err[:90]}"
            )
    finally:
        if args.keep is None:
            shutil.rmtree(root, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
