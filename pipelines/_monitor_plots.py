"""The figure and the HTML report of ``python -m pipelines.monitor`` (no computation here).

``trend_figure`` takes the plain data of ``models.monitor_result.MonitorResult.to_dict()`` (and the
forecast's fitted curve) and returns a Figure on the Agg canvas; ``report_html`` the
self-contained report (the figure embedded as a data URI, no external file or script).
"""

from __future__ import annotations

import base64
import html
import io
import math
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from ._figures import figure as _figure

_GRADE_COLORS = ("#e8f5e9", "#fffde7", "#fff3e0", "#ffebee")


def trend_figure(data: dict[str, Any], curve: dict[str, list[float]] | None = None) -> Figure:
    """Wear factor and its 90 % interval against hours, with the grade bands, the limit line
    and the forecast; below, the change since commissioning (``-log10 p``)."""
    recs = [r for r in data["recordings"] if r.get("hours") is not None and not r.get("error")]
    pump, fc = data["pump"], data["forecast"]
    fig = _figure(8.0, 6.0)
    top, bottom = fig.subplots(2, 1, sharex=True, height_ratios=(3, 1.3))
    wear = [r for r in recs if r.get("wear_factor") is not None and r.get("wear_factor_interval")]
    if not wear:  # a severity model's readings
        wear = [
            {**r, "wear_factor": r.get("severity") or r["severity_interval"][0],
             "wear_factor_interval": r["severity_interval"]}
            for r in recs if r.get("severity_interval")
        ]  # fmt: skip
    limit, top_f = pump.get("limit_factor"), pump.get("max_factor")
    if wear:
        h = np.array([r["hours"] for r in wear])
        f = np.array([r["wear_factor"] for r in wear])
        lo = np.array([r["wear_factor_interval"][0] for r in wear])
        hi = np.array([min(r["wear_factor_interval"][1], top_f or math.inf) for r in wear])
        top.errorbar(h, f, yerr=[f - lo, hi - f], fmt="o", ms=4, color="k", lw=1,
                     label="wear factor, 90 % interval")  # fmt: skip
    if curve and curve.get("hours"):
        ch = np.array(curve["hours"])
        top.plot(ch, curve["median"], color="tab:blue", lw=1.5, label="fitted trend (median)")
        top.fill_between(ch, curve["lo"], curve["hi"], color="tab:blue", alpha=0.15,
                         label="90 % band")  # fmt: skip
    ymax = 1.5 * (limit or 2.0)
    if wear:
        ymax = max(ymax, 1.2 * float(np.max(f)))
    for i, g in enumerate(pump.get("grades") or []):
        top.axhspan(g["low"], min(g["high"], 1e6), color=_GRADE_COLORS[i % 4], zorder=0)
        if g["low"] < ymax:
            top.text(0.005, g["low"] * 1.03, g["name"], transform=top.get_yaxis_transform(),
                     fontsize=8, color="0.4", va="bottom")  # fmt: skip
    if limit:
        top.axhline(limit, color="tab:red", lw=1.2, ls="--", label=f"limit factor {limit:g}")
    if fc.get("hours_to_limit") is not None and limit:
        at = fc["at_hours"]
        lo_h, hi_h = fc["interval"]
        top.errorbar([at + fc["hours_to_limit"]], [limit], xerr=[[fc["hours_to_limit"] - lo_h],
                     [hi_h - fc["hours_to_limit"]]], fmt="D", color="tab:red", capsize=4,
                     label="limit reached (forecast, 90 %)")  # fmt: skip
        top.axvline(at, color="0.5", lw=0.8, ls=":")
    top.set_yscale("log")
    top.set_ylim(0.9, ymax)
    top.set_ylabel("wear factor f [1]")
    title = f"{pump.get('name', 'pump')}: "
    if fc.get("hours_to_limit") is None:
        title += f"no forecast ({fc.get('reason') or 'no data'})"
    elif fc["interval"][1] == 0:
        title += f"limit reached (P = {fc['probability_reached']:.2f})"
    else:
        lo_h, hi_h = fc["interval"]
        title += f"limit in {fc['hours_to_limit']:.4g} h (90 %: {lo_h:.4g} to {hi_h:.4g} h)"
    top.set_title(title if len(title) < 110 else title[:107] + "...", fontsize=9)
    if top.get_legend_handles_labels()[0]:
        top.legend(fontsize=7, loc="lower right")
    ch_recs = [r for r in recs if r.get("change_p_value") is not None]
    if ch_recs:
        h = np.array([r["hours"] for r in ch_recs])
        lp = -np.log10(np.maximum([r["change_p_value"] for r in ch_recs], 1e-300))
        changed = np.array([bool(r["changed"]) for r in ch_recs])
        bottom.scatter(h[changed], lp[changed], color="tab:red", s=14, label="changed")
        bottom.scatter(h[~changed], lp[~changed], color="tab:green", s=14, label="no change")
        bottom.axhline(2.0, color="0.4", lw=0.8, ls="--", label="1 % false alarms")
        bottom.legend(fontsize=7, loc="best")
    bottom.set_ylabel("-log10 p\n(since commissioning)", fontsize=8)
    bottom.set_xlabel("operating hours [h]")
    return fig


def png_bytes(fig: Figure, dpi: int = 110) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    return buf.getvalue()


def _cell(v: Any, spec: str = ".3g") -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return format(v, spec) if math.isfinite(v) else "inf"
    if isinstance(v, list):
        return "[" + ", ".join(_cell(x, spec) for x in v) + "]"
    return html.escape(str(v))


def report_html(data: dict[str, Any], png: bytes) -> str:
    """The self-contained report: the pump, the forecast, the figure, every recording."""
    pump, fc = data["pump"], data["forecast"]
    img = base64.b64encode(png).decode("ascii")
    if fc.get("hours_to_limit") is not None:
        lo, hi = fc["interval"]
        verdict = (
            f"<b>{fc['hours_to_limit']:.4g} h</b> to the limit factor {pump['limit_factor']:g} "
            f"(90 % interval {lo:.4g} to {hi:.4g} h), forecast at {fc['at_hours']:.4g} h from "
            f"{fc['readings']} readings; P(limit already reached) = "
            f"{fc['probability_reached']:.2f}."
        )
    else:
        verdict = f"No forecast: {html.escape(str(fc.get('reason')))}."
    cols = ["hours", "file", "role", "changed", "change_p_value", "wear_factor",
            "wear_factor_interval", "twin_grade", "twin_consistent", "grade", "error"]  # fmt: skip
    rows = []
    for r in data["recordings"]:
        cells = [_cell(r.get(c), ".4g" if c == "hours" else ".3g") for c in cols]
        most = [f"{m['channel']} {m['label']} {m['change_db']:+.1f} dB" for m in
                (r.get("changed_most") or [])[:3]]  # fmt: skip
        cells.append(html.escape("; ".join(most)))
        rows.append("<tr>" + "".join(f"<td>{c}</td>" for c in cells) + "</tr>")
    head = "".join(f"<th>{html.escape(c)}</th>" for c in cols + ["changed most"])
    info = "".join(
        f"<li>{html.escape(k)}: {_cell(v)}</li>" for k, v in pump.items() if k != "grades"
    )
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<title>pumpwear monitor: {html.escape(str(pump.get("name")))}</title>
<style>body{{font-family:sans-serif;margin:2em;max-width:75em}}
table{{border-collapse:collapse;font-size:0.8em}}td,th{{border:1px solid #ccc;padding:2px 6px}}
th{{background:#f3f3f3}}</style></head><body>
<h1>{html.escape(str(pump.get("name")))}</h1>
<p>{verdict}</p>
<p><small>Method: {html.escape(str(fc.get("method")))}</small></p>
<img alt="wear factor and change since commissioning against hours"
 src="data:image/png;base64,{img}">
<h2>Pump</h2><ul>{info}</ul>
<h2>Recordings in time order</h2>
<table><tr>{head}</tr>
{"".join(rows)}
</table>
<p><small>pumpwear (python -m pipelines.monitor); changed: the model-free change detector
(models.change) against the commissioning recording(s), 1 % false alarms.</small></p>
</body></html>
"""
