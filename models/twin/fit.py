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
from scipy.linalg import solve_triangular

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


def _beta_solve(
    G: np.ndarray, b: np.ndarray, lower: np.ndarray, idx: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """``min beta^T G beta - 2 beta^T b`` over ``beta = (1, x)``, ``x >= lower[idx]``, batched.

    ``G`` (B, 3, 3), ``b`` (B, 3, M); ``idx`` the fitted load terms (index 0, the fixed
    term, never is). Returns ``beta`` (B, M, 3) and the cost (B, M). The problem is a convex
    quadratic with lower bounds on at most two variables: its minimum is the best feasible
    one of the solutions with each subset of the bounds held (the unconstrained one among
    them), all computed at once.
    """
    B, _, M = b.shape
    q = idx.size
    if q > 2:
        raise ValueError("at most two load terms are fitted")
    lo = lower[idx].astype(float)
    Gff = G[:, idx][:, :, idx]  # (B, q, q)
    rhs = b[:, idx, :] - G[:, idx, 0][:, :, None]  # (B, q, M)
    tol = 1e-12 * np.maximum(1.0, np.abs(lo))
    best_x = np.zeros((B, q, M))
    best_cost = np.full((B, M), np.inf)
    for mask in range(1 << q):
        held = np.array([(mask >> i) & 1 for i in range(q)], dtype=bool)
        free = np.flatnonzero(~held)
        x = np.broadcast_to(lo[None, :, None], (B, q, M)).copy()
        if free.size:
            Gh = Gff[:, :, held] @ lo[held] if held.any() else np.zeros((B, q))
            r = rhs[:, free, :] - Gh[:, free, None]
            if free.size == 1:  # closed-form 1 x 1 and 2 x 2 solves (q <= 2)
                a = free[0]
                x[:, a, :] = r[:, 0, :] / Gff[:, a, a][:, None]
            else:
                a, c = free
                g11, g12, g22 = Gff[:, a, a], Gff[:, a, c], Gff[:, c, c]
                det = (g11 * g22 - g12 * g12)[:, None]
                x[:, a, :] = (g22[:, None] * r[:, 0, :] - g12[:, None] * r[:, 1, :]) / det
                x[:, c, :] = (g11[:, None] * r[:, 1, :] - g12[:, None] * r[:, 0, :]) / det
        ok = np.all(x >= (lo - tol)[None, :, None], axis=1)
        cost = np.sum(x * (np.matmul(Gff, x) - 2 * rhs), axis=1)
        better = ok & (cost < best_cost)
        best_cost = np.where(better, cost, best_cost)
        best_x = np.where(better[:, None, :], x, best_x)
    beta = np.zeros((B, M, 3))
    beta[:, :, 0] = 1.0
    beta[:, :, idx] = np.swapaxes(best_x, 1, 2)
    bt = np.swapaxes(beta, 1, 2)  # (B, 3, M)
    total = np.sum(bt * (np.matmul(G, bt) - 2 * b), axis=1)
    return beta, total


@dataclass
class PhaseLoads:
    """:func:`phase_and_load_batch` for ``B`` bases: arrays ``phi`` (B,), ``beta`` (B, 3),
    ``cost`` (B,), ``zeta`` (B, Z) and the shared ``logdet``."""

    phi: np.ndarray
    beta: np.ndarray
    cost: np.ndarray
    zeta: np.ndarray
    logdet: float = 0.0

    def __getitem__(self, i: int) -> PhaseLoad:
        return PhaseLoad(
            float(self.phi[i]), self.beta[i], float(self.cost[i]), self.zeta[i], self.logdet
        )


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
    return phase_and_load_batch(P[None], Y, orders, n, lower, J, grid, refine)[0]


def phase_and_load_batch(
    P: np.ndarray,
    Y: np.ndarray,
    orders: np.ndarray,
    n: int,
    lower: np.ndarray,
    J: np.ndarray | None = None,
    grid: int = 8,
    refine: bool = True,
    phi0: float | None = None,
) -> PhaseLoads:
    """:func:`phase_and_load` for ``B`` sets of bases ``P`` (B, H, C, 3) against the same data
    ``Y`` and the same marginalised columns ``J``, computed together.

    ``phi0``: a start angle known to lie in the basin of the minimum (that of a neighbouring
    hypothesis of the same recording): the grid search is skipped and the parabolic
    refinement starts there."""
    P = np.asarray(P)
    B, H, C, _ = P.shape
    j = np.asarray(orders) // n
    Pr = np.concatenate([P.real, P.imag], axis=2).reshape(B, 2 * H * C, 3)
    S = np.swapaxes((np.conj(P) * Y.T[None, :, :, None]).sum(axis=2), 1, 2)  # (B, 3, H)
    G = np.matmul(np.swapaxes(Pr, 1, 2), Pr)
    idx = np.flatnonzero(np.abs(np.diagonal(G[0]))[1:] > 0) + 1
    energy = float(np.sum(np.abs(Y) ** 2))
    G, Lc, logdet, Sq, Rh = _marginalised(G, Pr, Y, J)
    M = 1 << max(6, int(math.ceil(math.log2(grid * (int(j.max()) + 1)))))
    RhT = np.swapaxes(Rh, 1, 2)  # (B, 3, Z)

    def cost_of(Fs: np.ndarray, Fq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        # Fs (B, 3, K); Fq (Z, K) shared by every b, or (B, Z, K)
        b = Fs - np.matmul(RhT, Fq)
        beta, c = _beta_solve(G, b, lower, idx)
        return beta, energy - np.sum(Fq * Fq, axis=-2) + c

    def F_at(psi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        E = np.exp(-1j * j[None, :, None] * psi[:, None, :])  # (B, H, K)
        return np.matmul(S, E).real, np.matmul(Sq[None], E).real

    step = 2 * math.pi / M
    if phi0 is None:
        seqS = np.zeros((B, 3, M), dtype=complex)
        # numpy's stub types `indices` as integer arrays only, not a tuple index with slices
        np.add.at(seqS, (slice(None), slice(None), j), S)  # type: ignore[arg-type]
        FS = np.fft.fft(seqS, axis=2).real  # <., Y e^{-ik phi}> at psi_m = 2 pi m / M
        seqQ = np.zeros((Sq.shape[0], M), dtype=complex)
        np.add.at(seqQ, (slice(None), j), Sq)  # type: ignore[arg-type]  # (same stub)
        FQ = np.fft.fft(seqQ, axis=1).real  # (Z, M), shared by every b
        _, costs = cost_of(FS, FQ)
        m0 = np.argmin(costs, axis=1)
        rows = np.arange(B)
        start = m0 * step
        y = np.stack(
            [costs[rows, (m0 - 1) % M], costs[rows, m0], costs[rows, (m0 + 1) % M]], axis=1
        )
    else:
        start = np.full(B, (float(phi0) * n) % (2 * math.pi))
        y = cost_of(*F_at(start[:, None] + np.array([-step, 0.0, step])[None, :]))[1]
    psi = start.copy()
    if refine:
        psi = _parabolic(start, y, step, lambda pts: cost_of(*F_at(pts))[1])
    Fs, Fq = F_at(psi[:, None])
    beta, cost = cost_of(Fs, Fq)
    beta, cost = beta[:, 0], cost[:, 0]
    if Lc is not None:
        # zeta = S^-1 (<J, Y e^{-ik phi}> - <J, P> beta) = L^-T (q - R beta)
        rhs = (Fq[:, :, 0] - (Rh @ beta[:, :, None])[..., 0]).T  # (Z, B)
        zeta = solve_triangular(Lc, rhs, lower=True, trans="T").T
    else:
        zeta = np.zeros((B, 0))
    return PhaseLoads(np.mod(psi, 2 * math.pi) / n, beta, cost, zeta, logdet)


def _marginalised(
    G: np.ndarray, Pr: np.ndarray, Y: np.ndarray, J: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray | None, float, np.ndarray, np.ndarray]:
    """The marginalised columns ``J`` (H, C, Z) folded into the normal matrices ``G`` (B, 3,
    3) of the real bases ``Pr`` (B, 2 H C, 3): ``G - R^T R``, the Cholesky factor ``L`` of
    ``I + J^T J``, ``log det``, ``L^-1 <J, Y>`` (Z, H) and ``R = L^-1 J^T P`` (B, Z, 3)."""
    B = Pr.shape[0]
    H, C = Y.shape[1], Y.shape[0]
    if J is None or not J.shape[-1]:
        return G, None, 0.0, np.zeros((0, H), dtype=complex), np.zeros((B, 0, 3))
    Z = J.shape[-1]
    Jr = np.concatenate([J.real, J.imag], axis=1).reshape(2 * H * C, Z)
    Lc = np.linalg.cholesky(np.eye(Z) + Jr.T @ Jr)
    logdet = 2.0 * float(np.sum(np.log(np.diag(Lc))))
    Sq = solve_triangular(Lc, np.einsum("hcz,ch->zh", np.conj(J), Y), lower=True)  # (Z, H)
    JP = np.matmul(Jr.T[None], Pr)  # (B, Z, 3)
    Rh = solve_triangular(Lc, np.moveaxis(JP, 0, 1).reshape(Z, -1), lower=True)
    Rh = np.moveaxis(Rh.reshape(Z, B, 3), 1, 0)  # (B, Z, 3)
    return G - np.matmul(np.swapaxes(Rh, 1, 2), Rh), Lc, logdet, Sq, Rh


def _parabolic(start: np.ndarray, y: np.ndarray, step: float, cost_at) -> np.ndarray:
    """Parabolic steps from ``start`` (B,) with the costs ``y`` (B, 3) at ``start -+ step``:
    through the grid neighbours, then at 1/8 and 1/64 of the spacing (the cost is a smooth
    trigonometric polynomial, locally quadratic at its minimum); ``cost_at(pts)`` (B, 3)."""
    psi = start.copy()
    best_cost = y[:, 1].copy()
    h = step
    going = np.ones(start.shape[0], dtype=bool)
    for _ in range(3):
        den = y[:, 0] - 2 * y[:, 1] + y[:, 2]
        going &= den > 0
        if not going.any():
            break
        move = np.clip(0.5 * h * (y[:, 0] - y[:, 2]) / np.where(going, den, 1.0), -h, h)
        psi = np.where(going, psi + move, psi)
        h = h / 8
        pts = psi[:, None] + np.array([-h, 0.0, h])[None, :]
        y = np.where(going[:, None], cost_at(pts), y)
    return np.where(y[:, 1] <= best_cost, psi, start)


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
