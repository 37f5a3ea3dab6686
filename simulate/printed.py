"""Eqs. (1)-(13) of [1] transcribed row by row exactly as printed, typos included.

This is *not* the model used for simulation (see ``simulate.matrices``). It is
an independent, literal transcription kept so that tests and ``docs/model.md``
can show precisely which printed entries break the symmetry that Lagrange's
equations guarantee, and that the corrected matrices differ from the printed
ones at those entries only. Pure notation slips (psi_C written for phi_C in
eqs. (9) and (10), I_Py for I_Py' in eq. (13)) are read as intended, since a
coordinate psi_C does not exist.
"""

from __future__ import annotations

import math

import numpy as np

from .parameters import PumpParameters
from .schema import DOF_INDEX, DOFS

_N = len(DOFS)


def _row(**terms: float) -> np.ndarray:
    r = np.zeros(_N)
    for name, value in terms.items():
        r[DOF_INDEX[name]] += value
    return r


def printed_matrices(p: PumpParameters) -> dict[str, np.ndarray]:
    """Return ``{"M", "C", "G", "K"}`` built from the printed equations, row by row."""
    n, d = p.n, p.delta_0
    s, c = math.sin(d), math.cos(d)
    L = p.L_CF + p.L_PF
    mts = p.m_T + p.m_S
    t2 = math.tan(d) ** 2

    def sw(k: float) -> np.ndarray:
        """The brace of eqs. (1), (3), (5), (6), (10), (11) times ``k``."""
        return k * _row(Z_F=c, Z_P=-c, X_F=s, X_C=-s, theta_C=L * s, theta_F=-p.L_PF * s)

    def bx(j: int, k: float) -> np.ndarray:
        LF, LC = getattr(p, f"L_F{j}"), getattr(p, f"L_C{j}")
        sg = -1.0 if j == 1 else 1.0
        return k * _row(X_F=1.0, theta_F=sg * LF, X_C=-1.0, theta_C=-sg * LC)

    def by(j: int, k: float) -> np.ndarray:
        LF, LC = getattr(p, f"L_F{j}"), getattr(p, f"L_C{j}")
        sg = 1.0 if j == 1 else -1.0
        return k * _row(Y_F=1.0, phi_F=sg * LF, Y_C=-1.0, phi_C=-sg * LC)

    out = {}
    for kind in ("K", "C"):
        S = kind  # coefficient letter
        Sw = getattr(p, f"{S}_Sw")
        Sx = [getattr(p, f"{S}_Sh{j}x") for j in (1, 2, 3)]
        Sy = [getattr(p, f"{S}_Sh{j}y") for j in (1, 2, 3)]
        SV = getattr(p, f"{S}_V")
        SHz = getattr(p, f"{S}_Hz")
        bolts = kind == "K"  # bolts and the separator spring have stiffness only
        rows = {}
        # (1)
        rows["X_F"] = (
            n * s * sw(Sw)
            + bx(1, Sx[0])
            + bx(2, Sx[1])
            + bx(3, Sx[2])
            + (4 * p.K_Box * _row(X_F=1.0, theta_F=p.L_F4) if bolts else 0)
        )
        # (2)
        rows["Y_F"] = (
            by(1, Sy[0])
            + by(2, Sy[1])
            + by(3, Sy[2])
            + (4 * p.K_Boy * _row(Y_F=1.0, phi_F=-p.L_F4) if bolts else 0)
        )
        # (3)
        rows["Z_F"] = (
            n * c * sw(Sw)
            + SV * _row(Z_F=1.0, Z_C=-1.0)
            + (4 * p.K_Boz * _row(Z_F=1.0) if bolts else 0)
        )
        # (4)
        rows["phi_F"] = (
            Sw * p.R**2 * n / 2 * c * _row(phi_F=c, phi_P=-1.0)
            + by(1, Sy[0]) * p.L_F1
            - by(2, Sy[1]) * p.L_F2
            - by(3, Sy[2]) * p.L_F3
            + 0.5 * SV * p.R_V**2 * _row(phi_F=1.0, phi_C=-1.0)
            + (
                -4 * p.K_Boy * _row(Y_F=1.0, phi_F=-p.L_F4) * p.L_F4
                + 4 * p.K_Boz * p.L_b**2 * _row(phi_F=1.0)
                if bolts
                else 0
            )
        )
        # (5)
        rows["theta_F"] = (
            -p.L_PF * n * s * sw(Sw)
            + Sw * n / 2 * p.R**2 / c**2 * _row(theta_F=1.0, theta_P=-1.0)
            - bx(1, Sx[0]) * p.L_F1
            + bx(2, Sx[1]) * p.L_F2
            + bx(3, Sx[2]) * p.L_F3
            + 0.5 * SV * p.R_V**2 * _row(theta_F=1.0, theta_C=-1.0)
            + (
                4 * p.K_Box * _row(X_F=1.0, theta_F=p.L_F4) * p.L_F4
                + 4 * p.K_Boz * p.L_b**2 * _row(theta_F=1.0)
                if bolts
                else 0
            )
        )
        # (6)
        rows["X_C"] = -n * s * sw(Sw) - bx(1, Sx[0]) - bx(2, Sx[1]) - bx(3, Sx[2])
        # (7)
        rows["Y_C"] = -by(1, Sy[0]) - by(2, Sy[1]) - by(3, Sy[2])
        # (8)
        rows["Z_C"] = (
            SHz * n * _row(Z_C=1.0, Z_P=-1.0)
            + SV * _row(Z_C=1.0, Z_F=-1.0)
            + (p.K_P * _row(Z_C=1.0, Z_P=-1.0) if bolts else 0)
        )
        # (9)
        rows["phi_C"] = (
            -by(1, Sy[0]) * p.L_C1
            + by(2, Sy[1]) * p.L_C2
            + by(3, Sy[2]) * p.L_C3
            + SHz * n / 2 * p.R**2 * _row(phi_C=1.0, phi_P=-1.0 / c)
            + 0.5 * SV * p.R_V**2 * _row(phi_C=1.0, phi_F=-1.0)
        )
        # (10) -- as printed: the C_Hz/K_Hz bracket is (theta_C - theta_F)
        rows["theta_C"] = (
            L * s * n * sw(Sw)
            + bx(1, Sx[0]) * p.L_C1
            - bx(2, Sx[1]) * p.L_C2
            - bx(3, Sx[2]) * p.L_C3
            + SHz * n / 2 * p.R**2 / c**4 * _row(theta_C=1.0, theta_F=-1.0)
            + 0.5 * SV * p.R_V**2 * _row(theta_C=1.0, theta_F=-1.0)
        )
        # (11)
        rows["Z_P"] = (
            -n * c * sw(Sw)
            + SHz * n * _row(Z_P=1.0, Z_C=-1.0)
            + (p.K_P * _row(Z_P=1.0, Z_C=-1.0) if bolts else 0)
        )
        # (12)
        rows["phi_P"] = Sw * n / 2 * p.R**2 * _row(
            phi_P=1.0, phi_F=-c
        ) + SHz * n / 2 * p.R**2 * _row(phi_P=1.0 / c**2, phi_C=-1.0 / c)
        # (13)
        rows["theta_P"] = Sw * n / 2 * p.R**2 / c**2 * _row(
            theta_P=1.0, theta_F=-1.0
        ) + SHz * n / 2 * p.R**2 / c**4 * _row(theta_P=1.0, theta_C=-1.0)
        out[kind] = np.array([rows[name] for name in DOFS])

    M = np.zeros((_N, _N))
    i = DOF_INDEX
    lat = p.M_C + p.M_P + n * mts
    cpl = p.M_P * L + n * mts * L - n * p.m_T * p.b
    cpl9 = n * (p.m_T * (L - p.b) + p.m_S * L) + p.M_P * L
    arm = n * (p.m_T * (L - p.b) ** 2 + p.m_S * L**2)
    for name, value in (
        ("X_F", p.M_F),
        ("Y_F", p.M_F),
        ("Z_F", p.M_F),
        ("phi_F", p.I_Fx),
        ("theta_F", p.I_Fy),
    ):
        M[i[name], i[name]] = value  # (1)-(5)
    M[i["X_C"], i["X_C"]] = lat  # (6)
    M[i["X_C"], i["theta_C"]] = -cpl
    M[i["Y_C"], i["Y_C"]] = lat  # (7)
    M[i["Y_C"], i["phi_C"]] = cpl
    M[i["Z_C"], i["Z_C"]] = p.M_C  # (8)
    M[i["phi_C"], i["phi_C"]] = (
        p.I_Cx + arm + n * 0.5 * mts * p.R**2 * t2 + p.M_P * L**2 + n * p.I_T
    )  # (9), psi_C read as phi_C
    M[i["phi_C"], i["Y_C"]] = cpl9
    M[i["theta_C"], i["theta_C"]] = (
        p.I_Cy + arm + n * 0.5 * mts * p.R**2 * (t2 + t2**2) + p.M_P * L**2 + n * p.I_T
    )  # (10)
    M[i["theta_C"], i["theta_P"]] = -mts * n / 2 * p.R**2 * t2 / c**2
    M[i["theta_C"], i["X_C"]] = -cpl9
    M[i["Z_P"], i["Z_P"]] = p.M_P + n * mts  # (11)
    M[i["phi_P"], i["phi_P"]] = p.I_Px + n / 2 * mts * p.R**2 / c**2  # (12)
    M[i["theta_P"], i["theta_P"]] = p.I_Py + n / 2 * mts * p.R**2 / c**4  # (13), I_Py'
    M[i["theta_P"], i["theta_C"]] = -n / 2 * mts * p.R**2 * t2 / c**2
    out["M"] = M

    G = np.zeros((_N, _N))
    G[i["phi_C"], i["theta_C"]] = p.I_Cz * p.omega  # (9)
    G[i["theta_C"], i["phi_C"]] = -p.I_Cz * p.omega  # (10), psi_C read as phi_C
    G[i["phi_P"], i["theta_P"]] = p.I_Pz * p.omega  # (12)
    G[i["theta_P"], i["phi_P"]] = -p.I_Pz * p.omega  # (13)
    out["G"] = G
    return out


#: The entries (row, column) of K and C where the corrected model departs from print.
CORRECTED_ENTRIES: tuple[tuple[str, str], ...] = (("theta_C", "theta_F"), ("theta_C", "theta_P"))
