"""The pump as commissioned, kept by the twin: the reference every later recording is read against.

A real pump is never exactly the lumped model: its pressure course has another shape, its
structure couplings the model leaves out, its elements values the tolerance does not cover.
What such a difference does to the vibration is already there in the commissioning
recording, so the twin reads the *change since commissioning*, not the absolute response.

**Discrepancy.** For commissioning recording ``0`` (coefficients ``y0_ck``, noise SD ``s0_ck``)
and the calibrated model at its fitted state, ``m0_ck = g_c e^{i k phi0} (A0 beta0)_ck``, the
discrepancy of channel ``c`` at piston order ``k`` is the complex factor

    D_ck = 1 + w_ck (y0_ck / m0_ck - 1),   w_ck = max(0, 1 - SHRINK s0_ck^2 / |y0_ck - m0_ck|^2).

``w`` is an empirical-Bayes shrinkage per coefficient (the method-of-moments estimate of the
discrepancy's variance, ``|y0 - m0|^2 - s0^2``, divided by the total, thresholded at ``SHRINK``
noise variances): where the model explains the coefficient within its noise, ``D = 1`` and the
model's own smooth prediction is used; where it does not, ``D`` carries the pump's measured
difference from the model (``w -> 1``). Its posterior variance is ``w s0^2 / |m0|^2``.

**The pressure course first.** A course of another shape than the model's (another family,
port ripple) is a difference of the *load*, not of the structure: its effect on the
vibration changes with the structure (wear moves it), so a factor per channel measured at
commissioning would not carry over to a worn pump. Per piston order the three load sums
``dQ_k`` (3 complex numbers, against 7 channels) that explain the commissioning recording are
fitted first (``load_correction``), kept where they lower the order's ``chi^2`` by more than
``LOAD_CHI2``, and added to the model's course in proportion to ``p1`` (``Q1 + dQ / p1_0``); the
factor ``D`` is then measured against the corrected model and carries what the load cannot.

**Prediction of a later recording** (another wear state ``h``, another operating point):

    y_ck = G_c e^{i k phi} D_ck (A(h) beta)_ck + noise,

so where the later recording is at the commissioning operating point and nothing changed the
prediction is the commissioning recording itself (an exact reference); the model contributes
only the *relative* change ``A(h) beta / (A0 beta0)``. Its uncertainty from the calibrated
unit's remaining uncertainty follows in the same relative form: the derivative in the unit
parameters ``u`` is ``y_pred (d log m / du - w d log m0 / du)``, which vanishes at the
commissioning operating point and state.

**Moving the discrepancy to another operating point.** ``D`` was measured at the commissioning
speed and load. Where the model itself changes much between the two operating points (a
line that moves along a resonance, a load share that changes), a structural difference of the
pump changes there too; the prediction's variance gets ``(TRANSFER |D_ck - 1| (|Delta_ck| +
TRANSFER_MIN))^2`` relative, with ``Delta_ck`` the model's change of ``log m`` between the
operating points (its common level removed): zero where the model fits (``D = 1``), large where
both the discrepancy and the model's change are.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from simulate.harmonic import solve_dynamic
from simulate.points import channel_acceleration

if TYPE_CHECKING:
    from .forward import Forward

#: Shrinkage threshold of the discrepancy, in noise variances of the coefficient [1]: a
#: difference ``|y0 - m0|^2`` below ``SHRINK s0^2`` is taken for noise (``w = 0``). With
#: ``|y0 - m0|^2 / s0^2`` exponentially distributed for a model that fits, ``P(w > 0) = e^-5``
#: = 0.7 % of the coefficients carry a little of their noise into the reference.
SHRINK = 5.0
#: Scale of the discrepancy's change with the operating point (module docstring) [1].
TRANSFER = 1.0
#: Least relative change of the discrepancy away from the commissioning recording [1]: a
#: discrepancy is the model's error, which need not follow the model's own change.
TRANSFER_MIN = 0.1
#: ``chi^2`` reduction of an order above which its load correction is kept [1]: the 0.999
#: quantile of ``chi^2`` with 6 degrees of freedom (3 complex load sums).
LOAD_CHI2 = 22.46


def nonzero(x: np.ndarray) -> np.ndarray:
    """``x`` with entries of magnitude below the smallest normal float replaced by it: a
    denominator that never divides by zero."""
    tiny = np.finfo(float).tiny
    return np.where(np.abs(x) > tiny, x, tiny)


def with_gain_columns(dlog: np.ndarray, fit_gains: bool) -> np.ndarray:
    """``d log m`` (H, C, Z) with, where the twin fits channel gains, one column per channel's
    log gain (1 on its own channel, 0 elsewhere)."""
    if not fit_gains:
        return dlog
    H, C = dlog.shape[:2]
    Jg = np.zeros((H, C, C), dtype=complex)
    Jg[:, np.arange(C), np.arange(C)] = 1.0
    return np.concatenate([dlog, Jg], axis=2)


@dataclass(frozen=True, eq=False)
class Reference:
    """One commissioning recording as the twin keeps it.

    Attributes
    ----------
    name : str
    shaft_hz : float
        Shaft speed [Hz].
    course : str
        The pressure course it follows.
    start_angle : float
        Piston 1's shaft angle at the first sample [rad] (modulo ``2 pi / n``).
    p1, dp : float
        Fitted delivery pressure and fluctuation [Pa] (``dp`` 0 for the theoretical course).
    orders : ndarray (H,)
        Piston orders.
    y : ndarray complex (C, H)
        Coefficients [m/s^2].
    sd : ndarray (C, H)
        Noise SD of each coefficient [m/s^2].
    """

    name: str
    shaft_hz: float
    course: str
    start_angle: float
    p1: float
    dp: float
    orders: np.ndarray
    y: np.ndarray
    sd: np.ndarray

    @property
    def omega(self) -> float:
        """Shaft speed [rad/s]."""
        return 2 * math.pi * self.shaft_hz

    @property
    def beta(self) -> np.ndarray:
        """``(1, p1, dp)`` [1, Pa, Pa]."""
        return np.array([1.0, self.p1, self.dp])

    @classmethod
    def of(cls, data, state) -> Reference:
        """The reference of a commissioning recording: its order data (``OrderData``) and
        the state the calibration fitted to it (``RecordingState``)."""
        return cls(
            name=data.name,
            shaft_hz=float(data.shaft_hz),
            course=state.course,
            start_angle=float(state.phi),
            p1=float(state.beta[1]),
            dp=float(state.beta[2]) if state.course == "real" else 0.0,
            orders=np.asarray(data.orders),
            y=np.asarray(data.y),
            sd=np.asarray(data.sd),
        )

    def to_dict(self) -> dict:
        """The scalars (the arrays are saved apart)."""
        return {
            "name": self.name,
            "shaft_hz": self.shaft_hz,
            "course": self.course,
            "start_angle": self.start_angle,
            "p1": self.p1,
            "dp": self.dp,
        }


@dataclass(frozen=True, eq=False)
class ReferenceModel:
    """What the twin's model says of one ``Reference`` (module docstring); shapes (H, C).

    ``A0b``: the unrotated model ``A0 beta0`` before gain; ``m0`` the model of the recording
    (gain and start angle applied); ``D``, ``w``: the discrepancy and its weight; ``var_D``:
    its posterior variance (relative); ``dlog0`` (H, C, Z): ``d log m0`` in the twin's unit
    parameters and gains (the columns of ``Twin.scale_tril``); ``forward``: the model with the
    course's load correction ``load`` (``load_correction``), which later recordings use.
    """

    reference: Reference
    A0b: np.ndarray
    m0: np.ndarray
    D: np.ndarray
    w: np.ndarray
    var_D: np.ndarray
    dlog0: np.ndarray
    #: the twin's Forward with the load correction (None: the twin's own)
    forward: Forward | None = None
    load: np.ndarray | None = None  # the load correction dQ (H, 3) [N]
    share: float = 0.0  # of the recording's energy that the calibrated model does not explain


def load_correction(
    fwd,
    refs,
    log_gains: np.ndarray,
    p1_ref: float | None = None,
    wear: float = 1.0,
    model_error: float | np.ndarray = 1e-3,
) -> np.ndarray:
    """The pressure course's discrepancy (H, 3): the load-sum harmonics ``dQ_k`` at ``p1_ref``
    that, added to the model's (in proportion to each recording's ``p1``), explain the
    commissioning recordings of one course (module docstring).

    Per piston order, ``y_rk = e^{ik phi_r} g (W_rk (Q_rk + (p1_r / p1_ref) dQ_k))``, ``W_rk``
    (C, 3) the model's acceleration per unit load sum at recording ``r``'s speed: weighted
    least squares over the recordings (the coefficients' noise), kept where it lowers the
    order's chi^2 by more than ``LOAD_CHI2`` (zero elsewhere). ``refs``: one ``Reference`` or
    several at the same orders; ``p1_ref`` default the first's ``p1``; the noise is floored by
    ``model_error`` times each channel's RMS coefficient, as in the calibration's whitening.
    """
    refs = [refs] if isinstance(refs, Reference) else list(refs)
    p1_ref = refs[0].p1 if p1_ref is None else p1_ref
    k = refs[0].orders
    S = fwd.structure
    g = np.exp(log_gains)
    Ws, rs = [], []
    for ref in refs:
        Om = k * ref.omega
        Z = S.Z(Om, ref.omega, wear)
        X = solve_dynamic(Z, np.broadcast_to(2.0 * S.B, (k.size, 13, 3)), Om)  # per load sum
        W = np.moveaxis(channel_acceleration(np.moveaxis(X, -1, 0), S.T, k, ref.omega), 0, -1)
        Q = np.einsum("a,ahj->hj", ref.beta, fwd.loads[ref.course])  # (H, 3)
        rot = np.exp(1j * k * ref.start_angle)
        y = ref.y.T / (rot[:, None] * g[None, :])  # (H, C), unrotated, gains removed
        eps = np.reshape(np.asarray(model_error, dtype=float), (1, -1))
        rms = np.sqrt(np.mean(np.abs(ref.y) ** 2, axis=1))[None, :]
        s = np.sqrt(ref.sd.T**2 + (eps * rms) ** 2) / g[None, :]
        scale = ref.p1 / p1_ref if p1_ref > 0 else 1.0
        Ws.append(W * scale / s[:, :, None])
        rs.append((y - np.einsum("hcj,hj->hc", W, Q)) / s)
    W_all = np.concatenate(Ws, axis=1)  # (H, R C, 3)
    r_all = np.concatenate(rs, axis=1)  # (H, R C)
    out = np.zeros((k.size, 3), dtype=complex)
    for h in range(k.size):
        dq, *_ = np.linalg.lstsq(W_all[h], r_all[h], rcond=None)
        gain = float(np.sum(np.abs(r_all[h]) ** 2) - np.sum(np.abs(r_all[h] - W_all[h] @ dq) ** 2))
        if 2.0 * gain > LOAD_CHI2:  # whitened: each complex residual has variance s^2 / 2
            out[h] = dq
    return out


def discrepancy_share(twin, ref: Reference, fwd=None) -> float:
    """The share of ``ref``'s energy, beyond its noise, that ``twin``'s calibrated model alone
    (without the course correction) does not explain [1] (``ReferenceModel.share``)."""
    fwd = twin.forward(ref.orders) if fwd is None else fwd
    g = np.exp(twin.log_gains)
    rot = np.exp(1j * ref.orders * ref.start_angle)[:, None]
    y0 = ref.y.T
    plain = rot * g[None, :] * (fwd.basis(ref.omega, 1.0, ref.course, ref.orders)[0] @ ref.beta)
    excess = float(np.sum(np.abs(y0 - plain) ** 2 - ref.sd.T**2))
    return max(excess, 0.0) / max(float(np.sum(np.abs(y0) ** 2)), np.finfo(float).tiny)


def reference_model(twin, ref: Reference) -> ReferenceModel:
    """The discrepancy of ``ref`` against ``twin``'s calibrated model (module docstring)."""
    fwd = twin.forward(ref.orders)
    beta0 = ref.beta
    g = np.exp(twin.log_gains)
    rot = np.exp(1j * ref.orders * ref.start_angle)[:, None]
    y0 = ref.y.T
    s0 = ref.sd.T
    share = discrepancy_share(twin, ref, fwd)
    dQ = load_correction(fwd, ref, twin.log_gains, model_error=twin.model_error)
    if np.any(dQ) and ref.p1 > 0:
        fwd = fwd.with_load_correction(ref.course, dQ / ref.p1)
    A0, X0, Z0 = fwd.basis(ref.omega, 1.0, ref.course, ref.orders)
    A0b = A0 @ beta0
    m0 = rot * g[None, :] * A0b
    tiny = np.finfo(float).tiny
    diff2 = np.abs(y0 - m0) ** 2
    w = np.maximum(0.0, 1.0 - SHRINK * s0**2 / np.maximum(diff2, tiny))
    safe = nonzero(m0)
    D = 1.0 + w * (y0 / safe - 1.0)
    var_D = w * s0**2 / np.maximum(np.abs(safe) ** 2, tiny)
    J0 = fwd.jacobian(ref.omega, 1.0, ref.course, beta0, ref.orders, (A0, X0, Z0))
    dlog0 = with_gain_columns(J0 / nonzero(A0b)[:, :, None], twin.fit_gains)
    return ReferenceModel(ref, A0b, m0, D, w, var_D, dlog0, fwd, dQ, share)


def restrict(rm: ReferenceModel, orders: np.ndarray) -> ReferenceModel:
    """``rm`` at a subset of its piston orders (a later recording with fewer below Nyquist)."""
    ref = rm.reference
    rows = np.searchsorted(ref.orders, orders)
    if np.any(rows >= ref.orders.size) or np.any(
        ref.orders[np.minimum(rows, ref.orders.size - 1)] != orders
    ):
        raise ValueError("orders outside the reference's")
    sub = dataclasses.replace(ref, orders=ref.orders[rows], y=ref.y[:, rows], sd=ref.sd[:, rows])
    return ReferenceModel(
        sub,
        rm.A0b[rows],
        rm.m0[rows],
        rm.D[rows],
        rm.w[rows],
        rm.var_D[rows],
        rm.dlog0[rows],
        rm.forward,
        None if rm.load is None else rm.load[rows],
        rm.share,
    )


def absolute(rm: ReferenceModel) -> ReferenceModel:
    """``rm`` without its discrepancy (``D = 1``, ``w = 0``): the calibrated model alone."""
    zero = np.zeros_like(rm.w)
    return ReferenceModel(
        rm.reference, rm.A0b, rm.m0, np.ones_like(rm.D), zero, zero, rm.dlog0, None, None, 0.0
    )


def transfer_variance(rm: ReferenceModel, A1b: np.ndarray) -> np.ndarray:
    """Relative variance (H, C) of moving the discrepancy to the operating point whose
    unrotated model is ``A1b`` (module docstring)."""
    tiny = np.finfo(float).tiny
    lr = np.log(nonzero(A1b) / nonzero(rm.A0b))
    wt = np.abs(rm.A0b) ** 2
    common = np.sum(lr * wt) / max(float(np.sum(wt)), tiny)
    delta = np.abs(lr - common) + TRANSFER_MIN
    return (TRANSFER * np.abs(rm.D - 1.0) * delta) ** 2
