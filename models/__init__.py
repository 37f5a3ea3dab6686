"""Wear models: the limit trajectory as a number, classifiers, regressors, evaluation, saving.

``find_limit`` turns a wear sweep into the limit factor (``models.limit``);
``make_classifier`` / ``make_regressor`` build the feature pipelines and the CNN
(``models.estimators``, ``models.cnn``); ``models.splits`` holds leak-free splits,
``models.evaluation`` the test rows and every metric of a model (``models.metrics``),
``models.ood`` the out-of-distribution detector,
``models.persist`` the verified model files and ``models.scoring`` the scoring of
a recording. ``models.change`` tells, without any pump model, whether a machine has
changed since its commissioning recordings (``ChangeDetector``); ``models.monitor``
follows one pump over its life. Severity regressors predict ``log(wear_factor)``.
``models.twin`` calibrates
the 13-DOF model to one pump and reads its wear factor by inverting the physics
(``Twin``, ``WearEstimate``, ``load_twin`` here; ``models.twin.calibrate``).

Every name is imported from its module on first use: ``import models`` loads neither
scikit-learn nor torch.
"""

from __future__ import annotations

from simulate.support import lazy_names

#: Where each public name lives: imported on first use (PEP 562), so that ``import models``
#: is cheap (no scikit-learn, no torch) and a command line pays only for what it runs.
_HOMES: dict[str, str] = {
    "CNNClassifier": "cnn",
    "CNNRegressor": "cnn",
    "ChangeDetector": "change",
    "ChangedFeature": "change",
    "ChangeResult": "change",
    "CLASSIFIER_KINDS": "kinds",
    "DEFAULT_FEATURES": "estimators",
    "REGRESSOR_KINDS": "kinds",
    "VARIANTS": "kinds",
    "make_classifier": "estimators",
    "make_model": "estimators",
    "make_regressor": "estimators",
    "TARGETS": "kinds",
    "classification_metrics": "evaluation",
    "Evaluation": "evaluation",
    "evaluate_model": "evaluation",
    "evaluate_predictions": "evaluation",
    "expected_calibration_error": "evaluation",
    "grade_order": "evaluation",
    "infer_limit_factor": "evaluation",
    "is_test_row": "evaluation",
    "metrics_by_snr": "evaluation",
    "predict_table": "evaluation",
    "regression_metrics": "evaluation",
    "reliability_curve": "evaluation",
    "roc_curve_data": "evaluation",
    "severity_interval": "evaluation",
    "severity_metrics": "evaluation",
    "severity_reading": "evaluation",
    "target_values": "evaluation",
    "evaluation_rows": "evaluation",
    "ood_rate": "evaluation",
    "with_references": "evaluation",
    "LimitResult": "limit",
    "find_limit": "limit",
    "phase_loops": "limit",
    "sweep_limit": "limit",
    "GroupedLogisticCV": "linear",
    "OODDetector": "ood",
    "fit_ood": "ood",
    "model_features": "ood",
    "row_scores": "ood",
    "ModelBundle": "persist",
    "jsonable": "persist",
    "load": "persist",
    "load_bundle": "persist",
    "read_metadata": "persist",
    "save": "persist",
    "ScoreResult": "scoring",
    "score_recording": "scoring",
    "score_twin": "scoring",
    "Split": "splits",
    "apply_split": "splits",
    "group_split": "splits",
    "leave_units_out": "splits",
    "operating_range_split": "splits",
    "TrainedModel": "training",
    "train_model": "training",
    "Twin": "twin",
    "WearEstimate": "twin",
    "load_twin": "twin",
}


__getattr__, __dir__ = lazy_names(__name__, _HOMES)


__all__ = [
    "CLASSIFIER_KINDS",
    "ChangeDetector",
    "ChangeResult",
    "ChangedFeature",
    "CNNClassifier",
    "CNNRegressor",
    "DEFAULT_FEATURES",
    "Evaluation",
    "GroupedLogisticCV",
    "LimitResult",
    "ModelBundle",
    "OODDetector",
    "REGRESSOR_KINDS",
    "ScoreResult",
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
    "evaluation_rows",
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
    "ood_rate",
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
    "with_references",
]
