"""Cylinder pressure courses (Fig. 4 of [1]) and their exact Fourier series.

The paper draws, but does not print, the pressure course in a cylinder port as
a periodic function of the piston angle ``alpha`` (Fig. 4a: theoretical, Fig. 4b:
approximation of the real course). The shapes used here are documented choices,
each a field of ``PumpParameters``:

* Delivery begins at ``alpha = delivery_start`` (default -90 deg) and lasts half
  a revolution (``|alpha| < 90 deg``); suction fills the other half.
* Each dead-centre transition is a linear ramp ``ramp_width`` wide (default
  10 deg), centred on the dead centre.
* ``"theoretical"``: ``p0`` on suction, ``p1`` on delivery.
* ``"real"`` (continuous): the rising ramp runs from the value the suction
  segment ended on to ``p1 + dp``; then ``p = p1 + dp exp(-x/ring_decay)
  cos(2 pi x/ring_period)``, ``x`` the shaft angle since the ramp ended; the
  falling ramp runs to ``p0 - a`` with ``a = min(dp, p0)`` (no negative
  absolute pressure); then ``p = p0 - a exp(-x/ring_decay) cos(2 pi x/ring_period)``.
* ``"ported"`` (not in the paper; a world for testing estimators, ``ALL_COURSES``):
  the transitions are raised-cosine ramps ``ramp_width`` wide (the S-shaped
  pre-compression of a silencing groove, smooth at both ends) and the delivery
  plateau carries the port-plate ripple at the pump's own piston-passing order,
  ``p = p1 + dp cos(n x)``, ``x`` the piston angle since the rising ramp ended (the
  delivery port's pressure pulsates n times per revolution, the same for every
  piston on delivery); the rising ramp runs from ``p0`` to ``p1 + dp``, the falling
  one from the value the plateau ended on to ``p0``; suction is flat at ``p0``. It
  reads ``p0``, ``p1``, ``dp``, ``n``, ``ramp_width``, ``delivery_start`` (not the
  ringing fields). The twin's model does not contain it: ``COURSES`` stays the two
  courses of Fig. 4.

Every segment is a sum of terms ``(c0 + c1 x) exp(s x)``, so the Fourier
coefficients are evaluated in closed form (no sampling error).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from .parameters import PumpParameters

#: The pressure courses of Fig. 4 of [1] (the set the twin knows).
COURSES = ("theoretical", "real")
#: Every course this module computes: Fig. 4's and the ``"ported"`` world (the generator's).
ALL_COURSES = (*COURSES, "ported")


def piston_orders(n: int, harmonics: int, *, mean: bool = False) -> np.ndarray:
    """The shaft orders of the pistons' load up to ``harmonics`` [1]: ``k = n, 2n, ...``.

    ``n`` identical pistons evenly spaced around the shaft load the body only at multiples
    of ``n`` (every other order of the summed courses cancels, ``load_sum_harmonics``);
    ``mean=True`` adds the static load, order 0, first.
    """
    return np.arange(0 if mean else n, harmonics + 1, n)


#: ``PumpParameters`` fields that shape a course (besides the pressures and ``n``) [rad].
SHAPE_FIELDS = ("ramp_width", "delivery_start", "ring_decay", "ring_period")


class CourseShape(Protocol):
    """What the course functions read of their parameters: ``PumpParameters`` or the cached
    core's ``_CourseParams`` (the ``_COURSE_FIELDS``)."""

    @property
    def n(self) -> int: ...
    @property
    def A(self) -> float: ...
    @property
    def p0(self) -> float: ...
    @property
    def p1(self) -> float: ...
    @property
    def dp(self) -> float: ...
    @property
    def ramp_width(self) -> float: ...
    @property
    def delivery_start(self) -> float: ...
    @property
    def ring_decay(self) -> float: ...
    @property
    def ring_period(self) -> float: ...


@dataclass(frozen=True)
class _Term:
    """``(c0 + c1 x) exp(s x)`` on ``x`` in ``[0, length)`` starting at phase ``u0``."""

    u0: float
    length: float
    c0: complex
    c1: complex
    s: complex


def _check_course(course: str) -> None:
    if course not in ALL_COURSES:
        raise ValueError(f"course must be one of {ALL_COURSES}, got {course!r}")


def _segments(params: CourseShape, course: str, a: float | None = None) -> list[_Term]:
    """The course as terms in the phase ``u = alpha - delivery_start + ramp_width/2``.

    ``a``: the real course's undershoot below ``p0`` [Pa], default ``min(dp, p0)``; every
    coefficient is linear in ``(p0, p1, dp, a)`` (``load_sum_basis``).
    """
    _check_course(course)
    w = params.ramp_width
    p0, p1, dp = params.p0, params.p1, params.dp
    L_del = math.pi - w  # length of the delivery plateau and of the suction segment
    if course == "theoretical":
        return [
            _Term(0.0, w, p0, (p1 - p0) / w, 0.0),
            _Term(w, L_del, p1, 0.0, 0.0),
            _Term(math.pi, w, p1, (p0 - p1) / w, 0.0),
            _Term(math.pi + w, L_del, p0, 0.0, 0.0),
        ]
    if course == "ported":
        return _ported(params, w, L_del)
    a = min(dp, p0) if a is None else a
    tau, per = params.ring_decay, params.ring_period
    s_plus = complex(-1.0 / tau, 2.0 * math.pi / per)
    s_minus = s_plus.conjugate()

    def ring(x: float) -> float:
        return math.exp(-x / tau) * math.cos(2.0 * math.pi * x / per)

    suction_end = p0 - a * ring(L_del)
    delivery_end = p1 + dp * ring(L_del)
    return [
        _Term(0.0, w, suction_end, (p1 + dp - suction_end) / w, 0.0),
        _Term(w, L_del, p1, 0.0, 0.0),
        _Term(w, L_del, dp / 2, 0.0, s_plus),
        _Term(w, L_del, dp / 2, 0.0, s_minus),
        _Term(math.pi, w, delivery_end, (p0 - a - delivery_end) / w, 0.0),
        _Term(math.pi + w, L_del, p0, 0.0, 0.0),
        _Term(math.pi + w, L_del, -a / 2, 0.0, s_plus),
        _Term(math.pi + w, L_del, -a / 2, 0.0, s_minus),
    ]


def _raised_cosine(u0: float, w: float, start: float, end: float) -> list[_Term]:
    """``start + (end - start) (1 - cos(pi x / w)) / 2`` on ``[0, w)`` as three terms."""
    s = complex(0.0, math.pi / w)
    quarter = (end - start) / 4
    return [
        _Term(u0, w, (start + end) / 2, 0.0, 0.0),
        _Term(u0, w, -quarter, 0.0, s),
        _Term(u0, w, -quarter, 0.0, s.conjugate()),
    ]


def _ported(params: CourseShape, w: float, L_del: float) -> list[_Term]:
    """The ``"ported"`` course: raised-cosine ramps, port ripple ``dp cos(n x)`` on delivery."""
    p0, p1, dp = params.p0, params.p1, params.dp
    s_n = complex(0.0, float(params.n))
    delivery_end = p1 + dp * math.cos(params.n * L_del)
    return [
        *_raised_cosine(0.0, w, p0, p1 + dp),
        _Term(w, L_del, p1, 0.0, 0.0),
        _Term(w, L_del, dp / 2, 0.0, s_n),
        _Term(w, L_del, dp / 2, 0.0, s_n.conjugate()),
        *_raised_cosine(math.pi, w, delivery_end, p0),
        _Term(math.pi + w, L_del, p0, 0.0, 0.0),
    ]


def _phase0(params: CourseShape) -> float:
    """Piston angle at which the rising ramp starts (phase ``u = 0``)."""
    return params.delivery_start - params.ramp_width / 2


def pressure_course(alpha: np.ndarray, params: PumpParameters, course: str = "real") -> np.ndarray:
    """Cylinder pressure [Pa] at piston angle ``alpha`` [rad] (Fig. 4 of [1]).

    Parameters
    ----------
    alpha : array_like
        Piston angle [rad], any real values (the course is 2 pi periodic).
    params : PumpParameters
        Supplies ``p0``, ``p1``, ``dp`` [Pa] and the shape fields
        ``ramp_width``, ``delivery_start``, ``ring_decay``, ``ring_period`` [rad].
    course : {"real", "theoretical", "ported"}
        Fig. 4b (approximation of the real course), Fig. 4a, or the ``"ported"``
        world (see the module docstring).

    Returns
    -------
    numpy.ndarray
        Pressure [Pa], same shape as ``alpha``.
    """
    alpha = np.asarray(alpha, dtype=float)
    u = np.mod(alpha - _phase0(params), 2.0 * math.pi)
    terms = _segments(params, course)
    starts = sorted({term.u0 for term in terms})
    # Each phase belongs to exactly one segment (the last one closes the revolution), so
    # round-off at a boundary cannot leave a sample outside every segment.
    seg = np.clip(np.searchsorted(starts, u, side="right") - 1, 0, len(starts) - 1)
    out = np.zeros_like(u)
    for term in terms:
        mask = seg == starts.index(term.u0)
        xm = u[mask] - term.u0
        out[mask] += np.real((term.c0 + term.c1 * xm) * np.exp(term.s * xm))
    return out


def _integral(z: np.ndarray, L: float, power: int) -> np.ndarray:
    """``int_0^L x**power exp(z x) dx`` for power 0 or 1, exact also at z = 0."""
    z = np.asarray(z, dtype=complex)
    small = np.abs(z) * L < 1e-6
    zs = np.where(small, 1.0, z)
    e = np.exp(zs * L)
    if power == 0:
        exact = (e - 1.0) / zs
        series = L + z * L**2 / 2 + z**2 * L**3 / 6
    else:
        exact = L * e / zs - (e - 1.0) / zs**2
        series = L**2 / 2 + z * L**3 / 3 + z**2 * L**4 / 8
    return np.where(small, series, exact)


def pressure_fourier(
    params: CourseShape, orders: np.ndarray, course: str = "real", *, a: float | None = None
) -> np.ndarray:
    """Complex Fourier coefficients ``c_m`` [Pa] of the pressure course, exact.

    ``p(alpha) = sum_m c_m exp(i m alpha)`` over all integers ``m``, with
    ``c_{-m} = conj(c_m)``; ``c_m = (1/2pi) int_0^{2pi} p(alpha) exp(-i m alpha) d alpha``.

    Parameters
    ----------
    params : PumpParameters (or any ``CourseShape``)
    orders : array_like of int
        The orders ``m`` (any sign).
    course : {"real", "theoretical", "ported"}
    a : float, optional
        The real course's undershoot below ``p0`` [Pa]; default ``min(dp, p0)`` (the module
        docstring).

    Returns
    -------
    numpy.ndarray
        Complex coefficients [Pa], one per order.
    """
    m = np.asarray(orders, dtype=float)
    total = np.zeros(m.shape, dtype=complex)
    for term in _segments(params, course, a):
        z = term.s - 1j * m
        integral = term.c0 * _integral(z, term.length, 0) + term.c1 * _integral(z, term.length, 1)
        total += integral * np.exp(-1j * m * term.u0)
    return total * np.exp(-1j * m * _phase0(params)) / (2.0 * math.pi)


def load_sums(t: np.ndarray, params: PumpParameters, course: str = "real") -> np.ndarray:
    """The three piston-force sums that drive eqs. (8)-(13) of [1], evaluated directly.

    Returns an array of shape ``(len(t), 3)`` with columns ``sum F_i``,
    ``sum F_i cos alpha_i`` and ``sum F_i sin alpha_i`` [N], where
    ``F_i = A p(alpha_i)`` and ``alpha_i = omega t + (i - 1) 2 pi / n``.
    """
    t = np.atleast_1d(np.asarray(t, dtype=float))
    i = np.arange(params.n)
    alpha = params.omega * t[:, None] + i[None, :] * (2.0 * math.pi / params.n)
    F = params.A * pressure_course(alpha, params, course)
    return np.stack(
        [F.sum(axis=1), (F * np.cos(alpha)).sum(axis=1), (F * np.sin(alpha)).sum(axis=1)], axis=1
    )


def load_sum_harmonics(
    params: PumpParameters, orders: np.ndarray, course: str = "real"
) -> np.ndarray:
    """One-sided complex harmonics of the three load sums at shaft orders ``orders``.

    With identical pistons ``sum_i F_i(t) = n A sum_{m = 0 mod n} c_m exp(i m omega t)``,
    and ``p cos(alpha)``, ``p sin(alpha)`` have coefficients ``(c_{m-1} + c_{m+1})/2``
    and ``(c_{m-1} - c_{m+1})/(2i)``. Orders that are not multiples of ``n`` vanish
    exactly. Returns an array ``(len(orders), 3)`` [N] such that each load sum is
    ``S(t) = S_0 + sum_{k>0} 2 Re(S_k exp(i k omega t))``.
    """
    k = tuple(int(v) for v in np.atleast_1d(np.asarray(orders, dtype=int)))
    shape = tuple(getattr(params, f) for f in _COURSE_FIELDS)
    return _load_sum_harmonics(shape, k, course).copy()


def load_sum_basis(params: PumpParameters, orders: np.ndarray, course: str = "real") -> np.ndarray:
    """The load-sum harmonics as ``Q = Q0 + p1 Q1 + dp Q2``, exactly: (3, H, 3) [N, N/Pa, N/Pa].

    Every course is linear in ``p0``, ``p1``, ``dp`` and the real course's undershoot
    ``a = min(dp, p0)`` (module docstring), and so are its Fourier coefficients: with
    ``a = p0``, the real course's for ``dp >= p0``, ``Q0`` are the harmonics at ``p1 = dp =
    0`` and ``Q1``, ``Q2`` those of ``p1 = 1`` and ``dp = 1`` alone [N/Pa]. The theoretical
    course does not read ``dp`` (``Q2 = 0``); the ``"ported"`` one is affine everywhere.
    ``load_sum_harmonics(params)`` is ``Q0 + params.p1 Q1 + params.dp Q2`` to round-off where
    ``params.dp >= params.p0`` (or the course is not the real one).
    """
    _check_course(course)
    k = tuple(int(v) for v in np.atleast_1d(np.asarray(orders, dtype=int)))
    shape = dict(zip(_COURSE_FIELDS, (getattr(params, f) for f in _COURSE_FIELDS), strict=True))
    parts = []
    for p0, p1, dp in ((params.p0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)):
        values = tuple((shape | {"p0": p0, "p1": p1, "dp": dp})[f] for f in _COURSE_FIELDS)
        parts.append(_load_sum_harmonics(values, k, course, p0))
    return np.stack(parts)


#: The fields that determine the pressure course and the load sums.
_COURSE_FIELDS = (
    "n",
    "A",
    "p0",
    "p1",
    "dp",
    "ramp_width",
    "delivery_start",
    "ring_decay",
    "ring_period",
)


@functools.lru_cache(maxsize=64)
def _load_sum_harmonics(
    shape: tuple, orders: tuple[int, ...], course: str, a: float | None = None
) -> np.ndarray:
    """Cached core of ``load_sum_harmonics`` (recordings of one operating point share it);
    ``a`` as in ``pressure_fourier``."""
    params = _CourseParams(**dict(zip(_COURSE_FIELDS, shape, strict=True)))
    k = np.asarray(orders, dtype=int)
    c = pressure_fourier(params, k, course, a=a)
    c_lo = pressure_fourier(params, k - 1, course, a=a)
    c_hi = pressure_fourier(params, k + 1, course, a=a)
    keep = (k % params.n == 0).astype(float)
    scale = params.n * params.A * keep
    out = np.stack([c * scale, (c_lo + c_hi) / 2 * scale, (c_lo - c_hi) / 2j * scale], axis=1)
    out.setflags(write=False)
    return out


@dataclass(frozen=True)
class _CourseParams:
    """The pressure-course fields of ``PumpParameters`` (duck-typed for the functions above)."""

    n: int
    A: float
    p0: float
    p1: float
    dp: float
    ramp_width: float
    delivery_start: float
    ring_decay: float
    ring_period: float
