"""The twin on pumps that are not its model: the worlds of ``simulate.dataset.WORLDS``.

Protocol (per world): ``units`` pump units drawn as the generator draws them (+-2 %, one
dataset per unit, seed ``seed + i``; a unit the generator refuses for resonance is skipped
and the next seed drawn), the world's settings applied by ``simulate.dataset.world_config``
(with the base's grades, so a factor has the same grade in every world), three operating
points, one as-commissioned recording per operating point and ``per_grade`` recordings per
grade and operating point, 1 s at 20 kHz. The twin is calibrated on the unit's ONE
commissioning recording at operating point 0 and reads every test recording at operating
points 1 and 2; white noise at ``snr`` is added to each (``benchmarks.twin.noisy``); start
angle unknown, speed estimated. The world's pump is what the generator makes of its
settings: changes of another element (``[[wear.sweep]]``) and of the sensors are in the test
recordings only (after commissioning), the structure, course and shape in all of them.

Metrics (``world_metrics``): grade accuracy over all recordings (a recording without a grade
counts as wrong), among the answers, the answer rate (consistent and graded), MAE of ``log f``
below the limit among the answers, 90 % coverage (of the swash plate's interval, all
recordings), confidently wrong (consistent, graded wrong, interval excluding the truth),
element accuracy (the named change is one the world allows: ``EXPECTED``), seconds per
calibration and per recording.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
import pandas as pd

from models.twin import calibrate
from models.twin.checks import CalibrationError
from simulate.dataset import generate, load_config, read_dataset, split_roles, world_config
from simulate.dataset.config import ConfigError
from simulate.dataset.plan import make_plan
from simulate.dataset.worlds import WORLDS

#: The rows of issue 16's table (and the element worlds at 5-10 %, 30 %, x 2).
DEFAULT_WORLDS = (
    "control",
    "ramp_and_delivery_start_0.6x",
    "ramp_40pct_narrower",
    "speed_ripple_0.3pct_1x",
    "ported_course",
    "gyroscopic_sign_flipped",
    "eq10_as_printed",
    "bearing1_x0.7",
    "bearing3_x0.7",
    "bearing2_x2",
    "valve_plate_x0.7-0.9",
    "bearing3_x0.9",
    "bearing2_x1.3",
    "valve_plate_x0.95",
    "all_gains_10pct_off",
    "one_gain_10pct_off",
)
_NOTHING = {"none", "swash_plate"}


def expected(world: str) -> set[str] | None:
    """The answers that name the world's change correctly (None: no element metric)."""
    settings = WORLDS[world]
    sweep = settings.get("wear.sweep")
    if sweep:
        e = sweep[0]["element"]
        return {e, f"swash_plate+{e}"}
    if "sensors.gain_common" in settings:
        return _NOTHING | {"sensor_gains"}
    if "sensors.gain" in settings:
        return _NOTHING | {"sensor_gain"}
    if "sensors.sign" in settings:
        return {"sensor_sign"}
    if "operating_points.speed_ripple" in settings:
        return _NOTHING | {"speed_fluctuation"}
    return set(_NOTHING)


def world_units(
    world: str, count: int, seed: int, work: Path, per_grade: int = 2
) -> tuple[pd.DataFrame, list[int]]:
    """The recordings (noiseless) of ``count`` accepted units of ``world`` and their seeds."""
    import tomllib

    base_raw = tomllib.loads(load_config().to_toml())
    tables, seeds, s = [], [], seed
    while len(seeds) < count:
        s += 1
        raw = dict(base_raw)
        raw["seed"] = s
        raw["recordings_per_grade"] = per_grade
        raw["baseline_recordings"] = 1
        raw["units"] = dict(raw["units"], count=1)
        raw["operating_points"] = dict(raw["operating_points"], count=3)
        raw["noise"] = dict(raw["noise"], snr_db=[math.inf])
        from simulate.dataset.config import build_config

        try:
            cfg = world_config(build_config(raw, source=f"seed {s}"), world)
            make_plan(cfg)
        except ConfigError:
            continue
        out = work / f"{world}-seed{s}"
        generate(cfg, out, workers=1)
        table, _ = read_dataset(out)
        table["unit_id"] = len(seeds)
        tables.append(table)
        seeds.append(s)
    return pd.concat(tables, ignore_index=True), seeds


def run_world(world: str, table: pd.DataFrame, snr: float, noisy) -> list[dict]:
    """Calibrate each unit on its commissioning recording at operating point 0; read the rest."""
    test, base = split_roles(table)
    chans = tuple(load_config().channels)
    key = int(snr) if math.isfinite(snr) else 999
    rows = []
    for u in sorted(table["unit_id"].unique()):
        b = base[(base["unit_id"] == u) & (base["operating_point"] == 0)].iloc[0]
        t0 = time.perf_counter()
        try:
            twin = calibrate(noisy(b, chans, snr, (int(u), 0, key)), channels=chans)
            refused = None
        except CalibrationError as exc:
            twin, refused = None, str(exc)
        t_cal = time.perf_counter() - t0
        sel = test[(test["unit_id"] == u) & (test["operating_point"] != 0)]
        for i, (_, r) in enumerate(sel.iterrows()):
            row = {
                "world": world,
                "unit": int(u),
                "recording_id": r["recording_id"],
                "f": float(r["wear_factor"]),
                "grade": r["grade"],
                "beyond_limit": bool(r["beyond_limit"]),
                "calibration_s": t_cal,
                "refused": refused,
            }
            if twin is None:
                rows.append(row | {"consistent": False, "est_grade": None, "element": None})
                continue
            rec = noisy(r, chans, snr, (int(u), i + 1, key))
            t0 = time.perf_counter()
            est = twin.identify(rec)
            rows.append(
                row
                | {
                    "est": est.factor,
                    "lo": est.interval[0],
                    "hi": est.interval[1],
                    "est_grade": est.grade,
                    "p_beyond": est.beyond_limit_probability,
                    "chi2": est.chi2_total,
                    "consistent": est.consistent,
                    "element": est.element,
                    "element_p": est.element_probability,
                    "element_factor": est.element_factor,
                    "seconds": time.perf_counter() - t0,
                }
            )
    return rows


def world_metrics(world: str, rows: list[dict], limit: float = 8.0) -> dict:
    """The metrics of the module docstring for one world's rows."""
    d = pd.DataFrame(rows)
    graded = d["est_grade"].notna() & d["consistent"].astype(bool)
    right = (d["est_grade"] == d["grade"]) & graded
    have = d["est"].notna() if "est" in d else pd.Series(False, index=d.index)
    cover = have & (d.get("lo", np.nan) <= d["f"]) & (d["f"] <= d.get("hi", np.nan))
    below = graded & (d["f"] < limit)
    exp = expected(world)
    out = {
        "n": int(len(d)),
        "accuracy": float(right.mean()),
        "accuracy_answered": float(right[graded].mean()) if graded.any() else math.nan,
        "answer_rate": float(graded.mean()),
        "mae_log_f": float(np.abs(np.log(d.loc[below, "est"] / d.loc[below, "f"])).mean())
        if below.any()
        else math.nan,
        "coverage": float(cover.mean()),
        "confidently_wrong": int((graded & ~right & ~cover).sum()),
        "element_accuracy": float(d["element"].isin(exp).mean()) if exp else math.nan,
        "calibration_s": float(d.groupby("unit")["calibration_s"].first().mean()),
        "identification_s": float(d["seconds"].mean()) if "seconds" in d else math.nan,
        "refused_units": int(d.groupby("unit")["refused"].first().notna().sum()),
    }
    return out


def worlds_report(results: list[dict]) -> str:
    """The markdown table, one row per world."""
    head = (
        "| world | grade acc (all / answered) | MAE log f | 90 % coverage | answer rate | "
        "confidently wrong | element acc | s / calibration | s / recording | "
        "classifier plain | baseline |"
    )
    lines = [head, "|" + "---|" * 11]
    for r in results:
        # a saved file writes non-finite numbers as strings ("nan")
        m = {k: float(v) if isinstance(v, str) else v for k, v in r["twin"].items()}
        c = r.get("classifier") or {}

        def cl(v: str, c=c) -> str:
            return f"{c[v]['accuracy']:.2f}" if v in c else "-"

        el = "-" if math.isnan(m["element_accuracy"]) else f"{m['element_accuracy']:.2f}"
        lines.append(
            f"| {r['world']} | {m['accuracy']:.2f} / {m['accuracy_answered']:.2f} | "
            f"{m['mae_log_f']:.3f} | {m['coverage']:.2f} | {m['answer_rate']:.2f} | "
            f"{m['confidently_wrong']} of {m['n']} | {el} | {m['calibration_s']:.1f} | "
            f"{m['identification_s']:.2f} | {cl('plain')} | {cl('baseline')} |"
        )
    return "\n".join(lines) + "\n"
