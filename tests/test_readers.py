"""features.readers: every format round trip, the real recordings, and bad input.

Fixtures are written at run time into ``tmp_path`` (no binary files in the repository).
The real data lives in ``../shared/realdata`` (see each SOURCE.md); those tests are
skipped where that folder is absent, and fail under ``CI=true`` (conftest).
"""

from __future__ import annotations

import gzip
import io
import struct
from pathlib import Path

import h5py
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
import scipy.io
from nptdms import ChannelObject, TdmsWriter
from scipy.io import wavfile

from features.readers import (
    FORMATS,
    Recording,
    RecordingError,
    read_recording,
    shaft_hz_from_tachometer,
    write_recording,
)
from simulate.schema import STANDARD_GRAVITY

REALDATA = Path(__file__).resolve().parents[2] / "shared" / "realdata"
CENTRIFUGAL = REALDATA / "centrifugal_pump_cavitation"
CWRU = REALDATA / "cwru_bearing_npz"
needs_realdata = pytest.mark.realdata  # conftest: skipped where absent, failed under CI=true

FS = 20000.0  # [Hz], the dataset default
N = 2000
SHAFT_HZ = 157.0 / (2 * np.pi)  # [Hz]
SUFFIX = {
    "csv": "csv",
    "parquet": "parquet",
    "wav": "wav",
    "mat": "mat",
    "npz": "npz",
    "tdms": "tdms",
    "uff": "uff",
}


def _signals(seed: int = 0) -> dict[str, np.ndarray]:
    """Two channels at the simulator's scale: piston-order lines plus noise [m/s^2]."""
    rng = np.random.default_rng(seed)
    t = np.arange(N) / FS
    line = np.sin(2 * np.pi * 7 * SHAFT_HZ * t)
    return {
        "P1_x": 0.0138 * line + 1e-3 * rng.standard_normal(N),
        "P7_z": 0.0102 * np.cos(2 * np.pi * 14 * SHAFT_HZ * t) + 1e-3 * rng.standard_normal(N),
    }


def _expected(fmt: str, values: np.ndarray) -> tuple[np.ndarray, float]:
    """What a format stores of ``values``, and the relative tolerance of the comparison."""
    if fmt == "wav":
        return values.astype(np.float32).astype(np.float64), 0.0  # exactly the float32 rounding
    if fmt == "uff":
        return values, 1e-11  # ASCII '%20.11e': 12 significant digits, rel. error <= 5e-12
    return values, 0.0  # float64 stored exactly ('%.17g' text round-trips a double)


def _tacho(fs: float, n: int, hz: float) -> np.ndarray:
    """A once-per-revolution pulse train [V]: 5 V pulses 5 % of a revolution wide."""
    phase = (np.arange(n) / fs * hz) % 1.0
    return np.where(phase < 0.05, 5.0, 0.0)


# --------------------------------------------------------------------------------------
# round trips
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("gz", ["", ".gz"])
@pytest.mark.parametrize("fmt", FORMATS)
def test_round_trip_every_format(tmp_path, fmt, gz):
    chans = _signals()
    path = write_recording(tmp_path / f"rec.{SUFFIX[fmt]}{gz}", chans, FS)
    if gz:
        assert path.read_bytes()[:2] == b"\x1f\x8b"
    rec = read_recording(path)
    assert rec.format == fmt and rec.source == str(path)
    assert rec.names == ("P1_x", "P7_z")  # WAV names come back from its LIST/INFO chunk
    assert rec.fs == FS  # exact: UFF's 6-digit increment 5.00000e-05 happens to be exact
    assert rec.units == "m/s2" and rec.warnings == () and rec.tachometer is None
    for name, values in chans.items():
        want, rtol = _expected(fmt, values)
        np.testing.assert_allclose(rec.channels[name], want, rtol=rtol, atol=0)


@pytest.mark.parametrize("gz", ["", ".gz"])
@pytest.mark.parametrize("fmt", FORMATS)
def test_round_trip_keeps_tachometer_and_time_offset(tmp_path, fmt, gz):
    # WAV, MAT and NPZ used to drop the time offset silently (read back as 0).
    fs = 10000.0
    rec = Recording(channels=_signals(1), fs=fs, tachometer=_tacho(fs, N, 50.0), time_offset=0.25)
    back = read_recording(write_recording(tmp_path / f"r.{SUFFIX[fmt]}{gz}", rec))
    assert back.names == rec.names and back.fs == fs
    np.testing.assert_array_equal(back.tachometer, rec.tachometer)  # 0/5 V: exact everywhere
    assert back.time_offset == pytest.approx(0.25, abs=1e-12)  # 0.25 is exact in every format
    if fmt in ("wav", "mat", "npz", "tdms"):  # stored as a double (WAV: its repr): exact
        odd = Recording(channels=_signals(1), fs=fs, time_offset=1 / 3)
        back = read_recording(write_recording(tmp_path / f"o.{SUFFIX[fmt]}{gz}", odd))
        assert back.time_offset == 1 / 3


def test_time_offset_is_not_a_channel_name(tmp_path):
    with pytest.raises(RecordingError, match="cannot be written"):
        write_recording(tmp_path / "r.npz", {"time_offset": np.zeros(4)}, FS)


@pytest.mark.parametrize("fmt", ["csv", "parquet", "mat", "npz", "tdms", "uff"])
def test_non_integer_sampling_rate(tmp_path, fmt):
    fs = 20480.5
    back = read_recording(write_recording(tmp_path / f"r.{SUFFIX[fmt]}", _signals(), fs))
    # UFF writes the increment 1/fs with 6 significant digits (rel. error <= 5e-6); the
    # CSV time column, 17 digits, leaves ~1e-15; the others store fs or 1/fs as doubles
    assert back.fs == pytest.approx(fs, rel=1e-5 if fmt == "uff" else 1e-12)


def test_wav_refuses_a_non_integer_rate_and_leaves_no_file(tmp_path):
    path = tmp_path / "r.wav"
    with pytest.raises(RecordingError, match="integer sampling rate"):
        write_recording(path, _signals(), 20480.5)
    assert list(tmp_path.iterdir()) == []  # atomic: no half-written or temporary file


def test_writer_rejects_bad_channels_without_writing(tmp_path):
    chans = _signals()
    chans["P1_x"] = chans["P1_x"].copy()
    chans["P1_x"][5] = np.nan
    with pytest.raises(RecordingError, match="finite"):
        write_recording(tmp_path / "r.csv", chans, FS)
    with pytest.raises(RecordingError, match="cannot be written"):
        write_recording(tmp_path / "r.csv", {"ch 0": np.zeros(4)}, FS)
    with pytest.raises(RecordingError, match="unknown format"):
        write_recording(tmp_path / "r.xyz", _signals(), FS)
    assert list(tmp_path.iterdir()) == []


def test_csv_writer_layout(tmp_path):
    text = write_recording(tmp_path / "r.csv", _signals(), FS).read_text().splitlines()
    assert text[0] == "# pumpwear recording, units m/s^2"
    assert text[1] == "time,P1_x,P7_z"
    assert float(text[3].split(",")[0]) == 1 / FS


# --------------------------------------------------------------------------------------
# text tables
# --------------------------------------------------------------------------------------


def _table_text(
    delim: str,
    *,
    header: str | None,
    comments: str = "",
    decimal: str = ".",
    time: str | None = "time",
) -> str:
    chans = _signals()
    t = np.arange(N) / FS
    lines = [comments] if comments else []
    if header is not None:
        lines.append(header)
    for i in range(N):
        row = ([repr(float(t[i]))] if time else []) + [repr(float(v[i])) for v in chans.values()]
        lines.append(delim.join(f.replace(".", decimal) for f in row))
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize(
    ("delim", "decimal"), [(",", "."), ("\t", "."), (";", "."), (";", ","), (" ", ".")]
)
def test_csv_delimiters_and_decimal_comma(tmp_path, delim, decimal):
    path = tmp_path / "r.txt"
    path.write_text(
        _table_text(delim, header=delim.join(["time", "P1_x", "P7_z"]), decimal=decimal)
    )
    rec = read_recording(path)
    assert rec.names == ("P1_x", "P7_z") and rec.fs == FS
    np.testing.assert_array_equal(rec.channels["P1_x"], _signals()["P1_x"])  # repr: exact


def test_csv_names_in_the_last_comment_line_and_headerless(tmp_path):
    comments = "% exported by a logger\n% another line\n% time\tacc 1\tacc 2"
    path = tmp_path / "a.tsv"
    path.write_text(_table_text("\t", header=None, comments=comments))
    assert read_recording(path).names == ("acc1", "acc2")  # spaces removed from names
    path.write_text(_table_text(",", header=None, time=None))
    with pytest.raises(RecordingError, match="no time base in the file and no fs= given"):
        read_recording(path)
    rec = read_recording(path, fs=FS)
    assert rec.names == ("ch0", "ch1") and rec.fs == FS


def test_csv_time_in_milliseconds_and_fs_comment(tmp_path):
    t_ms = np.arange(100) * 0.05  # 20 kHz in [ms]
    path = tmp_path / "ms.csv"
    path.write_text("t_ms,a\n" + "".join(f"{float(t)!r},{i}\n" for i, t in enumerate(t_ms)))
    assert read_recording(path).fs == FS
    path.write_text("# fs = 6400\n# units: g\n" + "".join(f"{i}\n" for i in range(10)))
    rec = read_recording(path)
    assert rec.fs == 6400.0 and rec.units == "g"
    np.testing.assert_allclose(rec.channels["ch0"], np.arange(10) * STANDARD_GRAVITY, rtol=1e-15)


def test_time_base_checks(tmp_path):
    path = tmp_path / "r.csv"
    path.write_text(_table_text(",", header="time,P1_x,P7_z"))
    # within 0.1 %: accepted, and the file's own rate is kept
    assert read_recording(path, fs=FS * 1.0009).fs == FS
    with pytest.raises(RecordingError, match="disagrees with the file's time base"):
        read_recording(path, fs=FS * 1.002)
    lines = path.read_text().splitlines()
    path.write_text("\n".join(lines[:500] + lines[501:]) + "\n")  # one sample missing
    with pytest.raises(RecordingError, match="not uniform"):
        read_recording(path)


# --------------------------------------------------------------------------------------
# units, channel mapping, tachometer
# --------------------------------------------------------------------------------------


def test_units_conversion(tmp_path):
    chans = _signals()
    path = write_recording(tmp_path / "r.npz", chans, FS)
    for units, factor in (("g", STANDARD_GRAVITY), ("mm/s2", 1e-3), ("m/s^2", 1.0)):
        rec = read_recording(path, units=units)
        np.testing.assert_allclose(rec.channels["P1_x"], chans["P1_x"] * factor, rtol=1e-15)
    assert "labelled" in read_recording(path, units="g").warnings[0]  # file says m/s^2
    with pytest.raises(RecordingError, match="unknown unit 'furlong/s2'"):
        read_recording(path, units="furlong/s2")


def test_tdms_unit_labels_and_non_acceleration_channel(tmp_path):
    path = tmp_path / "lab.tdms"
    x = np.linspace(-1.0, 1.0, 100)
    props = {"wf_increment": 1 / 6400, "wf_start_offset": 0.0}
    with TdmsWriter(path) as writer:
        writer.write_segment(
            [
                ChannelObject("rig", "acc 1", x, properties={**props, "unit_string": "g"}),
                ChannelObject("rig", "mic", x, properties={**props, "unit_string": "Pa"}),
                ChannelObject("rig", "Tacho", x, properties={**props, "unit_string": "V"}),
            ]
        )
    rec = read_recording(path)
    assert rec.names == ("acc1",) and rec.fs == 6400.0 and rec.units == "g"
    np.testing.assert_allclose(rec.channels["acc1"], x * STANDARD_GRAVITY, rtol=1e-15)
    np.testing.assert_array_equal(rec.tachometer, x)  # never converted
    assert any("'mic' in 'Pa' is not an acceleration" in w for w in rec.warnings)
    with pytest.raises(RecordingError, match="not an acceleration"):
        read_recording(path, channel_map={"P1_x": "mic"})


def test_channel_map_and_selection(tmp_path):
    path = tmp_path / "r.dat"
    path.write_text(
        "Time [s]\tch 0\tch 1\tP3_x\n"
        + "".join(f"{i / 100!r}\t{i}\t{-i}\t{2 * i}\n" for i in range(50))
    )
    rec = read_recording(path, channel_map={"P1_x": "ch 0", "P2_x": "ch1"})
    assert rec.names == ("P1_x", "P2_x", "P3_x") and rec.fs == 100.0
    np.testing.assert_array_equal(rec.channels["P2_x"], -np.arange(50.0))
    assert read_recording(path, channels=["P3_x", "ch0"]).names == ("P3_x", "ch0")
    with pytest.raises(
        RecordingError,
        match=r"'ch 7' \(for P1_x\) is not in the file; "
        r"available columns: ch0, ch1, P3_x",
    ):
        read_recording(path, channel_map={"P1_x": "ch 7"})
    with pytest.raises(RecordingError, match="both a column of the file and mapped"):
        read_recording(path, channel_map={"P3_x": "ch0"})
    with pytest.raises(RecordingError, match="not a channel name"):
        read_recording(path, channel_map={"front": "ch0"})
    with pytest.raises(RecordingError, match="'P9_z' not in the file"):
        read_recording(path, channels=["P9_z"])
    with pytest.raises(RecordingError, match="not in the recording"):
        rec.select(["P9_z"])
    assert rec.select(["P3_x"]).names == ("P3_x",)


def test_tachometer_column_and_shaft_speed(tmp_path):
    fs, n = 20000.0, 40000  # 2 s: 49 revolutions at 24.99 Hz
    path = tmp_path / "t.csv"
    path.write_text(
        "time,P1_x,Keyphasor\n"
        + "".join(f"{i / fs!r},0.0,{float(k)!r}\n" for i, k in enumerate(_tacho(fs, n, SHAFT_HZ)))
    )
    rec = read_recording(path, units="g")
    assert rec.names == ("P1_x",) and rec.tachometer.max() == 5.0  # not scaled by g
    # sharp 0 -> 5 V edges: each crossing estimate is off the true edge by an amount in an
    # interval one sample wide, so the least-squares period over K = 49 pulses is off by
    # at most 1.5 samples / (the 38400-sample span) = 3.9e-5 relative
    assert shaft_hz_from_tachometer(rec.tachometer, fs) == pytest.approx(SHAFT_HZ, rel=5e-5)


def test_shaft_hz_from_a_noisy_sine_and_pulses_per_rev():
    fs = 12000.0
    t = np.arange(24000) / fs
    rng = np.random.default_rng(3)
    sine = np.sin(2 * np.pi * 2 * 29.95 * t) + 0.02 * rng.standard_normal(t.size)
    # two pulses per revolution at 29.95 Hz; noise 0.02 over a slope of ~0.028 per sample
    # jitters each crossing by ~0.7 samples, so the least-squares period over 119 pulses
    # has a relative standard error of ~1e-5: the 1e-4 tolerance is ~10 sigma
    assert shaft_hz_from_tachometer(sine, fs, pulses_per_rev=2) == pytest.approx(29.95, rel=1e-4)
    with pytest.raises(ValueError, match="only 2 tachometer pulse"):
        shaft_hz_from_tachometer(_tacho(fs, 3000, 10.0), fs)  # rises at 0.1, 0.2 s only
    with pytest.raises(ValueError, match="constant"):
        shaft_hz_from_tachometer(np.ones(100), fs)


# --------------------------------------------------------------------------------------
# other layouts: generator Parquet, WAV from elsewhere, MAT v5/v7.3 (CWRU style)
# --------------------------------------------------------------------------------------


def test_parquet_dataset_layout_and_row(tmp_path):
    chans = _signals()
    rows = {
        "recording_id": ["a", "b"],
        "fs": [FS, FS],
        "omega": [157.0, 150.0],
        "P1_x": [chans["P1_x"].astype(np.float32), chans["P7_z"].astype(np.float32)],
    }
    path = tmp_path / "part-00000.parquet"
    pq.write_table(pa.table(rows), path)
    rec = read_recording(path)
    assert rec.names == ("P1_x",) and rec.fs == FS and rec.metadata["omega"] == 157.0
    assert "holds 2 recordings; read row 0" in rec.warnings[0]
    second = read_recording(path, row=1)
    np.testing.assert_array_equal(second.channels["P1_x"], chans["P7_z"].astype(np.float32))
    with pytest.raises(RecordingError, match="row 2 out of range"):
        read_recording(path, row=2)


def test_wav_from_elsewhere_integer_and_float(tmp_path):
    x = (np.sin(np.arange(1000) / 5) * 16000).astype(np.int16)
    wavfile.write(tmp_path / "i.wav", 8000, np.column_stack([x, -x]))
    rec = read_recording(tmp_path / "i.wav")
    assert rec.names == ("ch0", "ch1") and rec.fs == 8000.0
    np.testing.assert_array_equal(rec.channels["ch1"], -x / 32768.0)  # full scale, exact
    assert "integer PCM" in rec.warnings[0]
    wavfile.write(tmp_path / "f.wav", 8000, x.astype(np.float32))
    rec = read_recording(tmp_path / "f.wav", channel_map={"P4_y": "ch0"})
    assert rec.names == ("P4_y",) and rec.warnings == ()


def test_wav_that_scipy_cannot_decode_goes_to_soundfile(tmp_path):
    import soundfile

    x = np.sin(np.arange(800) / 7) * 0.5
    soundfile.write(tmp_path / "mu.wav", x, 8000, subtype="ULAW")  # mu-law: not in scipy
    rec = read_recording(tmp_path / "mu.wav")
    assert rec.names == ("ch0",) and rec.fs == 8000.0
    # 8-bit mu-law steps are 1/64 and 1/32 of full scale in its two top segments (0.25 to
    # 1); the codec may truncate rather than round, so an error up to one step, 1/32
    np.testing.assert_allclose(rec.channels["ch0"], x, atol=1 / 32)
    assert "ULAW samples scaled to full scale" in rec.warnings[0]


def test_quoted_utf16_csv_and_pandas_parquet(tmp_path):
    text = '"time";"a b"\r\n' + "".join(f'"{i / 10}";"{i},5"\r\n' for i in range(5))
    (tmp_path / "w.csv").write_bytes(text.encode("utf-16"))
    rec = read_recording(tmp_path / "w.csv")
    assert rec.names == ("ab",) and rec.fs == 10.0
    np.testing.assert_array_equal(rec.channels["ab"], np.arange(5) + 0.5)
    import pandas as pd

    frame = pd.DataFrame({"time": np.arange(5) / 10, "P2_x": np.arange(5.0)}, index=list("abcde"))
    frame.to_parquet(tmp_path / "p.parquet")
    assert read_recording(tmp_path / "p.parquet").names == ("P2_x",)
    clock = pd.date_range("2026-04-10 16:22:09", periods=5, freq="250ms")  # a 4 Hz clock
    pd.DataFrame({"stamp": clock, "a": np.arange(5.0)}).to_parquet(tmp_path / "c.parquet")
    rec = read_recording(tmp_path / "c.parquet")
    assert rec.names == ("a",) and rec.fs == 4.0 and rec.time_offset == 0.0


def test_mat_v5_and_v73_cwru_style(tmp_path):
    de, fe = _signals()["P1_x"], _signals()["P7_z"]
    scipy.io.savemat(
        tmp_path / "105.mat",
        {"X105_DE_time": de[:, None], "X105_FE_time": fe[:, None], "X105RPM": 1797.0},
    )
    path73 = tmp_path / "v73.mat"
    with h5py.File(path73, "w", userblock_size=512) as h5:
        h5["X105_DE_time"] = de[None, :]  # MATLAB's (N, 1) column, transposed by HDF5
        h5["Fs"] = np.array([[12000.0]])
    with open(path73, "r+b") as f:
        f.write(b"MATLAB 7.3 MAT-file, created by a test".ljust(116, b" "))
    v5 = read_recording(tmp_path / "105.mat", fs=12000.0)
    assert v5.names == ("DE", "FE") and v5.metadata["rpm"] == 1797.0
    v73 = read_recording(path73)
    assert v73.names == ("DE",) and v73.fs == 12000.0
    np.testing.assert_array_equal(v73.channels["DE"], v5.channels["DE"])


# --------------------------------------------------------------------------------------
# the real recordings in ../shared/realdata
# --------------------------------------------------------------------------------------

# SOURCE.md tables; those "RMS" values are the mean-removed RMS (the standard deviation):
# plain RMS differs by up to 0.01 m/s^2 (ch3) and 0.007 Pa (ch4) from them
CENTRIFUGAL_STD = {
    "06_1_s1000_healthy": "0.65 0.92 1.34 0.70 0.096",
    "07_1_s1000_cavitation25": "1.42 1.92 1.30 1.23 0.188",
    "08_1_s1000_cavitation50": "1.25 1.38 1.22 1.19 0.161",
    "09_1_s1000_cavitation75": "1.34 1.30 1.20 1.27 0.121",
    "10_1_s1000_cavitation100": "1.21 1.44 1.54 0.91 0.092",
    "01_1_s700_healthy": "0.49 0.72 0.95 0.52 0.061",
    "05_1_s700_cavitation100": "0.85 1.37 1.04 0.82 0.085",
    "11_1_s1200_healthy": "6.5 4.3 2.2 3.2 0.42",
    "15_1_s1200_cavitation100": "2.8 2.5 1.1 2.4 0.30",
}
CWRU_TABLE = {  # name: (fs [Hz], samples, channels, DE std [g] as printed)
    "1797_Normal": (48000, 243938, ("DE", "FE"), "0.073"),
    "1797_IR_7_DE48": (48000, 243938, ("DE", "FE"), "0.583"),
    "1797_B_7_DE48": (48000, 244739, ("DE", "FE"), "0.146"),
    "1797_ORat6_7_DE48": (48000, 243538, ("DE", "FE"), "1.258"),
    "1797_IR_7_DE12": (12000, 121265, ("DE", "FE", "BA"), "0.291"),
    "1797_IR_14_DE12": (12000, 121846, ("DE", "FE", "BA"), "0.195"),
    "1797_IR_21_DE12": (12000, 122136, ("DE", "FE", "BA"), "0.525"),
    "1797_B_7_DE12": (12000, 122571, ("DE", "FE", "BA"), "0.139"),
    "1797_ORat6_7_DE12": (12000, 121991, ("DE", "FE", "BA"), "0.669"),
}


def _half_unit(printed: str) -> float:
    """Half a unit of the last printed digit, plus a hair for the float computation."""
    decimals = len(printed.split(".")[1]) if "." in printed else 0
    return 0.5 * 10.0**-decimals + 1e-9


@needs_realdata
def test_centrifugal_pump_recordings():
    files = sorted(CENTRIFUGAL.glob("*.dat.gz"))
    assert len(files) == 12
    for path in files:
        rec = read_recording(path)
        # 'Time' is the time base; 'ch 0'..'ch 4' lose their space
        assert rec.names == ("ch0", "ch1", "ch2", "ch3", "ch4"), path
        assert rec.fs == 6400.0 and rec.n_samples == 32810 and rec.time_offset == 0.0
        assert rec.duration == pytest.approx(5.1265625, abs=1e-12)  # 32810 / 6400
        assert rec.warnings == () and rec.tachometer is None
        name = path.name.removesuffix(".dat.gz")
        if name in CENTRIFUGAL_STD:  # independent numbers: np.loadtxt by the data's curator
            for (ch, values), printed in zip(
                rec.channels.items(), CENTRIFUGAL_STD[name].split(), strict=True
            ):
                assert abs(values.std() - float(printed)) <= _half_unit(printed), (name, ch)


@needs_realdata
def test_cwru_recordings_need_fs_and_match_the_table():
    files = sorted(CWRU.glob("*.npz.gz"))
    assert len(files) == len(CWRU_TABLE)
    for path in files:
        name = path.name.removesuffix(".npz.gz")
        fs, samples, names, printed = CWRU_TABLE[name]
        with pytest.raises(RecordingError) as err:
            read_recording(path)
        assert str(err.value) == f"{path}: no time base in the file and no fs= given"
        rec = read_recording(path, fs=fs, units="g")
        assert rec.names == names and rec.n_samples == samples and rec.fs == fs
        de_g = rec.channels["DE"] / STANDARD_GRAVITY
        assert abs(de_g.std() - float(printed)) <= _half_unit(printed), name
    rec = read_recording(CWRU / "1797_IR_7_DE12.npz.gz", fs=12000, units="g")
    rms = np.sqrt(np.mean(rec.channels["DE"] ** 2))
    assert rms == pytest.approx(0.291 * STANDARD_GRAVITY, rel=0.01)  # the brief's check


@needs_realdata
def test_pump_process_logs_are_not_recordings():
    for path in sorted((CENTRIFUGAL / "pump_system_logs").glob("*.tsv")):
        with pytest.raises(RecordingError, match=r"column 'Time' is not numeric \(line 2: "):
            read_recording(path)


# --------------------------------------------------------------------------------------
# bad input: always RecordingError, "<path>: <problem>" on one line
# --------------------------------------------------------------------------------------


def _garbage(path: Path) -> None:
    path.write_bytes(np.random.default_rng(7).bytes(4000))


def _cut(fraction: float):
    def make(path: Path) -> None:
        good = path.with_name("good" + "".join(path.suffixes))
        data = write_recording(good, _signals(), FS).read_bytes()
        good.unlink()
        path.write_bytes(data[: int(len(data) * fraction)])

    return make


def _text(content: str):
    return lambda path: path.write_text(content)


def _npz(**arrays):
    return lambda path: np.savez(path, **arrays)


BAD = {
    "missing.csv": (lambda path: None, "no such file"),
    "empty.csv": (_text(""), "empty file"),
    "garbage.wav": (_garbage, "not a WAV file"),
    "garbage.npz": (_garbage, "not an NPZ"),
    "garbage.mat": (_garbage, "cannot read as mat"),
    "garbage.parquet": (_garbage, "not a Parquet file"),
    "garbage.csv": (_garbage, "binary data, not a text table"),
    "garbage.tdms": (_garbage, "not a TDMS file"),
    "garbage.uff": (_garbage, "no UFF data sets"),
    "garbage.xyz": (_garbage, "unknown format"),
    "garbage.csv.gz": (_garbage, "named .gz but not gzip"),
    "cut.csv.gz": (_cut(0.5), "truncated gzip stream"),
    "cut.wav": (_cut(0.5), "truncated WAV file"),
    "cut.npz": (_cut(0.9), "corrupt or truncated"),
    "cut.mat": (_cut(0.9), "corrupt or truncated"),
    "cut.parquet": (_cut(0.9), "truncated"),
    "cut.tdms": (_cut(0.9), "truncated TDMS file"),
    "cut.uff": (_cut(0.75), "truncated UFF file"),
    "cut.csv": (_cut(0.5), "truncated file?"),
    "nan.csv": (
        _text("time,a,b\n0,1,2\n0.1,3,nan\n0.2,4,5\n"),
        "column 'b' has a NaN sample at index 1",
    ),
    "inf.npz": (
        _npz(a=np.array([1.0, 2.0, np.inf]), fs=10.0),
        "column 'a' has an infinite sample at index 2",
    ),
    "text.csv": (_text("time,a,label\n0,1,x\n0.1,2,y\n"), "column 'label' is not numeric"),
    "mixed.csv": (
        _text("time,a\n0,1\n0.1,oops\n0.2,3\n"),
        "column 'a' is not numeric (line 3: 'oops')",
    ),
    "one.csv": (_text("time,a\n0,1\n"), "a single sample"),
    "lengths.npz": (
        _npz(a=np.zeros(10), b=np.zeros(9), fs=10.0),
        "different lengths (a 10, b 9 samples)",
    ),
    "ragged.csv": (_text("a,b\n1,2\n3\n4,5\n"), "line 3 has 1 fields, expected 2"),
    "badtime.csv": (_text("time,a\n0,1\n0.1,2\n0.15,3\n0.3,4\n"), "not uniform"),
    "pickled.npz": (_npz(a=np.array([{"x": 1}, 2], dtype=object)), "without pickle"),
    "onlytime.csv": (_text("time\n0\n0.1\n"), "only a time column"),
    "strings.parquet": (
        lambda path: pq.write_table(pa.table({"time": [0.0, 0.1], "label": ["a", "b"]}), path),
        "column 'label' is not numeric (type string)",
    ),
    "zerofs.npz": (_npz(a=np.zeros(4), fs=0.0), "the file's sampling rate is 0.0 Hz"),
}


@pytest.mark.parametrize("name", list(BAD))
def test_bad_input_gives_one_line_recording_error(tmp_path, name):
    make, fragment = BAD[name]
    path = tmp_path / name
    make(path)
    with pytest.raises(RecordingError) as err:
        read_recording(path, fs=None)
    message = str(err.value)
    assert message.startswith(f"{path}: "), message
    assert fragment in message, message
    assert "\n" not in message and err.value.path == str(path)
    assert isinstance(err.value, ValueError)  # the CLI's USER_ERRORS catch it


def test_bad_format_fs_or_path_is_refused_and_format_overrides_the_suffix(tmp_path):
    path = write_recording(tmp_path / "r.npz", _signals(), FS)
    with pytest.raises(RecordingError, match="unknown format 'xls'"):
        read_recording(path, format="xls")
    with pytest.raises(RecordingError, match=r"fs must be a positive sampling rate \[Hz\]"):
        read_recording(path, fs=-1.0)
    with pytest.raises(RecordingError, match=f"^{tmp_path}.*is a directory"):
        read_recording(tmp_path)
    # an explicit format overrides the suffix: an NPZ is not a WAV
    with pytest.raises(RecordingError, match="not a WAV file"):
        read_recording(path, format="wav")


def test_format_from_magic_bytes_when_the_suffix_says_nothing(tmp_path):
    for fmt in ("parquet", "wav", "npz", "tdms", "mat", "uff", "csv"):
        src = write_recording(tmp_path / f"r.{SUFFIX[fmt]}", _signals(), FS)
        blob = tmp_path / f"{fmt}.bin"
        blob.write_bytes(gzip.compress(src.read_bytes()))  # gzip found by magic bytes too
        rec = read_recording(blob, fs=FS if fmt == "npz" else None)
        assert rec.format == fmt and rec.names == ("P1_x", "P7_z")


def test_recording_is_immutable_and_validated():
    rec = Recording(channels=_signals(), fs=FS)
    assert rec.n_samples == N and rec.duration == pytest.approx(N / FS)
    assert rec.as_array().shape == (2, N)
    with pytest.raises(ValueError, match="read-only"):
        rec.channels["P1_x"][0] = 1.0
    with pytest.raises(RecordingError, match="one length"):
        Recording(channels={"a": np.zeros(3), "b": np.zeros(4)}, fs=FS)
    with pytest.raises(RecordingError, match="sampling rate"):
        Recording(channels={"a": np.zeros(3)}, fs=0.0)


def test_wav_info_chunk_is_valid_riff(tmp_path):
    """The LIST/INFO chunk keeps the RIFF valid: soundfile decodes the file as well."""
    import soundfile

    payload = write_recording(tmp_path / "r.wav", _signals(), FS).read_bytes()
    assert struct.unpack("<I", payload[4:8])[0] == len(payload) - 8
    data, rate = soundfile.read(io.BytesIO(payload), dtype="float32")
    assert rate == FS and data.shape == (N, 2)
    np.testing.assert_array_equal(data[:, 0], _signals()["P1_x"].astype(np.float32))


def test_clipped_channels_get_a_warning(tmp_path):
    chans = _signals(3)
    peak = np.abs(chans["P7_z"]).max()
    clipped = chans | {"P7_z": np.clip(chans["P7_z"], -0.8 * peak, 0.8 * peak)}
    rec = read_recording(write_recording(tmp_path / "c.npz", clipped, FS))
    assert len(rec.warnings) == 1 and "channel 'P7_z'" in rec.warnings[0]
    assert "clipped" in rec.warnings[0] and "maximum" in rec.warnings[0]
    # 16-bit quantisation of a smooth signal and integer PCM at full level are no clipping:
    # the top codes are held about as long as the ones just inside them.
    t = np.arange(40000) / FS
    smooth = np.round(3000 * np.sin(2 * np.pi * 50 * t) + 800 * np.sin(2 * np.pi * 350 * t))
    rec = read_recording(write_recording(tmp_path / "q.npz", {"P1_x": smooth}, FS))
    assert rec.warnings == ()
    pcm = io.BytesIO()
    wavfile.write(pcm, int(FS), np.clip(smooth * 20, -32768, 32767).astype(np.int16))
    (tmp_path / "pcm.wav").write_bytes(pcm.getvalue())
    rec = read_recording(tmp_path / "pcm.wav")
    assert any("clipped" in w and "'ch0'" in w for w in rec.warnings)  # rails of int16


# --------------------------------------------------------------------------------------
# bounded memory: caps on bytes and samples, text tables parsed as a stream
# --------------------------------------------------------------------------------------


def test_caps_on_bytes_and_samples_are_one_line_errors(tmp_path):
    chans = _signals()  # 2 channels x 2000 samples
    for fmt in ("csv", "npz", "wav", "mat", "parquet", "tdms", "uff"):
        path = write_recording(tmp_path / f"r.{SUFFIX[fmt]}", chans, FS)
        with pytest.raises(
            RecordingError,
            match=r"holds [\d,]+ samples, more than the limit "
            r"3,999 \(max_samples=\)",
        ):
            read_recording(path, max_samples=3999)
        assert read_recording(path, max_samples=4000).n_samples == N  # 2 x 2000: at the cap
    path = write_recording(tmp_path / "r.csv.gz", chans, FS)
    for cap in (1000, 10000):  # the compressed file is ~70 kB, its text ~110 kB
        with pytest.raises(
            RecordingError,
            match=rf"r\.csv\.gz: decompresses to more than "
            rf"{cap:,} bytes, the limit",
        ):
            read_recording(path, max_bytes=cap)
    with pytest.raises(RecordingError, match=r"r\.csv: holds [\d,]+ bytes, more than the limit"):
        read_recording(tmp_path / "r.csv", max_bytes=1000)


def test_a_gzip_bomb_is_refused_before_it_is_inflated(tmp_path, monkeypatch):
    # A text "bomb" (gzip of one repeated line) passes the binary-data check; it is the
    # expansion ratio that stops it. The ratio is checked past _RATIO_FREE bytes (64 MiB);
    # lowered here so that the test writes 8 MB instead of hundreds.
    import features.readers.source as readers

    monkeypatch.setattr(readers, "_RATIO_FREE", 1 << 20)
    bomb = tmp_path / "bomb.csv.gz"
    bomb.write_bytes(gzip.compress(b"time,P1_x\n" + b"0.0,0.0\n" * 1_000_000, 9))
    with pytest.raises(RecordingError, match="expands more than 200 times"):
        read_recording(bomb)


def test_a_long_text_table_is_parsed_in_chunks_with_exact_line_errors(tmp_path, monkeypatch):
    import features.readers.text as readers

    monkeypatch.setattr(readers, "_CSV_CHUNK_LINES", 128)  # many chunks from a small file
    chans = _signals()
    path = write_recording(tmp_path / "r.csv", chans, FS)
    rec = read_recording(path)
    for name, values in chans.items():
        np.testing.assert_array_equal(rec.channels[name], values)  # '%.17g': exact
    lines = path.read_text().splitlines()
    for i, line, match in (
        (1500, "1,2", r"line 1501 has 2 fields, expected 3"),
        (
            1700,
            "0.1,abc,3",
            r"column 'P1_x' is not numeric \(line 1701: "
            r"'abc'\)",
        ),
    ):
        bad = lines.copy()
        bad[i] = line
        (tmp_path / "bad.csv").write_text("\n".join(bad) + "\n")
        with pytest.raises(RecordingError, match=match):
            read_recording(tmp_path / "bad.csv")
    cut = tmp_path / "cut.csv"
    cut.write_text("\n".join(lines[:-1]) + "\n" + lines[-1][:5])
    with pytest.raises(RecordingError, match=r"line \d+ has 1 fields, expected 3 \(truncated"):
        read_recording(cut)
