"""python -m pipelines.evaluate: metrics, detectability curve, calibration and ROC of a model."""

from __future__ import annotations

import json
import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from ._report import format_metrics, snr_label
from .cli import UserError, check_output, dataset_inputs, parser, run

EPILOG = """\
example:
  python -m pipelines.evaluate --model grade.zip --data data/default --out reports/grade

Which recordings are evaluated: when --data is the dataset the model was trained on
(same dataset identity), only the recordings of the split's held-out part (whole
pump units, or the held-out speed range) are used; any other dataset is unseen, and
all of it is used. The report says which. Outputs in --out: metrics.json, report.md
and PNG figures (confusion matrix, metric against SNR = the detectability curve,
reliability curve, ROC of the limit detector, predicted vs true severity).
"""


def build_parser():
    p = parser(
        "python -m pipelines.evaluate",
        "Evaluate a saved wear model on a dataset and write a report with figures.",
        EPILOG,
    )
    p.add_argument("--model", type=Path, required=True, help="model file from pipelines.train")
    p.add_argument("--data", type=Path, required=True, help="dataset directory")
    p.add_argument("--out", type=Path, required=True, help="report directory (created)")
    p.add_argument(
        "--all-rows",
        action="store_true",
        help="evaluate every recording, even those the model was trained on",
    )
    p.add_argument("--quiet", action="store_true", help="print nothing but errors")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    check_output(args.out, [args.model, *dataset_inputs(args.data)], folder=True)
    # After parsing: --help stays fast.
    from models import evaluate_model, is_test_row, load_bundle
    from models.evaluation import evaluation_rows, ood_rate
    from models.persist import jsonable
    from simulate.support import atomic_write_text

    from ._data import load_dataset

    bundle = load_bundle(args.model)
    meta = bundle.metadata
    target = meta.get("target")
    if target not in ("grade", "beyond_limit", "severity"):
        raise UserError(f"{args.model}: metadata does not say which target the model predicts")
    table, manifest = load_dataset(args.data)
    rows, which = evaluation_rows(table, meta, manifest["identity"], all_rows=args.all_rows)
    which = which.replace("all_rows=True", "--all-rows")  # the flag that set it
    if not is_test_row(table.iloc[rows]).any():
        raise UserError(f"{args.data}: no recordings to evaluate ({which})")
    sub = table.iloc[rows].reset_index(drop=True)
    args.out.mkdir(parents=True, exist_ok=True)
    variants = list(bundle.variants) or ["model"]
    t0 = time.perf_counter()
    reports, ood_rates = {}, {}
    limit = meta.get("limit_factor") or manifest.get("limit_factor")
    for v in variants:
        est, ood, _ = bundle.get(None if not bundle.variants else v)
        reports[v] = evaluate_model(est, sub, target, limit_factor=limit)
        ood_rates[v] = ood_rate(est, ood, sub)
    figures = _figures(args.out, target, reports, meta)
    summary = {
        "model": str(args.model),
        "target": target,
        "kind": meta.get("kind"),
        "dataset": {
            "path": str(args.data),
            "identity": manifest["identity"],
            "rows": int(len(table)),
        },
        "trained_on": meta.get("dataset"),
        "which": which,
        "evaluated_rows": int(is_test_row(sub).sum()),
        "baseline_rows": int((~is_test_row(sub)).sum()),
        "baseline_reference": meta.get("baseline_reference"),
        "baseline_match": meta.get("baseline_match"),
        "limit_factor": limit,
        "seconds": time.perf_counter() - t0,
        "figures": figures,
        "variants": {
            v: {k: d.get(k) for k in ("n", "overall", "labels", "ece", "by_snr")}
            | {"ood_rate": ood_rates[v]}
            for v, d in ((v, r.to_dict()) for v, r in reports.items())
        },
    }
    atomic_write_text(args.out / "metrics.json", json.dumps(jsonable(summary), indent=1))
    atomic_write_text(args.out / "report.md", _markdown(summary, reports))
    if not args.quiet:
        print(
            f"evaluated {args.model} ({target}) on {summary['evaluated_rows']} recordings "
            f"({summary['baseline_rows']} baseline recordings as references only): {which}"
        )
        for v, r in reports.items():
            rate = ood_rates[v]
            extra = "" if rate is None else f"  flagged OOD {rate:.1%}"
            print(f"  [{v}] {format_metrics(target, r.to_dict())}{extra}")
        print(f"wrote {args.out / 'report.md'}, metrics.json and {len(figures)} figures")
    return 0


def _figures(out: Path, target: str, reports: dict, meta: dict) -> list[str]:
    import numpy as np

    from . import _eval_plots as plots
    from ._figures import save

    names = []

    def put(fig, name):
        save(fig, out / name)
        names.append(name)

    by_snr = {v: r.by_snr for v, r in reports.items()}
    if target == "severity":
        put(
            plots.detectability(
                by_snr,
                "mae_log",
                "MAE of log wear factor",
                "Severity error against SNR (held-out recordings)",
            ),
            "detectability.png",
        )
        lim = (meta.get("dataset") or {}).get("limit_factor")
        put(
            plots.severity_scatter(
                {v: (r.y_true, r.y_pred) for v, r in reports.items()},
                "Severity: predicted vs true wear factor",
                lim,
            ),
            "severity.png",
        )
        return names
    labels = next(iter(reports.values())).labels
    cms = {v: np.asarray(r.overall["confusion_matrix"]) for v, r in reports.items()}
    put(plots.confusion(cms, labels, f"Confusion matrix: {target}"), "confusion.png")
    if target == "beyond_limit":
        put(
            plots.detectability(
                by_snr,
                "roc_auc",
                "ROC-AUC",
                "Detectability of the limit trajectory against SNR",
                0.5,
            ),
            "detectability.png",
        )
    else:
        # "chance" is the accuracy of always answering the most frequent class
        counts = next(iter(reports.values())).overall["confusion_matrix"]
        totals = [sum(row) for row in counts]
        chance = max(totals) / max(sum(totals), 1)
        put(
            plots.detectability(
                by_snr,
                "accuracy",
                "accuracy",
                f"Detectability: {target} accuracy against SNR",
                chance,
            ),
            "detectability.png",
        )
    curves = {v: r.reliability for v, r in reports.items() if r.proba is not None}
    if curves:
        put(plots.reliability(curves, f"Reliability: {target}"), "reliability.png")
    if target == "beyond_limit":
        rocs = {v: (r.roc, r.overall.get("roc_auc")) for v, r in reports.items()}
        if any(df is not None for df, _ in rocs.values()):
            put(plots.roc(rocs, "Limit-trajectory detector (beyond_limit): ROC"), "roc.png")
    return names


def _reference_text(summary: dict) -> str:
    rule = summary.get("baseline_reference")
    if rule == "as_commissioned":
        where = (
            "the same operating point"
            if summary.get("baseline_match") != "other_op"
            else "another operating point"
        )
        return f"one recording of the unit as commissioned, at {where}"
    if rule == "lowest_grade":
        return (
            "one other healthy recording of the unit (the training data had no "
            "as-commissioned recordings)"
        )
    return "n/a"


def _cell(x, fmt=".3f") -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "n/a"
    return format(x, fmt) if isinstance(x, int | float) else str(x)


def _markdown(summary: dict, reports: dict) -> str:
    target = summary["target"]
    lines = [
        f"# Evaluation of `{summary['model']}`",
        "",
        f"- target: **{target}**, estimator: {summary['kind']}",
        f"- dataset: `{summary['dataset']['path']}` (identity `{summary['dataset']['identity']}`"
        f", {summary['dataset']['rows']} recordings)",
        f"- trained on: identity `{(summary['trained_on'] or {}).get('identity')}`",
        f"- evaluated: {summary['evaluated_rows']} recordings, {summary['which']}",
        f"- baseline (as-commissioned) recordings used as references, never as test rows: "
        f"{summary['baseline_rows']}; the baseline variant's reference: "
        f"{_reference_text(summary)}",
        "",
        "## Overall",
        "",
    ]
    if target == "severity":
        lines += [
            f"Severity is the log wear factor up to the limit factor "
            f"({_cell(summary.get('limit_factor'), 'g')}): beyond it the trajectories no "
            "longer change, and a prediction at the limit reads `>= limit`.",
            "",
            "| variant | n below limit | MAE log factor below limit | typical factor "
            "error | n all | MAE all (capped at the limit) | beyond limit read `>= limit` "
            "| flagged OOD |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for v, r in reports.items():
            o = r.overall
            b = o.get("below_limit") or o
            rate = summary["variants"][v]["ood_rate"]
            lines.append(
                f"| {v} | {b.get('n')} | {_cell(b.get('mae_log'))} | "
                f"x{_cell(b.get('factor_error'), '.2f')} | {o['n']} | "
                f"{_cell(o.get('mae_log'))} | "
                f"{_cell(o.get('beyond_limit_reported'), '.0%')} | "
                f"{_cell(rate, '.1%')} |"
            )
    else:
        lines += [
            "| variant | n | accuracy | macro-F1 | ROC-AUC | ECE | flagged OOD |",
            "|---|---|---|---|---|---|---|",
        ]
        for v, r in reports.items():
            o = r.overall
            rate = summary["variants"][v]["ood_rate"]
            lines.append(
                f"| {v} | {o['n']} | {_cell(o.get('accuracy'))} | "
                f"{_cell(o.get('macro_f1'))} | {_cell(o.get('roc_auc'))} | "
                f"{_cell(r.ece)} | {_cell(rate, '.1%')} |"
            )
    lines += ["", "## Against SNR (detectability)", ""]
    metric = "mae_log" if target == "severity" else "accuracy"
    for v, r in reports.items():
        df = r.by_snr
        if df is None:
            continue
        cells = ", ".join(
            f"{snr_label(s)}: {_cell(m)} (n={n})"
            for s, m, n in zip(df["snr_db"], df[metric], df["n"], strict=True)
        )
        lines.append(f"- {v}, {metric}: {cells}")
    if target != "severity":
        lines += ["", "## Confusion matrices (rows true, columns predicted)", ""]
        for v, r in reports.items():
            labels = [str(x) for x in r.labels]
            lines += [
                f"**{v}**",
                "",
                "| true \\ predicted | " + " | ".join(labels) + " |",
                "|---" * (len(labels) + 1) + "|",
            ]
            for lab, row in zip(labels, r.overall["confusion_matrix"], strict=True):
                lines.append(f"| {lab} | " + " | ".join(str(c) for c in row) + " |")
            lines.append("")
    lines += ["## Figures", ""] + [f"![{f}]({f})" for f in summary["figures"]]
    return "\n".join(lines) + "\n"


def console() -> int:
    """The console script ``pumpwear-evaluate`` ([project.scripts]): main through run."""
    return run(main, prog="pipelines.evaluate")


if __name__ == "__main__":
    sys.exit(console())
