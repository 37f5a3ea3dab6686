"""Wear models: the limit trajectory as a number, classifiers, regressors, evaluation, saving.

``find_limit`` turns a wear sweep into the limit factor (``models.limit``);
``make_classifier`` / ``make_regressor`` build the feature pipelines and the CNN
(``models.estimators``, ``models.cnn``); ``models.evaluation`` holds leak-free
splits and metrics, ``models.ood`` the out-of-distribution detector,
``models.persist`` the verified model files and ``models.scoring`` the scoring of
a recording. Severity regressors predict ``log(wear_factor)``. ``models.twin`` calibrates
the 13-DOF model to one pump and reads its wear factor by inverting the physics
(``Twin``, ``WearEstimate``, ``load_twin`` here; ``models.twin.calibrate``).
"""

from .cnn import CNNClassifier, CNNRegressor
from .estimators import (
    CLASSIFIER_KINDS,
    DEFAULT_FEATURES,
    REGRESSOR_KINDS,
    VARIANTS,
    make_classifier,
    make_model,
    make_regressor,
)
from .evaluation import (
    TARGETS,
    classification_metrics,
    evaluate_model,
    evaluate_predictions,
    expected_calibration_error,
    grade_order,
    infer_limit_factor,
    is_test_row,
    metrics_by_snr,
    predict_table,
    regression_metrics,
    reliability_curve,
    roc_curve_data,
    severity_interval,
    severity_metrics,
    severity_reading,
    target_values,
)
from .limit import LimitResult, find_limit, phase_loops, sweep_limit
from .linear import GroupedLogisticCV
from .ood import OODDetector, fit_ood, model_features, row_scores
from .persist import ModelBundle, jsonable, load, load_bundle, read_metadata, save
from .scoring import score_recording, score_twin
from .splits import Split, apply_split, group_split, leave_units_out, operating_range_split
from .training import TrainedModel, train_model

_TWIN_NAMES = ("Twin", "WearEstimate", "load_twin")


def __getattr__(name: str):
    """``models.Twin``, ``models.WearEstimate``, ``models.load_twin`` from ``models.twin``
    (imported on first use: it imports ``features``)."""
    if name in _TWIN_NAMES:
        from . import twin

        return getattr(twin, name)
    raise AttributeError(f"module 'models' has no attribute {name!r}")


__all__ = [
    "CLASSIFIER_KINDS",
    "CNNClassifier",
    "CNNRegressor",
    "DEFAULT_FEATURES",
    "GroupedLogisticCV",
    "LimitResult",
    "ModelBundle",
    "OODDetector",
    "REGRESSOR_KINDS",
    "Split",
    "TARGETS",
    "TrainedModel",
    "Twin",
    "VARIANTS",
    "WearEstimate",
    "apply_split",
    "classification_metrics",
    "evaluate_model",
    "evaluate_predictions",
    "expected_calibration_error",
    "find_limit",
    "fit_ood",
    "grade_order",
    "infer_limit_factor",
    "is_test_row",
    "jsonable",
    "group_split",
    "leave_units_out",
    "load",
    "load_bundle",
    "load_twin",
    "make_classifier",
    "make_model",
    "make_regressor",
    "metrics_by_snr",
    "model_features",
    "operating_range_split",
    "phase_loops",
    "predict_table",
    "read_metadata",
    "regression_metrics",
    "reliability_curve",
    "roc_curve_data",
    "row_scores",
    "save",
    "score_recording",
    "score_twin",
    "severity_interval",
    "severity_metrics",
    "severity_reading",
    "sweep_limit",
    "target_values",
    "train_model",
]
