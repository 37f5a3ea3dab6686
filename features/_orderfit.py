"""The least-squares machinery of :func:`features.synchronous_fit` (package-internal).

The sums ``b_m`` of the samples against every shaft order, by Bluestein's chirp-z
transform, and the Hermitian Toeplitz Gram matrix of the orders over the samples, with
FFT products and a conjugate-gradient solve. The model and its meaning are in
:mod:`features.integrate`.
"""

from __future__ import annotations

import functools

import numpy as np
import scipy.fft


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
def plan(n: int, max_order: int, step: float) -> _OrderPlan:
    """The cached plan of ``n`` samples, orders ``|k| <= max_order``, ``step`` [rad]."""
    return _OrderPlan(n, max_order, step)
