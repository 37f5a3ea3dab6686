"""The limit rule (simulate.limit_rule.find_limit) on analytic sweeps and on the physics (8)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import simulate
from simulate.limit import DEFAULT_FACTORS, limit_factor, loop_areas, phase_loops
from simulate.limit_rule import find_limit
from simulate.loops import loop_area

NOMINAL_C, NOMINAL_K = 1.86e6, 4.3e7  # Table 1 / Sec. 4 no-wear values [N s/m], [N/m]


def test_analytic_sweep_settles_where_the_change_per_doubling_drops_below_tol():
    # m(f) = 1 + 1/f: from f to 2f it changes by (1/(2f)) / (1 + 1/f) = 1 / (2f + 2),
    # which is below 0.01 exactly for f > 49: the first doubling factor is 64.
    f = np.array(DEFAULT_FACTORS)
    r = find_limit(f, 1 + 1 / f, tol=0.01)
    assert r.factor == 64.0 and r.index == 6
    assert r.bracket == (32.0, 128.0)
    assert r.C_Sw == pytest.approx(64 * NOMINAL_C, rel=1e-15)
    assert r.K_Sw == pytest.approx(64 * NOMINAL_K, rel=1e-15)
    assert r.changes[5, 0] == pytest.approx(1 / 66) and r.changes[6, 0] == pytest.approx(1 / 130)
    # A looser tolerance moves it down: 1/(2f+2) < 0.05 for f > 9, i.e. 16.
    assert find_limit(f, 1 + 1 / f, tol=0.05).factor == 16.0


def test_a_late_change_moves_the_limit_and_no_settling_gives_none():
    f = [1, 2, 4, 8, 16, 32]
    # Quiet, then a jump from 4 to 8, then quiet: the limit is 8 (the rule looks at every
    # later change, not the first quiet one).
    assert find_limit(f, [1, 1, 1, 2, 2, 2]).factor == 8.0
    r = find_limit(f, [1, 2, 4, 8, 16, 32])  # doubles every step: never settles
    assert r.factor is None and r.C_Sw is None and not r.found
    assert r.bracket == (32.0, None)
    # Already settled at the first factor: no previous factor.
    r = find_limit(f, np.full(6, 3.0))
    assert r.factor == 1.0 and r.bracket == (None, 2.0)


def test_every_column_must_settle_and_columns_report_their_own_limit():
    f = np.array([1.0, 2, 4, 8, 16, 32, 64])
    a = np.array([1, 1.5, 1.5, 1.5, 1.5, 1.5, 1.5])  # settles at 2
    b = np.array([1, 2, 3, 4, 5, 5, 5])  # settles at 16
    r = find_limit(f, np.column_stack([a, b]), columns=["A", "B"])
    assert r.factor == 16.0 and r.column_factors == {"A": 2.0, "B": 16.0}
    assert r.column("A").factor == 2.0 and r.column("B").bracket == (8.0, 32.0)
    assert r.column(1).factor == 16.0


def test_params_keyword_scales_its_own_nominal_values():
    p = simulate.PumpParameters().replace(C_Sw=2.0e6, K_Sw=5.0e7)
    r = find_limit([1, 2, 4], [1.0, 1.0, 1.0], params=p)
    assert (r.factor, r.C_Sw, r.K_Sw) == (1.0, 2.0e6, 5.0e7)


@pytest.mark.parametrize(
    ("factors", "measure", "match"),
    [
        ([1, 4, 2], [1, 2, 3], "increase"),
        ([0, 1, 2], [1, 2, 3], "positive"),
        ([1, np.inf, 2], [1, 2, 3], "finite"),
        ([1], [1], "at least 2"),
        ([[1, 2]], [1, 2], "1-D"),
        ([1, 2, 4], [1, 2], r"shape \(3,\)"),
        ([1, 2, 4], [[1, 2, 3]], r"shape \(3,\)"),
        ([1, 2, 4], [1, np.nan, 2], "finite"),
    ],
)
def test_bad_input_raises_a_clear_value_error(factors, measure, match):
    with pytest.raises(ValueError, match=match):
        find_limit(factors, measure)


@pytest.mark.parametrize("tol", [0, -0.1, math.nan, math.inf, True])
def test_bad_tol_is_rejected(tol):
    with pytest.raises(ValueError, match="tol"):
        find_limit([1, 2, 4], [1, 2, 3], tol=tol)


def test_column_names_must_match_the_measure():
    with pytest.raises(ValueError, match="columns"):
        find_limit([1, 2], [[1, 2], [1, 2]], columns=["only one"])


def test_physics_sweep_reproduces_the_generators_limit_factor_8():
    r = limit_factor()  # the generator's rule and value, the one way to it
    assert r.factor == 8.0
    assert r.column_factors == {"P1": 1.0, "P4": 4.0, "P7": 8.0}
    assert r.C_Sw == pytest.approx(8 * NOMINAL_C, rel=1e-15)
    assert r.K_Sw == pytest.approx(8 * NOMINAL_K, rel=1e-15)
    assert r.bracket == (4.0, 16.0)
    # The same numbers from the raw areas, as a user of find_limit would pass them.
    areas = loop_areas(simulate.PumpParameters(), DEFAULT_FACTORS)
    assert find_limit(DEFAULT_FACTORS, areas).factor == 8.0
    np.testing.assert_array_equal(r.measure, areas)


def test_phase_loops_have_the_areas_of_the_limit_measure():
    # Two computations of one revolution: 1024 samples of steady_state here (the area of
    # their band-limited curve, loop_area), the harmonic amplitudes themselves in
    # loop_areas. The orders (<= 196) lie below 1024 / 2, so both are exact and agree to
    # rounding (1e-9 relative leaves room for the FFT and the summation order).
    factors = [1.0, 8.0, 1024.0]
    loops = phase_loops(None, factors, ("P1", "P7"))
    areas = loop_areas(simulate.PumpParameters(), factors, ("P1", "P7"))
    for j, p in enumerate(("P1", "P7")):
        for i in range(len(factors)):
            a = loop_area(loops[p][i, 0], loops[p][i, 1])
            assert a == pytest.approx(areas[i, j], rel=1e-9)
