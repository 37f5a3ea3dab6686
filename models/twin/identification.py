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

Reported (``WearEstimate``, ``models.twin.wear_estimate``): the posterior probability of every
hypothesis, the most probable (``element``) with its factor and 90 % interval; the swash
plate's ``factor`` (maximum likelihood) and 90 % likelihood-ratio ``interval`` under the most
probable hypothesis that has the swash plate free; the grade probabilities and ``P(f >=
limit_factor)``, averaged over the hypotheses (one that leaves the swash plate unchanged puts
it at ``f = 1``). The grade is reported only when the answer is ``none``,
``speed_fluctuation`` or involves the swash plate: when another element or a sensor changed,
no swash-plate grade is read off that change.

Consistency (``consistent``): at the answer's best fit the residual's ``chi^2`` in total,
per channel and per order band is within its ``1 - CONSISTENCY_ALPHA`` quantile (the tests
share the false-flag rate, Bonferroni) times ``1 + CONSISTENCY_ALLOWANCE`` (the noise
estimate's own uncertainty, the linearisation), the piston orders carry more than the noise
and the fitted ``p1`` is positive. A recording no hypothesis explains (another machine,
another fault, a moved sensor) fails it and gets no verdict from ``pipelines.score``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from scipy.special import chdtri
from threadpoolctl import threadpool_limits

from .context import Context
from .data import MIN_SYNCHRONOUS_POWER, OrderData, as_recording, order_data
from .hypotheses import (
    ELEMENT_RANGE,
    ELEMENTS,
    PRIORS,
    grade_density,
    log_evidence_1d,
    posterior,
    uniform_density,
)
from .profiles import (
    Profile,
    element_scan,
    joint_profile,
    lr_interval,
    mass,
    measurement_profiles,
    minimum,
    swash_profile,
)
from .reference import ReferenceModel, absolute
from .wear_estimate import WearEstimate

#: ``chi2_1`` quantile of the 90 % likelihood-ratio interval.
LR_90 = 2.705543454095404
#: False-flag rate of the consistency tests together [1].
CONSISTENCY_ALPHA = 1e-3
#: Allowance on the ``chi^2`` quantiles for the noise estimate's uncertainty [1].
CONSISTENCY_ALLOWANCE = 0.15
#: Order bands of the per-band consistency test.
N_BANDS = 4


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
    sig = as_recording(recording)
    missing = [c for c in twin.channels if c not in sig.channels]
    if missing:
        raise ValueError(
            f"{sig.source}: has fewer channels than the twin: missing "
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
        ctxs = [Context(twin, rm, data, c) for c in _courses(twin, rm)]
        ctx = min(ctxs, key=lambda c: c.first_cost)
        return _identify(twin, ctx, ctx.data, elements)


def _courses(twin, rm: ReferenceModel) -> list[str]:
    first = rm.reference.course
    return [first] + [c for c in twin.courses if c != first]


def _identify(twin, ctx: Context, data: OrderData, elements: bool) -> WearEstimate:
    top = math.log(twin.max_factor)
    edges = [(math.log(g.low), math.log(g.high)) for g in twin.grades]
    sw_density = grade_density(edges)
    R = math.log(ELEMENT_RANGE)
    el_density = uniform_density(-R, R)
    swash = swash_profile(ctx, top, sw_density)
    i0 = int(np.argmin(np.abs(swash.grid)))
    profiles: dict[str, Profile] = {"swash_plate": swash}
    profiles["none"] = Profile("none", -float(swash.D[i0]) / 2.0, swash.grid[:1], swash.D[:1], 0.0)
    if elements:
        for e in ELEMENTS:
            g, D, change = element_scan(ctx, e)
            p = Profile(e, log_evidence_1d(g, D, el_density), g, D, 0.0)
            p.element, p.best_logx = e, minimum(g, D)
            p.element_grid, p.element_D = g, D
            p.anchor_change = change
            profiles[e] = p
        # the joints in the order of their element's own fit, so that the bound on the
        # others (profiles.SKIP) is the best one's as early as possible
        joints: dict[str, Profile] = {}
        for e in sorted(ELEMENTS, key=lambda e: float(np.min(profiles[e].D))):
            bound = min(float(np.min(p.D)) for p in (*profiles.values(), *joints.values()))
            joints[e] = joint_profile(ctx, e, swash, top, sw_density, el_density, bound)
        profiles.update({f"swash_plate+{e}": joints[e] for e in ELEMENTS})
        measurement_profiles(ctx, profiles)
    log_ev = {name: p.log_evidence for name, p in profiles.items()}
    priors = dict(PRIORS) if elements else {"none": 0.5, "swash_plate": 0.5}
    if elements and data.tracked:
        log_ev["speed_fluctuation"] = log_ev["none"]
    post = posterior(log_ev, priors)
    if data.tracked and "speed_fluctuation" in post:
        post["speed_fluctuation"] += post["none"]
        post["none"] = 0.0
    answer = max(post, key=post.__getitem__)
    return _estimate(twin, ctx, data, profiles, post, answer, sw_density, edges)


def _estimate(twin, ctx, data, profiles, post, answer, sw_density, edges) -> WearEstimate:
    """The ``WearEstimate`` of the answer (module docstring)."""
    # the swash plate's profile: under the most probable hypothesis with the swash plate free
    swash_names = [h for h in profiles if h.startswith("swash_plate")]
    sw_name = max(swash_names, key=lambda h: post.get(h, 0.0))
    sw = profiles[sw_name]
    logf = minimum(sw.grid, sw.D)
    lo, hi = lr_interval(sw.grid, sw.D, LR_90)
    lim = twin.limit_factor
    probs, p_beyond = _grade_probabilities(twin, profiles, post, sw_density, edges)
    g_best = max(probs, key=probs.__getitem__)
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
    el_factor, el_interval, el_channel = _element_reading(answer, profiles, data, logf, lo, hi)
    if ctx.unreadable:
        consistent, why = False, ""
    warnings = _warnings(ctx, data, content, pl0, consistent, why, answer, post, swash_answer)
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


def _grade_probabilities(twin, profiles, post, sw_density, edges) -> tuple[dict[str, float], float]:
    """Every grade's probability and ``P(f >= limit_factor)``, averaged over the hypotheses
    (a hypothesis without the swash plate free is the healthy grade's)."""
    top = math.log(twin.max_factor)
    lim = twin.limit_factor
    grade_p = np.zeros(len(edges))
    p_beyond = 0.0
    for h, ph in post.items():
        if ph <= 0:
            continue
        if h.startswith("swash_plate"):
            prof = profiles[h]
            grade_p += ph * mass(prof.grid, prof.D, sw_density, edges)
            if lim:
                p_beyond += ph * float(
                    mass(prof.grid, prof.D, sw_density, [(math.log(lim), top + 1.0)])[0]
                )
        else:
            grade_p[0] += ph
            if lim is not None and lim <= 1.0:
                p_beyond += ph
    return {g.name: float(p) for g, p in zip(twin.grades, grade_p, strict=True)}, p_beyond


def _warnings(ctx, data, content, pl0, consistent, why, answer, post, swash_answer) -> list[str]:
    """What a reading says beside its numbers: an unreadable reference, no synchronous
    content, no positive load, an inconsistent fit, an uncertain speed, another change."""
    warnings = []
    if ctx.unreadable:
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
    return warnings


def _element_reading(answer, profiles, data, logf, lo, hi):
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
    x = minimum(g, D)
    a, b = lr_interval(g, D, LR_90)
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
