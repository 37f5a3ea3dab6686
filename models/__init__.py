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

from typing import TYPE_CHECKING

from simulate.support import lazy_package

# The public names: each imported from its module on first use (PEP 562), so that importing
# the package is cheap; type checkers and IDEs read this block as plain imports.
if TYPE_CHECKING:
    from .change import (
        ChangeDetector as ChangeDetector,
        ChangedFeature as ChangedFeature,
        ChangeResult as ChangeResult,
    )
    from .cnn import CNNClassifier as CNNClassifier, CNNRegressor as CNNRegressor
    from .estimators import (
        DEFAULT_FEATURES as DEFAULT_FEATURES,
        make_classifier as make_classifier,
        make_model as make_model,
        make_regressor as make_regressor,
    )
    from .evaluation import (
        Evaluation as Evaluation,
        classification_metrics as classification_metrics,
        evaluate_model as evaluate_model,
        evaluate_predictions as evaluate_predictions,
        evaluation_rows as evaluation_rows,
        expected_calibration_error as expected_calibration_error,
        grade_order as grade_order,
        infer_limit_factor as infer_limit_factor,
        is_test_row as is_test_row,
        metrics_by_snr as metrics_by_snr,
        ood_rate as ood_rate,
        predict_table as predict_table,
        regression_metrics as regression_metrics,
        reliability_curve as reliability_curve,
        roc_curve_data as roc_curve_data,
        severity_interval as severity_interval,
        severity_metrics as severity_metrics,
        severity_reading as severity_reading,
        target_values as target_values,
        with_references as with_references,
    )
    from .fleet import monitor_fleet as monitor_fleet
    from .forecast import Forecast as Forecast, forecast_limit as forecast_limit
    from .kinds import (
        CLASSIFIER_KINDS as CLASSIFIER_KINDS,
        REGRESSOR_KINDS as REGRESSOR_KINDS,
        TARGETS as TARGETS,
        VARIANTS as VARIANTS,
    )
    from .limit import (
        LimitResult as LimitResult,
        find_limit as find_limit,
        phase_loops as phase_loops,
        sweep_limit as sweep_limit,
    )
    from .linear import GroupedLogisticCV as GroupedLogisticCV
    from .monitor import MonitorResult as MonitorResult
    from .ood import (
        OODDetector as OODDetector,
        fit_ood as fit_ood,
        model_features as model_features,
        row_scores as row_scores,
    )
    from .persist import (
        ModelBundle as ModelBundle,
        jsonable as jsonable,
        load as load,
        load_bundle as load_bundle,
        read_metadata as read_metadata,
        save as save,
    )
    from .scoring import (
        ScoreResult as ScoreResult,
        score_recording as score_recording,
        score_twin as score_twin,
    )
    from .splits import (
        Split as Split,
        apply_split as apply_split,
        group_split as group_split,
        leave_units_out as leave_units_out,
        operating_range_split as operating_range_split,
    )
    from .training import TrainedModel as TrainedModel, train_model as train_model
    from .twin import Twin as Twin, WearEstimate as WearEstimate, load_twin as load_twin

__getattr__, __dir__, __all__ = lazy_package(__name__, __file__)
