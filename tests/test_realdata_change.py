"""The change detector on real recordings of other machines (../shared/realdata): the cases
of issue 17, each file's verdict at the default false-alarm rate of 1 %.

Centrifugal pump (6400 Hz, ch0-ch3 accelerometers [m/s^2], ch4 a microphone [Pa]): the
commissioning recording is healthy run 1 at each set point; the set point in the file name
is only a starting value of the speed (the measured speed is 1-3 % higher). Bearing rig
(CWRU, 1797 rpm): the commissioning recording is the first half of the normal recording
(48 kHz); the fault recordings are at 12 kHz (DE12) or 48 kHz (DE48). docs/monitor.md
lists every score and p-value.
"""

from __future__ import annotations

import functools

import pytest
from conftest import REALDATA

from features.readers import read_recording
from models import ChangeDetector

pytestmark = pytest.mark.realdata

PUMP = REALDATA / "centrifugal_pump_cavitation"
CWRU = REALDATA / "cwru_bearing_npz"
ACCELEROMETERS = ("ch0", "ch1", "ch2", "ch3")
ALL_FIVE = ACCELEROMETERS + ("ch4",)
CAVITATION_1000 = (
    "07_1_s1000_cavitation25",
    "08_1_s1000_cavitation50",
    "08_2_s1000_cavitation50",
    "09_1_s1000_cavitation75",
    "10_1_s1000_cavitation100",
    "10_2_s1000_cavitation100",
)
FAULTS = (
    "1797_B_7_DE12",
    "1797_B_7_DE48",
    "1797_IR_7_DE12",
    "1797_IR_7_DE48",
    "1797_IR_14_DE12",
    "1797_IR_21_DE12",
    "1797_ORat6_7_DE12",
    "1797_ORat6_7_DE48",
)


@functools.cache
def pump(name: str, channels: tuple[str, ...] = ACCELEROMETERS) -> dict:
    rec = read_recording(PUMP / f"{name}.dat.gz")
    return {"channels": {c: rec.channels[c] for c in channels}, "fs": rec.fs, "name": name}


@functools.cache
def cwru(name: str) -> dict:
    fs = 12000.0 if name.endswith("DE12") else 48000.0  # the normal file is 48 kHz (SOURCE.md)
    rec = read_recording(CWRU / f"{name}.npz.gz", fs=fs)
    return {"channels": {c: rec.channels[c] for c in ("DE", "FE")}, "fs": rec.fs, "name": name}


@functools.cache
def pump_detector(name: str, rpm: float, channels: tuple[str, ...]) -> ChangeDetector:
    return ChangeDetector().fit(pump(name, channels), shaft_hz=rpm / 60)


@functools.cache
def normal_halves() -> tuple[dict, dict]:
    rec = cwru("1797_Normal")
    n = next(iter(rec["channels"].values())).size // 2
    half = [
        {c: v[:n] for c, v in rec["channels"].items()},
        {c: v[n:] for c, v in rec["channels"].items()},
    ]
    return tuple(
        {"channels": h, "fs": rec["fs"], "name": f"normal {i + 1}/2"} for i, h in enumerate(half)
    )


@functools.cache
def bearing_detector() -> ChangeDetector:
    return ChangeDetector().fit(normal_halves()[0], shaft_hz=1797 / 60)


@pytest.mark.parametrize("channels", [ACCELEROMETERS, ALL_FIVE], ids=["accelerometers", "all five"])
def test_the_second_healthy_run_at_1000_rpm_reads_no_change(channels):
    det = pump_detector("06_1_s1000_healthy", 1000, channels)
    res = det.score(pump("06_2_s1000_healthy", channels), shaft_hz=1000 / 60)
    assert not res.changed, res.changed_most
    # The speed is refined off the set point to the logged ~1011 rpm (RT01), not the
    # motor's supply family at 1034.5 rpm.
    assert 1005 < res.shaft_hz * 60 < 1020


@pytest.mark.parametrize("name", CAVITATION_1000)
@pytest.mark.parametrize("channels", [ACCELEROMETERS, ALL_FIVE], ids=["accelerometers", "all five"])
def test_every_cavitation_level_at_1000_rpm_reads_changed(name, channels):
    det = pump_detector("06_1_s1000_healthy", 1000, channels)
    res = det.score(pump(name, channels), shaft_hz=1000 / 60)
    assert res.changed and res.change_p_value < 1e-10


@pytest.mark.parametrize(
    "healthy, cavitating, rpm",
    [
        ("01_1_s700_healthy", "05_1_s700_cavitation100", 700),
        ("11_1_s1200_healthy", "15_1_s1200_cavitation100", 1200),
    ],
)
def test_full_cavitation_at_700_and_1200_rpm_reads_changed(healthy, cavitating, rpm):
    det = pump_detector(healthy, rpm, ACCELEROMETERS)
    res = det.score(pump(cavitating), shaft_hz=rpm / 60)
    assert res.changed and res.change_p_value < 1e-10


def test_the_second_half_of_the_normal_bearing_recording_reads_no_change():
    res = bearing_detector().score(normal_halves()[1], shaft_hz=1797 / 60)
    assert not res.changed, res.changed_most


@pytest.mark.parametrize("name", FAULTS)
def test_every_seeded_bearing_fault_reads_changed(name):
    res = bearing_detector().score(cwru(name), shaft_hz=1797 / 60)
    assert res.changed and res.change_p_value < 1e-10
    if name.endswith("DE12"):  # bands above 0.8 x 6 kHz cannot be compared: said so
        assert any("Nyquist" in w for w in res.warnings)
