"""models.twin reads the change since commissioning, says which element changed, and refuses
calibrations that are not of a pump as stated (issues 16 and 18).

Recordings as in ``tests/test_models_twin.py`` (the generator's synthesis, 10 kHz, 0.5 s,
28 piston orders); a pump that is not the twin's model is made with ``simulate``'s world
options (``simulate.assemble(gyroscopic_sign=, equations=)``, the ``ported`` course) or by
changing the recording after synthesis (sensor gain, sign). Every calibration here takes a
few seconds, so each twin is a module fixture.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers import CH7, FS, OP_A, OP_B, unit_params

import simulate
from models.twin import calibrate, load_twin
from models.twin.checks import CalibrationError
from models.twin.hypotheses import PRIORS
from models.twin.reference import absolute, restrict
from simulate.dataset.synth import ChannelSynth, channel_rows

TOP = 196


def synth(
    params,
    op,
    f,
    phi,
    snr,
    *,
    course="real",
    seed=0,
    changes=None,
    structure=None,
    gains=None,
    duration=0.5,
):
    """Like ``helpers.recording``, with other elements' factors, a model-structure variant
    and channel gains (applied to the clean signal, before the noise)."""
    omega, p1, dp = op
    p = simulate.swash_plate_wear(params.replace(omega=omega, p1=p1, dp=dp), f)
    for element, x in (changes or {}).items():
        p = simulate.element_wear(p, element, x)
    orders = np.arange(0, TOP + 1, p.n)
    system = simulate.assemble(p, **(structure or {}))
    X = simulate.harmonic_amplitudes(p, orders, course=course, system=system)
    n = int(round(FS * duration))
    s = ChannelSynth(omega, FS, n, orders)
    A = s.amplitudes(X, channel_rows(p, CH7), phi)
    x = s.evaluate(A)
    if gains is not None:
        x = x * np.asarray(gains)[None, :]
    rms = np.sqrt(0.5 * np.sum(np.abs(A[1:]) ** 2, axis=0)) * (1 if gains is None else gains)
    if math.isfinite(snr):
        x = x + np.random.default_rng(seed).standard_normal(x.shape) * rms * 10 ** (-snr / 20)
    return {
        "channels": {c: x[:, i].astype(np.float32) for i, c in enumerate(CH7)},
        "fs": FS,
        "name": f"f={f:g}",
    }


@pytest.fixture(scope="module")
def truth():
    return unit_params(3)


@pytest.fixture(scope="module")
def twin(truth):
    """Calibrated on one 30 dB commissioning recording at OP_A, the real course."""
    return calibrate(synth(truth, OP_A, 1.0, 0.4, 30.0, seed=11), courses=("real",))


@pytest.fixture(scope="module")
def ported(truth):
    """A pump whose pressure course is of another family (port ripple: ``ported``), which
    the twin's two courses are not; calibrated on it."""
    return calibrate(
        synth(truth, OP_A, 1.0, 0.4, 30.0, seed=12, course="ported"), courses=("real",)
    )


# ------------------------------------------------------------- the reference --
def test_at_the_commissioning_operating_point_the_reference_is_exact(truth, twin):
    """Another recording of the pump as commissioned, at the same speed and load: nothing
    changed, and the swash-plate interval holds 1."""
    est = twin.identify(synth(truth, OP_A, 1.0, 2.2, 30.0, seed=21))
    assert est.consistent
    assert est.element in ("none", "swash_plate") and est.grade == "healthy"
    assert est.interval[0] <= 1.0 + 1e-9 and est.interval[1] < 1.3
    assert est.reference == twin.references[0].name
    assert set(est.element_probabilities) == set(PRIORS)
    assert sum(est.element_probabilities.values()) == pytest.approx(1.0)


def test_a_course_of_another_family_cancels_at_the_commissioning_operating_point(truth, ported):
    """The twin's model does not contain the ``ported`` course. At the commissioning
    operating point the commissioning recording is the reference and the course's
    difference cancels: a worn pump there is read within its interval, which the calibrated
    model alone cannot do. At another operating point the difference (a tenth of the
    recording's energy) cannot be carried over reliably, and the twin says so instead of
    answering."""
    worn = synth(truth, OP_A, 3.0, 1.3, 30.0, seed=32, course="ported")
    est = ported.identify(worn)
    assert est.consistent and est.interval[0] <= 3.0 <= est.interval[1], est.warnings
    assert est.grade == "mild"
    assert not ported.identify(worn, relative=False, elements=False).consistent
    elsewhere = ported.identify(synth(truth, OP_B, 3.0, 1.3, 30.0, seed=33, course="ported"))
    assert not elsewhere.consistent
    assert any("cannot be read here" in w for w in elsewhere.warnings)


def test_commissioned_at_two_operating_points_each_is_the_exact_reference_at_its_own(truth):
    """The ``ported`` pump commissioned at both operating points: a worn recording at the
    second is read against the second commissioning recording (nearest in speed), exactly,
    where the twin commissioned at the first alone says it cannot read it."""
    both = calibrate(
        [
            synth(truth, OP_A, 1.0, 0.4, 30.0, seed=12, course="ported") | {"name": "at A"},
            synth(truth, OP_B, 1.0, 2.0, 30.0, seed=13, course="ported") | {"name": "at B"},
        ],
        courses=("real",),
    )
    assert [r.name for r in both.references] == ["at A", "at B"]
    est = both.identify(synth(truth, OP_B, 3.0, 1.3, 30.0, seed=33, course="ported"))
    assert est.reference == "at B"
    assert est.consistent and est.interval[0] <= 3.0 <= est.interval[1], est.warnings
    assert est.grade == "mild"


def test_the_model_alone_restricted_to_fewer_orders_is_the_same_as_restricted_first(twin):
    """A later recording with fewer piston orders below its Nyquist frequency is read at the
    orders both share (``restrict``); the calibrated model alone (``absolute``, no course
    correction) must restrict as the reference does, in either order."""
    rm = twin.reference_for(twin.references[0].shaft_hz)
    sub = rm.reference.orders[:-3]
    a, b = restrict(absolute(rm), sub), absolute(restrict(rm, sub))
    assert a.load is None and b.load is None
    for name in ("A0b", "m0", "D", "w", "var_D", "dlog0"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    np.testing.assert_array_equal(a.reference.orders, sub)


# ------------------------------------------------------------- hypotheses --
def test_another_elements_change_is_named_and_not_read_as_swash_plate_wear(truth, twin):
    """Bearing 2 stiffer and more damped by 1.5 after commissioning, the swash plate new."""
    est = twin.identify(synth(truth, OP_B, 1.0, 0.8, 30.0, seed=41, changes={"bearing2": 1.5}))
    assert est.consistent
    assert "bearing2" in est.element and est.element_probability > 0.5
    # its factor reads within 10 % (a 90 % interval misses the truth one time in ten: the
    # coverage is measured by benchmarks.twin, not asserted on one recording)
    assert abs(math.log(est.element_factor / 1.5)) < 0.1
    if est.element == "bearing2":  # the swash plate unchanged: no swash-plate grade
        assert est.grade is None and any("no swash-plate grade" in w for w in est.warnings)


def test_a_sensor_gain_drift_is_not_read_as_wear(truth, twin):
    """Every channel 10 % hotter than at commissioning, moderate wear (f = 5): within the
    common gain drift every hypothesis allows, so the reading holds the truth."""
    rec = synth(truth, OP_B, 5.0, 0.5, 30.0, seed=51, gains=[1.1] * 7)
    est = twin.identify(rec)
    assert est.consistent and est.grade == "moderate"
    # within 10 % (the 90 % intervals' coverage is benchmarks.twin's to measure); without
    # the drift in the model a 10 % level change reads as a different factor
    assert abs(math.log(est.factor / 5.0)) < 0.1


def test_a_flipped_sensor_is_the_sensor_sign_hypothesis(truth, twin):
    gains = [1.0, 1.0, 1.0, -1.0, 1.0, 1.0, 1.0]  # P4_y reversed
    est = twin.identify(synth(truth, OP_B, 1.0, 0.5, 30.0, seed=52, gains=gains))
    assert est.element == "sensor_sign" and est.element_channel == "P4_y"
    assert est.grade is None


def test_a_speed_ripple_is_tracked_out(truth, twin):
    """The shaft speed rippling +-0.3 % once per revolution (the angle-domain model, which
    computed order tracking undoes): the recording is resampled to the shaft angle and read
    as the pump it is."""
    omega, p1, dp = OP_B
    p = simulate.swash_plate_wear(truth.replace(omega=omega, p1=p1, dp=dp), 3.0)
    orders = np.arange(0, TOP + 1, 7)
    X = simulate.harmonic_amplitudes(p, orders, course="real")
    A = ChannelSynth(omega, FS, 5000, orders).amplitudes(X, channel_rows(p, CH7), 0.3)
    t = np.arange(5000) / FS
    theta = omega * t + 0.003 * np.sin(omega * t + 0.4)
    x = (np.exp(1j * np.outer(theta, orders)) @ A).real
    rms = np.sqrt(0.5 * np.sum(np.abs(A[1:]) ** 2, axis=0))
    x += np.random.default_rng(61).standard_normal(x.shape) * rms * 10 ** (-30 / 20)
    rec = {"channels": {c: x[:, i] for i, c in enumerate(CH7)}, "fs": FS, "name": "ripple"}
    est = twin.identify(rec)
    assert est.tracked and est.speed_rms == pytest.approx(0.003 / math.sqrt(2), rel=0.25)
    assert est.consistent and est.interval[0] <= 3.0 <= est.interval[1]


def test_the_estimate_and_the_twin_file_carry_the_hypotheses(truth, twin, tmp_path):
    back = load_twin(twin.save(tmp_path / "twin.zip"))
    assert back.gyroscopic_sign == twin.gyroscopic_sign
    assert len(back.references) == 1
    np.testing.assert_array_equal(back.references[0].y, twin.references[0].y)
    rec = synth(truth, OP_B, 2.5, 1.0, 30.0, seed=71)
    a, b = twin.identify(rec), back.identify(rec)
    assert a.factor == b.factor and a.element_probabilities == b.element_probabilities
    d = a.to_dict()
    for key in ("element", "element_probability", "element_probabilities", "element_factor"):
        assert key in d


# ----------------------------------------------------------- calibration --
def test_the_handedness_is_calibrated(truth):
    """A pump whose gyroscopic terms have the other sign (the paper leaves the rotation's
    handedness open): the calibration finds it and reads the pump as it is."""
    structure = {"gyroscopic_sign": -1}
    tw = calibrate(
        synth(truth, OP_A, 1.0, 0.4, 30.0, seed=81, structure=structure), courses=("real",)
    )
    assert tw.gyroscopic_sign == -1 and any("handedness" in w for w in tw.info["warnings"])
    est = tw.identify(synth(truth, OP_B, 3.0, 1.0, 30.0, seed=82, structure=structure))
    assert est.consistent and abs(math.log(est.factor / 3.0)) < 0.1


def test_a_sensor_chain_off_by_the_same_factor_throughout_is_refused(truth):
    """--units g on data in m/s^2: every sample 9.8 x smaller. The level can only be met by
    moving the piston area and the gains far outside their priors, or an absurd p1."""
    rec = synth(truth, OP_A, 1.0, 0.4, 30.0, seed=91)
    rec["channels"] = {c: v / 9.80665 for c, v in rec["channels"].items()}
    with pytest.raises(CalibrationError, match="delivery pressure|prior SDs|overall level"):
        calibrate(rec, courses=("real",), handedness=False)


def test_swapped_channels_are_refused_naming_a_channel(truth):
    rec = synth(truth, OP_A, 1.0, 0.4, 30.0, seed=92)
    ch = rec["channels"]
    ch["P1_x"], ch["P4_y"] = ch["P4_y"], ch["P1_x"]
    with pytest.raises(CalibrationError, match=r"channel P\d_[xyz]: the model explains"):
        calibrate(rec, courses=("real",), handedness=False)


def test_the_same_recording_twice_is_refused(truth):
    rec = synth(truth, OP_A, 1.0, 0.4, 30.0, seed=93)
    with pytest.raises(CalibrationError, match="same recording"):
        calibrate([rec, dict(rec, name="copy")], courses=("real",), handedness=False)


def test_a_worn_commissioning_recording_is_questioned(truth):
    """Commissioning on a pump already worn (f = 3): the twin is built (the user may know
    better), with a warning that names the recording and its own wear."""
    tw = calibrate(synth(truth, OP_A, 3.0, 0.4, 30.0, seed=94), courses=("real",), handedness=False)
    assert any("looks worn already" in w for w in tw.info["warnings"])
    assert tw.info["commissioning_wear"]["factor"] >= 2.0


def test_checks_are_recorded_and_the_refusal_can_be_lifted(truth):
    rec = synth(truth, OP_A, 1.0, 0.4, 30.0, seed=95)
    rec["channels"] = {c: v / 9.80665 for c, v in rec["channels"].items()}
    tw = calibrate(rec, courses=("real",), handedness=False, refuse=False)
    checks = tw.info["checks"]
    assert not checks["usable"] and checks["problems"]
    assert set(checks["shifts"]) >= {"masses", "interfaces", "geometry"}
