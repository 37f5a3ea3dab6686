"""Calibration: the MAP unit parameters of one pump from its as-commissioned recordings.

Unknowns (scaled so that one unit is one prior SD or a natural unit):

* ``xi_j = (u_j - u0_j) / sd_j`` for the free unit parameters, ``u = log|x|``, with the prior
  ``xi ~ N(0, 1)``: ``sd_j = tolerance / sqrt(3)`` (the SD of ``x (1 + tolerance U(-1, 1))``);
* ``gamma_c = log(g_c) / GAIN_SD`` per channel (sensor sensitivity), prior ``N(0, 1)``, when
  gains are fitted;
* per recording: the start angle ``phi`` [rad] and the load ``p1``, ``dp`` [MPa] (no prior;
  ``p1 >= 0``, ``dp >= p0``), and the pressure course (discrete: the one that fits best).

The cost is ``sum_r ||w (y_r - m_r)||^2 + ||xi||^2 + ||gamma||^2`` (whitened residuals, see
``models.twin.data``), minimised by Levenberg-Marquardt from the prior's centre, with the start
angle and load of each recording first found by projection (``models.twin.fit``). At the
minimum the Gauss-Newton Hessian ``H = J^T J`` gives the Laplace posterior ``H^-1``; its
``(xi, gamma)`` block, with the nuisance of every recording marginalised, is the twin's
posterior. The data part of the Jacobian with the nuisance directions projected out,
``J_perp``, has singular values ``s_i``: a direction with ``s_i > 1`` is determined by the data
(posterior SD ``~ 1/s_i`` prior SDs), one with ``s_i < 1`` by the prior.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .data import OrderData
from .fit import PRESSURE_SCALE, PhaseLoad, lm, phase_and_load
from .forward import Forward, UnitMap

#: Prior SD of a channel's log gain (sensor sensitivity tolerance) [1].
GAIN_SD = 0.05
#: Relative cost improvement for which a recording switches its pressure course [1].
COURSE_SWITCH = 1e-6
#: While iterating, derivative matrices are reused within this many prior SDs [1].
REUSE_SD = 1.0
#: Levenberg-Marquardt steps from each start before the best start is iterated to the end.
PROBE_ITERATIONS = 8


@dataclass
class RecordingState:
    """Nuisance of one recording: course, start angle [rad], ``beta = (1, p1, dp)`` [Pa]."""

    course: str
    phi: float
    beta: np.ndarray

    def active(self) -> np.ndarray:
        """Indices of the fitted load terms (``dp`` does not enter the theoretical course)."""
        return np.array([1, 2]) if self.course == "real" else np.array([1])


class Problem:
    """The calibration least-squares problem, ``x = [xi, gamma, (phi, p1, dp) per recording]``."""

    def __init__(
        self,
        unit: UnitMap,
        data: list[OrderData],
        prior_sd: np.ndarray,
        fit_gains: bool,
        model_error: float | np.ndarray,
        courses: tuple[str, ...],
        gyroscopic_sign: int = 1,
        wear: float = 1.0,
        load_correction: dict[str, np.ndarray] | None = None,
    ) -> None:
        self.unit = unit
        self.data = data
        self.gyroscopic_sign = int(gyroscopic_sign)
        #: The swash plate's factor of the recordings (1: as commissioned).
        self.wear = float(wear)
        #: Per course, a load correction per unit ``p1`` (H, 3) added to the model's course
        #: (``models.twin.reference.load_correction``; held fixed in the fit).
        self.load_correction = dict(load_correction or {})
        self.model_error = model_error
        self.prior_sd = np.asarray(prior_sd, dtype=float)
        self.J = len(unit.names)
        self.channels = data[0].channels
        self.Cg = len(self.channels) if fit_gains else 0
        #: The unit's coordinates ``[xi, gamma]`` at the head of ``x``.
        self.n_unit = self.J + self.Cg
        self.courses = courses
        self.orders = np.unique(np.concatenate([d.orders for d in data]))
        self.w = [math.sqrt(2.0) / d.sigma(model_error) for d in data]
        self.Y = [d.y * w for d, w in zip(data, self.w, strict=True)]
        self.p0 = unit.base.p0
        self.n = unit.base.n
        self.states: list[RecordingState] = []
        self._fwd: tuple[bytes, Forward] | None = None
        self._deriv: tuple[np.ndarray, Forward] | None = None
        self.exact = False

    # ------------------------------------------------------------------ layout --
    def u(self, x: np.ndarray) -> np.ndarray:
        return self.unit.u0 + self.prior_sd * x[: self.J]

    def log_gains(self, x: np.ndarray) -> np.ndarray:
        if not self.Cg:
            return np.zeros(len(self.channels))
        return GAIN_SD * x[self.J : self.n_unit]

    def slices(self) -> list[slice]:
        out, i = [], self.n_unit
        for s in self.states:
            size = 1 + s.active().size
            out.append(slice(i, i + size))
            i += size
        return out

    def pack(self, xi: np.ndarray, gamma: np.ndarray) -> np.ndarray:
        parts = [xi, gamma[: self.Cg]]
        for s in self.states:
            parts.append(np.concatenate([[s.phi], s.beta[s.active()] / PRESSURE_SCALE]))
        return np.concatenate(parts)

    def unpack(self, x: np.ndarray) -> list[RecordingState]:
        out = []
        for s, sl in zip(self.states, self.slices(), strict=True):
            beta = s.beta.copy()
            beta[s.active()] = x[sl][1:] * PRESSURE_SCALE
            out.append(RecordingState(s.course, float(x[sl][0]), beta))
        return out

    def forward(self, u: np.ndarray) -> Forward:
        """The model at ``u``. While iterating (``self.exact`` False) it reuses the derivative
        matrices of a point within ``REUSE_SD`` prior SDs: the residual stays exact, only the
        step direction is approximate; the final covariance is computed with exact ones."""
        key = np.asarray(u).tobytes()
        if self._fwd is None or self._fwd[0] != key:
            fwd = Forward(
                self.unit, u, self.channels, self.orders, self.courses, self.gyroscopic_sign
            )
            for course, dQ1 in self.load_correction.items():
                fwd = fwd.with_load_correction(course, dQ1)
            if (
                not self.exact
                and self._deriv is not None
                and np.max(np.abs(u - self._deriv[0]) / self.prior_sd) <= REUSE_SD
            ):
                fwd.reuse_derivatives(self._deriv[1])
            self._fwd = (key, fwd)
        return self._fwd[1]

    def _track(self, fwd: Forward) -> None:
        """Remember the last point whose derivatives were computed (not reused)."""
        if not fwd.reused:
            self._deriv = (fwd.u.copy(), fwd)

    # -------------------------------------------------------------- nuisance --
    def phase_load(self, fwd: Forward, r: int, course: str, log_g: np.ndarray) -> PhaseLoad:
        d = self.data[r]
        A, _, _ = fwd.basis(d.omega, self.wear, course, d.orders)
        P = A * (self.w[r].T * np.exp(log_g)[None, :])[:, :, None]
        return phase_and_load(P, self.Y[r], d.orders, self.n, np.array([0.0, 0.0, self.p0]))

    def init_states(self, x_unit: np.ndarray, assignment: tuple[str, ...] | None = None) -> None:
        """Course, start angle and load of every recording at the unit parameters ``x_unit``.

        ``assignment`` gives each recording's course; default the one that fits best there.
        """
        fwd = self.forward(self.u(x_unit))
        log_g = self.log_gains(x_unit)
        self.states = []
        for r in range(len(self.data)):
            options = self.courses if assignment is None else (assignment[r],)
            best = min(
                ((self.phase_load(fwd, r, c, log_g), c) for c in options), key=lambda t: t[0].cost
            )
            self.states.append(RecordingState(best[1], best[0].phi, best[0].beta))

    def switch_courses(self, x: np.ndarray) -> bool:
        """Give each recording the course that fits best at ``x``; True if any changed."""
        fwd = self.forward(self.u(x))
        log_g = self.log_gains(x)
        states = self.unpack(x)
        changed = False
        for r, s in enumerate(states):
            own = self.phase_load(fwd, r, s.course, log_g)
            for c in self.courses:
                if c == s.course:
                    continue
                other = self.phase_load(fwd, r, c, log_g)
                if other.cost < own.cost * (1 - COURSE_SWITCH):
                    states[r] = RecordingState(c, other.phi, other.beta)
                    own, changed = other, True
        if changed:
            self.states = states
        return changed

    # ----------------------------------------------------------- residuals --
    def _model(
        self, fwd: Forward, r: int, s: RecordingState, log_g: np.ndarray, with_jac: bool
    ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
        d = self.data[r]
        solved = fwd.basis(d.omega, self.wear, s.course, d.orders)
        A = solved[0]
        rot = np.exp(1j * d.orders * s.phi)[:, None]  # (H, 1)
        gw = self.w[r].T * np.exp(log_g)[None, :]  # (1, C)
        m = rot * gw * (A @ s.beta)  # whitened model (H, C)
        if not with_jac:
            return m, None, None
        Ju = fwd.jacobian(d.omega, self.wear, s.course, s.beta, d.orders, solved)
        Ju = (rot * gw)[:, :, None] * Ju * self.prior_sd[None, None, :]
        nuis = [1j * d.orders[:, None] * m]  # d/dphi
        for a in s.active():
            nuis.append(rot * gw * A[:, :, a] * PRESSURE_SCALE)
        return m, Ju, np.stack(nuis, axis=-1)

    def residual(self, x: np.ndarray) -> np.ndarray:
        try:
            fwd = self.forward(self.u(x))
        except ValueError:
            return np.full(1, np.inf)
        log_g = self.log_gains(x)
        parts = []
        for r, s in enumerate(self.unpack(x)):
            m, _, _ = self._model(fwd, r, s, log_g, False)
            res = (self.Y[r].T - m).ravel()
            parts += [res.real, res.imag]
        parts += [x[: self.n_unit]]
        return np.concatenate(parts)

    def jacobian(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Residual and its Jacobian (rows: data of each recording (real, imag), then priors)."""
        fwd = self.forward(self.u(x))
        log_g = self.log_gains(x)
        n_par = x.size
        rows_r, rows_J = [], []
        for r, (s, sl) in enumerate(zip(self.unpack(x), self.slices(), strict=True)):
            m, Ju, Jn = self._model(fwd, r, s, log_g, True)
            assert Ju is not None and Jn is not None  # with_jac=True returns both
            H, C = m.shape
            res = (self.Y[r].T - m).ravel()
            Jc = np.zeros((H * C, n_par), dtype=complex)
            Jc[:, : self.J] = -Ju.reshape(H * C, -1)
            if self.Cg:
                Jg = np.zeros((H, C, C), dtype=complex)
                Jg[:, np.arange(C), np.arange(C)] = m * GAIN_SD
                Jc[:, self.J : self.n_unit] = -Jg.reshape(H * C, C)
            Jc[:, sl] = -Jn.reshape(H * C, -1)
            rows_r += [res.real, res.imag]
            rows_J += [Jc.real, Jc.imag]
        self._track(fwd)
        prior = np.zeros((self.n_unit, n_par))
        prior[:, : self.n_unit] = np.eye(self.n_unit)
        rows_r.append(x[: self.n_unit])
        rows_J.append(prior)
        return np.concatenate(rows_r), np.vstack(rows_J)

    def exact_jacobian(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``jacobian`` with the derivatives computed at ``x`` (none reused): the posterior's.
        The problem computes exact derivatives from then on (``exact``)."""
        self.exact = True
        self._fwd = None
        return self.jacobian(x)

    def data_rows(self) -> list[np.ndarray]:
        """Row indices of the residual vector for each channel (all recordings)."""
        out: list[list[int]] = [[] for _ in self.channels]
        start = 0
        C = len(self.channels)
        for d in self.data:
            H = d.orders.size
            idx = np.arange(H * C).reshape(H, C)
            for c in range(C):
                out[c] += list(start + idx[:, c]) + list(start + H * C + idx[:, c])
            start += 2 * H * C
        return [np.array(o, dtype=int) for o in out]


@dataclass(frozen=True)
class Solution:
    """The MAP of a calibration and its Laplace posterior (see the module docstring)."""

    x: np.ndarray
    states: list[RecordingState]
    cost: float
    iterations: int
    covariance: np.ndarray  # (J + Cg, J + Cg) of (xi, gamma)
    chi2: np.ndarray  # (C,) chi^2 per channel
    dof: np.ndarray  # (C,) residual degrees of freedom per channel
    chi2_recording: np.ndarray  # (R,) chi^2 / dof per recording
    singular_values: np.ndarray
    directions: np.ndarray  # (J + Cg, q) right singular vectors of J_perp
    n_unit: int  # J + Cg: the unit's coordinates at the head of x

    @property
    def x_unit(self) -> np.ndarray:
        """The unit's coordinates ``[xi, gamma]`` (J + Cg,) of ``x`` [prior SDs]."""
        return self.x[: self.n_unit]


def sensitivity(problem: Problem, x: np.ndarray) -> np.ndarray:
    """Norm of each unit parameter's column of ``J_perp`` at ``x`` (prior-scaled) [1].

    How many noise SDs the whitened data move when the parameter moves by one prior SD,
    the start angles and loads refitted (to first order).
    """
    _, Jm = problem.jacobian(x)
    Jd, _ = _split(problem, Jm)
    Jperp = _project_out(Jd[:, : problem.J], Jd[:, problem.n_unit :])
    return np.sqrt(np.sum(Jperp**2, axis=0))


def _split(problem: Problem, Jm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    n_prior = problem.n_unit
    return Jm[:-n_prior], Jm[-n_prior:]


def _project_out(A: np.ndarray, N: np.ndarray) -> np.ndarray:
    if N.shape[1] == 0:
        return A
    Q, _ = np.linalg.qr(N)
    return A - Q @ (Q.T @ A)


def solve(
    problem: Problem,
    *,
    max_iter: int = 60,
    max_switches: int = 3,
    start: tuple[np.ndarray, list[RecordingState]] | None = None,
) -> Solution:
    """MAP by Levenberg-Marquardt from the prior centre, then the Laplace posterior.

    The pressure courses are discrete: the fit is run from the courses that fit best at the
    prior centre and from every recording on each course alone, each followed by switching
    any recording whose other course fits better; the lowest cost wins. ``start`` (unit
    coordinates ``[xi, gamma]`` and the recordings' states) replaces those starts by one.
    """
    n_unit = problem.n_unit
    x_unit = np.zeros(n_unit)
    problem.init_states(x_unit)
    starts = [tuple(s.course for s in problem.states)]
    starts += [(c,) * len(problem.data) for c in problem.courses]
    if start is not None:
        x_unit, states = start
        starts = [tuple(s.course for s in states)]
    total_it = 0

    def run(x: np.ndarray, iterations: int) -> tuple[np.ndarray, float]:
        nonlocal total_it
        cost = math.inf
        for _ in range(max_switches + 1):
            x, cost, it = lm(problem.residual, problem.jacobian, x, max_iter=iterations)
            total_it += it
            problem.states = problem.unpack(x)
            if not problem.switch_courses(x):
                break
            x = problem.pack(x[: problem.J], x[problem.J : n_unit])
        return x, cost

    tried = []
    for assignment in dict.fromkeys(starts):  # a few steps from each start ...
        if start is None:
            problem.init_states(x_unit, assignment)
        else:
            problem.states = [RecordingState(s.course, s.phi, s.beta.copy()) for s in states]
        x, cost = run(problem.pack(x_unit[: problem.J], x_unit[problem.J :]), PROBE_ITERATIONS)
        tried.append((cost, x, list(problem.states)))
    cost, x, problem.states = min(tried, key=lambda t: t[0])  # ... then the best to the end
    x, cost = run(x, max_iter)
    best = (x, cost, list(problem.states))
    x, _, problem.states = best
    states = problem.unpack(x)
    r, Jm = problem.exact_jacobian(x)
    cost = float(r @ r)
    Hm = Jm.T @ Jm
    cov_all = np.linalg.pinv(Hm, hermitian=True)
    cov = cov_all[:n_unit, :n_unit]
    Jd, _ = _split(problem, Jm)
    rd = r[: Jd.shape[0]]
    hat = np.einsum("ij,jk,ik->i", Jd, cov_all, Jd)  # leverage of each data row
    rows = problem.data_rows()
    chi2 = np.array([float(np.sum(rd[i] ** 2)) for i in rows])
    dof = np.array([max(float(i.size - np.sum(hat[i])), 1.0) for i in rows])
    per_rec: list[float] = []
    row = 0
    for d in problem.data:
        size = 2 * d.orders.size * len(problem.channels)
        sl = slice(row, row + size)
        per_rec.append(float(np.sum(rd[sl] ** 2) / max(size - np.sum(hat[sl]), 1.0)))
        row += size
    Jperp = _project_out(Jd[:, :n_unit], Jd[:, n_unit:])
    _, s, Vt = np.linalg.svd(Jperp, full_matrices=False)
    return Solution(x, states, cost, total_it, cov, chi2, dof, np.array(per_rec), s, Vt.T, n_unit)
