"""The forward model of a twin: unit parameters -> order coefficients at the channels, derivatives.

For one recording of a pump unit at shaft speed ``omega`` [rad/s] with swash-plate wear
factor ``f``, the one-sided complex acceleration amplitude at channel ``c`` and piston
order ``k`` is (``simulate.harmonic_amplitudes`` and ``simulate.dataset.synth``)::

    m_ck = g_c exp(i k phi) (-(k omega)^2) T_c Z_k^-1 2 B Q_k(p1, dp)
    Z_k  = K_rest + f K_Sw-part - (k omega)^2 M + i k omega (C_rest + f C_Sw-part + omega G_1)

``phi`` is the shaft angle of piston 1 at the first sample, ``g_c`` the channel's gain,
``T_c`` its kinematic row, ``B`` the load distribution and ``Q_k`` the harmonics of the three
piston-force sums. ``K`` and ``C`` are linear in ``K_Sw`` and ``C_Sw``, and ``G`` in ``omega``,
so one assembly at ``f = 1`` and one at ``f = 2`` give every ``(omega, f)``. The real pressure
course is affine in ``p1`` and ``dp`` while ``dp >= p0`` (``a = min(dp, p0) = p0`` in
``simulate.pressure``), the theoretical one in ``p1`` (``dp`` does not enter):
``Q_k = Q0_k + p1 Q1_k + dp Q2_k`` (``simulate.pressure.load_sum_basis``, exact), which lets
``p1`` and ``dp`` be solved linearly.

Unit parameters are handled as ``u = log|x|`` (the sign of the nominal value kept; only
``delivery_start`` is negative), so that a relative tolerance is one prior SD for all.
Bearing positions from the rotor (``L_C1..L_C3``) follow ``L_F1..L_F3`` and ``L_CF``
(``simulate.consistent_geometry``): a perturbation moves both by the same amount.

Derivatives. ``dm/du_j = g e^{ik phi} (-(k omega)^2) [dT_j X + T Z^-1 (2 d(B Q)_j - dZ_j X)]``
with ``X = Z^-1 2 B Q``: exact through the solve. ``dM_j, dK_j, dC_j, dG_j, dB_j, dT_j`` and the
load's ``dQ_j`` come from central differences of ``simulate.assemble`` (and of the pressure
harmonics) in ``u_j`` with step ``DIFF_STEP``: ``assemble`` is real arithmetic of low-degree
polynomials and trigonometric functions of the parameters, so the truncation error is
``h^2/6`` relative (~2e-11) and the round-off ``eps/h`` (~2e-11); ``tests/test_models_twin.py``
checks the Jacobian against differences of the whole model.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Sequence
from dataclasses import dataclass, fields

import numpy as np

from simulate.harmonic import adjoint_rows, solve_dynamic
from simulate.matrices import assemble, swash_plate
from simulate.parameters import OPERATING, PumpParameters, element_wear
from simulate.points import channel_acceleration, channel_rows
from simulate.pressure import COURSES, load_sum_basis
from simulate.solve import dynamic_stiffness

#: Fields that shape the load (pressure course and piston area).
LOAD_FIELDS: tuple[str, ...] = (
    "A",
    "p0",
    "ramp_width",
    "delivery_start",
    "ring_decay",
    "ring_period",
)
#: Central-difference step in ``u = log|x|`` [1] (see the module docstring).
DIFF_STEP = 1e-5
_DERIVED = {
    "L_C1": (("L_F1", 1.0), ("L_CF", 1.0)),
    "L_C2": (("L_F2", 1.0), ("L_CF", -1.0)),
    "L_C3": (("L_F3", 1.0), ("L_CF", -1.0)),
}


class UnitMap:
    """``u = log|x|`` of the named fields <-> ``PumpParameters`` (L_C1..L_C3 follow L_F, L_CF).

    Parameters
    ----------
    base : PumpParameters
        The values of every field not in ``names`` (and the signs of those in it).
    names : sequence of str
        The fields that ``u`` holds, in order; none of ``OPERATING`` or ``L_C1..L_C3``.
    """

    def __init__(self, base: PumpParameters, names: tuple[str, ...]) -> None:
        known = {f.name for f in fields(base)}
        for name in names:
            if name not in known:
                raise ValueError(f"free parameter {name!r} is not a PumpParameters field")
            if name in OPERATING or name in _DERIVED:
                raise ValueError(
                    f"free parameter {name!r} cannot be calibrated (it is "
                    + ("per recording" if name in OPERATING else "derived from L_F1..L_F3 and L_CF")
                    + ")"
                )
            if getattr(base, name) == 0:
                raise ValueError(
                    f"free parameter {name!r} is 0 in the nominal parameters; "
                    "a relative tolerance cannot move it"
                )
        self.base = base
        self.names = tuple(names)
        self.sign = np.array([math.copysign(1.0, getattr(base, n)) for n in self.names])
        self.u0 = np.array([math.log(abs(getattr(base, n))) for n in self.names])

    def params(self, u: np.ndarray) -> PumpParameters:
        """The parameters at ``u`` (bearing positions from the rotor kept consistent)."""
        values = {
            n: float(s * math.exp(v)) for n, s, v in zip(self.names, self.sign, u, strict=True)
        }
        for derived, parts in _DERIVED.items():
            shift = sum(
                w * (values[src] - getattr(self.base, src)) for src, w in parts if src in values
            )
            if shift:
                values[derived] = getattr(self.base, derived) + shift
        return self.base.replace(**values)

    def values(self, u: np.ndarray) -> dict[str, float]:
        """The named fields at ``u`` [SI]."""
        return {n: float(s * math.exp(v)) for n, s, v in zip(self.names, self.sign, u, strict=True)}


@dataclass(frozen=True, eq=False)
class Structure:
    """The speed- and wear-independent matrices of one parameter set (``K, C`` split by wear).

    ``K(f) = K_rest + f K_sw``, ``C(f) = C_rest + f C_sw``, ``G(omega) = omega G1``; ``T`` (C, 13)
    are the channels' kinematic rows; ``B`` (13, 3) the load distribution. ``gyroscopic_sign``
    is the handedness of the rotation (``simulate.assemble``): the paper leaves it open
    (``docs/model.md``), the calibration chooses it.
    """

    M: np.ndarray
    K_rest: np.ndarray
    K_sw: np.ndarray
    C_rest: np.ndarray
    C_sw: np.ndarray
    G1: np.ndarray
    B: np.ndarray
    T: np.ndarray

    @classmethod
    def of(
        cls, params: PumpParameters, channels: tuple[str, ...], gyroscopic_sign: int = 1
    ) -> Structure:
        p = params.replace(omega=1.0)
        S1 = assemble(p, gyroscopic_sign=gyroscopic_sign)
        # the swash plate's own couplings (``K`` and ``C`` are linear in ``K_Sw``, ``C_Sw``)
        parts = swash_plate(p)
        # start from an array (not ``sum``'s int 0, which an empty ``parts`` would return)
        K_sw = sum((cpl.K() for cpl in parts), np.zeros_like(S1.K))
        C_sw = sum((cpl.C() for cpl in parts), np.zeros_like(S1.C))
        return cls(
            S1.M, S1.K - K_sw, K_sw, S1.C - C_sw, C_sw, S1.G, S1.B, channel_rows(params, channels)
        )

    def arrays(self) -> list[np.ndarray]:
        return [self.M, self.K_rest, self.K_sw, self.C_rest, self.C_sw, self.G1, self.B, self.T]

    def Z(
        self,
        Om: np.ndarray,
        omega: float,
        f: float,
        change: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> np.ndarray:
        """Dynamic stiffness ``Z(Om)`` (H, 13, 13) at frequencies ``Om = k omega`` [rad/s].

        ``change``: ``(dK, dC)`` added to ``K`` and ``C`` (another element's change).
        """
        K = self.K_rest + f * self.K_sw
        C = self.C_rest + f * self.C_sw + omega * self.G1
        if change is not None:
            K, C = K + change[0], C + change[1]
        return dynamic_stiffness(self.M, C, K, Om)

    def load_response(self, Om: np.ndarray, Z: np.ndarray, Q: np.ndarray) -> np.ndarray:
        """Acceleration (H, C) [m/s^2] at the channels of the load sums ``Q`` (H, 3) [N]
        through the dynamic stiffness ``Z`` (H, 13, 13): ``-Om^2 T Z^-1 2 B Q``."""
        X = solve_dynamic(Z, 2.0 * np.einsum("ij,hj->hi", self.B, Q)[:, :, None], Om)[..., 0]
        return channel_acceleration(X, self.T, Om, 1.0)


@dataclass(frozen=True, eq=False)
class Derivatives:
    """``d/du_j`` of the ``Structure`` arrays and of the load basis per course.

    The 13 x 13 matrices are kept flattened and transposed, (169, J), for one matrix product
    per term; ``dB``, ``dT`` and the loads only for the parameters that move them
    (``b_idx``, ``t_idx``, ``q_idx``).
    """

    M: np.ndarray
    K_rest: np.ndarray
    K_sw: np.ndarray
    C_rest: np.ndarray
    C_sw: np.ndarray
    G1: np.ndarray
    b_idx: np.ndarray
    B: np.ndarray  # (len(b_idx), 13, 3)
    t_idx: np.ndarray
    T: np.ndarray  # (len(t_idx), C, 13)
    q_idx: np.ndarray
    load: dict[str, np.ndarray]  # course -> (len(q_idx), 3, H, 3)


def _flat(d: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(d.reshape(d.shape[0], -1).T)


class Forward:
    """The model of one unit (``UnitMap`` at ``u``) at given channels, orders and courses."""

    def __init__(
        self,
        unit: UnitMap,
        u: np.ndarray,
        channels: tuple[str, ...],
        orders: np.ndarray,
        courses: tuple[str, ...],
        gyroscopic_sign: int = 1,
    ) -> None:
        self.unit = unit
        self.u = np.asarray(u, dtype=float)
        self.params = unit.params(self.u)
        self.channels = tuple(channels)
        self.orders = np.asarray(orders, dtype=int)
        self.courses = tuple(courses)
        for course in self.courses:
            if course not in COURSES:
                raise ValueError(f"course must be one of {COURSES}, got {course!r}")
        self.gyroscopic_sign = int(gyroscopic_sign)
        self.structure = Structure.of(self.params, self.channels, self.gyroscopic_sign)
        self._parts: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        self.loads = {c: load_sum_basis(self.params, self.orders, c) for c in self.courses}
        self._derivatives: Derivatives | None = None
        #: True when the derivatives are another point's (``reuse_derivatives``).
        self.reused = False

    def reuse_derivatives(self, other: Forward) -> None:
        """Take ``other``'s derivatives (same parameters, channels, orders, courses) instead of
        computing them at this ``u``: a Jacobian for iterating, not for the final covariance."""
        if (
            other._derivatives is not None
            and other.unit.names == self.unit.names
            and np.array_equal(other.orders, self.orders)
            and other.courses == self.courses
            and other.gyroscopic_sign == self.gyroscopic_sign
        ):
            self._derivatives = other._derivatives
            self.reused = True

    def with_load_correction(self, course: str, dQ: np.ndarray, basis: int = 1) -> Forward:
        """A copy whose ``course`` has ``dQ`` (H, 3) added to its load basis ``basis`` (0:
        the fixed term, 1: per ``p1``; the commissioning reference's course correction,
        ``models.twin.reference``); the structure and the derivatives are shared."""
        self.derivatives()
        new = copy.copy(self)
        new.loads = dict(self.loads)
        base = self.loads[course].copy()
        base[basis] = base[basis] + dQ
        new.loads[course] = base
        return new

    # ----------------------------------------------------------------- model --
    def _rows(self, orders: np.ndarray) -> np.ndarray:
        idx = np.searchsorted(self.orders, orders)
        if np.any(idx >= self.orders.size) or np.any(
            self.orders[np.minimum(idx, self.orders.size - 1)] != orders
        ):
            raise ValueError("orders outside the forward model's order set")
        return idx

    def element_part(self, element: str) -> tuple[np.ndarray, np.ndarray]:
        """``(K_e, C_e)``: the stiffness and damping that ``element`` (``simulate.element_wear``)
        contributes at this unit's values; a factor ``x`` adds ``(x - 1) (K_e, C_e)``."""
        if element not in self._parts:
            p = self.params.replace(omega=1.0)
            S1 = assemble(p, gyroscopic_sign=self.gyroscopic_sign)
            S2 = assemble(element_wear(p, element, 2.0), gyroscopic_sign=self.gyroscopic_sign)
            self._parts[element] = (S2.K - S1.K, S2.C - S1.C)
        return self._parts[element]

    def change(self, changes: dict[str, float] | None) -> tuple[np.ndarray, np.ndarray] | None:
        """``(dK, dC)`` of other elements' factors ``{element: x}`` (None: no change)."""
        if not changes:
            return None
        dK, dC = np.zeros((13, 13)), np.zeros((13, 13))
        for element, x in changes.items():
            K_e, C_e = self.element_part(element)
            dK, dC = dK + (x - 1.0) * K_e, dC + (x - 1.0) * C_e
        return dK, dC

    def basis(
        self,
        omega: float,
        f: float,
        course: str,
        orders: np.ndarray | None = None,
        changes: dict[str, float] | None = None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Acceleration bases ``A`` (H, C, 3) [m/s^2 per N, per Pa, per Pa], and the solve.

        ``m = sum_a beta_a A[..., a]`` with ``beta = (1, p1, dp)``, before gain and phase.
        Also returns ``X`` (H, 13, 3), the displacement per basis, and ``Z`` (H, 13, 13).
        ``changes``: other elements' factors ``{element: x}`` (``element_part``).
        """
        k = self.orders if orders is None else np.asarray(orders)
        rows = slice(None) if orders is None else self._rows(k)
        S = self.structure
        Om = k * float(omega)
        Z = S.Z(Om, omega, f, self.change(changes))
        F = 2.0 * np.einsum("ij,ahj->hia", S.B, self.loads[course][:, rows])  # (H, 13, 3)
        X = solve_dynamic(Z, F, Om)
        A = np.moveaxis(channel_acceleration(np.moveaxis(X, -1, 0), S.T, k, omega), 0, -1)
        return A, X, Z

    def bases(
        self,
        omega: float,
        course: str,
        settings: Sequence[tuple[float, dict[str, float] | None]],
        orders: np.ndarray | None = None,
    ) -> np.ndarray:
        """``basis``' ``A`` for many ``(f, changes)`` at once: (B, H, C, 3), one batched solve."""
        k = self.orders if orders is None else np.asarray(orders)
        rows = slice(None) if orders is None else self._rows(k)
        S = self.structure
        Om = k * float(omega)
        Z = np.stack([S.Z(Om, omega, f, self.change(ch)) for f, ch in settings])  # (B, H, 13, 13)
        F = 2.0 * np.einsum("ij,ahj->hia", S.B, self.loads[course][:, rows])  # (H, 13, 3)
        X = solve_dynamic(Z, np.broadcast_to(F, Z.shape[:2] + F.shape[1:]), Om)
        return np.moveaxis(channel_acceleration(np.moveaxis(X, -1, 1), S.T, k, omega), 1, -1)

    def derivatives(self) -> Derivatives:
        """Central differences of the structure and loads in each ``u_j`` (computed once)."""
        if self._derivatives is None:
            J = len(self.unit.names)
            d = [np.zeros((J,) + a.shape) for a in self.structure.arrays()]
            q_idx = [j for j, name in enumerate(self.unit.names) if name in LOAD_FIELDS]
            d_load = {
                c: np.zeros((len(q_idx),) + q.shape, dtype=complex) for c, q in self.loads.items()
            }
            for j in range(J):
                e = np.zeros(J)
                e[j] = DIFF_STEP
                p_hi, p_lo = self.unit.params(self.u + e), self.unit.params(self.u - e)
                hi = Structure.of(p_hi, self.channels, self.gyroscopic_sign).arrays()
                lo = Structure.of(p_lo, self.channels, self.gyroscopic_sign).arrays()
                for dj, a, b in zip(d, hi, lo, strict=True):
                    dj[j] = (a - b) / (2 * DIFF_STEP)
                if j in q_idx:
                    for c in self.courses:
                        q_hi = load_sum_basis(p_hi, self.orders, c)
                        q_lo = load_sum_basis(p_lo, self.orders, c)
                        d_load[c][q_idx.index(j)] = (q_hi - q_lo) / (2 * DIFF_STEP)
            dM, dKr, dKs, dCr, dCs, dG1, dB, dT = d
            b_idx = np.flatnonzero(np.abs(dB).reshape(J, -1).max(axis=1) > 0)
            t_idx = np.flatnonzero(np.abs(dT).reshape(J, -1).max(axis=1) > 0)
            self._derivatives = Derivatives(
                _flat(dM),
                _flat(dKr),
                _flat(dKs),
                _flat(dCr),
                _flat(dCs),
                _flat(dG1),
                b_idx,
                dB[b_idx],
                t_idx,
                dT[t_idx],
                np.array(q_idx, dtype=int),
                d_load,
            )
        return self._derivatives

    def jacobian(
        self,
        omega: float,
        f: float,
        course: str,
        beta: np.ndarray,
        orders: np.ndarray | None = None,
        solved: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
    ) -> np.ndarray:
        """``d m / d u`` (H, C, J) at ``beta = (1, p1, dp)``, before gain and phase [m/s^2]."""
        k = self.orders if orders is None else np.asarray(orders)
        rows = slice(None) if orders is None else self._rows(k)
        _, X, Z = solved if solved is not None else self.basis(omega, f, course, orders)
        D = self.derivatives()
        S = self.structure
        Om = k * float(omega)
        beta = np.asarray(beta, dtype=float)
        Xb = X @ beta  # (H, 13)
        H, C, J = Xb.shape[0], S.T.shape[0], len(self.unit.names)
        # Adjoint form: T Z^-1 rhs_j = W rhs_j with W = T Z^-1 (H, C, 13), and
        # W dZ_j X = <W_c X^T, dZ_j> (a product with the flattened 13 x 13 derivatives).
        W = adjoint_rows(Z, S.T, Om)
        O = (W[:, :, :, None] * Xb[:, None, None, :]).reshape(H * C, -1)  # (H C, 169)
        Ore, Oim = np.ascontiguousarray(O.real), np.ascontiguousarray(O.imag)

        def prod(Dflat: np.ndarray) -> np.ndarray:
            return (Ore @ Dflat + 1j * (Oim @ Dflat)).reshape(H, C, J)

        w2 = (Om**2)[:, None, None]
        w1 = 1j * Om[:, None, None]
        dA = w2 * prod(D.M) - prod(D.K_rest + f * D.K_sw)
        dA -= w1 * prod(D.C_rest + f * D.C_sw + omega * D.G1)
        if D.b_idx.size:  # W 2 dB_j Q
            Qb = np.einsum("a,ahj->hj", beta, self.loads[course][:, rows])  # (H, 3)
            dBQ = np.einsum("zij,hj->hiz", D.B, Qb)
            dA[:, :, D.b_idx] += 2.0 * (W @ dBQ)
        if D.q_idx.size:  # W 2 B dQ_j
            dQb = np.einsum("a,zahj->hjz", beta, D.load[course][:, :, rows])  # (H, 3, q)
            dA[:, :, D.q_idx] += 2.0 * (W @ (S.B @ dQb))
        if D.t_idx.size:  # dT_j X
            dA[:, :, D.t_idx] += np.einsum("zci,hi->hcz", D.T, Xb)
        return -w2 * dA
