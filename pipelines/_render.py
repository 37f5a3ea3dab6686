"""The text outputs of ``pipelines.score`` and ``pipelines.monitor``: tables and CSV.

Each renderer takes the command's results (dicts of ``result_keys()``: with ``--twin`` the
twin's fields, with ``--baseline`` the change's and ``changed_most``) and returns text;
``monitor_table``, ``fleet_table`` and ``monitor_csv`` render ``models.monitor``'s results.
"""

from __future__ import annotations

import csv
import io
import json
from typing import Any


def result_keys(twin: bool = False, change: bool = False) -> tuple[str, ...]:
    """The keys of each result, in order: ``file``, the library's result fields
    (``models.results.RESULT_KEYS``) with the per-grade probabilities and warnings last,
    ``error``, ``recording_id``; then the twin's (``--twin``) and the change detector's
    (``--baseline``)."""
    from models.change_result import CHANGE_KEYS
    from models.results import RESULT_KEYS
    from models.verdict import SHOWN_TWIN_KEYS

    keys = (
        "file",
        *(k for k in RESULT_KEYS if k not in ("probabilities", "warnings")),
        "probabilities",
        "warnings",
        "error",
        "recording_id",
    )
    return keys + (SHOWN_TWIN_KEYS if twin else ()) + (CHANGE_KEYS if change else ())


def label(path: Any, recording_id: Any) -> str:
    """How a recording is named (``models.verdict.recording_label``)."""
    from models.verdict import recording_label

    return recording_label(path, recording_id)


def error_text(where: str, path: Any, exc: BaseException, flags: Any = str) -> str:
    """The one-line message of a recording ``where`` (of file ``path``) that failed.

    ``flags`` gives the message of a library error in the command's words (its flags;
    ``pipelines.cli.spell``).
    """
    if isinstance(exc, MemoryError):
        msg = (
            f"{where}: not enough memory to read or score it (MemoryError); split the "
            "recording, or lower --max-samples to refuse such files up front"
        )
    elif isinstance(exc, ValueError):  # RecordingError and bad-signal errors name the file
        text = flags(exc)
        msg = text if str(path) in text else f"{where}: {text}"
    elif isinstance(exc, OSError):  # the disk while reading it (EIO): no bug of ours
        msg = f"{where}: cannot read it ({exc.strerror or exc})"
    else:  # a bug of ours: still one line, and the other recordings are scored
        msg = f"{where}: unexpected {type(exc).__name__}: {exc} (please report this)"
    return " ".join(msg.split())


def change_table(results: list[dict], alone: bool = False) -> str:
    """The change since commissioning: verdict, score, p-value, what changed most."""
    rows = [
        [
            label(r["file"], r.get("recording_id")),
            "ERROR"
            if r["error"]
            else (
                "-" if r.get("changed") is None else ("changed" if r["changed"] else "no change")
            ),
            _cell(r.get("change_score"), ".3g"),
            _cell(r.get("change_p_value"), ".2g"),
            "; ".join(r.get("changed_most") or []) or "-",
        ]
        for r in results
        if alone or not r["error"]
    ]
    if not rows:
        return ""
    head = ["file", "since commissioning", "score", "p", "changed most"]
    lines = [] if alone else [""]
    lines.append("change since commissioning (--baseline, model-free, 1 % false alarms):")
    return "\n".join(lines + _aligned([head, *rows])) + "\n"


def _aligned(rows: list[list[Any]]) -> list[str]:
    """The rows (the head first) as lines of left-aligned columns two spaces apart."""
    widths = [max(len(str(x)) for x in col) for col in zip(*rows, strict=True)]
    return [
        "  ".join(str(x).ljust(w) for x, w in zip(row, widths, strict=True)).rstrip()
        for row in rows
    ]


def _cell(x: Any, spec: str) -> str:
    """``x`` formatted by ``spec``, ``-`` for None (``inf``, ``-inf``, ``nan`` as such)."""
    return "-" if x is None else format(x, spec)


def table(results: list[dict]) -> str:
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
        name = label(r["file"], r["recording_id"])
        if r["error"]:
            rows.append([name, "ERROR"] + [""] * (len(head) - 2))
            continue
        sev = _cell(r["severity"], ".3g")
        if r.get("severity_at_limit"):
            sev = ">= limit"
        if r["severity_interval"]:
            lo, hi = r["severity_interval"]
            sev += f" [{lo:.3g}, {_cell(hi, '.3g')}]"
        shaft = "-" if r["shaft_hz"] is None else f"{r['shaft_hz']:.3f} ({r['shaft_source']})"
        rows.append(
            [
                name,
                r["grade"] or "-",
                _cell(r["grade_probability"], ".2f"),
                sev,
                "-" if r["beyond_limit"] is None else str(r["beyond_limit"]).lower(),
                _cell(r["beyond_limit_probability"], ".2f"),
                "yes" if r["ood"] else "no",
                _cell(r["ood_score"], ".3g"),
                shaft,
                r["feature_variant"] or "-",
            ]
        )
    first, *aligned = _aligned([head, *rows])
    lines = [first]
    for line, r in zip(aligned, results, strict=True):
        lines.append(line)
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
    out = f"{el} {_cell(r.get('twin_element_probability'), '.2f')}"
    fac = r.get("twin_element_factor")
    if fac is not None and el not in ("none", "swash_plate", "speed_fluctuation"):
        out += f" x{fac:.3g}"
    return out


def twin_table(results: list[dict]) -> str:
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
        wf = _cell(r["wear_factor"], ".3g")
        if r["wear_factor_interval"]:
            lo, hi = r["wear_factor_interval"]
            wf += f" [{lo:.3g}, {hi:.3g}]"
        rows.append(
            [
                label(r["file"], r.get("recording_id")),
                wf,
                r["twin_grade"] or "-",
                _cell(r["twin_grade_probability"], ".2f"),
                _cell(r["twin_beyond_limit_probability"], ".2f"),
                "-" if r["twin_consistent"] is None else str(r["twin_consistent"]).lower(),
                _cell(r["twin_chi2"], ".3g"),
                _element_label(r),
            ]
        )
    if not rows:
        return ""
    return "\n".join(["", "twin (pipelines.calibrate):", *_aligned([head, *rows])]) + "\n"


def csv_text(results: list[dict], twin: bool = False, change: bool = False) -> str:
    """The results as CSV (lists and dicts as JSON, warnings joined by '; ')."""
    from simulate.support import jsonable

    keys = result_keys(twin, change)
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


# ---------------------------------------------------------------- monitor --
def monitor_csv(rows: list[dict[str, Any]]) -> str:
    """``monitor.csv`` (and ``fleet.csv``): one row per recording (pump), lists joined."""
    keys = list(dict.fromkeys(k for r in rows for k in r))
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(keys)
    for r in rows:
        cells = []
        for k in keys:
            v = r.get(k)
            if k == "changed_most" and v:
                v = "; ".join(f"{m['channel']} {m['label']} {m['change_db']:+.1f} dB" for m in v)
            elif k == "warnings":
                v = "; ".join(v or [])
            elif isinstance(v, list | dict):
                v = json.dumps(v)
            cells.append("" if v is None else v)
        w.writerow(cells)
    return buf.getvalue()


def monitor_table(data: dict[str, Any]) -> str:
    """The printed table of one pump's recordings in time order, and the forecast."""
    head = ["hours", "file", "since commissioning", "p", "wear factor [90%]", "grade", "ok"]
    rows = []
    for r in data["recordings"]:
        name = r["file"] if r["recording_id"] is None else f"{r['file']} [{r['recording_id']}]"
        if r["error"]:
            rows.append([_cell(r["hours"], ".1f"), name, "ERROR", "", "", "", ""])
            continue
        verdict = {None: "-", True: "changed", False: "no change"}[r["changed"]]
        verdict = "commissioning" if r["role"] == "commissioning" else verdict
        wf = "-"
        if r.get("wear_factor") is not None:
            lo, hi = r["wear_factor_interval"]
            wf = f"{r['wear_factor']:.3g} [{lo:.3g}, {hi:.3g}]"
        ok = r.get("twin_consistent")
        rows.append(
            [
                _cell(r["hours"], ".1f"),
                name,
                verdict,
                _cell(r["change_p_value"], ".2g"),
                wf,
                r.get("twin_grade") or r.get("grade") or "-",
                "-" if ok is None else ("yes" if ok else "no"),
            ]
        )
    first, *aligned = _aligned([head, *rows])
    lines = [first]
    for line, r in zip(aligned, data["recordings"], strict=True):
        lines.append(line)
        if r["error"]:
            lines.append(f"    error: {r['error']}")
    fc = data["forecast"]
    if fc["hours_to_limit"] is not None and fc["interval"][1] == 0:
        lines.append(
            f"\nforecast at {fc['at_hours']:.6g} h: the limit factor "
            f"{data['pump']['limit_factor']:g} is reached (P = {fc['probability_reached']:.2f})"
        )
    elif fc["hours_to_limit"] is not None:
        lo, hi = fc["interval"]
        lines.append(
            f"\nforecast at {fc['at_hours']:.6g} h: limit factor "
            f"{data['pump']['limit_factor']:g} in {fc['hours_to_limit']:.4g} h "
            f"(90 % interval {lo:.4g} to {hi:.4g} h)"
        )
    else:
        lines.append(f"\nforecast: none ({fc['reason']})")
    return "\n".join(lines) + "\n"


def fleet_table(lines: list[dict[str, Any]]) -> str:
    """The printed summary of a fleet: one line per pump."""
    head = ["pump", "recordings", "last hours", "wear factor", "changed", "hours to limit [90%]"]
    rows = []
    for s in lines:
        if s.get("error"):
            rows.append(
                [s["pump"], str(s.get("recordings", "")), "", "", "", f"ERROR: {s['error']}"]
            )
            continue
        left = "-" if s["hours_to_limit"] is None else (
            f"{s['hours_to_limit']:.4g} [{s['interval'][0]:.4g}, {s['interval'][1]:.4g}]"
        )  # fmt: skip
        rows.append(
            [
                s["pump"],
                str(s["recordings"]),
                _cell(s["last_hours"], ".1f"),
                _cell(s["wear_factor"], ".3g"),
                {None: "-", True: "yes", False: "no"}[s["changed"]],
                left,
            ]
        )
    return "\n".join(_aligned([head, *rows])) + "\n"
