"""Least-squares machinery of the twin: start angle and load by projection, damped Gauss-Newton.

Notation (one recording): whitened data ``Y_ch = w_c y_ch`` (``w_c = sqrt(2) / s_c``, so that the
real and the imaginary part of each residual have unit variance), whitened bases ``P_hca =
w_c g_c A_hca`` (``a`` = the load basis 0: fixed, 1: ``p1``, 2: ``dp``), and the model
``e^{i k_h phi} sum_a beta_a P_hca`` with ``beta = (1, p1, dp)``.

Start angle and load (:func:`phase_and_load`). The cost ``||Y e^{-ik phi} - P beta||^2`` is
``||Y||^2 + beta^T G beta - 2 beta^T b(phi)`` with the phase-free Gram matrix ``G_ab = Re
sum conj(P_a) P_b`` and ``b_a(phi) = Re sum_h S_a(h) e^{-i k_h phi}``, ``S_a(h) = sum_c
conj(P_hca) Y_ch``. The orders are multiples of ``n``, so ``b(phi)`` is a Fourier series in
``psi = n phi`` (``phi`` is determined modulo one piston pitch ``2 pi / n``, which leaves every
piston order unchanged): one FFT gives it on a grid of ``psi``, ``p1`` and ``dp`` are solved
linearly at each grid point (variable projection, within the bounds ``p1 >= 0``,
``dp >= p0``) and the best point is refined by a bounded 1-D minimisation.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

#: Scale of ``p1``, ``dp`` in the solver's coordinates [Pa].
PRESSURE_SCALE = 1.0e6


@dataclass
class PhaseLoad:
    """Start angle ``phi`` [rad] (in ``[0, 2 pi / n)``), ``beta = (1, p1 [Pa], dp [Pa])``, the
    cost, ``zeta`` (the marginalised deviation at the optimum; empty without it) and
    ``log det(I + <J, J>)``."""

    phi: float
    beta: np.ndarray
    cost: float
    zeta: np.ndarray
    logdet: float = 0.0


class _BetaSolver:
    """``min_x x^T G_ff x - 2 x^T (b_f - G_f0)`` with ``x >= lower`` for many ``b`` at once.

    ``active`` marks the fitted load terms (index 0, the fixed term, never is). ``__call__(b)``
    with ``b`` (3, M) returns ``beta`` (M, 3) with ``beta[:, 0] = 1`` and the cost (M,)
    ``beta^T G beta - 2 beta^T b``. Candidates: the unconstrained solution, then, where it
    violates a bound, every subset of bounds held (at most 2 load terms: 3 more).
    """

    def __init__(self, G: np.ndarray, lower: np.ndarray, active: np.ndarray) -> None:
        self.G = G
        self.idx = np.flatnonzero(active)
        self.lo = lower[self.idx].astype(float)
        self.Gff = G[np.ix_(self.idx, self.idx)]
        self.Ginv = np.linalg.inv(self.Gff)
        q = self.idx.size
        self.subsets = []
        for mask in range(1, 1 << q):
            fixed = np.array([(mask >> i) & 1 for i in range(q)], dtype=bool)
            free = ~fixed
            inv = np.linalg.inv(self.Gff[np.ix_(free, free)]) if free.any() else None
            cross = self.Gff[np.ix_(free, fixed)] @ self.lo[fixed] if free.any() else None
            self.subsets.append((free, inv, cross))

    def __call__(self, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        idx, lo, Gff = self.idx, self.lo, self.Gff
        rhs = (b[idx] - self.G[idx, 0][:, None]).T  # (M, q)
        x = rhs @ self.Ginv  # Ginv symmetric
        ok = np.all(x >= lo, axis=1)
        if not ok.all():
            best = np.where(ok[:, None], x, np.nan)
            best_cost = np.where(
                ok, np.einsum("mi,ij,mj->m", x, Gff, x) - 2 * np.sum(x * rhs, axis=1), np.inf
            )
            for free, inv, cross in self.subsets:
                xc = np.broadcast_to(lo, x.shape).copy()
                if inv is not None:
                    xc[:, free] = (rhs[:, free] - cross[None, :]) @ inv
                okc = np.all(xc >= lo - 1e-12 * np.maximum(1.0, np.abs(lo)), axis=1)
                cost = np.einsum("mi,ij,mj->m", xc, Gff, xc) - 2 * np.sum(xc * rhs, axis=1)
                better = okc & (cost < best_cost)
                best[better], best_cost[better] = xc[better], cost[better]
            x = np.nan_to_num(best)
        beta = np.zeros((x.shape[0], 3))
        beta[:, 0] = 1.0
        beta[:, idx] = x
        total = np.einsum("ma,ab,mb->m", beta, self.G, beta) - 2 * np.einsum("ma,am->m", beta, b)
        return beta, total


def phase_and_load(
    P: np.ndarray,
    Y: np.ndarray,
    orders: np.ndarray,
    n: int,
    lower: np.ndarray,
    J: np.ndarray | None = None,
    grid: int = 8,
    refine: bool = True,
) -> PhaseLoad:
    """Start angle and load of one recording by projection (module docstring).

    Parameters
    ----------
    P : ndarray complex (H, C, 3)
        Whitened bases (gain included) [per N, per Pa, per Pa].
    Y : ndarray complex (C, H)
        Whitened data.
    orders : ndarray (H,)
        Piston orders ``k`` (multiples of ``n``).
    n : int
        Number of pistons.
    lower : ndarray (3,)
        Lower bounds of ``beta`` (entry 0 unused): ``(_, 0, p0)`` [Pa].
    J : ndarray complex (H, C, Z), optional
        Whitened derivatives of the model in ``zeta``, a deviation with prior ``N(0, I)``
        that is minimised out as well: the cost is then ``min_zeta ||Y e^{-ik phi} - P beta -
        J zeta||^2 + ||zeta||^2``. With ``S = I + <J, J> = L L^T``, ``q = L^-1 <J, Y e^{-ik phi}>``
        and ``R = L^-1 <J, P>`` it is ``||Y||^2 - |q|^2 - 2 beta^T (b - R^T q) + beta^T (G -
        R^T R) beta``: the same projection with a phase-dependent energy.
    grid : int
        Grid points per period of the highest order ``k / n`` in ``psi = n phi``.
    refine : bool
        Refine the best grid point by a bounded 1-D minimisation.
    """
    j = np.asarray(orders) // n
    H, C = Y.shape[1], Y.shape[0]
    Pf = P.reshape(H * C, 3)
    Pr = np.concatenate([Pf.real, Pf.imag])
    S = (np.conj(P) * Y.T[:, :, None]).sum(axis=1).T  # (3, H): sum_c conj(P_hca) Y_ch
    G = Pr.T @ Pr
    active = np.concatenate([[False], np.abs(np.diag(G))[1:] > 0])
    energy = float(np.sum(np.abs(Y) ** 2))
    logdet = 0.0
    if J is not None and J.shape[-1]:
        Z = J.shape[-1]
        Jf = J.reshape(H * C, Z)
        Jr = np.concatenate([Jf.real, Jf.imag])
        Lc = np.linalg.cholesky(np.eye(Z) + Jr.T @ Jr)
        logdet = 2.0 * float(np.sum(np.log(np.diag(Lc))))
        Sq = np.linalg.solve(Lc, (np.conj(J) * Y.T[:, :, None]).sum(axis=1).T)  # (Z, H)
        Rh = np.linalg.solve(Lc, Jr.T @ Pr)  # (Z, 3)
        G = G - Rh.T @ Rh
    else:
        Sq, Rh = np.zeros((0, H), dtype=complex), np.zeros((0, 3))
    M = 1 << max(6, int(math.ceil(math.log2(grid * (int(j.max()) + 1)))))
    both = np.concatenate([S, Sq])
    seq = np.zeros((both.shape[0], M), dtype=complex)
    np.add.at(seq, (slice(None), j), both)
    F = np.fft.fft(seq, axis=1).real  # <., Y e^{-ik phi}> at psi_m = 2 pi m / M

    solver = _BetaSolver(G, lower, active)

    def cost_of(Fm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        b, q = Fm[:3], Fm[3:]
        beta, c = solver(b - Rh.T @ q)
        return beta, energy - np.sum(q * q, axis=0) + c

    def F_at(psi: np.ndarray) -> np.ndarray:
        return (both @ np.exp(-1j * np.outer(j, psi))).real

    _, costs = cost_of(F)
    m0 = int(np.argmin(costs))
    step = 2 * math.pi / M
    psi = m0 * step
    if refine:
        # Parabolic steps: through the grid neighbours, then at 1/8 and 1/64 of the spacing
        # (the cost is a smooth trigonometric polynomial, locally quadratic at its minimum).
        best_cost, h = float(costs[m0]), step
        y = costs[[(m0 - 1) % M, m0, (m0 + 1) % M]]
        for _ in range(3):
            den = y[0] - 2 * y[1] + y[2]
            if not den > 0:
                break
            psi = psi + float(np.clip(0.5 * h * (y[0] - y[2]) / den, -h, h))
            h = h / 8
            y = cost_of(F_at(np.array([psi - h, psi, psi + h])))[1]
        if not y[1] <= best_cost:
            psi = m0 * step
    Fm = F_at(np.array([psi]))
    beta, cost = cost_of(Fm)
    beta = beta[0]
    zeta = np.zeros(0)
    if Sq.shape[0]:
        # zeta = S^-1 (<J, Y e^{-ik phi}> - <J, P> beta) = L^-T (q - R beta)
        zeta = np.linalg.solve(Lc.T, Fm[3:, 0] - Rh @ beta)
    return PhaseLoad(float(np.mod(psi, 2 * math.pi) / n), beta, float(cost[0]), zeta, logdet)


def lm(
    fun: Callable[[np.ndarray], np.ndarray],
    jac: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]],
    x0: np.ndarray,
    *,
    max_iter: int = 60,
    rtol: float = 1e-9,
    atol: float = 1e-3,
) -> tuple[np.ndarray, float, int]:
    """Levenberg-Marquardt on a residual vector in scaled coordinates.

    ``fun(x)`` returns the residual ``r``; ``jac(x)`` returns ``(r, J)``. The damping is
    Levenberg's (``lambda I``: every coordinate is scaled to its prior SD or a natural unit).
    Stops when a step lowers ``||r||^2`` by less than ``atol`` (whitened residuals: a change
    of the chi-square that no test can see; the parameters are then within ~0.03 posterior
    SDs of the optimum) or ``rtol`` relative, or after ``max_iter`` steps. Returns ``(x,
    ||r||^2, iterations)``.
    """
    x = np.asarray(x0, dtype=float).copy()
    r, J = jac(x)
    cost = float(r @ r)
    lam = 1e-3 * max(float(np.max(np.sum(J * J, axis=0))), 1e-12)
    it = 0
    for _ in range(max_iter):
        it += 1
        g = J.T @ r
        H = J.T @ J
        improved = False
        for _ in range(12):
            try:
                step = -np.linalg.solve(H + lam * np.eye(H.shape[0]), g)
            except np.linalg.LinAlgError:
                lam *= 10
                continue
            r_new = fun(x + step)
            c_new = float(r_new @ r_new)
            if np.isfinite(c_new) and c_new < cost:
                improved = True
                break
            lam *= 10
        if not improved:
            break
        x = x + step
        drop = cost - c_new
        cost = c_new
        lam = max(lam / 10, 1e-12)
        if drop < atol or drop < rtol * cost:
            break
        r, J = jac(x)
        cost = float(r @ r)
    return x, cost, it
