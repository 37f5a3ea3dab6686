"""One later recording read against one commissioning reference: its whitening, the unit's
columns at the anchors, and the deviance of any hypothesis (``models.twin.identification``).

The whitening ``Y = sqrt(2) y / s`` has, per coefficient, the variance ``s^2 = s1^2 + w s0^2 r^2
+ |D m0|^2 r^2 transfer + (model_error a_c)^2``: the later recording's noise (measured under
each order, ``features.noise``), the reference's noise carried by the discrepancy, the
discrepancy's move to this operating point (``r`` the model's amplitude ratio between the
two, ``models.twin.reference.transfer_variance``) and the model-error floor; the course
correction's uncertainty at another load adds its response's variance.

The columns ``J`` (prior ``N(0, I)``) are the unit's remaining uncertainty in the relative form
``y_pred (d log m / du - w d log m0 / du) L``, a gain drift of each channel (``DRIFT_SD``) and of
all together (``COMMON_SD``), and the course correction along ``dQ``; they are computed at
``ANCHORS`` in the swash plate's ``log f`` (with another element's change where it changed
much) and ``Context.deviance`` interpolates ``D`` between two anchors or takes the nearest's.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np

from .data import OrderData
from .fit import PhaseLoads, phase_and_load, phase_and_load_batch
from .forward import Forward
from .hypotheses import COMMON_SD, DRIFT_SD
from .reference import (
    ReferenceModel,
    nonzero,
    restrict,
    transfer_variance,
    with_gain_columns,
)

#: The Jacobian anchors in ``log f`` [1]: 0.5 apart where the response changes with the
#: swash plate's wear (below the limit, ~2.1 for Table 1), sparser above, where it does not.
ANCHORS = (0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.25, 4.25, 5.5, 7.0, 9.25)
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
#: Amplitude ratio between operating points kept within ``[1/R, R]`` in the whitening [1].
_RATIO_CLIP = 10.0


class Context:
    """One later recording read against one reference: whitening, anchors, deviances."""

    def __init__(
        self, twin, rm: ReferenceModel, data: OrderData, course: str | None = None
    ) -> None:
        rm, data = _common_orders(rm, data)
        ref = rm.reference
        self.twin, self.rm, self.data = twin, rm, data
        self.k = data.orders
        self.n = twin.params.n
        self.course = ref.course if course is None else course
        self.fwd: Forward = rm.forward if rm.forward is not None else twin.forward(self.k)
        self.omega = data.omega
        self.lower = np.array([0.0, 0.0, twin.params.p0])
        self.same_op = bool(same_operating_point(data.omega, ref.omega))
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
        self.load_sd = _load_split_sd(rm, self.course, pl.beta, self.same_op)
        self.phi0: float | None = None
        r2 = np.clip(
            np.abs(A1b / nonzero(rm.A0b)) ** 2,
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
        if self.load_sd and rm.load is not None:  # (a load_sd needs a load correction)
            # the course correction's response here, its split unknown in direction too:
            # a variance per coefficient (any direction), not only a column along dQ
            S = self.fwd.structure
            Om = self.k * self.omega
            Aq = S.load_response(Om, S.Z(Om, self.omega, 1.0), rm.load)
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
            dlog = with_gain_columns(J1 / nonzero(Ab)[:, :, None], self.twin.fit_gains)
            rel = m[:, :, None] * (dlog - self.rm.w[:, :, None] * self.rm.dlog0)
            C = m.shape[1]
            drift = np.zeros(m.shape + (C,), dtype=complex)
            drift[:, np.arange(C), np.arange(C)] = m * DRIFT_SD
            parts = [rel @ self.L, drift, (m * COMMON_SD)[:, :, None]]
            if self.load_sd and self.rm.load is not None:
                # the response to the course's correction dQ, scaled to its uncertainty
                Aq = self.fwd.structure.load_response(self.k * self.omega, Z, self.rm.load)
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
        cells, ts = self.cell(np.array([logf]))
        i, t = int(cells[0]), float(ts[0])
        if t < 1e-9:
            return self.anchor(i, change)[0]
        return (1 - t) * self.anchor(i, change)[0] + t * self.anchor(i + 1, change)[0]

    # ------------------------------------------------------------ deviances --
    def batch(
        self,
        settings: Sequence[tuple[float, dict[str, float] | None]],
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
        anchor_change: tuple[str, float] | None = None,
    ) -> np.ndarray:
        """``D`` at swash-plate ``log f`` values (and other elements' changes): the anchors'
        ``D`` interpolated, ``(1 - t) D_i + t D_(i+1)`` (``interpolate``), or each point's
        nearest anchor's; the anchors' columns with another element's ``anchor_change``
        (where that element changed much)."""
        logf = np.asarray(logf, dtype=float)
        changes = changes if changes is not None else [None] * logf.size
        cell, t = self.cell(logf)
        if not interpolate:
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


def _common_orders(rm: ReferenceModel, data: OrderData) -> tuple[ReferenceModel, OrderData]:
    """The reference and the recording restricted to the piston orders both have
    (``ValueError`` below two)."""
    ref = rm.reference
    if np.array_equal(data.orders, ref.orders):
        return rm, data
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
    return restrict(rm, common), data


def _load_split_sd(rm: ReferenceModel, course: str, beta: np.ndarray, same_op: bool) -> float:
    """The SD [1] of the course correction's factor ``c`` at the load ``beta`` (``Context``):
    the distance of ``p1 / p1_0`` to 1 and to ``dp / dp_0``, at least ``LOAD_SPLIT_FLOOR``
    (``LOAD_UNSEEN_DP`` for the theoretical course at another operating point); 0 without
    a correction of this course."""
    ref = rm.reference
    if rm.load is None or not np.any(rm.load) or course != ref.course:
        return 0.0
    r_p = beta[1] / ref.p1 if ref.p1 > 0 else 1.0
    r_d = beta[2] / ref.dp if (ref.dp > 0 and course == "real") else r_p
    floor = LOAD_SPLIT_FLOOR
    if not same_op and course != "real":
        # the theoretical course has no dp: a part of the correction that follows the
        # fluctuation (ringing, port ripple) moves unseen between operating points
        floor = LOAD_UNSEEN_DP
    return max(abs(1.0 - r_p), abs(r_d - r_p)) + floor


def same_operating_point(omega: float, omega0: float) -> bool:
    """Speeds within ``SAME_SPEED`` (relative): the load a recording was made at is read
    from it only under some hypothesis (a worn pump's fitted ``p1`` at ``f = 1`` moves), so
    the speed is what says that two recordings share an operating point."""
    return abs(math.log(omega / omega0)) < SAME_SPEED
