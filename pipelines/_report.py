"""Text formatting for the command-line reports: metrics, modes, RMS, the calibration.

No computation here (the calibration summary asks the twin for its discrepancy share).
"""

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


def calibration_summary(twin: Any) -> str:
    """The calibration summary that ``pipelines.calibrate`` prints of a ``Twin``."""
    lines = [
        f"calibrated {len(twin.free)} unit parameters"
        + (f" and {len(twin.channels)} channel gains" if twin.fit_gains else "")
        + f" on {len(twin.operating_points)} recording(s) in "
        f"{twin.info.get('seconds', float('nan')):.1f} s"
    ]
    lines.append("chi2/dof per channel: " + ", ".join(f"{c} {v:.3g}" for c, v in twin.chi2.items()))
    lines.append("operating points:")
    for op in twin.operating_points:
        dp = "-" if op["dp"] is None else f"{op['dp'] / 1e6:.3f}"
        lines.append(
            f"  {op['name']}: {op['shaft_hz'] * 60:.1f} rpm ({op['shaft_source']}), "
            f"p1 {op['p1'] / 1e6:.3f} MPa, dp {dp} MPa, {op['course']} course, "
            f"start angle {op['start_angle']:.3f} rad, chi2/dof {op['chi2']:.3g}"
        )
    ident = twin.identified()
    s = twin.singular_values
    lines.append(
        f"identifiable directions: {len(ident)} of {s.size} determined by the data "
        f"(singular value > 1; the others by the prior); largest {s[0]:.3g}, "
        f"smallest {s[-1]:.3g}"
    )
    for i, d in enumerate(ident[:5]):
        load = ", ".join(f"{n} {v:+.2f}" for n, v in d["loadings"].items())
        lines.append(f"  {i + 1}. s = {d['singular_value']:.3g}: {load}")
    if len(ident) > 5:
        lines.append(f"  ... {len(ident) - 5} more")
    checks = twin.info.get("checks") or {}
    if checks:
        shifts = ", ".join(f"{g} {v:.2g}" for g, v in checks.get("shifts", {}).items())
        lines.append(f"shift from the design, RMS prior SDs per group: {shifts}")
        if checks.get("r2"):
            r2 = ", ".join(f"{c} {v:.4f}" for c, v in checks["r2"].items())
            lines.append(f"share of the piston-order energy the model explains (R^2): {r2}")
    from models.twin.context import DISCREPANCY_LIMIT
    from models.twin.reference import discrepancy_share

    for ref in twin.references:
        share = discrepancy_share(twin, ref)
        lines.append(
            f"discrepancy: the calibrated model leaves {share:.1%} of {ref.name} unexplained "
            "beyond its noise"
            + (
                " (above 2 %: later recordings at other operating points are unreadable; "
                "commission there too)"
                if share > DISCREPANCY_LIMIT
                else "; later recordings are read against it"
            )
        )
    if twin.gyroscopic_sign != 1:
        lines.append("rotation handedness: gyroscopic sign -1 (fits better than +1)")
    own = twin.info.get("commissioning_wear") or {}
    if own:
        lines.append(
            f"the commissioning recordings' own swash-plate factor: best {own['factor']:.3g} "
            f"(likelihood ratio against 1: e^{own['likelihood_ratio'] / 2:.3g})"
        )
    lim = twin.limit_factor
    lines.append(
        "grades: "
        + ", ".join(f"{g.name} [{g.low:g}, {g.high:g})" for g in twin.grades)
        + (f"; limit factor {lim:g}" if lim else "")
    )
    for w in twin.info.get("warnings", []):
        lines.append(f"warning: {w}")
    return "\n".join(lines) + "\n"
