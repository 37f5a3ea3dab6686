"""python -m pipelines.demo: the whole toolkit end to end on the embedded default, in minutes.

1. generate a dataset (the default config: 24 pump units, 3 operating points each,
   2 recordings per grade and one recording of each unit as commissioned: 648
   recordings of 7 channels, 1 s at 20 kHz);
2. train the default model (extremely randomised trees on the piston-order features,
   the physics projection for the variants without a baseline) for the three targets
   (wear grade, the limit-trajectory detector ``beyond_limit``, severity) on 18 of the
   24 pump units;
3. evaluate them on the 6 held-out units (reports with figures);
4. simulate a pump unit none of the models has seen (another seed), write its
   commissioning recording (wear factor 1) and its later recordings at each wear grade
   as CSV and WAV files, like an accelerometer export;
5. score those files without and with the commissioning recording as baseline;
6. calibrate a twin of the unseen unit on its commissioning recording and score the
   files with it beside the classifiers (``pipelines.calibrate``, ``score --twin``).

Everything goes under ``--out`` (default ``out/demo``). The steps call the same
commands a user runs (``pipelines.generate``, ``train``, ``evaluate``, ``score``).
"""

from __future__ import annotations

import contextlib
import importlib
import io
import json
import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from ._report import format_limit
from .cli import check_output, parser, run

if TYPE_CHECKING:
    import pandas as pd

TARGETS = (("grade", "grade"), ("beyond_limit", "limit"), ("severity", "severity"))


def build_parser():
    p = parser(
        "python -m pipelines.demo",
        "Generate, train, evaluate and score: the toolkit "
        "end to end on the embedded default (a few minutes on 2 cores).",
        "example:\n  python -m pipelines.demo --out out/demo\n",
    )
    p.add_argument("--out", type=Path, default=Path("out/demo"), help="output folder")
    p.add_argument("--workers", type=int, default=0, help="generator processes (0: one per CPU)")
    p.add_argument(
        "--recordings-per-grade",
        type=int,
        default=2,
        metavar="N",
        help="recordings per (unit, operating point, grade) (default 2)",
    )
    p.add_argument(
        "--model",
        choices=("forest", "logistic", "gbm"),
        default="forest",
        help="classifier of the grade and limit models (default forest; "
        "severity: the forest, or gbm with --model gbm)",
    )
    return p


def _step(title: str) -> float:
    print(f"\n== {title}", flush=True)
    return time.perf_counter()


def _call(command: str, args: list) -> str:
    """Run ``pipelines.<command>``'s main() in-process, show and return its stdout; stop on
    failure (the command is imported here, so that ``--help`` imports none of them)."""
    module = importlib.import_module(f"pipelines.{command}")
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        code = run(module.main, [str(a) for a in args], prog=module.__name__)
    text = buf.getvalue()
    sys.stdout.write(text)
    if code != 0:
        raise SystemExit(code)
    return text


def field_recordings(out: Path, seed: int, workers: int) -> pd.DataFrame:
    """Simulate an unseen pump unit (another seed) at every grade: the 'field' files."""
    import pandas as pd

    from simulate.dataset import load_config

    cfg = load_config().with_overrides(seed=seed + 1, recordings_per_grade=2, baseline_recordings=1)
    raw = dict(cfg.raw)
    raw["units"] = dict(raw["units"], count=1)
    raw["operating_points"] = dict(raw["operating_points"], count=1)
    raw["noise"] = dict(raw["noise"], snr_db=[30.0])
    toml = out / "field.toml"
    toml.write_text(type(cfg)(raw=raw, source=str(toml)).to_toml())
    _call(
        "generate",
        [
            "--config",
            toml,
            "--out",
            out / "field_data",
            "--quiet",
            "--overwrite",
            "--workers",
            workers,
        ],
    )
    return pd.read_parquet(out / "field_data").sort_values("recording_id")


def twin_step(out: Path, commissioning: Path, files: list[Path], model_args: list) -> None:
    """Calibrate a twin on the unseen unit's commissioning recording; score its files with it.

    The commissioning recording is the unit as commissioned (wear factor exactly 1); the
    twin then reads the wear factor of each later recording beside the classifiers.
    """
    _step(
        "6/6 calibrate a twin of the unseen unit on its commissioning recording "
        "(pipelines.calibrate) and score with it (pipelines.score --twin)"
    )
    twin = out / "models" / "twin.zip"
    _call("calibrate", ["--baseline", commissioning, "--out", twin])
    _call("score", model_args + ["--twin", twin, "--out", out / "scores_twin.txt", *files])


def generate_step(out: Path, recordings_per_grade: int, workers: int) -> dict:
    """Generate the default design into ``out/data``; its manifest."""
    t = _step("1/6 generate the default design, 2 recordings per grade (pipelines.generate)")
    data = out / "data"
    _call(
        "generate",
        [
            "--out",
            data,
            "--recordings-per-grade",
            recordings_per_grade,
            "--workers",
            workers,
            "--overwrite",
            "--quiet",
        ],
    )
    manifest = json.loads((data / "_manifest.json").read_text())
    print(
        f"{manifest['rows']} recordings in {data} ({time.perf_counter() - t:.0f} s); "
        f"limit_factor = {format_limit(manifest['limit_factor'])}"
    )
    return manifest


def train_step(out: Path, model: str) -> dict[str, Path]:
    """Train the grade, limit and severity models on ``out/data`` and evaluate each."""
    data = out / "data"
    models = {}
    for target, name in TARGETS:
        kind = "forest" if target == "severity" and model == "logistic" else model
        _step(f"2/6 train {kind} for {target} (pipelines.train)")
        models[name] = out / "models" / f"{name}.zip"
        _call("train", ["--data", data, "--model", kind, "--target", target, "--out", models[name]])
    for target, name in TARGETS:
        _step(f"3/6 evaluate the {target} model on the held-out units (pipelines.evaluate)")
        _call(
            "evaluate", ["--model", models[name], "--data", data, "--out", out / "reports" / name]
        )
    return models


def field_files(out: Path, manifest: dict, workers: int) -> tuple[Path, list[Path]]:
    """The unseen unit's commissioning CSV and its later recordings as CSV and WAV files."""
    from features.readers import write_recording

    _step("4/6 simulate an unseen pump unit and write its recordings as CSV and WAV")
    rec_dir = out / "recordings"
    rec_dir.mkdir(exist_ok=True)
    field = field_recordings(out, manifest["seed"], workers)
    channels = manifest["channels"]
    files, truth = [], []
    for _, row in field.iterrows():
        signals = {c: row[c].astype(float) for c in channels}
        k = int(row.recording_id[-3:])
        if row.role == "baseline":
            baseline = write_recording(rec_dir / "commissioning.csv", signals, fs=row.fs)
            continue
        if k != 1:
            continue
        stem = f"{row.grade_index}_{row.grade}"
        for suffix in ("csv", "wav"):
            files.append(write_recording(rec_dir / f"{stem}.{suffix}", signals, fs=row.fs))
        truth.append(
            f"  {stem}: wear factor {row.wear_factor:.3g} "
            f"(beyond_limit {bool(row.beyond_limit)}), {row.omega * 30 / math.pi:.0f} rpm"
        )
    print(
        "true state of the unseen unit's later recordings (SNR 30 dB; commissioning.csv: "
        "the same pump as new, wear factor 1):"
    )
    print("\n".join(truth))
    return baseline, files


def score_step(out: Path, baseline: Path, files: list[Path], model_args: list) -> None:
    """Score the field files without and with the commissioning recording as baseline."""
    _step("5/6 score them (pipelines.score), without a baseline: scale-free features")
    _call("score", model_args + ["--out", out / "scores.txt", *files])
    _step("5/6 score them with the commissioning recording of the same pump as baseline")
    _call(
        "score", model_args + ["--baseline", baseline, "--out", out / "scores_baseline.txt", *files]
    )
    _call(
        "score",
        model_args
        + ["--baseline", baseline, "--json", "--out", out / "scores_baseline.json", *files[:1]],
    )


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    out: Path = args.out
    check_output(out, folder=True)  # before anything is generated
    (out / "models").mkdir(parents=True, exist_ok=True)
    t_all = time.perf_counter()
    manifest = generate_step(out, args.recordings_per_grade, args.workers)
    models = train_step(out, args.model)
    baseline, files = field_files(out, manifest, args.workers)
    model_args = [a for m in models.values() for a in ("--model", m)]
    score_step(out, baseline, files, model_args)
    twin_step(out, baseline, files, model_args)
    print(
        f"\ndone in {time.perf_counter() - t_all:.0f} s. Under {out}: data/ (dataset), "
        "models/ (grade, limit, severity, twin), reports/<model>/report.md with figures, "
        "field.toml and field_data/ (the unseen unit, simulated), recordings/ (its CSV and "
        "WAV files), scores*.txt"
    )
    return 0


def console() -> int:
    """The console script ``pumpwear-demo`` ([project.scripts]): main through run."""
    return run(main, prog="pipelines.demo")


if __name__ == "__main__":
    sys.exit(console())
