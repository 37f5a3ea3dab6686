"""What the recordings hold in principle: a Bayesian Cramer-Rao bound on the wear factor.

For the nominal pump at a mid operating point, the complex synchronous coefficients of
the piston orders 7 ... 196 at the seven channels are a function of ``log f`` (the
swash-plate wear factor), the 50 toleranced parameters of the unit (log-parameters,
prior SD ``tolerance / sqrt(3)``: the generator's uniform draw), ``p1`` and ``dp``
(prior SD of their uniform ranges) and the start angle (no prior). White noise of
SNR ``s`` per channel leaves each complex coefficient with variance ``4 sigma^2 / n``
(the exact synchronous average). The Fisher information of these data plus the prior
precision, inverted, bounds the variance of any unbiased estimate of ``log f``:
``sigma(f)``. With a baseline recording (the unit as commissioned, wear factor 1, at the
same operating point, or at another one with its own ``p1``, ``dp``), its coefficients
join the data with their own start angle.

The bound on grade accuracy: each grade's factors log-uniform in it, an estimate
``N(log f, sigma(f)^2)``, the probability that it falls in the same grade. Above twice
the limit factor the trajectories no longer change (the linearised bound diverges), and
an estimate there is taken as correct (``>= limit`` is then what any estimator reports).
``noiseless`` is computed with a 60 dB floor (what a model error of 0.1 % would leave).
It is a bound for the nominal unit only, and a local (linearised) one.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.stats import norm

CHANNELS = ("P1_x", "P2_x", "P3_x", "P4_y", "P5_y", "P6_y", "P7_z")
NOISELESS_FLOOR_DB = 60.0


def _coefficients(theta, log_f, p1, dp, phi, names, orders, omega):
    from simulate import (
        PumpParameters,
        assemble,
        consistent_geometry,
        harmonic_amplitudes,
        swash_plate_wear,
    )
    from simulate.points import channel_acceleration, channel_rows

    d = PumpParameters().to_dict()
    for nm, t in zip(names, theta, strict=True):
        d[nm] = d[nm] * math.exp(t)
    d.update(p1=p1, dp=dp, omega=omega)
    p = swash_plate_wear(consistent_geometry(PumpParameters.from_dict(d)), math.exp(log_f))
    X = harmonic_amplitudes(p, orders, course="real", system=assemble(p))
    return channel_acceleration(X, channel_rows(p, CHANNELS), orders, omega, phi)


def log_factor_sd(
    factor: float,
    snr_db: float,
    baseline: str | None = None,
    *,
    tolerance: float = 0.02,
    n_samples: int = 20000,
    omega: float = 155.0,
    p1: float = 6.5e6,
    dp: float = 0.6e6,
) -> float:
    """Bayesian CRB on ``log f`` [1] (module docstring); ``baseline``: None, same_op, other_op."""
    from simulate import PumpParameters
    from simulate.parameters import TOLERANCED

    names = [k for k in PumpParameters().to_dict() if k in TOLERANCED]
    orders = np.arange(7, 197, 7)
    nth = len(names)
    i_p1, i_dp, i_phi = 1 + nth, 2 + nth, 3 + nth

    def data(x):
        th = x[1 : 1 + nth]
        out = [
            _coefficients(
                th, x[0], x[i_p1] * 1e6, x[i_dp] * 1e6, x[i_phi], names, orders, omega
            ).ravel()
        ]
        if baseline == "same_op":
            out.append(
                _coefficients(
                    th, 0.0, x[i_p1] * 1e6, x[i_dp] * 1e6, x[i_phi + 1], names, orders, omega
                ).ravel()
            )
        elif baseline == "other_op":
            out.append(
                _coefficients(
                    th,
                    0.0,
                    x[i_phi + 2] * 1e6,
                    x[i_phi + 3] * 1e6,
                    x[i_phi + 1],
                    names,
                    orders,
                    omega * 1.03,
                ).ravel()
            )
        return np.concatenate(out)

    x0 = [math.log(factor), *np.zeros(nth), p1 / 1e6, dp / 1e6, 0.3]
    if baseline is not None:
        x0.append(1.1)
    if baseline == "other_op":
        x0 += [p1 / 1e6 * 0.9, dp / 1e6 * 1.2]
    x0 = np.asarray(x0, dtype=float)
    h = 1e-4
    J = np.stack(
        [(data(x0 + h * e) - data(x0 - h * e)) / (2 * h) for e in np.eye(x0.size)], axis=-1
    )
    A0 = _coefficients(np.zeros(nth), 0.0, p1, dp, 0.0, names, orders, omega)
    rms = np.sqrt(0.5 * np.sum(np.abs(A0) ** 2, axis=0))
    snr = min(snr_db, NOISELESS_FLOOR_DB)
    sd = 2 * rms * 10 ** (-snr / 20) / math.sqrt(n_samples)  # per complex coefficient
    w = np.tile(
        np.broadcast_to(1 / sd, (orders.size, len(CHANNELS))).ravel(),
        J.shape[0] // (orders.size * len(CHANNELS)),
    )
    Jw = J * w[:, None]
    fisher = 2 * np.real(Jw.conj().T @ Jw)  # var sd^2 / 2 per real part
    prior = np.zeros(x0.size)
    prior[1 : 1 + nth] = (math.sqrt(3) / tolerance) ** 2
    prior[i_p1], prior[i_dp] = 1 / 0.577**2, 1 / 0.115**2  # uniform 5.5-7.5, 0.4-0.8 MPa
    if baseline == "other_op":
        prior[i_phi + 2], prior[i_phi + 3] = 1 / 0.577**2, 1 / 0.115**2
    cov = np.linalg.inv(fisher + np.diag(prior))
    return float(math.sqrt(cov[0, 0]))


def accuracy_bound(
    snr_db: float,
    baseline: str | None = None,
    *,
    edges: tuple[float, ...] = (1.0, 2.0, 4.0, 8.0, 1e4),
    points: int = 6,
    tolerance: float = 0.02,
) -> float:
    """Grade accuracy an estimator at the bound would reach (module docstring)."""
    lo_edges = np.log(edges[:-1])
    hi_edges = np.log(edges[1:])
    limit = edges[-2]
    accs = []
    for lo, hi in zip(lo_edges, hi_edges, strict=True):
        top = min(hi, math.log(2 * limit))
        lf = np.linspace(lo, top, points + 2)[1:-1]
        p = []
        for v in lf:
            s = log_factor_sd(math.exp(v), snr_db, baseline, tolerance=tolerance)
            upper = 1.0 if hi >= math.log(edges[-1]) else norm.cdf((hi - v) / s)
            lower = norm.cdf((lo - v) / s) if lo > 0 else 0.0
            p.append(upper - lower)
        frac = (top - lo) / (hi - lo)  # the rest of the top grade counts as correct
        accs.append(frac * float(np.mean(p)) + (1 - frac))
    return float(np.mean(accs))
