"""Text formatting for the command-line reports: metrics, modes, RMS (no computation here)."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import numpy as np

    import simulate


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


def format_modes(m: simulate.Modes, light_damping: float) -> str:
    """Tables of the 13 undamped natural frequencies and the damped eigenvalues
    (the modes of damping ratio below ``light_damping`` [1] marked lightly damped)."""
    import numpy as np  # here: the commands that only format metrics start without it

    lines = ["Undamped natural frequencies sqrt(eig(K, M)) / 2 pi:", "  mode      f [Hz]"]
    lines += [f"  {i:4d}  {f:10.4f}" for i, f in enumerate(m.frequency_hz, 1)]
    lam = m.eigenvalues
    osc = np.nonzero(lam.imag > 0)[0]
    real = np.nonzero(lam.imag == 0)[0]
    lines.append(
        f"Damped eigenvalues of M, C + G, K: {len(osc)} oscillatory pairs, "
        f"{len(real)} real (overdamped); stable: {'yes' if m.is_stable else 'NO'}"
    )
    lines.append("  |lambda|/2pi [Hz]  Im/2pi [Hz]  damping ratio [1]  decay time [s]")
    for i in osc[np.argsort(np.abs(lam[osc]))]:
        light = "  lightly damped" if m.damping_ratio[i] < light_damping else ""
        lines.append(
            f"  {abs(lam[i]) / (2 * math.pi):17.4f}  {lam[i].imag / (2 * math.pi):11.4f}"
            f"  {m.damping_ratio[i]:17.3e}  {-1 / lam[i].real:14.4g}{light}"
        )
    if len(real):
        tau = -1.0 / lam[real].real
        lines.append(
            f"  real eigenvalues: decay times {tau.min():.3g} .. {tau.max():.3g} s "
            "(damping ratio 1)"
        )
    return "\n".join(lines)


def format_rms(table: dict[float, dict[str, np.ndarray]], course: str, harmonics: int) -> str:
    """RMS accelerations (X, Y, Z) per wear factor and point."""
    lines = [
        f"RMS acceleration [m/s^2], {course} course, exact steady state "
        f"(shaft orders <= {harmonics}):",
        f"  {'wear factor':>11}  {'point':>5}  {'X':>11}  {'Y':>11}  {'Z':>11}",
    ]
    for factor, row in table.items():
        for pt, v in row.items():
            lines.append(f"  {factor:11g}  {pt:>5}  {v[0]:11.4e}  {v[1]:11.4e}  {v[2]:11.4e}")
    return "\n".join(lines)
