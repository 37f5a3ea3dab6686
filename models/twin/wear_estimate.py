"""What the twin reads off one recording: the ``WearEstimate`` (``Twin.identify``).

The fields (the swash plate's factor and interval, the grades, what changed since
commissioning and how sure, the consistency of the fit, the speed and the load) are
defined by ``models.twin.identification``, whose docstring derives them; ``to_dict()`` gives
the JSON that ``models.twin_score.score_twin`` and ``pipelines.score --twin`` report from.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["WearEstimate"]


@dataclass(frozen=True)
class WearEstimate:
    """What ``Twin.identify`` says about one recording (see the module docstring).

    Attributes
    ----------
    factor : float
        Wear factor of the swash plate [1] (``C_Sw``, ``K_Sw`` x factor), maximum likelihood
        under the most probable hypothesis that has the swash plate free.
    interval : tuple of float
        Its 90 % likelihood-ratio interval [1].
    grade, grade_probability, probabilities
        The most probable grade (None when the answer is another element or a sensor), its
        probability and every grade's (averaged over the hypotheses) [1].
    beyond_limit, beyond_limit_probability
        ``P(f >= limit_factor) >= 0.5`` and that probability.
    limit_factor : float or None
    chi2 : dict of str to float
        ``chi^2 / dof`` per channel at the answer's best fit.
    chi2_total : float
        ``chi^2 / dof`` over all channels.
    consistent : bool
        The residual is what the noise explains (module docstring).
    shaft_hz, shaft_source, speed_score
        The speed used [Hz], "given" or "estimated", and the comb score of an estimate.
    course, p1, dp, start_angle
        The pressure course (the commissioning one), fitted ``p1`` [Pa], ``dp`` [Pa] (None for
        the theoretical course) and start angle [rad] (modulo ``2 pi / n``).
    log_factors, deviance
        The swash plate's profile ``D(log f)`` (grid, ascending).
    element : str
        The most probable hypothesis: ``"none"``, ``"swash_plate"``, an element of
        ``simulate.element_wear`` (``"bearing2"``), ``"swash_plate+bearing2"``,
        ``"sensor_gain"``, ``"sensor_sign"``, ``"sensor_gains"``, ``"speed_fluctuation"``.
    element_probability : float
    element_probabilities : dict of str to float
        Posterior probability of every hypothesis.
    element_factor : float or None
        The factor of the answer's element [1] (the other element's for
        ``swash_plate+<element>``, the swash plate's for ``swash_plate``, the gain for
        ``sensor_gain(s)``, -1 for ``sensor_sign``, 1 for ``none``, the RMS relative speed
        fluctuation for ``speed_fluctuation``).
    element_interval : tuple of float or None
        Its 90 % likelihood-ratio interval.
    element_channel : str or None
        The channel of ``sensor_gain`` / ``sensor_sign``.
    reference : str
        The commissioning recording this one was read against.
    speed_rms : float
        RMS relative fluctuation of the shaft speed within the recording [1].
    tracked : bool
        The recording was resampled to the shaft angle (its speed fluctuated significantly).
    """

    factor: float
    interval: tuple[float, float]
    grade: str | None
    grade_probability: float | None
    probabilities: dict[str, float]
    beyond_limit: bool
    beyond_limit_probability: float
    limit_factor: float | None
    chi2: dict[str, float]
    chi2_total: float
    consistent: bool
    shaft_hz: float
    shaft_source: str
    speed_score: float | None
    course: str
    p1: float
    dp: float | None
    start_angle: float
    name: str = "recording"
    log_factors: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)
    deviance: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)
    warnings: tuple[str, ...] = ()
    element: str = "swash_plate"
    element_probability: float = 1.0
    element_probabilities: dict[str, float] = field(default_factory=dict)
    element_factor: float | None = None
    element_interval: tuple[float, float] | None = None
    element_channel: str | None = None
    reference: str = ""
    speed_rms: float = 0.0
    tracked: bool = False

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-able data (the profile as lists)."""
        out = {k: getattr(self, k) for k in self.__dataclass_fields__}
        out["interval"] = list(self.interval)
        out["element_interval"] = (
            None if self.element_interval is None else list(self.element_interval)
        )
        out["log_factors"] = self.log_factors.tolist()
        out["deviance"] = self.deviance.tolist()
        out["warnings"] = list(self.warnings)
        return out
