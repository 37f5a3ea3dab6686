"""``python -m benchmarks.detectability``: how well each model tells wear on units it never saw.

    python -m benchmarks.detectability [--units 20] [--recordings 5] [--snr inf,40,20,10]
        [--folds 5] [--seed 20261216] [--workers 2] [--out results.json] [--no-minirocket]
        [--minirocket-python PATH] [--no-bound] [--quick]

Design (``benchmarks._design``): the project's generator with ``--units`` pump units at
the default +-2 % tolerance, 3 operating points each, the 4 default grades with
``--recordings`` recordings per cell, one as-commissioned baseline recording per (unit,
operating point), the real pressure course, 1 s at 20 kHz on 7 channels, and one
dataset per SNR (the same recordings, other noise). Each recording is reduced at once
to its features, its synchronous average and (for MiniRocket) its decimated signals.

Evaluation: ``models.leave_units_out`` folds (every unit held out once; ``--folds``), so
every score is on units the model never saw; baseline rows are references only. Each
model is ``models.make_classifier(kind, variant=...)`` fitted as ``models.train_model``
fits it (features -> ``LogAngleTransformer`` -> ``StandardScaler`` -> model, ``C`` of the
logistic regression chosen on held-out training units, ordinal over the grades). Grade
accuracy is over all test rows; the limit detector's ROC-AUC scores ``beyond_limit``
(wear factor >= the limit factor, the ``limit`` grade) by the grade model's probability
of ``limit``. Times: fit + predict per fold [s] including our feature extraction of the
fold's recordings (measured in the workers, single-threaded).

The plain and scale-free feature models project out the feature directions that the
physics model says pump-to-pump spread and the operating point move
(``models.physics_projection.PhysicsProjection``); a row without it is given for comparison.

Also: the feature groups at noiseless and 20 dB (what the paper's trajectory
descriptors contribute; the former 1068-column default), a learning curve (4, 8, 16
training units), aeon's MiniRocket on the full 20 kHz signals (``--minirocket-decimate``;
bench venv, ``benchmarks._minirocket``), and the bound of what the recordings hold in
principle (``benchmarks._bound``). About 40 minutes on 2 cores; ``--quick`` is a
smoke run of a few minutes.
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import sys
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from sklearn.metrics import roc_auc_score
from threadpoolctl import threadpool_limits

from benchmarks._design import LEGACY, REV_SAMPLES, Design, design_config, simulate_design

PROG = "python -m benchmarks.detectability"
GRADES = ("healthy", "mild", "moderate", "limit")
#: The targets of issue 9.
TARGETS = {
    "no_baseline": {"inf": 0.88, "20": 0.85},
    "same_op": {"inf": 0.93, "20": 0.90},
    "auc": 0.99,
    "time_fraction": 0.1,
}


@dataclass(frozen=True)
class Row:
    """One model of the table: ``make_classifier(kind, variant)`` on some features."""

    name: str
    kind: str
    variant: str
    match: str | None = None  # baseline variant: "same_op" or "other_op"
    groups: tuple[str, ...] | None = ("order",)  # None: every group
    legacy: bool = False  # the former default orders (benchmarks._design.LEGACY)
    physics: bool | None = None  # PhysicsProjection (None: the default of make_classifier)

    @property
    def reference(self) -> str:
        return self.match or "none"


def _main_rows(kinds: Sequence[str]) -> list[Row]:
    rows = []
    for kind in kinds:
        if kind == "cnn":
            rows += [
                Row("cnn plain", "cnn", "plain", groups=None),
                Row("cnn scale_free", "cnn", "scale_free", groups=None),
            ]
            continue
        rows += [
            Row(f"{kind} plain", kind, "plain"),
            Row(f"{kind} plain, no physics projection", kind, "plain", physics=False),
            Row(f"{kind} scale_free", kind, "scale_free"),
            Row(f"{kind} baseline (same op)", kind, "baseline", "same_op"),
            Row(f"{kind} baseline (other op)", kind, "baseline", "other_op"),
        ]
    return rows


GROUP_ROWS = (
    Row(
        "trajectory (x-v loop descriptors, the paper's measure)",
        "logistic",
        "plain",
        groups=("trajectory",),
        physics=False,
    ),
    Row(
        "trajectory + trajectory_va",
        "logistic",
        "plain",
        groups=("trajectory", "trajectory_va"),
        physics=False,
    ),
    Row("order (default)", "logistic", "plain", groups=("order",), physics=False),
    Row("order + trajectory", "logistic", "plain", groups=("order", "trajectory"), physics=False),
    Row("every group", "logistic", "plain", groups=None, physics=False),
    Row(
        "every group, former orders (the 1068 columns)",
        "logistic",
        "plain",
        groups=None,
        legacy=True,
        physics=False,
    ),
    Row(
        "every group, former orders, forest",
        "forest",
        "plain",
        groups=None,
        legacy=True,
        physics=False,
    ),
    Row(
        "order + trajectory, physics projection",
        "logistic",
        "plain",
        groups=("order", "trajectory"),
    ),
)


def _context(design: Design, channels: Sequence[str]) -> pd.DataFrame:
    """The design's rows with placeholder channel cells (the feature stages read the names)."""
    cells = [np.zeros(1)] * len(design.meta)
    return design.meta.assign(**{c: cells for c in channels})


def _fold_rows(meta: pd.DataFrame, folds, train_units: int | None, seed: int):
    test = (meta["role"] == "test").to_numpy()
    unit = meta["unit_id"].to_numpy()
    for f, fold in enumerate(folds):
        held = set(fold.held_out["unit_id"])
        units = np.array(sorted(set(unit[test]) - held))
        if train_units is not None:
            units = np.random.default_rng(seed + f).permutation(units)[:train_units]
        tr = np.flatnonzero(test & np.isin(unit, units))
        te = np.flatnonzero(test & np.isin(unit, list(held)))
        yield tr, te


def cross_validate(
    row: Row,
    design: Design,
    folds,
    channels: Sequence[str],
    *,
    seed: int,
    threads: int,
    epochs: int,
    train_units: int | None = None,
) -> dict:
    """Out-of-unit predictions of every test row, and the time per fold."""
    import inspect

    from models import make_classifier
    from models.feature_stage import fit_feature_stage, shared_stage

    meta = design.meta
    y = meta["grade"].astype(str).to_numpy()
    pred = np.full(len(meta), "", dtype=object)
    p_limit = np.full(len(meta), np.nan)
    seconds = []
    per_rec = design.extract_seconds / len(meta)
    context = _context(design, channels)
    fp = {"groups": row.groups, "max_order": design.max_order} | (LEGACY if row.legacy else {})
    shared = (design.legacy if row.legacy else design.absolute, meta)
    with threadpool_limits(threads):
        for tr, te in _fold_rows(meta, folds, train_units, seed):
            t0 = time.perf_counter()
            if row.kind == "cnn":
                from models.cnn import CNNClassifier

                est = CNNClassifier(
                    revolutions=1,
                    samples_per_rev=REV_SAMPLES,
                    normalization="window" if row.variant == "scale_free" else "channel",
                    max_epochs=epochs,
                    validation_fraction=0.0,
                    random_state=seed,
                    num_threads=threads,
                )
                est.fit(design.revolutions[tr], y[tr])
                proba = est.predict_proba(design.revolutions[te])
                classes = list(est.classes_)
                extra = 0.0  # its synchronous averages cost about our feature stage (below)
            else:
                kw = {"order": GRADES} if row.kind == "logistic" else {}
                if row.kind == "forest":
                    kw["n_jobs"] = threads
                est = make_classifier(
                    row.kind,
                    variant=row.variant,
                    random_state=seed,
                    feature_params=fp,
                    physics=row.physics,
                    **kw,
                )
                if row.match:
                    est[0].set_params(baseline_match=row.match)
                Z, Z_test = fit_feature_stage(est, shared_stage(est), shared, context, tr, te)
                final = est[-1]
                if "groups" in inspect.signature(final.fit).parameters:
                    final.fit(Z, y[tr], groups=meta["unit_id"].to_numpy()[tr])
                else:
                    final.fit(Z, y[tr])
                proba = final.predict_proba(Z_test)
                classes = list(final.classes_)
                extra = 0.0
            pred[te] = np.asarray(classes, dtype=object)[np.argmax(proba, axis=1)]
            p_limit[te] = proba[:, classes.index("limit")] if "limit" in classes else 0.0
            seconds.append(time.perf_counter() - t0 + extra + per_rec * (tr.size + te.size))
    done = pred != ""
    truth = meta["beyond_limit"].to_numpy(bool)
    return {
        "accuracy": float(np.mean(pred[done] == y[done])),
        "auc": float(roc_auc_score(truth[done], p_limit[done])),
        "correct": pred[done] == y[done],
        "n": int(done.sum()),
        "seconds_per_fold": float(np.mean(seconds)),
    }


def minirocket(
    design: Design, folds, *, python: str, seed: int, threads: int, max_folds: int = 0
) -> dict:
    from benchmarks._minirocket import run_minirocket

    meta = design.meta
    y = meta["grade"].astype(str).to_numpy()
    pred = np.full(len(meta), "", dtype=object)
    seconds, info = [], {}
    for f, (tr, te) in enumerate(_fold_rows(meta, folds, None, seed)):
        if max_folds and f >= max_folds:
            break  # its accuracy is then that of the folds run (``n`` says how many rows)
        info = run_minirocket(
            design.raw[tr], y[tr], design.raw[te], python=python, seed=seed, threads=threads
        )
        pred[te] = info["y_pred"]
        seconds.append(info["fit_s"] + info["predict_s"])
    done = pred != ""
    return {
        "accuracy": float(np.mean(pred[done] == y[done])),
        "correct": pred[done] == y[done],
        "n": int(done.sum()),
        "seconds_per_fold": float(np.mean(seconds)),
        "fs": design.raw_fs,
        "samples": int(design.raw.shape[-1]),
        "aeon": info.get("aeon"),
        "warmup_s": info.get("warmup_s"),
    }


def _label(snr: float) -> str:
    return "inf" if math.isinf(snr) else f"{snr:g}"


def run(args) -> dict:
    from models import leave_units_out

    say = (lambda *_: None) if args.quiet else (lambda m: print(m, flush=True))
    snrs = [float(s) for s in args.snr.split(",")]
    kinds = [k.strip() for k in args.kinds.split(",") if k.strip()]
    rows = _main_rows(kinds)
    out: dict = {
        "args": vars(args),
        "models": {},
        "groups": {},
        "curve": {},
        "bound": {},
        "minirocket": {},
    }
    py = None
    if args.minirocket:
        from benchmarks._minirocket import find_aeon_python

        py = find_aeon_python(args.minirocket_python)  # fails at once, before any work
    for snr in snrs:
        lab = _label(snr)
        say(f"SNR {lab} dB: simulating {args.units} units")
        cfg = design_config(snr, units=args.units, recordings=args.recordings, seed=args.seed)
        key_snr = lab in ("inf", "20")
        mr = args.minirocket and lab in args.minirocket_snr.split(",")
        design = simulate_design(
            cfg,
            workers=args.workers,
            legacy=key_snr and args.groups,
            decimate=args.minirocket_decimate if mr else 0,
            say=say,
        )
        channels = list(cfg.channels)
        tests = design.meta[design.meta["role"] == "test"].reset_index(drop=True)
        folds = leave_units_out(tests, n_splits=args.folds, seed=args.seed)
        out["models"][lab] = {}
        cv = functools.partial(  # one row on this SNR's design and folds
            cross_validate,
            design=design,
            folds=folds,
            channels=channels,
            seed=args.seed,
            threads=args.threads,
            epochs=args.epochs,
        )
        for row in rows:
            r = cv(row)
            out["models"][lab][row.name] = {k: v for k, v in r.items() if k != "correct"} | {
                "row": asdict(row)
            }
            out["models"][lab][row.name]["_correct"] = r["correct"]
            say(
                f"  {row.name:<32} accuracy {r['accuracy']:.3f}  limit ROC-AUC "
                f"{r['auc']:.4f}  {r['seconds_per_fold']:.1f} s per fold"
            )
        if key_snr and args.groups:
            out["groups"][lab] = {}
            for row in GROUP_ROWS:
                r = cv(row)
                out["groups"][lab][row.name] = {k: v for k, v in r.items() if k != "correct"}
                say(f"  [groups] {row.name:<48} accuracy {r['accuracy']:.3f}")
        if key_snr and args.curve:
            out["curve"][lab] = {}
            for name in ("logistic plain", "logistic baseline (same op)"):
                row = next((r for r in rows if r.name == name), None)
                if row is None:
                    continue
                for n in [int(v) for v in args.curve.split(",")]:
                    r = cv(row, train_units=n)
                    out["curve"][lab].setdefault(name, {})[n] = r["accuracy"]
                    say(f"  [curve] {name} with {n} training units: {r['accuracy']:.3f}")
        if mr:
            r = minirocket(
                design,
                folds,
                python=py,
                seed=args.seed,
                threads=args.threads,
                max_folds=args.minirocket_folds,
            )
            out["minirocket"][lab] = {k: v for k, v in r.items() if k != "correct"}
            out["minirocket"][lab]["_correct"] = r["correct"]
            say(
                f"  MiniRocket ({r['fs']:g} Hz) accuracy {r['accuracy']:.3f}  "
                f"{r['seconds_per_fold']:.1f} s per fold"
            )
        if args.bound:
            from benchmarks._bound import accuracy_bound

            out["bound"][lab] = {
                b or "none": accuracy_bound(snr, b) for b in (None, "same_op", "other_op")
            }
            say(f"  bound (in principle): {out['bound'][lab]}")
    return out


def _best(models: dict, reference: set[str]) -> tuple[str, dict] | None:
    cand = [
        (n, r)
        for n, r in models.items()
        if r["row"]["match"] in reference or (r["row"]["match"] is None and "none" in reference)
    ]
    if not cand:
        return None
    return max(cand, key=lambda nr: (nr[1]["accuracy"], -nr[1]["seconds_per_fold"]))


def report(out: dict) -> str:
    from benchmarks._minirocket import mcnemar

    snrs = list(out["models"])
    lines = [
        f"# {PROG}",
        "",
        f"units {out['args']['units']}, recordings per cell "
        f"{out['args']['recordings']}, folds {out['args']['folds']}, seed "
        f"{out['args']['seed']}",
        "",
        "Grade accuracy / limit-detector ROC-AUC on units the models never saw:",
        "",
        "| model | " + " | ".join(f"{s} dB" for s in snrs) + " | s per fold (20 dB) |",
        "|---" * (len(snrs) + 2) + "|",
    ]
    names = list(next(iter(out["models"].values())))
    for name in names:
        cells = [
            f"{out['models'][s][name]['accuracy']:.3f} / {out['models'][s][name]['auc']:.3f}"
            for s in snrs
        ]
        t = out["models"].get("20", out["models"][snrs[0]])[name]["seconds_per_fold"]
        lines.append(f"| {name} | " + " | ".join(cells) + f" | {t:.1f} |")
    for s, mr in out["minirocket"].items():
        lines.append(
            f"| MiniRocket ({mr['fs']:g} Hz, {s} dB only) | "
            + " | ".join(f"{mr['accuracy']:.3f}" if x == s else "" for x in snrs)
            + f" | {mr['seconds_per_fold']:.1f} |"
        )
    if out["bound"]:
        for b in ("none", "same_op", "other_op"):
            lines.append(
                f"| *in principle (bound), baseline {b}* | "
                + " | ".join(f"{out['bound'][s][b]:.3f}" for s in snrs)
                + " | |"
            )
    lines += ["", "Verdicts:"]
    for s in ("inf", "20"):
        if s not in out["models"]:
            continue
        m = out["models"][s]
        for label, ref, key in (
            ("without a baseline", {"none"}, "no_baseline"),
            ("with a baseline at the same operating point", {"same_op"}, "same_op"),
        ):
            best = _best(m, ref)
            if best is None:
                continue
            goal = TARGETS[key][s]
            ok = "met" if best[1]["accuracy"] >= goal else "NOT met"
            lines.append(
                f"- {s} dB, best {label}: {best[0]} {best[1]['accuracy']:.3f} (target {goal}: {ok})"
            )
        other = _best(m, {"other_op"})
        if other:
            lines.append(
                f"- {s} dB, best with a baseline at another operating point: "
                f"{other[0]} {other[1]['accuracy']:.3f} (reported)"
            )
        auc = max(r["auc"] for r in m.values())
        lines.append(
            f"- {s} dB, best limit ROC-AUC {auc:.4f} (target {TARGETS['auc']}: "
            f"{'met' if auc >= TARGETS['auc'] else 'NOT met'})"
        )
    for s, mr in out["minirocket"].items():
        best = _best(out["models"][s], {"none", "same_op", "other_op"})
        frac = best[1]["seconds_per_fold"] / mr["seconds_per_fold"]
        test = mcnemar(best[1]["_correct"], mr["_correct"])
        lines.append(
            f"- {s} dB: best model {best[0]} fit + predict {frac:.3f} of MiniRocket's "
            f"(target <= {TARGETS['time_fraction']}: "
            f"{'met' if frac <= TARGETS['time_fraction'] else 'NOT met'}); accuracy "
            f"{best[1]['accuracy']:.3f} vs {mr['accuracy']:.3f}, McNemar p = "
            f"{test['p']:.2g}"
        )
    if out["groups"]:
        lines += [
            "",
            "Feature groups (logistic plain unless said):",
            "",
            "| features | " + " | ".join(f"{s} dB" for s in out["groups"]) + " |",
            "|---" * (len(out["groups"]) + 1) + "|",
        ]
        for name in next(iter(out["groups"].values())):
            lines.append(
                f"| {name} | "
                + " | ".join(f"{out['groups'][s][name]['accuracy']:.3f}" for s in out["groups"])
                + " |"
            )
    if out["curve"]:
        lines += ["", "Learning curve (accuracy against training units):", ""]
        for s, by_model in out["curve"].items():
            for name, pts in by_model.items():
                lines.append(
                    f"- {s} dB, {name}: " + ", ".join(f"{n} units {a:.3f}" for n, a in pts.items())
                )
    return "\n".join(lines) + "\n"


def _jsonable(obj):
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items() if not str(k).startswith("_")}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, Path):
        return str(obj)
    if isinstance(obj, float) and not math.isfinite(obj):
        return str(obj)
    return obj


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog=PROG, description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--units", type=int, default=20)
    p.add_argument("--recordings", type=int, default=5, help="recordings per cell")
    p.add_argument("--snr", default="inf,40,20,10", help="comma list [dB]; inf = noiseless")
    p.add_argument("--folds", type=int, default=5)
    p.add_argument("--seed", type=int, default=20261216)
    p.add_argument("--kinds", default="logistic,forest,gbm,cnn")
    p.add_argument("--epochs", type=int, default=60, help="CNN epochs")
    p.add_argument("--workers", type=int, default=2, help="simulation processes")
    p.add_argument("--threads", type=int, default=1, help="threads of every model")
    p.add_argument("--curve", default="4,8,16", help="training units of the learning curve")
    p.add_argument("--no-groups", dest="groups", action="store_false")
    p.add_argument("--no-bound", dest="bound", action="store_false")
    p.add_argument("--no-minirocket", dest="minirocket", action="store_false")
    p.add_argument("--minirocket-python", default=None)
    p.add_argument("--minirocket-snr", default="20", help="SNRs [dB] MiniRocket runs at")
    p.add_argument(
        "--minirocket-decimate",
        type=int,
        default=1,
        metavar="Q",
        help="hand MiniRocket the signals decimated by Q (default 1: the full 20 kHz, "
        "as benchmarks.classifiers did)",
    )
    p.add_argument(
        "--minirocket-folds",
        type=int,
        default=0,
        metavar="N",
        help="run MiniRocket on the first N folds only (0: all; at the full 20 kHz one fold "
        "takes about 5 minutes on one core)",
    )
    p.add_argument(
        "--quick",
        action="store_true",
        help="a smoke run: 6 units, 1 recording "
        "per cell, noiseless, 3 folds, logistic only, no extras",
    )
    p.add_argument("--out", type=Path, help="write the results as JSON")
    p.add_argument("--quiet", action="store_true")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.quick:
        args.units, args.recordings, args.snr, args.folds = 6, 1, "inf", 3
        args.kinds, args.curve, args.groups, args.bound, args.minirocket = (
            "logistic",
            "",
            False,
            False,
            False,
        )
    from benchmarks._env import EnvironmentMissingError

    try:
        out = run(args)
    except EnvironmentMissingError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    text = report(out)
    print(text)
    if args.out is not None:
        args.out.write_text(json.dumps(_jsonable(out), indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
