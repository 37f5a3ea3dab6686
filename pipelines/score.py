"""python -m pipelines.score: wear grade, severity and limit detection for real recordings.

Parses, calls ``models.verdict.assess`` per recording, prints (``pipelines._render``).
"""

from __future__ import annotations

import json
import os
import sys
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

from . import _reading
from ._reading import add_reading_options, add_size_limits, check_reading_options
from .cli import UserError, check_output, parser, run, spell

EPILOG = """\
examples:
  python -m pipelines.score --model grade.zip --model limit.zip --model sev.zip run1.csv
  python -m pipelines.score --model grade.zip --baseline commissioning.wav --rpm 1500 worn.wav
  python -m pipelines.score --model grade.zip --fs 12000 --units g \\
      --channel P1_x=DE --channel P7_z=FE --json bearing.npz.gz

Formats (any may be gzip-compressed): csv/tsv/txt/dat (comment lines with % or #,
header row; sampling rate from a time column or --fs), parquet, wav, mat (v5, v7.3),
npz, tdms, uff (type 58). Channels are matched to the model's measurement channels
by --channel POINT_AXIS=COLUMN or by column names like P1_x. The shaft speed is
--rpm, else a tachometer channel in the file, else estimated from the piston-order
comb (the output says which). A recording is cut into windows of the model's
training duration; probabilities are averaged over windows.

--baseline is a recording of this pump when it was new (as commissioned, before any
wear): the baseline variant references every feature to it, which removes most of the
unit-to-unit spread (docs/models.md), best when it was recorded at a similar operating
point. Without --baseline only scale-free features are used (the simulator's absolute
levels need not match a real casing) and the output says so. A recording unlike the
training data is flagged out of distribution (ood) and its wear state is not
reported. Give one --model per target (grade, beyond_limit, severity). A dataset
shard (Parquet with one recording per row, from pipelines.generate) is scored row by
row, each result with its recording_id.

With --twin (a twin of this pump from pipelines.calibrate) each result also gets the
wear factor read off the calibrated physics: wear_factor, its 90 % interval, twin_grade
and its probability, twin_beyond_limit_probability, twin_consistent and twin_chi2; with
--twin and no --model, grade, beyond_limit and severity come from the twin. A recording
the twin cannot explain (another pump or fault, a moved sensor) gets twin_consistent
false, a warning and no wear verdict.

With --baseline every result also says whether the machine has changed since that
commissioning recording, without any pump model (models.change.ChangeDetector, any
rotating machine; --rpm is a starting value refined to the shaft's own line): changed
(at a 1 % false-alarm rate), change_score (the largest standardised change) and
change_p_value; the table lists the features that changed most. This is the verdict
there is when the models are out of distribution or the twin cannot explain the
recording (another machine, another fault); --baseline alone gives only it.

Exit status: 0 when every recording was scored, 2 when any failed (each failure is
reported with the file and the problem; the others are still scored).
"""


def build_parser():
    p = parser(
        "python -m pipelines.score",
        "Score accelerometer recordings of an axial piston pump with saved wear models.",
        EPILOG,
    )
    p.add_argument("recordings", nargs="+", type=Path, metavar="RECORDING")
    p.add_argument(
        "--model",
        type=Path,
        action="append",
        default=[],
        help="model file (repeat for several targets)",
    )
    p.add_argument("--twin", type=Path, help="twin of this pump (pipelines.calibrate)")
    p.add_argument(
        "--baseline",
        type=Path,
        metavar="COMMISSIONING_RECORDING",
        help="a recording of this pump when it was new (as commissioned)",
    )
    add_reading_options(
        p, "shaft speed [rev/min] (default: from a tachometer channel, else estimated)"
    )
    out = p.add_mutually_exclusive_group()
    out.add_argument("--json", action="store_true", help="print a JSON array")
    out.add_argument("--csv", action="store_true", help="print CSV for spreadsheets")
    p.add_argument("--out", type=Path, help="also write the output to this file (atomically)")
    add_size_limits(p)
    return p


def _error(path: Path, recording_id: Any, exc: BaseException) -> dict[str, Any]:
    """The result of a recording that failed, its one-line message printed on stderr."""
    from ._render import error_text, label

    where = label(path, recording_id)
    msg = error_text(where, path, exc, spell)
    print(f"pipelines.score: error: {msg}", file=sys.stderr)
    return {
        "file": str(path),
        "recording_id": recording_id,
        "error": msg.removeprefix(f"{where}: ").removeprefix(f"{path}: "),
    }


def _score_file(path: Path, args, reading: dict, assess) -> Iterator[dict[str, Any]]:
    """The result of every recording of ``path`` (one, or one per row of a dataset shard).

    A failure is the result of that recording (or of the file, when it cannot be read),
    never of the recordings before or after it.
    """
    from features.readers import read_recordings

    try:
        recordings = iter(read_recordings(path, **reading))
    except Exception as exc:  # noqa: BLE001 - reported as this file's error
        yield _error(path, None, exc)
        return
    while True:
        try:
            rec = next(recordings)
        except StopIteration:
            return
        except Exception as exc:  # noqa: BLE001 - reported as this file's error
            yield _error(path, None, exc)
            return
        rid = rec.metadata.get("recording_id")
        rid = rid if isinstance(rid, str) else None
        try:
            res = assess(rec).to_dict() | {"error": None}
            res["warnings"] = [spell(w) for w in res["warnings"]]
        except Exception as exc:  # noqa: BLE001 - reported as this recording's error
            res = _error(path, rid, exc)
        yield res | {"file": str(path), "recording_id": rid}


def _same(a: Path, b: Path) -> bool:
    try:
        return a.resolve() == b.resolve() or os.path.samefile(a, b)
    except OSError:
        return False


def _check(args) -> None:
    """The checks of the options, before anything is read: nothing is scored in vain."""
    if args.out is not None:
        given = [args.baseline, args.twin]
        check_output(args.out, [*args.recordings, *args.model, *(p for p in given if p)])
    check_reading_options(args)
    for name, value in (("--max-samples", args.max_samples), ("--max-bytes", args.max_bytes)):
        if value < 1:
            raise UserError(f"{name} must be >= 1, got {value}")
    if not args.model and args.twin is None and args.baseline is None:
        raise UserError(
            "give at least one --model or a --twin (or a --baseline: the change since "
            "commissioning alone)"
        )


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    _check(args)
    # After parsing and the checks: --help stays fast, and torch is not imported here.
    import functools

    from features.readers import read_recording
    from models.guards import check_bundles
    from models.persist import load_bundle
    from models.verdict import assess, commissioning
    from simulate.support import atomic_write_text, jsonable

    from . import _render

    reading = _reading.reading(args, _reading.channel_map(args.channel))
    bundles = [load_bundle(m) for m in args.model]
    if bundles:
        check_bundles(bundles)  # one model per target; classifiers of two classes or more
    twin = None
    if args.twin is not None:
        from models.twin import load_twin

        twin = load_twin(args.twin)
    baseline = None if args.baseline is None else read_recording(args.baseline, **reading)
    detector, about = None, list[str]()
    if baseline is not None:
        detector, about = commissioning(
            baseline,
            bundles,
            twin=twin,
            shaft_hz=_reading.shaft_hz(args),
            pulses_per_rev=args.pulses_per_rev,
            name=str(args.baseline),
        )
    one = functools.partial(
        assess,
        bundles=bundles,
        twin=twin,
        detector=detector,
        baseline=baseline,
        shaft_hz=_reading.shaft_hz(args),
        pulses_per_rev=args.pulses_per_rev,
    )
    keys = _render.result_keys(twin is not None, detector is not None)
    results, failed = [], 0
    for path in args.recordings:
        for res in _score_file(path, args, reading, one):
            failed += res["error"] is not None
            if res["error"] is None and baseline is not None:
                itself = (
                    [f"{path} is also the --baseline: a recording referenced to itself "
                     "reads as the pump as commissioned"]
                    if _same(path, args.baseline) else []
                )  # fmt: skip
                res["warnings"] = list(res.get("warnings") or []) + about + itself
            plain = {k: res.get(k) for k in keys}
            plain["warnings"] = list(plain["warnings"] or [])
            if detector is not None:
                plain["changed_most"] = res.get("changed_most")
            results.append(plain)
    if args.json:
        text = json.dumps(jsonable(results), indent=1) + "\n"
    elif args.csv:
        text = _render.csv_text(results, twin is not None, detector is not None)
    else:
        text = _render.table(results) if bundles or twin is not None else ""
        text += _render.twin_table(results) if twin is not None else ""
        text += _render.change_table(results, alone=not text) if detector is not None else ""
    sys.stdout.write(text)
    if args.out is not None:
        atomic_write_text(args.out, text)
    return 2 if failed else 0


def console() -> int:
    """The console script ``pumpwear-score`` ([project.scripts]): main through run."""
    return run(main, prog="pipelines.score")


if __name__ == "__main__":
    sys.exit(console())
