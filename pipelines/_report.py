"""Text formatting of metrics for the command-line reports (no computation here)."""

from __future__ import annotations

import math
from typing import Any


def _f(x: Any, fmt: str = ".3f") -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "n/a"
    return format(float(x), fmt)


def format_metrics(target: str, report: dict) -> str:
    """One line of the headline metrics of a validation/evaluation report."""
    o = report.get("overall", {})
    n = report.get("n", o.get("n"))
    if target == "severity":
        below = o.get("below_limit")
        if below is not None:
            seen = o.get("beyond_limit_reported")
            return (
                f"n={n}  MAE(log factor) below the limit={_f(below.get('mae_log'))} "
                f"(x{_f(below.get('factor_error'), '.2f')}, n={below.get('n')}), all rows "
                f"capped at the limit={_f(o.get('mae_log'))}; beyond the limit read as "
                f">= limit: {_f(seen, '.0%')}"
            )
        return (
            f"n={n}  MAE(log factor)={_f(o.get('mae_log'))}  "
            f"typical factor error x{_f(o.get('factor_error'), '.2f')}  R2={_f(o.get('r2'))}"
        )
    line = f"n={n}  accuracy={_f(o.get('accuracy'))}  macro-F1={_f(o.get('macro_f1'))}"
    if o.get("roc_auc") is not None:
        line += f"  ROC-AUC={_f(o.get('roc_auc'))}"
    if report.get("ece") is not None:
        line += f"  ECE={_f(report.get('ece'))}"
    return line


def format_limit(limit_factor: Any) -> str:
    """The dataset's limit factor for a summary line; ``None`` when it did not converge.

    With explicit ``[[wear.grades]]`` a dataset can be generated although the loop areas
    never settle within the sweep: its manifest then has ``limit_factor = None``.
    """
    if limit_factor is None:
        return "none (the loop areas do not converge within the sweep; beyond_limit is false)"
    return format(float(limit_factor), "g")


def snr_label(snr: float) -> str:
    """``"inf"`` for noiseless, else the SNR in dB."""
    return "noiseless" if math.isinf(float(snr)) else f"{float(snr):g} dB"
