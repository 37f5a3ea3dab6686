"""python -m pipelines.train: fit a wear model on a generated dataset, validate it, save it."""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence
from pathlib import Path

from models.kinds import CLASSIFIER_KINDS, TARGETS, VARIANTS

from ._report import format_metrics
from .cli import UserError, check_output, dataset_inputs, parser, run

EPILOG = """\
examples:
  python -m pipelines.train --data data/default --target grade --out grade.zip
  python -m pipelines.train --data data/default --target beyond_limit --out limit.zip
  python -m pipelines.train --data data/default --target severity --out sev.zip
  python -m pipelines.train --data data/default --model logistic --target grade --out g2.zip
  python -m pipelines.train --data data/default --model cnn --target grade --out cnn.zip

Targets: grade (multi-class wear grade), beyond_limit (the limit-trajectory
detector), severity (regression of log wear factor up to the limit factor; a
prediction at the limit reads ">= limit"). Models: forest (default: the best of
benchmarks.detectability over the variants, see docs/models.md), logistic (as good
without a baseline, the fastest), gbm, cnn (severity: forest, gbm, cnn). The split
never mixes recordings of one pump unit across training and validation (--split
units, the default), or trains on one speed range and validates on another (--split
operating-range). One estimator is fitted per feature variant
(plain, scale_free, baseline; the CNN: plain, scale_free) with an
out-of-distribution detector each, so that scoring can use whichever variant a real
recording allows. The baseline variant references each recording to one of its
pump as commissioned (the dataset's role = "baseline" rows; --baseline-match: at
the same operating point or another one); baseline rows are never training or
validation rows. The model file (one zip, no pickle) records the training config,
the dataset identity, the split, the rows of each role and the validation metrics.

Learning across pump units needs enough units: below 12 training units a warning
is printed (the default dataset has 24).
"""

#: Fewer training units than this give a warning (accuracy on unseen units keeps rising
#: up to 30+ units: docs/models.md, the learning curve).
MIN_TRAINING_UNITS = 12


def build_parser():
    p = parser(
        "python -m pipelines.train",
        "Train a wear classifier or severity regressor on a "
        "pumpwear dataset and save it (models.save).",
        EPILOG,
    )
    p.add_argument("--data", type=Path, required=True, help="dataset directory")
    p.add_argument(
        "--model",
        choices=CLASSIFIER_KINDS,
        default="forest",
        help="estimator kind (default forest)",
    )
    p.add_argument("--target", choices=TARGETS, default="grade", help="what to predict")
    p.add_argument("--out", type=Path, required=True, help="model file to write (.zip)")
    p.add_argument("--seed", type=int, default=0, help="seed of the split and estimators")
    p.add_argument(
        "--variants",
        default=None,
        help=f"comma list of feature variants (default: all of {','.join(VARIANTS)})",
    )
    p.add_argument(
        "--split",
        choices=("units", "operating-range"),
        default="units",
        help="hold out whole units (default) or the top speed range",
    )
    p.add_argument(
        "--test-size",
        type=float,
        default=0.25,
        metavar="F",
        help="fraction of units (or of the speed range) held out (default 0.25)",
    )
    p.add_argument(
        "--baseline-match",
        choices=("same_op", "other_op"),
        default="same_op",
        help="baseline variant: reference each recording to its unit as "
        "commissioned at the same operating point (default) or at another",
    )
    p.add_argument(
        "--max-order",
        type=int,
        default=None,
        metavar="K",
        help="feature models: highest shaft order used (default: the dataset's "
        "'harmonics'; scoring then needs fs > 2 K x shaft frequency)",
    )
    p.add_argument(
        "--max-epochs",
        type=int,
        default=None,
        metavar="N",
        help="CNN only: upper bound on training epochs",
    )
    p.add_argument("--quiet", action="store_true", help="print nothing but errors")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    # After parsing: --help stays fast.
    from models.training import default_max_order, held_out_speed_range, train_model

    from ._data import load_dataset

    if args.target == "severity" and args.model == "logistic":
        raise UserError("--model logistic is a classifier; use forest, gbm or cnn for severity")
    if not 0.0 < args.test_size < 1.0:
        raise UserError(f"--test-size must lie in (0, 1), got {args.test_size}")
    check_output(args.out, dataset_inputs(args.data))  # before the work
    variants = None
    if args.variants:
        variants = [v.strip() for v in args.variants.split(",") if v.strip()]
        bad = [v for v in variants if v not in VARIANTS]
        if bad:
            raise UserError(
                f"--variants: unknown variant(s) {', '.join(bad)}; "
                f"choose from {', '.join(VARIANTS)}"
            )
    table, manifest = load_dataset(args.data)
    split = None
    if args.split == "operating-range":
        split = held_out_speed_range(table, args.test_size)
    kw = {}
    feature_params = None
    if args.model != "cnn":
        max_order = args.max_order
        if max_order is None:
            max_order = default_max_order(manifest)
        if max_order < 1:
            raise UserError(f"--max-order must be >= 1, got {max_order}")
        feature_params = {"max_order": max_order}
    elif args.max_order is not None:
        raise UserError("--max-order applies to the feature models, not to --model cnn")
    if args.max_epochs is not None:
        if args.model != "cnn":
            raise UserError("--max-epochs applies to --model cnn only")
        kw["max_epochs"] = args.max_epochs
    t0 = time.perf_counter()
    trained = train_model(
        table,
        args.target,
        args.model,
        variants=variants,
        split=split,
        test_size=args.test_size,
        seed=args.seed,
        feature_params=feature_params,
        limit_factor=manifest.get("limit_factor"),
        baseline_match=args.baseline_match,
        **kw,
    )
    elapsed = time.perf_counter() - t0
    meta = _metadata(args, manifest, variants, feature_params, elapsed)
    trained.save(args.out, meta)
    n_units = trained.metadata.get("n_train_units")
    if n_units is not None and n_units < MIN_TRAINING_UNITS:
        print(
            f"pipelines.train: warning: {n_units} training units; a model learns to tell wear "
            f"from unit-to-unit spread only with more (>= {MIN_TRAINING_UNITS}; the default "
            "dataset has 24): expect lower accuracy on unseen pumps",
            file=sys.stderr,
        )
    if not args.quiet:
        _print_summary(args, trained, n_units, elapsed)
    return 0


def _metadata(args, manifest: dict, variants, feature_params, elapsed: float) -> dict:
    """What the model file records of this training: the command's arguments, the dataset."""
    return {
        "training": {
            "command": "pipelines.train",
            "args": {
                "data": str(args.data),
                "model": args.model,
                "target": args.target,
                "seed": args.seed,
                "variants": variants,
                "split": args.split,
                "baseline_match": args.baseline_match,
                "test_size": args.test_size,
                "max_epochs": args.max_epochs,
                "feature_params": feature_params,
            },
            "seconds": elapsed,
        },
        "dataset": {
            "path": str(args.data),
            "identity": manifest["identity"],
            "rows": manifest["rows"],
            "schema_version": manifest["schema_version"],
            "limit_factor": manifest.get("limit_factor"),
            "grades": manifest.get("grades"),
        },
    }


def _print_summary(args, trained, n_units, elapsed: float) -> None:
    """The lines printed after a training: split, baseline references, validation."""
    sp = trained.split
    roles = trained.metadata["roles"]
    ref = trained.metadata.get("baseline_reference")
    print(
        f"trained {args.model} for {args.target} on {len(sp.train)} recordings of "
        f"{n_units} pump units in {elapsed:.1f} s; validated on {len(sp.test)} held out "
        f"({sp.description})"
    )
    if "baseline" in trained.models:
        how = (
            "its unit as commissioned "
            + (
                "at the same operating point"
                if args.baseline_match == "same_op"
                else "at another operating point"
            )
            if ref == "as_commissioned"
            else "one other healthy recording of its unit (the dataset has no baseline rows)"
        )
        print(
            f"  baseline variant: each recording referenced to {how}; baseline rows "
            f"used as references: {roles['train_baseline_rows']} training, "
            f"{roles['held_out_baseline_rows']} held out"
        )
    for variant, report in trained.validation.items():
        print(f"  [{variant}] {format_metrics(args.target, report)}")
    print(f"wrote {args.out}")


def console() -> int:
    """The console script ``pumpwear-train`` ([project.scripts]): main through run."""
    return run(main, prog="pipelines.train")


if __name__ == "__main__":
    sys.exit(console())
