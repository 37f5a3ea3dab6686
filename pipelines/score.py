"""python -m pipelines.score: wear grade, severity and limit detection for real recordings."""

from __future__ import annotations

import argparse
import csv
import io
import json
import math
import os
import sys
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

from features.readers import FORMATS, MAX_BYTES, MAX_SAMPLES, read_recording, read_recordings
from models.change import CHANGE_KEYS
from models.results import RESULT_KEYS
from models.results import TWIN_KEYS as LIBRARY_TWIN_KEYS
from simulate.schema import is_channel_name

from .cli import UserError, check_output, flag_names, parser, run

#: Keys of each result (JSON object / CSV column), in order: the library's result fields
#: (models.results.ScoreResult), the per-grade probabilities and warnings last.
KEYS = (
    "file",
    *(k for k in RESULT_KEYS if k not in ("probabilities", "warnings")),
    "probabilities",
    "warnings",
    "error",
    "recording_id",
)
#: Keys added with --twin (models.scoring.score_twin; the per-grade probabilities not shown).
TWIN_KEYS = tuple(k for k in LIBRARY_TWIN_KEYS if k != "twin_probabilities")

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
    p.add_argument(
        "--max-samples",
        type=int,
        default=MAX_SAMPLES,
        metavar="N",
        help="refuse a recording of more samples, all channels together "
        f"(default {MAX_SAMPLES:,}: {MAX_SAMPLES * 8 / 1e6:.0f} MB as float64)",
    )
    p.add_argument(
        "--max-bytes",
        type=int,
        default=MAX_BYTES,
        metavar="B",
        help=f"refuse a file of more bytes once decompressed (default {MAX_BYTES:,})",
    )
    return p


def add_reading_options(p: argparse.ArgumentParser, rpm_help: str) -> None:
    """The options of how a recording is read: --fs, --rpm, --pulses-per-rev, --units,
    --channel, --format (shared with pipelines.calibrate)."""
    p.add_argument("--fs", type=float, metavar="HZ", help="sampling rate for files without one")
    p.add_argument("--rpm", type=float, help=rpm_help)
    p.add_argument(
        "--pulses-per-rev",
        type=int,
        default=1,
        metavar="N",
        help="tachometer pulses per revolution (default 1)",
    )
    p.add_argument(
        "--units",
        choices=("m/s2", "g", "mm/s2"),
        help="unit of the samples (default: the file's label, else m/s2)",
    )
    p.add_argument(
        "--channel",
        action="append",
        default=[],
        metavar="POINT_AXIS=COLUMN",
        help="map a file column to a measurement channel, e.g. P1_x='ch 0'",
    )
    p.add_argument("--format", choices=("auto",) + FORMATS, default="auto")


def check_reading_options(args: argparse.Namespace) -> None:
    """Refuse a --fs, --rpm or --pulses-per-rev that no recording can have."""
    if args.fs is not None and not (math.isfinite(args.fs) and args.fs > 0):
        raise UserError(f"--fs must be a positive sampling rate [Hz], got {args.fs}")
    if args.rpm is not None and not (math.isfinite(args.rpm) and args.rpm > 0):
        raise UserError(f"--rpm must be positive [rev/min], got {args.rpm}")
    if args.pulses_per_rev < 1:
        raise UserError(f"--pulses-per-rev must be >= 1, got {args.pulses_per_rev}")


def _channel_map(items: list[str]) -> dict[str, str] | None:
    if not items:
        return None
    mapping = {}
    for item in items:
        name, sep, column = item.partition("=")
        name, column = name.strip(), column.strip()
        if not sep or not name or not column:
            raise UserError(f"--channel {item!r}: expected POINT_AXIS=COLUMN, e.g. P1_x=ch0")
        if not is_channel_name(name):
            raise UserError(f"--channel {item!r}: {name!r} is not a channel name like P1_x")
        if name in mapping:
            raise UserError(f"--channel: {name} is mapped twice")
        mapping[name] = column
    return mapping


def _reading(args, channel_map) -> dict[str, Any]:
    """The options of ``features.readers.read_recording(s)`` that the flags give."""
    return {
        "format": args.format,
        "fs": args.fs,
        "units": args.units,
        "channel_map": channel_map,
        "max_bytes": args.max_bytes,
        "max_samples": args.max_samples,
    }


def _read(path: Path, args, channel_map):
    return read_recording(path, **_reading(args, channel_map))


def _score_twin_into(res: dict[str, Any], twin, rec, shaft_hz, args, has_models: bool) -> None:
    """Add the twin's fields to a result (and, without models, its grade and severity)."""
    from models.scoring import score_twin

    tw = score_twin(
        twin,
        rec.channels,
        rec.fs,
        shaft_hz=shaft_hz,
        name=_label(rec.source, rec.metadata.get("recording_id")),
        tachometer=None if has_models else rec.tachometer,
        pulses_per_rev=args.pulses_per_rev,
    )
    for k in TWIN_KEYS:
        res[k] = tw[k]
    res["warnings"] = list(res.get("warnings") or []) + tw["warnings"]
    if not has_models:
        res["shaft_hz"], res["speed_score"] = tw["shaft_hz"], tw["speed_score"]
        res["shaft_source"] = tw["shaft_source"]
        res["feature_variant"] = "twin"
        if tw["twin_consistent"] and tw["twin_grade"] is not None:  # the swash plate's answer
            res["grade"], res["grade_probability"] = tw["twin_grade"], tw["twin_grade_probability"]
            res["probabilities"] = tw["twin_probabilities"]
            res["severity"] = tw["wear_factor"]
            res["severity_interval"] = tw["wear_factor_interval"]
            p = tw["twin_beyond_limit_probability"]
            res["beyond_limit_probability"], res["beyond_limit"] = p, p >= 0.5
        res["ood"] = not tw["twin_consistent"]


#: Library argument names in error messages, and the flags that set them here.
_FLAGS = (
    (
        "name the signals after the channels (POINT_AXIS, e.g. P1_x)",
        "map columns with --channel POINT_AXIS=COLUMN",
    ),
)


def _change_into(res: dict[str, Any], detector, rec, args) -> None:
    """Add the change since commissioning (``CHANGE_KEYS``) and say it where it is all there is."""
    name = _label(rec.source, rec.metadata.get("recording_id"))
    try:
        ch = detector.score(rec, shaft_hz=None if args.rpm is None else args.rpm / 60.0, name=name)
    except ValueError as exc:
        res.update(dict.fromkeys(CHANGE_KEYS))
        res["warnings"] = list(res.get("warnings") or []) + [f"change detector: {exc}"]
        return
    res.update({k: getattr(ch, k) for k in CHANGE_KEYS})
    res["changed_most"] = [
        f"{c.channel} {c.label} {c.change_db:+.1f} dB" for c in ch.changed_most[:3]
    ]
    res["warnings"] = list(res.get("warnings") or []) + [
        f"change detector: {w}" for w in ch.warnings
    ]
    if res.get("ood") or res.get("twin_consistent") is False:
        res["warnings"].append(
            "no wear verdict; since commissioning (model-free): "
            + ("changed" if ch.changed else "no change")
            + f" (p = {ch.change_p_value:.2g})"
        )


def _score_one(rec, bundles, args, baseline, twin=None, detector=None) -> dict[str, Any]:
    res = _score_models(rec, bundles, args, baseline, twin)
    if detector is not None:
        _change_into(res, detector, rec, args)
    return res


def _score_models(rec, bundles, args, baseline, twin=None) -> dict[str, Any]:
    from models import score_recording

    path = rec.source
    shaft_hz = None if args.rpm is None else args.rpm / 60.0
    if not bundles:  # the twin alone, or only the change detector
        res: dict[str, Any] = {k: None for k in KEYS} | {"warnings": list(rec.warnings)}
        if twin is not None:
            _score_twin_into(res, twin, rec, shaft_hz, args, False)
        return res
    res = score_recording(
        bundles,
        rec.channels,
        rec.fs,
        shaft_hz=shaft_hz,
        baseline=None if baseline is None else baseline.channels,
        baseline_fs=None if baseline is None else baseline.fs,
        name=_label(path, rec.metadata.get("recording_id")),
        tachometer=rec.tachometer,
        pulses_per_rev=args.pulses_per_rev,
    ).to_dict()
    res["warnings"] = list(rec.warnings) + [_flags(w) for w in res.get("warnings") or []]
    if twin is not None:  # the speed the models used, unless they estimated it themselves
        known = res["shaft_source"] in ("given", "tachometer")
        _score_twin_into(res, twin, rec, res["shaft_hz"] if known else None, args, True)
    return res


def _flags(text: str) -> str:
    """A library message with its argument names replaced by this command's flags."""
    return flag_names(text, _FLAGS)


def _label(path: Any, recording_id: Any) -> str:
    """How a recording is named: its file, and its ``recording_id`` in a dataset shard."""
    return str(path) if recording_id is None else f"{path} [{recording_id}]"


def _error(path: Path, recording_id: Any, exc: BaseException) -> dict[str, Any]:
    """The result of a recording that failed, its one-line message printed on stderr."""
    where = _label(path, recording_id)
    if isinstance(exc, MemoryError):
        msg = (
            f"{where}: not enough memory to read or score it (MemoryError); split the "
            "recording, or lower --max-samples to refuse such files up front"
        )
    elif isinstance(exc, ValueError):  # RecordingError and bad-signal errors name the file
        text = _flags(str(exc))
        msg = text if str(path) in text else f"{where}: {text}"
    elif isinstance(exc, OSError):  # the disk while reading it (EIO): no bug of ours
        msg = f"{where}: cannot read it ({exc.strerror or exc})"
    else:  # a bug of ours: still one line, and the other recordings are scored
        msg = f"{where}: unexpected {type(exc).__name__}: {exc} (please report this)"
    msg = " ".join(msg.split())
    print(f"pipelines.score: error: {msg}", file=sys.stderr)
    return {
        "file": str(path),
        "recording_id": recording_id,
        "error": msg.removeprefix(f"{where}: ").removeprefix(f"{path}: "),
    }


def _score_file(
    path: Path, bundles, args, channel_map, baseline, twin=None, detector=None
) -> Iterator[dict[str, Any]]:
    """The result of every recording of ``path`` (one, or one per row of a dataset shard).

    A failure is the result of that recording (or of the file, when it cannot be read),
    never of the recordings before or after it.
    """
    try:
        recordings = iter(read_recordings(path, **_reading(args, channel_map)))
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
            res = _score_one(rec, bundles, args, baseline, twin, detector) | {"error": None}
        except Exception as exc:  # noqa: BLE001 - reported as this recording's error
            res = _error(path, rid, exc)
        yield res | {"file": str(path), "recording_id": rid}


def _check_baseline(bundles, baseline, args) -> list[str]:
    """``models.guards.check_baseline`` of the --baseline recording (no models: none)."""
    from models.guards import check_baseline

    if not bundles:
        return []
    try:
        return check_baseline(
            bundles,
            baseline.channels,
            baseline.fs,
            name=str(args.baseline),
            shaft_hz=None if args.rpm is None else args.rpm / 60.0,
            tachometer=baseline.tachometer,
            pulses_per_rev=args.pulses_per_rev,
        )
    except ValueError:  # a baseline the models cannot read: each result says why
        return []


def _same(a: Path, b: Path) -> bool:
    try:
        return a.resolve() == b.resolve() or os.path.samefile(a, b)
    except OSError:
        return False


def _plain(res: dict, twin: bool = False, change: bool = False) -> dict:
    out = {k: res.get(k) for k in KEYS + (TWIN_KEYS if twin else ()) + _change_keys(change)}
    out["warnings"] = list(out["warnings"] or [])
    score = out["ood_score"]
    if isinstance(score, float) and not math.isfinite(score):
        out["ood_score"] = None  # features unusable: no finite distance (JSON has no inf)
        out["ood"] = True
    return out


def _change_keys(change: bool) -> tuple[str, ...]:
    return CHANGE_KEYS if change else ()


def _change_table(results: list[dict], alone: bool = False) -> str:
    """The change since commissioning: verdict, score, p-value, what changed most."""
    rows = [
        [
            _label(r["file"], r.get("recording_id")),
            "ERROR"
            if r["error"]
            else (
                "-" if r.get("changed") is None else ("changed" if r["changed"] else "no change")
            ),
            _fmt(r.get("change_score"), ".3g"),
            _fmt(r.get("change_p_value"), ".2g"),
            "; ".join(r.get("changed_most") or []) or "-",
        ]
        for r in results
        if alone or not r["error"]
    ]
    if not rows:
        return ""
    head = ["file", "since commissioning", "score", "p", "changed most"]
    widths = [max(len(str(x)) for x in col) for col in zip(head, *rows, strict=True)]
    lines = [] if alone else [""]
    lines.append("change since commissioning (--baseline, model-free, 1 % false alarms):")
    for row in [head, *rows]:
        lines.append("  ".join(str(x).ljust(w) for x, w in zip(row, widths, strict=True)).rstrip())
    return "\n".join(lines) + "\n"


def _fmt(x: Any, spec: str) -> str:
    if x is None:
        return "-"
    if isinstance(x, float) and not math.isfinite(x):
        return "inf"
    return format(x, spec)


def _table(results: list[dict]) -> str:
    head = [
        "file",
        "grade",
        "p",
        "severity [90% interval]",
        "beyond_limit",
        "p",
        "ood",
        "score",
        "shaft Hz",
        "variant",
    ]
    rows = []
    for r in results:
        name = _label(r["file"], r["recording_id"])
        if r["error"]:
            rows.append([name, "ERROR"] + [""] * (len(head) - 2))
            continue
        sev = "-" if r["severity"] is None else _fmt(r["severity"], ".3g")
        if r.get("severity_at_limit"):
            sev = ">= limit"
        if r["severity_interval"]:
            lo, hi = r["severity_interval"]
            sev += f" [{lo:.3g}, {_fmt(hi, '.3g')}]"
        shaft = "-" if r["shaft_hz"] is None else f"{r['shaft_hz']:.3f} ({r['shaft_source']})"
        rows.append(
            [
                name,
                r["grade"] or "-",
                _fmt(r["grade_probability"], ".2f"),
                sev,
                "-" if r["beyond_limit"] is None else str(r["beyond_limit"]).lower(),
                _fmt(r["beyond_limit_probability"], ".2f"),
                "yes" if r["ood"] else "no",
                _fmt(r["ood_score"], ".3g"),
                shaft,
                r["feature_variant"] or "-",
            ]
        )
    widths = [max(len(str(x)) for x in col) for col in zip(head, *rows, strict=True)]
    lines = ["  ".join(str(x).ljust(w) for x, w in zip(head, widths, strict=True)).rstrip()]
    for row, r in zip(rows, results, strict=True):
        lines.append("  ".join(str(x).ljust(w) for x, w in zip(row, widths, strict=True)).rstrip())
        if r["error"]:
            lines.append(f"    error: {r['error']}")
        for w in r["warnings"]:
            lines.append(f"    warning: {w}")
    return "\n".join(lines) + "\n"


def _element_label(r: dict) -> str:
    """``bearing2 0.93 x1.31``: the twin's answer, its probability and factor."""
    el = r.get("twin_element")
    if not el:
        return "-"
    out = f"{el} {_fmt(r.get('twin_element_probability'), '.2f')}"
    fac = r.get("twin_element_factor")
    if fac is not None and el not in ("none", "swash_plate", "speed_fluctuation"):
        out += f" x{fac:.3g}"
    return out


def _twin_table(results: list[dict]) -> str:
    """The twin's columns: wear factor with its 90 % interval, grade, limit, consistency."""
    head = [
        "file",
        "wear factor [90% interval]",
        "twin grade",
        "p",
        "beyond_limit p",
        "consistent",
        "chi2/dof",
        "element",
    ]
    rows = []
    for r in results:
        if r["error"]:
            continue
        wf = "-" if r["wear_factor"] is None else _fmt(r["wear_factor"], ".3g")
        if r["wear_factor_interval"]:
            lo, hi = r["wear_factor_interval"]
            wf += f" [{lo:.3g}, {hi:.3g}]"
        rows.append(
            [
                _label(r["file"], r.get("recording_id")),
                wf,
                r["twin_grade"] or "-",
                _fmt(r["twin_grade_probability"], ".2f"),
                _fmt(r["twin_beyond_limit_probability"], ".2f"),
                "-" if r["twin_consistent"] is None else str(r["twin_consistent"]).lower(),
                _fmt(r["twin_chi2"], ".3g"),
                _element_label(r),
            ]
        )
    if not rows:
        return ""
    widths = [max(len(str(x)) for x in col) for col in zip(head, *rows, strict=True)]
    lines = ["", "twin (pipelines.calibrate):"]
    for row in [head, *rows]:
        lines.append("  ".join(str(x).ljust(w) for x, w in zip(row, widths, strict=True)).rstrip())
    return "\n".join(lines) + "\n"


def _csv(results: list[dict], twin: bool = False, change: bool = False) -> str:
    from models.persist import jsonable

    keys = KEYS + (TWIN_KEYS if twin else ()) + _change_keys(change)
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(keys)
    for r in results:
        row = []
        for k in keys:
            v = r[k]
            if isinstance(v, list | dict):
                v = "; ".join(v) if k == "warnings" else json.dumps(jsonable(v))
            row.append("" if v is None else v)
        w.writerow(row)
    return buf.getvalue()


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.out is not None:  # before anything is read: nothing is scored in vain
        check_output(
            args.out,
            [
                *args.recordings,
                *args.model,
                *([args.baseline] if args.baseline is not None else []),
                *([args.twin] if args.twin is not None else []),
            ],
        )
    check_reading_options(args)
    for name, value in (("--max-samples", args.max_samples), ("--max-bytes", args.max_bytes)):
        if value < 1:
            raise UserError(f"{name} must be >= 1, got {value}")
    if not args.model and args.twin is None and args.baseline is None:
        raise UserError(
            "give at least one --model or a --twin (or a --baseline: the change since "
            "commissioning alone)"
        )
    # After parsing and the checks: --help stays fast, and torch is not imported here.
    from models import load_bundle
    from models.guards import check_bundles
    from models.persist import jsonable
    from simulate.support import atomic_write_text

    channel_map = _channel_map(args.channel)
    bundles = [load_bundle(m) for m in args.model]
    if bundles:
        check_bundles(bundles)  # one model per target; classifiers of two classes or more
    twin = None
    if args.twin is not None:
        from models.twin import load_twin

        twin = load_twin(args.twin)
    baseline = None if args.baseline is None else _read(args.baseline, args, channel_map)
    about_baseline = _check_baseline(bundles, baseline, args) if baseline is not None else []
    detector = None
    if baseline is not None:
        from models.change import ChangeDetector

        # Without --rpm the pump's piston comb gives the commissioning speed, as for the models.
        try:
            detector = ChangeDetector(comb_order=7).fit(
                baseline, shaft_hz=None if args.rpm is None else args.rpm / 60.0
            )
        except ValueError as exc:  # too short for a null of its own: the models still score
            if not bundles and twin is None:
                raise
            about_baseline = about_baseline + [f"no model-free change since commissioning: {exc}"]
    results, failed, change = [], 0, detector is not None
    for path in args.recordings:
        for res in _score_file(path, bundles, args, channel_map, baseline, twin, detector):
            failed += res["error"] is not None
            if res["error"] is None and baseline is not None:
                itself = (
                    []
                    if not _same(path, args.baseline)
                    else [
                        f"{path} is also the --baseline: a recording referenced to itself "
                        "reads as the pump as commissioned"
                    ]
                )
                res["warnings"] = list(res.get("warnings") or []) + about_baseline + itself
            plain = _plain(res, twin is not None, change)
            if change:
                plain["changed_most"] = res.get("changed_most")
            results.append(plain)
    if args.json:
        text = json.dumps(jsonable(results), indent=1) + "\n"
    elif args.csv:
        text = _csv(results, twin is not None, change)
    else:
        text = _table(results) if bundles or twin is not None else ""
        text += _twin_table(results) if twin is not None else ""
        text += _change_table(results, alone=not text) if change else ""
    sys.stdout.write(text)
    if args.out is not None:
        atomic_write_text(args.out, text)
    return 2 if failed else 0


def console() -> int:
    """The console script ``pumpwear-score`` ([project.scripts]): main through run."""
    return run(main, prog="pipelines.score")


if __name__ == "__main__":
    sys.exit(console())
