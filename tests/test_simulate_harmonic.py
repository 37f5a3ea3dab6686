"""The physics the generator, the twin and the bound share (issue 19): channel amplitudes at
given orders (``simulate.points``), batched harmonic solves (``simulate.harmonic``), the
load's exact basis in ``p1``, ``dp`` (``simulate.pressure``) and the toleranced-parameter
set (``simulate.parameters``)."""

from __future__ import annotations

from dataclasses import fields

import numpy as np
import pytest

import simulate
from models.physics_projection import DEFAULT_FIXED
from simulate.dataset import load_config
from simulate.dataset.synth import ChannelSynth
from simulate.harmonic import adjoint_rows, solve_dynamic
from simulate.parameters import (
    NOT_TOLERANCED,
    OPERATING,
    TOLERANCED,
    PumpParameters,
    fixed_fields,
    toleranced_fields,
)
from simulate.points import channel_acceleration, channel_rows
from simulate.pressure import ALL_COURSES, load_sum_basis, load_sum_harmonics
from simulate.solve import dynamic_stiffness, solve_harmonics

P = PumpParameters()
CH = ("P1_x", "P2_x", "P4_y", "P7_z")


# ------------------------------------------------------------- channel amplitudes --
def test_channel_acceleration_is_minus_omega_squared_times_the_rows_with_the_start_phase():
    orders = np.arange(0, 50, 7)
    X = simulate.harmonic_amplitudes(P, orders)
    T = channel_rows(P, CH)
    A = channel_acceleration(X, T, orders, P.omega, 0.4)
    want = -((orders * P.omega) ** 2)[:, None] * (X @ T.T) * np.exp(1j * orders * 0.4)[:, None]
    np.testing.assert_allclose(A, want, rtol=1e-14)
    # the generator's synthesis is this function
    s = ChannelSynth(P.omega, 5000.0, 10, orders)
    np.testing.assert_array_equal(s.amplitudes(X, T, 0.4), A)
    # leading axes are several solutions at once
    stacked = channel_acceleration(np.stack([X, 2 * X]), T, orders, P.omega)
    np.testing.assert_array_equal(stacked[0], channel_acceleration(X, T, orders, P.omega))


def test_channel_rows_read_one_axis_of_the_points_kinematics():
    T = channel_rows(P, ("P4_y", "P7_z"))
    np.testing.assert_array_equal(T[0], simulate.POINTS["P4"].kinematics(P)[1])
    np.testing.assert_array_equal(T[1], simulate.POINTS["P7"].kinematics(P)[2])


# ------------------------------------------------------------------ solves --
def test_a_batched_solve_is_solve_harmonics_per_matrix():
    S = simulate.assemble(P)
    Om = np.arange(7, 50, 7) * P.omega
    Z = dynamic_stiffness(S.M, S.C + S.G, S.K, Om)
    F = np.broadcast_to(S.B @ np.ones(3), (Om.size, 13))
    X = solve_dynamic(np.stack([Z, Z]), np.stack([F, F])[..., None], Om)[..., 0]
    np.testing.assert_allclose(X[1], solve_harmonics(S.M, S.C + S.G, S.K, F, Om), rtol=1e-12)
    T = channel_rows(P, CH)
    W = adjoint_rows(Z, T, Om)  # T Z^-1
    np.testing.assert_allclose(W @ F[..., None], T @ X[0][..., None], rtol=1e-9, atol=0)


def test_a_singular_dynamic_stiffness_is_named():
    with pytest.raises(ValueError, match="singular at one of omega"):
        solve_dynamic(np.zeros((2, 3, 3), complex), np.ones((2, 3, 1)), np.array([1.0, 2.0]))
    Z = np.stack([np.eye(3), np.full((3, 3), np.nan)])
    with pytest.raises(ValueError, match="non-finite harmonic response"):
        solve_dynamic(Z, np.ones((2, 3, 1)))


# ---------------------------------------------------------------- load basis --
@pytest.mark.parametrize("course", ALL_COURSES)
def test_the_load_basis_gives_the_harmonics_at_any_p1_and_dp(course):
    orders = np.arange(0, 200, 7)
    Q0, Q1, Q2 = load_sum_basis(P, orders, course)
    for p1, dp in ((5.5e6, 0.4e6), (7.5e6, 0.8e6), (6.0e6, P.p0)):
        want = load_sum_harmonics(P.replace(p1=p1, dp=dp), orders, course)
        scale = np.abs(want).max()
        np.testing.assert_allclose(Q0 + p1 * Q1 + dp * Q2, want, rtol=0, atol=1e-13 * scale)
    if course == "theoretical":
        assert not np.any(Q2)


def test_below_the_suction_pressure_the_real_course_is_not_the_basis():
    """``a = min(dp, p0)``: for ``dp < p0`` the suction undershoot is ``dp``, not ``p0``."""
    orders = np.arange(0, 100, 7)
    Q0, Q1, Q2 = load_sum_basis(P, orders, "real")
    p = P.replace(dp=0.5 * P.p0)
    got = Q0 + p.p1 * Q1 + p.dp * Q2
    assert not np.allclose(got, load_sum_harmonics(p, orders, "real"), rtol=1e-6)


# ------------------------------------------------------------- the toleranced set --
def test_the_toleranced_set_partitions_the_fields_and_the_default_config_agrees():
    names = {f.name for f in fields(PumpParameters)}
    assert OPERATING | NOT_TOLERANCED | TOLERANCED == names
    assert not (OPERATING & NOT_TOLERANCED) and not (TOLERANCED & (OPERATING | NOT_TOLERANCED))
    assert len(toleranced_fields()) == 50
    fixed = tuple(load_config().units.fixed)
    assert set(fixed) == OPERATING | NOT_TOLERANCED
    # in the order default.toml lists it (models keep DEFAULT_FIXED in their files)
    assert fixed == fixed_fields() == DEFAULT_FIXED
