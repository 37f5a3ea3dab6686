"""PumpParameters: Table 1 of Łatas & Stojek, TOML round trip, validation, wear."""

import math

import pytest

import simulate
from simulate import PumpParameters, element_wear, swash_plate_wear
from simulate.parameters import WEAR_ELEMENTS, consistent_geometry, geometry_residual

# Table 1 of the paper, typed in again here (independently of the dataclass defaults).
TABLE_1 = {
    "M_F": 12.863,
    "I_Fx": 614.710e-4,
    "I_Fy": 621.985e-4,
    "M_C": 2.837,
    "I_Cx": 106.007e-4,
    "I_Cy": 105.998e-4,
    "I_Cz": 24.950e-4,
    "M_P": 0.082,
    "I_Px": 0.246e-4,
    "I_Py": 0.246e-4,
    "I_Pz": 0.437e-4,
    "m_S": 0.016,
    "m_T": 0.048,
    "I_T": 0.127e-4,
    "K_V": 9.80e9,
    "C_V": 3.60e7,
    "K_Hz": 1.20e7,
    "C_Hz": 3.40e4,
    "K_Sh1x": 1.60e9,
    "K_Sh1y": 1.60e9,
    "C_Sh1x": 1.00e7,
    "C_Sh1y": 1.00e7,
    "K_Sh2x": 3.42e7,
    "K_Sh2y": 3.42e7,
    "C_Sh2x": 1.00e5,
    "C_Sh2y": 1.00e5,
    "K_Sh3x": 4.32e7,
    "K_Sh3y": 4.32e7,
    "C_Sh3x": 2.00e5,
    "C_Sh3y": 2.00e5,
    "K_P": 4.67e4,
    "K_Box": 4.00e7,
    "K_Boy": 4.00e7,
    "K_Boz": 1.00e8,
    "L_CF": 3.5e-3,
    "L_PF": 62.0e-3,
    "L_F1": 55.5e-3,
    "L_F2": 60.5e-3,
    "L_F3": 86.7e-3,
    "L_F4": 120.0e-3,
    "L_C1": 59.0e-3,
    "L_C2": 57.0e-3,
    "L_C3": 83.2e-3,
    "L_b": 42.5e-3,
    "R": 22.5e-3,
    "R_V": 22.5e-3,
    "b": 30.0e-3,
    "A": 1.77e-4,
    "delta_0": 0.3,
    "p0": 0.11e6,
    "p1": 6.60e6,
    "dp": 0.60e6,
    # values given in the text: n = 7, omega = 157 rad/s, no-wear C_Sw and K_Sw (Sec. 4)
    "n": 7,
    "omega": 157.0,
    "C_Sw": 1.86e6,
    "K_Sw": 4.3e7,
}


def test_defaults_reproduce_table_1_of_latas_stojek():
    p = PumpParameters()
    for name, value in TABLE_1.items():
        # Exact: both sides are the same decimal literals.
        assert getattr(p, name) == value, name


def test_pressure_shape_defaults_are_the_documented_choices():
    p = PumpParameters()
    assert p.ramp_width == pytest.approx(math.radians(10))
    assert p.delivery_start == pytest.approx(-math.pi / 2)
    assert p.ring_decay == pytest.approx(math.radians(15))
    assert p.ring_period == pytest.approx(math.radians(20))


def test_table_1_bearing_positions_are_consistent_from_both_mass_centres():
    # L_C1 = L_F1 + L_CF, L_C2 = L_F2 - L_CF, L_C3 = L_F3 - L_CF hold in Table 1 to the
    # printed digits (round-off of the decimal literals only).
    assert geometry_residual(PumpParameters()) < 1e-12
    moved = consistent_geometry(PumpParameters(L_F2=0.070))
    assert moved.L_C2 == pytest.approx(0.070 - 3.5e-3, abs=1e-15)


def test_toml_round_trip_is_exact(tmp_path):
    p = PumpParameters(K_Sw=8.6e7, omega=150.123456789, n=9, delta_0=0.2999999999999)
    path = tmp_path / "params.toml"
    p.to_toml(path)
    assert PumpParameters.from_toml(path) == p


def test_toml_pump_table_and_partial_file(tmp_path):
    path = tmp_path / "p.toml"
    path.write_text("[pump]\nK_Sw = 8.6e7\nn = 5\n")
    p = PumpParameters.from_toml(path)
    assert p.K_Sw == 8.6e7 and p.n == 5 and p.M_F == TABLE_1["M_F"]


@pytest.mark.parametrize(
    "text, field",
    [
        ("K_Sw_typo = 1.0\n", "K_Sw_typo"),
        ("M_F = -1.0\n", "M_F"),
        ("I_Cz = 0.0\n", "I_Cz"),
        ("K_V = 0\n", "K_V"),
        ("A = -1e-4\n", "A"),
        ("delta_0 = 1.6\n", "delta_0"),
        ("delta_0 = 0.0\n", "delta_0"),
        ("n = 0\n", "n"),
        ("n = 2.5\n", "n"),
        ("C_V = -1.0\n", "C_V"),
        ('omega = "fast"\n', "omega"),
    ],
)
def test_invalid_toml_values_name_the_field(tmp_path, text, field):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ValueError, match=field) as err:
        PumpParameters.from_toml(path)
    assert str(path) in str(err.value)


def test_missing_or_malformed_toml_names_the_file(tmp_path):
    with pytest.raises(ValueError, match="no such parameter file"):
        PumpParameters.from_toml(tmp_path / "absent.toml")
    bad = tmp_path / "broken.toml"
    bad.write_text("K_Sw = = 3\n")
    with pytest.raises(ValueError, match="broken.toml"):
        PumpParameters.from_toml(bad)


def test_parameters_are_frozen():
    p = PumpParameters()
    with pytest.raises(AttributeError):
        p.K_Sw = 1.0  # type: ignore[misc]


def test_swash_plate_wear_scales_both_coefficients():
    w = swash_plate_wear(PumpParameters(), 10.0)
    assert w.C_Sw == pytest.approx(1.86e7) and w.K_Sw == pytest.approx(4.3e8)
    assert w.K_V == TABLE_1["K_V"]
    for bad in (0.0, -2.0, math.inf, math.nan):
        with pytest.raises(ValueError, match="finite and > 0"):
            swash_plate_wear(PumpParameters(), bad)


@pytest.mark.parametrize("factor", [0.7, 1.3])
def test_element_wear_takes_any_positive_factor_softening_included(factor):
    """A bearing or the valve plate may lose stiffness (factor < 1) as well as gain it."""
    base = PumpParameters()
    for element in ("bearing2", "valve_plate"):
        worn = element_wear(base, element, factor)
        for name in WEAR_ELEMENTS[element]:
            assert getattr(worn, name) == pytest.approx(getattr(base, name) * factor)
    with pytest.raises(ValueError, match="finite and > 0"):
        element_wear(base, "bearing2", 0.0)


def test_separator_spring_is_a_wear_element_of_K_P_only():
    base = PumpParameters()
    assert WEAR_ELEMENTS["separator_spring"] == ("K_P",)
    worn = element_wear(base, "separator_spring", 0.5)
    assert worn.K_P == base.K_P * 0.5
    assert {k for k, v in worn.to_dict().items() if v != base.to_dict()[k]} == {"K_P"}


@pytest.mark.parametrize("element", sorted(WEAR_ELEMENTS))
def test_element_wear_touches_only_its_element(element):
    base = PumpParameters()
    worn = element_wear(base, element, 3.0)
    for name, value in base.to_dict().items():
        expected = value * 3.0 if name in WEAR_ELEMENTS[element] else value
        assert getattr(worn, name) == pytest.approx(expected), name


def test_unknown_wear_element():
    with pytest.raises(ValueError, match="element"):
        simulate.element_wear(PumpParameters(), "impeller", 2.0)
