"""python -m pipelines.evaluate: metrics, detectability curve, calibration and ROC of a model."""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from ._report import format_metrics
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
    from models import evaluate_model, load_bundle
    from models.evaluation import ood_rate
    from models.report import evaluation_markdown, evaluation_summary
    from models.targets import evaluation_rows, is_test_row
    from simulate.support import atomic_write_text, jsonable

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
    summary = evaluation_summary(
        model=str(args.model),
        metadata=meta,
        data=str(args.data),
        manifest=manifest,
        rows=len(table),
        which=which,
        test_rows=is_test_row(sub).sum(),
        baseline_rows=(~is_test_row(sub)).sum(),
        limit_factor=limit,
        seconds=time.perf_counter() - t0,
        figures=figures,
        reports=reports,
        ood_rates=ood_rates,
    )
    atomic_write_text(args.out / "metrics.json", json.dumps(jsonable(summary), indent=1))
    atomic_write_text(args.out / "report.md", evaluation_markdown(summary, reports))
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

    from models.report import chance_accuracy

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
        chance = chance_accuracy(next(iter(reports.values())).overall["confusion_matrix"])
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


def console() -> int:
    """The console script ``pumpwear-evaluate`` ([project.scripts]): main through run."""
    return run(main, prog="pipelines.evaluate")


if __name__ == "__main__":
    sys.exit(console())
