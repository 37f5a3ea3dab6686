"""``python -m benchmarks.score_one``: where the time of scoring one CSV with a forest goes.

Times, in fresh interpreters (best of ``--repeats`` runs each, the least disturbed by other
work on the machine), the full command ``python -m pipelines.score --model FOREST.zip
rec.csv`` (target <= 3 s on a quiet machine, issue #19) and its parts, measured inside one
fresh interpreter that does what the command does, step by step:

- ``import``: the modules ``pipelines.score`` imports after parsing (``features.readers``,
  ``models.persist``, ``models.verdict``, ...), with what they import;
- ``load model``: ``models.load_bundle`` (the archive, its sha256 table, the audit of every
  skops payload against the allow-list) and ``models.guards.check_bundles``;
- ``read``: ``features.readers.read_recording`` of the CSV;
- ``build variant``: skops building the estimator and OOD detector of the variant scoring
  uses without a baseline (``scale_free``, else ``plain``), asked for here before the
  scoring, which would build it on first use;
- ``features``: the feature stage of that variant (``models.ood.model_features``);
- ``speed, windows, predict``: the rest of ``models.verdict.assess`` (the shaft speed, the
  windows, the OOD score, the forest's prediction).

The peers, in fresh interpreters too: ``python -c pass`` (the interpreter's start),
``python -c "import sklearn.ensemble"`` (what a forest needs at the least) and a bare
``skops.io.load`` of the same variant's forest (its own trusted-type audit, none of ours).

Without ``--model`` and ``--recording`` a forest grade model is trained first on the tiny
dataset of ``benchmarks.startup`` (4 units, 2 recordings per grade, 0.5 s at 5 kHz), in a
temporary folder, and one of its recordings is written as CSV.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

from benchmarks.startup import ROOT, SCORE_TARGET, best_of
from pipelines.cli import run

PROG = "python -m benchmarks.score_one"
#: The parts, in the order they run.
PARTS = ("import", "load model", "read", "build variant", "features", "speed, windows, predict")
_BARE_SKOPS = """
import io, json, sys, zipfile
import skops.io as sio
with zipfile.ZipFile(sys.argv[1]) as zf:
    meta = json.loads(zf.read("metadata.json"))
    info = next(iter(meta["components"].values()))
    data = zf.read(info["files"][0])
sio.loads(data, trusted=sio.get_untrusted_types(data=data))
"""


def parts(model: str, recording: str) -> dict[str, float]:
    """The wall time [s] of each part of scoring ``recording`` with ``model`` (see the module).

    Run in a fresh interpreter: the imports are part of it.
    """
    t0 = time.perf_counter()
    from features.readers import read_recording
    from models.guards import check_bundles
    from models.ood import model_features
    from models.persist import load_bundle
    from models.verdict import assess

    out = {"import": time.perf_counter() - t0, "features": 0.0}

    def timed(*args, **kwargs):
        t = time.perf_counter()
        try:
            return model_features(*args, **kwargs)
        finally:
            out["features"] += time.perf_counter() - t

    for module in list(sys.modules.values()):  # wherever the scoring took it from
        if getattr(module, "model_features", None) is model_features:
            module.model_features = timed
    t = time.perf_counter()
    bundles = [load_bundle(model)]
    check_bundles(bundles)
    out["load model"] = time.perf_counter() - t
    t = time.perf_counter()
    rec = read_recording(recording)
    out["read"] = time.perf_counter() - t
    t = time.perf_counter()
    variants = bundles[0].variants  # without a baseline: scale_free, else plain
    bundles[0].get(next((v for v in ("scale_free", "plain") if v in variants), None))
    out["build variant"] = time.perf_counter() - t
    t = time.perf_counter()
    assess(rec, bundles=bundles)
    out["speed, windows, predict"] = time.perf_counter() - t - out["features"]
    return out


def _parts_best(model: Path, recording: Path, repeats: int) -> dict[str, float]:
    import subprocess

    from benchmarks.startup import _env

    code = (
        "import json; from benchmarks.score_one import parts; "
        f"print(json.dumps(parts({str(model)!r}, {str(recording)!r})))"
    )
    best: dict[str, float] = {}
    for _ in range(repeats):
        proc = subprocess.run(
            [sys.executable, "-c", code], cwd=ROOT, env=_env(), capture_output=True, text=True
        )
        if proc.returncode != 0:
            raise RuntimeError(f"timing the parts failed:\n{proc.stderr[-2000:]}")
        got = json.loads(proc.stdout.strip().splitlines()[-1])
        best = {k: min(v, best.get(k, float("inf"))) for k, v in got.items()}
    return best


def measure(model: Path, recording: Path, repeats: int = 3) -> dict:
    """Best times [s]: ``command``, ``parts`` (name -> s) and ``peers`` (name -> s)."""
    py = sys.executable
    peers = {
        'python -c "pass"': best_of([py, "-c", "pass"], repeats),
        'python -c "import sklearn.ensemble"': best_of(
            [py, "-c", "import sklearn.ensemble"], repeats
        ),
        "bare skops.io load of the forest": best_of([py, "-c", _BARE_SKOPS, str(model)], repeats),
    }
    command = best_of([py, "-m", "pipelines.score", "--model", str(model), str(recording)], repeats)
    return {
        "command": command,
        "parts": _parts_best(model, recording, repeats),
        "peers": peers,
        "repeats": repeats,
    }


def report(result: dict) -> str:
    """The printed table: the command against its target, its parts, the peers."""
    r = result
    lines = [
        f"scoring one CSV with a forest model, best of {r['repeats']} fresh interpreters each",
        f"  python -m pipelines.score --model FOREST.zip rec.csv  {r['command']:6.2f} s  "
        f"(target <= {SCORE_TARGET:g} s on a quiet machine: "
        f"{'met' if r['command'] <= SCORE_TARGET else 'NOT met'})",
        "  its parts, in one fresh interpreter (best of each):",
    ]
    lines += [f"    {name:26s} {r['parts'][name]:6.2f} s" for name in PARTS]
    lines.append(f"    {'sum':26s} {sum(r['parts'][n] for n in PARTS):6.2f} s")
    lines.append("  peers:")
    lines += [f"    {name:40s} {t:6.2f} s" for name, t in r["peers"].items()]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; see ``--help``."""
    p = argparse.ArgumentParser(
        prog=PROG,
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--repeats", type=int, default=3, help="runs per figure; the best counts")
    p.add_argument("--model", type=Path, help="a forest model file (default: train a tiny one)")
    p.add_argument("--recording", type=Path, help="a CSV recording (with --model)")
    args = p.parse_args(argv)
    if args.repeats < 1:
        p.error(f"--repeats must be >= 1, got {args.repeats}")
    if (args.model is None) != (args.recording is None):
        p.error("give both --model and --recording, or neither")
    if args.model is not None:
        print(report(measure(args.model.resolve(), args.recording.resolve(), args.repeats)))
        return 0
    from benchmarks.startup import _prepare

    with tempfile.TemporaryDirectory(prefix="score-one-") as tmp:
        model, csv = _prepare(Path(tmp))
        print(report(measure(model, csv, args.repeats)))
    return 0


if __name__ == "__main__":
    sys.exit(run(main, prog=PROG))
