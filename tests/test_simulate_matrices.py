"""Matrices of eqs. (1)-(14): symmetry, definiteness, the printed typos, stability, kinematics."""

import numpy as np
import pytest

from simulate import DOFS, POINTS, PumpParameters, assemble, modes, swash_plate_wear
from simulate.matrices import bearings, couplings, swash_plate
from simulate.points import MeasurementPoint
from simulate.printed import CORRECTED_ENTRIES, printed_matrices

IDX = {n: i for i, n in enumerate(DOFS)}


def test_dof_order_is_eq_14():
    assert DOFS == (
        "X_F",
        "Y_F",
        "Z_F",
        "phi_F",
        "theta_F",
        "X_C",
        "Y_C",
        "Z_C",
        "phi_C",
        "theta_C",
        "Z_P",
        "phi_P",
        "theta_P",
    )


@pytest.mark.parametrize("factor", [1.0, 1e4])
def test_lagrangian_structure_M_K_spd_C_psd_G_skew(factor):
    S = assemble(swash_plate_wear(PumpParameters(), factor))
    # Exact symmetry: every coupling contributes k a a^T, which is symmetric in floating point.
    np.testing.assert_array_equal(S.M, S.M.T)
    np.testing.assert_array_equal(S.K, S.K.T)
    np.testing.assert_array_equal(S.C, S.C.T)
    np.testing.assert_array_equal(S.G, -S.G.T)
    assert np.linalg.eigvalsh(S.M).min() > 0
    assert np.linalg.eigvalsh(S.K).min() > 0
    # C is a sum of c a a^T with c >= 0: PSD up to round-off relative to its largest entry.
    assert np.linalg.eigvalsh(S.C).min() > -1e-12 * np.abs(S.C).max()
    np.testing.assert_array_equal(np.diag(S.G), 0.0)


def test_printed_equations_break_symmetry_only_at_the_eq10_piston_bracket():
    p = PumpParameters()
    printed = printed_matrices(p)
    S = assemble(p)
    for name in ("K", "C"):
        A = printed[name]
        asym = np.abs(A - A.T) > 1e-12 * np.abs(A).max()
        pairs = {(DOFS[i], DOFS[j]) for i, j in zip(*np.nonzero(asym), strict=True)}
        # As printed, eq. (10) attaches the K_Hz/C_Hz bracket to theta_F instead of theta_P.
        assert pairs == {
            ("theta_C", "theta_F"),
            ("theta_F", "theta_C"),
            ("theta_C", "theta_P"),
            ("theta_P", "theta_C"),
        }
        diff = ~np.isclose(A, getattr(S, name), rtol=1e-13, atol=0)
        changed = {(DOFS[i], DOFS[j]) for i, j in zip(*np.nonzero(diff), strict=True)}
        assert changed == set(CORRECTED_ENTRIES)
    # M and G are symmetric / skew as printed and are used unchanged.
    np.testing.assert_allclose(printed["M"], S.M, rtol=1e-14)
    np.testing.assert_allclose(printed["G"], S.G, rtol=1e-14)
    np.testing.assert_allclose(printed["M"], printed["M"].T, rtol=1e-14)


def test_corrected_eq10_entry_matches_eq13_by_symmetry():
    p = PumpParameters()
    S = assemble(p)
    k_hz = 0.5 * p.n * p.K_Hz * p.R**2 / np.cos(p.delta_0) ** 4
    assert S.K[IDX["theta_C"], IDX["theta_P"]] == pytest.approx(-k_hz)
    assert S.K[IDX["theta_P"], IDX["theta_C"]] == pytest.approx(-k_hz)
    # The printed (theta_C, theta_F) entry holds the misplaced -k_hz on top of the other terms.
    printed = printed_matrices(p)["K"]
    assert S.K[IDX["theta_C"], IDX["theta_F"]] == pytest.approx(
        printed[IDX["theta_C"], IDX["theta_F"]] + k_hz, rel=1e-12
    )


def test_four_K_Boz_L_b_squared_kept_as_printed():
    p = PumpParameters()
    S = assemble(p)
    bolts_tilt = S.K[IDX["phi_F"], IDX["phi_F"]]
    # Remove every other contribution to the phi_F diagonal and compare with 4 K_Boz L_b^2.
    others = sum(c.k * c.a[IDX["phi_F"]] ** 2 for c in couplings(p) if c.name != "bolts_tilt_x")
    assert bolts_tilt - others == pytest.approx(4 * p.K_Boz * p.L_b**2, rel=1e-9)


def test_gyroscopic_signs_as_printed():
    p = PumpParameters()
    G = assemble(p).G
    assert G[IDX["phi_C"], IDX["theta_C"]] == pytest.approx(p.I_Cz * p.omega)
    assert G[IDX["theta_P"], IDX["phi_P"]] == pytest.approx(-p.I_Pz * p.omega)


@pytest.mark.parametrize("factor", [1.0, 8.0, 1e4])
def test_system_is_stable_along_the_wear_sweep(factor):
    m = modes(swash_plate_wear(PumpParameters(), factor))
    assert m.is_stable
    assert m.eigenvalues.real.max() < 0


def test_five_bolt_mounted_modes_are_almost_undamped():
    m = modes(PumpParameters())
    light = m.lightly_damped(0.01)
    assert light.size == 5
    # Their decay time constants are seconds (the "of the order of 10 s").
    pairs = m.eigenvalues[(m.eigenvalues.imag > 0) & (m.damping_ratio < 0.01)]
    assert (-1 / pairs.real).max() > 5.0


def test_undamped_frequencies_ascending_and_from_generalised_eigenproblem():
    p = PumpParameters()
    m = modes(p)
    assert np.all(np.diff(m.frequency_hz) > 0)
    S = assemble(p)
    # Independent: eigenvalues of the symmetric matrix L^-1 K L^-T, L the Cholesky factor of M.
    L = np.linalg.cholesky(S.M)
    Li = np.linalg.solve(L, np.eye(13))
    w2 = np.sort(np.linalg.eigvalsh(Li @ S.K @ Li.T))
    np.testing.assert_allclose(m.frequency_hz, np.sqrt(w2) / (2 * np.pi), rtol=1e-9)


def test_point_kinematics_reproduce_the_bearing_brackets():
    """A bearing couples one physical point of shell and rotor: its bracket is u_shell - u_rotor."""
    p = PumpParameters()
    z_bearing = {1: -p.L_F1, 2: p.L_F2, 3: p.L_F3}
    for cpl, (j, axis) in zip(
        bearings(p), [(1, 0), (1, 1), (2, 0), (2, 1), (3, 0), (3, 1)], strict=True
    ):
        pos = (0.0, 0.0, z_bearing[j])
        shell = MeasurementPoint("s", "shell", pos).kinematics(p)[axis]
        rotor = MeasurementPoint("r", "rotor", pos).kinematics(p)[axis]
        np.testing.assert_allclose(cpl.a, shell - rotor, atol=1e-15)


def test_swash_plate_bracket_is_the_normal_relative_motion_at_the_plate():
    """The Sw brace = plate normal (sin d, 0, cos d) . (shell - rotor) at the contact, minus Z_P."""
    p = PumpParameters()
    normal = swash_plate(p)[0].a / 1.0
    pos = (0.0, 0.0, -p.L_PF)
    shell = MeasurementPoint("s", "shell", pos).kinematics(p)
    rotor = MeasurementPoint("r", "rotor", pos).kinematics(p)
    n_vec = np.array([np.sin(p.delta_0), 0.0, np.cos(p.delta_0)])
    expected = n_vec @ shell - n_vec[0] * rotor[0]
    expected[IDX["Z_P"]] -= np.cos(p.delta_0)  # the shoes ride with the separator in z
    np.testing.assert_allclose(normal, expected, atol=1e-15)


def test_default_points_and_axes():
    assert [POINTS[f"P{k}"].axis for k in range(1, 8)] == ["x", "x", "x", "y", "y", "y", "z"]
    assert POINTS["P2"].body == "rotor" and POINTS["P1"].body == "shell"
    with pytest.raises(ValueError, match="body"):
        MeasurementPoint("Q", "casing", (0, 0, 0))
