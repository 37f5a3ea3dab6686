"""The evaluation report of a saved model: its summary (``metrics.json``) and ``report.md``.

``evaluation_summary`` gathers what ``pipelines.evaluate`` writes to ``metrics.json`` from
the model's metadata, the dataset and each variant's ``Evaluation``;
``evaluation_markdown`` writes the report; ``chance_accuracy`` is the accuracy of always
answering the most frequent class (the detectability figure's chance line).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any


def snr_label(snr: float) -> str:
    """``"noiseless"`` for an infinite SNR [dB], else the SNR in dB."""
    return "noiseless" if math.isinf(float(snr)) else f"{float(snr):g} dB"


def chance_accuracy(confusion: Sequence[Sequence[int]]) -> float:
    """Accuracy [1] of always answering the most frequent true class of ``confusion``."""
    totals = [sum(row) for row in confusion]
    return max(totals) / max(sum(totals), 1)


def evaluation_summary(
    *,
    model: str,
    metadata: Mapping[str, Any],
    data: str,
    manifest: Mapping[str, Any],
    rows: int,
    which: str,
    test_rows: int,
    baseline_rows: int,
    limit_factor: float | None,
    seconds: float,
    figures: Sequence[str],
    reports: Mapping[str, Any],
    ood_rates: Mapping[str, float | None],
) -> dict[str, Any]:
    """The summary of an evaluation (``metrics.json``).

    Parameters
    ----------
    model, data : str
        The model file and the dataset folder, as given.
    metadata : mapping
        The model's metadata (``ModelBundle.metadata``).
    manifest : mapping
        The dataset's manifest (its ``identity``).
    rows : int
        Recordings in the dataset.
    which : str
        Which recordings were evaluated, in words.
    test_rows, baseline_rows : int
        Recordings evaluated, and baseline recordings used as references only.
    limit_factor : float or None
        The limit factor [1] of the severity target.
    seconds : float
        Wall time of the evaluation [s].
    figures : sequence of str
        The figure files written.
    reports : mapping of str to Evaluation
        Per variant.
    ood_rates : mapping of str to float or None
        Per variant, the share [1] of recordings flagged out of distribution.

    Returns
    -------
    dict
    """
    return {
        "model": model,
        "target": metadata.get("target"),
        "kind": metadata.get("kind"),
        "dataset": {"path": data, "identity": manifest["identity"], "rows": int(rows)},
        "trained_on": metadata.get("dataset"),
        "which": which,
        "evaluated_rows": int(test_rows),
        "baseline_rows": int(baseline_rows),
        "baseline_reference": metadata.get("baseline_reference"),
        "baseline_match": metadata.get("baseline_match"),
        "limit_factor": limit_factor,
        "seconds": seconds,
        "figures": list(figures),
        "variants": {
            v: {k: d.get(k) for k in ("n", "overall", "labels", "ece", "by_snr")}
            | {"ood_rate": ood_rates[v]}
            for v, d in ((v, r.to_dict()) for v, r in reports.items())
        },
    }


def _reference_text(summary: Mapping[str, Any]) -> str:
    """What the baseline variant's reference was, in words."""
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


def _cell(x: Any, fmt: str = ".3f") -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "n/a"
    return format(x, fmt) if isinstance(x, int | float) else str(x)


def evaluation_markdown(summary: Mapping[str, Any], reports: Mapping[str, Any]) -> str:
    """``report.md``: the summary, the overall metrics, metric against SNR, confusion matrices
    and the figures, of a summary from ``evaluation_summary`` and its ``Evaluation``s."""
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
