"""One home per rule: the harmonic solve, the near-resonance rule and the result types."""

import json
import math

import numpy as np
import pytest

from simulate import PumpParameters, harmonic_response
from simulate.dataset.plan import light_modes
from simulate.limit import limit_factor
from simulate.limit_rule import LimitResult
from simulate.solve import solve_harmonics
from simulate.sweep import RESONANCE_BAND, SpeedSweep, resonance_margin, speed_sweep


def test_a_harmonic_on_an_undamped_mode_is_a_value_error_naming_the_frequency():
    # 1 DOF, m = 1 kg, k = 4 N/m, no damping: Z(2 rad/s) = 0 exactly.
    with pytest.raises(ValueError, match=r"singular at omega = 2\.0 rad/s"):
        harmonic_response([[1.0]], [[0.0]], [[4.0]], [1.0], 2.0)
    with pytest.raises(ValueError, match=r"singular at one of omega = \[1\.0, 2\.0\] rad/s"):
        solve_harmonics(np.eye(1), np.zeros((1, 1)), 4 * np.eye(1), np.ones((2, 1)), [1.0, 2.0])
    # Away from it, X = 1 / (k - m w^2) = 1 / 3 m exactly.
    assert harmonic_response([[1.0]], [[0.0]], [[4.0]], [1.0], 1.0)[0] == 1 / 3


def test_speed_sweep_flags_exactly_the_speeds_the_generator_would_refuse():
    # Piston order 7 crosses the lightly damped 222.5 Hz mode near 1907 rpm. At every speed
    # of the sweep, "near" must be the generator's margin rule at that speed, and the
    # sweep must see both sides (else the comparison proves nothing).
    p = PumpParameters()
    rpm = np.linspace(1840.0, 1980.0, 15)
    sw = speed_sweep(p, rpm, ["P1"], harmonics=98)
    assert sw.near.any() and not sw.near.all()
    for s, speed in enumerate(rpm):
        q = p.replace(omega=speed * math.pi / 30.0)
        margin = resonance_margin(q.omega, q.n, 98, light_modes(q, 0.01))
        assert bool(sw.near[s]) == (margin < RESONANCE_BAND), speed
    assert sw.clear_ranges()[0][0] == 1840.0


def test_speed_sweep_and_limit_results_are_frozen_and_strict_json():
    sw = speed_sweep(PumpParameters(), np.array([1400.0, 1500.0]), ["P1", "P7"], harmonics=49)
    assert isinstance(sw, SpeedSweep)
    with pytest.raises(AttributeError):
        sw.rpm = None  # frozen
    d = json.loads(json.dumps(sw.to_dict(), allow_nan=False))
    assert d["points"] == ["P1", "P7"] and len(d["rms"]) == 2
    lim = limit_factor()
    assert isinstance(lim, LimitResult)
    assert set(lim.to_dict()) == {
        "limit_factor",
        "per_point",
        "factors",
        "areas",
        "tol",
        "course",
        "element",
    }
    assert lim.factor == 8.0
    assert lim.C_Sw == pytest.approx(8 * 1.86e6, rel=1e-15)
    json.dumps(lim.to_dict(), allow_nan=False)
