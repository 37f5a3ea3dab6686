"""Mass, damping, gyroscopic and stiffness matrices of the 13-DOF model, eqs. (1)-(14) of [1].

The system is ``M q'' + (C + G) q' + K q = Q(t)`` with ``q`` ordered as
``simulate.DOFS`` (eq. (14)). Each part of the pump provides its own
contribution (``M()``, ``C()``, ``K()``, ``G()`` blocks, all 13 x 13), and
``assemble`` adds them up.

Every interface is written as springs and dampers acting on a *relative
coordinate* ``d = a . q``: its potential energy is ``k d^2 / 2`` and its
dissipation function ``c d'^2 / 2``, so it contributes ``k a a^T`` to K and
``c a a^T`` to C. This is how Lagrange's equations of the second kind produce
eqs. (1)-(13), and it makes K and C symmetric by construction. The relative
coordinates are read off the brackets of the printed equations; the one
bracket that the printed eq. (10) attaches to the wrong coordinate is corrected
(see ``docs/model.md`` and ``printed_matrices``).

References
----------
.. [1] Łatas W., Stojek J.: Dynamic model of axial piston swash-plate pump for
   diagnostics of wear in elements.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .parameters import PumpParameters
from .schema import DOF_INDEX, DOFS

NDOF = len(DOFS)


def _vec(**entries: float) -> np.ndarray:
    a = np.zeros(NDOF)
    for name, value in entries.items():
        a[DOF_INDEX[name]] = value
    return a


@dataclass(frozen=True)
class Coupling:
    """A spring/damper pair on the relative coordinate ``d = a . q``.

    ``k`` [N/m or N m/rad] and ``c`` [N s/m or N m s/rad] are the coefficients in
    front of the bracket in the equations; ``equations`` lists where they appear.
    """

    name: str
    k: float
    c: float
    a: np.ndarray
    equations: str

    def K(self) -> np.ndarray:
        return self.k * np.outer(self.a, self.a)

    def C(self) -> np.ndarray:
        return self.c * np.outer(self.a, self.a)


# ----------------------------------------------------------------- inertia --
def shell_mass(p: PumpParameters) -> np.ndarray:
    """Shell: ``M_F`` on X_F, Y_F, Z_F; ``I_Fx`` on phi_F, ``I_Fy`` on theta_F (eqs. 1-5)."""
    M = np.zeros((NDOF, NDOF))
    for name, value in (
        ("X_F", p.M_F),
        ("Y_F", p.M_F),
        ("Z_F", p.M_F),
        ("phi_F", p.I_Fx),
        ("theta_F", p.I_Fy),
    ):
        M[DOF_INDEX[name], DOF_INDEX[name]] = value
    return M


def rotor_mass(p: PumpParameters) -> np.ndarray:
    """Rotor with pistons, shoes and separator carried laterally (eqs. 6-10).

    ``L = L_CF + L_PF``. Eq. (6)/(7): ``M_C + M_P + n(m_T + m_S)`` on X_C, Y_C and
    the coupling ``M_P L + n(m_T + m_S) L - n m_T b`` with theta_C (minus sign)
    and phi_C (plus sign), repeated in eqs. (10) and (9). Eq. (8): ``M_C`` on Z_C.
    Eq. (9): ``I_Cx + n[m_T (L - b)^2 + m_S L^2 + (m_T + m_S) R^2 tan^2 delta_0 / 2]
    + M_P L^2 + n I_T`` on phi_C. Eq. (10): ``I_Cy + n[m_T (L - b)^2 + m_S L^2 +
    (m_T + m_S) R^2 (tan^2 + tan^4) / 2] + M_P L^2 + n I_T`` on theta_C.
    """
    n, L, d = p.n, p.L_CF + p.L_PF, p.delta_0
    t2 = math.tan(d) ** 2
    lateral = p.M_C + p.M_P + n * (p.m_T + p.m_S)
    couple = p.M_P * L + n * (p.m_T + p.m_S) * L - n * p.m_T * p.b  # = n[m_T(L-b)+m_S L]+M_P L
    arm = n * (p.m_T * (L - p.b) ** 2 + p.m_S * L**2)
    I_phi = p.I_Cx + arm + n * 0.5 * (p.m_T + p.m_S) * p.R**2 * t2 + p.M_P * L**2 + n * p.I_T
    I_theta = (
        p.I_Cy + arm + n * 0.5 * (p.m_T + p.m_S) * p.R**2 * (t2 + t2**2) + p.M_P * L**2 + n * p.I_T
    )
    M = np.zeros((NDOF, NDOF))
    i = DOF_INDEX
    M[i["X_C"], i["X_C"]] = lateral
    M[i["Y_C"], i["Y_C"]] = lateral
    M[i["Z_C"], i["Z_C"]] = p.M_C
    M[i["phi_C"], i["phi_C"]] = I_phi
    M[i["theta_C"], i["theta_C"]] = I_theta
    M[i["X_C"], i["theta_C"]] = M[i["theta_C"], i["X_C"]] = -couple
    M[i["Y_C"], i["phi_C"]] = M[i["phi_C"], i["Y_C"]] = couple
    return M


def separator_mass(p: PumpParameters) -> np.ndarray:
    """Separator with pistons and shoes (eqs. 11-13, and the theta_P term of eq. 10).

    Eq. (11): ``M_P + n(m_T + m_S)`` on Z_P. Eq. (12): ``I_Px' + n (m_T + m_S) R^2 /
    (2 cos^2 delta_0)`` on phi_P. Eq. (13): ``I_Py' + n (m_T + m_S) R^2 / (2 cos^4
    delta_0)`` on theta_P (the printed ``I_Py`` is ``I_Py'``), coupled to theta_C by
    ``-n (m_T + m_S) R^2 tan^2 delta_0 / (2 cos^2 delta_0)`` (eqs. 10 and 13).
    """
    n, d, mts = p.n, p.delta_0, p.m_T + p.m_S
    c2 = math.cos(d) ** 2
    i = DOF_INDEX
    M = np.zeros((NDOF, NDOF))
    M[i["Z_P"], i["Z_P"]] = p.M_P + n * mts
    M[i["phi_P"], i["phi_P"]] = p.I_Px + 0.5 * n * mts * p.R**2 / c2
    M[i["theta_P"], i["theta_P"]] = p.I_Py + 0.5 * n * mts * p.R**2 / c2**2
    coupling = -0.5 * n * mts * p.R**2 * math.tan(d) ** 2 / c2
    M[i["theta_C"], i["theta_P"]] = M[i["theta_P"], i["theta_C"]] = coupling
    return M


def gyroscopic(p: PumpParameters) -> np.ndarray:
    """Gyroscopic matrix ``G`` (skew-symmetric), signs as printed.

    Eq. (9): ``+I_Cz omega theta_C'`` in the phi_C row; eq. (10): ``-I_Cz omega
    phi_C'`` in the theta_C row (both print psi_C for phi_C). Eqs. (12)/(13):
    ``+I_Pz' omega theta_P'`` and ``-I_Pz' omega phi_P'``.
    """
    i = DOF_INDEX
    G = np.zeros((NDOF, NDOF))
    G[i["phi_C"], i["theta_C"]] = p.I_Cz * p.omega
    G[i["theta_C"], i["phi_C"]] = -p.I_Cz * p.omega
    G[i["phi_P"], i["theta_P"]] = p.I_Pz * p.omega
    G[i["theta_P"], i["phi_P"]] = -p.I_Pz * p.omega
    return G


# ------------------------------------------------------------- interfaces --
def swash_plate(p: PumpParameters) -> list[Coupling]:
    """Piston shoes on the swash plate, ``K_Sw``, ``C_Sw`` (eqs. 1, 3, 4, 5, 6, 10-13).

    Translational: the braces of eqs. (1), (3), (5), (6), (10), (11),
    ``{(Z_F - Z_P) cos d + (X_F - X_C) sin d + (L_CF + L_PF) theta_C sin d - L_PF theta_F sin d}``,
    with coefficient ``n K_Sw``. Tilt about x: eqs. (4), (12),
    ``phi_P - phi_F cos d`` with ``n K_Sw R^2 / 2``. Tilt about y: eqs. (5), (13),
    ``theta_P - theta_F`` with ``n K_Sw R^2 / (2 cos^2 d)``.
    """
    n, d = p.n, p.delta_0
    s, c = math.sin(d), math.cos(d)
    L = p.L_CF + p.L_PF
    normal = _vec(Z_F=c, Z_P=-c, X_F=s, X_C=-s, theta_C=L * s, theta_F=-p.L_PF * s)
    return [
        Coupling("swash_plate_normal", n * p.K_Sw, n * p.C_Sw, normal, "(1),(3),(5),(6),(10),(11)"),
        Coupling(
            "swash_plate_tilt_x",
            0.5 * n * p.K_Sw * p.R**2,
            0.5 * n * p.C_Sw * p.R**2,
            _vec(phi_P=1.0, phi_F=-c),
            "(4),(12)",
        ),
        Coupling(
            "swash_plate_tilt_y",
            0.5 * n * p.K_Sw * p.R**2 / c**2,
            0.5 * n * p.C_Sw * p.R**2 / c**2,
            _vec(theta_P=1.0, theta_F=-1.0),
            "(5),(13)",
        ),
    ]


def bearings(p: PumpParameters) -> list[Coupling]:
    """Three rotor bearings between shell and rotor (eqs. 1, 2, 4-7, 9, 10).

    In X: ``(X_F - theta_F L_F1) - (X_C - theta_C L_C1)`` for bearing 1 and
    ``(X_F + theta_F L_Fj) - (X_C + theta_C L_Cj)`` for bearings 2, 3. In Y:
    ``(Y_F + phi_F L_F1) - (Y_C + phi_C L_C1)`` and ``(Y_F - phi_F L_Fj) - (Y_C -
    phi_C L_Cj)``. Bearing 1 sits at z = -L_F1, bearings 2, 3 at z = +L_F2, +L_F3.
    """
    out = []
    for j, sign in ((1, -1.0), (2, 1.0), (3, 1.0)):
        L_F, L_C = getattr(p, f"L_F{j}"), getattr(p, f"L_C{j}")
        ax = _vec(X_F=1.0, theta_F=sign * L_F, X_C=-1.0, theta_C=-sign * L_C)
        ay = _vec(Y_F=1.0, phi_F=-sign * L_F, Y_C=-1.0, phi_C=sign * L_C)
        out.append(
            Coupling(
                f"bearing{j}_x",
                getattr(p, f"K_Sh{j}x"),
                getattr(p, f"C_Sh{j}x"),
                ax,
                "(1),(5),(6),(10)",
            )
        )
        out.append(
            Coupling(
                f"bearing{j}_y",
                getattr(p, f"K_Sh{j}y"),
                getattr(p, f"C_Sh{j}y"),
                ay,
                "(2),(4),(7),(9)",
            )
        )
    return out


def mounting_bolts(p: PumpParameters) -> list[Coupling]:
    """Four bolts to the mounting plate, stiffness only (eqs. 1-5).

    ``4 K_Box (X_F + theta_F L_F4)``, ``4 K_Boy (Y_F - phi_F L_F4)``, ``4 K_Boz Z_F``,
    and ``4 K_Boz L_b^2`` on each of phi_F and theta_F, as printed (see
    ``docs/model.md`` for the bolt layout this implies).
    """
    return [
        Coupling("bolts_x", 4 * p.K_Box, 0.0, _vec(X_F=1.0, theta_F=p.L_F4), "(1),(5)"),
        Coupling("bolts_y", 4 * p.K_Boy, 0.0, _vec(Y_F=1.0, phi_F=-p.L_F4), "(2),(4)"),
        Coupling("bolts_z", 4 * p.K_Boz, 0.0, _vec(Z_F=1.0), "(3)"),
        Coupling("bolts_tilt_x", 4 * p.K_Boz * p.L_b**2, 0.0, _vec(phi_F=1.0), "(4)"),
        Coupling("bolts_tilt_y", 4 * p.K_Boz * p.L_b**2, 0.0, _vec(theta_F=1.0), "(5)"),
    ]


def valve_plate(p: PumpParameters) -> list[Coupling]:
    """Cylinder block on the valve port plate, ``K_V``, ``C_V`` (eqs. 3-5, 8-10).

    ``Z_F - Z_C``; ``phi_F - phi_C`` and ``theta_F - theta_C`` with ``K_V R_V^2 / 2``.
    """
    half = 0.5 * p.R_V**2
    return [
        Coupling("valve_plate_z", p.K_V, p.C_V, _vec(Z_F=1.0, Z_C=-1.0), "(3),(8)"),
        Coupling(
            "valve_plate_tilt_x", half * p.K_V, half * p.C_V, _vec(phi_F=1.0, phi_C=-1.0), "(4),(9)"
        ),
        Coupling(
            "valve_plate_tilt_y",
            half * p.K_V,
            half * p.C_V,
            _vec(theta_F=1.0, theta_C=-1.0),
            "(5),(10)",
        ),
    ]


def piston_cylinder(p: PumpParameters) -> list[Coupling]:
    """Pistons in their cylinders, ``K_Hz``, ``C_Hz``, and the separator spring ``K_P``.

    Eqs. (8), (11): ``n K_Hz (Z_C - Z_P)`` and ``K_P (Z_C - Z_P)``. Eqs. (9), (12):
    ``phi_C - phi_P / cos d`` with ``n K_Hz R^2 / 2``. Eqs. (10), (13):
    ``theta_C - theta_P`` with ``n K_Hz R^2 / (2 cos^4 d)``; the printed eq. (10)
    writes ``theta_C - theta_F`` here, which eq. (13) and symmetry contradict.
    """
    n, c = p.n, math.cos(p.delta_0)
    return [
        Coupling("piston_cylinder_z", n * p.K_Hz, n * p.C_Hz, _vec(Z_C=1.0, Z_P=-1.0), "(8),(11)"),
        Coupling("separator_spring", p.K_P, 0.0, _vec(Z_C=1.0, Z_P=-1.0), "(8),(11)"),
        Coupling(
            "piston_cylinder_tilt_x",
            0.5 * n * p.K_Hz * p.R**2,
            0.5 * n * p.C_Hz * p.R**2,
            _vec(phi_C=1.0, phi_P=-1.0 / c),
            "(9),(12)",
        ),
        Coupling(
            "piston_cylinder_tilt_y",
            0.5 * n * p.K_Hz * p.R**2 / c**4,
            0.5 * n * p.C_Hz * p.R**2 / c**4,
            _vec(theta_C=1.0, theta_P=-1.0),
            "(10),(13)",
        ),
    ]


def couplings(p: PumpParameters) -> list[Coupling]:
    """All interfaces of the model."""
    return swash_plate(p) + bearings(p) + mounting_bolts(p) + valve_plate(p) + piston_cylinder(p)


# ----------------------------------------------------------------- forcing --
def load_distribution(p: PumpParameters) -> np.ndarray:
    """Matrix ``B`` (13 x 3) with ``Q(t) = B @ [sum F_i, sum F_i cos a_i, sum F_i sin a_i]``.

    Right-hand sides of eqs. (8)-(13) as printed: ``+sum F_i`` on Z_C, ``R sum F_i
    cos a_i`` on phi_C, ``-R/cos^2 d sum F_i sin a_i`` on theta_C, ``-sum F_i`` on
    Z_P, ``-R/cos d sum F_i cos a_i`` on phi_P, ``+R/cos^2 d sum F_i sin a_i`` on
    theta_P. The shell is not loaded directly: the pressure forces are internal.
    """
    c = math.cos(p.delta_0)
    i = DOF_INDEX
    B = np.zeros((NDOF, 3))
    B[i["Z_C"], 0] = 1.0
    B[i["Z_P"], 0] = -1.0
    B[i["phi_C"], 1] = p.R
    B[i["phi_P"], 1] = -p.R / c
    B[i["theta_C"], 2] = -p.R / c**2
    B[i["theta_P"], 2] = p.R / c**2
    return B


# ---------------------------------------------------------------- assembly --
@dataclass(frozen=True)
class SystemMatrices:
    """``M q'' + (C + G) q' + K q = Q(t)``; 13 x 13 arrays in the order of ``DOFS``.

    Units follow the coordinates: [kg], [kg m], [kg m^2] in ``M``; [N s/m] ...
    in ``C`` and ``G``; [N/m] ... in ``K``. ``B`` maps the three piston-force sums
    to ``Q`` (see ``load_distribution``).
    """

    M: np.ndarray
    C: np.ndarray
    G: np.ndarray
    K: np.ndarray
    B: np.ndarray

    @property
    def dofs(self) -> tuple[str, ...]:
        return DOFS


#: The variants of the stiffness and damping that ``assemble`` builds: ``"corrected"`` (the
#: model, symmetric) and ``"printed"`` (eq. (10)'s piston/cylinder bracket as printed).
EQUATIONS = ("corrected", "printed")


def assemble(
    params: PumpParameters, *, gyroscopic_sign: int = 1, equations: str = "corrected"
) -> SystemMatrices:
    """Assemble the corrected, symmetric system matrices of eqs. (1)-(14) of [1].

    Parameters
    ----------
    params : PumpParameters
    gyroscopic_sign : {1, -1}
        ``-1`` flips the sign of ``G`` (the spin about -z that the right-hand sides imply,
        instead of the printed +z; ``docs/model.md``, section 3). A model-structure
        variant for testing estimators, not a correction.
    equations : {"corrected", "printed"}
        ``"printed"`` takes the four entries of ``K`` and ``C`` in the ``theta_C`` row
        that eq. (10) prints differently (``simulate.printed.CORRECTED_ENTRIES``: the
        piston/cylinder bracket on ``theta_C - theta_F`` instead of ``theta_C -
        theta_P``) from ``simulate.printed.printed_matrices``; ``K`` and ``C`` are then
        not symmetric. A variant for testing estimators, not a better model.
    """
    if gyroscopic_sign not in (1, -1) or isinstance(gyroscopic_sign, bool):
        raise ValueError(f"gyroscopic_sign must be 1 or -1, got {gyroscopic_sign!r}")
    if equations not in EQUATIONS:
        raise ValueError(f"equations must be one of {EQUATIONS}, got {equations!r}")
    M = shell_mass(params) + rotor_mass(params) + separator_mass(params)
    C = np.zeros((NDOF, NDOF))
    K = np.zeros((NDOF, NDOF))
    for cpl in couplings(params):
        C += cpl.C()
        K += cpl.K()
    if equations == "printed":
        from .printed import CORRECTED_ENTRIES, printed_matrices

        printed = printed_matrices(params)
        for row, col in CORRECTED_ENTRIES:
            i, j = DOF_INDEX[row], DOF_INDEX[col]
            K[i, j] = printed["K"][i, j]
            C[i, j] = printed["C"][i, j]
    for name, A in (("M", M), ("C", C), ("K", K)):
        if not np.all(np.isfinite(A)):
            raise ValueError(f"non-finite entries in {name}; check the parameters")
    G = gyroscopic(params)
    if gyroscopic_sign == -1:
        G = -G
    return SystemMatrices(M=M, C=C, G=G, K=K, B=load_distribution(params))
