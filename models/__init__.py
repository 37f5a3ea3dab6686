"""Wear models: classifiers and regressors of the wear, their evaluation on held-out pump
units, scoring of recordings, the twin of one pump, change since commissioning, a pump's
life, safe saving.

The names here are what a user learns (``make_classifier`` / ``make_regressor``,
``train_model``, ``evaluate_model``, ``score_recording``, ``save`` / ``load_bundle``,
``Twin``, ``ChangeDetector``, ``forecast_limit`` and their results); the rest is
importable from its module: ``models.splits`` (leak-free splits), ``models.metrics``,
``models.evaluation`` and ``models.report`` (metrics, test rows, the report),
``models.ood`` (the out-of-distribution detector), ``models.verdict`` (the models, the
twin and the change detector on one recording), ``models.cnn``, ``models.twin`` (the
physics inverted: ``models.twin.calibrate``), ``models.monitor`` and ``models.fleet``.
Severity regressors predict ``log(wear_factor)``.

Every name is imported from its module on first use: ``import models`` loads neither
scikit-learn nor torch.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from simulate.support import lazy_package

# The public names: each imported from its module on first use (PEP 562), so that importing
# the package is cheap; type checkers and IDEs read this block as plain imports.
if TYPE_CHECKING:
    from .change import ChangeDetector as ChangeDetector
    from .change_result import ChangeResult as ChangeResult
    from .estimators import make_classifier as make_classifier
    from .estimators import make_regressor as make_regressor
    from .evaluation import Evaluation as Evaluation
    from .evaluation import evaluate_model as evaluate_model
    from .forecast import Forecast as Forecast
    from .forecast import forecast_limit as forecast_limit
    from .kinds import TARGETS as TARGETS
    from .kinds import VARIANTS as VARIANTS
    from .monitor_result import MonitorResult as MonitorResult
    from .ood import OODDetector as OODDetector
    from .persist import ModelBundle as ModelBundle
    from .persist import load as load
    from .persist import load_bundle as load_bundle
    from .persist import read_metadata as read_metadata
    from .persist import save as save
    from .results import ScoreResult as ScoreResult
    from .scoring import score_recording as score_recording
    from .splits import leave_units_out as leave_units_out
    from .training import TrainedModel as TrainedModel
    from .training import train_model as train_model
    from .twin import Twin as Twin
    from .twin import WearEstimate as WearEstimate
    from .twin import load_twin as load_twin

__getattr__, __dir__, __all__ = lazy_package(__name__, __file__)
