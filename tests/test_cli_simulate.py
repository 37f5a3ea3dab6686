"""``python -m pipelines.simulate``: files, CSV numbers, printed tables, errors, speed sweep."""

from __future__ import annotations

import contextlib
import io
import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import simulate
from pipelines import simulate as cli
from pipelines.cli import run
from simulate.sweep import rms_acceleration

ROOT = Path(__file__).resolve().parents[1]
# Small but valid: 24 harmonics (shaft orders 0, 7, ..., 21) reach 600 Hz < fs/2 = 2 kHz.
FAST = ["--fs", "4000", "--duration", "0.05", "--harmonics", "24", "--wear", "1,8"]
FIGURES = [
    "pressure_courses.png",
    "acceleration.png",
    "phase_courses.png",
    "phase_wear_P1.png",
    "phase_wear_P4.png",
    "phase_wear_P7.png",
]
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def base_run(tmp_path_factory):
    """One default-points run shared by several tests: (output dir, stdout)."""
    out = tmp_path_factory.mktemp("sim")
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        code = cli.main([*FAST, "--out", str(out)])
    assert code == 0
    return out, buf.getvalue()


def test_writes_every_figure_as_png_and_the_csv(base_run):
    out, _ = base_run
    for name in [*FIGURES, "signals.csv"]:
        assert (out / name).is_file(), name
    for name in FIGURES:
        assert (out / name).read_bytes()[:8] == PNG_MAGIC, name
    # atomic writes leave no temporary files behind
    assert not list(out.glob(".*.tmp"))


def test_csv_holds_the_steady_state_along_each_points_axis(base_run):
    out, _ = base_run
    data = np.genfromtxt(out / "signals.csv", delimiter=",", names=True)
    ref = simulate.steady_state(
        simulate.PumpParameters(), 4000.0, 0.05, course="real", harmonics=24
    )
    assert len(data) == len(ref.t) == 200
    # %.10e in the file: 11 significant digits, so 1e-9 relative covers the rounding.
    np.testing.assert_allclose(data["t_s"], ref.t, rtol=1e-9, atol=1e-15)
    for point, axis in (("P1", "x"), ("P4", "y"), ("P7", "z")):
        for q, unit in (("displacement", "m"), ("velocity", "m_s"), ("acceleration", "m_s2")):
            col = data[f"{point}_{axis}_{q}_{unit}"]
            want = ref.channel(point, axis, q)
            np.testing.assert_allclose(col, want, rtol=1e-9, atol=1e-9 * np.abs(want).max())


def test_printed_natural_frequencies_match_simulate_modes(base_run):
    _, text = base_run
    block = text.split("Undamped natural frequencies", 1)[1].split("Damped eigenvalues", 1)[0]
    rows = re.findall(r"^\s+(\d+)\s+([0-9.]+)\s*$", block, flags=re.M)
    assert [int(i) for i, _ in rows] == list(range(1, 14))
    printed = np.array([float(f) for _, f in rows])
    # printed with 4 decimals: 5e-5 Hz of rounding
    np.testing.assert_allclose(
        printed, simulate.modes(simulate.PumpParameters()).frequency_hz, rtol=0, atol=5.1e-5
    )
    # the five lightly damped modes are flagged, with their damping ratios
    assert text.count("lightly damped") == 5


def test_printed_rms_is_the_rms_of_the_periodic_signal(base_run):
    """The exact (Parseval) RMS equals the RMS of one sampled period of the steady state."""
    _, text = base_run
    p = simulate.PumpParameters()
    # one piston period 2 pi / (n omega), sampled 512 times: the mean of the squared series is
    # exact for a trigonometric polynomial of degree 3 (< 512 / 2) in that period
    period = 2 * math.pi / (p.n * p.omega)
    ref = simulate.steady_state(p, 512 / period, period, harmonics=24)
    row = re.search(r"^\s+1\s+P7\s+(\S+)\s+(\S+)\s+(\S+)\s*$", text, flags=re.M)
    assert row is not None
    rms = np.sqrt(np.mean(ref.point("P7") ** 2, axis=0))
    # printed with 5 significant digits
    np.testing.assert_allclose([float(v) for v in row.groups()], rms, rtol=1e-4)
    # wear factor 8 (the limit factor) is also tabulated, and changes the Z reading at P7
    row8 = re.search(r"^\s+8\s+P7\s+(\S+)\s+(\S+)\s+(\S+)\s*$", text, flags=re.M)
    assert row8 is not None and float(row8.group(3)) != float(row.group(3))


def test_rms_helper_is_parseval_of_the_sampled_steady_state():
    """``rms_acceleration`` (Parseval) against the sample RMS over whole piston periods."""
    p = simulate.PumpParameters()
    orders = np.arange(0, 201, p.n)
    X = simulate.harmonic_amplitudes(p, orders)
    period = 2 * math.pi / (p.n * p.omega)
    # 64 samples per piston period over 10 periods: the discrete mean of the square of a
    # trigonometric polynomial of degree 28 (< 64 / 2) in that period is exact, so only
    # rounding is left (1e-9 relative is generous for float64 sums of 640 terms).
    r = simulate.steady_state(p, 64 / period, 10 * period, harmonics=200)
    assert len(r.t) == 640
    for point in ("P1", "P4", "P7"):
        exact = rms_acceleration(X, orders, p.omega, point, p)
        sampled = np.sqrt(np.mean(r.point(point) ** 2, axis=0))
        np.testing.assert_allclose(exact, sampled, rtol=1e-9)


def test_set_overrides_reach_the_simulation(tmp_path, capsys):
    assert (
        cli.main(
            [
                *FAST,
                "--out",
                str(tmp_path),
                "--set",
                "K_Sw=8.6e7",
                "--set",
                "C_Sw=3.72e6",
                "--points",
                "P7",
                "--wear",
                "1",
                "--quiet",
            ]
        )
        == 0
    )
    assert capsys.readouterr().out == ""  # --quiet prints nothing
    data = np.genfromtxt(tmp_path / "signals.csv", delimiter=",", names=True)
    worn = simulate.swash_plate_wear(simulate.PumpParameters(), 2.0)
    ref = simulate.steady_state(worn, 4000.0, 0.05, harmonics=24)
    want = ref.channel("P7", "z")
    np.testing.assert_allclose(
        data["P7_z_acceleration_m_s2"], want, rtol=1e-9, atol=1e-9 * np.abs(want).max()
    )


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--set", "K_Sx=1"], "unknown parameter(s) K_Sx"),
        (["--set", "K_Sw=abc"], "K_Sw: 'abc' is not a number"),
        (["--set", "K_Sw=-4e7"], "K_Sw must be > 0"),
        (["--set", "K_Sw"], "NAME=VALUE"),
        (["--set", "n=2.5"], "n must be an integer"),
        (["--points", "P1,P9"], "unknown point(s) P9"),
        (["--wear", "0.5"], ">= 1"),
        (["--wear", "1,two"], "not a comma-separated list of numbers"),
        (["--course", "ideal"], "invalid choice"),
        (["--speed-sweep", "100:200"], "LO:HI:STEP"),
        (["--speed-sweep", "300:200:5"], "0 < LO <= HI"),
        (["--fs", "1000"], "Nyquist"),
    ],
)
def test_bad_input_exits_2_with_one_line(tmp_path, capsys, argv, needle):
    code = run(cli.main, [*FAST, "--out", str(tmp_path), *argv], prog=cli.PROG)
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and needle in err and "Traceback" not in err
    assert not (tmp_path / "signals.csv").exists()  # nothing written on bad input


def test_module_exit_code_and_message_in_a_subprocess(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "pipelines.simulate", "--set", "bogus=1", "--out", str(tmp_path)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "bogus" in lines[0] and "Traceback" not in proc.stderr


def test_help_names_units_and_an_example():
    text = cli.build_parser().format_help()
    for needle in ("[Hz]", "[s]", "rpm", "[rad]", "[m/s^2]", "python -m pipelines.simulate --"):
        assert needle in text, needle


def test_speed_sweep_writes_the_campbell_figure_and_flags_resonance(tmp_path, capsys):
    # Orders 7x and 14x (harmonics 14). 7x crosses the lightly damped 222.5 Hz pair at
    # 60 * 222.5 / 7 = 1907 rpm; no other order/mode pair comes within 2 % in 1700..2100 rpm,
    # so the sweep must flag a band around 1907 rpm and leave both ends clear.
    code = cli.main(
        [
            "--fs",
            "4000",
            "--duration",
            "0.02",
            "--harmonics",
            "14",
            "--wear",
            "1",
            "--points",
            "P1",
            "--speed-sweep",
            "1700:2100:10",
            "--out",
            str(tmp_path),
        ]
    )
    assert code == 0
    assert (tmp_path / "campbell.png").read_bytes()[:8] == PNG_MAGIC
    sweep = np.genfromtxt(tmp_path / "speed_sweep.csv", delimiter=",", names=True)
    rpm, near = sweep["speed_rpm"], sweep["near_lightly_damped_mode"].astype(bool)
    assert rpm[0] == 1700 and rpm[-1] == 2100 and len(rpm) == 41
    # Independent flag from the nominal-speed modes (the gyroscopic shift of the modes over
    # the sweep is ~1e-4 relative, i.e. < 0.3 rpm of band edge, and no grid point lies that
    # close to an edge).
    f_m = simulate.modes(simulate.PumpParameters()).lightly_damped(0.01)
    f_order = np.array([7, 14])[None, :, None] * rpm[:, None, None] / 60.0
    band = (np.abs(f_order - f_m[None, None, :]) < 0.02 * f_m).any(axis=(1, 2))
    np.testing.assert_array_equal(near, band)
    assert near.any() and not near[0] and not near[-1]
    assert near[np.argmin(np.abs(rpm - 60 * f_m[0] / 7))]
    # the RMS peaks inside the flagged band (the 7x / 222 Hz resonance)
    assert near[np.argmax(sweep["P1_x_rms_m_s2"])]
    text = capsys.readouterr().out
    assert re.search(r"1700\.0 \.\.\s+18\d\d\.0 rpm", text)  # first clear range printed
    assert re.search(r"19\d\d\.0 \.\.\s+2100\.0 rpm", text)  # and the last one
