"""Identification: what changed in the pump since commissioning, and the swash plate's wear.

A later recording is read against the twin's commissioning reference
(``models.twin.reference``): the prediction of hypothesis ``h`` (``models.twin.hypotheses``)
with factor ``x`` is ``G_c e^{ik phi} D_ck (A(h, x) beta)_ck``, and

    D(h, x) = min_{phi, p1, dp, zeta} ||Y - e^{ik phi}(P(h, x) beta + J zeta)||^2 + ||zeta||^2
              + log det(I + J^T J)

is ``-2 log`` of its likelihood with every nuisance integrated out (to first order): the
start angle ``phi`` and the load ``p1``, ``dp`` (no prior: fitted, ``models.twin.fit``), and,
through the whitened columns ``J`` with prior ``N(0, I)``, the unit's remaining uncertainty
(the twin's posterior ``L L^T``, in the relative form ``y_pred (d log m - w d log m0) L``), a
gain drift of each channel (``DRIFT_SD``) and of all channels together (``COMMON_SD``). The
whitening ``Y = sqrt(2) y / s`` has, per coefficient, the variance ``s^2 = s1^2 + w s0^2 r^2 +
|D m0|^2 r^2 transfer + (model_error a_c)^2``: the later recording's noise (measured under
each order, ``features.noise``), the reference's noise carried by the discrepancy, the
discrepancy's move to this operating point (``r`` the model's amplitude ratio between the
two) and the model-error floor. ``J`` is computed at ``ANCHORS`` in the swash plate's ``log f``;
the swash plate's profile interpolates ``D`` linearly between the two anchors' values, the
other hypotheses use the nearest anchor's ``J``.

The hypotheses are scored by their marginal likelihoods on grids of their factors: the swash
plate's ``log f`` on ``[0, log max_factor]`` (``COARSE_STEP``, refined where ``D`` is within
``REFINE`` of its minimum), another element's ``log x`` on ``[-log 4, log 4]``, both for the
swash plate with another element (a grid around the joint optimum, found by alternating
one-dimensional scans), and the measurement hypotheses at ``f = 1``.

Reported (``WearEstimate``): the posterior probability of every hypothesis, the most probable
(``element``) with its factor and 90 % interval; the swash plate's ``factor`` (maximum
likelihood) and 90 % likelihood-ratio ``interval`` under the most probable hypothesis that has
the swash plate free; the grade probabilities and ``P(f >= limit_factor)``, averaged over the
hypotheses (one that leaves the swash plate unchanged puts it at ``f = 1``). The grade is
reported only when the answer is ``none``, ``speed_fluctuation`` or involves the swash plate:
when another element or a sensor changed, no swash-plate grade is read off that change.

Consistency (``consistent``): at the answer's best fit the residual's ``chi^2`` in total,
per channel and per order band is within its ``1 - CONSISTENCY_ALPHA`` quantile (the tests
share the false-flag rate, Bonferroni) times ``1 + CONSISTENCY_ALLOWANCE`` (the noise
estimate's own uncertainty, the linearisation), the piston orders carry more than the noise
and the fitted ``p1`` is positive. A recording no hypothesis explains (another machine,
another fault, a moved sensor) fails it and gets no verdict from ``pipelines.score``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.special import chdtri
from threadpoolctl import threadpool_limits

from .data import MIN_SYNCHRONOUS_POWER, OrderData, as_signals, order_data
from .fit import PhaseLoads, phase_and_load, phase_and_load_batch
from .hypotheses import (
    COMMON_SD,
    DRIFT_SD,
    ELEMENT_RANGE,
    ELEMENTS,
    PRIORS,
    SENSOR_GAIN_SD,
    grade_density,
    log_evidence_1d,
    log_mean_exp,
    posterior,
    uniform_density,
)
from .reference import ReferenceModel, absolute, restrict, transfer_variance

#: Coarse grid step of the swash plate's ``log f`` [1].
COARSE_STEP = 0.2
#: The Jacobian anchors in ``log f`` [1]: 0.5 apart where the response changes with the
#: swash plate's wear (below the limit, ~2.1 for Table 1), sparser above, where it does not.
ANCHORS = (0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.25, 4.25, 5.5, 7.0, 9.25)
#: Refine where ``D`` is within this of its minimum (posterior weight e^-15 and more) [1].
REFINE = 30.0
#: Grid step of another element's ``log x`` [1].
ELEMENT_STEP = 0.28
#: Another element changed by more than this (in ``log x``) gets anchors of its own, its
#: change included, for the joint hypothesis' grid [1] (the unit's columns otherwise come from
#: the element as commissioned).
ANCHOR_CHANGE = 0.1
#: The element's anchors are moved to its optimum until it moves by less than this in
#: ``log x`` [1], at most ``ANCHOR_PASSES`` times: the unit's columns ``J`` depend strongly on
#: another element's change where it moves a resonance (measured: bearing 1 x 0.7 with the
#: columns of the element as commissioned puts its optimum at x 0.757 and ``D`` 20 times its
#: value with the columns at x 0.7), so the columns are taken at the optimum they give.
ANCHOR_TOL = 0.01
ANCHOR_PASSES = 3
#: A change of another element enters the joint hypothesis' full grid only where it lowers
#: ``D`` at the swash plate's optimum by more than this (else the likelihood separates) [1].
IMPROVE = 2.0
#: ``chi2_1`` quantile of the 90 % likelihood-ratio interval.
LR_90 = 2.705543454095404
#: False-flag rate of the consistency tests together [1].
CONSISTENCY_ALPHA = 1e-3
#: Allowance on the ``chi^2`` quantiles for the noise estimate's uncertainty [1].
CONSISTENCY_ALLOWANCE = 0.15
#: Swash-plate factors at which the discrepancy's move is also measured [1]: the limit's
#: order (Table 1: 8) and far beyond it.
TRANSFER_FACTORS = (8.0, 1e4)
#: Least relative uncertainty of the course correction at another load [1].
LOAD_SPLIT_FLOOR = 0.01
#: ... where the commissioning course has no ``dp`` (the theoretical one) and the operating
#: point differs [1]: how much a part of the correction that follows the pressure
#: fluctuation may change, unseen (the generator's default ``dp`` range is 0.4-0.8 MPa).
LOAD_UNSEEN_DP = 0.3
#: The same operating point as the commissioning recording: speeds within this [1].
SAME_SPEED = 0.005
#: Share of the commissioning recording's energy (beyond its noise) that the calibrated
#: model may leave unexplained for its discrepancy to be carried to another operating
#: point [1]. Measured: 0 after calibration on every world the model family contains (the
#: course's shape, the handedness, elements moved at commissioning); 0.10 for a course of
#: another family (``ported``), whose later readings at other operating points were then
#: wrong with a tight interval 5 times in 48 (``benchmarks.twin --worlds``).
DISCREPANCY_LIMIT = 0.02
#: Order bands of the per-band consistency test.
N_BANDS = 4
#: Amplitude ratio between operating points kept within ``[1/R, R]`` in the whitening [1].
_RATIO_CLIP = 10.0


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


class _Context:
    """One later recording read against one reference: whitening, anchors, deviances."""

    def __init__(
        self, twin, rm: ReferenceModel, data: OrderData, course: str | None = None
    ) -> None:
        ref = rm.reference
        if not np.array_equal(data.orders, ref.orders):
            common = np.intersect1d(data.orders, ref.orders)
            if common.size < 2:
                raise ValueError(
                    f"{data.name}: shares fewer than two piston orders with the commissioning "
                    f"recording {ref.name} (orders {data.orders[0]}..{data.orders[-1]} against "
                    f"{ref.orders[0]}..{ref.orders[-1]})"
                )
            rows = np.searchsorted(data.orders, common)
            data = dataclasses.replace(
                data,
                orders=common,
                y=data.y[:, rows],
                sd=data.sd[:, rows],
                scale=np.sqrt(np.mean(np.abs(data.y[:, rows]) ** 2, axis=1)),
            )
            rm = restrict(rm, common)
            ref = rm.reference
        self.twin, self.rm, self.data = twin, rm, data
        self.k = data.orders
        self.n = twin.params.n
        self.course = ref.course if course is None else course
        self.fwd = rm.forward if rm.forward is not None else twin.forward(self.k)
        self.omega = data.omega
        self.lower = np.array([0.0, 0.0, twin.params.p0])
        self.L = twin.scale_tril()
        g = np.exp(twin.log_gains)
        s1, s0 = data.sd.T, ref.sd.T  # (H, C)
        floor2 = (twin.model_error * data.scale)[None, :] ** 2
        ym2 = np.abs(rm.D * rm.m0) ** 2
        var = s1**2 + rm.w * s0**2 + floor2
        W = math.sqrt(2.0) / np.sqrt(var)
        A1 = self.fwd.basis(self.omega, 1.0, self.course, self.k)[0]
        pl = phase_and_load(
            A1 * (rm.D * g[None, :] * W)[:, :, None], data.y * W.T, self.k, self.n, self.lower
        )
        A1b = A1 @ pl.beta
        # The course's correction was measured at the commissioning load; how it divides
        # between the suction pressure, p1 and dp is not known from one recording: at this
        # load it is c dQ with c between 1, p1 / p1_0 and dp / dp_0 (``models.twin.
        # reference``). The prediction takes c = p1 / p1_0 (the correction grows with the
        # fitted p1, as the course does), the variance the distance to the others
        # (``LOAD_SPLIT_FLOOR`` at least).
        self.load_sd = 0.0
        if rm.load is not None and np.any(rm.load) and self.course == ref.course:
            r_p = pl.beta[1] / ref.p1 if ref.p1 > 0 else 1.0
            r_d = pl.beta[2] / ref.dp if (ref.dp > 0 and self.course == "real") else r_p
            same = same_operating_point(data.omega, ref.omega)
            floor = LOAD_SPLIT_FLOOR
            if not same and self.course != "real":
                # the theoretical course has no dp: a part of the correction that follows the
                # fluctuation (ringing, port ripple) moves unseen between operating points
                floor = LOAD_UNSEEN_DP
            self.load_sd = max(abs(1.0 - r_p), abs(r_d - r_p)) + floor
        self.phi0: float | None = None
        tiny = np.finfo(float).tiny
        r2 = np.clip(
            np.abs(A1b / np.where(np.abs(rm.A0b) > tiny, rm.A0b, tiny)) ** 2,
            _RATIO_CLIP**-2,
            _RATIO_CLIP**2,
        )
        # the discrepancy's move: to this operating point, and on to a worn pump (the
        # largest over the swash plate's range, so that every hypothesis has the same noise)
        trans = transfer_variance(rm, A1b)
        for f in TRANSFER_FACTORS:
            Af = self.fwd.basis(self.omega, f, self.course, self.k)[0]
            trans = np.maximum(trans, transfer_variance(rm, Af @ pl.beta))
        var = s1**2 + rm.w * s0**2 * r2 + ym2 * r2 * trans + floor2
        if self.load_sd:
            # the course correction's response here, its split unknown in direction too:
            # a variance per coefficient (any direction), not only a column along dQ
            S = self.fwd.structure
            Om = self.k * self.omega
            Z1 = S.Z(Om, self.omega, 1.0)
            rhs = 2.0 * np.einsum("ij,hj->hi", S.B, rm.load)[:, :, None]
            Aq = -(Om**2)[:, None] * np.einsum("ci,hi->hc", S.T, np.linalg.solve(Z1, rhs)[..., 0])
            var = var + np.abs(Aq * g[None, :] * rm.D) ** 2 * self.load_sd**2
        self.var = var
        self.W = math.sqrt(2.0) / np.sqrt(var)
        self.Y = data.y * self.W.T  # (C, H)
        self.scale = rm.D * g[None, :] * self.W  # (H, C): discrepancy, gain, whitening
        self._anchors: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}
        # the start angle at f = 1 with the final whitening: every later fit starts there
        A1w = A1 * self.scale[:, :, None]
        first = phase_and_load(A1w, self.Y, self.k, self.n, self.lower)
        self.phi0 = first.phi
        #: ``D`` at ``f = 1`` without the unit's uncertainty: how well this course fits.
        self.first_cost = float(first.cost)
        #: This recording is at another operating point than its reference, whose vibration
        #: the model does not explain to ``DISCREPANCY_LIMIT``: the discrepancy cannot be
        #: carried here reliably (``WearEstimate.consistent`` is then False, with the reason).
        self.same_op = bool(same_operating_point(data.omega, ref.omega))
        self.unreadable = rm.share > DISCREPANCY_LIMIT and not self.same_op

    # -------------------------------------------------------------- columns --
    def anchor(
        self, i: int, change: tuple[str, float] | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Whitened columns ``J`` (H, C, Z) at ``log f = ANCHORS[i]`` (with another element's
        ``change = (element, factor)``), and the prediction there."""
        key = (i, change)
        if key not in self._anchors:
            f = math.exp(ANCHORS[i])
            changes = None if change is None else {change[0]: change[1]}
            A, X, Z = self.fwd.basis(self.omega, f, self.course, self.k, changes)
            P = A * self.scale[:, :, None]
            pl = phase_and_load(P, self.Y, self.k, self.n, self.lower)
            m = P @ pl.beta  # whitened, unrotated prediction (H, C)
            J1 = self.fwd.jacobian(self.omega, f, self.course, pl.beta, self.k, (A, X, Z))
            Ab = A @ pl.beta
            tiny = np.finfo(float).tiny
            dlog = J1 / np.where(np.abs(Ab) > tiny, Ab, tiny)[:, :, None]
            if self.twin.fit_gains:
                C = m.shape[1]
                Jg = np.zeros(m.shape + (C,), dtype=complex)
                Jg[:, np.arange(C), np.arange(C)] = 1.0
                dlog = np.concatenate([dlog, Jg], axis=2)
            rel = m[:, :, None] * (dlog - self.rm.w[:, :, None] * self.rm.dlog0)
            C = m.shape[1]
            drift = np.zeros(m.shape + (C,), dtype=complex)
            drift[:, np.arange(C), np.arange(C)] = m * DRIFT_SD
            parts = [rel @ self.L, drift, (m * COMMON_SD)[:, :, None]]
            if self.load_sd:
                # the response to the course's correction dQ, scaled to its uncertainty
                S = self.fwd.structure
                Om = self.k * self.omega
                rhs = 2.0 * np.einsum("ij,hj->hi", S.B, self.rm.load)[:, :, None]
                Xq = np.linalg.solve(Z, rhs)[:, :, 0]
                Aq = -(Om**2)[:, None] * np.einsum("ci,hi->hc", S.T, Xq)
                parts.append((Aq * self.scale * self.load_sd)[:, :, None])
            cols = np.concatenate(parts, axis=2)
            self._anchors[key] = (cols, m)
        return self._anchors[key]

    @staticmethod
    def cell(logf: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The anchor below each ``log f`` and the fraction of the way to the next."""
        a = np.asarray(ANCHORS)
        x = np.clip(np.asarray(logf, dtype=float), a[0], a[-1])
        i = np.clip(np.searchsorted(a, x, side="right") - 1, 0, a.size - 2)
        return i, (x - a[i]) / (a[i + 1] - a[i])

    def columns(self, logf: float, change: tuple[str, float] | None = None) -> np.ndarray:
        i, t = self.cell(np.array([logf]))
        i, t = int(i[0]), float(t[0])
        if t < 1e-9:
            return self.anchor(i, change)[0]
        return (1 - t) * self.anchor(i, change)[0] + t * self.anchor(i + 1, change)[0]

    # ------------------------------------------------------------ deviances --
    def batch(
        self,
        settings: list[tuple[float, dict[str, float] | None]],
        J: np.ndarray,
        Y: np.ndarray | None = None,
    ) -> PhaseLoads:
        A = self.fwd.bases(self.omega, self.course, settings, self.k)
        P = A * self.scale[None, :, :, None]
        Yx = self.Y if Y is None else Y
        return phase_and_load_batch(P, Yx, self.k, self.n, self.lower, J, phi0=self.phi0)

    def deviance(
        self,
        logf: np.ndarray,
        changes: list[dict[str, float] | None] | None = None,
        interpolate: bool = True,
        at: float | None = None,
        anchor_change: tuple[str, float] | None = None,
    ) -> np.ndarray:
        """``D`` at swash-plate ``log f`` values (and other elements' changes): the anchors'
        ``D`` interpolated, ``(1 - t) D_i + t D_(i+1)`` (``interpolate``), each point's
        nearest anchor's, or the anchor nearest ``log f = at`` for every point; the anchors'
        columns with another element's ``anchor_change`` (where that element changed much)."""
        logf = np.asarray(logf, dtype=float)
        changes = changes if changes is not None else [None] * logf.size
        cell, t = self.cell(logf if at is None else np.full(logf.size, float(at)))
        if not interpolate or at is not None:
            cell = np.where(t > 0.5, cell + 1, cell)
            t = np.zeros_like(t)
        out = np.zeros(logf.size)
        for i in np.unique(cell):
            sel = np.flatnonzero(cell == i)
            settings = [(math.exp(logf[s]), changes[s]) for s in sel]
            lo = self.batch(settings, self.anchor(int(i), anchor_change)[0])
            d = lo.cost + lo.logdet
            tt = t[sel]
            if np.any(tt > 1e-9):
                hi = self.batch(settings, self.anchor(int(i) + 1, anchor_change)[0])
                d = (1 - tt) * d + tt * (hi.cost + hi.logdet)
            out[sel] = d
        return out

    def fit_at(
        self,
        logf: float,
        changes: dict[str, float] | None,
        J_extra: np.ndarray | None = None,
        Y: np.ndarray | None = None,
        anchor_change: tuple[str, float] | None = None,
    ) -> tuple[PhaseLoads, np.ndarray, np.ndarray]:
        """The fit at one point (interpolated columns): the phase-load result, ``P`` and ``J``."""
        J = self.columns(logf, anchor_change)
        if J_extra is not None:
            J = np.concatenate([J, J_extra], axis=2)
        A = self.fwd.bases(self.omega, self.course, [(math.exp(logf), changes)], self.k)
        P = A[0] * self.scale[:, :, None]
        Yx = self.Y if Y is None else Y
        return phase_and_load_batch(P[None], Yx, self.k, self.n, self.lower, J), P, J

    def residual(
        self,
        logf: float,
        changes: dict[str, float] | None,
        J_extra=None,
        Y=None,
        anchor_change: tuple[str, float] | None = None,
    ) -> tuple[np.ndarray, float, PhaseLoads]:
        """Whitened residual (H, C) at the best fit of one point, the effective parameters."""
        pl, P, J = self.fit_at(logf, changes, J_extra, Y, anchor_change)
        Yx = self.Y if Y is None else Y
        rot = np.exp(1j * self.k * pl.phi[0])[:, None]
        r = Yx.T - rot * (P @ pl.beta[0] + J @ pl.zeta[0])
        Jf = J.reshape(-1, J.shape[-1])
        G = Jf.real.T @ Jf.real + Jf.imag.T @ Jf.imag
        n_load = 2 if self.course == "real" else 1
        p_eff = n_load + 1 + float(np.trace(np.linalg.solve(np.eye(G.shape[0]) + G, G)))
        return r, p_eff, pl


def same_operating_point(omega: float, omega0: float) -> bool:
    """Speeds within ``SAME_SPEED`` (relative): the load a recording was made at is read
    from it only under some hypothesis (a worn pump's fitted ``p1`` at ``f = 1`` moves), so
    the speed is what says that two recordings share an operating point."""
    return abs(math.log(omega / omega0)) < SAME_SPEED


# ----------------------------------------------------------------- grids --
def _grid(lo: float, hi: float, step: float) -> np.ndarray:
    n = max(int(math.ceil((hi - lo) / step)), 1)
    return np.linspace(lo, hi, n + 1)


def _refined(evaluate, grid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``D`` on ``grid``, refined (up to 3 times) where it is within ``REFINE`` of its min."""
    D = evaluate(grid)
    for _ in range(3):
        idx = np.flatnonzero(D - D.min() <= REFINE)
        lo = grid[max(idx[0] - 1, 0)]
        hi = grid[min(idx[-1] + 1, grid.size - 1)]
        inside = (grid >= lo) & (grid <= hi)
        if np.sum(inside) >= 25 or (hi - lo) < 1e-4:
            break
        new = np.setdiff1d(np.linspace(lo, hi, 25), grid)
        if new.size == 0:
            break
        Dn = evaluate(new)
        grid = np.concatenate([grid, new])
        D = np.concatenate([D, Dn])
        order = np.argsort(grid)
        grid, D = grid[order], D[order]
    return grid, D


def _interval(grid: np.ndarray, D: np.ndarray, level: float) -> tuple[float, float]:
    """``{x: D(x) - min D <= level}``: its outermost crossings, linearly interpolated."""
    d = D - D.min()
    inside = np.flatnonzero(d <= level)
    i, j = inside[0], inside[-1]
    lo = grid[0] if i == 0 else float(np.interp(level, [d[i], d[i - 1]], [grid[i], grid[i - 1]]))
    hi = (
        grid[-1]
        if j == grid.size - 1
        else float(np.interp(level, [d[j], d[j + 1]], [grid[j], grid[j + 1]]))
    )
    return lo, hi


def _minimum(grid: np.ndarray, D: np.ndarray) -> float:
    """The minimum of ``D``: the parabola through the lowest grid point and its neighbours
    where they are about evenly spaced (else the grid point itself)."""
    i = int(np.argmin(D))
    if 0 < i < grid.size - 1:
        x0, x1, x2 = grid[i - 1 : i + 2]
        if not 0.5 <= (x2 - x1) / (x1 - x0) <= 2.0:
            return float(x1)
        y0, y1, y2 = D[i - 1 : i + 2]
        den = (x0 - x1) * (x0 - x2) * (x1 - x2)
        a = (x2 * (y1 - y0) + x1 * (y0 - y2) + x0 * (y2 - y1)) / den
        b = (x2**2 * (y0 - y1) + x1**2 * (y2 - y0) + x0**2 * (y1 - y2)) / den
        if a > 0:
            return float(np.clip(-b / (2 * a), x0, x2))
    return float(grid[i])


def _mass(grid: np.ndarray, D: np.ndarray, density, edges: list[tuple[float, float]]) -> np.ndarray:
    """Posterior mass of each ``[lo, hi)`` in ``log f`` under the prior ``density``."""
    x = np.linspace(grid[0], grid[-1], 20001)
    p = np.exp(-(np.interp(x, grid, D) - D.min()) / 2.0) * density(x)
    cdf = np.concatenate([[0.0], np.cumsum(0.5 * (p[1:] + p[:-1]) * np.diff(x))])
    cdf /= max(cdf[-1], 1e-300)
    return np.array(
        [np.interp(min(hi, x[-1]), x, cdf) - np.interp(max(lo, x[0]), x, cdf) for lo, hi in edges]
    )


@dataclass
class _Profile:
    """A hypothesis' profile: its grid(s), deviance, log evidence and best point."""

    name: str
    log_evidence: float
    grid: np.ndarray  # swash log f (or the element's log x)
    D: np.ndarray  # deviance over grid (for the joint: profiled over the element)
    best_logf: float = 0.0
    element: str | None = None
    best_logx: float = 0.0
    element_grid: np.ndarray | None = None
    element_D: np.ndarray | None = None  # profile over the element's log x
    J_extra: np.ndarray | None = None
    Y: np.ndarray | None = None
    channel: str | None = None
    anchor_change: tuple[str, float] | None = None


def _swash(ctx: _Context, top: float, density, element=None, logx=0.0) -> _Profile:
    changes = None if element is None else {element: math.exp(logx)}

    def evaluate(g):
        return ctx.deviance(g, [changes] * len(g))

    grid, D = _refined(evaluate, _grid(0.0, top, COARSE_STEP))
    name = "swash_plate" if element is None else f"swash_plate+{element}"
    p = _Profile(name, log_evidence_1d(grid, D, density), grid, D, _minimum(grid, D))
    p.element, p.best_logx = element, logx
    return p


def _element(
    ctx: _Context, element: str, logf: float = 0.0, anchor_change=None
) -> tuple[np.ndarray, np.ndarray]:
    R = math.log(ELEMENT_RANGE)
    grid = _grid(-R, R, ELEMENT_STEP)

    def evaluate(g):
        return ctx.deviance(
            np.full(len(g), logf),
            [{element: math.exp(x)} for x in g],
            interpolate=False,
            anchor_change=anchor_change,
        )

    return _refined(evaluate, grid)


def _change_at(element: str, logx: float) -> tuple[str, float] | None:
    """The anchors' change for an element at ``log x`` (None: as commissioned)."""
    return (element, round(math.exp(logx), 4)) if abs(logx) > ANCHOR_CHANGE else None


def _same_change(a, b) -> bool:
    if a is None or b is None:
        return a is b
    return abs(math.log(a[1] / b[1])) < ANCHOR_TOL


def _element_scan(ctx: _Context, element: str, logf: float = 0.0):
    """``_element`` with the anchors at the element's own optimum (``ANCHOR_TOL``):
    ``(grid, D, anchor_change)``."""
    change = None
    g, D = _element(ctx, element, logf)
    for _ in range(ANCHOR_PASSES):
        new = _change_at(element, _minimum(g, D))
        if _same_change(new, change):
            break
        change = new
        g, D = _element(ctx, element, logf, change)
    return g, D, change


def _joint(
    ctx: _Context,
    element: str,
    swash: _Profile,
    top: float,
    sw_density,
    el_density,
) -> _Profile:
    """The swash plate with ``element``: its marginal likelihood and profiles.

    At the swash plate's own optimum ``x*`` the element's effect ``Delta(x_e) = D(x*, x_e) -
    D(x*, 1)`` is computed on the element's grid. Where no factor of the element improves the
    fit by ``IMPROVE`` (it changed nothing the data show) the marginal likelihood separates:
    ``p(y | swash, element) = p(y | swash) int p(x_e) exp(-Delta / 2) dx_e``. Otherwise the
    optimum may move: ``D`` is computed on a grid over both factors (anchors interpolated, as
    the swash plate's profile), around the joint optimum found by alternating scans, once
    refined where it is within ``REFINE`` of its minimum, and integrated on it.
    """
    R = math.log(ELEMENT_RANGE)
    ge = np.unique(np.concatenate([_grid(-R, R, ELEMENT_STEP), [0.0]]))
    j0 = int(np.flatnonzero(ge == 0.0)[0])
    xs = swash.best_logf
    changes = [{element: math.exp(v)} if v != 0.0 else None for v in ge]
    De = ctx.deviance(np.full(ge.size, xs), changes)
    delta = De - De[j0]
    name = f"swash_plate+{element}"
    if delta.min() > -IMPROVE:
        wel = el_density(ge) * np.exp(-(delta - delta.min()) / 2.0)
        log_ev = (
            swash.log_evidence
            - delta.min() / 2.0
            + math.log(max(float(np.trapezoid(wel, ge)), 1e-300))
        )
        p = _Profile(name, log_ev, swash.grid, swash.D, swash.best_logf)
        p.element, p.best_logx = element, float(ge[np.argmin(De)])
        p.element_grid, p.element_D = ge, De
        return p
    # the optimum moves: alternate scans, then a grid over both factors
    logx = float(ge[np.argmin(De)])
    g_sw = _grid(0.0, top, 3 * COARSE_STEP)
    D_sw = ctx.deviance(g_sw, [{element: math.exp(logx)}] * g_sw.size)
    xs = float(g_sw[np.argmin(D_sw)])
    g_el, D_el, change = _element_scan(ctx, element, xs)
    sw_in = g_sw[D_sw - D_sw.min() <= REFINE]
    el_in = g_el[D_el - D_el.min() <= REFINE]
    gs = np.linspace(
        max(0.0, sw_in.min() - 3 * COARSE_STEP), min(top, sw_in.max() + 3 * COARSE_STEP), 9
    )
    ge2 = np.linspace(max(-R, el_in.min() - ELEMENT_STEP), min(R, el_in.max() + ELEMENT_STEP), 7)
    gs, ge2, D2 = _grid2(ctx, element, gs, ge2, top, change)
    for _ in range(ANCHOR_PASSES - 1):  # the joint optimum's element change, for the anchors
        new = _change_at(element, float(ge2[np.unravel_index(np.argmin(D2), D2.shape)[1]]))
        if _same_change(new, change):
            break
        change = new
        gs, ge2, D2 = _grid2(ctx, element, gs, ge2, top, change)
    m = float(D2.min())
    f2 = np.exp(-(D2 - m) / 2.0) * sw_density(gs)[:, None] * el_density(ge2)[None, :]
    inner = np.trapezoid(f2, ge2, axis=1)
    log_ev = -m / 2.0 + math.log(max(float(np.trapezoid(inner, gs)), 1e-300))
    with np.errstate(divide="ignore"):
        marg = m - 2.0 * np.log(np.maximum(inner / max(float(inner.max()), 1e-300), 1e-300))
    i, j = np.unravel_index(np.argmin(D2), D2.shape)
    p = _Profile(name, log_ev, gs, marg, float(gs[i]))
    p.element, p.best_logx = element, float(ge2[j])
    p.element_grid, p.element_D = ge2, D2.min(axis=0)
    p.anchor_change = change
    return p


def _grid2(ctx, element, gs, ge, top: float, anchor_change=None):
    """``D`` on the grid ``gs x ge`` (the swash plate's and the element's ``log`` factor),
    zoomed up to twice onto the points within ``REFINE`` of the minimum (one step of margin;
    two where they reach the box's edge, within the factors' ranges), 11 x 9 points each."""
    R = math.log(ELEMENT_RANGE)

    def evaluate(a, b):
        XS, XE = np.meshgrid(a, b, indexing="ij")
        ch = [{element: math.exp(v)} for v in XE.ravel()]
        return ctx.deviance(XS.ravel(), ch, anchor_change=anchor_change).reshape(XS.shape)

    def span(g, i0, i1, lo_lim, hi_lim):
        step = g[1] - g[0] if g.size > 1 else 0.0
        lo = g[i0] - (2 if i0 == 0 else 1) * step
        hi = g[i1] + (2 if i1 == g.size - 1 else 1) * step
        return max(lo, lo_lim), min(hi, hi_lim)

    D = evaluate(gs, ge)
    for _ in range(2):
        inside = np.argwhere(D - D.min() <= REFINE)
        (i0, j0), (i1, j1) = inside.min(axis=0), inside.max(axis=0)
        if i1 - i0 >= 6 and j1 - j0 >= 5:
            break
        lo_s, hi_s = span(gs, i0, i1, 0.0, top)
        lo_e, hi_e = span(ge, j0, j1, -R, R)
        if not (hi_s > lo_s and hi_e > lo_e):
            break
        gs, ge = np.linspace(lo_s, hi_s, 11), np.linspace(lo_e, hi_e, 9)
        D = evaluate(gs, ge)
    return gs, ge, D


def identify(
    twin,
    recording: Any,
    *,
    shaft_hz: float | None = None,
    elements: bool = True,
    relative: bool = True,
) -> WearEstimate:
    """What changed since commissioning, and the swash plate's wear factor, of one recording.

    Parameters
    ----------
    twin : Twin
    recording : recording
        As for ``calibrate`` (one recording); it must hold every channel of the twin.
    shaft_hz : float, optional
        Shaft frequency [Hz]; default the recording's own, else estimated from it.
    elements : bool
        Score every hypothesis (``models.twin.hypotheses``); False: only ``none`` and the
        swash plate (faster, for a pump where nothing else can change).
    relative : bool
        Read the change since commissioning (the default, ``models.twin.reference``); False:
        the calibrated model alone, without the commissioning discrepancy (what the model
        says of the absolute response).

    Raises
    ------
    ValueError
        When a channel of the twin is missing, the samples are unusable or the piston orders
        carry no synchronous content.
    """
    sig = as_signals(recording)
    missing = [c for c in twin.channels if c not in sig.channels]
    if missing:
        raise ValueError(
            f"{sig.name}: has fewer channels than the twin: missing "
            f"{', '.join(missing)} (the twin was calibrated on "
            f"{', '.join(twin.channels)})"
        )
    with threadpool_limits(1):
        data = order_data(
            sig,
            twin.channels,
            twin.params.n,
            twin.max_order,
            shaft_hz=shaft_hz,
            check_content="lenient",
        )
        rm = twin.reference_for(data.shaft_hz)
        rm = rm if relative else absolute(rm)
        # the pressure course: the commissioning one, unless another the twin knows fits
        # better (a discrete nuisance, taken at its best)
        ctxs = [_Context(twin, rm, data, c) for c in _courses(twin, rm)]
        ctx = min(ctxs, key=lambda c: c.first_cost)
        return _identify(twin, ctx, ctx.data, elements)


def _courses(twin, rm: ReferenceModel) -> list[str]:
    first = rm.reference.course
    return [first] + [c for c in twin.courses if c != first]


def _identify(twin, ctx: _Context, data: OrderData, elements: bool) -> WearEstimate:
    top = math.log(twin.max_factor)
    edges = [(math.log(g.low), math.log(g.high)) for g in twin.grades]
    sw_density = grade_density(edges)
    R = math.log(ELEMENT_RANGE)
    el_density = uniform_density(-R, R)
    swash = _swash(ctx, top, sw_density)
    i0 = int(np.argmin(np.abs(swash.grid)))
    profiles: dict[str, _Profile] = {"swash_plate": swash}
    profiles["none"] = _Profile("none", -float(swash.D[i0]) / 2.0, swash.grid[:1], swash.D[:1], 0.0)
    if elements:
        for e in ELEMENTS:
            g, D, change = _element_scan(ctx, e)
            p = _Profile(e, log_evidence_1d(g, D, el_density), g, D, 0.0)
            p.element, p.best_logx = e, _minimum(g, D)
            p.element_grid, p.element_D = g, D
            p.anchor_change = change
            profiles[e] = p
        for e in ELEMENTS:
            profiles[f"swash_plate+{e}"] = _joint(ctx, e, swash, top, sw_density, el_density)
        _measurement(ctx, profiles)
    log_ev = {name: p.log_evidence for name, p in profiles.items()}
    priors = dict(PRIORS) if elements else {"none": 0.5, "swash_plate": 0.5}
    if elements and data.tracked:
        log_ev["speed_fluctuation"] = log_ev["none"]
    post = posterior(log_ev, priors)
    if data.tracked and "speed_fluctuation" in post:
        post["speed_fluctuation"] += post["none"]
        post["none"] = 0.0
    answer = max(post, key=post.get)
    return _estimate(twin, ctx, data, profiles, post, answer, sw_density, edges)


def _measurement(ctx: _Context, profiles: dict[str, _Profile]) -> None:
    """``sensor_gain``, ``sensor_sign``, ``sensor_gains`` at ``f = 1`` (anchor 0)."""
    J0, m = ctx.anchor(0)
    C = m.shape[1]
    one = [(1.0, None)]
    devs = []
    for c in range(C):
        col = np.zeros(m.shape + (1,), dtype=complex)
        col[:, c, 0] = m[:, c] * SENSOR_GAIN_SD
        pl = ctx.batch(one, np.concatenate([J0, col], axis=2))
        devs.append(float(pl.cost[0] + pl.logdet))
    devs = np.array(devs)
    best = int(np.argmin(devs))
    col = np.zeros(m.shape + (1,), dtype=complex)
    col[:, best, 0] = m[:, best] * SENSOR_GAIN_SD
    p = _Profile("sensor_gain", log_mean_exp(-devs / 2.0), np.zeros(1), devs[best : best + 1])
    p.J_extra, p.channel = col, ctx.data.channels[best]
    profiles["sensor_gain"] = p
    devs = []
    for c in range(C):
        Y = ctx.Y.copy()
        Y[c] = -Y[c]
        pl = ctx.batch(one, J0, Y)
        devs.append(float(pl.cost[0] + pl.logdet))
    devs = np.array(devs)
    best = int(np.argmin(devs))
    Y = ctx.Y.copy()
    Y[best] = -Y[best]
    p = _Profile("sensor_sign", log_mean_exp(-devs / 2.0), np.zeros(1), devs[best : best + 1])
    p.Y, p.channel = Y, ctx.data.channels[best]
    profiles["sensor_sign"] = p
    col = (m * SENSOR_GAIN_SD)[:, :, None]
    pl = ctx.batch(one, np.concatenate([J0, col], axis=2))
    d = float(pl.cost[0] + pl.logdet)
    p = _Profile("sensor_gains", -d / 2.0, np.zeros(1), np.array([d]))
    p.J_extra = col
    profiles["sensor_gains"] = p


def _estimate(twin, ctx, data, profiles, post, answer, sw_density, edges) -> WearEstimate:
    """The ``WearEstimate`` of the answer (module docstring)."""
    top = math.log(twin.max_factor)
    # the swash plate's profile: under the most probable hypothesis with the swash plate free
    swash_names = [h for h in profiles if h.startswith("swash_plate")]
    sw_name = max(swash_names, key=lambda h: post.get(h, 0.0))
    sw = profiles[sw_name]
    logf = _minimum(sw.grid, sw.D)
    lo, hi = _interval(sw.grid, sw.D, LR_90)
    # grades and the limit, averaged over the hypotheses
    lim = twin.limit_factor
    grade_p = np.zeros(len(edges))
    p_beyond = 0.0
    for h, ph in post.items():
        if ph <= 0:
            continue
        if h.startswith("swash_plate"):
            prof = profiles[h]
            grade_p += ph * _mass(prof.grid, prof.D, sw_density, edges)
            if lim:
                p_beyond += ph * float(
                    _mass(prof.grid, prof.D, sw_density, [(math.log(lim), top + 1.0)])[0]
                )
        else:
            grade_p[0] += ph
            if lim is not None and lim <= 1.0:
                p_beyond += ph
    probs = {g.name: float(p) for g, p in zip(twin.grades, grade_p, strict=True)}
    g_best = max(probs, key=probs.get)
    swash_answer = answer in ("none", "speed_fluctuation") or answer.startswith("swash_plate")
    # the answer's best fit: residual and consistency
    prof = (
        profiles.get(answer, profiles["none"])
        if answer != "speed_fluctuation"
        else profiles["none"]
    )
    fit_logf = prof.best_logf if answer.startswith("swash_plate") else 0.0
    changes = {prof.element: math.exp(prof.best_logx)} if prof.element else None
    r, p_eff, pl = ctx.residual(fit_logf, changes, prof.J_extra, prof.Y, prof.anchor_change)
    chi2_total, chi2_ch, consistent, why = _consistency(r, p_eff, data)
    pl0 = pl[0]
    content = float(np.max(data.synchronous_power()))
    consistent = consistent and content >= MIN_SYNCHRONOUS_POWER and pl0.beta[1] > 0.0
    el_factor, el_interval, el_channel = _element_reading(
        answer, profiles, post, data, sw, logf, lo, hi
    )
    warnings = []
    if ctx.unreadable:
        consistent, why = False, ""
        warnings.append(
            f"the calibrated model leaves {ctx.rm.share:.0%} of the commissioning recording "
            f"{ctx.rm.reference.name} unexplained (the pump differs from it in its structure or "
            "course), and this recording is at another operating point: the change cannot be "
            "read here; commission at this operating point too"
        )
    if content < MIN_SYNCHRONOUS_POWER:
        warnings.append(
            f"the piston orders of {data.shaft_hz:.4g} Hz carry no more than the "
            f"noise ({content:.3g} x one coefficient's noise power): not this pump?"
        )
    elif pl0.beta[1] <= 0.0:
        warnings.append(
            "the fitted delivery pressure p1 is 0: the twin cannot explain this "
            "recording with a positive load"
        )
    if not consistent and why:
        warnings.append(
            f"the twin does not explain this recording ({why}): another pump, another "
            "fault or a moved sensor?"
        )
    if data.shaft_source == "estimated" and (data.speed_score or 0.0) < 0.5:
        warnings.append(
            f"shaft speed estimate {data.shaft_hz:.4g} Hz is uncertain (comb score "
            f"{data.speed_score:.2f})"
        )
    if not swash_answer:
        warnings.append(
            f"the change since commissioning is most probably {answer} "
            f"(p = {post[answer]:.2f}): no swash-plate grade is read off it"
        )
    return WearEstimate(
        factor=float(math.exp(logf)),
        interval=(float(math.exp(lo)), float(math.exp(hi))),
        grade=g_best if swash_answer else None,
        grade_probability=probs[g_best] if swash_answer else None,
        probabilities=probs,
        beyond_limit=p_beyond >= 0.5,
        beyond_limit_probability=float(p_beyond),
        limit_factor=lim,
        chi2=chi2_ch,
        chi2_total=chi2_total,
        consistent=bool(consistent),
        shaft_hz=data.shaft_hz,
        shaft_source=data.shaft_source,
        speed_score=data.speed_score,
        course=ctx.course,
        p1=float(pl0.beta[1]),
        dp=float(pl0.beta[2]) if ctx.course == "real" else None,
        start_angle=pl0.phi,
        name=data.name,
        log_factors=sw.grid,
        deviance=sw.D - sw.D.min(),
        warnings=tuple(warnings),
        element=answer,
        element_probability=float(post[answer]),
        element_probabilities={h: float(p) for h, p in post.items()},
        element_factor=el_factor,
        element_interval=el_interval,
        element_channel=el_channel,
        reference=ctx.rm.reference.name,
        speed_rms=float(data.speed_rms),
        tracked=bool(data.tracked),
    )


def _element_reading(answer, profiles, post, data, sw, logf, lo, hi):
    """The answer's factor, interval and channel (``WearEstimate.element_factor``)."""
    if answer == "none":
        return 1.0, (1.0, 1.0), None
    if answer == "speed_fluctuation":
        return float(data.speed_rms), None, None
    if answer == "swash_plate":
        return float(math.exp(logf)), (float(math.exp(lo)), float(math.exp(hi))), None
    prof = profiles[answer]
    if answer == "sensor_sign":
        return -1.0, None, prof.channel
    if answer in ("sensor_gain", "sensor_gains"):
        return None, None, prof.channel
    g, D = prof.element_grid, prof.element_D
    x = _minimum(g, D)
    a, b = _interval(g, D, LR_90)
    return float(math.exp(x)), (float(math.exp(a)), float(math.exp(b))), None


def _consistency(r: np.ndarray, p_eff: float, data: OrderData) -> tuple[float, dict, bool, str]:
    """``chi^2 / dof`` in total and per channel, and the tests of the module docstring."""
    H, C = r.shape
    e = np.abs(r) ** 2  # two real residuals per coefficient, each of unit variance
    N = 2 * H * C
    dof = max(N - p_eff, 1.0)
    chi2_total = float(np.sum(e) / dof)
    per_ch_dof = dof / C
    chi2_ch = {c: float(np.sum(e[:, i]) / per_ch_dof) for i, c in enumerate(data.channels)}
    bands = np.array_split(np.arange(H), min(N_BANDS, H))
    per_band_dof = [dof * b.size / H for b in bands]
    a = CONSISTENCY_ALPHA / 3.0
    slack = 1.0 + CONSISTENCY_ALLOWANCE
    tests = [(f"chi2/dof {chi2_total:.3g} in total", float(np.sum(e)), dof, a)]
    for i, c in enumerate(data.channels):
        tests.append(
            (f"channel {c} chi2/dof {chi2_ch[c]:.3g}", float(np.sum(e[:, i])), per_ch_dof, a / C)
        )
    for b, d in zip(bands, per_band_dof, strict=True):
        val = float(np.sum(e[b]))
        tests.append(
            (
                f"orders {data.orders[b[0]]}-{data.orders[b[-1]]} chi2/dof {val / d:.3g}",
                val,
                d,
                a / len(bands),
            )
        )
    failed = [name for name, val, d, alpha in tests if val > slack * float(chdtri(d, alpha))]
    return chi2_total, chi2_ch, not failed, "; ".join(failed[:3])
