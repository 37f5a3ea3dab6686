"""The statistics of change since commissioning: the null, the allowance, the decision.

Used by ``models.change.ChangeDetector`` (which computes the features, ``ln`` levels of
orders and bands per segment, and the commissioning means and variances).

**The null, estimated from the commissioning recordings.** Feature ``j`` of segment ``s`` of
recording ``r`` is ``y_rsj = mu_j + b_rj + e_rsj``: segments scatter around their recording's
mean with the variance ``v_j`` they show (noise, speed wander, flow unsteadiness), the
variance of a segment mean inflated by the batch-means factor ``kappa >= 1`` of slow drift
(``features.batch_dispersion``); recordings of the unchanged machine differ by ``b_rj`` of
variance ``tau_j^2``, estimated (method of moments) from several commissioning recordings
and 0 with one. A later recording's mean differs from the commissioning mean by ``d_j`` of
variance ``se_j^2 = kappa v_new/S_new + tau^2 (1 + 1/R) + v_w mean(kappa_r/S_r) / R``
(Welch's two-sample form for one commissioning recording), with Satterthwaite's degrees of
freedom.

**The operating point.** A speed that differs from the commissioning speed moves every level
(forces and pressures of rotating machinery grow about as the speed squared: the affinity
laws): the null allows a bias ``|Delta_j| <= a = speed_exponent |ln(f / f_0)|`` in every
feature, and the p-value of feature ``j`` is the largest over that interval, ``P(|T| >=
(|d| - a) / se) `` at ``Delta = +-a`` with ``T`` Student's t.

**The decision.** ``change_p_value`` is Bonferroni's ``min(1, J min_j p_j)`` over the ``J``
features: a bound, whatever the dependence between features, on the probability that some
feature of an unchanged machine moves as far as the furthest one did; the recording is
``changed`` when it is at most ``false_alarm``. ``change_score`` is the
largest standardised change ``(|d_j| - a_j) / se_j``, ``changed_most`` the features with the
smallest p-values. What the null assumes (segments independent and about normal; a later
healthy recording no further from the commissioning recordings than they are from each
other, apart from the speed) is discussed in ``docs/monitor.md``.
"""

from __future__ import annotations

import numpy as np

__all__ = ["allowance_p_values", "welch_difference"]

#: Smallest standard error of a feature [ln units]: only keeps a noiseless (float-exact)
#: recording from dividing by zero; any recorded noise is far above it.
_SE_FLOOR = 1e-12


def welch_difference(
    y: np.ndarray,
    kappa: float,
    mean: np.ndarray,
    within_var: np.ndarray,
    between_var: np.ndarray,
    inv_segments: float,
    within_dof: float,
    R: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(d, se, nu)``: a recording's difference from the commissioning mean, and its error.

    Parameters
    ----------
    y : ndarray (S_new, J)
        The later recording's segment features [Np] (``ln`` levels).
    kappa : float
        Its batch-means dispersion ``>= 1`` [1] (``Signature.dispersion``).
    mean, within_var, between_var : ndarray (J,)
        The commissioning mean [Np], pooled within-recording variance and
        between-recording variance ``tau^2`` [Np^2].
    inv_segments : float
        Mean over the commissioning recordings of ``kappa_r / S_r`` [1].
    within_dof : float
        Degrees of freedom of ``within_var`` [1].
    R : int
        Commissioning recordings.

    Returns
    -------
    d : ndarray (J,)
        Mean difference [Np].
    se : ndarray (J,)
        Its standard error [Np] (the recording's segments, the commissioning recordings'
        own and their spread), at least ``_SE_FLOOR``.
    nu : ndarray (J,)
        Welch-Satterthwaite degrees of freedom [1].
    """
    S_n = y.shape[0]
    d = y.mean(axis=0) - mean
    a_new = kappa * y.var(axis=0, ddof=1) / S_n
    b_ref = within_var * inv_segments / R
    c_tau = between_var * (1 + 1 / R)
    se2 = a_new + b_ref + c_tau
    den = a_new**2 / max(S_n - 1, 1) + b_ref**2 / within_dof
    if R > 1:
        den = den + c_tau**2 / (R - 1)
    nu = np.where(den > 0, se2**2 / np.where(den > 0, den, 1.0), 1e6)
    se = np.maximum(np.sqrt(se2), _SE_FLOOR)
    return d, se, nu


def allowance_p_values(
    d: np.ndarray, se: np.ndarray, nu: np.ndarray, allow: float
) -> tuple[np.ndarray, np.ndarray]:
    """``(z, p)`` of each feature under the null with the speed allowance ``|Delta| <= a``.

    ``z = max(|d| - a, 0) / se`` [1]; ``p`` [1] the largest two-sided Student's t
    p-value over ``Delta`` in ``[-a, a]`` (at ``Delta = +-a``), capped at 1.
    """
    from scipy.special import stdtr  # Student's t CDF (scipy.stats costs seconds to import)

    z = np.maximum(np.abs(d) - allow, 0.0) / se
    p = np.minimum(stdtr(nu, -z) + stdtr(nu, -(np.abs(d) + allow) / se), 1.0)
    return z, p
