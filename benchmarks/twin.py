"""``python -m benchmarks.twin``: the twin (``models.twin``) on pump units nothing has seen.

    python -m benchmarks.twin [--units 6] [--tolerances 0.02,0.05] [--snr inf,40,30,20,10]
                              [--no-classifier] [--population DIR] [--out FILE.json]
    python -m benchmarks.twin --table FILE.json     # the table of a saved run

Units. For each tolerance, ``--units`` pump units drawn as the generator draws them (every
non-fixed Table 1 field x (1 + tolerance U(-1, 1))), one dataset per unit (seed ``--seed +
i``), each with three operating points (omega, p1, dp uniform in the default ranges), one
as-commissioned recording (wear factor 1, ``role = "baseline"``) per operating point and two
recordings per grade and operating point (wear factor log-uniform in the grade, pressure
course and start angle drawn per recording), 1 s at 20 kHz, noiseless. A unit the generator
refuses (a lightly damped mode within 2 % of a piston order over the speed range: about
half of the units at 5 %) is skipped and the next seed drawn, as the generator would.

Protocol per cell (tolerance, channel set, SNR): the twin is calibrated on the unit's ONE
as-commissioned recording at operating point 0 and identifies the 16 test recordings at
operating points 1 and 2 (all grades); the start angle is unknown and the speed estimated
(``features.estimate_shaft_hz``) in both. Noise is added to every recording as the
generator adds it (white Gaussian, per channel ``clean RMS x 10^(-SNR/20)``), from a seed
per (unit, recording, SNR); channel sets: the seven channels and P1_x/P4_y/P7_z.

Metrics: grade accuracy (the twin's most probable grade against the dataset's grade),
``beyond_limit`` ROC-AUC (the twin's posterior probability of ``f >= limit``), MAE of ``log f``
for ``f`` below the limit (8), coverage of the 90 % interval (all recordings, and those below
the limit), the fraction found consistent, seconds per calibration and per identification
(wall clock, one BLAS thread; the machine is shared, so they are noisy).

Beside the twin, the project's classifier: ``models.train_model(population, "grade", kind,
baseline_match="other_op")`` with ``kind`` = ``--classifier`` (default ``logistic``: the
ordinal logistic regression with its C chosen on held-out units, on
``features.FeatureExtractor``, the best kind without a baseline at 20 dB in
``benchmarks.detectability``; ``pipelines.train``'s default is ``forest``, which
``--classifier forest`` runs; variants ``plain``,
``scale_free`` and ``baseline``), trained on a population dataset (the shipped default
config: 24 units x 3 operating points x 4 grades x 4 recordings plus the baselines, other
seeds than the benchmark's) once for the seven channels and once for P1_x/P4_y/P7_z. On the
same noisy test recordings: grade accuracy and the ROC-AUC of its probability of the
``limit`` grade; ``baseline`` references each test recording to the same one commissioning
recording the twin was calibrated on (at another operating point). The CNN is not trained
here: its training takes tens of minutes on 2 cores.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
import time
import tomllib
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd
from sklearn.metrics import roc_auc_score
from threadpoolctl import threadpool_limits

from models.twin import calibrate
from pipelines.cli import UserError, run
from simulate.dataset import generate, load_config, read_dataset, split_roles
from simulate.dataset.config import ConfigError, build_config
from simulate.dataset.plan import make_plan

PROG = "python -m benchmarks.twin"
CHANNEL_SETS = {"7 ch": None, "P1_x/P4_y/P7_z": ("P1_x", "P4_y", "P7_z")}
#: The wear factor of the limit trajectory for Table 1 (the datasets' beyond_limit) [1].
LIMIT = 8.0


def _unit_config(seed: int, tolerance: float):
    raw = tomllib.loads(load_config().to_toml())
    raw["seed"] = seed
    raw["recordings_per_grade"] = 2
    raw["baseline_recordings"] = 1
    raw["units"]["count"] = 1
    raw["units"]["tolerance"] = tolerance
    raw["operating_points"]["count"] = 3
    raw["noise"]["snr_db"] = [math.inf]
    return build_config(raw, source=f"benchmark unit seed {seed}")


def make_units(tolerance: float, count: int, seed: int, work: Path) -> tuple[pd.DataFrame, list]:
    """The recordings of ``count`` accepted units at ``tolerance`` and their seeds."""
    tables, seeds, s = [], [], seed
    while len(seeds) < count:
        s += 1
        cfg = _unit_config(s, tolerance)
        try:
            make_plan(cfg)
        except ConfigError:
            continue  # the generator refuses this unit (resonance): draw the next
        out = work / f"tol{tolerance:g}-seed{s}"
        generate(cfg, out, workers=1)
        table, _ = read_dataset(out)
        table["unit_id"] = len(seeds)
        tables.append(table)
        seeds.append(s)
    return pd.concat(tables, ignore_index=True), seeds


def noisy(row: pd.Series, channels: Sequence[str], snr: float, key: tuple) -> dict:
    """A recording (mapping) of ``row`` with the generator's noise at ``snr`` [dB]."""
    rng = np.random.default_rng(np.random.SeedSequence(list(key)))
    chans = {}
    for c in channels:
        x = np.asarray(row[c], dtype=np.float64)
        if math.isfinite(snr):
            x = x + rng.standard_normal(x.size) * float(row[f"{c}_clean_rms"]) * 10 ** (-snr / 20)
        chans[c] = x.astype(np.float32)
    return {"channels": chans, "fs": float(row["fs"]), "name": str(row["recording_id"])}


def _auc(y: np.ndarray, p: np.ndarray) -> float:
    return float(roc_auc_score(y, p)) if len(set(y)) > 1 else math.nan


def run_twin(table: pd.DataFrame, tolerance: float, channels, snr: float) -> tuple[dict, list]:
    """Calibrate per unit, identify its test recordings; metrics and per-recording rows."""
    test, base = split_roles(table)
    rows = []
    t_cal = []
    for u in sorted(table["unit_id"].unique()):
        b = base[(base["unit_id"] == u) & (base["operating_point"] == 0)].iloc[0]
        chans = channels or tuple(c for c in load_config().channels)
        t0 = time.perf_counter()
        twin = calibrate(
            noisy(b, chans, snr, (int(u), 0, int(snr) if math.isfinite(snr) else 999)),
            tolerance=tolerance,
            channels=chans,
        )
        t_cal.append(time.perf_counter() - t0)
        for i, (_, r) in enumerate(
            test[(test["unit_id"] == u) & (test["operating_point"] != 0)].iterrows()
        ):
            rec = noisy(r, chans, snr, (int(u), i + 1, int(snr) if math.isfinite(snr) else 999))
            t0 = time.perf_counter()
            est = twin.identify(rec)
            rows.append(
                {
                    "unit": int(u),
                    "recording_id": r["recording_id"],
                    "f": float(r["wear_factor"]),
                    "grade": r["grade"],
                    "beyond_limit": bool(r["beyond_limit"]),
                    "est": est.factor,
                    "lo": est.interval[0],
                    "hi": est.interval[1],
                    "est_grade": est.grade,
                    "p_beyond": est.beyond_limit_probability,
                    "chi2": est.chi2_total,
                    "consistent": est.consistent,
                    "course_ok": est.course == r["course"],
                    "seconds": time.perf_counter() - t0,
                }
            )
    d = pd.DataFrame(rows)
    below = d[d["f"] < LIMIT]
    metrics = {
        "accuracy": float((d["est_grade"] == d["grade"]).mean()),
        "auc": _auc(d["beyond_limit"].to_numpy(), d["p_beyond"].to_numpy()),
        "mae_log_f": float(np.abs(np.log(below["est"] / below["f"])).mean()),
        "coverage": float(((d["lo"] <= d["f"]) & (d["f"] <= d["hi"])).mean()),
        "coverage_below_limit": float(
            ((below["lo"] <= below["f"]) & (below["f"] <= below["hi"])).mean()
        ),
        "consistent": float(d["consistent"].mean()),
        "course": float(d["course_ok"].mean()),
        "calibration_s": float(np.mean(t_cal)),
        "identification_s": float(d["seconds"].mean()),
        "n": len(d),
    }
    return metrics, rows


def population_models(
    population: Path, channel_sets: dict, quiet: bool, kind: str = "logistic"
) -> dict:
    """``models.train_model(table, "grade", kind, baseline_match="other_op")`` per channel set.

    Trained on the population dataset; the ``baseline`` variant references each recording
    to its unit as commissioned at another operating point, as the twin is used.
    """
    from models import train_model

    if not population.exists():
        if not quiet:
            print(
                f"generating the population dataset in {population} (default config)",
                file=sys.stderr,
            )
        generate(load_config(), population, workers=1)
    table, manifest = read_dataset(population)
    out = {}
    for name, chans in channel_sets.items():
        keep = [c for c in manifest["channels"] if chans is None or c in chans]
        drop = [c for c in manifest["channels"] if c not in keep]
        t = table.drop(columns=drop)
        t0 = time.perf_counter()
        out[name] = (train_model(t, "grade", kind, baseline_match="other_op"), keep)
        if not quiet:
            print(
                f"trained the {kind} model ({name}) in {time.perf_counter() - t0:.0f} s",
                file=sys.stderr,
            )
    return out


def run_classifier(trained, channels, table: pd.DataFrame, snr: float) -> dict:
    """Grade accuracy and limit ROC-AUC of each variant on the same noisy test recordings.

    The table holds, per unit, its commissioning recording (``role == "baseline"``,
    operating point 0, the one the twin is calibrated on) and its test recordings at the
    other operating points; the ``baseline`` variant references each test recording to
    that commissioning recording (``baseline_match = "other_op"``; it is listed as the
    baseline of every operating point, the same samples each time).
    """
    test, base = split_roles(table)
    rows = []
    meta = (
        "recording_id",
        "unit_id",
        "operating_point",
        "grade_index",
        "fs",
        "omega",
        "duration",
        "grade",
        "beyond_limit",
    )
    for u in sorted(table["unit_id"].unique()):
        b = base[(base["unit_id"] == u) & (base["operating_point"] == 0)].iloc[0]
        brec = noisy(b, channels, snr, (int(u), 0, int(snr) if math.isfinite(snr) else 999))
        # The one commissioning recording, listed under each operating point so that the
        # "other_op" rule (which takes another point's baseline row) always finds it.
        for op in (0, 1, 2):
            rows.append(
                {k: b[k] for k in meta}
                | {"role": "baseline", "operating_point": op, **brec["channels"]}
            )
        for i, (_, r) in enumerate(
            test[(test["unit_id"] == u) & (test["operating_point"] != 0)].iterrows()
        ):
            rec = noisy(r, channels, snr, (int(u), i + 1, int(snr) if math.isfinite(snr) else 999))
            rows.append({k: r[k] for k in meta} | {"role": "test", **rec["channels"]})
    tab = pd.DataFrame(rows)
    is_test = (tab["role"] == "test").to_numpy()
    out = {}
    for variant, model in trained.models.items():
        inputs = tab if variant == "baseline" else tab[is_test].reset_index(drop=True)
        proba = np.asarray(model.predict_proba(inputs))
        proba = proba[is_test] if variant == "baseline" else proba
        classes = [str(c) for c in model.classes_]
        pred = np.array(classes)[np.argmax(proba, axis=1)]
        truth = tab.loc[is_test, "grade"].to_numpy()
        p_lim = proba[:, classes.index("limit")] if "limit" in classes else np.zeros(len(pred))
        out[variant] = {
            "accuracy": float((pred == truth).mean()),
            "auc": _auc(tab.loc[is_test, "beyond_limit"].to_numpy(), p_lim),
        }
    return out


def report(results: list[dict]) -> str:
    """The markdown table: the twin's metrics and the classifier's (accuracy / limit AUC)."""
    head = (
        "| tolerance | channels | SNR dB | grade acc | beyond_limit AUC | MAE log f (f<8) | "
        "90 % coverage (all / f<8) | consistent | s / calibration | s / identification | "
        "classifier plain | scale_free | baseline (other op) |"
    )
    lines = [head, "|" + "---|" * 13]

    def cl(c: dict, v: str) -> str:
        return f"{c[v]['accuracy']:.2f} / {c[v]['auc']:.2f}" if v in c else "-"

    for r in results:
        m, c = r["twin"], r.get("classifier") or {}
        lines.append(
            f"| ±{r['tolerance']:.0%} | {r['channels']} | {float(r['snr']):g} | "
            f"{m['accuracy']:.3f} | "
            f"{m['auc']:.4f} | {m['mae_log_f']:.3f} | {m['coverage']:.2f} / "
            f"{m['coverage_below_limit']:.2f} | {m['consistent']:.2f} | {m['calibration_s']:.1f} "
            f"| {m['identification_s']:.2f} | {cl(c, 'plain')} | {cl(c, 'scale_free')} | "
            f"{cl(c, 'baseline')} |"
        )
    return "\n".join(lines) + "\n"


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog=PROG,
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--units", type=int, default=6, help="units per tolerance (default 6)")
    p.add_argument("--tolerances", default="0.02,0.05")
    p.add_argument("--snr", default="inf,40,30,20,10", help="SNRs [dB] (inf = noiseless)")
    p.add_argument("--channel-sets", default="7 ch,P1_x/P4_y/P7_z")
    p.add_argument("--seed", type=int, default=50000, help="first unit seed (minus one)")
    p.add_argument("--no-classifier", action="store_true")
    p.add_argument(
        "--classifier",
        default="logistic",
        help="kind of the project's classifier beside the twin (default logistic: the best "
        "without a baseline at 20 dB in benchmarks.detectability)",
    )
    p.add_argument(
        "--population",
        type=Path,
        default=Path("data/benchmark_population"),
        help="population dataset for the classifier (generated when absent)",
    )
    p.add_argument(
        "--worlds",
        metavar="NAMES",
        help="instead of the tolerance sweep, one row per world of simulate.dataset.WORLDS "
        "(comma-separated, or 'default' for the rows of issue 16's table); "
        "--units per world (default 4), at the first --snr",
    )
    p.add_argument(
        "--per-grade",
        type=int,
        default=2,
        help="test recordings per grade and operating point in --worlds (default 2)",
    )
    p.add_argument("--out", type=Path, help="write the results (JSON) here")
    p.add_argument(
        "--table",
        type=Path,
        metavar="JSON",
        help="print the table of results saved with --out, and exit",
    )
    p.add_argument("--quiet", action="store_true")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.table is not None:
        try:
            saved = json.loads(args.table.read_text())
            if saved and isinstance(saved, list) and "world" in saved[0]:
                from benchmarks import _worlds as w_

                sys.stdout.write(w_.worlds_report(saved))
            else:
                sys.stdout.write(report(saved))
        except (OSError, ValueError, KeyError) as exc:
            raise UserError(f"{args.table}: not a results file of {PROG} ({exc})") from None
        return 0
    try:
        tols = [float(v) for v in args.tolerances.split(",")]
        snrs = [float(v) for v in args.snr.split(",")]
    except ValueError as exc:
        raise UserError(f"--tolerances / --snr: {exc}") from None
    sets = {}
    for name in args.channel_sets.split(","):
        if name not in CHANNEL_SETS:
            raise UserError(f"--channel-sets: {name!r} is not one of {', '.join(CHANNEL_SETS)}")
        sets[name] = CHANNEL_SETS[name]
    if args.units < 1:
        raise UserError(f"--units must be >= 1, got {args.units}")
    if args.worlds is not None:
        return _main_worlds(args, snrs[0])
    load0 = os.getloadavg()
    t_all = time.perf_counter()
    trained = (
        None
        if args.no_classifier
        else population_models(args.population, sets, args.quiet, args.classifier)
    )
    results = []
    with tempfile.TemporaryDirectory() as tmp, threadpool_limits(1):
        for tol in tols:
            table, seeds = make_units(tol, args.units, args.seed, Path(tmp))
            for name, chans in sets.items():
                for snr in snrs:
                    m, rows = run_twin(table, tol, chans, snr)
                    res = {
                        "tolerance": tol,
                        "channels": name,
                        "snr": snr,
                        "twin": m,
                        "unit_seeds": seeds,
                        "rows": rows,
                    }
                    if trained is not None:
                        model, keep = trained[name]
                        res["classifier"] = run_classifier(model, keep, table, snr)
                    results.append(res)
                    if not args.quiet:
                        print(report([res]).splitlines()[-1], file=sys.stderr, flush=True)
    text = report(results)
    load1 = os.getloadavg()
    sys.stdout.write(text)
    print(
        f"\n{PROG}: {time.perf_counter() - t_all:.0f} s on {os.cpu_count()} cores, load "
        f"average {load0[0]:.1f} at the start and {load1[0]:.1f} at the end (the machine "
        "is shared: timings are as measured)"
    )
    if args.out is not None:
        from simulate.support import atomic_write_text, jsonable

        atomic_write_text(args.out, json.dumps(jsonable(results), indent=1))
    return 0


def _main_worlds(args, snr: float) -> int:
    """``--worlds``: one row per world (``benchmarks._worlds``)."""
    from benchmarks import _worlds as w_
    from simulate.dataset.worlds import WORLDS

    names = w_.DEFAULT_WORLDS if args.worlds == "default" else tuple(args.worlds.split(","))
    bad = [n for n in names if n not in WORLDS]
    if bad:
        raise UserError(f"--worlds: unknown {', '.join(bad)}; known: {', '.join(WORLDS)}")
    units = args.units if "--units" in sys.argv else 4
    load0 = os.getloadavg()
    t_all = time.perf_counter()
    trained = (
        None
        if args.no_classifier
        else population_models(args.population, {"7 ch": None}, args.quiet, args.classifier)
    )
    results = []
    with tempfile.TemporaryDirectory() as tmp, threadpool_limits(1):
        for name in names:
            table, seeds = w_.world_units(name, units, args.seed, Path(tmp), args.per_grade)
            rows = w_.run_world(name, table, snr, noisy)
            res = {"world": name, "snr": snr, "twin": w_.world_metrics(name, rows)}
            res |= {"unit_seeds": seeds, "rows": rows}
            if trained is not None:
                model, keep = trained["7 ch"]
                res["classifier"] = run_classifier(model, keep, table, snr)
            results.append(res)
            if not args.quiet:
                print(w_.worlds_report([res]).splitlines()[-1], file=sys.stderr, flush=True)
    sys.stdout.write(w_.worlds_report(results))
    load1 = os.getloadavg()
    print(
        f"\n{PROG} --worlds: {time.perf_counter() - t_all:.0f} s on {os.cpu_count()} cores, "
        f"SNR {snr:g} dB, load average {load0[0]:.1f} at the start and {load1[0]:.1f} at the "
        "end (the machine is shared: timings are as measured)"
    )
    if args.out is not None:
        from simulate.support import atomic_write_text, jsonable

        atomic_write_text(args.out, json.dumps(jsonable(results), indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(run(main, prog=PROG))
