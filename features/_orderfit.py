"""The least-squares machinery of :func:`features.synchronous_fit` (package-internal).

The sums ``b_m`` of the samples against every shaft order, by Bluestein's chirp-z
transform, and the Hermitian Toeplitz Gram matrix of the orders over the samples, with
FFT products and a conjugate-gradient solve. The model and its meaning are in
:mod:`features.integrate`.

Memory stays bounded whatever the recording's length: above :data:`BLOCK` samples the
sums are taken block by block (one chirp-z plan of ``BLOCK`` samples, each block's sums
turned by the phase of its first sample), one pair of channels at a time, so that a
ten-minute recording needs a few blocks' worth of work arrays, not a few copies of
itself.
"""

from __future__ import annotations

import functools

import numpy as np
import scipy.fft

#: Samples above which the sums of a recording are taken in blocks of this many (52 s at
#: 20 kHz): a plan and its transforms then hold O(BLOCK) numbers, not O(n).
BLOCK = 1 << 20


class _OrderPlan:
    """Sums ``b_m = sum_j z_j exp(-i (m - L) step j)``, ``m = 0 ... 2L``, by Bluestein's chirp-z.

    With ``m j = (m^2 + j^2 - (m - j)^2) / 2`` the sum is a convolution with the chirp
    ``exp(i step d^2 / 2)``, done by FFTs of length ``>= n + 2L``. Every factor comes
    from one chirp table ``c_d = exp(-i step d^2 / 2)``, so building a plan costs about
    ``n + L`` complex exponentials; plans are cached per (``n``, ``L``, ``step``), i.e.
    per shaft speed and recording length.
    """

    def __init__(self, n: int, max_order: int, step: float) -> None:
        L, M = max_order, 2 * max_order + 1
        d = np.arange(max(n + L, M), dtype=np.int64)
        c = np.exp(-0.5j * step * (d * d).astype(float))  # d^2 exact in int64
        j = np.arange(n)
        # exp(-i (m-L) step j) = exp(i step L^2/2) c_{|j-L|} c_m conj(c_{|m-j|})
        self.pre = c[np.abs(j - L)]
        self.post = np.exp(0.5j * step * L * L) * c[:M]
        self.nfft = scipy.fft.next_fast_len(n + M - 1)
        h = np.zeros(self.nfft, dtype=complex)
        h[:M] = np.conj(c[:M])
        h[self.nfft - (n - 1) :] = np.conj(c[n - 1 : 0 : -1])
        self.H = scipy.fft.fft(h)
        self.M = M
        self.gram = _Gram(n, max_order, step)

    def __call__(self, z: np.ndarray) -> np.ndarray:
        Y = scipy.fft.fft(z * self.pre, n=self.nfft, axis=-1)
        Y *= self.H
        return scipy.fft.ifft(Y, axis=-1)[..., : self.M] * self.post

    def sums(self, flat: np.ndarray, mean: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Sums ``b`` (rows, 2L + 1) of ``flat - mean`` (rows, n) and each row's energy."""
        return _pair_sums(self, flat - mean)


def _pair_sums(plan: _OrderPlan, flat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``b`` of real rows (rows, n), two rows per complex transform, and their energies.

    With ``u = y1 + i y2`` and ``B`` its sums at orders ``-L..L``,
    ``B1(m) = (B(m) + conj B(-m)) / 2`` and ``B2(m) = (B(m) - conj B(-m)) / 2i``.
    """
    rows, n = flat.shape
    if rows % 2:
        flat = np.vstack([flat, np.zeros((1, n))])
    U = plan(flat[0::2] + 1j * flat[1::2])
    b = np.empty((flat.shape[0], plan.M), dtype=complex)
    b[0::2] = 0.5 * (U + np.conj(U[:, ::-1]))
    b[1::2] = -0.5j * (U - np.conj(U[:, ::-1]))
    return b[:rows], np.sum(flat[:rows] ** 2, axis=-1)


class _BlockedPlan:
    """The sums and the Gram matrix of ``n > BLOCK`` samples, the sums block by block.

    ``b_m = sum_blocks exp(-i (m - L) step j0) sum_j' z_{j0 + j'} exp(-i (m - L) step j')``:
    one chirp-z plan of ``BLOCK`` samples (the last block zero-padded), each block's sums
    turned by the phase of its first sample ``j0``. The chirp arguments stay below
    ``step (BLOCK + L)^2 / 2`` instead of ``step (n + L)^2 / 2``, so the long sums are
    also more precise than one plan of ``n`` would make them.
    """

    def __init__(self, n: int, max_order: int, step: float) -> None:
        self.n, self.L, self.step = n, max_order, step
        self.block = _OrderPlan(BLOCK, max_order, step)
        self.M = self.block.M
        self.gram = _Gram(n, max_order, step)

    def sums(self, flat: np.ndarray, mean: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Like ``_OrderPlan.sums``; ``flat`` (rows, n) may be a view of the recording."""
        rows, n = flat.shape
        orders = np.arange(-self.L, self.L + 1)
        b = np.empty((rows, self.M), dtype=complex)
        energy = np.zeros(rows)
        for r in range(0, rows, 2):
            pair = slice(r, min(r + 2, rows))
            total = np.zeros((1, self.M), dtype=complex)
            for j0 in range(0, n, BLOCK):
                seg = flat[pair, j0 : j0 + BLOCK] - mean[pair]
                energy[pair] += np.einsum("ij,ij->i", seg, seg)
                if seg.shape[1] < BLOCK:  # the last block: zeros add nothing to the sums
                    seg = np.pad(seg, ((0, 0), (0, BLOCK - seg.shape[1])))
                z = seg[0] + 1j * seg[1] if seg.shape[0] == 2 else seg[0].astype(complex)
                total += self.block(z[None]) * np.exp(-1j * (self.step * j0) * orders)
            b[r] = 0.5 * (total[0] + np.conj(total[0, ::-1]))
            if r + 1 < rows:
                b[r + 1] = -0.5j * (total[0] - np.conj(total[0, ::-1]))
        return b, energy


class _Gram:
    """The Gram matrix ``G_mk = g(k - m)`` of ``exp(i k step j)``, ``|k| <= L``, ``j < n``.

    ``g(d) = sum_j exp(i d step j) = (1 - w^n) / (1 - w)``, ``w = exp(i d step)``. Products
    ``G z`` are convolutions with ``conj(g)``, done by FFTs of length ``>= 4L + 1``.
    """

    def __init__(self, n: int, max_order: int, step: float) -> None:
        M = 2 * max_order + 1
        d = np.arange(-(M - 1), M)
        w = np.exp(1j * step * d)
        # (1 - w^n) / (1 - w) = exp(i (n-1) a / 2) sin(n a / 2) / sin(a / 2), a = d step:
        # the ratio of sines keeps full relative precision where w is close to 1.
        a = step * d
        with np.errstate(invalid="ignore", divide="ignore"):
            g = np.exp(0.5j * (n - 1) * a) * np.sin(0.5 * n * a) / np.sin(0.5 * a)
        g = np.where(np.abs(1 - w) == 0, float(n), g)
        self.n, self.M = n, M
        self.size = scipy.fft.next_fast_len(2 * M - 1)
        kernel = np.zeros(self.size, dtype=complex)
        h = np.conj(g)  # h(e) = g(-e) for e = -(M-1) ... M-1
        kernel[:M] = h[M - 1 :]
        kernel[self.size - (M - 1) :] = h[: M - 1]
        self.kernel_fft = scipy.fft.fft(kernel)

    def __matmul__(self, z: np.ndarray) -> np.ndarray:
        Z = scipy.fft.fft(z, n=self.size, axis=-1)
        return scipy.fft.ifft(Z * self.kernel_fft, axis=-1)[..., : self.M]

    def solve(self, b: np.ndarray, *, rtol: float = 1e-14, max_iter: int = 60) -> np.ndarray:
        """``G^{-1} b`` for rows of ``b`` by conjugate gradients (preconditioner ``1 / n``)."""
        b = np.atleast_2d(b)
        x = b / self.n
        r = b - self @ x
        p = r / self.n
        rz = np.sum(np.conj(r) * r, axis=-1).real / self.n
        norm_b = np.sqrt(np.sum(np.abs(b) ** 2, axis=-1))
        for _ in range(max_iter):
            res = np.sqrt(np.sum(np.abs(r) ** 2, axis=-1))
            if np.all(res <= rtol * np.maximum(norm_b, np.finfo(float).tiny)):
                return x
            Gp = self @ p
            pGp = np.sum(np.conj(p) * Gp, axis=-1).real
            alpha = np.divide(rz, pGp, out=np.zeros_like(rz), where=pGp > 0)
            x = x + alpha[:, None] * p
            r = r - alpha[:, None] * Gp
            rz_new = np.sum(np.conj(r) * r, axis=-1).real / self.n
            beta = np.divide(rz_new, rz, out=np.zeros_like(rz), where=rz > 0)
            p = r / self.n + beta[:, None] * p
            rz = rz_new
        raise ValueError(
            "the synchronous least-squares fit did not converge (orders too "
            "close to the Nyquist frequency for this recording length?)"
        )


@functools.lru_cache(maxsize=32)
def _short_plan(n: int, max_order: int, step: float) -> _OrderPlan:
    return _OrderPlan(n, max_order, step)


@functools.lru_cache(maxsize=2)  # each holds a few BLOCK-long arrays: keep few
def _long_plan(n: int, max_order: int, step: float) -> _BlockedPlan:
    return _BlockedPlan(n, max_order, step)


def plan(n: int, max_order: int, step: float) -> _OrderPlan | _BlockedPlan:
    """The cached plan of ``n`` samples, orders ``|k| <= max_order``, ``step`` [rad].

    Up to :data:`BLOCK` samples one chirp-z plan of ``n``; above, a blocked one. Both
    have ``sums(flat, mean)`` and ``gram``.
    """
    if n > BLOCK:
        return _long_plan(n, max_order, step)
    return _short_plan(n, max_order, step)
